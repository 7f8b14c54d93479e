"""`safex train --sampler thread` end to end, `--resume` of a corrupt checkpoint (with either
sampler), and the `safex eval` refusals that need a real policy.

Through `cli.main` in process; every run directory lives in tmp_path. A refused resume must
name the file, leave the run directory byte for byte as it was, and leave no sampler child
process behind.
"""

from __future__ import annotations

import gc
import json
import os
import pathlib
import signal
import threading
import time

import pytest

from safex import cli
from safex.core.checkpoint import load_checkpoint

TRAIN = ["train", "--algo", "ppo_lagrangian", "--env", "PointGoal1", "--steps-per-epoch",
         "1000", "--num-envs", "2", "--set", "hidden_sizes=[8]"]


def _children() -> dict[int, str]:
    """This process's child processes: pid -> state (R, S, Z for an unreaped zombie...)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        out = {}
        for child in psutil.Process().children():
            try:
                out[child.pid] = child.status()
            except psutil.NoSuchProcess:
                pass
        return out
    me, found = os.getpid(), {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = pathlib.Path(f"/proc/{entry}/stat").read_text()
        except OSError:  # gone meanwhile
            continue
        fields = stat.rpartition(")")[2].split()  # after "pid (comm)": state, ppid, ...
        if int(fields[1]) == me:
            found[int(entry)] = fields[0]
    return found


def _reap(pids: set[int]) -> None:
    """Collect children a failed test left: let them end on their own (the sampler child
    ends when its socket closes), then kill what still runs, by pid; reap them all."""
    gc.collect()
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(
            _children().get(pid, "Z") != "Z" for pid in pids):
        time.sleep(0.1)
    for pid in pids:
        if _children().get(pid, "Z") != "Z":
            os.kill(pid, signal.SIGKILL)
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:  # already reaped (subprocess's own bookkeeping)
            pass


def _listing(root: pathlib.Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def thread_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[pathlib.Path, str, int]:
    """A 2-epoch `--sampler thread` run: (its directory, its stdout, its exit code)."""
    import contextlib
    import io

    root = tmp_path_factory.mktemp("thread")
    out = root / "run"
    before = _children()
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = cli.main([*TRAIN, "--steps", "2000", "--sampler", "thread", "--out", str(out)])
    # The thread sampler starts no process, and its thread is gone once training ends.
    assert _children().keys() <= before.keys()
    assert not [t.name for t in threading.enumerate() if t.name.startswith("safex-sampler")]
    assert sorted(p.name for p in root.iterdir()) == ["run"]  # nothing beside --out
    return out, text.getvalue(), code


# --- 2. safex train --sampler thread ------------------------------------------------------

def test_thread_sampler_trains_and_writes_checkpoint_progress_and_spec(
        thread_run: tuple[pathlib.Path, str, int]) -> None:
    out, text, code = thread_run
    assert code == 0, text
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.pt", "progress.jsonl",
                                                     "spec.json"]
    assert "training ppo_lagrangian on PointGoal1 (seed 0): 2 epochs of 1000 steps, 2 envs" \
        in text
    assert "Epoch    1/2" in text and "Epoch    2/2" in text
    assert f"done: checkpoint {out / 'checkpoint.pt'}" in text
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["learner"]["algo"] == "ppo_lagrangian" and state["learner"]["epoch"] == 2
    assert state["spec"]["env"] == "PointGoal1"
    assert state["spec"]["total_steps"] == 2000 and state["spec"]["envs_per_worker"] == 2
    progress = [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines()]
    assert [p["time/env_steps"] for p in progress] == [1000, 2000]
    assert [p["epoch"] for p in progress] == [0, 1]
    assert len(state["history"]) == 2
    spec = json.loads((out / "spec.json").read_text())
    assert spec == state["spec"]


def _corrupt(run: pathlib.Path) -> dict[str, bytes | None]:
    (run / "checkpoint.pt").write_bytes(os.urandom(4096))
    return _listing(run)


@pytest.mark.parametrize("sampler", ["thread", "process"])
def test_resume_of_a_corrupt_checkpoint_is_refused_naming_the_file(
        sampler: str, thread_run: tuple[pathlib.Path, str, int], tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    for name in ("spec.json", "progress.jsonl"):
        (run / name).write_bytes((thread_run[0] / name).read_bytes())
    before_files = _corrupt(run)
    before = _children()
    capsys.readouterr()
    code = cli.main([*TRAIN, "--steps", "3000", "--out", str(run), "--resume",
                     "--sampler", sampler])
    left = set(_children()) - set(before)
    try:
        err = capsys.readouterr().err
        assert code == 2, err
        assert err.startswith(f"safex train: error: {run / 'checkpoint.pt'}: not a loadable "
                              "safex checkpoint ("), err
        assert "Traceback" not in err
        assert _listing(run) == before_files  # checkpoint, spec and progress untouched
        assert sorted(os.listdir(tmp_path)) == ["run"]
        if sampler == "thread":
            assert not left  # the process sampler's child: the test below
    finally:
        _reap(left)


@pytest.mark.parametrize("problem", ["corrupt", "different trial"])
def test_a_refused_resume_leaves_no_sampler_process(
        problem: str, thread_run: tuple[pathlib.Path, str, int], tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes((thread_run[0] / "checkpoint.pt").read_bytes())
    argv = [*TRAIN, "--steps", "3000", "--out", str(run), "--resume"]  # default: process
    if problem == "corrupt":
        _corrupt(run)
    else:
        argv += ["--set", "pi_lr=1e-2"]
    before = _children()
    code = cli.main(argv)
    left = {pid: state for pid, state in _children().items() if pid not in before}
    try:
        assert code == 2
        assert "safex train: error: " in capsys.readouterr().err
        assert not left, f"sampler child processes left behind (pid: state): {left}"
    finally:
        _reap(set(left))


# --- 1. safex eval refusals that need a real policy ---------------------------------------

@pytest.mark.parametrize(("extra", "message"), [
    (["--video-episodes", "2"], "video episodes [2] must be indices in [0, 1] of the 2 "
                                "evaluation episodes"),
    (["--video-episodes", "-1"], "video episodes [-1] must be indices in [0, 1] of the 2 "
                                 "evaluation episodes"),
    (["--context", "0"], "--context 0: the ppo_lagrangian policy of {run} is not "
                         "context-conditioned (num_contexts = 0)"),
    (["--context", "all"], "--context all: the ppo_lagrangian policy of {run} is not "
                           "context-conditioned (num_contexts = 0)"),
])
def test_eval_refuses_episodes_and_contexts_the_policy_does_not_have(
        extra: list[str], message: str, thread_run: tuple[pathlib.Path, str, int],
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = thread_run[0]
    before = _listing(run)
    argv = ["eval", str(run), "--episodes", "2", "--out", str(tmp_path / "m.json")]
    if extra[0] == "--video-episodes":
        argv += ["--video", str(tmp_path / "film.mp4")]
    capsys.readouterr()
    code = cli.main([*argv, *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"safex eval: error: {message.format(run=run)}"), err
    assert os.listdir(tmp_path) == []  # no m.json, no film.mp4
    assert _listing(run) == before
