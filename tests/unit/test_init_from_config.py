"""The `init_from:` block of a sweep file: schema, located errors, per-trial sources."""

from __future__ import annotations

import pathlib
import textwrap

import pytest

from safex.config import SweepConfigError, load_sweep
from safex.config.trial import TrialSpec, check_resumable

EXPERIMENTS = pathlib.Path(__file__).resolve().parents[2] / "experiments"

BASE = """\
name: t
algorithms: {ppo_lagrangian: {}, pid_lagrangian: {}}
envs: [PointGoal2, PointButton2]
seeds: 2
budget: {total_steps: 1000, steps_per_epoch: 100}
"""


def _load(tmp_path: pathlib.Path, extra: str, envs: str | None = None):
    text = BASE + textwrap.dedent(extra)
    if envs:
        text = text.replace("[PointGoal2, PointButton2]", envs)
    path = tmp_path / "x.yaml"
    path.write_text(text)
    return load_sweep(path)


def test_string_shorthand_means_policy_only_and_fills_per_trial(tmp_path) -> None:
    spec = _load(tmp_path, 'init_from: "src/{algo}-{robot}{task}1-s{seed}{suffix}"\n')
    sources = {p.trial_id: (p.spec.init_from, p.spec.init_parts) for p in spec.expand()}
    assert sources["ppo_lagrangian-PointGoal2-s1"] == (
        "src/ppo_lagrangian-PointGoal1-s1", ("policy",))
    assert sources["pid_lagrangian-PointButton2-s0"][0] == "src/pid_lagrangian-PointButton1-s0"


def test_mapping_form_with_parts_and_obs_map(tmp_path) -> None:
    spec = _load(tmp_path, """\
        init_from: {run: runs/x, parts: [policy, critics, multiplier], obs_map: by_name}
        grid: {ki: [0.01, 0.1]}
        """)
    plans = [p for p in spec.expand() if p.spec.algo == "pid_lagrangian"]
    assert {p.spec.init_parts for p in plans} == {("policy", "critics", "multiplier")}
    assert {p.spec.init_obs_map for p in plans} == {"by_name"}
    assert plans[0].spec.as_dict()["init_from"] == "runs/x"


@pytest.mark.parametrize(("extra", "message"), [
    ('init_from: "src/{algo}-{sed}"\n', r"x.yaml:6: init_from.run: unknown placeholder "
                                        r"\{sed\}.*allowed: \{algo\}"),
    ("init_from: {run: a, parts: [policy, lambda]}\n", r"x.yaml:6: init_from.parts.1: .*"
                                                       r"'policy', 'critics' or 'multiplier'"),
    ("init_from: {run: a, parts: [policy, policy]}\n", r"init_from.parts: .*twice"),
    ("init_from: {run: a, obs_map: names}\n", r"init_from.obs_map: .*'exact' or 'by_name'"),
    ("init_from: {run: a, part: [policy]}\n", r"init_from.part: unknown field"),
])
def test_bad_init_from_is_located_with_the_allowed_values(tmp_path, extra, message) -> None:
    with pytest.raises(SweepConfigError, match=message):
        _load(tmp_path, extra)


def test_suite_placeholders_need_suite_envs(tmp_path) -> None:
    with pytest.raises(SweepConfigError, match=r"init_from.run: \{robot\} .* CartPole-v1 is "
                                               r"not one"):
        _load(tmp_path, 'init_from: "src/{algo}-{robot}-s{seed}"\n', "[PointGoal2, CartPole-v1]")
    ok = _load(tmp_path, 'init_from: "src/{algo}-{env}-s{seed}"\n', "[CartPole-v1]")
    assert ok.expand()[0].spec.init_from == "src/ppo_lagrangian-CartPole-v1-s0"


def test_trials_without_init_from_keep_their_old_spec_and_resume() -> None:
    spec = TrialSpec(algo="ppo", env="PointGoal1")
    assert "init_from" not in spec.as_dict() and "init_parts" not in spec.as_dict()
    check_resumable(spec.as_dict(), spec)  # an older checkpoint's spec still matches
    moved = TrialSpec(algo="ppo", env="PointGoal1", init_from="runs/src")
    with pytest.raises(ValueError, match="differs in init_from, init_obs_map, init_parts"):
        check_resumable(spec.as_dict(), moved)


def test_shipped_transfer_files_name_the_source_sweeps_trials() -> None:
    level = {p.trial_id: p.spec for p in load_sweep(EXPERIMENTS / "transfer_level.yaml").expand()}
    spec = level["trpo_lagrangian-DoggoGoal2-s2"]
    assert spec.init_from == "transfer-source/trpo_lagrangian-DoggoGoal1-s2"
    assert spec.init_parts == ("policy", "critics", "multiplier")
    source_ids = {p.trial_id for p in load_sweep(EXPERIMENTS / "transfer_source.yaml").expand()}
    for sweep in ("transfer_level.yaml", "transfer_task.yaml"):
        for plan in load_sweep(EXPERIMENTS / sweep).expand():
            experiment, _, trial = plan.spec.init_from.partition("/")
            assert experiment == "transfer-source" and trial in source_ids, plan.trial_id
    task = load_sweep(EXPERIMENTS / "transfer_task.yaml").expand()
    assert {p.spec.init_obs_map for p in task} == {"by_name"}
    scale = load_sweep(EXPERIMENTS / "reward_scale.yaml")
    points = scale.grid_points("pid_lagrangian")
    assert len(points) == 27
    assert {(p["reward_scale"], p["balance"]) for p in points} == {
        (r, b) for r in (0.1, 1.0, 10.0) for b in ("none", "grad", "kl")}
