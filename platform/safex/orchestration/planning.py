"""The lines a plan prints under its trial table: fit, env steps, time and core-hours.

Shared by ``safex validate``, ``submit --dry-run`` (this machine, as the embedded Ray would
see it) and ``submit`` (the nodes of the live cluster, once connected).
"""

from __future__ import annotations

from collections.abc import Sequence

from safex.config.sweep import SweepSpec
from safex.orchestration import estimate as est
from safex.orchestration.placement import DoesNotFit, Node, check_fit, concurrent_fit, local_node


def plan_notes(spec: SweepSpec, nodes: Sequence[Node] | None = None,
               notes: Sequence[str] | None = None, *, num_cpus: int | None = None,
               probe: bool = False, estimate_for: Sequence[str] = ()) -> list[str]:
    """Fit notes (computed here unless given) and the estimate on ``nodes`` (None: this
    machine) and on each ``estimate_for`` NODESxCORES cluster; a target the layout does not
    fit gets the estimate ``--fit`` would give there."""
    here = nodes is None
    nodes = list(nodes) if nodes else [local_node(num_cpus)]
    if notes is None:
        try:
            notes = check_fit(spec, nodes)[1]
        except DoesNotFit as exc:
            notes = [f"does not fit {'this machine' if here else 'the cluster'}: {exc}"]
    figures = est.probe(spec) if probe else est.cached_probe() or est.builtin_figures()
    limit = spec.resources.max_concurrent_trials
    targets = [(f"{'this machine' if here else 'the cluster'} ({len(nodes)} node"
                f"{'s' * (len(nodes) != 1)}, {sum(n.cpus for n in nodes):g} CPUs)", nodes)]
    for text in estimate_for:
        count, cores = est.parse_cluster(text)
        targets.append((f"{count} nodes x {cores} cores",
                        [Node(f"n{i}", float(cores)) for i in range(count)]))
    lines = est.estimate_lines(spec, figures, [])
    capped = False
    for name, target in targets:
        layout = spec
        at_once = concurrent_fit(spec.expand()[0].resources.bundles(), target, limit)
        if at_once == 0:  # how long it would take there with --fit
            try:
                layout = check_fit(spec, target, fit=True)[0]
            except DoesNotFit:
                lines.append(f"  {name}: a trial does not fit, not even with --fit")
                continue
            name += " with --fit"
            at_once = concurrent_fit(layout.expand()[0].resources.bundles(), target, limit)
        capped |= at_once == limit and target is not nodes
        lines += est.estimate_lines(layout, figures, [est.Cluster(name, at_once)])[2:]
    if capped:
        lines.append(f"  (max_concurrent_trials {limit} caps the trials at once: "
                     "--set resources.max_concurrent_trials=N)")
    return [*notes, *lines]
