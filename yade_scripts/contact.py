"""The Hertz-Mindlin (no slip) contact law and the materials, in one place.

Contact model (the paper's Eqs. 3-7):
  Ip2_FrictMat_FrictMat_MindlinPhys + Law2_ScGeom_MindlinPhys_Mindlin. Restitution
  (normal and tangential) and sliding friction are per pair of materials
  (MatchMaker): soil-soil and soil-steel, not averages.

Rolling friction, with EDEM's meaning (a moment mu_r R Fn opposing the rotation):
  YADE's elastic-plastic rolling spring (``includeMoment``) with stiffness ``krot`` and
  plastic limit ``eta * Rmean * Fn``. ``eta`` is one number for all pairs, and on facets
  ``Rmean`` is computed from twice the sphere radius, so the limit of every contact that
  involves a wall, box or facet is rewritten to ``rolling_steel * r_sphere`` by
  :class:`SteelRolling` (every few steps, only the interactions of those bodies).
  ``krot`` = rolling_stiffness_factor * I_min / dt^2: stiff enough to reach the plastic
  limit within tens of steps, soft enough to stay stable.

Adhesion (off unless ``contact.adhesion``): this build has no JKR law, only DMT, with
pull-off 4 pi R* gamma acting while particles overlap. EDEM's JKR pull-off is
1.5 pi R* gamma_JKR, so ``surface_energy_J_m2`` (the paper's JKR value) is applied as
gamma_DMT = 0.375 gamma_JKR: equal pull-off force, the closest this build gets.

Scripts run headless under Debian's Python (``/usr/bin/python3 script.py PARAMS RESULT``),
which opens no socket; ``yade -n -x script.py PARAMS RESULT`` works too but opens
YADE's console and XML-RPC servers.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
import time
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import params  # noqa: E402

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
JKR_TO_DMT = 0.375
_BETA_CACHE: dict = {}


def boot(threads: int = 1):
    """Import YADE (under plain Python or inside the yade binary) and return its namespace."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    if "yade" not in sys.modules:
        sys.path.insert(0, YADE_PY)
    import yade  # noqa: F401
    from yade import wrapper

    ns = {k: getattr(wrapper, k) for k in dir(wrapper) if not k.startswith("_")}
    ns["O"] = wrapper.Omega()
    return ns


def measured_restitution(ns, beta: float, dt_safety: float, speed: float = 1.0, phases: int = 4) -> float:
    """Mean restitution of head-on impacts of a soil sphere on a wall under YADE's law,
    with damping ratio ``beta`` at ``dt_safety`` times the Rayleigh step (resets the scene).

    The impacts start at ``phases`` gaps spread over one step of travel: where in a step a
    contact begins changes e by up to 4 % at safety 0.2, and grains in a test hit at
    random phases, so the mean is the relevant value.
    """
    from yade import utils

    O = ns["O"]
    r, rho, G, nu = 0.0025, 2650.0, 1e7, 0.35
    dt = dt_safety * rayleigh_dt(r, rho, G, nu)
    out = []
    for j in range(phases):
        O.reset()
        m = O.materials.append(ns["FrictMat"](young=young(G, nu), poisson=nu, density=rho, frictionAngle=0.5))
        w = O.materials.append(ns["FrictMat"](young=young(8e10, 0.28), poisson=0.28, density=7850,
                                              frictionAngle=0.5))
        O.bodies.append(utils.wall((0, 0, 0), axis=2, material=w))
        sid = O.bodies.append(utils.sphere((0, 0, r + (j + 0.5) / phases * speed * dt), r, material=m))
        O.bodies[sid].state.vel = (0, 0, -speed)
        O.engines = [ns["ForceResetter"](),
                     ns["InsertionSortCollider"]([ns["Bo1_Sphere_Aabb"](), ns["Bo1_Wall_Aabb"]()]),
                     ns["InteractionLoop"]([ns["Ig2_Wall_Sphere_ScGeom"]()],
                                           [ns["Ip2_FrictMat_FrictMat_MindlinPhys"](betan=beta, betas=beta)],
                                           [ns["Law2_ScGeom_MindlinPhys_Mindlin"]()]),
                     ns["NewtonIntegrator"](damping=0.0, gravity=(0, 0, 0))]
        O.dt = dt
        for _ in range(100000):
            O.step()
            if O.bodies[sid].state.vel[2] > 0 and O.interactions.countReal() == 0:
                break
        out.append(O.bodies[sid].state.vel[2] / speed)
    return sum(out) / len(out)


def beta_for_restitution(ns, e: float, dt_safety: float, cache: dict | None = None) -> float:
    """The damping ratio that gives restitution ``e`` in this build, at this time step.

    YADE's own conversion (``en``, Thornton 2013) misses in this build: with the time step
    converged, e = 0.3 came out 0.293 and e = 0.6 came out 0.597, and at a practical step
    the error grows. Bisection on real single-impact runs at the same time-step safety
    factor removes it; e does not depend on size or stiffness under the Hertz law, and
    the impact speed (1 m/s) is that of a grain falling 5 cm.
    """
    cache = {} if cache is None else cache
    key = (round(e, 6), dt_safety)
    if key not in cache:
        lo, hi = 0.0, 3.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if measured_restitution(ns, mid, dt_safety) > e:
                lo = mid
            else:
                hi = mid
        cache[key] = 0.5 * (lo + hi)
    return cache[key]


TANGENTIAL_E_MIN = 0.45


def damped_step_factor(zeta: float) -> float:
    """Stable step of a damped oscillator relative to the undamped one (central differences)."""
    return math.sqrt(1 + zeta * zeta) - zeta


def young(shear_modulus: float, poisson: float) -> float:
    return 2 * shear_modulus * (1 + poisson)


def rayleigh_dt(r_min: float, density: float, shear_modulus: float, poisson: float) -> float:
    """Rayleigh time step of the smallest particle (the usual DEM critical step)."""
    return math.pi * r_min * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


class Scene:
    """Materials, engines and bookkeeping shared by the three tests."""

    def __init__(self, ns, doc: dict):
        self.ns = ns
        self.O = ns["O"]
        self.doc = doc
        m, c = doc["material"], doc["contact"]
        # The explicit integrator of a contact with damping ratio zeta is stable for
        # omega dt < 2 (sqrt(1 + zeta^2) - zeta), not 2: the step shrinks with the damping.
        # YADE's critical coefficient uses the contact's mass, but a tangential contact also
        # spins the sphere (effective mass m / (1 + m R^2 / I) = m / 3.5), so its damping
        # ratio is sqrt(3.5) betas. e = 0.15 needs beta = 0.75: tangential ratio 1.40, a
        # third of the step; at the nominal step such a sample blew up under the platen and
        # grains left the shear cell at 10 m/s; at half the step one still did.
        # Even at a third of the step, tangential damping for e = 0.15 let grains fly at 5 m/s
        # at 400 kPa (the Hertz stiffness grows with the overlap), so the tangential damping
        # is capped at that of e = TANGENTIAL_E_MIN, with a warning; normal damping is not.
        self.warnings: list[str] = []
        e_t = {"soil": c["restitution_soil_tangential"], "steel": c["restitution_steel"]}
        for k, e in e_t.items():
            if e < TANGENTIAL_E_MIN:
                self.warnings.append(f"tangential damping of soil-{k} contacts is that of e = {TANGENTIAL_E_MIN}, "
                                     f"not {e:g}: stronger tangential damping is unstable in this integrator")
                e_t[k] = TANGENTIAL_E_MIN
        nominal = doc["control"]["timestep_safety"]

        def betas(safety):
            return ({k: beta_for_restitution(ns, c[k], safety, _BETA_CACHE)
                     for k in ("restitution_soil", "restitution_steel")},
                    {k: beta_for_restitution(ns, e, safety, _BETA_CACHE) for k, e in e_t.items()})

        bn, bt = betas(nominal)
        safety = nominal * min(damped_step_factor(max(bn.values())),
                               damped_step_factor(math.sqrt(3.5) * max(bt.values())))
        bn, bt = betas(safety)
        self.beta = {**bn, "tangential_soil": bt["soil"], "tangential_steel": bt["steel"]}
        self.O.reset()
        FrictMat = ns["FrictMat"]
        self.soil = self.O.materials.append(FrictMat(
            young=young(m["shear_modulus_Pa"], m["poisson"]), poisson=m["poisson"],
            density=m["particle_density_kg_m3"], frictionAngle=math.atan(c["friction_soil"]), label="soil"))
        self.steel = self.O.materials.append(FrictMat(
            young=young(m["steel_shear_modulus_Pa"], m["steel_poisson"]), poisson=m["steel_poisson"],
            density=m["steel_density_kg_m3"], frictionAngle=math.atan(c["friction_steel"]), label="steel"))
        # the shear cell's rings: polished steel, no friction (side friction would load the
        # shear plane with more than the platen's stress as the sample dilates)
        self.smooth = self.O.materials.append(FrictMat(
            young=young(m["steel_shear_modulus_Pa"], m["steel_poisson"]), poisson=m["steel_poisson"],
            density=m["steel_density_kg_m3"], frictionAngle=0.0, label="smooth_steel"))
        self.r_min = m["psd_diameters_m"][0] / 2
        self.dt = safety * rayleigh_dt(
            self.r_min, m["particle_density_kg_m3"], m["shear_modulus_Pa"], m["poisson"])
        i_min = 0.4 * (4 / 3 * math.pi * self.r_min ** 3 * m["particle_density_kg_m3"]) * self.r_min ** 2
        self.krot = c["rolling_stiffness_factor"] * i_min / self.dt ** 2
        self.wall_ids: list[int] = []

    def pair(self, soil_soil: float, soil_steel: float, soil_smooth: float | None = None):
        s, t, u = self.soil, self.steel, self.smooth
        smooth = soil_steel if soil_smooth is None else soil_smooth
        return self.ns["MatchMaker"](matches=((s, s, soil_soil), (s, t, soil_steel), (t, t, soil_steel),
                                              (s, u, smooth), (t, u, smooth), (u, u, smooth)))

    def engines(self, extra=(), gravity=(0, 0, -9.81)):
        ns, c = self.ns, self.doc["contact"]
        gamma = JKR_TO_DMT * c["surface_energy_J_m2"] if c["adhesion"] else 0.0
        ip2 = ns["Ip2_FrictMat_FrictMat_MindlinPhys"](
            betan=self.pair(self.beta["restitution_soil"], self.beta["restitution_steel"]),
            betas=self.pair(self.beta["tangential_soil"], self.beta["tangential_steel"]),
            frictAngle=self.pair(math.atan(c["friction_soil"]), math.atan(c["friction_steel"]), 0.0),
            krot=self.krot, eta=c["rolling_soil"], gamma=gamma)
        self.law = ns["Law2_ScGeom_MindlinPhys_Mindlin"](includeMoment=True, includeAdhesion=bool(c["adhesion"]))
        ctl = self.doc["control"]
        if ctl["vtk_dir"]:  # ParaView files; the interaction recorder of this build needs multiblock
            os.makedirs(ctl["vtk_dir"], exist_ok=True)
            extra = [*extra, ns["VTKRecorder"](fileName=os.path.join(ctl["vtk_dir"], f"{self.doc['test']}-"),
                                               recorders=["spheres", "facets", "boxes", "velocity", "intr"],
                                               multiblock=True,
                                               iterPeriod=max(1, int(ctl["vtk_period_s"] / self.dt)))]
        self.O.engines = [
            ns["ForceResetter"](),
            ns["InsertionSortCollider"]([ns["Bo1_Sphere_Aabb"](), ns["Bo1_Facet_Aabb"](), ns["Bo1_Wall_Aabb"](),
                                         ns["Bo1_Box_Aabb"]()]),
            ns["InteractionLoop"](
                [ns["Ig2_Sphere_Sphere_ScGeom"](), ns["Ig2_Facet_Sphere_ScGeom"](), ns["Ig2_Wall_Sphere_ScGeom"](),
                 ns["Ig2_Box_Sphere_ScGeom"]()],
                [ip2], [self.law]),
            ns["PyRunner"](command="steel_rolling()", iterPeriod=5, label="steelRolling"),
            *extra,
            ns["NewtonIntegrator"](damping=0.0, gravity=gravity, label="newton"),
        ]
        self.O.dt = self.dt
        import builtins

        builtins.steel_rolling = self.steel_rolling  # PyRunner commands run in __main__/builtins scope

    def steel_rolling(self):
        """Rolling limit of every wall/box/facet contact: rolling_steel * r_sphere * Fn (none on smooth steel)."""
        eta_steel = self.doc["contact"]["rolling_steel"]
        B = self.O.bodies
        # the phase of the smooth walls' updates follows O.iter, which O.loadTmp restores: a run
        # that restarts from a saved state (each load of the shear test) repeats it exactly
        every_tenth = (self.O.iter // 5) % 10 == 0
        for wid in self.wall_ids:
            smooth = B[wid].material.id == self.smooth
            if smooth and not every_tenth:
                continue  # the shear rings' many facets: every 50 steps (this loop is Python)
            eta = 0.0 if smooth else eta_steel
            for i in B[wid].intrs():
                if not i.isReal:
                    continue
                other = i.id2 if i.id1 == wid else i.id1
                target = eta * B[other].shape.radius
                if i.phys.maxBendPl != target:
                    i.phys.maxBendPl = target

    def add_wall_bodies(self, ids):
        ids = list(ids) if hasattr(ids, "__iter__") else [ids]
        self.wall_ids.extend(ids)
        return ids

    def overlap_ratios(self) -> tuple[float, float]:
        """Largest and mean overlap of the real contacts, relative to the smaller radius."""
        worst, total, n = 0.0, 0.0, 0
        B = self.O.bodies
        for i in self.O.interactions:
            if not i.isReal:
                continue
            r = min(getattr(B[i.id1].shape, "radius", 1e9), getattr(B[i.id2].shape, "radius", 1e9))
            ratio = i.geom.penetrationDepth / r
            worst = max(worst, ratio)
            total += ratio
            n += 1
        return worst, (total / n if n else 0.0)


def advance(O, n: int) -> None:
    """n steps, synchronously: ``O.run(n, True)`` polls every 0.1 s, far slower in short chunks."""
    for _ in range(n):
        O.step()
        if n > 50000 and _ % 50000 == 49999:  # a long stretch: how far it has come
            print(f"  {_ + 1} of {n} steps ({100 * (_ + 1) / n:.0f} %), t = {O.time:.3f} s", file=sys.stderr,
                  flush=True)


def script_hash(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


def _atomic_write(path: str, text: str) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_series(path: str, series: dict[str, list]) -> None:
    cols = list(series)
    n = max((len(v) for v in series.values()), default=0)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in range(n):
            w.writerow([series[c][i] if i < len(series[c]) else "" for c in cols])
    os.replace(tmp, path)


def _finite(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list | tuple):
        return all(_finite(v) for v in obj)
    return True


def main(run, script_file: str) -> None:
    """Command-line entry of a test script: ``script.py PARAMS.json RESULT.json``.

    ``run(ns, doc)`` returns ``(metrics, series, warnings, extra)``; ``series`` maps a
    name to a dict of columns, written as RESULT.<name>.csv beside the result.
    Exit status: 0 ok, 1 failed run (result written), 2 bad parameter document.
    """
    if len(sys.argv) != 3:
        print(f"usage: {os.path.basename(script_file)} PARAMS.json RESULT.json", file=sys.stderr)
        sys.exit(2)
    pfile, rfile = sys.argv[1], sys.argv[2]
    t0 = time.time()
    result = {"status": "failed", "reason": "", "metrics": {}, "series": {}, "warnings": [], "steps": 0,
              "sim_time_s": 0.0, "wall_time_s": 0.0, "yade_version": None,
              "script": os.path.basename(script_file),
              "script_hash": script_hash([script_file, __file__, params.__file__]), "params": None}
    try:
        doc = params.load(pfile)
    except params.ParameterError as exc:
        print(f"bad parameter document: {exc}", file=sys.stderr)
        result["reason"] = f"bad parameter document: {exc}"
        result["wall_time_s"] = time.time() - t0
        _atomic_write(rfile, json.dumps(result, indent=2))
        sys.exit(2)
    result["params"] = doc
    code = 1
    ns = None
    try:
        ns = boot(doc["control"]["threads"])
        import yade.config

        result["yade_version"] = yade.config.version
        metrics, series, warnings, extra = run(ns, doc)
        result.update(extra)
        result["metrics"] = metrics
        result["warnings"] = warnings
        base = rfile[:-5] if rfile.endswith(".json") else rfile
        for name, cols in series.items():
            path = f"{base}.{name}.csv"
            write_series(path, cols)
            result["series"][name] = os.path.basename(path)
        if not _finite(metrics):
            result["reason"] = "a metric is NaN or infinite"
        else:
            result["status"] = "ok"
            code = 0
    except Exception as exc:  # a failed simulation is recorded, not dropped
        result["reason"] = f"{type(exc).__name__}: {exc}"
        traceback.print_exc()
    finally:
        if ns is not None and not result["steps"]:  # a script that rewinds the scene counts its own
            result["steps"] = int(ns["O"].iter)
            result["sim_time_s"] = float(ns["O"].time)
        result["wall_time_s"] = time.time() - t0
        _atomic_write(rfile, json.dumps(result, indent=2))
    sys.exit(code)
