"""A study's config (``study.toml``): read, checked against the lab data and the scripts' parameters
before any simulation, and held as a ``StudyConfig``."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from soilstudy import (
    convergence,
    critical_state,
    doe,
    extension,
    joint_calibration,
    measured,
    ridge_models,
    shear_bias,
    simulate,
)
from soilstudy.doe_route import LIMITS, RESPONSES
from soilstudy.errors import ConfigError, SoilstudyError, did_you_mean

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
    "critical_state": None,  # optional: the cell at the optimum sheared on to its critical state
    "joint": None,  # optional: the extended soil calibrated on phi and c together (soilstudy.joint_calibration)
    # optional: the route (the paper's designs, or soilstudy.sequential), and how close the posterior
    # predictive must come to each target
    "calibration": {"method", "tolerance", "factors", "budget", "batch", "replicates", "start"},
}
OPTIONAL = {"overrides", "extension", "shear_bias", "calibration", "convergence", "critical_state", "joint"}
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
    critical_state: critical_state.CriticalConfig | None = None
    joint: joint_calibration.JointConfig | None = None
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
    if "critical_state" in raw:
        cfg.critical_state = critical_state.parse(raw["critical_state"], str(path), cfg.shear_test)
    if "joint" in raw:
        if cfg.extension is None:
            raise ConfigError(f"{path}: [joint] runs on the extension's seeds and damping: add an [extension] section")
        cfg.joint = joint_calibration.parse(raw["joint"], str(path))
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
    if cfg.critical_state is not None:  # its document, checked now rather than at the study's end
        try:
            simulate.build_params(critical_state.TEST, fid, cfg.seed, measured_dir=mdir, overrides={
                **cfg.overrides.get(critical_state.TEST, {}), **critical_state.extra(cfg.critical_state)})
        except SoilstudyError as exc:
            raise ConfigError(f"{path}: [critical_state]: {exc}") from None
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
