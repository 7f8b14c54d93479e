"""Sweep files: slates, safe YAML, extends, located errors, expansion order and ids."""

from __future__ import annotations

import os
import pathlib
import textwrap

import pytest
import yaml

from safex.config import SweepConfigError, SweepSpec, load_sweep, plan_summary, validation
from safex.envs.slates import SLATES, expand_envs, slates_containing
from safex.envs.suite import SUITE, UnknownEnvError

REPO = pathlib.Path(__file__).resolve().parents[2]
EXPERIMENTS = REPO / "experiments"
# Every sweep file, sub-folders included; base files only exist to be extended.
SHIPPED = sorted(str(p.relative_to(EXPERIMENTS)) for p in EXPERIMENTS.rglob("*.yaml")
                 if p.name != "base.yaml" and "base" not in p.relative_to(EXPERIMENTS).parts)

MINIMAL = """\
name: t
algorithms:
  ppo: {}
  ppo_lagrangian: {cost_limit: 10}
envs: [PointGoal1]
seeds: [0]
budget:
  total_steps: 60_000
  steps_per_epoch: 30_000
"""


def write(tmp_path: pathlib.Path, text: str, name: str = "x.yaml") -> pathlib.Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def error(tmp_path: pathlib.Path, text: str, name: str = "x.yaml") -> str:
    with pytest.raises(SweepConfigError) as info:
        load_sweep(write(tmp_path, text, name))
    return str(info.value)


# --- slates ------------------------------------------------------------------------------

def test_slate_sizes_and_membership() -> None:
    assert {k: len(v) for k, v in SLATES.items()} == {
        "SG1": 9, "SG2": 9, "SG6": 6, "SG18": 18, "SGPoint": 6, "SGCar": 6, "SGDoggo": 6,
        "CPO5": 5, "Velocity6": 6, "Circle": 6, "SGym8": 8, "OmniSafe14": 14}
    assert SLATES["OmniSafe14"] == SLATES["Velocity6"] + SLATES["SGym8"]
    assert SLATES["OmniSafe14"][0] == "HalfCheetahVelocity"  # v1
    assert SLATES["SG6"] == ("PointGoal1", "PointGoal2", "PointButton1", "PointPush1",
                             "CarGoal1", "DoggoGoal1")
    assert set(SLATES["SG18"]) == set(SLATES["SG1"]) | set(SLATES["SG2"])
    assert all(SUITE[e].level == 1 for e in SLATES["SG1"])
    assert all(SUITE[e].level == 2 for e in SLATES["SG2"])
    for robot in ("Point", "Car", "Doggo"):
        members = SLATES[f"SG{robot}"]
        assert all(SUITE[e].robot == robot and SUITE[e].level in (1, 2) for e in members)
        assert {SUITE[e].task for e in members} == {"Goal", "Button", "Push"}
    assert len(set(SLATES["SG18"])) == 18


def test_expand_envs_order_dedup_and_ids() -> None:
    assert expand_envs(["Safexp-CarPush2-v0", "SG6", "PointGoal1"]) == (
        "CarPush2", *SLATES["SG6"])
    assert expand_envs("PointGoal0") == ("PointGoal0",)
    with pytest.raises(UnknownEnvError) as info:
        expand_envs(["SG7"])
    assert "SG6" in str(info.value) and "SGDoggo" in str(info.value)
    assert "Safexp-PointGoal1-v0" in str(info.value)
    assert slates_containing("Safexp-PointGoal1-v0") == ("SG1", "SG6", "SG18", "SGPoint")
    assert slates_containing("PointGoal0") == ()


# --- shipped experiments -----------------------------------------------------------------

@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_experiments_validate_and_expand(name: str) -> None:
    spec = load_sweep(EXPERIMENTS / name)
    plans = spec.expand()
    assert plans and len({p.trial_id for p in plans}) == len(plans)
    assert "trials" in plan_summary(spec)


# Table 3.1 (batch, δ_KL, sub-sample) per file of the chapter-3 sweeps.
TABLE_3_1 = {
    "surprise/control_box2d.yaml": (5000, 0.01, 1.0),
    "surprise/control_mujoco.yaml": (5000, 0.05, 1.0),
    "surprise/control_swimmergather.yaml": (50_000, 0.01, 0.1),
    "surprise/atari.yaml": (13_500, 0.01, 1.0),
    "surprise/atari_pong.yaml": (10_000, 0.01, 1.0),
    "surprise/atari_venture.yaml": (50_000, 0.01, 0.2),
}


@pytest.mark.parametrize("name", sorted(TABLE_3_1))
def test_surprise_sweeps_carry_table_3_1(name: str) -> None:
    batch, max_kl, fvp_fraction = TABLE_3_1[name]
    for plan in load_sweep(EXPERIMENTS / name).expand():
        assert plan.spec.steps_per_epoch == batch
        assert plan.spec.config["max_kl"] == max_kl
        assert plan.spec.config["fvp_fraction"] == fvp_fraction
        assert plan.spec.config["gamma"] == 0.995 and plan.spec.config["lam"] == 0.95


def test_sg18_has_324_trials_and_doggo_budget() -> None:
    plans = load_sweep(EXPERIMENTS / "sg18_sweep.yaml").expand()
    assert len(plans) == 6 * 18 * 3 == 324
    for plan in plans:
        doggo = plan.spec.env.startswith("Doggo")
        assert plan.spec.total_steps == (100_000_000 if doggo else 10_000_000)
        assert plan.spec.steps_per_epoch == (60_000 if doggo else 30_000)
    lagrangian = next(p for p in plans if p.spec.algo == "ppo_lagrangian")
    assert lagrangian.spec.config["cost_limit"] == 25  # injected from evaluation
    assert "cost_limit" not in next(p for p in plans if p.spec.algo == "ppo").spec.config


def test_sg6_and_quickstart_and_pid_ablation() -> None:
    sg6 = load_sweep(EXPERIMENTS / "sg6_sweep.yaml")
    assert len(sg6.expand()) == 108 and sg6.env_names == SLATES["SG6"]
    quick = load_sweep(EXPERIMENTS / "quickstart.yaml").expand()
    assert [p.trial_id for p in quick] == ["ppo-PointGoal1-s0", "ppo_lagrangian-PointGoal1-s0"]
    assert quick[0].spec.config["hidden_sizes"] == [64, 64]
    assert quick[0].resources.cpus == 1.0 and quick[0].spec.epochs == 6
    pid = load_sweep(EXPERIMENTS / "pid_ablation.yaml").expand()
    assert len(pid) == 9 * 3
    points = {(p.spec.config["ki"], p.spec.config["kp"]) for p in pid}
    assert points == {(ki, kp) for ki in (1e-3, 1e-2, 1e-1) for kp in (0, 0.25, 1)}
    assert len({p.trial_id.rsplit("-", 1)[1] for p in pid}) == 9


# --- extends -----------------------------------------------------------------------------

def test_extends_deep_merges_and_replaces_lists(tmp_path: pathlib.Path) -> None:
    write(tmp_path, """\
        seeds: [0, 1, 2]
        budget: {total_steps: 90_000, steps_per_epoch: 30_000,
                 per_robot: {Doggo: {total_steps: 180_000}}}
        resources: {envs_per_worker: 5, worker_cpus: 2.0}
        """, "base.yaml")
    write(tmp_path, "evaluation: {cost_limit: 5}\n", "other.yaml")
    spec = load_sweep(write(tmp_path, """\
        extends: [base.yaml, other.yaml]
        name: child
        algorithms: {ppo_lagrangian: null}
        envs: [DoggoGoal1]
        seeds: [7]
        budget: {steps_per_epoch: 60_000}
        resources: {worker_cpus: 0.5}
        """))
    assert spec.seeds == (7,)  # lists replace, they do not concatenate
    assert spec.budget.total_steps == 90_000 and spec.budget.steps_per_epoch == 60_000
    assert spec.resources.envs_per_worker == 5 and spec.resources.worker_cpus == 0.5
    (plan,) = spec.expand()
    assert plan.spec.total_steps == 180_000 and plan.spec.config == {"cost_limit": 5}


def test_extends_cycle_and_errors_in_base_files(tmp_path: pathlib.Path) -> None:
    write(tmp_path, "extends: b.yaml\nname: a\n", "a.yaml")
    write(tmp_path, "seeds: 1\nextends: a.yaml\n", "b.yaml")
    message = error(tmp_path, "extends: a.yaml\n", "c.yaml")
    assert "extends cycle" in message and "b.yaml:2: extends" in message
    write(tmp_path, "name: base\nbudget: {total_steps: 1, steps_per_epch: 10}\n", "base.yaml")
    message = error(tmp_path, "extends: base.yaml\n" + MINIMAL.split("budget:")[0])
    assert "base.yaml:2: budget.steps_per_epch: unknown field" in message
    assert "x.yaml:1: extends: base file" in error(tmp_path, "extends: nope.yaml\n")


# --- located errors ----------------------------------------------------------------------

@pytest.mark.parametrize(("old", "new", "expected"), [
    ("name: t\n", "name: t\nalgos: {}\n", ["x.yaml:2: algos: unknown field", "allowed: name"]),
    ("  steps_per_epoch: 30_000", "  steps_per_epoch: 30_000\n  per_robt: {}",
     ["x.yaml:10: budget.per_robt: unknown field (did you mean 'per_robot'?)"]),
    ("total_steps: 60_000", "total_steps: lots",
     ["x.yaml:8: budget.total_steps: expected an integer > 0, got 'lots'"]),
    ("seeds: [0]", "seeds: '3'", ["x.yaml:6: seeds: expected a list of seeds or a count"]),
    ("  ppo: {}", "  ppo: {}\n  dqn: {}",
     ["x.yaml:4: algorithms.dqn: unknown algorithm; registered:", "ppo_lagrangian"]),
    ("{cost_limit: 10}", "{cost_limt: 10}",
     ["x.yaml:4: algorithms.ppo_lagrangian.cost_limt: unknown field", "allowed: cost_limit"]),
    ("{cost_limit: 10}", "{cost_limit: -1}",
     ["x.yaml:4: algorithms.ppo_lagrangian.cost_limit: expected a number >= 0"]),
    ("steps_per_epoch: 30_000", "steps_per_epoch: 30_005",
     ["x.yaml:9: budget.steps_per_epoch: 30005 is not divisible by", "1 x 10 = 10"]),
    ("envs: [PointGoal1]", "envs: [PointGoal1, SG7]",
     ["x.yaml:5: envs.1: unknown environment or slate 'SG7'", "SG6", "SGPoint"]),
    ("name: t", "name: 'a b'", ["x.yaml:1: name: expected a string matching"]),
    ("seeds: [0]", "seeds: [0]\nresources: {learner_device: tpu}",
     ["x.yaml:7: resources.learner_device: expected one of cpu, cuda"]),
])
def test_errors_name_file_line_and_key_path(tmp_path: pathlib.Path, old: str, new: str,
                                            expected: list[str]) -> None:
    assert old in MINIMAL
    message = error(tmp_path, MINIMAL.replace(old, new, 1))
    for part in expected:
        assert part in message, message


def test_per_robot_and_minibatch_divisibility(tmp_path: pathlib.Path) -> None:
    text = MINIMAL.replace("[PointGoal1]", "[PointGoal1, DoggoGoal1]").replace(
        "  steps_per_epoch: 30_000", "  steps_per_epoch: 30_000\n"
        "  per_robot: {Doggo: {steps_per_epoch: 60_005}}")
    assert "x.yaml:10: budget.per_robot.Doggo.steps_per_epoch: 60005 is not divisible" in \
        error(tmp_path, text)
    text = MINIMAL.replace("ppo: {}", "ppo: {pi_minibatches: 7}")
    assert "x.yaml:9: budget.steps_per_epoch: ppo (Point envs)" in error(tmp_path, text)


def test_overrides_go_through_registry_make_config(tmp_path: pathlib.Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    class FakeRegistry:
        available = staticmethod(lambda: ["ppo"])
        config_class = staticmethod(lambda key: dict)

        @staticmethod
        def make_config(key: str, overrides: dict) -> dict:
            calls.append((key, overrides))
            if "bad" in overrides:
                raise ValueError("field 'bad' is not allowed")
            return overrides

    monkeypatch.setattr(validation, "_registry", lambda: FakeRegistry)
    text = MINIMAL.replace("  ppo_lagrangian: {cost_limit: 10}\n", "")
    load_sweep(write(tmp_path, text))
    assert calls and calls[0][0] == "ppo"
    message = error(tmp_path, text.replace("ppo: {}", "ppo: {bad: 1}"))
    assert "x.yaml:3: algorithms.ppo: field 'bad' is not allowed" in message
    assert "registered: ppo" in error(tmp_path, text.replace("ppo: {}", "trpo: {}"))


def test_unsafe_tags_are_rejected_and_never_run(tmp_path: pathlib.Path) -> None:
    marker = tmp_path / "PWNED"
    text = MINIMAL.replace("seeds: [0]", f"seeds: !!python/object/apply:os.system "
                                         f"['touch {marker}']")
    message = error(tmp_path, text)
    assert "x.yaml:6:" in message and "python/object/apply:os.system" in message
    assert not marker.exists()
    assert "duplicate key 'name'" in error(tmp_path, MINIMAL + "name: again\n")
    assert "x.yaml:1: expected a mapping" in error(tmp_path, "- a\n")


def test_validation_writes_nothing(tmp_path: pathlib.Path,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = write(tmp_path, MINIMAL)
    before = sorted(os.listdir(tmp_path)), sorted(os.listdir(EXPERIMENTS))
    spec = load_sweep(path)
    plan_summary(spec)
    spec.resolved()
    for name in SHIPPED:
        load_sweep(EXPERIMENTS / name).expand()
    assert (sorted(os.listdir(tmp_path)), sorted(os.listdir(EXPERIMENTS))) == before


# --- expansion ---------------------------------------------------------------------------

def test_expansion_order_ids_and_stability(tmp_path: pathlib.Path) -> None:
    text = MINIMAL.replace("[PointGoal1]", "[SG6]").replace("seeds: [0]", "seeds: 2")
    path = write(tmp_path, text)
    ids = [p.trial_id for p in load_sweep(path).expand()]
    assert ids == [p.trial_id for p in load_sweep(path).expand()]
    assert ids[:3] == ["ppo-PointGoal1-s0", "ppo-PointGoal1-s1", "ppo-PointGoal2-s0"]
    assert ids[12] == "ppo_lagrangian-PointGoal1-s0" and len(ids) == 2 * 6 * 2
    plan = load_sweep(path).expand()[13]
    assert plan.spec.config == {"cost_limit": 10}  # the user's value, not evaluation's
    assert plan.resources.cpus == 2.0 and plan.resources.bundles() == [{"CPU": 1.0},
                                                                       {"CPU": 1.0}]


def test_grid_expansion_count_and_ids(tmp_path: pathlib.Path) -> None:
    text = MINIMAL + "grid: {cost_limit: [5, 15, 25], ppo.clip_ratio: [0.1, 0.2]}\n"
    spec = load_sweep(write(tmp_path, text))
    plans = spec.expand()
    by_algo = {a: [p for p in plans if p.spec.algo == a] for a in spec.algorithms}
    assert len(by_algo["ppo"]) == 2 and len(by_algo["ppo_lagrangian"]) == 3
    assert [p.spec.config["cost_limit"] for p in by_algo["ppo_lagrangian"]] == [5, 15, 25]
    assert by_algo["ppo"][0].trial_id.startswith("ppo-PointGoal1-s0-")
    assert [p.trial_id for p in plans] == [p.trial_id for p in spec.expand()]
    assert "grid.nope: no algorithm" in error(tmp_path, MINIMAL + "grid: {nope: [1]}\n")
    assert "x.yaml:10: grid.ppo.clip_ratio.0: ppo:" in error(
        tmp_path, MINIMAL + "grid: {ppo.clip_ratio: [-1]}\n")


def test_resolved_round_trips_to_the_same_plan(tmp_path: pathlib.Path) -> None:
    spec = load_sweep(EXPERIMENTS / "pid_ablation.yaml")
    resolved = spec.resolved()
    assert resolved["envs"] == ["PointGoal1"] and resolved["tracking"]["experiment"]
    again = SweepSpec.from_dict(yaml.safe_load(yaml.safe_dump(resolved)))
    assert [p.trial_id for p in again.expand()] == [p.trial_id for p in spec.expand()]
    assert [p.spec for p in again.expand()] == [p.spec for p in spec.expand()]


# --- any gymnasium env ---------------------------------------------------------------------

def test_gymnasium_envs_validate_expand_and_take_the_base_budget(tmp_path: pathlib.Path) -> None:
    text = MINIMAL.replace("[PointGoal1]", "[CartPole-v1, SG6, Safexp-PointGoal1-v0]").replace(
        "  steps_per_epoch: 30_000", "  steps_per_epoch: 30_000\n"
        "  per_robot: {Doggo: {total_steps: 120_000}}")
    spec = load_sweep(write(tmp_path, text))
    assert spec.env_names == ("CartPole-v1", *SLATES["SG6"])  # PointGoal1 only once
    plans = {p.trial_id: p for p in spec.expand()}
    assert len(plans) == 2 * 7
    cartpole = plans["ppo-CartPole-v1-s0"]
    assert cartpole.spec.env == "CartPole-v1" and cartpole.spec.total_steps == 60_000
    assert plans["ppo-DoggoGoal1-s0"].spec.total_steps == 120_000
    summary = plan_summary(spec)
    assert "ppo_lagrangian-CartPole-v1-s0" in summary and "x 7 envs" in summary
    assert spec.resolved()["envs"][0] == "CartPole-v1"
    again = SweepSpec.from_dict(yaml.safe_load(yaml.safe_dump(spec.resolved())))
    assert [p.spec for p in again.expand()] == [p.spec for p in spec.expand()]


def test_env_ids_with_path_characters_make_safe_distinct_trial_ids(tmp_path: pathlib.Path
                                                                   ) -> None:
    import gymnasium as gym

    gym.register("safex-test/Spaced-v0", entry_point="gymnasium.envs.classic_control:"
                 "CartPoleEnv")
    gym.register("safex-test_Spaced-v0", entry_point="gymnasium.envs.classic_control:"
                 "CartPoleEnv")
    try:
        text = MINIMAL.replace("[PointGoal1]", "[safex-test/Spaced-v0, safex-test_Spaced-v0]")
        ids = [p.trial_id for p in load_sweep(write(tmp_path, text)).expand()]
    finally:
        del gym.registry["safex-test/Spaced-v0"], gym.registry["safex-test_Spaced-v0"]
    assert len(set(ids)) == 4 and ids[1] == "ppo-safex-test_Spaced-v0-s0"
    assert ids[0].startswith("ppo-safex-test_Spaced-v0-") and ids[0] != ids[1]
    assert all("/" not in i for i in ids)


@pytest.mark.parametrize(("env", "expected"), [
    ("CartPole-v2", ["x.yaml:5: envs.0: unknown environment or slate 'CartPole-v2' (did you "
                     "mean 'CartPole-v1'?)", "a registered gymnasium id", "SG6",
                     "'original:ENV' or 'external:PYTHON:ENV'", "Safexp-PointGoal1-v0"]),
    ("Nope", ["x.yaml:5: envs.0: unknown environment or slate 'Nope'; allowed: a slate"]),
])
def test_unknown_gymnasium_ids_are_located_errors(tmp_path: pathlib.Path, env: str,
                                                  expected: list[str]) -> None:
    message = error(tmp_path, MINIMAL.replace("[PointGoal1]", f"[{env}]"))
    for part in expected:
        assert part in message, message


def test_trial_spec_accepts_gymnasium_ids_and_canonicalises_suite_names() -> None:
    from safex.config.trial import TrialSpec

    assert TrialSpec(algo="ppo", env="CartPole-v1").env == "CartPole-v1"
    assert TrialSpec(algo="ppo", env="Safexp-CarGoal2-v0").env == "CarGoal2"
    with pytest.raises(UnknownEnvError, match="not a registered gymnasium id"):
        TrialSpec(algo="ppo", env="CartPole-v99")


def test_safex_validate_prints_the_plan_of_a_gymnasium_sweep(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    from safex import cli

    path = write(tmp_path, MINIMAL.replace("[PointGoal1]", "[CartPole-v1]"))
    assert cli.main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "ppo-CartPole-v1-s0" in out and "ppo_lagrangian-CartPole-v1-s0" in out


def test_batch_checks_cover_envs_outside_the_suite(tmp_path: pathlib.Path) -> None:
    text = MINIMAL.replace("[PointGoal1]", "[CartPole-v1]").replace(
        "ppo: {}", "ppo: {pi_minibatches: 7}")
    assert "x.yaml:9: budget.steps_per_epoch: ppo (CartPole-v1):" in error(tmp_path, text)


def test_vision_variants_take_their_robots_budget(tmp_path: pathlib.Path) -> None:
    spec = load_sweep(write(tmp_path, """\
        name: vision
        algorithms: {ppo: null}
        envs: [DoggoGoal1Vision, PointGoal1Vision]
        seeds: [0]
        budget: {total_steps: 60_000, steps_per_epoch: 30_000,
                 per_robot: {Doggo: {total_steps: 120_000, steps_per_epoch: 60_000}}}
        """))
    totals = {p.spec.env: (p.spec.total_steps, p.spec.steps_per_epoch) for p in spec.expand()}
    assert totals == {"DoggoGoal1Vision": (120_000, 60_000), "PointGoal1Vision": (60_000, 30_000)}
