"""Starting a trial from another trial's parameters: `init_from` (thesis §7.5 transfer).

A source (`safex train` run directory, checkpoint file, MLflow run id or
EXPERIMENT/TRIAL_ID, resolved by `safex.eval.sources` exactly as `safex eval` does) gives
an `InitState`: only the parts asked for, as CPU tensors, so it is small enough to ship to
a Ray trial through the object store. `apply_init` then writes those parts into a fresh
trial's learner through the executor's public state API (`learner_state` /
`load_learner_state`) and broadcasts, so both executors start the same way and the trial's
first epoch samples with the source's policy.

What travels, and why:

* ``policy``: the actor and the observation statistics. The actor was trained on inputs
  normalised with those statistics; without them the same weights would be a different
  policy. They keep updating on the new env's observations from the source's count on.
* ``critics``: the reward and cost value networks (they share the statistics).
* ``multiplier``: λ and the controller's state (the PID integral, smoothed errors, the
  derivative history) and the β∇ average, so a PID-Lagrangian trial continues the source's
  control instead of restarting it at λ₀.

Optimiser states, RNGs and auxiliary models (failure predictors, dynamics models) always
start fresh: they belong to the old task's data. The observation and action spaces must
match (`obs_map: by_name` maps Safety Gym sensors by name instead).
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from safex.config.sweep import TrialPlan
from safex.config.trial import TrialSpec
from safex.eval.sources import PolicySource, resolve_policy

__all__ = ["InitState", "apply_init", "load_init_state", "prepare_sweep_sources",
           "transferred_learner_state"]

_PREFIXES = {"policy": ("actor.",), "critics": ("reward_critic.", "cost_critic.")}
_INPUT_LAYERS = ("actor.mean_net.0.weight", "actor.logits_net.0.weight",
                 "reward_critic.net.0.weight", "cost_critic.net.0.weight")


@dataclass(frozen=True)
class InitState:
    """The parts of a source trial's learner that a new trial starts from."""

    source: str
    """The resolved source: the MLflow run id when there is one, else the checkpoint path
    (what the trial's MLflow run records as the ``init_from`` param)."""
    label: str
    trained_env: str
    algo: str
    parts: tuple[str, ...]
    obs_map: str
    shape: dict[str, Any]
    model_spec: dict[str, Any]
    normalize_obs: bool
    models: dict[str, torch.Tensor]
    obs_stats: dict[str, Any] | None
    penalty: dict[str, Any] | None
    layout: dict[str, tuple[int, int]] | None
    """The source env's named observation slices (Safety Gym envs), for by_name."""


def _layout(env: str) -> dict[str, tuple[int, int]] | None:
    """Named observation slices of a Safety Gym env; None for other families."""
    from safex.envs.factory import env_family, make_env

    if env_family(env) != "safety-gym":
        return None
    made = make_env(env)
    try:
        return {k: (s.start, s.stop) for k, s in made.unwrapped.obs_layout().items()}
    finally:
        made.close()


def _target_shape(env: str) -> dict[str, Any]:
    from safex.envs.factory import make_env
    from safex.envs.vector import env_shape

    made = make_env(env)
    try:
        return env_shape(made.observation_space, made.action_space, env).as_dict()
    finally:
        made.close()


def _describe(shape: Mapping[str, Any]) -> str:
    return (f"observations ({shape['obs_dim']},), {shape['action_kind']} actions "
            f"({shape['action_dim']})")


def from_source(found: PolicySource, parts: Sequence[str], obs_map: str = "exact"
                ) -> InitState:
    """The `parts` of a loaded source."""
    learner = found.learner
    parts = tuple(parts)
    unknown = [p for p in parts if p not in ("policy", "critics", "multiplier")]
    if unknown:
        raise ValueError(f"init_from parts: unknown part {unknown[0]!r}; allowed: policy, "
                         "critics, multiplier")
    if obs_map not in ("exact", "by_name"):
        raise ValueError(f"init_from obs_map: {obs_map!r} is not one of exact, by_name")
    prefixes = tuple(p for part in parts for p in _PREFIXES.get(part, ()))
    models = {k: v.detach().cpu().clone() for k, v in learner["models"].items()
              if k.startswith(prefixes)} if prefixes else {}
    penalty = None
    if "multiplier" in parts:
        penalty = (learner.get("algorithm") or {}).get("penalty") or {}
        if "multiplier" not in penalty:
            raise ValueError(f"{found.label}: init_from parts asks for the multiplier, but "
                             f"the source's algorithm {found.algorithm!r} has none (only "
                             "Lagrangian and PID-Lagrangian algorithms do)")
        penalty = {"multiplier": penalty["multiplier"], "beta": penalty.get("beta")}
    carry_stats = bool({"policy", "critics"} & set(parts))
    return InitState(
        source=found.run_id or str(pathlib.Path(found.checkpoint).resolve()),
        label=found.label, trained_env=found.trained_env, algo=found.algorithm, parts=parts,
        obs_map=obs_map, shape=dict(learner["shape"]), model_spec=dict(learner["model_spec"]),
        normalize_obs=bool(learner["config"].get("normalize_obs", True)), models=models,
        obs_stats=dict(learner["obs_stats"]) if carry_stats else None, penalty=penalty,
        layout=_layout(found.trained_env) if obs_map == "by_name" else None)


def load_init_state(run: str, parts: Sequence[str] = ("policy",), obs_map: str = "exact",
                    tracking_uri: str | None = None,
                    workdir: str | pathlib.Path | None = None) -> InitState:
    """Resolve RUN (`safex.eval.sources.resolve_policy`) and take `parts` of it."""
    return from_source(resolve_policy(run, tracking_uri, workdir), parts, obs_map)


def check_target(init: InitState, env: str, shape: Mapping[str, Any] | None = None) -> None:
    """Refuse a target env whose spaces differ from the source's (sizes, action kind and,
    with obs_map exact, the Safety Gym sensor layout), naming both. λ alone (parts:
    [multiplier]) carries no network and fits any env."""
    if not {"policy", "critics"} & set(init.parts):
        return
    shape = dict(shape) if shape is not None else _target_shape(env)
    same_actions = (shape["action_kind"], shape["action_dim"]) == (
        init.shape["action_kind"], init.shape["action_dim"])
    where = f"init_from {init.label} (trained on {init.trained_env}: {_describe(init.shape)})"
    if not same_actions or (init.obs_map == "exact"
                            and shape["obs_dim"] != init.shape["obs_dim"]):
        hint = (" (init_from obs_map: by_name maps Safety Gym sensors by name)"
                if same_actions and init.obs_map == "exact" else "")
        raise ValueError(f"{where} cannot start a trial on {env} ({_describe(shape)}): the "
                         f"observation and action spaces must match{hint}")
    if init.obs_map == "by_name":
        _check_by_name(init, env)
    elif init.trained_env != env:
        source, target = _layout(init.trained_env), _layout(env)
        if source is not None and target is not None and source != target:
            differ = sorted(k for k in set(source) | set(target)
                            if source.get(k) != target.get(k))
            raise ValueError(f"{where} cannot start a trial on {env}: same size, different "
                             f"sensor layouts (sensors {', '.join(differ)} differ); "
                             "init_from obs_map: by_name maps them by name")


def _check_by_name(init: InitState, env: str) -> None:
    spec = init.model_spec
    if init.layout is None or _layout(env) is None:
        raise ValueError(f"init_from obs_map by_name needs Safety Gym envs on both sides; "
                         f"{init.trained_env} -> {env}")
    if spec.get("policy", "mlp") != "mlp" or int(spec.get("num_contexts", 0)):
        raise ValueError(f"init_from obs_map by_name maps MLP policies without contexts "
                         f"only; {init.label} has policy {spec.get('policy')!r} with "
                         f"{spec.get('num_contexts', 0)} contexts")


def _remap_inputs(init: InitState, target_layout: Mapping[str, tuple[int, int]],
                  obs_dim: int) -> tuple[dict[str, torch.Tensor], dict[str, Any] | None]:
    """Input-layer columns and observation statistics moved sensor by sensor; sensors the
    source lacks get zero weights (ignored at first) and fresh statistics (mean 0, var 1)."""
    assert init.layout is not None
    def width(span: tuple[int, int]) -> int:
        return span[1] - span[0]

    shared = [(init.layout[k], target_layout[k]) for k in sorted(target_layout)
              if k in init.layout and width(init.layout[k]) == width(target_layout[k])]
    models = dict(init.models)
    for key in _INPUT_LAYERS:
        if key in models:
            weight = models[key]
            new = torch.zeros(weight.shape[0], obs_dim, dtype=weight.dtype)
            for (a, b), (c, d) in shared:
                new[:, c:d] = weight[:, a:b]
            models[key] = new
    stats = None
    if init.obs_stats is not None:
        stats = dict(init.obs_stats)
        mean = torch.zeros(obs_dim, dtype=torch.float64)
        var = torch.ones(obs_dim, dtype=torch.float64)
        for (a, b), (c, d) in shared:
            mean[c:d] = torch.as_tensor(init.obs_stats["mean"])[a:b]
            var[c:d] = torch.as_tensor(init.obs_stats["var"])[a:b]
        stats.update(mean=mean, var=var)
    return models, stats


def transferred_learner_state(target: Mapping[str, Any], init: InitState, env: str
                              ) -> dict[str, Any]:
    """`target` (a fresh learner's `state_dict`) with `init`'s parts written in.

    Refuses what would not be the source's policy: other spaces, another architecture
    (the target's config must build the same networks), observation normalisation on one
    side only, a multiplier of another kind.
    """
    check_target(init, env, target["shape"])
    config = target["config"]
    if init.models or init.obs_stats is not None:
        if bool(config.get("normalize_obs", True)) != init.normalize_obs:
            raise ValueError(f"init_from {init.label}: the source was trained with "
                             f"normalize_obs={init.normalize_obs}, this trial has "
                             f"normalize_obs={config.get('normalize_obs')}; set it to match")
        ignore = {"obs_dim"} if init.obs_map == "by_name" else set()
        differ = sorted(k for k in set(init.model_spec) | set(target["model_spec"])
                        if k not in ignore
                        and init.model_spec.get(k) != target["model_spec"].get(k))
        if differ:
            raise ValueError(f"init_from {init.label}: the networks differ in "
                             + ", ".join(f"{k} (source {init.model_spec.get(k)!r}, this "
                                         f"trial {target['model_spec'].get(k)!r})"
                                         for k in differ)
                             + "; set the trial's config to the source's architecture")
    models, stats = init.models, init.obs_stats
    if init.obs_map == "by_name" and init.trained_env != env:
        layout = _layout(env)
        assert layout is not None
        models, stats = _remap_inputs(init, layout, int(target["shape"]["obs_dim"]))
    state = dict(target)
    new_models = dict(target["models"])
    for key, value in models.items():
        if key not in new_models or tuple(new_models[key].shape) != tuple(value.shape):
            raise ValueError(f"init_from {init.label}: parameter {key} "
                             f"{tuple(value.shape)} has no counterpart in this trial's "
                             "networks")
        new_models[key] = value.clone()
    state["models"] = new_models
    if stats is not None and bool(config.get("normalize_obs", True)):
        state["obs_stats"] = {k: (v.clone() if isinstance(v, torch.Tensor) else v)
                              for k, v in stats.items()}
    if init.penalty is not None:
        algorithm = dict(target["algorithm"])
        penalty = dict(algorithm.get("penalty") or {})
        if "multiplier" not in penalty:
            raise ValueError(f"init_from {init.label}: parts asks for the multiplier, but "
                             f"this trial's algorithm {target['algo']!r} has none")
        if set(penalty["multiplier"]) != set(init.penalty["multiplier"]):
            raise ValueError(f"init_from {init.label}: the source's multiplier "
                             f"({init.algo}: {', '.join(sorted(init.penalty['multiplier']))}) "
                             f"is not of this trial's kind ({target['algo']}: "
                             f"{', '.join(sorted(penalty['multiplier']))})")
        penalty.update(init.penalty)
        algorithm["penalty"] = penalty
        state["algorithm"] = algorithm
    return state


def apply_init(loop: Any, init: InitState) -> None:
    """Write `init` into a fresh trial loop's learner and send the policy to its workers
    (any executor: `LocalExecutor` objects or `RayExecutor` actors)."""
    executor = loop.executor
    state = transferred_learner_state(executor.learner_state(), init, loop.spec.env)
    executor.load_learner_state(state)
    executor.broadcast()


def prepare_sweep_sources(plans: Sequence[TrialPlan], tracking_uri: str | None
                          ) -> tuple[list[TrialPlan], dict[str, InitState]]:
    """Resolve and check every trial's `init_from` before any trial starts.

    Returns the plans with `init_from` replaced by the resolved source (an MLflow run id
    when the source has one, else the checkpoint's path: the ``init_from`` param of the
    trial's run) and the InitStates by resolved source. A source that cannot be found or
    does not fit its trial is an error naming the trial.
    """
    loaded: dict[tuple[str, tuple[str, ...], str], InitState] = {}
    shapes: dict[str, dict[str, Any]] = {}
    out, states = [], {}
    for plan in plans:
        spec: TrialSpec = plan.spec
        if spec.init_from is None:
            out.append(plan)
            continue
        key = (spec.init_from, spec.init_parts, spec.init_obs_map)
        try:
            if key not in loaded:
                loaded[key] = load_init_state(spec.init_from, spec.init_parts,
                                              spec.init_obs_map, tracking_uri)
            init = loaded[key]
            if spec.env not in shapes:
                shapes[spec.env] = _target_shape(spec.env)
            check_target(init, spec.env, shapes[spec.env])
        except (OSError, LookupError, ValueError) as exc:
            raise ValueError(f"trial {plan.trial_id}: init_from {spec.init_from!r}: "
                             f"{exc}") from None
        states[init.source] = init
        out.append(dataclasses.replace(
            plan, spec=dataclasses.replace(spec, init_from=init.source)))
    return out, states
