"""Fit or refuse: does a trial's placement group fit the cluster it will run on?

Ray Tune waits forever for a placement group no node can hold (printing, after a minute,
that the cluster lacks CPUs). So before any trial starts, the driver compares a trial's
bundles (the learner's, its GPU's, one per rollout worker) with the nodes of the cluster
(the embedded Ray or the one at ``--address``) and either goes on, refuses with an error
that names the ways out, or, with ``--fit``, shrinks the layout to what fits.

Pure Python over plain node descriptions, so the same logic serves ``validate`` (this
machine, no Ray started) and ``submit`` (``ray.nodes()`` of the live cluster).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from safex.config.sweep import Resources, SweepSpec, TrialPlan


class DoesNotFit(ValueError):
    """No node of the cluster can hold a trial of the sweep (the message says what to do)."""

EPS = 1e-9  # Ray keeps fractional resources to 1e-4; anything below this is rounding noise


@dataclass(frozen=True)
class Node:
    """One node's total resources (what a placement group can eventually get there)."""

    node_id: str
    cpus: float
    gpus: float = 0.0
    memory_gib: float = 0.0
    custom: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        memory = f", {self.memory_gib:.1f} GiB" if self.memory_gib else ""
        return f"{self.cpus:g} CPUs, {self.gpus:g} GPUs{memory}"


def nodes_from_ray(ray_nodes: Iterable[Mapping[str, Any]]) -> list[Node]:
    """Alive nodes of ``ray.nodes()``."""
    out = []
    for n in ray_nodes:
        if not n.get("Alive", False):
            continue
        res = dict(n.get("Resources") or {})
        custom = {k: float(v) for k, v in res.items()
                  if k not in ("CPU", "GPU", "memory", "object_store_memory")
                  and not k.startswith(("node:", "accelerator_type:"))}
        out.append(Node(str(n.get("NodeID", "?")), float(res.get("CPU", 0.0)),
                        float(res.get("GPU", 0.0)), float(res.get("memory", 0.0)) / 2**30,
                        custom))
    return out


def cluster_nodes() -> list[Node]:
    """The nodes of the Ray this process is connected to."""
    import ray

    return nodes_from_ray(ray.nodes())


def local_node(num_cpus: int | None = None) -> Node:
    """This machine as the embedded Ray would see it (for plans printed without Ray)."""
    memory = 0.0
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        pass
    return Node("local", float(num_cpus or os.cpu_count() or 1), 0.0, memory)


def _rooms(nodes: Sequence[Node]) -> list[dict[str, float]]:
    return [{"CPU": n.cpus, "GPU": n.gpus, **n.custom} for n in nodes]


def _pack(bundles: Sequence[Mapping[str, float]], free: list[dict[str, float]]) -> bool:
    """Place ``bundles`` into ``free`` (updated in place) first-fit decreasing; all or none."""
    trial = [dict(room) for room in free]
    order = sorted(bundles, key=lambda b: (-b.get("GPU", 0.0), -b.get("CPU", 0.0)))
    for bundle in order:
        for room in trial:
            if all(room.get(k, 0.0) + EPS >= v for k, v in bundle.items()):
                for k, v in bundle.items():
                    room[k] = room.get(k, 0.0) - v
                break
        else:
            return False
    free[:] = trial
    return True


def place(bundles: Sequence[Mapping[str, float]], nodes: Sequence[Node]) -> bool:
    """Whether the bundles can all be placed at once (Tune's PACK strategy may spread a
    group over nodes): first-fit decreasing over the nodes' totals."""
    return _pack(bundles, _rooms(nodes))


def concurrent_fit(bundles: Sequence[Mapping[str, float]], nodes: Sequence[Node],
                   limit: int) -> int:
    """How many such trials run at once here (at most ``limit``), placed one after another
    as Tune starts them."""
    free = _rooms(nodes)
    count = 0
    while count < limit and _pack(bundles, free):
        count += 1
    return count


def _asks(plan: TrialPlan) -> str:
    r = plan.resources
    gpu = f" and {r.gpus:g} GPU" if r.gpus else ""
    custom = "".join(f", {v:g} {k} per bundle" for k, v in r.custom)
    return (f"{r.cpus:g} CPUs{gpu} (learner {r.learner_cpus:g} + {r.num_workers} rollout "
            f"worker{'s' if r.num_workers != 1 else ''} x {r.worker_cpus:g}{custom})")


def refusal(plan: TrialPlan, nodes: Sequence[Node], trials: int,
            fit_hint: str | None) -> str | None:
    """Why no trial of the sweep can be placed (None when it can), with the ways out."""
    if place(plan.resources.bundles(), nodes):
        return None
    biggest = max(nodes, key=lambda n: (n.cpus, n.gpus), default=None)
    where = (f"the biggest node has {biggest.describe()} (cluster: {len(nodes)} node"
             f"{'s' if len(nodes) != 1 else ''}, {sum(n.cpus for n in nodes):g} CPUs, "
             f"{sum(n.gpus for n in nodes):g} GPUs)" if biggest else "the cluster has no nodes")
    others = f" (like all {trials} trials of this sweep)" if trials > 1 else ""
    fit = f"--fit ({fit_hint})" if fit_hint else "--fit (nothing smaller fits either)"
    workers = plan.resources.num_workers
    fewer = (f"fewer rollout_workers (--set resources.rollout_workers={workers - 1})"
             if workers > 1 else "fewer CPUs per actor (--set resources.worker_cpus=0.5 "
                                 "--set resources.learner_cpus=0.5)")
    return (f"trial {plan.trial_id}{others} asks for {_asks(plan)}, which no node can "
            f"hold: {where}. Ways out: {fit}; {fewer}; --address a cluster with bigger "
            "nodes; or --allow-pending on an autoscaling cluster that will add one")


def _cpus(value: float) -> float:
    """Round a CPU share down to 1/100 (Ray takes 1e-4; two decimals read better)."""
    return max(0.01, math.floor(value * 100 + EPS) / 100)


def fit_layout(res: Resources, nodes: Sequence[Node],
               splits: Callable[[int], bool]) -> list[tuple[str, Any, Any]] | None:
    """The smallest change to ``res`` whose trial fits ``nodes``: (key, old, new) triples.

    First the GPU (a CUDA learner where no node has one moves to the CPU), then fewer
    rollout workers (envs per worker kept; ``splits(n)`` says whether every batch still
    splits evenly over n workers), then fractional CPUs for the learner and one worker.
    None when even that cannot be placed (e.g. a custom resource no node has).
    """
    changes: list[tuple[str, Any, Any]] = []
    gpus = 1.0 if res.learner_device == "cuda" else 0.0
    if gpus and not any(n.gpus >= 1.0 for n in nodes):
        changes.append(("learner_device", "cuda", "cpu"))
        gpus = 0.0

    extra = dict(res.custom)

    def bundles(n: int, learner: float, worker: float) -> list[dict[str, float]]:
        return [{"CPU": learner, **extra}, *([{"GPU": gpus, **extra}] if gpus else []),
                *({"CPU": worker, **extra} for _ in range(n))]

    for n in range(res.rollout_workers, 0, -1):
        if splits(n) and place(bundles(n, res.learner_cpus, res.worker_cpus), nodes):
            if n != res.rollout_workers:
                changes.append(("rollout_workers", res.rollout_workers, n))
            return changes
    biggest = max((n.cpus for n in nodes), default=0.0)
    share = biggest / (res.learner_cpus + res.worker_cpus)
    learner, worker = _cpus(res.learner_cpus * share), _cpus(res.worker_cpus * share)
    if not place(bundles(1, learner, worker), nodes):
        return None
    if res.rollout_workers != 1:
        changes.append(("rollout_workers", res.rollout_workers, 1))
    changes += [("learner_cpus", res.learner_cpus, learner), ("worker_cpus", res.worker_cpus,
                                                              worker)]
    return changes


def _splits(spec: SweepSpec) -> Callable[[int], bool]:
    """Whether every batch of the sweep splits evenly over n workers x envs_per_worker."""
    budget = spec.budget
    batches = {budget.steps_per_epoch, *(r.steps_per_epoch for r in budget.per_robot.values()
                                         if r.steps_per_epoch)}
    envs = spec.resources.envs_per_worker
    return lambda n: all(b % (n * envs) == 0 for b in batches)


def _describe(changes: Sequence[tuple[str, Any, Any]], spec: SweepSpec) -> str:
    parts = [f"resources.{k} {old} -> {new}" for k, old, new in changes]
    if any(k == "rollout_workers" for k, _, _ in changes):
        parts.append(f"envs per worker kept ({spec.resources.envs_per_worker}), so each "
                     f"epoch is still {spec.budget.steps_per_epoch:,} steps")
    return ", ".join(parts)


def check_fit(spec: SweepSpec, nodes: Sequence[Node], *, fit: bool = False,
              allow_pending: bool = False) -> tuple[SweepSpec, list[str]]:
    """(the spec to run, lines for the plan), or DoesNotFit before anything starts.

    With ``fit`` a layout that does not fit is shrunk (see ``fit_layout``) and the changes
    become ``--fit`` overrides of the spec, so the plan, MLflow and a resume record them.
    """
    plans = spec.expand()
    plan = plans[0]  # every trial of a sweep shares one layout
    res = spec.resources
    if place(plan.resources.bundles(), nodes):
        at_once = concurrent_fit(plan.resources.bundles(), nodes, res.max_concurrent_trials)
        return spec, [f"fits: {at_once} of max_concurrent_trials {res.max_concurrent_trials} "
                      f"trials at once on {_cluster(nodes)}"]
    changes = fit_layout(res, nodes, _splits(spec))
    if fit and changes:
        sets = [f"resources.{k}={v}" for k, _, new in changes for v in [new]]
        fitted = spec.reapply(spec.overrides.with_fitted(sets))
        bundles = fitted.expand()[0].resources.bundles()
        at_once = concurrent_fit(bundles, nodes, res.max_concurrent_trials)
        return fitted, [f"--fit: {_describe(changes, spec)}",
                        f"fits: {at_once} of max_concurrent_trials "
                        f"{res.max_concurrent_trials} trials at once on {_cluster(nodes)}"]
    if allow_pending:
        return spec, [f"--allow-pending: no current node holds a trial ({_asks(plan)}); "
                      "trials wait (PENDING) until the autoscaler adds a big enough node"]
    hint = _describe(changes, spec) if changes else None
    raise DoesNotFit(refusal(plan, nodes, len(plans), hint))


def _cluster(nodes: Sequence[Node]) -> str:
    return (f"{len(nodes)} node{'s' if len(nodes) != 1 else ''} "
            f"({', '.join(f'{n.cpus:g}' for n in nodes)} CPUs)")
