"""The notebooks run from data/ (the study notebook runs on a fresh study in test_study.py)."""

from conftest import ROOT, execute_notebook


def test_lab_data_notebook_redoes_the_targets():
    assert execute_notebook("lab_data.ipynb", SOILSTUDY_DATA=str(ROOT / "data" / "measured")) == 3
