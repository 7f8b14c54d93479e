"""`safex train` and the small CLI commands, through `cli.main` as a user types them."""

from __future__ import annotations

import json
import pathlib

import pytest
import torch
from example_family import register_example, unregister_example

from safex import __version__, cli
from safex.core.checkpoint import load_checkpoint

TRAIN = ["train", "--algo", "ppo_lagrangian", "--env", "PointGoal1", "--seed", "1",
         "--steps-per-epoch", "600", "--num-envs", "2", "--set", "hidden_sizes=[8]",
         "--checkpoint-every", "1"]


def _train(out: pathlib.Path, steps: int, *extra: str) -> int:
    return cli.main([*TRAIN, "--steps", str(steps), "--out", str(out), *extra])


def test_resume_through_the_cli_is_bit_for_bit(tmp_path: pathlib.Path, capsys) -> None:
    assert _train(tmp_path / "straight", 1800) == 0
    assert _train(tmp_path / "split", 1200) == 0
    out = capsys.readouterr().out
    assert "Epoch    1/2  AverageEpRet" in out and "Epoch    2/2" in out
    assert _train(tmp_path / "split", 1800, "--resume") == 0
    assert "resumed" in capsys.readouterr().out
    straight = load_checkpoint(tmp_path / "straight" / "checkpoint.pt")
    split = load_checkpoint(tmp_path / "split" / "checkpoint.pt")
    for key, value in straight["learner"]["models"].items():
        assert torch.equal(value, split["learner"]["models"][key]), key
    lines = [json.loads(line) for line in
             (tmp_path / "split" / "progress.jsonl").read_text().splitlines()]
    want = [json.loads(line) for line in
            (tmp_path / "straight" / "progress.jsonl").read_text().splitlines()]
    assert len(lines) == 3
    for got, ref in zip(lines, want, strict=True):
        assert {k: v for k, v in got.items() if not k.startswith("perf/")} == \
            {k: v for k, v in ref.items() if not k.startswith("perf/")}


def test_existing_checkpoint_and_changed_spec_are_refused(tmp_path: pathlib.Path,
                                                          capsys) -> None:
    run = tmp_path / "run"
    assert _train(run, 600) == 0
    before = (run / "checkpoint.pt").read_bytes()
    assert _train(run, 600) == 2  # no --resume
    assert "pass --resume" in capsys.readouterr().err
    changed = [*TRAIN, "--steps", "1200", "--out", str(run), "--resume", "--set", "pi_lr=1e-2"]
    assert cli.main(changed) == 2
    assert "different trial" in capsys.readouterr().err
    assert (run / "checkpoint.pt").read_bytes() == before  # nothing overwritten


def test_small_commands(capsys) -> None:
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == __version__
    assert cli.main(["envs"]) == 0
    listing = capsys.readouterr().out
    assert "Safexp-DoggoPush2-v0" in listing and "Safexp-PointGoal1-v0" in listing
    assert cli.main(["algos"]) == 0
    algos = capsys.readouterr().out
    assert all(key in algos for key in ("ppo_lagrangian", "cpo", "pid_lagrangian"))
    assert cli.main(["explain", "cpo"]) == 0
    explained = capsys.readouterr().out
    assert "cost_limit: float = 25.0" in explained and "episode_length" in explained
    assert cli.main(["explain", "nope"]) == 2
    assert "unknown algorithm 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["train", "--algo", "ppo"])  # --env is required
    assert exit_info.value.code == 2


def test_demo_prints_a_row_per_env(capsys) -> None:
    assert cli.main(["demo", "--envs", "PointGoal1", "CarGoal0", "--steps", "200"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith(("PointGoal1", "CarGoal0"))]
    assert len(rows) == 2


def test_a_user_registered_algorithm_trains_through_the_cli(tmp_path: pathlib.Path) -> None:
    register_example()
    try:
        code = cli.main(["train", "--algo", "example_vpg", "--env", "CartPole-v1",
                         "--steps", "800", "--steps-per-epoch", "400", "--num-envs", "4",
                         "--set", "hidden_sizes=[8]", "--set", "vf_minibatches=4",
                         "--out", str(tmp_path / "vpg")])
    finally:
        unregister_example()
    assert code == 0
    state = load_checkpoint(tmp_path / "vpg" / "checkpoint.pt")
    assert state["learner"]["algo"] == "example_vpg" and state["learner"]["epoch"] == 2


def test_a_runtime_failure_is_a_message_and_exit_code_1(tmp_path: pathlib.Path,
                                                       capsys) -> None:
    """A child env that cannot be made (the bridge raises ExternalEnvError, a RuntimeError)
    ends the command with its message, not a traceback."""
    import sys

    env = f"external:{sys.executable}:NoSuchEnv-v0"
    code = cli.main(["train", "--algo", "ppo", "--env", env, "--steps", "400",
                     "--steps-per-epoch", "400", "--num-envs", "2",
                     "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 1
    assert "safex train: failed: ExternalEnvError" in err and "NoSuchEnv-v0" in err
    assert "safex/cli.py" not in err  # the child's stderr tail, not our traceback
