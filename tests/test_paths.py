from pathlib import Path

from soilstudy import paths


def test_the_standard_study_is_results_default_once_it_has_a_summary(tmp_path):
    (tmp_path / "results" / "default").mkdir(parents=True)
    assert paths.standard_study(tmp_path) == tmp_path / "results" / "ring-study"  # being rerun: no summary yet
    (tmp_path / "results" / "default" / "summary.json").write_text("{}")
    assert paths.standard_study(tmp_path) == tmp_path / "results" / "default"


def test_a_path_is_shown_from_the_working_folder_when_inside_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert paths.shown(tmp_path / "a" / "b.toml") == str(Path("a") / "b.toml")
    assert paths.shown("/elsewhere/b.toml") == "/elsewhere/b.toml"
