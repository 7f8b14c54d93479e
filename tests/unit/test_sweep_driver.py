"""The sweep driver's Tune plumbing that needs no running Ray: env tags, the callback
forwarder a Tuner pickles, and the one private Ray name the driver still relies on."""

from __future__ import annotations

import pickle
import types

import pytest
from ray import tune

from safex.orchestration.callbacks import (
    FORWARDED_HOOKS,
    DriverCallbacks,
    ProgressCallback,
    driver_callbacks,
    env_tags,
)


def test_env_tags_name_the_family_and_robot_task_level_only_for_suite_envs() -> None:
    assert env_tags("Safexp-CarButton2-v0") == {
        "env": "CarButton2", "env_family": "safety-gym", "robot": "Car", "task": "Button",
        "level": "2"}
    assert env_tags("CartPole-v1") == {"env": "CartPole-v1", "env_family": "gymnasium"}


def _trial(tid: str, status: str = "RUNNING") -> types.SimpleNamespace:
    """The two attributes of a Tune trial that ProgressCallback reads."""
    return types.SimpleNamespace(config={"plan": {"trial_id": tid}}, status=status)


def test_the_tuner_pickles_only_a_key_and_reaches_the_live_callbacks() -> None:
    lines: list[str] = []
    progress = ProgressCallback(total_steps=4000, write=lines.append, every_s=0.0)
    with driver_callbacks("sub-1", [progress]) as forwarder:
        # What Tune writes into the experiment directory and a resumed driver unpickles.
        restored = pickle.loads(pickle.dumps(forwarder))
        assert vars(restored) == {"key": "sub-1"}
        trial = _trial("ppo-PointGoal1-s0")
        restored.on_trial_result(iteration=1, trials=[trial], trial=trial,
                                 result={"epoch": 0, "time/env_steps": 1000.0})
        restored.on_trial_complete(iteration=2, trials=[trial], trial=trial)
    assert "env steps 1,000/4,000" in lines[0]
    assert lines[1] == "[safex] finished ppo-PointGoal1-s0"
    # Outside the driver's block nothing is live: a clear error, not a silent no-op.
    with pytest.raises(RuntimeError, match="no live callbacks for sweep submission 'sub-1'"):
        restored.setup(stop=None, num_samples=1, total_num_samples=1)


def test_every_public_hook_is_forwarded_and_a_submission_is_driven_once() -> None:
    hooks = {n for n in vars(tune.Callback) if n.startswith("on_") or n == "setup"}
    assert set(FORWARDED_HOOKS) == hooks and {"on_trial_result", "setup"} <= hooks
    assert all(getattr(DriverCallbacks, n) is not getattr(tune.Callback, n) for n in hooks)
    with driver_callbacks("sub-2", []), pytest.raises(RuntimeError, match="already"):
        with driver_callbacks("sub-2", []):
            pass
    with driver_callbacks("sub-2", []):  # the first block released the key
        pass


def test_private_ray_loopback_switch_still_exists_and_works(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """`init_local_ray` flips `ray._private.ray_constants.ENABLE_RAY_CLUSTER` (no public API
    binds an embedded Ray to loopback once ray is imported); this fails if Ray drops it."""
    from ray._private import ray_constants, services

    assert ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR == "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
    assert isinstance(ray_constants.ENABLE_RAY_CLUSTER, bool)
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)
    assert services.resolve_ip_for_localhost("127.0.0.1") == "127.0.0.1"


def test_live_view_in_a_terminal_and_plain_lines_elsewhere() -> None:
    import io

    from rich.console import Console

    from safex.orchestration.live import LiveView, progress_callback

    class Pipe(io.StringIO):
        def isatty(self) -> bool:
            return False

    class Terminal(Pipe):
        def isatty(self) -> bool:
            return True

    plain = progress_callback(10, {}, None, stream=Pipe(), write=print)
    assert type(plain) is ProgressCallback
    assert isinstance(progress_callback(10, {}, None, stream=Terminal()), LiveView)

    out = io.StringIO()
    view = LiveView(total_steps=4000, epochs={"ppo_lagrangian-PointGoal1-s0": 4,
                                              "ppo-PointGoal1-s0": 4}, cost_limit=25.0,
                    console=Console(file=out, force_terminal=True, width=120))
    a, b = _trial("ppo_lagrangian-PointGoal1-s0"), _trial("ppo-PointGoal1-s0")
    view.setup(stop=None, num_samples=1, total_num_samples=1)
    view.on_trial_result(iteration=1, trials=[a, b], trial=a, result={
        "epoch": 1, "time/env_steps": 2000.0, "perf/sps": 1234.4, "train/ep_ret": 3.25,
        "train/ep_cost": 31.5, "lagrange/lambda": 0.125})
    view.on_trial_result(iteration=1, trials=[a, b], trial=b, result={
        "epoch": 0, "time/env_steps": 1000.0, "perf/sps": 1000.0, "train/ep_ret": float("nan"),
        "train/ep_cost": 12.0, "lagrange/lambda": 0.0})
    rendered = io.StringIO()
    Console(file=rendered, width=200).print(view.render())
    lines = rendered.getvalue().splitlines()

    def cells(tid: str) -> list[str]:
        rows = [[c.strip() for c in line.strip("│").split("│")] for line in lines
                if line.startswith("│")]
        return next(r for r in rows if r[0] == tid)

    assert cells("ppo_lagrangian-PointGoal1-s0")[1:] == ["2/4", "1,234", "3.25", "31.5",
                                                         "0.125"]
    assert cells("ppo-PointGoal1-s0")[1:] == ["1/4", "1,000", "-", "12.0", "0.000"]
    assert any("cost (d=25)" in line for line in lines)
    # The ETA uses the running trials' own rates: 1,000 steps left at 2,234 steps/s.
    assert any("env steps 3,000/4,000 | 2,234 steps/s | ETA 0 s" in line for line in lines), lines
    view.on_trial_complete(iteration=2, trials=[a, b], trial=a)
    view.on_experiment_end(trials=[a, b])
    assert "[safex] finished ppo_lagrangian-PointGoal1-s0" in out.getvalue()
    assert "ppo_lagrangian-PointGoal1-s0" not in view.rows


def test_a_resumed_sweep_counts_the_steps_of_trials_that_finished_before_it() -> None:
    """Tune restores a finished trial with its last result and reports nothing for it."""
    lines: list[str] = []
    progress = ProgressCallback(total_steps=4000, write=lines.append, every_s=0.0)
    finished = _trial("ppo-PointGoal1-s0", status="TERMINATED")
    finished.run_metadata = types.SimpleNamespace(last_result={"time/env_steps": 2000.0})
    running = _trial("ppo-PointGoal1-s1")
    progress.on_trial_result(iteration=1, trials=[finished, running], trial=running,
                             result={"epoch": 3, "time/env_steps": 1000.0, "perf/sps": 100.0})
    assert "env steps 3,000/4,000 | 100 steps/s | ETA 10 s" in lines[-1]
    # A trial that finishes in this run keeps the steps it reported.
    running.status = "TERMINATED"
    progress.on_trial_complete(iteration=2, trials=[finished, running], trial=running)
    assert "2 done" in lines[-1] and "env steps 3,000/4,000" in lines[-1]
