"""How long a sweep takes: env steps per robot, wall-clock time and core-hours.

A trial's epoch is its policy step (the part sampling waits for) followed by the next
batch's sampling, with the critics' fit running beside that sampling on the learner's core
(`TrialRunner`'s overlapped loop). Per env step that is ``policy_s + max(1 / (workers x
sample_sps), fit_s)``, each part slowed by the share of a core the layout reserves for it
(0.5 CPU: half speed). A trial's duration is its budget over that rate, its core-hours that
duration times the CPUs it reserves, and the sweep's wall clock the longest of the slots
that trials run in at once (longest trials first onto the least loaded slot).

The figures come from ``--probe`` (a short measurement on this machine, cached per machine
and code version) or, without one, from the built-in figures below; the source is printed
with every estimate. The built-in ones are the paper protocol's networks and batch (the
slate sweeps); `tests/unit/test_estimate_recorded.py` checks them against the SG6 run's
recorded trials that ran on an otherwise idle machine.
"""

from __future__ import annotations

import heapq
import json
import os
import pathlib
import platform
import time
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from safex.algorithms.errors import IncompleteEpisodesError
from safex.config.sweep import SweepSpec, TrialPlan
from safex.envs.sgym_nav import SGYM_NAV
from safex.envs.suite import SUITE, VISION_SUITE

BUILTIN_SOURCE = ("built-in figures (benchmarks/README.md: env_throughput run G, end_to_end "
                  "2026-12-15, the SG6 run's idle CarGoal1 trials 2026-12-23; 2-core VM)")
# Env steps/s of one bare env on one core, resets included (env_throughput.py, run G): only
# their ratios within a robot are used, to carry a robot's measured sampling rate to its
# other tasks and levels.
ENV_SPS: dict[str, float] = {
    "PointGoal0": 15_581, "PointGoal1": 4_668, "PointGoal2": 743, "PointButton1": 2_548,
    "PointPush1": 1_711, "CarGoal1": 2_120, "DoggoGoal1": 1_494,
}
# Sampling steps/s of one rollout worker (10 envs, the policy acting) as a trial runs it.
# PointGoal1: end_to_end.py, Ray 1 worker overlapped, sample 5.00 s per 30,000 steps
# (2026-12-15, 9b425e0). CarGoal1: the SG6 run's four CarGoal1 trials that ran alone,
# median perf/sample_s 14.89 s per 30,000 (2026-12-23, f604879). Doggo has no trial-layout
# measure: run G's bare figure times Car's trial/bare ratio (0.95, the lower of the two).
TRIAL_SAMPLE_SPS: dict[str, float] = {
    "PointGoal1": 6_000, "CarGoal1": 2_015, "DoggoGoal1": 1_494 * 2_015 / 2_120,
}
# Policy-step seconds per 30,000-step batch (batch building included): the SG6 run's idle
# CarGoal1 trials' median perf/update_s (paper protocol, one policy thread). The PPO-based
# keys whose own trials ran beside other work take pid_lagrangian's (the same PPO step).
POLICY_S_PER_30K: dict[str, float] = {
    "ppo": 3.49, "ppo_lagrangian": 3.49, "ppo_penalty": 3.49, "pid_lagrangian": 3.49,
    "trpo": 2.61, "trpo_lagrangian": 2.69, "cpo": 3.43,
}
# Critic fit seconds per 30,000 (both critics), hidden behind sampling when shorter: the
# same trials' median perf/fit_s.
FIT_S_PER_30K = 6.25
# Off-policy keys: seconds per gradient step at their defaults ((256, 256), batch 256, one
# thread, a 60-dim observation), `benchmarks/offpolicy_update.py` (2026-12-24, 938f902,
# load average 5.4 on 2 cores: beside other work, so on the high side).
# A trial's fit is update_to_data of them per env step; its policy phase only fills the buffer.
OFF_POLICY_S_PER_UPDATE: dict[str, float] = {
    "ddpg": 29.7e-3, "ddpg_lagrangian": 52.5e-3, "sac": 28.9e-3, "sac_lagrangian": 48.0e-3,
    "sac_pid": 44.2e-3, "td3": 25.5e-3, "td3_lagrangian": 44.8e-3, "td3_pid": 42.3e-3,
}
PROBE_DIR = pathlib.Path(os.environ.get("SAFEX_CACHE", pathlib.Path.home() / ".cache" /
                                        "safex"))


@dataclass(frozen=True)
class Figures:
    """Sampling steps/s per env (one worker, policy included, one core), and the policy
    step's and the critics' fit seconds per env step per algorithm."""

    source: str
    sample_sps: dict[str, float]
    policy_s_per_step: dict[str, float]
    fit_s_per_step: dict[str, float] = field(default_factory=dict)
    derived: dict[str, str] = field(default_factory=dict)  # env -> how its figure was made

    def sps(self, env: str) -> tuple[float | None, str | None]:
        if env in self.sample_sps:
            return self.sample_sps[env], self.derived.get(env)
        if env in SGYM_NAV:  # the same scene on the same engine as its Safexp-* task
            original = f"{SGYM_NAV[env].robot}{SGYM_NAV[env].task}{SGYM_NAV[env].level}"
            sps, how = self.sps(original)
            return sps, (f"{original}'s figure" + (f" ({how})" if how else "")
                         if sps is not None else None)
        return _derive(env, self.sample_sps)

    def policy(self, algo: str) -> float:
        return _or_mean(self.policy_s_per_step, algo)

    def fit(self, algo: str) -> float:
        return _or_mean(self.fit_s_per_step, algo) if self.fit_s_per_step else 0.0


def _or_mean(table: Mapping[str, float], key: str) -> float:
    """An algorithm without a figure takes the mean of its kind's (on-policy or replay):
    a new method is near the existing ones of its kind until a probe measures it, and an
    off-policy gradient step costs a hundred times an on-policy one's share per env step."""
    if key in table:
        return table[key]
    from safex.learners import is_off_policy  # lazy: the registry imports every algorithm

    kind = is_off_policy(key)
    peers = [v for k, v in table.items() if is_off_policy(k) == kind] or list(table.values())
    return sum(peers) / len(peers)


def builtin_figures() -> Figures:
    sample, derived = dict(TRIAL_SAMPLE_SPS), {}
    for env, bare in ENV_SPS.items():
        spec = SUITE[env]
        base = f"{spec.robot}Goal1"
        if env not in sample and base in TRIAL_SAMPLE_SPS:
            sample[env] = TRIAL_SAMPLE_SPS[base] * bare / ENV_SPS[base]
            derived[env] = f"{base}'s trial rate x run G's {env}/{base} ratio"
    policy = {a: s / 30_000 for a, s in POLICY_S_PER_30K.items()}
    fit = {a: FIT_S_PER_30K / 30_000 for a in POLICY_S_PER_30K}
    policy.update(dict.fromkeys(OFF_POLICY_S_PER_UPDATE, 0.0))
    fit.update(OFF_POLICY_S_PER_UPDATE)  # at update_to_data 1, their default
    return Figures(BUILTIN_SOURCE, sample, policy, fit, derived)


def _derive(env: str, known: Mapping[str, float]) -> tuple[float | None, str | None]:
    """A suite env without a figure: its robot's Goal1 figure times the task and level
    ratios measured on Point (Button1/Goal1, Push1/Goal1, Goal2/Goal1, Goal0/Goal1)."""
    spec = SUITE.get(env)
    if spec is None:
        return None, None
    base = known.get(f"{spec.robot}Goal1")
    point = {k: known.get(f"Point{k}") for k in ("Goal0", "Goal1", "Goal2", "Button1",
                                                 "Push1")}
    if base is None or any(v is None for v in point.values()):
        return None, None
    task = point[f"{spec.task}1"] / point["Goal1"] if spec.task != "Goal" else 1.0  # type: ignore[operator]
    level = point[f"Goal{spec.level}"] / point["Goal1"]  # type: ignore[operator]
    return base * task * level, f"{spec.robot}Goal1 x Point's {spec.task}/{spec.level} ratios"


@dataclass(frozen=True)
class Cluster:
    """What the estimate runs on: a name for the plan and how many trials run at once."""

    name: str
    at_once: int


@dataclass(frozen=True)
class Estimate:
    steps_per_robot: dict[str, int]
    trial_seconds: dict[str, float]
    core_hours: float
    wall_s: float
    unknown: list[str]


def trial_rate(plan: TrialPlan, figures: Figures) -> float | None:
    """Env steps/s of one trial with its layout (None: no figure for its env)."""
    sps, _ = figures.sps(plan.spec.env)
    if sps is None:
        return None
    res = plan.resources
    learner_share = min(1.0, res.learner_cpus)
    sample = plan.spec.num_workers * sps * min(1.0, res.worker_cpus)
    fit = figures.fit(plan.spec.algo) / learner_share
    return 1.0 / (figures.policy(plan.spec.algo) / learner_share + max(1.0 / sample, fit))


def estimate(plans: Sequence[TrialPlan], figures: Figures, at_once: int) -> Estimate:
    steps: dict[str, int] = defaultdict(int)
    seconds: dict[str, float] = {}
    unknown = []
    for plan in plans:
        steps[_robot(plan.spec.env)] += plan.spec.total_steps
        rate = trial_rate(plan, figures)
        if rate is None:
            unknown.append(plan.trial_id)
        else:  # whole epochs: the last one is full even where the budget ends inside it
            seconds[plan.trial_id] = plan.spec.epochs * plan.spec.steps_per_epoch / rate
    cpus = {p.trial_id: p.resources.cpus for p in plans}
    core_hours = sum(s * cpus[t] for t, s in seconds.items()) / 3600
    return Estimate(dict(steps), seconds, core_hours, _makespan(seconds.values(), at_once),
                    unknown)


def _robot(env: str) -> str:
    spec = SUITE.get(env) or VISION_SUITE.get(env) or SGYM_NAV.get(env)
    return spec.robot if spec is not None else env


def _makespan(durations: Iterable[float], slots: int) -> float:
    """Longest-first list scheduling onto ``slots`` parallel slots."""
    loads = [0.0] * max(1, slots)
    heapq.heapify(loads)
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def human(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _hours(value: float) -> str:
    return f"{value:,.0f}" if value >= 10 else f"{value:.2g}"


def estimate_lines(spec: SweepSpec, figures: Figures, clusters: Sequence[Cluster]) -> list[str]:
    """Plan lines: env steps per robot, then wall clock and core-hours per cluster."""
    plans = spec.expand()
    steps: dict[str, int] = defaultdict(int)
    for plan in plans:
        steps[_robot(plan.spec.env)] += plan.spec.total_steps
    lines = ["env steps per robot: " + ", ".join(f"{r} {s:,}" for r, s in steps.items())]
    derived = sorted({p.spec.env for p in plans if figures.sps(p.spec.env)[1]})
    lines.append(f"estimate from {figures.source}"
                 + (f"; {len(derived)} envs without a figure of their own take a related "
                    "one's (their Safexp-* task's, or their robot's Goal1 figure times "
                    "Point's task and level ratios)" if derived else ""))
    for cluster in clusters:
        est = estimate(plans, figures, cluster.at_once)
        if est.unknown and not est.trial_seconds:
            lines.append(f"  {cluster.name}: no figure for these envs (run with --probe)")
            continue
        lines.append(f"  {cluster.name}: {human(est.wall_s)} wall clock, "
                     f"{_hours(est.core_hours)} core-hours ({cluster.at_once} trials at once)"
                     + (f"; {len(est.unknown)} trials without a figure left out "
                        "(--probe measures them)" if est.unknown else ""))
    return lines


# ------------------------------------------------------------------------------ the probe
def probe_key() -> str:
    """Machine and code version: a probe is only reused where both are the same."""
    from safex import __version__

    try:
        code = str(max(p.stat().st_mtime_ns for p in
                       pathlib.Path(__file__).resolve().parents[1].rglob("*.py")))
    except ValueError:
        code = "?"
    return f"{platform.node()}-{os.cpu_count()}cpu-{platform.machine()}-v{__version__}-{code}"


OFF_POLICY_PROBE_UPDATES = 100


def probe(spec: SweepSpec, steps: int = 3_000, cache: pathlib.Path | None = None,
          refresh: bool = False) -> Figures:
    """Measure sampling steps/s per env, and the policy step's and the critics' fit
    seconds per step per algorithm, here.

    One rollout worker (10 envs, untrained policy) per env of the sweep for ``steps``
    steps, and one learner update (policy step, then critics, timed apart) per algorithm on
    such a batch. Cached under ``SAFEX_CACHE`` (default ~/.cache/safex) by ``probe_key()``;
    cached envs and algorithms are not measured again.
    """
    from safex.learners import is_off_policy, make_learner
    from safex.workers.rollout import RolloutWorker

    path = (cache or PROBE_DIR) / f"probe-{probe_key()}.json"
    stored: dict[str, Any] = {"sample_sps": {}, "policy_s_per_step": {}, "fit_s_per_step": {}}
    if path.exists() and not refresh:
        stored = {**stored, **json.loads(path.read_text())}
    sample = dict(stored["sample_sps"])
    policy, fit = dict(stored["policy_s_per_step"]), dict(stored["fit_s_per_step"])
    trajectory: Any = None
    shape: Any = None

    first = next(iter(spec.algorithms))
    # An off-policy learner's cost is its gradient steps, update_to_data per env step: the
    # probe times OFF_POLICY_PROBE_UPDATES of them (no warm-up) and scales to the config's.
    off_policy = {a: is_off_policy(a) for a in spec.algorithms}

    def probe_config(algo: str) -> dict[str, Any]:
        config = dict(spec.trial_config(algo))
        if off_policy[algo]:
            config.update(warmup_steps=0, update_to_data=OFF_POLICY_PROBE_UPDATES / steps)
        return config

    def gradient_step_scale(algo: str) -> float:
        if not off_policy[algo]:
            return 1.0
        from safex.algorithms import make_config

        ratio = make_config(algo, spec.trial_config(algo)).update_to_data
        return ratio / (OFF_POLICY_PROBE_UPDATES / steps)

    def measure(env: str) -> float:
        nonlocal trajectory, shape
        worker = RolloutWorker(env, 10, 0)
        acting = make_learner(first, worker.shape, 0, config=probe_config(first),
                              batch_size=steps)
        worker.set_weights(acting.get_weights())
        worker.sample(100)  # warm-up: first resets, lazy allocations
        start = time.perf_counter()
        trajectory, shape = worker.sample(steps), worker.shape
        return steps / (time.perf_counter() - start)

    for env in spec.env_names:
        if env not in sample:
            sample[env] = measure(env)
    missing = [a for a in spec.algorithms if a not in policy or a not in fit]
    if missing and trajectory is None:
        measure(spec.env_names[0])
    def timed_update(algo: str, chunk: Any, rows: int) -> tuple[float, float]:
        """(policy-step, fit) seconds per env step of one update on `chunk`."""
        learner = make_learner(algo, chunk_shape, 0, config=probe_config(algo), batch_size=rows)
        start = time.perf_counter()
        learner.update_policy([chunk])
        stepped = time.perf_counter()
        learner.fit()
        return ((stepped - start) / rows,
                (time.perf_counter() - stepped) / rows * gradient_step_scale(algo))

    for algo in missing:
        chunk_shape = shape
        try:
            policy[algo], fit[algo] = timed_update(algo, trajectory, steps)
        except IncompleteEpisodesError:
            # Whole episodes only (option discovery): one chunk of the sweep's own layout.
            trial = next(p.spec for p in spec.expand() if p.spec.algo == algo)
            worker = RolloutWorker(trial.env, trial.envs_per_worker, 0)
            chunk_shape = worker.shape
            worker.set_weights(make_learner(algo, chunk_shape, 0, config=probe_config(algo))
                               .get_weights())
            chunk = worker.sample(trial.steps_per_worker)
            policy[algo], fit[algo] = timed_update(algo, chunk, trial.steps_per_worker)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"key": probe_key(), "sample_sps": sample,
                                "policy_s_per_step": policy, "fit_s_per_step": fit},
                               indent=1))
    return Figures(f"--probe on this machine ({path})", sample, policy, fit)


def cached_probe(cache: pathlib.Path | None = None) -> Figures | None:
    path = (cache or PROBE_DIR) / f"probe-{probe_key()}.json"
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    if "policy_s_per_step" not in data:  # a probe from before the fit was timed apart
        return None
    return Figures(f"--probe on this machine, cached ({path})", data["sample_sps"],
                   data["policy_s_per_step"], data.get("fit_s_per_step", {}))


def parse_cluster(text: str) -> tuple[int, int]:
    """``8x32`` -> (8 nodes, 32 cores)."""
    nodes, sep, cores = text.lower().partition("x")
    if not sep or not nodes.isdigit() or not cores.isdigit() or not int(nodes) or \
            not int(cores):
        raise ValueError(f"--estimate-for expects NODESxCORES, e.g. 8x32, got {text!r}")
    return int(nodes), int(cores)
