"""One design point -> one YADE process -> one validated result.

:func:`build_params` writes the complete parameter document of a run (everything the
YADE script needs, nothing implicit) from the measured soil, the test's fidelity level,
a seed and the contact parameters; :func:`run` starts ``/usr/bin/python3
yade_scripts/<test>.py PARAMS.json RESULT.json`` with a timeout, keeps its log, and
returns a :class:`SimResult`. A crash, a timeout, a missing or malformed result, or a
NaN gives ``status == "failed"`` with the reason; nothing hangs and nothing is dropped.

Running YADE under Debian's plain Python opens no listening socket (the ``yade``
launcher opens a console on TCP 9000 and an XML-RPC server on 21000, on all interfaces).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from soilstudy import stiffness
from soilstudy.errors import ParameterError, did_you_mean
from soilstudy.measured import DEFAULT_DIR as MEASURED_DIR
from soilstudy.measured import load_soil

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "yade_scripts"
YADE_PYTHON = os.environ.get("SOILSTUDY_YADE_PYTHON", "/usr/bin/python3")
FILL_DIR_ENV = "SOILSTUDY_FILL_DIR"  # where a ridge keeps its fill for the other runs of its seed
TESTS = ("contact", "repose", "shear", "simple-shear", "ridge")


def load_script(name: str):
    """A module of ``yade_scripts/`` imported as plain Python (YADE itself is imported only inside
    the scripts' ``run`` functions): the parameter schema here, the stop rules in the tests."""
    spec = importlib.util.spec_from_file_location(f"soilstudy_yade_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


PARAMS = load_script("params")
PARAMS.ACTIVATION_RUNNER = True  # a document with bonds made under load is run by activated_bonds.py (``run``)
ACTIVATED = "activated_bonds"  # the script that runs a document with an ``activation`` section

# Particle solids density: quartz. The sample's bulk density (1655 kg/m3 measured) then
# fixes its porosity, 1 - 1655/2650 = 0.375; the shear cell is filled with the mass that
# gives the measured bulk density in the cell's volume.
PARTICLE_DENSITY = 2650.0

# The paper's steel (Q235, section 4.5.3) and fixed soil-steel values (section 4.2).
STEEL = {"steel_density_kg_m3": 7850.0, "steel_shear_modulus_Pa": 8.2e10, "steel_poisson": 0.28}
PAPER_CONTACT = {
    "restitution_soil": 0.596, "restitution_soil_tangential": 0.596, "friction_soil": 0.725,
    "rolling_soil": 0.162, "surface_energy_J_m2": 0.0, "adhesion": False,
    "restitution_steel": 0.60, "friction_steel": 0.38, "rolling_steel": 0.37,
    "rolling_stiffness_factor": 0.1,
}

# Fidelity levels. Sizes: the five sieve classes of Table 1 keep their mass fractions,
# their bounds mapped (log-linearly) onto [d_min, d_max]: a coarse-grained soil whose
# grading has the measured shape over a span a 2-core machine can afford.
# G: the particle shear modulus actually simulated (2.89e10 Pa measured; scaled down for
# a tractable time step, the scaling and its effect are measured by `make bench`). The contact
# test states its own; every other test's follows one rule, KAPPA below.
FIDELITY = {
    "contact": {
        "smoke": {"d": (0.005, 0.005), "G": 1e7, "safety": 0.2,
                  "geometry": {"sphere_diameter_m": 0.005, "drop_height_m": 0.05, "rolling_speed_m_s": 0.5},
                  "max_time": 5.0},
    },
    "repose": {
        "smoke": {"d": (0.004, 0.006), "safety": 0.25, "max_time": 3.0,
                  "geometry": {"funnel_top_diameter_m": 0.24, "funnel_outlet_diameter_m": 0.05,
                               "funnel_height_m": 0.10, "outlet_height_m": 0.04, "plate_diameter_m": 0.30,
                               "n_particles": 1000}},
        # the outlet stands above the top of the finished heap (6000 grains at 40 deg: 8 cm high;
        # with the outlet at 6 cm the heap reached it and 731 grains stayed in the funnel)
        "standard": {"d": (0.004, 0.006), "safety": 0.25, "max_time": 5.0,
                     "geometry": {"funnel_top_diameter_m": 0.24, "funnel_outlet_diameter_m": 0.05,
                                  "funnel_height_m": 0.10, "outlet_height_m": 0.10, "plate_diameter_m": 0.40,
                                  "n_particles": 6000}},
        "fine": {"d": (0.003, 0.0045), "safety": 0.25, "max_time": 6.0,
                 "geometry": {"funnel_top_diameter_m": 0.24, "funnel_outlet_diameter_m": 0.05,
                              "funnel_height_m": 0.10, "outlet_height_m": 0.11, "plate_diameter_m": 0.50,
                              "n_particles": 16000}},
    },
    "shear": {
        "smoke": {"d": (0.0035, 0.005), "safety": 0.25, "max_time": 2.0,
                  "geometry": {"box_diameter_m": 0.032, "sample_height_m": 0.020,
                               "normal_stresses_kPa": [100, 250, 400], "shear_displacement_m": 0.0012,
                               "shear_velocity_m_s": 0.06, "gap_m": 0.0005, "stop_after_peak_m": 0.0,
                               "n_particles": 0}},
        # smoke: a ring 6.4 grains across sheared 1.2 mm, too short for most peaks (stop_after_peak_m
        # = 0: the whole displacement): a first look at the pipeline, not at the soil
        # standard: the smoke grains, ten times stiffer (mean overlap 1-3 % instead of 3-5 %) and
        # sheared 6 mm at four loads, far enough to pass the peak (it came at 2.3-5.5 mm): a
        # cohesionless material then has a zero intercept (make bench, README "Cost and precision")
        "standard": {"d": (0.0035, 0.005), "safety": 0.25, "max_time": 3.0,
                     "geometry": {"box_diameter_m": 0.0618, "sample_height_m": 0.020,
                                  "normal_stresses_kPa": [100, 200, 300, 400], "shear_displacement_m": 0.006,
                                  "shear_velocity_m_s": 0.06, "gap_m": 0.0005, "stop_after_peak_m": 0.001,
                                  "n_particles": 0}},
        "fine": {"d": (0.0025, 0.0036), "safety": 0.25, "max_time": 4.0,
                 "geometry": {"box_diameter_m": 0.0618, "sample_height_m": 0.020,
                              "normal_stresses_kPa": [100, 200, 300, 400], "shear_displacement_m": 0.006,
                              "shear_velocity_m_s": 0.06, "gap_m": 0.0005, "stop_after_peak_m": 0.001,
                              "n_particles": 0}},
    },
    # the periodic cell: the soil without walls (yade_scripts/simple_shear.py); the grains and
    # stiffness of the ring's level, sheared at the inertial number 1e-3 of a quasi-static test
    "simple-shear": {
        "smoke": {"d": (0.0035, 0.005), "safety": 0.25, "max_time": 3.0,
                  "geometry": {"n_particles": 100, "normal_stresses_kPa": [100, 250, 400], "shear_strain": 0.1,
                               "inertial_number": 1e-3, "critical_state_from": 0.6, "prep_stress_kPa": 20.0}},
        # standard: the ring's grains and modulus; 500 grains sheared to gamma = 0.25 cost about what
        # the ring's 930 do (make bench --sizes measures the scatter and cost of the cell's size). At the
        # standard optimum, 1000 grains at 100 kPa peaked at tau/sigma 0.58 near gamma = 0.09 and were
        # still softening at 0.3 (0.46): the critical state is flagged where it is not reached
        "standard": {"d": (0.0035, 0.005), "safety": 0.25, "max_time": 3.0,
                     "geometry": {"n_particles": 500, "normal_stresses_kPa": [100, 200, 300, 400],
                                  "shear_strain": 0.25, "inertial_number": 1e-3, "critical_state_from": 0.6,
                                  "prep_stress_kPa": 20.0}},
    },
    "ridge": {
        "smoke": {"d": (0.05, 0.07), "safety": 0.25, "max_time": 3.0,
                  "geometry": {"top_width_m": 0.8, "bottom_width_m": 1.2, "height_m": 0.6, "length_m": 0.3,
                               "scraper_length_m": 1.4, "scraper_height_m": 0.6, "scraper_radius_m": 0.4,
                               "scraper_depth_m": 0.3, "scraper_inclination_deg": 45.0,
                               "speed_m_s": 5 / 3.6, "stations": 5, "anchored_base": False,
                               "anchored_ends": False, "periodic": False}},
        # standard: aggregates 3-4.5 cm (16 across the ridge's height, 21 across its top) over
        # 0.6 m of ridge, about 12 000 clumps; 2-3 cm over 1.2 m would be 80 000 clumps and,
        # by the smoke run's cost per clump-step, close to an hour of one core
        "standard": {"d": (0.03, 0.045), "safety": 0.25, "max_time": 4.0,
                     "geometry": {"top_width_m": 0.8, "bottom_width_m": 1.2, "height_m": 0.6, "length_m": 0.6,
                                  "scraper_length_m": 1.4, "scraper_height_m": 0.6, "scraper_radius_m": 0.4,
                                  "scraper_depth_m": 0.3, "scraper_inclination_deg": 45.0,
                                  "speed_m_s": 5 / 3.6, "stations": 5, "anchored_base": False,
                                  "anchored_ends": False, "periodic": False}},
    },
}
# One stiffness rule (soilstudy.stiffness): every test's G gives the same dimensionless stiffness
# kappa = (E / ((1 - nu^2) p))^(2/3) at its own largest stress p, so that the grains of the funnel,
# the shear tests and the ridge overlap alike and simulate one soil. At 153 the standard funnel
# keeps the G of 1e6 Pa it was measured at (10 G moved its angle by -1.0 deg against a seed sd of
# 1.8 deg, results/bench-convergence); the cells get 2.46e8 Pa at 400 kPa and the ridge 5.99e6 Pa.
KAPPA = {"smoke": 153.0, "standard": 153.0, "fine": 153.0}

for _t in ("contact", "simple-shear", "ridge"):
    FIDELITY[_t].setdefault("standard", FIDELITY[_t]["smoke"])
    FIDELITY[_t].setdefault("fine", FIDELITY[_t]["standard"])


# the Hertz-Mindlin soil of the paper: no bonds, no numerical damping (yade_scripts/bonds.py)
NO_BONDS = {"bond_strength_Pa": 0.0, "numerical_damping": 0.0}


def coarse_psd(d_min: float, d_max: float, measured_dir=MEASURED_DIR) -> tuple[list[float], list[float]]:
    """Table 1's cumulative mass curve with its class bounds mapped log-linearly onto [d_min, d_max]."""
    sizes, cum = load_soil(measured_dir).psd_cumulative()
    if d_min == d_max:
        return [d_min, d_min * (1 + 1e-9)], [0.0, 1.0]
    ls = np.log(sizes)
    mapped = np.exp(np.log(d_min) + (ls - ls[0]) / (ls[-1] - ls[0]) * (np.log(d_max) - np.log(d_min)))
    mapped[0], mapped[-1] = d_min, d_max  # exact ends (no 0.005000000000000002)
    return [float(v) for v in mapped], [float(v) for v in cum]


def short_keys() -> dict[str, tuple[str, str]]:
    """Unique key names across sections, for ``--set KEY=VALUE``; ambiguous ones need 'section.key'."""
    seen: dict[str, list[tuple[str, str]]] = {}
    for sec, k in sorted({(s, k) for t in TESTS for s, schema in PARAMS.test_sections(t).items() for k in schema}):
        seen.setdefault(k, []).append((sec, k))
    return {k: v[0] for k, v in seen.items() if len(v) == 1}


ALIASES = {"friction": "friction_soil", "rolling": "rolling_soil", "restitution": "restitution_soil",
           "surface_energy": "surface_energy_J_m2", "activation_Pa": "activation.stress_Pa"}


def apply_overrides(doc: dict, overrides: dict) -> dict:
    doc = copy.deepcopy(doc)
    short = short_keys()
    for key, value in overrides.items():
        key = ALIASES.get(key, key)
        if "." in key:
            sec, k = key.split(".", 1)
        elif key in short:
            sec, k = short[key]
        else:
            names = sorted(set(short) | set(ALIASES))
            raise ParameterError(f"unknown parameter {key!r}{did_you_mean(key, names)}; use section.key for one of: "
                                 + ", ".join(names))
        if sec in ("test", "fidelity", "seed"):
            doc[sec] = value
            continue
        if sec == "activation" and sec not in doc and doc.get("test") in PARAMS.ACTIVATION_TESTS:
            doc[sec] = {"stress_Pa": None, "period_steps": PARAMS.ACTIVATION_PERIOD_STEPS}  # bonds made under load
        if sec not in doc or not isinstance(doc[sec], dict) or k not in doc[sec]:
            known = doc[sec] if isinstance(doc.get(sec), dict) else doc
            raise ParameterError(f"unknown parameter {sec}.{k}{did_you_mean(k if sec in doc else sec, known)}")
        doc[sec][k] = value
        if (sec, k) == ("contact", "surface_energy_J_m2") and not {"adhesion", "contact.adhesion"} & set(overrides):
            doc[sec]["adhesion"] = float(value) > 0  # a surface energy means adhesion, unless told otherwise
    return doc


def build_params(test: str, fidelity: str = "smoke", seed: int = 0, contact: dict | None = None,
                 overrides: dict | None = None, measured_dir=MEASURED_DIR) -> dict:
    """The complete parameter document of one run; validated."""
    if test not in TESTS:
        raise ParameterError(f"test must be one of {', '.join(TESTS)}, not {test!r}")
    if fidelity not in FIDELITY[test]:
        raise ParameterError(f"fidelity must be one of {', '.join(FIDELITY[test])}, not {fidelity!r}")
    f = FIDELITY[test][fidelity]
    soil = load_soil(measured_dir)
    sizes, cum = coarse_psd(*f["d"], measured_dir=measured_dir)
    unknown = set(contact or {}) - set(PAPER_CONTACT)
    if unknown:
        raise ParameterError(f"unknown contact parameter(s) {', '.join(sorted(unknown))}; "
                             f"allowed: {', '.join(sorted(PAPER_CONTACT))}")
    doc = {
        "test": test, "fidelity": fidelity, "seed": int(seed),
        "material": {"particle_density_kg_m3": PARTICLE_DENSITY, "bulk_density_kg_m3": soil.bulk_density_kg_m3,
                     "shear_modulus_Pa": f.get("G"),  # None: by the rule, below
                     "poisson": soil.poisson_ratio, **STEEL, "psd_diameters_m": sizes, "psd_cumulative": cum},
        "contact": {**PAPER_CONTACT, **(contact or {})},
        "geometry": copy.deepcopy(f["geometry"]),
        "control": {"timestep_safety": f["safety"], "max_sim_time_s": f["max_time"], "settle_speed_m_s": 0.005,
                    "threads": 1, "vtk_dir": None, "vtk_period_s": 0.05},
    }
    if "bonds" in PARAMS.test_schema(test).SECTIONS:
        doc["bonds"] = dict(NO_BONDS)
    if test == "shear":
        doc["geometry"]["n_particles"] = 0  # 0: the cell is filled to the measured bulk density
        doc["geometry"]["gap_m"] = 0.9 * sizes[0]  # wide enough that no grain jams in it, too narrow to escape
    doc = apply_overrides(doc, overrides or {})
    m = doc["material"]
    if m["shear_modulus_Pa"] is None:  # not set: the rule's kappa at the test's own stress, as overridden
        m["shear_modulus_Pa"] = stiffness.shear_modulus(KAPPA[doc["fidelity"]], m["poisson"],
                                                        stiffness.confining_stress(doc))
    return validate(doc)


def validate(doc: dict) -> dict:
    try:
        return PARAMS.validate(doc)
    except PARAMS.ParameterError as exc:
        raise ParameterError(str(exc)) from None


def params_hash(doc: dict, scripts: Path = SCRIPTS) -> str:
    """The key of a run: its document, the version of the scripts it runs (``scripts``: these, or
    an older copy of them) and the package's version."""
    from soilstudy import __version__

    text = json.dumps(doc, sort_keys=True) + script_version(doc["test"], scripts, "activation" in doc) + __version__
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def script_version(test: str, scripts: Path = SCRIPTS, activated: bool = False) -> str:
    """Hash of the files a ``test`` run executes: its script, the modules of ``scripts`` it imports
    (and they import), and its schema; ``activated`` (bonds made under load), ``activated_bonds.py``
    first. A change elsewhere (another test's script or schema) leaves the version, and so the keys of
    the stored runs, of this test alone."""
    h = hashlib.sha256()
    for name in ([f"{ACTIVATED}.py"] if activated else []) + script_files(test, scripts):
        h.update((scripts / name).read_bytes())
    return h.hexdigest()[:16]


def script_files(test: str, scripts: Path = SCRIPTS) -> list[str]:
    """The files of ``script_version``, in a fixed order: the script, its local imports depth-first, the schema."""
    order: list[str] = []

    def visit(name: str):
        if name in order or not (scripts / name).exists():
            return
        order.append(name)
        for module in _imports((scripts / name).read_bytes()):
            visit(f"{module}.py")
    visit(f"{_script_name(test)}.py")
    schema = f"schema_{_script_stem(test)}.py"  # older scripts kept every schema in params.py
    return order + [schema] if (scripts / schema).exists() and schema not in order else order


@functools.lru_cache(maxsize=256)
def _imports(source: bytes) -> tuple[str, ...]:
    """The modules a script's ``import`` statements name, kept by the script's text: parsing the
    scripts again at every key took most of the key's time."""
    import ast

    return tuple(a.name for node in ast.walk(ast.parse(source)) if isinstance(node, ast.Import) for a in node.names)


def _script_stem(test: str) -> str:
    return test.replace("-", "_")


def _script_name(test: str) -> str:
    return "contact_check" if test == "contact" else _script_stem(test)


@dataclass
class SimResult:
    status: str
    reason: str
    metrics: dict
    warnings: list
    params: dict
    wall_time_s: float
    steps: int = 0
    sim_time_s: float = 0.0
    yade_version: str | None = None
    script_hash: str | None = None
    series: dict = field(default_factory=dict)
    run_dir: str | None = None
    log: str | None = None
    extra: dict = field(default_factory=dict)
    cpu_s: float | None = None  # the process's CPU time (simulate.run measures it; older runs lack it)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def yade_s(self) -> float:
        """The run's YADE time: its process's CPU time (one thread), or its wall time where that was not
        measured. A run slowed by other work on the machine, or stopped and resumed, keeps its CPU time;
        its wall time grows (a standard funnel of the rerun: 9025 s of wall time, 1201 s of CPU)."""
        return self.cpu_s if self.cpu_s is not None else self.wall_time_s

    def to_dict(self) -> dict:
        return dict(self.__dict__)


# the YADE process groups now running, so that an interrupted study can end them (they run in
# sessions of their own, out of reach of the terminal's Ctrl-C)
_LIVE: set[int] = set()
_LIVE_LOCK = threading.Lock()
# and each YADE process dies with the thread that started it, even when that one is killed
# outright (kill -9): util-linux's setpriv sets the parent-death signal before it starts YADE
_SETPRIV = shutil.which("setpriv")
_PDEATH = [_SETPRIV, "--pdeathsig", "KILL", "--"] if _SETPRIV else []
# set while a study stops: no new YADE process starts (checked under _LIVE_LOCK, so a run is
# either refused or registered in _LIVE before kill_running looks)
_STOPPING = threading.Event()
# set by a study's signal handler (Ctrl-C, kill, a closed terminal): the study's waits look at it
# twice a second, so that the stop holds even where the KeyboardInterrupt the handler raises is lost
# (Python drops an exception raised while a finaliser runs, printing "Exception ignored")
_INTERRUPTED = threading.Event()


def interrupt() -> None:
    _INTERRUPTED.set()


def clear_interrupt() -> None:
    _INTERRUPTED.clear()


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if a signal has asked the study to stop."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def stop_runs() -> int:
    """Start no more YADE processes (until ``allow_runs``) and kill the running ones; how many."""
    _STOPPING.set()
    return kill_running()


def allow_runs() -> None:
    _STOPPING.clear()


def kill_running() -> int:
    """Kill every YADE process this process has started and that is still running; how many."""
    with _LIVE_LOCK:
        pids = list(_LIVE)
    for pid in pids:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return len(pids)


def _failed(reason: str, doc: dict, t0: float, run_dir: Path, log: Path) -> SimResult:
    return SimResult("failed", reason, {}, [], doc, time.time() - t0, run_dir=str(run_dir), log=str(log))


def _finite(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return True


def run(test: str, params: dict | None = None, fidelity: str = "smoke", seed: int = 0,
        timeout: float = 3600.0, run_dir: str | Path | None = None, contact: dict | None = None,
        echo=None, fill_dir: str | Path | None = None) -> SimResult:
    """Run one simulation in its own YADE process and return its validated result.

    ``params`` is a complete document (validated here, before any process starts), or
    None to build one from ``test``, ``fidelity``, ``seed`` and ``contact``. With ``echo`` (a
    text stream) the script's progress lines are written to it as the run goes, each with the
    wall time since the start. With ``fill_dir`` a ridge keeps its fill there and takes it from there
    when another run of the same seed made it (``yade_scripts/ridge.py``, ``cached_fill``).
    """
    doc = validate(params) if params is not None else build_params(test, fidelity, seed, contact)
    if doc["test"] != test:
        raise ParameterError(f"the document is for test {doc['test']!r}, not {test!r}")
    # absolute: the process runs inside the run folder, where a relative path would not resolve
    run_dir = Path(run_dir).resolve() if run_dir else Path(tempfile.mkdtemp(prefix=f"soilstudy-{test}-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    pfile, rfile, log = run_dir / "params.json", run_dir / "result.json", run_dir / "yade.log"
    pfile.write_text(json.dumps(doc, indent=2))
    if rfile.exists():
        rfile.unlink()
    t0 = time.time()
    if not Path(YADE_PYTHON).exists():
        return _failed(f"{YADE_PYTHON} not found: install Debian's yade package", doc, t0, run_dir, log)
    env = {**os.environ, "OMP_NUM_THREADS": str(doc["control"]["threads"]), "PYTHONNOUSERSITE": "1"}
    env.pop("PYTHONPATH", None)
    env.pop(FILL_DIR_ENV, None)
    if fill_dir is not None:
        env[FILL_DIR_ENV] = str(Path(fill_dir).resolve())
    script = ACTIVATED if "activation" in doc else _script_name(test)  # the wrapper runs the test's own script
    cmd = _PDEATH + [YADE_PYTHON, str(SCRIPTS / f"{script}.py"), str(pfile), str(rfile)]
    with open(log, "w") as lf:
        with _LIVE_LOCK:
            if _STOPPING.is_set():
                return _failed("not started: the study was stopping", doc, t0, run_dir, log)
            proc = subprocess.Popen(cmd, stdout=lf, stderr=subprocess.STDOUT, env=env, cwd=run_dir,
                                    start_new_session=True)
            _LIVE.add(proc.pid)
        share_nice(proc.pid)
        done = threading.Event()
        relay = threading.Thread(target=_relay, args=(log, echo, done, t0), daemon=True) if echo else None
        if relay:
            relay.start()
        try:
            code, cpu_s = _wait(proc, timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return _failed(f"timeout after {timeout:g} s", doc, t0, run_dir, log)
        except BaseException:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise
        finally:
            done.set()
            if relay:
                relay.join()
            with _LIVE_LOCK:
                _LIVE.discard(proc.pid)
    if not rfile.exists():
        tail = log.read_text(errors="replace").strip().splitlines()[-1:] if log.exists() else []
        why = f"exit status {code}" if code >= 0 else f"killed by signal {-code}"
        return _failed(f"YADE process ended ({why}) without a result; last log line: "
                       f"{tail[0] if tail else '(empty)'}", doc, t0, run_dir, log)
    r = json.loads(rfile.read_text()) if rfile.exists() else None
    if isinstance(r, dict):  # the process time, which the script cannot measure of itself after it ends
        r["cpu_s"] = cpu_s
        tmp = rfile.with_suffix(".tmp")
        tmp.write_text(json.dumps(r))
        tmp.replace(rfile)
    return load_result(run_dir, doc, code)


# what Debian's python3 prints when YADE is imported: not the script's progress
_NOT_PROGRESS = ("Using python version",)


# "gamma 0.100 of 0.25", "sheared 1.20 of 6 mm", "t = 0.26 of at most 5 s", "12 of 100 steps"
_PROGRESS = re.compile(r"(?P<a>\d+(?:\.\d+)?) of (?P<most>at most )?(?P<b>\d+(?:\.\d+)?)")


class TimeLeft:
    """The time left in a stage of a run, from its progress lines: a stage is what a line says before its
    "A of B" (a load, the funnel's flow), timed from its first line at the rate seen since. A stress
    climbing to its goal is not a steady advance and gets no estimate."""

    def __init__(self):
        self.first: dict[str, tuple[float, float]] = {}

    def __call__(self, line: str, now: float) -> str:
        m = _PROGRESS.search(line)
        if not m or "stress" in line[:m.start()]:
            return ""
        a, b = float(m["a"]), float(m["b"])
        t0, a0 = self.first.setdefault(line[:m.start()].strip(), (now, a))
        if not (a0 < a < b and now > t0):
            return ""
        left = (b - a) * (now - t0) / (a - a0)
        return f" (~{left:.0f} s left{' at most' if m['most'] else ''})"


def _relay(log: Path, echo, done: threading.Event, t0: float) -> None:
    """Copy the lines the YADE process writes to ``log`` onto ``echo`` until ``done`` (then the rest),
    each with the run's wall time and, where it reports an advance, the time left in its stage."""
    left = TimeLeft()
    with open(log, errors="replace") as fh:
        partial = ""
        while True:
            finished = done.is_set()
            partial += fh.read()
            *lines, partial = partial.split("\n")
            for line in lines:
                if line.strip() and not line.startswith(_NOT_PROGRESS):
                    now = time.time() - t0
                    print(f"[{now:6.0f} s] {line}{left(line, now)}", file=echo, flush=True)
            if finished:
                return
            done.wait(0.5)


def share_nice(pid: int) -> None:
    """Give the run ``pid``, which is in a session of its own, this process's nice value. Linux's
    autogroup scheduler shares the CPU between sessions and weighs a session by its group's nice
    value, not its processes': without this a run started by ``nice soilstudy study`` competes as
    an equal with anything else on the machine. An unprivileged user may write one group's value
    in 0.1 s (the kernel answers EAGAIN before that): the write is tried again for up to 2 s. A
    machine without autogroups keeps the run as it is."""
    niceness = os.nice(0)
    if niceness == 0:
        return
    for _ in range(20):
        try:
            Path(f"/proc/{pid}/autogroup").write_text(str(niceness))
            return
        except BlockingIOError:  # another group's value was written less than 0.1 s ago
            time.sleep(0.1)
        except OSError:  # no autogroups, or the run has ended
            return


def _wait(proc: subprocess.Popen, timeout: float) -> tuple[int, float]:
    """Wait for ``proc`` (at most ``timeout`` s): its exit code and its CPU time (user and system, its
    threads included), from the kernel's accounting when it is reaped. The CPU time is the cost of a
    run on a shared machine; its wall time also counts the runs beside it."""
    end = time.time() + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, usage.ru_utime + usage.ru_stime
        if time.time() > end:
            raise subprocess.TimeoutExpired(proc.args, timeout)
        time.sleep(0.2)


def load_result(run_dir: str | Path, doc: dict | None = None, code: int = 0) -> SimResult:
    """The result stored in a run folder (``result.json`` beside ``params.json``)."""
    run_dir = Path(run_dir)
    rfile, log = run_dir / "result.json", run_dir / "yade.log"
    if doc is None:
        doc = json.loads((run_dir / "params.json").read_text())
    try:
        r = json.loads(rfile.read_text())
    except FileNotFoundError:
        return SimResult("failed", "no result file", {}, [], doc, 0.0, run_dir=str(run_dir), log=str(log))
    except json.JSONDecodeError as exc:
        return SimResult("failed", f"malformed result file ({exc})", {}, [], doc, 0.0, run_dir=str(run_dir),
                         log=str(log))
    status, reason = r.get("status", "failed"), r.get("reason", "")
    if status == "ok" and not _finite(r.get("metrics", {})):
        status, reason = "failed", "a metric is NaN or infinite"
    if status == "ok" and code != 0:
        status, reason = "failed", f"result says ok but the process exited with status {code}"
    known = {"status", "reason", "metrics", "warnings", "params", "wall_time_s", "steps", "sim_time_s",
             "yade_version", "script_hash", "series", "script", "cpu_s"}
    return SimResult(status, reason, r.get("metrics", {}), r.get("warnings", []), doc, r.get("wall_time_s", 0.0),
                     r.get("steps", 0), r.get("sim_time_s", 0.0), r.get("yade_version"), r.get("script_hash"),
                     {k: str(run_dir / v) for k, v in r.get("series", {}).items()}, str(run_dir), str(log),
                     {k: v for k, v in r.items() if k not in known}, r.get("cpu_s"))
