"""The notebooks run from data/ (the study notebook runs on a fresh study in test_study.py)."""

from conftest import RECORD, ROOT, execute_notebook


def test_lab_data_notebook_redoes_the_targets():
    assert execute_notebook("lab_data.ipynb", SOILSTUDY_DATA=str(ROOT / "data" / "measured")) == 3


def test_the_notebooks_run_from_any_folder_with_no_variables_set(tmp_path):
    # they used to take the repository for the working directory's parent, and study.ipynb read
    # results/default, which has no summary while the standard study is being rerun
    assert execute_notebook("lab_data.ipynb", cwd=tmp_path, SOILSTUDY_DATA=None) == 3
    assert (RECORD / "summary.json").exists()
    assert execute_notebook("study.ipynb", cwd=tmp_path, SOILSTUDY_STUDY=None, SOILSTUDY_DATA=None) == 4
