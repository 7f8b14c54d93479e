"""`init_from` / `safex train --init-from`: a trial starts from a real source checkpoint."""

from __future__ import annotations

import json
import pathlib

import pytest
import torch

from safex import cli
from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint
from safex.orchestration.local import train_local
from safex.orchestration.transfer import apply_init, load_init_state
from safex.orchestration.trial import TrialRunner

SMALL = {"hidden_sizes": [8], "pi_minibatches": 1, "vf_minibatches": 1}


def _spec(env: str, algo: str = "pid_lagrangian", **config: object) -> TrialSpec:
    return TrialSpec(algo=algo, env=env, seed=3, total_steps=400, steps_per_epoch=200,
                     envs_per_worker=2, config={**SMALL, **config})


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """Two epochs of PID-Lagrangian on PointGoal1, started at λ = 0.7 with cost limit 0 so
    the multiplier's state is far from a fresh one's."""
    out = tmp_path_factory.mktemp("source") / "run"
    train_local(_spec("PointGoal1", lambda_init=0.7, cost_limit=0.0), out, log=lambda _: None)
    return out


def _models(runner: TrialRunner) -> dict[str, torch.Tensor]:
    return runner.learner.state_dict()["models"]


def _fresh(env: str, **config: object) -> TrialRunner:
    return TrialRunner(_spec(env, **config))


@pytest.mark.parametrize("parts", [("policy",), ("policy", "critics", "multiplier")])
def test_transferred_learner_starts_from_exactly_the_parts_asked_for(
        source: pathlib.Path, parts: tuple[str, ...]) -> None:
    saved = load_checkpoint(source / "checkpoint.pt")["learner"]
    fresh = _models(_fresh("PointGoal2"))
    runner = _fresh("PointGoal2")
    try:
        apply_init(runner, load_init_state(str(source), parts))
        state = runner.learner.state_dict()
        for key, value in state["models"].items():
            want = saved["models"][key] if key.startswith("actor.") or (
                "critics" in parts) else fresh[key]
            assert torch.equal(value, want), key
        assert not torch.equal(saved["models"]["reward_critic.net.0.weight"],
                               fresh["reward_critic.net.0.weight"])
        for key in ("mean", "var"):  # the statistics the actor was trained with
            assert torch.equal(state["obs_stats"][key], saved["obs_stats"][key])
        assert state["obs_stats"]["count"] == saved["obs_stats"]["count"] > 0
        multiplier = state["algorithm"]["penalty"]["multiplier"]
        source_multiplier = saved["algorithm"]["penalty"]["multiplier"]
        if "multiplier" in parts:
            assert multiplier == source_multiplier
        else:
            assert multiplier["lam"] == 0.0 != source_multiplier["lam"]
        # The worker samples the first epoch with the source's policy.
        worker_actor = runner.workers[0].actor.state_dict()
        for key, value in worker_actor.items():
            assert torch.equal(value, saved["models"][f"actor.{key}"]), key
        # Optimiser state is fresh: the source's Adam moments belong to the old task.
        step_state = state["algorithm"]["policy_step"]
        assert step_state != saved["algorithm"]["policy_step"]
        runner.run_epoch()  # and it trains on
    finally:
        runner.shutdown()


def test_mismatched_spaces_are_refused_naming_both_shapes(source: pathlib.Path) -> None:
    runner = _fresh("PointPush1")
    try:
        with pytest.raises(ValueError, match=r"PointGoal1: observations \(60,\).*PointPush1 "
                                             r"\(observations \(76,\).*must match"):
            apply_init(runner, load_init_state(str(source)))
    finally:
        runner.shutdown()


def test_other_networks_or_no_multiplier_are_refused(source: pathlib.Path) -> None:
    runner = _fresh("PointGoal2", hidden_sizes=[4])
    try:
        with pytest.raises(ValueError, match=r"hidden_sizes \(source \(8,\), this trial "
                                             r"\(4,\)\)"):
            apply_init(runner, load_init_state(str(source)))
    finally:
        runner.shutdown()
    runner = TrialRunner(TrialSpec(algo="cpo", env="PointGoal2", seed=3, total_steps=200,
                                   steps_per_epoch=200, envs_per_worker=2,
                                   config={"hidden_sizes": [8], "vf_minibatches": 1}))
    try:
        with pytest.raises(ValueError, match="algorithm 'cpo' has none"):
            apply_init(runner, load_init_state(str(source), ("policy", "multiplier")))
    finally:
        runner.shutdown()


def test_by_name_maps_shared_sensors_and_zeroes_new_ones(source: pathlib.Path) -> None:
    """PointGoal1 -> PointPush1 (same hazards constraint, another task): every sensor both
    envs have keeps its input weights and statistics; box and pillar lidars start ignored."""
    import safex.envs

    src_layout = safex.envs.make("PointGoal1").obs_layout()
    dst_layout = safex.envs.make("PointPush1").obs_layout()
    saved = load_checkpoint(source / "checkpoint.pt")["learner"]
    runner = _fresh("PointPush1")
    try:
        apply_init(runner, load_init_state(str(source), ("policy", "critics"), "by_name"))
        state = runner.learner.state_dict()
        key = "actor.mean_net.0.weight"
        got, want = state["models"][key], saved["models"][key]
        assert got.shape == (8, 76) and want.shape == (8, 60)
        for name, sl in dst_layout.items():
            if name in src_layout:
                assert torch.equal(got[:, sl], want[:, src_layout[name]]), name
                assert torch.equal(state["obs_stats"]["mean"][sl],
                                   saved["obs_stats"]["mean"][src_layout[name]]), name
            else:
                assert not got[:, sl].any(), name
                assert not state["obs_stats"]["mean"][sl].any(), name
        assert {"box_lidar", "pillars_lidar"} == set(dst_layout) - set(src_layout)
        assert torch.equal(state["models"]["actor.mean_net.2.weight"],
                           saved["models"]["actor.mean_net.2.weight"])
    finally:
        runner.shutdown()


def test_safex_train_init_from_runs_an_epoch_and_records_the_source(
        source: pathlib.Path, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "transfer"
    args = ["train", "--algo", "pid_lagrangian", "--env", "PointGoal2", "--seed", "3",
            "--steps", "200", "--steps-per-epoch", "200", "--num-envs", "2",
            "--set", "hidden_sizes=[8]", "--set", "pi_minibatches=1",
            "--set", "vf_minibatches=1", "--out", str(out),
            "--init-from", str(source), "--init-parts", "policy,multiplier"]
    assert cli.main(args) == 0
    printed = capsys.readouterr().out
    assert "init_from" in printed and "Epoch    1/1" in printed
    spec = json.loads((out / "spec.json").read_text())
    assert spec["init_from"] == str((source / "checkpoint.pt").resolve())
    assert spec["init_parts"] == ["policy", "multiplier"]
    assert load_checkpoint(out / "checkpoint.pt")["spec"]["init_from"] == spec["init_from"]
    # Bad input is refused before anything is written.
    bad = tmp_path / "bad"
    assert cli.main([*args[:-5], str(bad), "--init-from", str(source), "--env",
                     "PointPush1"]) == 2
    assert "must match" in capsys.readouterr().err and not bad.exists()
    assert cli.main([*args[:-5], str(bad), "--init-from", str(tmp_path / "nowhere")]) == 2
    assert "neither an existing run directory" in capsys.readouterr().err


def test_the_multiplier_alone_transfers_to_any_env(source: pathlib.Path) -> None:
    saved = load_checkpoint(source / "checkpoint.pt")["learner"]
    runner = _fresh("PointPush1")
    fresh = _models(runner)
    try:
        apply_init(runner, load_init_state(str(source), ("multiplier",)))
        state = runner.learner.state_dict()
        assert state["algorithm"]["penalty"] == saved["algorithm"]["penalty"]
        assert all(torch.equal(v, fresh[k]) for k, v in state["models"].items())
        assert state["obs_stats"]["count"] == 0
    finally:
        runner.shutdown()
