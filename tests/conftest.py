import re
import resource
import shutil
from pathlib import Path

import pytest

from soilstudy import paths, simulate

ROOT = Path(__file__).resolve().parent.parent
# the last finished standard study: results/default once the standard study has finished, the
# previous one (the split ring, results/ring-study) while it is being rerun
RECORD = paths.standard_study(ROOT)

# Shared runs: the tests that use one of these fixtures run on one pytest-xdist worker, one after
# the other, so that the fixture's simulations run once (`make test` runs `--dist loadgroup`).
SHARED_FIXTURES = ("chain", "ring")
# The longest tests first (CPU time of their YADE runs), so that the workers finish together;
# the others follow in the order of the files.
LONGEST_FIRST = (
    "test_study.py::test_whole_chain_at_smoke",
    "test_extension.py::test_bonded_shear_runs_calibrate_a_ridge_that_stands",
    "test_yade.py::test_cohesionless_intercept_is_zero",
    "test_study_sequential.py::test_the_sequential_route_runs_resumes_and_reports",
    "test_yade.py::test_repose_rises_with_sliding_and_rolling_friction",
    "test_study_shear_test.py::test_the_ring_and_the_periodic_cell_run_on_the_same_parameters_and_seeds",
    "test_bonds.py::test_a_bonded_charge_flows_from_the_funnel_only_when_its_bonds_are_weaker_than_its_weight",
    "test_convergence.py::test_the_variants_run_stiffer_finer_and_slower_on_the_same_seeds",
    "test_bonds.py::test_bonds_hold_up_the_ridge_that_hertz_mindlin_lets_slump",
    "test_bonds.py::test_bonds_give_the_shear_specimen_a_cohesion",
    "test_yade.py::test_same_seed_same_result_other_seed_other_packing",
    "test_yade.py::test_grains_hanging_under_a_jammed_funnel_are_not_heap",
)


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(config, items):
    unit = {}  # item -> the tests that run together: its group, or itself
    for k, item in enumerate(items):
        shared = [f for f in SHARED_FIXTURES if f in getattr(item, "fixturenames", ())]
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))
        unit[item.nodeid] = shared[0] if shared else k

    def rank(item):
        here = f"{Path(str(item.path)).name}::{item.name}"
        return next((k for k, name in enumerate(LONGEST_FIRST) if here.startswith(name)), len(LONGEST_FIRST))

    first, best = {}, {}
    for k, item in enumerate(items):
        u = unit[item.nodeid]
        first.setdefault(u, k)
        best[u] = min(best.get(u, len(LONGEST_FIRST)), rank(item))
    # a group's tests stay together and in their order (a module's fixture is set up once)
    order = {item.nodeid: (best[unit[item.nodeid]], first[unit[item.nodeid]], k) for k, item in enumerate(items)}
    items.sort(key=lambda item: order[item.nodeid])


# CPU time per test (its process and the YADE processes it waited for), summed on the pytest-xdist
# workers and printed after the durations: the suite's cost, which wall times on a shared machine hide.
_CPU: dict[str, float] = {}


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    t = _cpu_s()
    yield
    _CPU[item.nodeid] = _CPU.get(item.nodeid, 0.0) + _cpu_s() - t


def pytest_sessionfinish(session):
    if hasattr(session.config, "workeroutput"):  # a pytest-xdist worker: hand them to the controller
        session.config.workeroutput["cpu_s"] = dict(_CPU)


def pytest_testnodedown(node, error):
    _CPU.update(getattr(node, "workeroutput", {}).get("cpu_s", {}))


def pytest_terminal_summary(terminalreporter):
    if not _CPU:
        return
    top = sorted(_CPU.items(), key=lambda kv: -kv[1])[:15]
    terminalreporter.section(f"CPU time: {sum(_CPU.values()) / 60:.1f} min over {len(_CPU)} tests; the 15 largest")
    for nodeid, s in top:
        terminalreporter.write_line(f"{s:8.1f}s  {nodeid}")


@pytest.fixture
def root() -> Path:
    return ROOT


def config_text(name: str = "tests/data/tiny_study.toml") -> str:
    """The text of a study config of the repository (``study.toml``, or a test's under tests/data), its
    ``measured_dir`` made absolute so that a copy anywhere finds the lab data."""
    path = ROOT / name
    text = path.read_text(encoding="utf-8")
    line = re.compile(r'^measured_dir = "([^"]+)"', re.M)
    return line.sub(lambda m: f'measured_dir = "{(path.parent / m.group(1)).resolve().as_posix()}"', text, count=1)


# skips a test where Debian's yade package is missing (a module's `pytestmark` takes it as it is)
YADE_MISSING = pytest.mark.skipif(not Path(simulate.YADE_PYTHON).exists() or shutil.which("yade") is None,
                                  reason="Debian's yade package is not installed (make test installs it)")


def needs_yade(test):
    """A test that runs YADE: marked ``yade`` (`-m "not yade"` leaves it out), and skipped where Debian's
    yade package is missing."""
    return pytest.mark.yade(YADE_MISSING(test))


def tiny_runner(tmp_path: Path):
    """The tiny study's config (``tests/data/tiny_study.toml``) and a runner storing its runs under tmp_path."""
    from soilstudy import study

    (tmp_path / "study.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "study.toml")
    return cfg, study.Runner(cfg, tmp_path / "s")


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def execute_notebook(name: str, cwd: Path | None = None, **env: str | None) -> int:
    """Run notebooks/NAME from ``cwd`` (its own folder unless given) with the given environment (None
    unsets a variable); returns the number of figures it drew. A cell that raises fails the test."""
    import os

    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    old = {k: os.environ.get(k) for k in env}
    for k, v in env.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    try:
        NotebookClient(nb, timeout=600, kernel_name="python3",
                       resources={"metadata": {"path": str(cwd or ROOT / "notebooks")}}).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return sum(1 for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
               if "image/png" in o.get("data", {}))


def bonded_extension(cohesions_kPa: dict[int, list[float]]):
    """Planted extension shear runs and the extension's record: ``cohesions_kPa`` gives, by seed, the
    cohesions of the Hertz-Mindlin, the linear-law and the bonded runs at 1e5, 3e5 and 1e6 Pa;
    returns the table, the calibration of sigma_b on the lab's 32.31 ± 1.13 kPa, and the record."""
    import pandas as pd

    from soilstudy import extension

    models = [("hertz_mindlin", 0.0), ("linear", extension.LINEAR_BASELINE_Pa), ("bonded", 1e5), ("bonded", 3e5),
              ("bonded", 1e6)]
    table = pd.DataFrame([{"model": m, "bond_strength_Pa": s, "seed": seed, "cohesion_kPa": c,
                           "friction_angle_deg": 30.0}
                          for seed, cs in cohesions_kPa.items() for (m, s), c in zip(models, cs, strict=True)])
    on_line = extension.line_points(table)
    cal = extension.calibrate(on_line["strength_Pa"], on_line["cohesion_kPa"], 32.31, 1.13)
    ex = {"numerical_damping": 0.2, "seeds": list(cohesions_kPa), "linear_baseline_Pa": extension.LINEAR_BASELINE_Pa,
          "target_cohesion_kPa": 32.31, "target_cohesion_se_kPa": 1.13, "shares": extension.shares(table),
          "calibration": cal.__dict__, "anchored_base": True, "anchored_ends": True}
    return table, cal, ex
