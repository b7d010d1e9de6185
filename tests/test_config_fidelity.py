"""A config's table named after a fidelity ([smoke], [standard], [fine]) changes its sections at that
fidelity only: the first look runs fewer seeds and leaves out the checks of the standard runs."""

import pytest
from conftest import ROOT, config_text

from soilstudy import study
from soilstudy.errors import ConfigError

EXTRA = """
[shear_bias]
points = 3
seeds = 2

[convergence]
seeds = 2
"""


def _config(tmp_path, table: str):
    text = config_text() + EXTRA + table
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_the_table_of_the_studys_fidelity_changes_its_sections_and_no_other_does(tmp_path):
    p = _config(tmp_path, "\n[smoke]\nextension = { seeds = 3 }\nshear_bias = false\n"
                          "\n[standard]\nconvergence = false\nextension = { seeds = 7 }\n")
    smoke = study.load_config(p)  # the tiny study is at smoke
    assert smoke.extension.seeds == 3 and smoke.shear_bias is None and smoke.convergence is not None
    assert smoke.extension.bond_strengths_Pa == [1e6]  # the keys the table leaves alone stay
    assert smoke.at_fidelity == {"extension": {"seeds": 3}, "shear_bias": False}
    standard = study.load_config(p, fidelity="standard")  # as `--fidelity standard` asks
    assert standard.extension.seeds == 7 and standard.shear_bias is not None and standard.convergence is None
    plain = study.load_config(_config(tmp_path, ""))
    assert plain.extension.seeds == 1 and plain.shear_bias is not None and plain.at_fidelity == {}


def test_the_standard_study_keeps_every_check_and_its_first_look_leaves_three_out():
    standard, smoke = (study.load_config(ROOT / "study.toml", fidelity=f) for f in ("standard", "smoke"))
    assert standard.shear_bias is not None and standard.convergence is not None and standard.at_fidelity == {}
    assert standard.critical_state is not None and standard.critical_state.shear_strain == 1.0
    assert smoke.shear_bias is None and smoke.convergence is None and smoke.critical_state is None
    assert smoke.extension.seeds < standard.extension.seeds


@pytest.mark.parametrize("table,words", [
    ("[smoke]\ngoals = false\n", r"\[smoke\] goals = false: only an optional section"),
    ("[smoke]\nfactors = { x = 1 }\n", r"\[smoke\] factors: not a section a fidelity can change"),
    ("[smoke]\nstudy = { workers = 1 }\n", r"\[smoke\] study: not a section a fidelity can change"),
    ("[smoke]\nridges = false\n", r"\[smoke\] ridges: not a section"),
    ("[smoke]\nextension = 3\n", r"\[smoke\] extension = 3: give a table of its keys, or false"),
    ("[smoke]\nextension = { seeds = 0 }\n", r"\[extension\] seeds"),  # checked as the section it changes
])
def test_a_bad_fidelity_table_says_what_to_fix(tmp_path, table, words):
    with pytest.raises(ConfigError, match=words):
        study.load_config(_config(tmp_path, "\n" + table))
