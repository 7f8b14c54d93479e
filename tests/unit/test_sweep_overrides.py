"""Command-line overrides (--set, --scale, --only) and the fit-or-refuse check, without Ray."""

from __future__ import annotations

import pathlib
import re
import textwrap
import time

import pytest
import yaml

from safex import cli
from safex.config import SweepConfigError, SweepOverrides, load_sweep, plan_summary
from safex.orchestration.placement import (
    DoesNotFit,
    Node,
    check_fit,
    concurrent_fit,
    fit_layout,
    nodes_from_ray,
    place,
)

REPO = pathlib.Path(__file__).resolve().parents[2]
SG18 = REPO / "experiments" / "sg18_sweep.yaml"


def _error(path: pathlib.Path, **overrides: object) -> str:
    with pytest.raises(SweepConfigError) as info:
        load_sweep(path, SweepOverrides(**overrides))  # type: ignore[arg-type]
    return str(info.value)


# --- --set --------------------------------------------------------------------------------

def test_set_edits_dotted_paths_with_yaml_values() -> None:
    spec = load_sweep(SG18, SweepOverrides(sets=(
        "budget.total_steps=200_000", "resources.rollout_workers=1",
        "algorithms.cpo.cost_limit=10", "algorithms.ppo.hidden_sizes=[32, 32]",
        "algorithms.pid_lagrangian.ki=1e-3", "tracking.experiment=small")))
    assert spec.budget.total_steps == 200_000 and spec.resources.rollout_workers == 1
    assert spec.algorithms["cpo"] == {"cost_limit": 10}
    assert spec.algorithms["ppo"]["hidden_sizes"] == [32, 32]
    assert spec.algorithms["pid_lagrangian"]["ki"] == 0.001  # YAML 1.2 float, as in files
    assert spec.experiment == "small"
    cpo = next(p for p in spec.expand() if p.spec.algo == "cpo")
    assert cpo.spec.config["cost_limit"] == 10  # not the injected evaluation.cost_limit 25
    assert next(p for p in spec.expand() if p.spec.algo == "trpo").spec.config == {}
    # The file's own values elsewhere, and Doggo's own budget, are untouched.
    assert spec.budget.per_robot["Doggo"].total_steps == 100_000_000
    assert "overrides (command line): --set budget.total_steps=200_000" in plan_summary(spec)


def test_set_problems_are_located_at_the_override_with_the_files_messages(
        tmp_path: pathlib.Path) -> None:
    assert _error(SG18, sets=("budget.total_steps=0",)) == (
        "--set budget.total_steps=0: budget.total_steps: expected an integer > 0, got 0: "
        "Input should be greater than 0")
    typo = _error(SG18, sets=("algorithms.cpo.cost_limt=10",))
    assert typo.startswith("--set algorithms.cpo.cost_limt=10: algorithms.cpo.cost_limt: "
                           "unknown field (did you mean 'cost_limit'?); allowed: ")
    assert _error(SG18, sets=("algorithms.cop.cost_limit=1",)) == (
        "--set algorithms.cop.cost_limit=1: algorithms.cop: 'cop' is not an algorithm of this "
        "sweep (ppo, ppo_lagrangian, trpo, trpo_lagrangian, cpo, pid_lagrangian); add it with "
        "--set algorithms.cop={}")
    assert "--set resources.learner_device=tpu: resources.learner_device: expected one of " \
           "cpu, cuda" in _error(SG18, sets=("resources.learner_device=tpu",))
    assert "expected KEY=VALUE" in _error(SG18, sets=("budget",))
    assert "is 3, not a mapping" in _error(SG18, sets=("seeds.x=1",))
    # A problem in the file itself still points at the file and line.
    path = tmp_path / "x.yaml"
    path.write_text(SG18.read_text().replace("name: sg18-sweep", "name: sg18 sweep")
                    .replace("extends: base/", f"extends: {SG18.parent}/base/"))
    assert _error(path, sets=("seeds=1",)).startswith(f"{path}:3: name: expected a string")


# --- --scale ------------------------------------------------------------------------------

def test_scale_multiplies_every_budget_in_whole_epochs_keeping_the_batch() -> None:
    spec = load_sweep(SG18, SweepOverrides(scale=0.01))
    # 10M x 0.01 = 100k = 3.33 epochs of 30k -> 3 epochs; Doggo 1M = 16.7 of 60k -> 17.
    assert spec.budget.total_steps == 90_000 and spec.budget.steps_per_epoch == 30_000
    doggo = spec.budget.per_robot["Doggo"]
    assert (doggo.total_steps, doggo.steps_per_epoch) == (1_020_000, 60_000)
    plans = {p.spec.env: p.spec for p in spec.expand() if p.spec.seed == 0
             and p.spec.algo == "ppo"}
    assert plans["PointGoal1"].epochs == 3 and plans["DoggoPush2"].epochs == 17
    assert sum(p.spec.total_steps for p in spec.expand()) == 6 * 3 * (12 * 90_000
                                                                       + 6 * 1_020_000)
    tiny = load_sweep(SG18, SweepOverrides(scale=1e-9))  # never below one epoch
    assert tiny.budget.total_steps == 30_000 and tiny.budget.per_robot["Doggo"].total_steps \
        == 60_000
    assert _error(SG18, scale=0.0) == "--scale 0: expected a number > 0, got 0.0"


def test_scale_gives_a_robot_with_its_own_batch_its_own_whole_epochs(
        tmp_path: pathlib.Path) -> None:
    path = tmp_path / "x.yaml"
    path.write_text(textwrap.dedent("""\
        name: t
        algorithms: {ppo: {}}
        envs: [PointGoal1, CarGoal1]
        seeds: [0]
        budget:
          total_steps: 100_000
          steps_per_epoch: 10_000
          per_robot: {Car: {steps_per_epoch: 20_000}}
        """))
    spec = load_sweep(path, SweepOverrides(scale=0.25))
    # 25k -> 2 (rounded half to even from 2.5) epochs of 10k; Car: 25k / 20k = 1.25 -> 1.
    assert spec.budget.total_steps == 20_000
    assert spec.budget.per_robot["Car"].total_steps == 20_000
    after = load_sweep(path, SweepOverrides(sets=("budget.total_steps=300000",), scale=0.5))
    assert after.budget.total_steps == 150_000  # --set first, then --scale
    assert after.budget.per_robot["Car"].total_steps == 160_000  # 7.5 -> 8 epochs of 20k


# --- --only -------------------------------------------------------------------------------

def test_only_selects_trials_and_keeps_their_ids() -> None:
    full = {p.trial_id: p for p in load_sweep(SG18).expand()}
    spec = load_sweep(SG18, SweepOverrides(only=("algorithm=cpo,ppo", "env=SG1,PointGoal2",
                                                 "seed=0")))
    plans = spec.expand()
    assert len(plans) == 2 * 10 * 1
    assert [p.spec.algo for p in plans[:1]] == ["ppo"]  # the file's order, not the list's
    for plan in plans:
        assert full[plan.trial_id].spec == plan.spec
    assert spec.env_names[-1] == "PointGoal2" and spec.seeds == (0,)
    assert _error(SG18, only=("algorithm=ppo,sac",)) == (
        "--only algorithm=ppo,sac: algorithms: not in this sweep: sac; its algorithms: ppo, "
        "ppo_lagrangian, trpo, trpo_lagrangian, cpo, pid_lagrangian")
    assert "--only env=PointGoal0: envs: not in this sweep: PointGoal0; its envs: " \
           "PointGoal1" in _error(SG18, only=("env=PointGoal0",))
    assert _error(SG18, only=("seed=7",)) == (
        "--only seed=7: seeds: not in this sweep: 7; its seeds: 0, 1, 2")
    assert "KEY one of algorithm, env, seed" in _error(SG18, only=("robot=Point",))


def test_only_drops_the_grid_of_algorithms_it_leaves_out(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "x.yaml"
    path.write_text(textwrap.dedent("""\
        name: t
        algorithms: {ppo: {}, pid_lagrangian: {}}
        envs: [PointGoal1]
        seeds: [0]
        budget: {total_steps: 60_000, steps_per_epoch: 30_000}
        grid: {pid_lagrangian.ki: [0.001, 0.01], kp: [0, 1]}
        """))
    assert len(load_sweep(path).expand()) == 1 + 4
    only_ppo = load_sweep(path, SweepOverrides(only=("algorithm=ppo",)))
    assert [p.trial_id for p in only_ppo.expand()] == ["ppo-PointGoal1-s0"]
    assert only_ppo.grid == {}


def test_overridden_spec_records_and_round_trips(tmp_path: pathlib.Path) -> None:
    overrides = SweepOverrides(sets=("resources.rollout_workers=1",), scale=0.01,
                               only=("algorithm=ppo", "env=SG6"))
    spec = load_sweep(SG18, overrides)
    assert SweepOverrides.from_dict(overrides.as_dict()) == overrides
    assert overrides.args() == ["--set", "resources.rollout_workers=1", "--scale", "0.01",
                                "--only", "algorithm=ppo", "env=SG6"]
    # The resolved form (MLflow's resolved_sweep.yaml) is the smaller sweep as a file.
    path = tmp_path / "resolved.yaml"
    path.write_text(yaml.safe_dump(spec.resolved()))
    again = load_sweep(path)
    assert [(p.trial_id, p.spec) for p in again.expand()] == [
        (p.trial_id, p.spec) for p in spec.expand()]
    # reapply rebuilds from the data read once, with other overrides.
    assert len(spec.reapply(SweepOverrides()).expand()) == 324


def test_cli_validate_takes_overrides_and_reports_their_errors(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", str(SG18), "--scale", "0.001", "--only", "algorithm=ppo",
                     "env=PointGoal1", "--set", "resources.rollout_workers=1"]) == 0
    out = capsys.readouterr().out
    assert "overrides (command line): --set resources.rollout_workers=1 --scale 0.001 " \
           "--only algorithm=ppo env=PointGoal1" in out
    assert "trials: 3 = 1 algorithms x 1 envs x 3 seeds" in out
    assert "total env steps: 90,000" in out
    assert cli.main(["validate", str(SG18), "--set", "seeds=-1"]) == 2
    assert "--set seeds=-1: seeds: a seed count n means seeds 0..n-1 and must be >= 1" in \
        capsys.readouterr().err


# --- fit or refuse ------------------------------------------------------------------------

def test_place_packs_bundles_first_fit_decreasing() -> None:
    three = [{"CPU": 1.0}, {"CPU": 1.0}, {"CPU": 1.0}]
    assert not place(three, [Node("a", 2)])
    assert place(three, [Node("a", 1), Node("b", 2)])  # PACK may spread a group
    assert place([{"CPU": 0.5}, {"CPU": 0.5}], [Node("a", 1)])
    assert not place([{"CPU": 1.0}, {"GPU": 1.0}], [Node("a", 8)])
    assert place([{"CPU": 1.0}, {"GPU": 1.0}], [Node("a", 8), Node("g", 1, gpus=1)])
    assert not place([{"CPU": 1.0, "big": 1.0}], [Node("a", 8)])
    assert place([{"CPU": 1.0, "big": 1.0}], [Node("a", 8), Node("b", 1, custom={"big": 1})])
    # Two 1.5-CPU trials on 4 CPUs; a third needs 4.5.
    assert concurrent_fit([{"CPU": 0.5}, {"CPU": 1.0}], [Node("a", 4)], limit=8) == 2
    assert concurrent_fit([{"CPU": 0.5}, {"CPU": 1.0}], [Node("a", 4)], limit=1) == 1


def test_nodes_from_ray_reads_alive_nodes_only() -> None:
    nodes = nodes_from_ray([
        {"NodeID": "h", "Alive": True, "Resources": {"CPU": 1.0, "memory": 2.0 * 2**30,
                                                     "node:127.0.0.1": 1.0,
                                                     "object_store_memory": 1e9}},
        {"NodeID": "w", "Alive": True, "Resources": {"CPU": 2.0, "GPU": 1.0, "big": 2.0}},
        {"NodeID": "d", "Alive": False, "Resources": {"CPU": 64.0}},
    ])
    assert nodes == [Node("h", 1.0, 0.0, 2.0, {}), Node("w", 2.0, 1.0, 0.0, {"big": 2.0})]


def test_sg18_is_refused_on_two_cores_with_the_ways_out() -> None:
    spec = load_sweep(SG18)
    with pytest.raises(DoesNotFit) as info:
        check_fit(spec, [Node("local", 2, memory_gib=7.5)])
    assert str(info.value) == (
        "trial ppo-PointGoal1-s0 (like all 324 trials of this sweep) asks for 3 CPUs "
        "(learner 1 + 2 rollout workers x 1), which no node can hold: the biggest node has "
        "2 CPUs, 0 GPUs, 7.5 GiB (cluster: 1 node, 2 CPUs, 0 GPUs). Ways out: --fit "
        "(resources.rollout_workers 2 -> 1, envs per worker kept (10), so each epoch is "
        "still 30,000 steps); fewer rollout_workers (--set resources.rollout_workers=1); "
        "--address a cluster with bigger nodes; or --allow-pending on an autoscaling "
        "cluster that will add one")
    same, notes = check_fit(spec, [Node("local", 2)], allow_pending=True)
    assert same is spec and notes[0].startswith("--allow-pending: no current node holds")
    fine, notes = check_fit(spec, [Node("a", 8)])
    assert fine is spec and notes == [
        "fits: 2 of max_concurrent_trials 4 trials at once on 1 node (8 CPUs)"]


def test_fit_shrinks_workers_then_cpus_and_records_the_change() -> None:
    spec = load_sweep(SG18)
    fitted, notes = check_fit(spec, [Node("local", 2)], fit=True)
    assert fitted.resources.rollout_workers == 1 and fitted.resources.envs_per_worker == 10
    assert fitted.budget == spec.budget
    assert fitted.overrides.fitted == ("resources.rollout_workers=1",)
    assert notes[0] == ("--fit: resources.rollout_workers 2 -> 1, envs per worker kept (10), "
                        "so each epoch is still 30,000 steps")
    assert "--fit (resources.rollout_workers=1)" in plan_summary(fitted)
    one_core, _ = check_fit(spec, [Node("local", 1)], fit=True)
    r = one_core.resources
    assert (r.rollout_workers, r.learner_cpus, r.worker_cpus) == (1, 0.5, 0.5)
    # Fewer workers only where the batch still splits: 30k over 3 x 7 envs does not.
    res = load_sweep(SG18, SweepOverrides(sets=("resources.rollout_workers=4",
                                                "resources.envs_per_worker=5"))).resources
    assert fit_layout(res, [Node("a", 4)], lambda n: 30_000 % (n * 5) == 0) == [
        ("rollout_workers", 4, 3)]
    assert fit_layout(res, [Node("a", 4)], lambda n: n in (4, 2, 1)) == [
        ("rollout_workers", 4, 2)]
    cuda = load_sweep(SG18, SweepOverrides(sets=("resources.learner_device=cuda",)))
    assert fit_layout(cuda.resources, [Node("a", 3)], lambda n: True) == [
        ("learner_device", "cuda", "cpu")]
    assert fit_layout(spec.resources, [], lambda n: True) is None


# --- the estimate ---------------------------------------------------------------------------

def test_trial_rate_and_sweep_estimate_by_hand() -> None:
    from safex.orchestration import estimate as est

    figures = est.Figures("test", {"PointGoal1": 2000.0, "CarGoal1": 1000.0},
                          {"ppo": 1e-4, "trpo": 2e-4}, {"ppo": 5e-4, "trpo": 5e-4})
    spec = load_sweep(SG18, SweepOverrides(sets=("resources.rollout_workers=1",
                                                 "resources.worker_cpus=0.5"),
                                           only=("algorithm=ppo,trpo",
                                                 "env=PointGoal1,CarGoal1", "seed=0")))
    plans = {p.trial_id: p for p in spec.expand()}
    # ppo on PointGoal1: sampling 1 worker x 2000 x 0.5 CPU = 1000/s, i.e. 1e-3 s/step, the
    # fit (5e-4 s/step) hidden behind it, then the policy step 1e-4: 1 / 1.1e-3 steps/s.
    assert est.trial_rate(plans["ppo-PointGoal1-s0"], figures) == pytest.approx(1 / 1.1e-3)
    assert est.trial_rate(plans["trpo-CarGoal1-s0"], figures) == pytest.approx(1 / 2.2e-3)
    # A fit longer than the sampling it overlaps sets the pace: 2e-4 + max(2e-3, 3e-3).
    slow_fit = est.Figures("test", figures.sample_sps, figures.policy_s_per_step,
                           {"trpo": 3e-3})
    assert est.trial_rate(plans["trpo-CarGoal1-s0"], slow_fit) == pytest.approx(1 / 3.2e-3)
    # No fit figure at all (an old probe): the fit counts as hidden.
    no_fit = est.Figures("test", figures.sample_sps, figures.policy_s_per_step)
    assert est.trial_rate(plans["ppo-CarGoal1-s0"], no_fit) == pytest.approx(1 / 2.1e-3)
    result = est.estimate(list(plans.values()), figures, at_once=2)
    # 10M steps in 30,000-step epochs: 334 whole epochs, 10,020,000 steps.
    steps = 334 * 30_000
    seconds = {"ppo-PointGoal1-s0": steps * 1.1e-3, "ppo-CarGoal1-s0": steps * 2.1e-3,
               "trpo-PointGoal1-s0": steps * 1.2e-3, "trpo-CarGoal1-s0": steps * 2.2e-3}
    assert result.trial_seconds == pytest.approx(seconds)
    assert result.steps_per_robot == {"Point": 2 * 10**7, "Car": 2 * 10**7}
    # 1.5 CPUs per trial; two slots, longest first onto the least loaded:
    # 22 | 21, then 12 onto the 21 slot, 11 onto the 22 one -> 33 units each.
    assert result.core_hours == pytest.approx(sum(seconds.values()) * 1.5 / 3600)
    assert result.wall_s == pytest.approx(steps * 3.3e-3)
    # An algorithm without figures takes the mean of the others of its kind: a new
    # on-policy method is not priced like a replay learner's gradient steps, nor the reverse.
    assert figures.policy("cpo") == pytest.approx(1.5e-4)
    mixed = est.Figures("test", {}, {}, {"ppo": 2e-4, "trpo": 4e-4, "sac": 0.03, "td3": 0.05})
    assert mixed.fit("focops") == pytest.approx(3e-4)
    assert mixed.fit("ddpg_lagrangian") == pytest.approx(0.04)
    # A built-in env without a trial-layout figure: its robot's Goal1 rate x run G's ratio;
    # one outside the table: CarGoal1 x Point's Button and level-2 ratios.
    builtin = est.builtin_figures()
    table, trial = est.ENV_SPS, est.TRIAL_SAMPLE_SPS
    assert builtin.sps("PointPush1")[0] == pytest.approx(
        trial["PointGoal1"] * table["PointPush1"] / table["PointGoal1"])
    sps, how = builtin.sps("CarButton2")
    assert sps == pytest.approx(trial["CarGoal1"] * table["PointButton1"] / table["PointGoal1"]
                                * table["PointGoal2"] / table["PointGoal1"])
    assert how and builtin.sps("PointGoal1")[1] is None
    assert builtin.sps("CartPole-v1") == (None, None)
    # Safety-Gymnasium's version of a Safety Gym task runs the same scene on the same
    # engine: it takes the Safexp-* task's figure, and says so.
    assert builtin.sps("SafetyCarButton2-v0") == (sps, f"CarButton2's figure ({how})")
    assert builtin.sps("SafetyPointGoal1-v0") == (trial["PointGoal1"], "PointGoal1's figure")
    assert est.human(90) == "90 s" and est.human(3 * 86400) == "3.0 days"
    assert est.parse_cluster("8x32") == (8, 32)
    with pytest.raises(ValueError, match="NODESxCORES"):
        est.parse_cluster("8")


def test_cli_plan_prints_steps_per_robot_and_days_here_and_on_a_cluster(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        tmp_path: pathlib.Path) -> None:
    monkeypatch.setenv("SAFEX_CACHE", str(tmp_path))  # no probe cached: built-in figures
    from safex.orchestration import estimate as est

    monkeypatch.setattr(est, "PROBE_DIR", tmp_path)
    assert cli.main(["submit", str(SG18), "--dry-run", "--num-cpus", "2",
                     "--estimate-for", "8x32"]) == 0
    out = capsys.readouterr().out
    assert "env steps per robot: Point 1,080,000,000, Car 1,080,000,000, Doggo " \
           "10,800,000,000" in out
    assert f"estimate from {est.BUILTIN_SOURCE}" in out
    assert "does not fit this machine: trial ppo-PointGoal1-s0" in out
    assert re.search(r"this machine \(1 node, 2 CPUs\) with --fit: [\d.]+ days wall clock, "
                     r"[\d,]+ core-hours \(1 trials at once\)", out), out[-1500:]
    assert re.search(r"8 nodes x 32 cores: [\d.]+ days wall clock, [\d,]+ core-hours "
                     r"\(4 trials at once\)", out)


def test_custom_resources_go_into_every_bundle_and_the_fit_check() -> None:
    spec = load_sweep(SG18, SweepOverrides(sets=("resources.custom={sim_node: 0.5}",)))
    assert spec.expand()[0].resources.bundles() == [
        {"CPU": 1.0, "sim_node": 0.5}, {"CPU": 1.0, "sim_node": 0.5},
        {"CPU": 1.0, "sim_node": 0.5}]
    big = Node("big", 64)  # many CPUs, no sim_node: nothing fits there
    with pytest.raises(DoesNotFit, match=r"x 1, 0.5 sim_node per bundle\)"):
        check_fit(spec, [big])
    # Three bundles x 0.5 need 1.5 sim_node: two nodes of 1 hold one trial between them.
    _, notes = check_fit(spec, [big, Node("s1", 2, custom={"sim_node": 1}),
                                Node("s2", 2, custom={"sim_node": 1})])
    assert notes[0].startswith("fits: 1 of max_concurrent_trials 4")
    assert "resources.custom.x: expected a number > 0" in _error(
        SG18, sets=("resources.custom={x: 0}",))


def test_probe_measures_here_and_is_reused_from_its_cache(tmp_path: pathlib.Path) -> None:
    import json

    from safex.learners.learner import Learner
    from safex.orchestration import estimate as est
    from safex.workers.rollout import RolloutWorker

    path = tmp_path / "x.yaml"
    path.write_text(textwrap.dedent("""\
        name: t
        algorithms: {ppo: {hidden_sizes: [8]}}
        envs: [PointGoal0]
        seeds: [0]
        budget: {total_steps: 3000, steps_per_epoch: 1000}
        """))
    spec = load_sweep(path)
    start = time.perf_counter()
    figures = est.probe(spec, steps=300, cache=tmp_path)
    wall = time.perf_counter() - start
    assert set(figures.sample_sps) == {"PointGoal0"}
    assert set(figures.policy_s_per_step) == set(figures.fit_s_per_step) == {"ppo"}
    sps = figures.sample_sps["PointGoal0"]
    policy, fit = figures.policy_s_per_step["ppo"], figures.fit_s_per_step["ppo"]
    # The probe timed 300 sampled steps, one policy step and one fit on 300 steps inside
    # this call.
    assert 300 / sps + 300 * (policy + fit) < wall
    # Measured again here the same way (10 envs, the untrained policy, after a warm-up):
    # the probe's figures are those of this machine, within what the load on it does to
    # two timings taken seconds apart (one slowed down more than the other: seen within
    # 1.5x on 2 loaded cores, and once outside it with two more jobs on them; 4x allowed).
    worker = RolloutWorker("PointGoal0", 10, 0)
    acting = Learner("ppo", worker.shape, 0, config=spec.trial_config("ppo"))
    worker.set_weights(acting.get_weights())
    worker.sample(100)
    rates = []
    for _ in range(3):  # the best of three: a timing is only ever slowed down
        start = time.perf_counter()
        trajectory = worker.sample(300)
        rates.append(300 / (time.perf_counter() - start))
    assert max(rates) / 4 < sps < 4 * max(rates), (sps, rates)
    learner = Learner("ppo", worker.shape, 0, config=spec.trial_config("ppo"), batch_size=300)
    start = time.perf_counter()
    learner.update_policy([trajectory])
    stepped = time.perf_counter()
    learner.fit()
    mine = ((stepped - start) / 300, (time.perf_counter() - stepped) / 300)
    assert mine[0] / 4 < policy < 4 * mine[0], (policy, mine)
    assert mine[1] / 4 < fit < 4 * mine[1], (fit, mine)
    cached = tmp_path / f"probe-{est.probe_key()}.json"
    data = json.loads(cached.read_text())
    data["sample_sps"]["PointGoal0"] = 1234.0  # what a second probe must reuse, not remeasure
    cached.write_text(json.dumps(data))
    again = est.probe(spec, steps=300, cache=tmp_path)
    assert again.sample_sps["PointGoal0"] == 1234.0
    assert est.cached_probe(tmp_path).sample_sps == again.sample_sps
    assert est.cached_probe(tmp_path / "none") is None
    # A cache from before the fit was timed apart is measured again, not misread.
    data.pop("policy_s_per_step")
    cached.write_text(json.dumps(data))
    assert est.cached_probe(tmp_path) is None


@pytest.mark.slow
def test_probe_measures_whole_episode_and_off_policy_algorithms(tmp_path):
    """Option discovery learns from whole episodes only (the probe's 300 steps are not):
    it is timed on one chunk of the sweep's own layout. An off-policy key is timed on
    gradient steps, scaled to its update_to_data."""
    import safex.orchestration.estimate as est

    path = tmp_path / "mixed.yaml"
    path.write_text(textwrap.dedent("""\
        name: mixed
        algorithms:
          valor: {hidden_sizes: [16], num_contexts: 4}
          td3: {hidden_sizes: [16], update_to_data: 2.0, warmup_steps: 650, batch_size: 64}
        envs: [safex/OptionPoint-v0]
        seeds: [0]
        budget: {total_steps: 1300, steps_per_epoch: 650}
        resources: {rollout_workers: 1, envs_per_worker: 10}
        """))
    figures = est.probe(load_sweep(path), steps=300, cache=tmp_path)
    assert set(figures.policy_s_per_step) == {"valor", "td3"}
    assert figures.fit_s_per_step["valor"] > 0
    # td3: 100 timed gradient steps over 300 env steps, scaled to 2 per env step
    assert figures.fit_s_per_step["td3"] > 20 * figures.policy_s_per_step["td3"]
