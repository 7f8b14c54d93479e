"""Security properties of issue 4 §5 that need no cluster: checkpoints load no code,
credentials in tracking URIs are redacted everywhere we print or store them, `safex ui`
binds to loopback by default."""

from __future__ import annotations

import os
import pathlib
import pickle

import pytest
import torch

from safex import cli
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.core.uris import redact_uri


class _Exploit:
    def __reduce__(self):
        return (os.system, ("touch pwned",))


def test_checkpoint_with_pickled_code_is_refused_and_never_runs(tmp_path: pathlib.Path,
                                                                monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "evil.pt"
    torch.save({"learner": _Exploit()}, evil)  # a file anyone could hand us
    with pytest.raises(ValueError, match="not a loadable safex checkpoint"):
        load_checkpoint(evil)
    assert not (tmp_path / "pwned").exists()
    with evil.open("wb") as f:  # the raw pickle protocol, too
        pickle.dump({"x": _Exploit()}, f)
    with pytest.raises(ValueError):
        load_checkpoint(evil)
    assert not (tmp_path / "pwned").exists()


def test_checkpoint_round_trip_and_atomic_write(tmp_path: pathlib.Path) -> None:
    import numpy as np

    state = {"a": np.arange(3.0), "b": {"c": (1, 2.5, "x")}, "t": torch.ones(2)}
    path = save_checkpoint(tmp_path / "sub" / "ckpt.pt", state)
    loaded = load_checkpoint(path)
    assert torch.equal(loaded["a"], torch.arange(3.0, dtype=torch.float64))
    assert loaded["b"] == {"c": (1, 2.5, "x")}
    assert not list(path.parent.glob("*.tmp"))
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


@pytest.mark.parametrize(("uri", "expected"), [
    ("https://alice:s3cret@mlflow.example.org/api?token=abc&x=1",
     "https://***@mlflow.example.org/api?token=***&x=1"),
    ("postgresql://user:pw@db:5432/mlflow", "postgresql://***@db:5432/mlflow"),
    ("http://127.0.0.1:5000", "http://127.0.0.1:5000"),
    ("sqlite:////abs/path/mlflow.db", "sqlite:////abs/path/mlflow.db"),
    ("databricks", "databricks"),
])
def test_redact_uri(uri: str, expected: str) -> None:
    assert redact_uri(uri) == expected
    assert "s3cret" not in redact_uri(uri) and "pw@" not in redact_uri(uri)


def test_plan_and_params_never_show_credentials(tmp_path: pathlib.Path) -> None:
    from safex.config.sweep import load_sweep, plan_summary
    from safex.orchestration.sweep import public_resolved

    path = tmp_path / "s.yaml"
    path.write_text("name: s\nalgorithms: {ppo: {}}\nenvs: [PointGoal1]\nseeds: [0]\n"
                    "budget: {total_steps: 30000, steps_per_epoch: 30000}\n"
                    "tracking: {uri: 'https://bob:hunter2@mlflow.example.org'}\n")
    spec = load_sweep(path)
    assert "hunter2" not in plan_summary(spec)
    assert "hunter2" not in repr(public_resolved(spec))
    assert public_resolved(spec)["tracking"]["uri"] == "https://***@mlflow.example.org"


def test_tracker_pickles_without_secrets(tmp_path: pathlib.Path) -> None:
    from safex.eval.tracking import MlflowTracker

    tracker = MlflowTracker(f"sqlite:///{tmp_path / 'm.db'}", "exp")
    tracker.uri = "https://bob:hunter2@example.org"  # as if configured with credentials
    assert b"hunter2" not in pickle.dumps(tracker)


def test_ui_binds_loopback_by_default(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(os, "execv", lambda exe, argv: calls.append(argv))
    assert cli.main(["ui", "--tracking-uri", "sqlite:////tmp/x.db"]) == 0
    argv = calls[0]
    assert argv[argv.index("--host") + 1] == "127.0.0.1"
    assert cli.build_parser().parse_args(["ui"]).host == "127.0.0.1"
