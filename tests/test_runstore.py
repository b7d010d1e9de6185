"""A stored run is found for a document that differs from its own in the last digits only."""

import json

from soilstudy import runstore, simulate


def _store(runs, doc):
    d = runs / f"{doc['test']}-{simulate.params_hash(doc)}"
    d.mkdir(parents=True)
    (d / "params.json").write_text(json.dumps(doc))
    (d / "result.json").write_text(json.dumps({"status": "ok", "metrics": {}}))
    return d


def test_the_difference_of_two_documents_is_that_of_their_numbers_alone():
    a = {"seed": 3, "adhesion": True, "contact": {"friction": 0.2, "n": [1.0, 2.0]}, "name": "x"}
    assert runstore.difference(a, a) == 0.0
    assert abs(runstore.difference(a, {**a, "contact": {"friction": 0.2 * (1 + 1e-9), "n": [1.0, 2.0]}}) - 1e-9) < 1e-12
    for other in ({**a, "seed": 4}, {**a, "adhesion": False}, {**a, "name": "y"},
                  {**a, "contact": {"friction": 0.2, "n": [1.0, 2.0, 3.0]}}, {**a, "extra": 1}, {**a, "seed": 3.0 + 1e-12},
                  {**a, "adhesion": 1}):
        assert runstore.difference(a, other) is None, other


def test_a_run_is_reused_across_the_last_digits_and_only_there(tmp_path):
    runs = tmp_path / "runs"
    stored = simulate.build_params("repose", "smoke", 7, contact={"friction_soil": 0.1875, "rolling_soil": 0.0558})
    d = _store(runs, stored)
    store = runstore.RunStore(runs)
    assert store.folder(stored) == d and store.near == {}  # by its key
    near = simulate.build_params("repose", "smoke", 7, contact={"friction_soil": 0.1875 * (1 + 7e-8),
                                                                "rolling_soil": 0.0558})
    assert simulate.params_hash(near) != simulate.params_hash(stored)
    assert store.folder(near) == d and abs(store.near[d.name] - 7e-8) < 1e-9
    for other in (simulate.build_params("repose", "smoke", 7, contact={"friction_soil": 0.1875 * (1 + 1e-3),
                                                                       "rolling_soil": 0.0558}),
                  simulate.build_params("repose", "smoke", 8, contact={"friction_soil": 0.1875, "rolling_soil": 0.0558}),
                  simulate.build_params("shear", "smoke", 7, contact={"friction_soil": 0.1875, "rolling_soil": 0.0558})):
        assert store.folder(other) == runs / f"{other['test']}-{simulate.params_hash(other)}"  # a new run's folder


def test_a_run_keyed_under_other_scripts_or_unfinished_is_not_reused(tmp_path):
    runs = tmp_path / "runs"
    doc = simulate.build_params("repose", "smoke", 7, contact={"friction_soil": 0.1875})
    near = simulate.build_params("repose", "smoke", 7, contact={"friction_soil": 0.1875 * (1 + 1e-9)})
    d = _store(runs, doc)
    d.rename(runs / "repose-0123456789abcdef")  # as if keyed by older scripts: for rekey to move, or a rerun
    unfinished = _store(runs, doc)
    (unfinished / "result.json").unlink()
    assert runstore.RunStore(runs).folder(near) == runs / f"repose-{simulate.params_hash(near)}"


def test_the_index_is_read_once_per_document_however_often_it_is_asked(tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    for seed in (7, 8, 9):
        _store(runs, simulate.build_params("repose", "smoke", seed, contact={"friction_soil": 0.1875}))
    compared = []
    real = runstore.difference
    monkeypatch.setattr(runstore, "difference", lambda a, b: compared.append(b["seed"]) or real(a, b))
    store = runstore.RunStore(runs)
    near = simulate.build_params("repose", "smoke", 8, contact={"friction_soil": 0.1875 * (1 + 1e-9)})
    new = simulate.build_params("repose", "smoke", 10, contact={"friction_soil": 0.1875})
    answers = {store.folder(doc) for doc in (near, near, near)}
    assert len(answers) == 1 and answers.pop().name.startswith("repose-")
    assert sorted(compared) == [7, 8, 9]  # the three stored runs, each compared once
    for _ in range(3):
        assert store.folder(new) == runs / f"repose-{simulate.params_hash(new)}"
    assert sorted(compared) == [7, 7, 8, 8, 9, 9]
