"""Where a store's artifacts go: beside the SQLite file, never ./mlruns of the caller."""

from __future__ import annotations

import os
import pathlib

import pytest

from safex.eval.tracking import MlflowTracker, artifact_root


def test_artifacts_live_beside_the_store_not_in_the_working_directory(
        tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store, elsewhere = tmp_path / "store", tmp_path / "cwd"
    store.mkdir()
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    tracker = MlflowTracker(f"sqlite:///{store / 'runs.db'}", "exp one")
    run = tracker.start_run("r", tags={}, params={})
    tracker.log_text(run, "hello", "notes/hello.txt")

    written = store / "runs-artifacts" / "exp_one" / run / "artifacts" / "notes" / "hello.txt"
    assert written.read_text() == "hello"
    assert os.listdir(elsewhere) == []


def test_two_stores_in_one_directory_do_not_share_artifacts(tmp_path: pathlib.Path) -> None:
    first = MlflowTracker(f"sqlite:///{tmp_path / 'a.db'}", "same")
    second = MlflowTracker(f"sqlite:///{tmp_path / 'b.db'}", "same")
    assert first.experiment_id == second.experiment_id  # both the store's first experiment
    for tracker in (first, second):
        tracker.log_text(tracker.start_run("r", tags={}, params={}), tracker.uri, "uri.txt")
    texts = {p.parent.parent.parent.parent.name: p.read_text()
             for p in tmp_path.glob("*-artifacts/same/*/artifacts/uri.txt")}
    assert texts == {"a-artifacts": first.uri, "b-artifacts": second.uri}


def test_artifact_root_only_for_local_sqlite(tmp_path: pathlib.Path) -> None:
    assert artifact_root(f"sqlite:///{tmp_path}/x.db") == (tmp_path / "x-artifacts").as_uri()
    assert artifact_root("http://127.0.0.1:5000") is None
