import shutil

import pytest

from soilstudy import measured
from soilstudy.errors import DataError

GOOD = "normal_stress_kPa,ring_coefficient,dial_reading\n100,1.8,48\n200,1.8,77\n300,1.8,107\n"


def test_targets_from_the_data(root):
    t = measured.targets(root / "data/measured")
    assert round(t["repose_angle_deg"].value, 2) == 32.28
    assert t["repose_angle_deg"].n == 10
    assert round(t["friction_angle_deg"].value, 2) == 28.13
    assert round(t["cohesion_kPa"].value, 2) == 32.31
    lo, hi = t["cohesion_kPa"].ci95
    assert lo < 32.31 < hi


def test_tau_is_k_times_r(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text(GOOD)
    df = measured.load_direct_shear(p)
    assert df["shear_stress_kPa"].tolist() == pytest.approx([86.4, 138.6, 192.6])


def test_soil_and_ridge(root):
    soil = measured.load_soil(root / "data/measured")
    assert soil.bulk_density_kg_m3 == 1655
    sizes, cum = soil.psd_cumulative()
    assert cum[-1] == pytest.approx(1.0) and sizes[0] < sizes[-1]
    ridge = measured.load_ridge(root / "data/measured")
    assert ridge["ridge_height"] == 0.6


@pytest.mark.parametrize("text,msg", [
    ("normal_stress_kPa,dial_reading\n100,4\n200,5\n300,6\n", "missing column.*shear_stress_kPa"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n200,abc\n300,120\n", "line 3.*'abc' is not a number"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n-200,90\n300,120\n", "line 3.*greater than zero"),
    ("normal_stress_kPa,shear_stress_kPa\n0,50\n200,90\n300,120\n", "line 2.*greater than zero"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n100,52\n100,51\n", "two or more normal stresses"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n200,nan\n300,120\n", "line 3.*not a finite number"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n200,\n300,120\n", "line 3.*empty"),
    ("normal_stress_kPa,normal_stress_kPa,shear_stress_kPa\n100,100,50\n", "appears twice"),
    ("normal_stress_MPa,shear_stress_kPa\n0.1,50\n0.2,90\n0.3,120\n", "normal_stress_MPa.*in MPa.*kPa"),
    ("normal_stress_kPa,shear_stress_kPa\n100,50\n200,90,7\n300,120\n", "line 3.*3 cells"),
    ("", "empty"),
])
def test_bad_direct_shear(tmp_path, text, msg):
    p = tmp_path / "shear.csv"
    p.write_text(text)
    with pytest.raises(DataError, match=msg) as exc:
        measured.load_direct_shear(p)
    assert str(p) in str(exc.value)
    assert "\n" not in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="not found"):
        measured.load_direct_shear(tmp_path / "nope.csv")


@pytest.mark.parametrize("text,msg", [
    ("angle_deg\n32\n95\n", "outside 0-90"),
    ("angle\n32\n33\n", "missing column"),
])
def test_bad_repose(tmp_path, text, msg):
    p = tmp_path / "r.csv"
    p.write_text(text)
    with pytest.raises(DataError, match=msg):
        measured.load_repose(p)


@pytest.mark.parametrize("edit,msg", [
    (("1655,kg/m3", "1655,g/cm3"), "expected 'kg/m3'"),
    (("bulk_density,1655", "bulk_density,16550"), "not a soil"),
    (("poisson_ratio,0.35", "poisson_ratio,0.7"), "between -1 and 0.5"),
])
def test_bad_soil(tmp_path, root, edit, msg):
    d = tmp_path / "m"
    shutil.copytree(root / "data/measured", d)
    p = d / "soil.csv"
    p.write_text(p.read_text().replace(*edit))
    with pytest.raises(DataError, match=msg):
        measured.load_soil(d)


def test_bad_ridge(tmp_path, root):
    d = tmp_path / "m"
    shutil.copytree(root / "data/measured", d)
    p = d / "ridge.csv"
    p.write_text(p.read_text().replace("remaining_height,0.5695", "remaining_height,5.695"))
    with pytest.raises(DataError, match="not above the ridge height"):
        measured.load_ridge(d)


@pytest.mark.parametrize("edit,msg", [
    (("2.0,4.0,9.53", "4.0,2.0,9.53"), "must be below upper_mm"),
    (("2.0,4.0,9.53", "2.0,4.0,19.53"), "adds up to"),
    (("0.25,1.0,36.24", "0.25,1.0,-36.24"), "must not be negative"),
])
def test_bad_particle_sizes(tmp_path, root, edit, msg):
    d = tmp_path / "m"
    shutil.copytree(root / "data/measured", d)
    p = d / "particle_size.csv"
    p.write_text(p.read_text().replace(*edit))
    with pytest.raises(DataError, match=msg):
        measured.load_soil(d)



def test_a_shear_reading_beyond_any_soil_names_its_line(tmp_path):
    p = tmp_path / "shear.csv"
    p.write_text("# readings\nnormal_stress_kPa,ring_coefficient,dial_reading\n100,1.8,48\n200,1.8,7e300\n"
                 "300,1.8,107\n")
    with pytest.raises(DataError, match=r"line 4, the shear stress k R = .* is beyond any soil"):
        measured.load_direct_shear(p)
