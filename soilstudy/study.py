"""The calibration study: targets -> screening -> path -> surface -> optimum -> confirmation
-> verification, every simulation stored under the study folder and reused.

Each design point is two simulations (the funnel and the shear cell); its responses are
the repose angle and the friction angle and cohesion of the Mohr-Coulomb fit across
the vertical loads. A run is stored in ``runs/<test>-<hash>/``, the hash taken over its
complete parameter document (script version, fidelity and seed included), so that a
second start, or a start after an interruption, reruns only what is missing. The
result file is written atomically by the YADE script: a run folder without one is
simply run again. A failed run is retried once with another seed; a point that fails
twice is reported missing, and the analysis goes on without it.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import (
    confirmation,
    convergence,
    desirability,
    doe,
    doe_route,
    extension,
    measured,
    mohr_coulomb,
    ridge_models,
    runstore,
    sequential_route,
    shear_bias,
    simulate,
)
from soilstudy.doe_route import LIMITS, RESPONSES, carry_forward, surface_space  # noqa: F401 (the study's names)
from soilstudy.errors import ConfigError, SoilstudyError, did_you_mean
from soilstudy.jsonio import jsonable
from soilstudy.points import Point, PointResult, Seeds

ROOT = Path(__file__).resolve().parent.parent
# factor name -> contact key of the parameter document
CONTACT_KEY = {"restitution_soil": "restitution_soil", "friction_soil": "friction_soil",
               "rolling_soil": "rolling_soil", "surface_energy": "surface_energy_J_m2",
               "restitution_steel": "restitution_steel", "friction_steel": "friction_steel",
               "rolling_steel": "rolling_steel"}
SECTIONS = {
    "factors": None,
    "study": {"name", "fidelity", "measured_dir", "workers", "timeout_s", "seed", "stop_after", "shear_test"},
    "screening": {"factors", "alpha", "max_factors", "fixed"},
    "path": {"steps", "step"},
    "surface": {"centre_points", "region"},
    "goals": set(RESPONSES),
    "confirmation": {"seeds", "ridge"},
    "overrides": {"repose", "shear", "simple-shear", "ridge"},  # optional: parameter overrides per test
    "extension": None,  # optional: the bonded soil (soilstudy.extension), checked there
    "shear_bias": None,  # optional: the split ring against the periodic cell (soilstudy.shear_bias)
    "convergence": None,  # optional: each test at 10 G and with smaller grains (soilstudy.convergence)
    # optional: the route (the paper's designs, or soilstudy.sequential), and how close the posterior
    # predictive must come to each target
    "calibration": {"method", "tolerance", "factors", "budget", "batch", "replicates", "start"},
}
OPTIONAL = {"overrides", "extension", "shear_bias", "calibration", "convergence"}
METHODS = ("doe", "sequential")
# the default tolerances: about the lab's own 95 % half-widths of the angles (0.4 deg) and the cohesion
# (2.5 kPa), widened to what an engineer reads off a heap or an envelope
TOLERANCE = {"repose_angle_deg": 1.0, "friction_angle_deg": 1.0, "cohesion_kPa": 3.0}
STAGES = ("screening", "path", "surface", "confirmation", "ridge", "extension")
# the virtual shear tests a study can calibrate on: the paper's split ring, or the soil alone in a
# periodic cell (yade_scripts/simple_shear.py)
SHEAR_TESTS = ("shear", "simple-shear")


@dataclass
class StudyConfig:
    path: Path
    name: str
    fidelity: str
    measured_dir: Path
    workers: int
    timeout_s: float
    seed: int
    space: doe.FactorSpace
    screen_factors: list[str]
    alpha: float
    max_factors: int
    fixed: dict[str, float]
    path_steps: int
    path_step: float
    centre_points: int
    region: str
    goals: dict[str, tuple[float, float]]
    confirm_seeds: int
    ridge: bool
    overrides: dict = field(default_factory=dict)
    extension: extension.ExtensionConfig | None = None
    stop_after: str = "extension"
    targets: dict = field(default_factory=dict)
    shear_test: str = "shear"
    shear_bias: shear_bias.BiasConfig | None = None
    convergence: convergence.ConvergenceConfig | None = None
    at_fidelity: dict = field(default_factory=dict)  # the sections the fidelity's own table changed
    # how close a calibration's simulated mean response must come to each target (soilstudy.posterior)
    tolerance: dict = field(default_factory=lambda: dict(TOLERANCE))
    method: str = "doe"  # the calibration's route: "doe" (screening, path, surface) or "sequential"
    sequential: dict = field(default_factory=dict)  # the sequential route's factors, budget, batch, replicates, start


def _need(table, key, where, kind=(int, float)):
    if key not in table:
        raise ConfigError(f"{where}: '{key}' is missing")
    v = table[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(v, kinds) or (isinstance(v, bool) and bool not in kinds):
        raise ConfigError(f"{where}: {key} = {v!r} should be {' or '.join(k.__name__ for k in kinds)}")
    return v


def read_toml(path: Path) -> dict:
    """A TOML file as a table. Read as UTF-8 with an optional byte-order mark ("utf-8-sig"): editors on
    Windows save one, and tomllib rejects it as an invalid statement at line 1."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc}); save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def at_fidelity(raw: dict, fidelity: str | None, path: Path) -> tuple[dict, dict]:
    """The config as it stands at the study's fidelity, and the table that changed it.

    A top-level table named after a fidelity (``[smoke]``, ``[standard]``, ``[fine]``) holds sections
    that replace the config's at that fidelity: a table's keys replace the section's keys, ``false``
    leaves an optional section out. The others are dropped."""
    raw = dict(raw)
    tables = {f: raw.pop(f) for f in simulate.PARAMS.FIDELITIES if f in raw}
    st = raw.get("study", {})
    fid = fidelity or (st.get("fidelity") if isinstance(st, dict) else None)
    edits = tables.get(fid, {})
    if not isinstance(edits, dict):
        raise ConfigError(f"{path}: [{fid}] must be a table of sections")
    for sec, value in edits.items():
        where = f"{path}: [{fid}] {sec}"
        if sec not in SECTIONS or sec in ("factors", "study"):
            allowed = ", ".join(s for s in SECTIONS if s not in ("factors", "study"))
            raise ConfigError(f"{where}: not a section a fidelity can change; use one of {allowed}")
        if value is False:
            if sec not in OPTIONAL:
                raise ConfigError(f"{where} = false: only an optional section ({', '.join(sorted(OPTIONAL))}) "
                                  "can be left out")
            raw.pop(sec, None)
        elif isinstance(value, dict):
            if sec not in raw and sec not in OPTIONAL:
                raise ConfigError(f"{where}: the section it changes is missing")
            raw[sec] = {**raw.get(sec, {}), **value}
        else:
            raise ConfigError(f"{where} = {value!r}: give a table of its keys, or false to leave it out")
    return raw, edits


def load_config(path: str | Path = ROOT / "study.toml", fidelity: str | None = None,
                name: str | None = None) -> StudyConfig:
    """Read and check a study config. Fails on the first problem, before any simulation."""
    path = Path(path)
    raw, edits = at_fidelity(read_toml(path), fidelity, path)
    unknown = set(raw) - set(SECTIONS)
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}{did_you_mean(unknown, SECTIONS)}; "
                          f"allowed: {', '.join(SECTIONS)}")
    for sec, keys in SECTIONS.items():
        if sec not in raw and sec in OPTIONAL:
            continue
        if sec not in raw:
            raise ConfigError(f"{path}: section [{sec}] is missing")
        if keys is not None:
            extra = set(raw[sec]) - keys
            if extra:
                raise ConfigError(f"{path}: [{sec}] has unknown key(s) {', '.join(sorted(extra))}"
                                  f"{did_you_mean(extra, keys)}; allowed: {', '.join(sorted(keys))}")
    space = doe.factor_space_from_mapping(raw["factors"], str(path))
    for f in space.factors:
        if f.name not in CONTACT_KEY:
            raise ConfigError(f"{path}: factor {f.name!r} is not a contact parameter; use one of "
                              + ", ".join(CONTACT_KEY))
        lo, hi = LIMITS[f.name]
        if f.low < lo or f.high > hi:
            raise ConfigError(f"{path}: factor {f.name!r} range [{f.low}, {f.high}] leaves its physical "
                              f"limits [{lo}, {hi}]")
    st, sc, pa, su, go, co = (raw[k] for k in ("study", "screening", "path", "surface", "goals", "confirmation"))
    fid = fidelity or _need(st, "fidelity", f"{path} [study]", str)
    if fid not in simulate.PARAMS.FIDELITIES:
        raise ConfigError(f"{path}: fidelity {fid!r} is not one of smoke, standard, fine")
    mdir = Path(_need(st, "measured_dir", f"{path} [study]", str))
    mdir = mdir if mdir.is_absolute() else (path.parent / mdir)
    for fname in ("soil.csv", "particle_size.csv", "direct_shear.csv", "repose.csv", "ridge.csv"):
        if not (mdir / fname).exists():
            raise ConfigError(f"{path}: measured data file {mdir / fname} is missing")
    factors = _need(sc, "factors", f"{path} [screening]", list)
    for f in factors:
        space[f]
    fixed = _need(sc, "fixed", f"{path} [screening]", dict)
    for k, v in fixed.items():
        if k not in CONTACT_KEY:
            raise ConfigError(f"{path}: [screening] fixed value for unknown parameter {k!r}")
        lo, hi = LIMITS[k]
        if not isinstance(v, int | float) or not lo <= v <= hi:
            raise ConfigError(f"{path}: [screening] fixed {k} = {v!r} is outside [{lo}, {hi}]")
    missing_fixed = [f for f in factors if f not in fixed]
    if missing_fixed:
        raise ConfigError(f"{path}: [screening] fixed needs a value for every screened factor (used when it "
                          f"is not carried forward); missing: {', '.join(missing_fixed)}")
    alpha = _need(sc, "alpha", f"{path} [screening]")
    if not 0 < alpha < 0.5:
        raise ConfigError(f"{path}: [screening] alpha must lie between 0 and 0.5")
    max_factors = _need(sc, "max_factors", f"{path} [screening]", int)
    if max_factors < 1:
        raise ConfigError(f"{path}: [screening] max_factors must be at least 1")
    goals = {}
    physics = {"repose_angle_deg": (0, 90), "friction_angle_deg": (0, 90), "cohesion_kPa": (0, 1e4)}
    for r in RESPONSES:
        g = go[r]
        unknown = set(g) - {"low", "high"}
        if unknown or "low" not in g or "high" not in g:
            raise ConfigError(f"{path}: [goals] {r} needs exactly low and high")
        lo, hi = float(g["low"]), float(g["high"])
        plo, phi = physics[r]
        if not plo <= lo < hi <= phi:
            raise ConfigError(f"{path}: [goals] {r} limits [{lo}, {hi}] must satisfy {plo} <= low < high <= {phi}")
        goals[r] = (lo, hi)
    cfg = StudyConfig(
        path=path, name=name or _need(st, "name", f"{path} [study]", str), fidelity=fid, measured_dir=mdir,
        workers=int(_need(st, "workers", f"{path} [study]", int)), timeout_s=float(_need(st, "timeout_s", f"{path} [study]")),
        seed=int(_need(st, "seed", f"{path} [study]", int)), space=space, screen_factors=list(factors), alpha=float(alpha),
        max_factors=int(max_factors), fixed={k: float(v) for k, v in fixed.items()}, path_steps=int(_need(pa, "steps", f"{path} [path]", int)),
        path_step=float(_need(pa, "step", f"{path} [path]")),
        centre_points=int(_need(su, "centre_points", f"{path} [surface]", int)),
        region=_need(su, "region", f"{path} [surface]", str), goals=goals,
        confirm_seeds=int(_need(co, "seeds", f"{path} [confirmation]", int)),
        ridge=bool(_need(co, "ridge", f"{path} [confirmation]", bool)))
    if cfg.workers < 1 or cfg.path_steps < 1 or cfg.centre_points < 1 or cfg.confirm_seeds < 1:
        raise ConfigError(f"{path}: workers, path steps, centre points and confirmation seeds must be at least 1")
    if cfg.region not in ("cube", "sphere"):
        raise ConfigError(f"{path}: [surface] region must be 'cube' or 'sphere'")
    if not 0 < cfg.path_step <= 2:
        raise ConfigError(f"{path}: [path] step must lie in (0, 2] coded units")
    cfg.at_fidelity = edits
    cfg.shear_test = st.get("shear_test", "shear")
    if cfg.shear_test not in SHEAR_TESTS:
        raise ConfigError(f"{path}: [study] shear_test = {cfg.shear_test!r} is not one of {', '.join(SHEAR_TESTS)}")
    if "extension" in raw:
        cfg.extension = extension.parse(raw["extension"], str(path))
    if "shear_bias" in raw:
        cfg.shear_bias = shear_bias.parse(raw["shear_bias"], str(path))
    if "convergence" in raw:
        conv = dict(raw["convergence"])
        conv.setdefault("tests", ["repose", cfg.shear_test])
        cfg.convergence = convergence.parse(conv, str(path), ("repose", "shear", "simple-shear", "ridge"))
    cal = raw.get("calibration", {})
    for r, v in cal.get("tolerance", {}).items():
        if r not in RESPONSES:
            raise ConfigError(f"{path}: [calibration] tolerance for unknown response {r!r}; use {', '.join(RESPONSES)}")
        if not isinstance(v, int | float) or not v > 0:
            raise ConfigError(f"{path}: [calibration] tolerance {r} = {v!r} must be a positive number")
        cfg.tolerance[r] = float(v)
    cfg.method = cal.get("method", "doe")
    if cfg.method not in METHODS:
        raise ConfigError(f"{path}: [calibration] method = {cfg.method!r} is not one of {', '.join(METHODS)}")
    seq = {"factors": cal.get("factors", list(cfg.space.names)), "budget": cal.get("budget", 24),
           "batch": cal.get("batch", cfg.workers), "replicates": cal.get("replicates", 4), "start": cal.get("start")}
    for f in seq["factors"]:
        if f not in cfg.space.names:
            raise ConfigError(f"{path}: [calibration] factors: {f!r} is not a factor; use one of {', '.join(cfg.space.names)}")
    for k in ("budget", "batch", "replicates", "start"):
        if seq[k] is not None and (not isinstance(seq[k], int) or isinstance(seq[k], bool) or seq[k] < 0):
            raise ConfigError(f"{path}: [calibration] {k} = {seq[k]!r} must be a whole number of runs, 0 or more")
    if seq["replicates"] < 2 or seq["batch"] < 1:
        raise ConfigError(f"{path}: [calibration] needs at least 2 replicates (they measure the seed scatter) "
                          "and a batch of at least 1")
    cfg.sequential = seq
    cfg.stop_after = st.get("stop_after", "extension")
    if cfg.stop_after not in STAGES:
        raise ConfigError(f"{path}: [study] stop_after must be one of {', '.join(STAGES)}")
    cfg.overrides = {t: dict(v) for t, v in raw.get("overrides", {}).items()}
    for t, ov in cfg.overrides.items():
        try:  # every override must name a real parameter with a valid value
            simulate.build_params(t, fid, cfg.seed, overrides=ov, measured_dir=mdir)
        except SoilstudyError as exc:
            raise ConfigError(f"{path}: [overrides] {t}: {exc}") from None
    ridge = cfg.extension.ridge if cfg.extension is not None else None
    if ridge is not None:  # the ridge models' documents, checked now rather than after hours of runs
        levels = [ridge.fidelity or fid] + ([ridge.check["fidelity"]] if ridge.check else [])
        try:
            docs = [simulate.build_params("ridge", level, cfg.seed, measured_dir=mdir, overrides={
                **cfg.overrides.get("ridge", {}), **ridge_models.overrides(
                    ridge, 1e6, cfg.extension.numerical_damping, cfg.extension.anchored_base)}) for level in levels]
        except SoilstudyError as exc:
            raise ConfigError(f"{path}: [extension] ridge: {exc}") from None
        sizes = [d["material"]["psd_diameters_m"][-1] for d in docs]
        if len(sizes) == 2 and not sizes[1] < sizes[0]:
            raise ConfigError(f"{path}: [extension] ridge.check.fidelity = {levels[1]!r} gives aggregates up to "
                              f"{sizes[1]:g} m, the stage's {levels[0]!r} up to {sizes[0]:g} m: name a level with "
                              "finer aggregates")
    cfg.targets = measured.targets(mdir)  # loads and checks the lab data now
    for r, t in cfg.targets.items():
        lo, hi = goals[r]
        if not lo < t.value < hi:
            raise ConfigError(f"{path}: the measured {r} ({t.value:.2f}) lies outside its goal limits [{lo}, {hi}]")
    return cfg


# ------------------------------------------------------------------------------------ runs

class Progress:
    def __init__(self, folder: Path, workers: int = 1, stream=sys.stderr):
        self.folder, self.workers, self.stream, self.t0 = folder, max(1, workers), stream, time.time()
        self.stage, self.done, self.total, self.failed, self.durations = "", 0, 0, 0, []

    def start(self, stage: str, total: int):
        self.stage, self.done, self.total = stage, 0, total
        self.show()

    def tick(self, seconds: float | None, ok: bool):
        """One run done: executed in ``seconds``, or None for one found in the folder (not timed)."""
        self.done += 1
        self.failed += 0 if ok else 1
        if seconds is not None:
            self.durations.append(seconds)
        self.show()

    def show(self):
        elapsed = time.time() - self.t0
        # runs in flight share the workers: the mean run time of this study so far, per worker
        mean = np.mean(self.durations) if self.durations else float("nan")
        left = math.ceil((self.total - self.done) / self.workers) * mean
        # before the first executed run of the study there is no run time to go by
        eta = "unknown" if math.isnan(left) else f"~{left / 60:.1f} min"
        msg = (f"[{self.stage}] {self.done}/{self.total} runs, {self.failed} failed, "
               f"elapsed {elapsed / 60:.1f} min, stage time left {eta} ({self.workers} workers)")
        print(msg, file=self.stream, flush=True)
        # strict JSON for other tools: an unknown time left is null, not NaN
        (self.folder / "progress.json").write_text(json.dumps(jsonable(
            {"stage": self.stage, "done": self.done, "total": self.total, "failed": self.failed,
             "elapsed_s": elapsed, "stage_left_s": left}), allow_nan=False))


class Runner:
    """Runs simulations (cached by parameter hash) on local processes or a Dask cluster."""

    def __init__(self, cfg: StudyConfig, folder: Path, scheduler: str | None = None, client=None):
        self.cfg, self.folder = cfg, folder
        self.runs_dir = folder / "runs"
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.store = runstore.RunStore(self.runs_dir)
        self.client = client
        self._pool: ThreadPoolExecutor | None = None  # local workers, kept across the stages
        self._inflight: dict[Path, object] = {}  # run folder -> future of a run not yet collected
        if scheduler and client is None:
            from distributed import Client

            self.client = Client(scheduler)
        self.progress = Progress(folder, cfg.workers)
        self.reused = 0
        self.executed = 0
        self.yade_seconds = 0.0  # YADE time of the runs this start executed (their CPU time: SimResult.yade_s)
        self.process_seconds = 0.0  # and their processes' wall time, which the speed-up is counted in
        self.execute_seconds = 0.0  # wall time with simulations in flight (the rest is the pipeline's own)
        self.stage_runs: dict[str, dict] = {}  # stage -> runs used and their YADE time, whichever start ran them
        self.warnings: list[dict] = []  # one row per warning of a run the analysis used
        # every start of the study in this folder, kept up to date as runs finish (a study that
        # was stopped and started again costs the sum of its starts)
        self.starts_file = folder / "starts.json"
        try:
            self.starts = json.loads(self.starts_file.read_text())
            assert isinstance(self.starts, list)
        except (FileNotFoundError, ValueError, AssertionError):
            self.starts = []
        self.t0 = time.time()
        self.starts.append({"started": time.strftime("%Y-%m-%d %H:%M:%S %z", time.localtime(self.t0)),
                            "wall_s": 0.0, "executed": 0, "yade_s": 0.0, "yade_wall_s": 0.0})
        self.save_starts()

    def save_starts(self):
        self.starts[-1].update(wall_s=time.time() - self.t0, executed=self.executed, yade_s=self.yade_seconds,
                               yade_wall_s=self.process_seconds)
        tmp = self.starts_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.starts, indent=1))
        os.replace(tmp, self.starts_file)

    def doc(self, test: str, contact: dict, seed: int, extra: dict | None = None, fidelity: str | None = None) -> dict:
        """The document of one run: the study's fidelity (or ``fidelity``), its overrides for ``test``, then ``extra``."""
        c = dict(contact)
        if "restitution_soil" in c:
            c["restitution_soil_tangential"] = c["restitution_soil"]
        if c.get("surface_energy_J_m2", 0) > 0:
            c["adhesion"] = True
        return simulate.build_params(test, fidelity or self.cfg.fidelity, seed, contact=c, measured_dir=self.cfg.measured_dir,
                                     overrides={**self.cfg.overrides.get(test, {}), **(extra or {})})

    def _run_dir(self, doc) -> Path:
        return self.store.folder(doc)

    def cached(self, doc) -> simulate.SimResult | None:
        d = self._run_dir(doc)
        if (d / "result.json").exists():
            return simulate.load_result(d, doc)
        return None

    def _execute(self, docs: list[dict], stage: str) -> list[simulate.SimResult]:
        """The runs of ``docs`` (found in the folder or executed), counted under ``stage``."""
        t0 = time.time()
        try:
            out = self._execute_all(docs)
        finally:
            self.execute_seconds += time.time() - t0
        used = self.stage_runs.setdefault(stage, {"runs": 0, "yade_s": 0.0})
        used["runs"] += len(out)
        used["yade_s"] += sum(r.yade_s for r in out)
        return out

    def ahead(self, docs: list[dict]):
        """Start the runs of ``docs`` now, for a later stage to collect (``_execute`` finds them in
        flight by their folder), so that no worker waits while a stage waits for its last run."""
        for doc in docs:
            key = self._run_dir(doc)
            if key not in self._inflight and self.cached(doc) is None:
                self._inflight[key] = self._submit(doc)

    def _submit(self, doc: dict):
        run_dir = self._run_dir(doc)
        if self.client is not None:
            return self.client.submit(simulate.run, doc["test"], doc, timeout=self.cfg.timeout_s,
                                      run_dir=str(run_dir), pure=False, fill_dir=str(self.fill_dir))
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.cfg.workers)
        return self._pool.submit(simulate.run, doc["test"], doc, timeout=self.cfg.timeout_s, run_dir=run_dir,
                                 fill_dir=self.fill_dir)

    @property
    def fill_dir(self) -> Path:
        """Where the study's ridges keep their fills, one per seed and document (not committed)."""
        return self.folder / "fills"

    def _completed(self, futures: list):
        """The futures as they finish; a signal's stop is looked at twice a second."""
        simulate.check_interrupt()
        if self.client is not None:
            from distributed import as_completed

            for f in as_completed(futures):
                simulate.check_interrupt()
                yield f
            return
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            simulate.check_interrupt()
            yield from done

    def _execute_all(self, docs: list[dict]) -> list[simulate.SimResult]:
        simulate.check_interrupt()
        out: list = [None] * len(docs)
        waiting: dict = {}  # future -> (its folder, the indices of docs it answers)
        for k, doc in enumerate(docs):
            key = self._run_dir(doc)
            hit = None if key in self._inflight else self.cached(doc)  # a run started ahead is counted as run
            if hit is not None:
                out[k] = hit
                self.reused += 1
                self.progress.tick(None, hit.ok)
                continue
            if key not in self._inflight:
                self._inflight[key] = self._submit(doc)
            waiting.setdefault(self._inflight[key], (key, []))[1].append(k)
        try:
            for f in self._completed(list(waiting)):
                key, ks = waiting[f]
                res = f.result()
                del self._inflight[key]
                for k in ks:
                    out[k] = res
                self._account(res)
        except BaseException:  # Ctrl-C, a signal: start nothing more, end the running YADE processes
            self.stop()
            raise
        return out

    def stop(self):
        """End the runs in flight (those started ahead too) and start no more."""
        if self._pool is not None:
            simulate.stop_runs()  # a worker about to start its process now does not start it
            self._pool.shutdown(wait=True, cancel_futures=True)  # quick: the killed runs return at once
            simulate.allow_runs()
            self._pool = None
        elif self.client is not None and self._inflight:
            self.client.cancel(list(self._inflight.values()))
        self._inflight.clear()

    def close(self):
        """The study is over: runs started ahead that no stage collected (it failed first) are ended."""
        if self._inflight:
            self.stop()
        elif self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def accounts(self) -> dict:
        """What this start ran and reused, and the time: ``yade_s`` the CPU time of the runs it executed,
        ``used_yade_s`` that of every run the stages used (whichever start ran it: the study's cost),
        ``parallel_speedup`` the runs' process wall time over the time runs were in flight (how many
        ran at once; None when nothing ran)."""
        return {"reused": self.reused, "executed": self.executed, "yade_s": self.yade_seconds,
                "yade_wall_s": self.process_seconds, "simulating_wall_s": self.execute_seconds,
                "used_yade_s": sum(v["yade_s"] for v in self.stage_runs.values()),
                "parallel_speedup": self.process_seconds / self.execute_seconds
                if self.executed and self.execute_seconds > 0 else None, "stage_runs": self.stage_runs}

    def _account(self, res):
        self.executed += 1
        self.yade_seconds += res.yade_s
        self.process_seconds += res.wall_time_s
        self.progress.tick(res.wall_time_s, res.ok)
        self.save_starts()

    def docs(self, points: Sequence[Point], tests: Sequence[str] | None = None) -> list[dict]:
        """The parameter documents of ``points``: each point's ``tests`` in turn (the funnel and the
        study's shear test by default)."""
        tests = ("repose", self.cfg.shear_test) if tests is None else tests
        return [self.doc(t, p.contact, p.seed, p.extra) for p in points for t in tests]

    def results(self, stage: str, docs: list[dict]) -> list[simulate.SimResult]:
        """The runs of ``docs`` (stored or executed), counted under ``stage``, in order."""
        self.progress.start(stage, len(docs))
        return self._execute(docs, stage)

    def collect(self, doc: dict, stage: str, label: str) -> simulate.SimResult:
        """The one run of ``doc`` (started ahead or not) as the whole of ``stage``, its warnings noted."""
        self.progress.start(stage, 1)
        r = self._execute([doc], stage)[0]
        self.note_warnings(stage, label, doc["test"], r)
        return r

    def evaluate(self, stage: str, points: Sequence[Point], tests: Sequence[str] | None = None) -> list[PointResult]:
        """Responses of each point; a failed run is retried once with another seed."""
        tests = ("repose", self.cfg.shear_test) if tests is None else tuple(tests)
        self.progress.start(stage, len(points) * len(tests))
        results = self._execute(self.docs(points, tests), stage)
        by_point = [dict(zip(tests, results[i * len(tests):(i + 1) * len(tests)], strict=True))
                    for i in range(len(points))]
        retry = [(i, t) for i, runs in enumerate(by_point) for t, r in runs.items() if not r.ok]
        attempts = {i: 1 for i in range(len(points))}
        if retry:
            self.progress.start(f"{stage} (retries)", len(retry))
            rdocs = [self.doc(t, points[i].contact, points[i].seed + 100_000, points[i].extra) for i, t in retry]
            for (i, t), r in zip(retry, self._execute(rdocs, stage), strict=True):
                by_point[i][f"{t}_first_failure"] = by_point[i][t]
                by_point[i][t] = r
                attempts[i] = 2
        for p, runs in zip(points, by_point, strict=True):
            for t in tests:
                self.note_warnings(stage, p.label, t, runs[t])
        return [self._responses(p, runs, attempts[i]) for i, (p, runs) in enumerate(zip(points, by_point, strict=True))]

    def note_warnings(self, stage: str, label: str, test: str, r: simulate.SimResult):
        run = os.path.relpath(r.run_dir, self.folder) if r.run_dir else ""
        self.warnings += [{"stage": stage, "point": label, "test": test, "seed": r.params.get("seed"), "run": run,
                           "warning": w} for w in r.warnings]

    def _responses(self, point: Point, runs: dict, attempts: int) -> PointResult:
        resp = {r: float("nan") for r in RESPONSES}
        missing = []
        rep = runs.get("repose")
        if rep is not None:
            if rep.ok:
                resp["repose_angle_deg"] = rep.metrics["repose_angle_deg"]
            else:
                missing.append(f"repose: {rep.reason}")
        sh = runs.get(self.cfg.shear_test)
        if sh is not None:
            if sh.ok:
                fit = mohr_coulomb.fit(sh.metrics["normal_stress_kPa"], sh.metrics["peak_shear_stress_kPa"])
                resp["friction_angle_deg"] = fit.friction_angle_deg
                resp["cohesion_kPa"] = fit.cohesion_kPa
            else:
                missing.append(f"shear: {sh.reason}")
        return PointResult(point, resp, runs, missing, attempts)


# ------------------------------------------------------------------------------------ stages

def _contact(cfg: StudyConfig, natural: dict) -> dict:
    c = {CONTACT_KEY[k]: float(v) for k, v in cfg.fixed.items()}
    c.update({CONTACT_KEY[k]: float(v) for k, v in natural.items()})
    return c


@dataclass
class StudyResult:
    cfg: StudyConfig
    folder: Path
    tables: dict = field(default_factory=dict)
    screening: dict = field(default_factory=dict)
    significant: list = field(default_factory=list)
    path_choice: int | None = None
    surface_space: doe.FactorSpace | None = None
    fits: dict = field(default_factory=dict)
    weak: list = field(default_factory=list)  # responses whose model predicts no better than the mean (rsm.weak_models)
    optimum: desirability.Optimum | None = None
    paper_optimum: desirability.Optimum | None = None
    confirmation: dict = field(default_factory=dict)
    ridge: dict = field(default_factory=dict)
    extension: dict = field(default_factory=dict)
    shear_bias: dict = field(default_factory=dict)
    convergence: object = None  # soilstudy.convergence.Convergence
    # the posterior over the surface's factors from its fitted surfaces (soilstudy.posterior), by goal set
    posterior: dict = field(default_factory=dict)
    missing: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    runner_stats: dict = field(default_factory=dict)


def run_study(cfg: StudyConfig, folder: str | Path | None = None, scheduler: str | None = None, client=None,
              log: Callable[[str], None] | None = None) -> StudyResult:
    folder = Path(folder or ROOT / "results" / cfg.name)
    folder.mkdir(parents=True, exist_ok=True)
    lock = open(folder / ".lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SoilstudyError(f"another study is writing to {folder}; wait for it or choose another name") from None
    lock.write(str(os.getpid()))
    lock.flush()
    try:
        runner = Runner(cfg, folder, scheduler, client)
        try:
            return _run_sequential(cfg, folder, runner) if cfg.method == "sequential" else _run(cfg, folder, runner)
        finally:
            runner.close()
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def _run(cfg: StudyConfig, folder: Path, runner: Runner) -> StudyResult:
    res = StudyResult(cfg, folder)
    next_seed = Seeds(cfg.seed)

    def stage(name):
        res.timings[name] = time.time()

    def contact_of(natural):
        return _contact(cfg, natural)

    # 2-5. the paper's route (soilstudy.doe_route): each stage returns its result, kept in ``res``
    stage("screening")
    sc = doe_route.screen(cfg, runner, next_seed, contact_of)
    res.tables["plackett_burman"], res.screening, res.significant = sc.table, sc.screens, sc.significant
    res.notes += sc.notes
    res.missing += sc.missing
    if cfg.stop_after == "screening":
        return _finish(res, runner)
    stage("path")
    pa = doe_route.path(cfg, runner, next_seed, contact_of, sc)
    res.tables["path"], res.path_choice = pa.table, pa.choice
    res.notes += pa.notes
    if cfg.stop_after == "path":
        return _finish(res, runner)
    sspace2 = doe_route.surface_space(sc.space, sc.significant, pa.centre, cfg.path_step)
    res.surface_space = sspace2
    stage("surface")
    su = doe_route.surface(cfg, runner, next_seed, contact_of, sspace2)
    res.tables["surface"], res.fits, res.optimum, res.paper_optimum = su.table, su.fits, su.optimum, su.paper_optimum
    res.weak, res.posterior = su.weak, su.posterior
    if su.goal_set is not None:
        res.tables["goal_set"] = su.goal_set
    res.notes += su.notes
    res.missing += su.missing
    to_nat = su.to_natural
    if cfg.stop_after == "surface":
        return _finish(res, runner)
    # 4-6. The optimum's runs: the confirmation, the ridge and the extension. They are started together,
    # so that no worker waits at the end of a stage: the extension's shear runs first (its bonded ridge
    # waits for their calibration), then the ridge; the confirmation's runs after the bonded ridge, beside
    # it. The seeds are drawn in the order of the stages: confirmation, ridge, extension.
    opt_contact = _contact(cfg, res.optimum.natural)
    cpoints = [Point(f"confirm{j + 1}", opt_contact, next_seed()) for j in range(cfg.confirm_seeds)]
    do_ridge = cfg.ridge and cfg.stop_after in ("ridge", "extension")
    do_ext = cfg.extension is not None and cfg.stop_after == "extension"
    ridge_seed = next_seed() if do_ridge else None
    rdoc = runner.doc("ridge", opt_contact, ridge_seed) if do_ridge else None
    ext_points = extension.shear_points(cfg.extension, opt_contact, [next_seed() for _ in range(cfg.extension.seeds)]) \
        if do_ext else []
    runner.ahead(runner.docs(ext_points, (cfg.shear_test,)) + ([rdoc] if do_ridge else []))
    bdoc = hdoc = None
    if do_ext:
        stage("extension")
        res.extension, res.tables["extension_shear"], bdoc = extension.calibrate_on_shear(
            cfg.extension, runner, ext_points, opt_contact,
            lambda: ridge_seed if ridge_seed is not None else next_seed(), cfg.targets["cohesion_kPa"])
        hdoc = None if bdoc is None else extension.start_ridges(cfg.extension, runner, opt_contact, bdoc)
    runner.ahead(runner.docs(cpoints))
    stage("confirmation")
    x_opt = np.array([[res.optimum.coded[s] for s in sspace2.symbols]])

    def predicted(r):
        pi = res.fits[r].prediction_interval(x_opt).iloc[0]
        return pi["mean"], pi["pi_lower"], pi["pi_upper"]

    res.tables["confirmation"], res.confirmation = confirmation.run(runner, cpoints, cfg.targets, predicted, RESPONSES)
    # 5. verification on the ridge
    ridge_data = measured.load_ridge(cfg.measured_dir)
    if do_ridge:
        stage("ridge")
        res.ridge = {"seed": ridge_seed, **extension.ridge_record(runner.collect(rdoc, "ridge", "optimum"),
                                                                   ridge_data["remaining_height"], extension.RIDGE_HEIGHTS)}
    # 6. the model's extension: the ridge with the bonds calibrated on the lab's cohesion
    if bdoc is not None:
        stage(extension.RIDGE_STAGE)
        extension.run_ridge(res.extension, bdoc, runner, ridge_data["remaining_height"], hdoc)
    # 7. the split ring against the periodic cell on the same contact parameters (its seeds drawn last, so
    # that adding the stage to a study changes none of its other runs)
    if cfg.shear_bias is not None:
        stage("shear bias")
        lean = shear_bias.leaning_factor(res.fits["friction_angle_deg"])
        name = {f.symbol: f.name for f in sspace2.factors}
        settings = [(label.replace(lean, name[lean]), _contact(cfg, to_nat([coded[sym] for sym in sspace2.symbols])))
                    for label, coded in shear_bias.design(res.optimum.coded, lean, cfg.shear_bias.points)]
        res.shear_bias = shear_bias.run(runner, settings,
                                        [next_seed() for _ in range(cfg.shear_bias.seeds)])
        res.tables["shear_bias"] = res.shear_bias["runs"]
        res.tables["shear_bias_comparison"] = res.shear_bias["comparison"]
    # 8. convergence: each test at the optimum with a stiffer modulus and smaller grains, on seeds of its own
    # (drawn last: adding the stage changes no other run)
    if cfg.convergence is not None:
        stage("convergence")
        res.convergence = convergence.run(runner, opt_contact, cfg.convergence,
                                          [next_seed() for _ in range(cfg.convergence.seeds)])
        res.tables["convergence_runs"] = res.convergence.runs
        res.tables["convergence"] = res.convergence.table
        res.notes += [f"convergence: {n}" for n in res.convergence.not_converged]  # not converged, or no verdict
    # 9. the bonded soil poured through the funnel at its calibrated strength: does it meet the lab's angle
    # of repose, which its calibration on the cohesion did not see? (seeds drawn last, as above)
    if bdoc is not None and cfg.extension.repose_seeds:  # a strength was calibrated
        stage(extension.REPOSE_STAGE)
        extension.run_repose(res.extension, runner, opt_contact,
                             [next_seed() for _ in range(cfg.extension.repose_seeds)], cfg.targets["repose_angle_deg"])
    # 10. the ridge that could fail: Hertz-Mindlin, the linear law and the bonded soil on the same ridge of each
    # seed, and a sweep over the bond strength (soilstudy.ridge_models; seeds drawn last, as above)
    if bdoc is not None and cfg.extension.ridge is not None:
        stage(ridge_models.STAGE)
        rm = ridge_models.run(cfg.extension.ridge, runner, opt_contact, res.extension["calibration"]["chosen_strength_Pa"],
                              extension.LINEAR_BASELINE_Pa, cfg.extension.numerical_damping, cfg.extension.anchored_base,
                              [next_seed() for _ in range(cfg.extension.ridge.seeds)], ridge_data["remaining_height"])
        res.extension.update(rm.record())
        res.tables["extension_ridges"] = rm.runs
    for rec in (res.ridge, res.extension.get("ridge", {}), res.extension.get(extension.REFERENCE_RIDGE, {})):
        if rec.get("run_dir"):  # the folder can move
            rec["run_dir"] = os.path.relpath(rec["run_dir"], folder)
    return _finish(res, runner)


@dataclass
class SequentialStudy:
    cfg: StudyConfig
    folder: Path
    route: sequential_route.RouteResult
    runner_stats: dict
    tables: dict

    def summary(self) -> str:
        c = self.route.calibration
        return (f"sequential route: {c.stopped} after {c.n_runs} points; calibrated "
                + ", ".join(f"{k} = {v:.4g}" for k, v in self.route.optimum.items()))


def _run_sequential(cfg: StudyConfig, folder: Path, runner: Runner) -> SequentialStudy:
    """The sequential route (soilstudy.sequential_route) and its confirmation; no ridge or extension yet."""
    t0 = time.time()
    route = sequential_route.run(runner, cfg.space, cfg.sequential, cfg.targets, cfg.tolerance, RESPONSES,
                                 lambda natural: _contact(cfg, natural), Seeds(cfg.seed), cfg.confirm_seeds, cfg.seed)
    wall = time.time() - t0
    stats = {**runner.accounts(), "study_wall_s": wall}
    runner.save_starts()
    from soilstudy import sequential_report

    study = SequentialStudy(cfg, folder, route, stats, sequential_report.tables(route, runner.warnings))
    sequential_report.write(study)
    return study


def _finish(res: StudyResult, runner: Runner) -> StudyResult:
    t_end = time.time()
    names = list(res.timings)
    res.timings = {n: (res.timings[names[i + 1]] if i + 1 < len(names) else t_end) - res.timings[n]
                   for i, n in enumerate(names)}
    wall = sum(res.timings.values())
    res.runner_stats = {**runner.accounts(), "study_wall_s": wall, "pipeline_s": wall - runner.execute_seconds,
                        # stored runs reused for documents that differ in their last digits (runstore)
                        "reused_near": len(runner.store.near),
                        "reused_near_max_rel": max(runner.store.near.values(), default=0.0)}
    runner.save_starts()
    res.runner_stats["starts"] = runner.starts
    from soilstudy import report

    res.tables["run_warnings"] = pd.DataFrame(runner.warnings, columns=report.WARNING_COLUMNS)

    report.study_report(res)
    write_material_card(Path(res.folder), res.cfg.measured_dir)
    return res


def write_material_card(folder: Path, measured_dir: Path) -> None:
    """``material.json`` beside a study's summary: the calibrated soil as a user's YADE scene needs it
    (soilstudy.material); without YADE the card lacks the engine constants and says so."""
    from soilstudy import material

    summary = json.loads((folder / "summary.json").read_text())
    if not summary.get("material"):
        return
    try:
        card = material.card(summary, measured_dir)
    except SoilstudyError as exc:
        print(f"soilstudy: material card without engine constants: {exc}", file=sys.stderr)
        card = material.card(summary, measured_dir, constants=None)
    (folder / "material.json").write_text(json.dumps(card, indent=2))
