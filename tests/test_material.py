"""The material card: written from a finished study, and a YADE scene built from its snippet."""

import json
import subprocess

import pytest
from conftest import RECORD, ROOT, needs_yade

from soilstudy import material, simulate
from soilstudy.errors import DataError

needs_study = pytest.mark.skipif(not (RECORD / "summary.json").exists(), reason="no finished standard study")

# two soil spheres meet head on, and a soil sphere hits a steel wall, at 1 m/s, each at four phases of
# a time step; the rebound speed over the impact speed is the restitution coefficient
SCENE = '''
import json, math, sys
sys.path.insert(0, "/usr/lib/x86_64-linux-gnu/yade-double/py")
import yade
from yade import utils
from yade.wrapper import *
if sys.argv[1] == "snippet":  # the card's lines, as a user's scene would take them
    exec(open(sys.argv[2]).read())
else:  # this project's own scene of the same document
    sys.path.insert(0, sys.argv[3])
    import contact, params
    sc = contact.Scene({k: getattr(yade.wrapper, k) for k in dir(yade.wrapper) if not k.startswith("_")}
                       | {"O": O}, params.load(sys.argv[2]))
    sc.engines()
    contact_physics, contact_law = O.engines[2].physDispatcher.functors[0], sc.law
    soil, steel = sc.soil, sc.steel
out = {}
for pair in ("soil-soil", "soil-steel"):
    es = []
    for j in range(4):
        for b in list(O.bodies):
            O.bodies.erase(b.id)
        r, v = 0.002, 1.0
        gap = (j + 0.5) / 4 * v * O.dt
        a = O.bodies.append(utils.sphere((0, 0, r + gap), r, material=soil))
        if pair == "soil-soil":
            other = O.bodies.append(utils.sphere((0, 0, -r - gap), r, material=soil))
            O.bodies[other].state.vel = (0, 0, v)
        else:
            O.bodies.append(utils.wall((0, 0, 0), axis=2, material=steel))
        O.bodies[a].state.vel = (0, 0, -v)
        O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
                     InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()], [contact_physics],
                                     [contact_law]),
                     NewtonIntegrator(damping=0.0, gravity=(0, 0, 0))]
        for _ in range(200000):
            O.step()
            if O.bodies[a].state.vel[2] > 0 and O.interactions.countReal() == 0:
                break
        es.append(O.bodies[a].state.vel[2] / v)
    out[pair] = sum(es) / len(es)
print(json.dumps(out))
'''


def _confirmation_shear_run() -> dict:
    """The committed study's confirmation shear run on seed 35 (the card's shear test): the one finished,
    unbonded shear run on that seed."""
    runs = [r for f in (RECORD / "runs").glob("shear-*/result.json") if (r := json.loads(f.read_text()))["status"] == "ok"
            and r["params"]["seed"] == 35 and not any(r["params"]["bonds"].values())]
    assert len(runs) == 1
    return runs[0]


@needs_study
def test_the_card_carries_every_parameter_and_says_where_the_tests_are_not_one_material():
    c = material.card(json.loads((RECORD / "summary.json").read_text()), ROOT / "data" / "measured",
                      constants=None)
    assert c["format"] == material.FORMAT
    ss = c["pairs"]["soil-soil"]
    assert ss["friction"] == pytest.approx(0.1875, abs=1e-4) and ss["restitution"] == 0.45
    assert c["bonds"]["strength_Pa"] == pytest.approx(1.353e6, rel=1e-3)
    # the committed study ran its funnel at 1e6 Pa and its shear cell at 5e8 Pa, its ridge at 1e6 Pa: not
    # one rule either, since the ridge's base carries 9.7 kPa and the heap's under 1.7 kPa
    k = {t: v["kappa"] for t, v in c["tests"].items()}
    young, nu = 2 * 1e6 * 1.35, 0.35
    assert k["ridge"] == pytest.approx((young / ((1 - nu ** 2) * 1655 * 9.81 * 0.6)) ** (2 / 3), rel=0.01)
    assert k["repose"] > 3 * k["ridge"]
    assert any("dimensionless stiffness" in d and "ridge 46" in d for d in c["not_one_material"])
    assert c["bonds"]["stretch_to_failure"]["ridge"] > 100 * c["bonds"]["stretch_to_failure"]["shear"]
    # the split ring rescales its grains' density until the specimen has the measured bulk density: the card
    # carries the density the confirmation's shear run on seed 35 simulated, read here from that run
    rho = _confirmation_shear_run()["metrics"]["particle_density_kg_m3"]
    assert rho > 2700
    assert c["tests"]["shear"]["particle_density_kg_m3"] == pytest.approx(rho, rel=1e-12)
    assert c["tests"]["repose"]["particle_density_kg_m3"] == 2650
    assert c["tests"]["shear"]["scene_particle_density_kg_m3"] == 2650  # what its scene and time step were built at
    assert "scene_particle_density_kg_m3" not in c["tests"]["repose"]
    assert any(d.startswith("the particle density differs") and "shear 2797" in d for d in c["not_one_material"])
    # the coarse-graining factor: the measured grading's d50 against each test's
    # (the measured d50 is 0.39 mm; the shear cell's grains 3.5-5 mm, the ridge's 30-45 mm)
    f = {t: v["coarse_graining_factor"] for t, v in c["tests"].items()}
    assert 8 < f["shear"] < 15 and 80 < f["ridge"] < 120
    checks = {(k["check"], k["model"]): k for k in c["checks"]}
    assert checks[("cohesion_kPa", "hertz-mindlin")]["error_pct"] < -80
    assert checks[("ridge_height_after_m", "bonded")]["error_pct"] == pytest.approx(1.6, abs=0.1)


def test_a_card_without_engine_constants_gives_no_snippet_and_says_why(tmp_path):
    with pytest.raises(DataError, match="no engine constants"):
        material.yade_snippet({"tests": {"shear": {}}, "pairs": {"soil-soil": {}, "soil-steel": {}}, "steel": {}},
                              "shear")
    with pytest.raises(DataError, match="material.json not found"):
        material.load(tmp_path)


def _impacts(tmp_path, *args) -> dict:
    scene = tmp_path / "scene.py"
    scene.write_text(SCENE)
    r = subprocess.run([simulate.YADE_PYTHON, str(scene), *map(str, args)], capture_output=True, text=True,
                       timeout=300, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@needs_study
@needs_yade
def test_a_scene_built_from_the_snippet_is_the_soil_the_study_simulated(tmp_path):
    summary = json.loads((RECORD / "summary.json").read_text())
    c = material.card(summary, ROOT / "data" / "measured")
    # the card's time step is the one the ring ran with: that of the confirmation's shear run on seed 35
    run = _confirmation_shear_run()
    assert c["tests"]["shear"]["engine"]["timestep_s"] == pytest.approx(run["metrics"]["timestep_s"], rel=1e-12)
    assert "then gave its grains 2797.64 kg/m3" in material.yade_snippet(c, "shear")
    (tmp_path / "soil.py").write_text(material.yade_snippet(c, "shear"))
    (tmp_path / "doc.json").write_text(json.dumps(material.test_document(summary, "shear")))
    theirs = _impacts(tmp_path, "snippet", tmp_path / "soil.py")
    ours = _impacts(tmp_path, "project", tmp_path / "doc.json", simulate.SCRIPTS)
    # the same impacts in a scene made from the card and in the study's own scene: the same numbers
    for pair in ("soil-soil", "soil-steel"):
        assert theirs[pair] == pytest.approx(ours[pair], rel=1e-9), pair
    # and a card that lost its damping ratios would not be the same soil: the check can fail
    (tmp_path / "bad.py").write_text(material.yade_snippet(c, "shear").replace("betan=pairs(", "betan=pairs(0.5 * "))
    assert _impacts(tmp_path, "snippet", tmp_path / "bad.py")["soil-soil"] > 1.1 * ours["soil-soil"]


@needs_study
def test_the_command_line_prints_the_card_and_its_snippet_and_refuses_a_folder_without_one(tmp_path, capsys):
    from soilstudy import cli

    assert cli.main(["material", str(RECORD)]) == 0
    out = capsys.readouterr().out
    assert "cohesion_kPa" in out and "-86.0 %" in out and "not one material: the dimensionless stiffness" in out
    assert cli.main(["material", str(RECORD), "--yade", "--test", "repose"]) == 0
    snippet = capsys.readouterr().out
    assert snippet.startswith("# soilstudy material card") and "young=2700000.0" in snippet  # G 1e6 Pa, nu 0.35
    assert cli.main(["material", str(tmp_path)]) == 2
    assert "material.json not found" in capsys.readouterr().err


def test_a_shear_run_prints_its_envelopes_and_says_when_it_has_none():
    from soilstudy import cli

    m = {"normal_stress_kPa": [100, 200, 300], "peak_shear_stress_kPa": [60.0, 110.0, 160.0],
         "critical_shear_stress_kPa": [50.0, 100.0, 150.0]}
    lines = cli._envelope_lines(m)
    assert "friction angle 26.57 deg, cohesion 10.00 kPa" in lines[0]  # atan(0.5), 60 - 50
    assert "critical state" in lines[1] and "cohesion 0.00 kPa" in lines[1]
    two = cli._envelope_lines({"normal_stress_kPa": [100, 200], "peak_shear_stress_kPa": [60.0, 110.0]})
    assert len(two) == 1 and "none" in two[0]
    assert cli._envelope_lines({"repose_angle_deg": 30.0}) == []


def test_the_dimensionless_stiffness_and_its_inverse():
    from soilstudy import stiffness

    # G = 1e6 Pa, nu = 0.35 at 1 kPa: E = 2.7e6 Pa, E / (1 - nu^2) = 3.0769e6 Pa, over 1 kPa to the 2/3
    assert stiffness.kappa(1e6, 0.35, 1e3) == pytest.approx(3076.92 ** (2 / 3), rel=1e-5)
    assert stiffness.kappa(1e6, 0.35, 1e3) == pytest.approx(211.6, abs=0.1)
    assert stiffness.shear_modulus(211.6, 0.35, 1e3) == pytest.approx(1e6, rel=1e-3)
    # each test's largest stress: the heap's base under the outlet, the largest load, the ridge's base
    for test, expected in (("repose", 1655 * 9.81 * 0.10), ("shear", 400e3), ("simple-shear", 400e3),
                           ("ridge", 1655 * 9.81 * 0.60)):
        doc = simulate.build_params(test, "standard", 1)
        assert stiffness.confining_stress(doc) == pytest.approx(expected, rel=1e-6), test


def test_only_a_run_that_changed_its_grains_density_gets_a_simulated_one():
    from soilstudy import material_report

    params = {"material": {"particle_density_kg_m3": 2650.0}}

    def material(metrics):
        return material_report.run_doc({"params": params, "metrics": metrics}, "a run")["material"]

    # the periodic cell reports the density it was given; the split ring the one it rescaled to
    assert "simulated_particle_density_kg_m3" not in material({"particle_density_kg_m3": 2650.0})
    assert "simulated_particle_density_kg_m3" not in material({})
    ring = material({"particle_density_kg_m3": 2797.6})
    assert ring == {"particle_density_kg_m3": 2650.0, "simulated_particle_density_kg_m3": 2797.6}
    assert params == {"material": {"particle_density_kg_m3": 2650.0}}  # the run's own document is left as it was


def test_the_card_hands_over_the_jointly_calibrated_bonded_soil_where_there_is_one():
    summary = json.loads((RECORD / "summary.json").read_text())
    handed = {"calibrated_on": "φ and c together (section 12)", "friction_soil": 0.144, "bond_strength_Pa": 4.97e5,
              "activation_Pa": 1e5, "friction_soil_ci95": [0.139, 0.148], "bond_strength_ci95_Pa": [4.52e5, 5.53e5]}
    summary["material"]["bonded_soil"] = handed
    b = material.card(summary, ROOT / "data" / "measured", constants=None)["bonds"]
    assert (b["strength_Pa"], b["soil_friction"], b["activation_Pa"]) == (4.97e5, 0.144, 1e5)
    assert b["strength_ci95_Pa"] == [4.52e5, 5.53e5] and b["chosen_by"].startswith("φ and c together")
    young = material.card(summary, ROOT / "data" / "measured", constants=None)["tests"]["ridge"]["young_Pa"]
    assert b["stretch_to_failure"]["ridge"] == pytest.approx(4.97e5 / young)  # of the strength handed over
    from soilstudy import material_report
    row = material_report.handed_row(handed)
    assert row.startswith("| the bonded soil handed over, bonds made under 1e+05 Pa r_min²: soil friction, sigma_b")
    assert "**0.144**, **4.97e+05 Pa**" in row and "0.139 to 0.148; 4.52e+05 to 5.53e+05 Pa |" in row
    assert ", bonds made under" not in material_report.handed_row({**handed, "activation_Pa": None})
