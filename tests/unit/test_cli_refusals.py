"""The refusals of the `safex` CLI that start nothing: `eval`'s argument checks, malformed
`--set`, `submit --dry-run [--fit]`, broken and missing sweep files, `submit`'s exit code
for failed trials, and a corrupt MLflow store.

Everything goes through `cli.main` in process, as a user types it. Each refusal must be
exit 2 with `safex CMD: error: ...` naming the file / key / value, no traceback, and must
leave every file as it was (nothing written, nothing lost). Nothing here starts Ray or a
training loop.
"""

from __future__ import annotations

import os
import pathlib
import sys
import textwrap
from typing import Any

import pytest

from safex import cli

SWEEP = """\
name: refusals
algorithms:
  ppo: {{}}
envs: [PointGoal1]
seeds: [0]
budget:
  total_steps: 60_000
  steps_per_epoch: 30_000
resources:
  rollout_workers: {workers}
  envs_per_worker: 10
  worker_cpus: 1
  learner_cpus: 1
tracking: {{uri: "sqlite:///{db}"}}
"""
"""A one-trial sweep; 2 workers x 1 CPU + a 1-CPU learner is 3 CPUs: more than 2 cores."""


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _listing(root: pathlib.Path) -> dict[str, bytes | None]:
    """Every path under root with its bytes (None for folders)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def _sweep(tmp_path: pathlib.Path, workers: int = 2) -> pathlib.Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP.format(workers=workers, db=tmp_path / "mlflow.db"))
    return path


def _ray_is_not_running() -> bool:
    if "ray" not in sys.modules:
        return True
    import ray

    return not ray.is_initialized()


@pytest.fixture
def no_probe_cache(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plans use the built-in throughput figures, whatever this machine has cached."""
    from safex.orchestration import estimate as est

    cache = tmp_path / "cache"
    monkeypatch.setenv("SAFEX_CACHE", str(cache))
    monkeypatch.setattr(est, "PROBE_DIR", cache)


# --- 1. safex eval: argument refusals (checked before the RUN is even looked up) ----------

@pytest.mark.parametrize(("extra", "message"), [
    (["--episodes", "0"], "--episodes must be >= 1, got 0"),
    (["--episodes", "-3"], "--episodes must be >= 1, got -3"),
    (["--video", "film.avi"], "--video film.avi: videos are written as .mp4"),
    (["--cost-limit", "-1"], "--cost-limit must be >= 0, got -1.0"),
    (["--cost-limit", "nan"], "--cost-limit must be >= 0, got nan"),
    (["--context", "first"], "--context expects a context index k or 'all', got 'first'"),
    (["--video", "film.mp4", "--video-episodes", "0,x"],
     "--video-episodes expects comma-separated episode indices such as 0,2, got '0,x'"),
    (["--video", "film.mp4", "--video-episodes", ","], "--video-episodes names no episode"),
])
def test_eval_refuses_bad_arguments_before_loading_anything(
        extra: list[str], message: str, tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # relative --video / --out names would land here
    run = tmp_path / "no-such-run"
    code, out, err = _run(capsys, "eval", str(run), "--out", str(tmp_path / "m.json"), *extra)
    assert code == 2
    assert err == f"safex eval: error: {message}\n"
    assert out == ""  # refused before the "safex eval: ... policy from ..." header
    assert _listing(tmp_path) == {}  # no --out, no video, no MLflow store


def test_eval_refuses_a_non_integer_episode_count_in_argparse(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["eval", "run", "--episodes", "ten"])
    assert info.value.code == 2
    assert "argument --episodes: invalid int value: 'ten'" in capsys.readouterr().err


def _empty_dir(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    (d / "run").mkdir()
    return d / "run", (f"{d / 'run'} is a directory without a checkpoint yet: none of "
                       "checkpoint.pt, trial.pt in it")


def _saved(d: pathlib.Path, state: Any) -> pathlib.Path:
    import torch

    torch.save(state, d / "c.pt")
    return d / "c.pt"


def _a_list(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    return _saved(d, [1, 2]), f"{d / 'c.pt'}: not a safex checkpoint (it holds a list, not a " \
                              "mapping); expected a file written by `safex train`"


def _learner_lacks_keys(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    path = _saved(d, {"spec": {"env": "PointGoal1"}, "learner": {"models": {}}})
    return path, (f"{path}: not a safex checkpoint (its learner state lacks model_spec, "
                  "models, config, obs_stats)")


def _spec_names_no_env(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    learner = {key: {} for key in ("model_spec", "models", "config", "obs_stats")}
    path = _saved(d, {"spec": {"algo": "ppo"}, "learner": learner})
    return path, f"{path}: not a safex checkpoint (its trial spec names no env)"


def _empty_file(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    (d / "checkpoint.pt").write_bytes(b"")
    return d / "checkpoint.pt", f"{d / 'checkpoint.pt'}: not a loadable safex checkpoint"


def _three_parts(d: pathlib.Path) -> tuple[pathlib.Path, str]:
    return pathlib.Path("a/b/c"), ("RUN 'a/b/c' is neither an existing run directory or "
                                   "checkpoint file, an MLflow run id (32 hex digits) nor "
                                   "EXPERIMENT/TRIAL_ID")


@pytest.mark.parametrize("make", [_empty_dir, _a_list, _learner_lacks_keys,
                                  _spec_names_no_env, _empty_file, _three_parts])
def test_eval_refuses_runs_it_cannot_load_and_leaves_them_as_they_were(
        make: Any, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # `a/b/c` is looked up here, and must not be made
    run, message = make(tmp_path)
    before = _listing(tmp_path)
    code, out, err = _run(capsys, "eval", str(run), "--out", str(tmp_path / "m.json"))
    assert code == 2, err
    assert err.startswith(f"safex eval: error: {message}"), err
    assert "Traceback" not in err and out == ""
    assert _listing(tmp_path) == before  # the checkpoint untouched, no m.json


# --- 3. malformed --set -------------------------------------------------------------------

@pytest.mark.parametrize("pair", ["hidden_sizes", "=3", ""])
def test_train_refuses_a_set_without_key_or_equals_and_writes_nothing(
        pair: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "run"
    code, out, err = _run(capsys, "train", "--algo", "ppo", "--env", "PointGoal1",
                          "--steps", "1000", "--steps-per-epoch", "1000", "--num-envs", "2",
                          "--set", "pi_lr=1e-3", "--set", pair, "--out", str(out_dir))
    assert code == 2
    assert err == f"safex train: error: --set expects key=value, got {pair!r}\n"
    assert out == "" and not out_dir.exists() and _listing(tmp_path) == {}


def test_train_refuses_a_blank_set_key_like_an_empty_one(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "train", "--algo", "ppo", "--env", "PointGoal1",
                        "--steps", "1000", "--steps-per-epoch", "1000", "--num-envs", "2",
                        "--set", " =3", "--out", str(tmp_path / "run"))
    assert code == 2
    assert err == "safex train: error: --set expects key=value, got ' =3'\n"


@pytest.mark.parametrize("command", ["validate", "submit"])
@pytest.mark.parametrize("pair", ["seeds", "=3", " =3", "budget..total_steps=1", ".seeds=1"])
def test_sweep_commands_refuse_a_set_that_is_not_a_dotted_key_value(
        command: str, pair: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = _sweep(tmp_path)
    before = _listing(tmp_path)
    extra = ["--dry-run"] if command == "submit" else []
    code, out, err = _run(capsys, command, str(path), "--set", pair, *extra)
    assert code == 2
    assert err == (f"safex {command}: error: --set {pair}: expected KEY=VALUE with a dotted "
                   "KEY into the sweep file, e.g. budget.total_steps=200000\n")
    assert out == "" and _listing(tmp_path) == before  # no store, no safex_runs/
    assert _ray_is_not_running()


# --- 4. submit --dry-run [--fit] ------------------------------------------------------------

def test_dry_run_with_fit_prints_the_fitted_plan_and_starts_nothing(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, no_probe_cache: None) -> None:
    monkeypatch.chdir(tmp_path)
    path = _sweep(tmp_path)
    before = _listing(tmp_path)
    code, out, err = _run(capsys, "submit", str(path), "--dry-run", "--fit", "--num-cpus", "2")
    assert code == 0, err
    lines = out.splitlines()
    assert "overrides (command line): --fit (resources.rollout_workers=1)" in lines
    assert ("--fit: resources.rollout_workers 2 -> 1, envs per worker kept (10), so each "
            "epoch is still 30,000 steps") in lines
    assert "fits: 1 of max_concurrent_trials 1 trials at once on 1 node (2 CPUs)" in lines
    # The trial row shows the fitted layout: 1 worker x 10 envs, 2 CPUs.
    row = next(line for line in lines if line.startswith("ppo-PointGoal1-s0"))
    assert row.split()[-2:] == ["1×10", "2"]
    assert "does not fit" not in out
    assert _ray_is_not_running()
    assert _listing(tmp_path) == before  # no mlflow.db, no safex_runs/, file unchanged


def test_dry_run_without_fit_says_it_does_not_fit_and_how_to(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, no_probe_cache: None) -> None:
    monkeypatch.chdir(tmp_path)
    path = _sweep(tmp_path)
    before = _listing(tmp_path)
    code, out, err = _run(capsys, "submit", str(path), "--dry-run", "--num-cpus", "2")
    assert code == 0, err  # a dry run reports; the real submit is what refuses
    assert ("does not fit this machine: trial ppo-PointGoal1-s0 asks for 3 CPUs (learner 1 "
            "+ 2 rollout workers x 1), which no node can hold: the biggest node has 2 CPUs"
            ) in out
    assert "Ways out: --fit (resources.rollout_workers 2 -> 1" in out
    assert "this machine (1 node, 2 CPUs) with --fit:" in out
    row = next(line for line in out.splitlines() if line.startswith("ppo-PointGoal1-s0"))
    assert row.split()[-2:] == ["2×10", "3"]  # the plan as written, not shrunk
    assert "overrides (command line)" not in out
    assert _ray_is_not_running()
    assert _listing(tmp_path) == before


def test_dry_run_with_fit_that_cannot_fit_reports_it(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, no_probe_cache: None) -> None:
    """A custom resource this machine lacks cannot be shrunk away (--fit shrinks workers,
    CPUs and the device): the dry run prints the plan as written and says so."""
    monkeypatch.chdir(tmp_path)
    path = _sweep(tmp_path)
    before = _listing(tmp_path)
    code, out, err = _run(capsys, "submit", str(path), "--dry-run", "--fit", "--num-cpus", "2",
                          "--set", "resources.custom={sim_node: 1}")
    assert code == 0, err
    assert ("does not fit this machine: trial ppo-PointGoal1-s0 asks for 3 CPUs (learner 1 "
            "+ 2 rollout workers x 1, 1 sim_node per bundle)") in out
    assert "Ways out: --fit (nothing smaller fits either)" in out
    assert "this machine (1 node, 2 CPUs): a trial does not fit, not even with --fit" in out
    assert "--fit: resources" not in out and "--fit (resources" not in out
    assert _ray_is_not_running()
    assert _listing(tmp_path) == before


# --- 5. broken, missing and cyclic sweep files --------------------------------------------

@pytest.mark.parametrize(("text", "line", "problem"), [
    ("name: t\nalgorithms:\n  ppo: {}\nenvs: [PointGoal1\nseeds: [0]\n", 5,
     "invalid YAML: expected ',' or ']', but got ':'"),
    ("name: t\nalgorithms:\n  ppo: {}\n   envs: x\n", 4,
     "invalid YAML: expected <block end>, but found '<block mapping start>'"),
    ("name: t\n\tseeds: 1\n", 2, "invalid YAML: found character '\\t' that cannot start any "
                                 "token"),
    ("name: t\nname: u\n", 2, "duplicate key 'name' (first on line 1)"),
])
@pytest.mark.parametrize("command", ["validate", "submit"])
def test_yaml_syntax_errors_name_the_file_and_line(
        command: str, text: str, line: int, problem: str, tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    extra = ["--dry-run"] if command == "submit" else []
    code, out, err = _run(capsys, command, str(path), *extra)
    assert code == 2
    assert err == f"safex {command}: error: {path}:{line}: {problem}\n"
    assert out == "" and _listing(tmp_path) == {"broken.yaml": text.encode()}


def test_a_syntax_error_in_a_base_file_names_the_base_file(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = tmp_path / "base.yaml"
    base.write_text("budget:\n  total_steps: [1, 2\n")
    child = tmp_path / "child.yaml"
    child.write_text("extends: base.yaml\nname: child\n")
    code, _, err = _run(capsys, "validate", str(child))
    assert code == 2
    assert err.startswith(f"safex validate: error: {base}:3: invalid YAML: "), err


@pytest.mark.parametrize("command", ["validate", "submit"])
def test_a_missing_sweep_file_is_named(
        command: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "nowhere" / "sweep.yaml"
    extra = ["--dry-run"] if command == "submit" else []
    code, out, err = _run(capsys, command, str(path), *extra)
    assert code == 2
    assert err == (f"safex {command}: error: {path}: cannot read file: [Errno 2] No such file "
                   f"or directory: '{path}'\n")
    assert out == "" and _listing(tmp_path) == {}  # nothing created, not even the folder


def test_a_directory_given_as_the_sweep_file_is_named(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "validate", str(tmp_path))
    assert code == 2
    assert err.startswith(f"safex validate: error: {tmp_path}: cannot read file: "
                          "[Errno 21] Is a directory"), err


@pytest.mark.parametrize("command", ["validate", "submit"])
def test_an_extends_cycle_names_the_whole_chain(
        command: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("extends: b.yaml\nname: a\n")
    b.write_text(textwrap.dedent("""\
        seeds: 1
        extends: [a.yaml]
        """))
    extra = ["--dry-run"] if command == "submit" else []
    code, out, err = _run(capsys, command, str(a), *extra)
    assert code == 2
    assert err == (f"safex {command}: error: {b}:2: extends: extends cycle: "
                   f"{a.resolve()} -> {b.resolve()} -> {a.resolve()}\n")
    assert out == ""
    self_ref = tmp_path / "self.yaml"
    self_ref.write_text("extends: self.yaml\n")
    code, _, err = _run(capsys, command, str(self_ref), *extra)
    assert code == 2
    assert err == (f"safex {command}: error: {self_ref}:1: extends: extends cycle: "
                   f"{self_ref.resolve()} -> {self_ref.resolve()}\n")
    assert sorted(os.listdir(tmp_path)) == ["a.yaml", "b.yaml", "self.yaml"]


# --- 7. a corrupt MLflow store --------------------------------------------------------------

def _corrupt_store(tmp_path: pathlib.Path) -> tuple[pathlib.Path, bytes]:
    db = tmp_path / "mlflow.db"
    content = os.urandom(8192)
    db.write_bytes(content)
    return db, content


def _store_commands(tmp_path: pathlib.Path, db: pathlib.Path) -> dict[str, list[str]]:
    uri = f"sqlite:///{db}"
    return {
        "leaderboard": ["leaderboard", "--experiment", "X", "--tracking-uri", uri,
                        "--out", str(tmp_path / "board.csv")],
        "export": ["export", "--experiment", "X", "--out", str(tmp_path / "record"),
                   "--tracking-uri", uri],
    }


@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_corrupt_store_is_left_byte_for_byte_and_nothing_is_written(
        command: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever the command says about it, it must not touch (migrate, truncate, replace)
    the file, nor write its outputs (how it says it: the test below)."""
    monkeypatch.chdir(tmp_path)
    db, content = _corrupt_store(tmp_path)
    kept = tmp_path / "kept"  # an existing record folder beside it stays as it was
    kept.mkdir()
    (kept / "runs.csv").write_text("trial_id\nold\n")
    before = _listing(tmp_path)
    assert cli.main(_store_commands(tmp_path, db)[command]) == 2
    assert db.read_bytes() == content
    assert _listing(tmp_path) == before  # no board.csv, no record/, no *-artifacts/


@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_corrupt_store_is_a_clear_error_not_a_traceback(
        command: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    db, _ = _corrupt_store(tmp_path)
    code, out, err = _run(capsys, *_store_commands(tmp_path, db)[command])
    assert code == 2
    assert err.startswith(f"safex {command}: error: ") and str(db) in err
    assert "Traceback" not in err and out == ""
