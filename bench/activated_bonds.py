"""Bonds made under load against bonds made at rest: the funnel and the periodic shear test of one
bonded soil, the same documents, the same specimens.

The soil is that of a committed bonded run of a study (``--reference``: its contact and bond
parameters); every committed simple-shear and repose run of that study with the same soil is a
reference run (bonds made at rest on every contact, ``bonds.py``). Each of them is run again by
``yade_scripts/activated_bonds.py`` at each ``--activation`` stress: the same document, bonds made
only where a contact has carried that stress times r_min^2. With ``--smoke-seeds K`` the same soil
also runs at the smoke level on seeds 1..K, at rest and at each activation. Prints, per test and
activation, the Mohr-Coulomb fit of each shear run's peaks (mean and seed sd of c and phi, and the
change from the same seed at rest) and each pour's angle or the grains it left in the funnel. With
``--ridge-seeds K`` the soil also moulds the ridge models' smoke ridge (periodic, 1.2 m) on seeds
1..K, at rest, under load and, as the reference, in the linear law without bonds.

A run is stored in ``--out``, under its name, with the versions of the files it executed
(``versions.json``); a stored run is reused only while those files are unchanged.

Usage: .venv/bin/python bench/activated_bonds.py [--study results/default]
       [--reference repose-1dbe1d204f55cf6a] [--activation 1e5] [--pours 1] [--smoke-seeds 0]
       [--standard-seeds S ...] [--ridge-seeds 0] [--period N] [--soil KEY=VALUE ...]
       [--out results/activated-bonds]
"""

import argparse
import concurrent.futures
import json
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from soilstudy import extension, measured, mohr_coulomb, ridge_models, simulate, study  # noqa: E402

SCRIPTS = simulate.SCRIPTS
CONTACT = simulate.load_script("contact")  # its script_hash, which the scripts write into their results
# earlier versions (``versions.json``'s entries) of the files of the same simulation as now: the tests' files
# before params.py learnt the optional activation section (4a9a76f; a change of the validation alone, which
# ``soilstudy rekey`` carries over), and activated_bonds.py before it read that section from the document
# (4a9a76f; checked by running the stored smoke documents of seed 1, cell and funnel at 1e5 Pa, again under
# the new one, by the command line and by the section: the same steps and metrics, to the last digit).
# Every stored run has its versions.json (runs stored before it were given theirs at 4a9a76f, where their
# results' hashes matched the files of then; earlier wrappers of the same simulation: 72ff747, 136e248, c97b6c1)
EARLIER = {"test": {"22e4aeaf05e58fcf": "repose", "ffe7113011735ded": "simple-shear", "a40a26645f8b7853": "shear",
                    "553d289ead6ec6ed": "ridge"},
           "activated_bonds": {"20cae934bd99db0a": "4a9a76f"}}


def references(study: Path, reference: str, pours: int) -> list[tuple[str, dict, dict]]:
    """(name, document, result) of the study's committed runs of the reference run's soil."""
    if not (study / "runs" / reference / "params.json").exists():
        sys.exit(f"--reference {reference}: no such run in {study / 'runs'} (a run's name changes with its key: "
                 "`soilstudy rekey` renames the folders; name a bonded repose run of the study)")
    soil = json.loads((study / "runs" / reference / "params.json").read_text())
    found, poured = [], 0
    for d in sorted((study / "runs").iterdir()):
        if not (d / "result.json").exists() or not d.name.startswith(("simple-shear-", "repose-")):
            continue
        doc = json.loads((d / "params.json").read_text())
        if doc["contact"] != soil["contact"] or doc.get("bonds") != soil["bonds"] or "activation" in doc:
            continue  # another soil, or one whose bonds were made under load: not a reference at rest
        if doc["test"] == "repose":
            if poured >= pours:
                continue
            poured += 1
        found.append((d.name, doc, json.loads((d / "result.json").read_text())))
    return found


def changed_soil(doc: dict, changed: dict) -> dict:
    """``doc`` with each of ``changed`` (a contact or bonds key: its value) set; a key of neither exits."""
    doc = json.loads(json.dumps(doc))
    for k, v in changed.items():
        section = next((s for s in ("contact", "bonds") if k in doc.get(s, {})), None)
        if section is None:
            sys.exit(f"--soil {k}: not a contact or bonds parameter of the reference's documents")
        doc[section][k] = float(v)
    return doc


def _script(test: str) -> Path:
    return SCRIPTS / simulate.script_files(test)[0]


def versions(doc: dict, activation: float | None, period: int | None) -> dict:
    """What a run of ``doc`` executes: the version of the test's files (``simulate.script_version``:
    its script, the modules it imports and its schema) and, under load, of ``activated_bonds.py`` and
    the reading period."""
    out = {"test": simulate.script_version(doc["test"])}
    if activation is not None:
        out.update(activated_bonds=_sha(SCRIPTS / "activated_bonds.py"), period=period)
    return out


def _same(stored: dict, now: dict, test: str) -> bool:
    """Whether a run stored under the versions ``stored`` is the simulation ``now`` would run: every entry
    the same, or an ``EARLIER`` version of it (of this test's files, for the test's entry)."""
    def same(k):
        v, earlier = stored.get(k), EARLIER.get(k, {})
        return v == now.get(k) or (v in earlier and (k != "test" or earlier[v] == test))
    return set(stored) == set(now) and all(same(k) for k in now)


def _sha(*paths: Path) -> str:
    return CONTACT.script_hash(paths)


def run(doc: dict, activation: float | None, out: Path, name: str, period: int | None = None) -> dict:
    """The result of ``doc`` in ``out/name``, run unless stored under the same files (``versions``):
    bonds at rest (``activation`` None: the test's own script) or made under load, the forces read
    every ``period`` steps (None: the script's default). A stored run of other files is run again."""
    folder = out / name
    res, key = folder / "result.json", folder / "versions.json"
    script = _script(doc["test"])
    argv = [str(script)] if activation is None else \
        [str(SCRIPTS / "activated_bonds.py"), repr(activation), *([str(period)] if period else [])]
    now = versions(doc, activation, period)
    if res.exists():
        if key.exists() and _same(json.loads(key.read_text()), now, doc["test"]):
            key.write_text(json.dumps(now, indent=2) + "\n")  # an earlier version's is carried over
            return json.loads(res.read_text())
        print(f"{name}: stored under other scripts; running it again", file=sys.stderr)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "params.json").write_text(json.dumps(doc, indent=2))
    with open(folder / "yade.log", "w") as log:
        subprocess.run([simulate.YADE_PYTHON, *argv, str(folder / "params.json"), str(res)], stdout=log,
                       stderr=log, timeout=6 * 3600)  # a standard bonded pour: up to 2 h of a core
    key.write_text(json.dumps(now, indent=2) + "\n")
    return json.loads(res.read_text())


def smoke_doc(test: str, seed: int, soil: dict) -> dict:
    """The smoke ``test`` of seed ``seed`` with the contact and bonds of the document ``soil``."""
    return simulate.build_params(test, "smoke", seed, contact=soil["contact"],
                                 overrides={f"bonds.{k}": v for k, v in soil["bonds"].items()})


def ridge_doc(seed: int, soil: dict, bond_strength_Pa: float | None = None) -> dict:
    """The ridge of the ridge models (study.toml's ``[extension] ridge``: its fidelity and overrides,
    and the extension's held base) on seed ``seed`` with the contact, bond strength and damping of
    ``soil`` (its bond strength replaced by ``bond_strength_Pa`` if given)."""
    ext = study.load_config(Path("study.toml")).extension
    strength = soil["bonds"]["bond_strength_Pa"] if bond_strength_Pa is None else bond_strength_Pa
    extra = ridge_models.overrides(ext.ridge, strength, soil["bonds"]["numerical_damping"], ext.anchored_base)
    return simulate.build_params("ridge", ext.ridge.fidelity, seed, contact=soil["contact"], overrides=extra)


def evaluate(todo: list[tuple[str, dict, float | None]], out: Path, period: int | None = None) -> list[dict]:
    """The results of ``todo`` ((name, document, activation: None for bonds at rest) each), in order."""
    with concurrent.futures.ThreadPoolExecutor(2) as pool:  # two single-thread YADE processes
        return list(pool.map(lambda t: run(t[1], t[2], out, t[0], period), todo))


def envelope(result: dict) -> tuple[float, float] | None:
    """(c in kPa, phi in degrees) of a shear run's peaks, or None if it failed."""
    if result["status"] != "ok":
        return None
    loads = result["metrics"]["loads"]
    fit = mohr_coulomb.fit([x["normal_stress_kPa"] for x in loads], [x["peak_shear_stress_kPa"] for x in loads])
    return fit.cohesion_kPa, fit.friction_angle_deg


def heights(result: dict) -> str:
    m = result["metrics"]
    if result["status"] != "ok":
        return "failed: " + result["reason"]
    return (f"moulded {m['height_moulded_m']:.3f} m, before the scraper {m['height_before_m']:.3f} m, after "
            f"{m['height_after_m']:.3f} m ({m['bonds_made']} bonds made, {m['bonds_before_scraper']} before the "
            f"scraper, {m['bonds_at_end']} at the end)")


def pour(result: dict) -> str:
    m = result["metrics"]
    if result["status"] == "ok":
        return f"{m['repose_angle_deg']:.2f} deg ({m.get('bonds_at_end', 0)} bonds at the end)"
    return "no heap: " + result["reason"].split("(", 1)[-1].rstrip(")")


def mean_sd(xs: list[float]) -> str:
    return f"{statistics.fmean(xs):.2f} ± {statistics.stdev(xs):.2f}" if len(xs) > 1 else \
        (f"{xs[0]:.2f}" if xs else "-")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="results/default")
    ap.add_argument("--reference", default="repose-1dbe1d204f55cf6a")
    ap.add_argument("--activation", type=float, nargs="+", default=[1e5])
    ap.add_argument("--pours", type=int, default=1, help="reference pours run again (the first, by folder)")
    ap.add_argument("--smoke-seeds", type=int, default=0)
    ap.add_argument("--standard-seeds", type=int, nargs="*", help="only these seeds' standard runs (default: all)")
    ap.add_argument("--ridge-seeds", type=int, default=0, help="smoke periodic ridges (the ridge models') on "
                    "seeds 1..N, at rest, under load and in the linear law without bonds")
    ap.add_argument("--period", type=int, help="steps between two readings of the forces (default: the script's)")
    ap.add_argument("--soil", nargs="*", default=[], metavar="KEY=VALUE",
                    help="contact or bond parameters changed from the reference's (e.g. rolling_soil=0.3): every "
                         "run of that soil, at rest too, runs again under a name of its own")
    ap.add_argument("--out", default="results/activated-bonds")
    a = ap.parse_args()
    out = Path(a.out)
    refs = references(Path(a.study), a.reference, a.pours)
    if not refs:
        sys.exit(f"no committed run of {a.reference}'s soil in {a.study}/runs: give --reference a bonded run")
    changed = dict(kv.split("=", 1) for kv in a.soil)
    soil, tag = changed_soil(refs[0][1], changed), "".join(f"-{k}{v}" for k, v in changed.items())
    jobs = [(f"{doc['test']}-{doc['fidelity']}-seed{doc['seed']}{tag}", changed_soil(doc, changed),
             None if changed else res) for _, doc, res in refs
            if a.standard_seeds is None or doc["seed"] in a.standard_seeds]
    for seed in range(1, a.smoke_seeds + 1):
        for test in ("simple-shear", "repose"):
            jobs.append((f"{test}-smoke-seed{seed}{tag}", smoke_doc(test, seed, soil), None))
    ridges = [(f"ridge-smoke-seed{seed}{tag}", ridge_doc(seed, soil)) for seed in range(1, a.ridge_seeds + 1)]
    jobs += [(key, doc, None) for key, doc in ridges]
    linear = [(f"ridge-smoke-seed{seed}{tag}-linear", ridge_doc(seed, soil, extension.LINEAR_BASELINE_Pa), None)
              for seed in range(1, a.ridge_seeds + 1)]
    todo = [(f"{key}-at-rest", doc, None) for key, doc, res in jobs if res is None] + linear
    every = f"-every{a.period}" if a.period else ""
    modes = [f"activated-{x:g}{every}" for x in a.activation]
    todo += [(f"{key}-{mode}", doc, x) for x, mode in zip(a.activation, modes, strict=True) for key, doc, _ in jobs]
    done = dict(zip([t[0] for t in todo], evaluate(todo, out, a.period), strict=True))
    for key, _, res in jobs:
        done.setdefault(f"{key}-at-rest", res)
    lab = mohr_coulomb.fit(*_lab())
    repose = measured.load_repose(measured.DEFAULT_DIR / "repose.csv")["angle_deg"].mean()
    print(f"soil of {a.reference}{' with ' + ', '.join(a.soil) if a.soil else ''}: friction {soil['contact']['friction_soil']:.4f}, "
          f"sigma_b {soil['bonds']['bond_strength_Pa']:.4g} Pa; lab c {lab.cohesion_kPa:.2f} kPa, "
          f"phi {lab.friction_angle_deg:.2f} deg, repose {repose:.2f} deg")
    for fidelity in sorted({doc["fidelity"] for _, doc, _ in jobs}):
        for mode in ["at-rest", *modes]:
            keys = [k for k, doc, _ in jobs if doc["fidelity"] == fidelity]
            shear = [(envelope(done[f"{k}-{mode}"]), envelope(done[f"{k}-at-rest"]))
                     for k in keys if k.startswith("simple-shear")]
            ok = [(x, r) for x, r in shear if x is not None]
            c, phi = [x[0] for x, _ in ok], [x[1] for x, _ in ok]
            dc = [x[0] - r[0] for x, r in ok if r is not None]
            dphi = [x[1] - r[1] for x, r in ok if r is not None]
            print(f"{fidelity} {mode}: shear {len(ok)}/{len(shear)} runs, c {mean_sd(c)} kPa, phi {mean_sd(phi)} "
                  f"deg; against at rest, same seeds: c {mean_sd(dc)} kPa, phi {mean_sd(dphi)} deg")
            for k in keys:
                if k.startswith("repose"):
                    print(f"  {k}: {pour(done[f'{k}-{mode}'])}")
                if k.startswith("ridge"):
                    print(f"  {k}: {heights(done[f'{k}-{mode}'])}")
    for key, _, _ in linear:
        print(f"linear law without bonds, {key}: {heights(done[key])}")


def _lab():
    shear = measured.load_direct_shear(measured.DEFAULT_DIR / "direct_shear.csv")
    return shear.normal_stress_kPa, shear.shear_stress_kPa


if __name__ == "__main__":
    main()
