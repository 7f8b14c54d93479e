"""What every algorithm shares: the Batch contract, the Algorithm protocol, advantage
normalisation, critic fitting, and the non-finite guard.

Advantage normalisation (one convention for all algorithms):

* reward advantages are *standardised*, (A_r − mean)/(std + 1e-8): the reward scale is
  arbitrary and PPO's clip / TRPO's δ then mean the same thing on every task;
* cost advantages are only *centred*, A_c − mean: their scale is kept, so a penalty
  λ·A_c (and CPO's b) still trades cost against reward in the units J_C and the cost
  limit are measured in, and a batch with near-constant cost is not blown up to unit
  variance. Centring removes the baseline-like offset that would otherwise push the
  policy's log-probabilities uniformly.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import Tensor, nn

from safex.core.types import Trajectory
from safex.models.actor_critic import ActorCritic
from safex.models.policies import PolicyInputs

__all__ = [
    "Algorithm",
    "AlgorithmBase",
    "Auxiliary",
    "Batch",
    "CriticFitter",
    "NonFiniteLossError",
    "Sequences",
    "check_finite",
    "explained_variance",
    "minibatches",
    "normalize_advantages",
]


@dataclass(frozen=True)
class Sequences:
    """How a recurrent policy's rows form sequences.

    ``rows`` (L, S): the flat batch row of step l of sequence s (whole chunk columns, or
    windows of ``sequence_length`` of them); ``episode_start`` (B,) marks rows whose obs
    starts an episode; ``state`` {name: (B, H)} is the sampled recurrent state before
    each row, so a window can start anywhere with the state the rollout had there.
    """

    rows: Tensor
    episode_start: Tensor
    state: dict[str, Tensor]

    @property
    def count(self) -> int:
        return int(self.rows.shape[1])


@dataclass(frozen=True)
class Batch:
    """One update's data, flat over time×envs (B rows), as torch tensors.

    ``obs`` (B, D) float32 is already normalised by the learner; ``actions`` (B, A) float
    or (B,) int64; ``logp_old`` (B,) log-probs under the sampling policy;
    ``adv_r``/``adv_c`` raw GAE advantages; ``ret_r``/``ret_c`` critic targets;
    ``values_r``/``values_c`` critic predictions before this update (for explained
    variance). ``mean_ep_cost`` is J_C, the mean undiscounted episodic cost of the batch,
    fed to the multiplier / CPO; NaN means no episode finished (Lagrangian variants then
    hold λ, CPO refuses). ``context`` (B,) holds the episode context of context-conditioned
    policies; ``sequences`` the layout recurrent policies need.

    Policy steps never index ``obs`` themselves: they ask for `minibatches` and
    `policy_inputs`, which are rows for feed-forward policies and whole sequences for
    recurrent ones, so one step serves every policy family.
    """

    obs: Tensor
    actions: Tensor
    logp_old: Tensor
    adv_r: Tensor
    adv_c: Tensor
    ret_r: Tensor
    ret_c: Tensor
    values_r: Tensor
    values_c: Tensor
    mean_ep_cost: float
    context: Tensor | None = None
    sequences: Sequences | None = None
    chunks: tuple[Trajectory, ...] = ()

    def __post_init__(self) -> None:
        n = self.obs.shape[0]
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Tensor) and value.shape[0] != n:
                raise ValueError(f"Batch.{f.name} has {value.shape[0]} rows, obs has {n}")
        if self.obs.ndim != 2 or self.actions.ndim not in (1, 2):
            raise ValueError("Batch.obs must be (B, D) and Batch.actions (B, A) or (B,)")

    @property
    def size(self) -> int:
        return int(self.obs.shape[0])

    @property
    def units(self) -> int:
        """What minibatches split: rows, or sequences for a recurrent policy."""
        return self.size if self.sequences is None else self.sequences.count

    def minibatches(self, count: int, generator: torch.Generator) -> Iterator[Tensor]:
        """`count` shuffled selections (rows, or sequence ids) covering the batch once."""
        if self.units % count:
            what = "batch size" if self.sequences is None else "number of sequences"
            raise ValueError(f"{count} minibatches do not divide the {what} {self.units}")
        yield from minibatches(self.units, self.units // count, generator)

    def shuffled_minibatches(self, count: int, generator: torch.Generator, *targets: Tensor
                             ) -> Iterator[tuple[Any, ...]]:
        """(policy inputs, *targets) of each minibatch of `minibatches`, in its order.

        The same selections and numbers as `policy_inputs` + `take` per minibatch, but a
        feed-forward batch is gathered once per pass and each minibatch is a contiguous
        slice of it: one copy of the data instead of ``count`` (a tenth of the policy
        step's time went into the row gathers).
        """
        if self.sequences is not None:
            for selection in self.minibatches(count, generator):
                inputs, rows = self.policy_inputs(selection)
                yield (inputs, *(self.take(t, rows) for t in targets))
            return
        order = torch.cat(list(self.minibatches(count, generator)))
        obs = self.obs[order]
        context = None if self.context is None else self.context[order]
        gathered = [t[order] for t in targets]
        size = self.units // count
        for start in range(0, self.units, size):
            part = slice(start, start + size)
            yield (PolicyInputs(obs[part], None if context is None else context[part]),
                   *(g[part] for g in gathered))

    def subset(self, fraction: float, generator: torch.Generator) -> Tensor:
        """A random ``fraction`` of the rows (or sequences), e.g. for Fisher products."""
        k = max(1, round(fraction * self.units))
        return torch.randperm(self.units, generator=generator)[:k]

    def policy_inputs(self, selection: Tensor | None = None
                      ) -> tuple[PolicyInputs, Tensor | None]:
        """(inputs, flat rows) of a selection; rows None means the whole batch in order.

        A policy's distribution over these inputs has one entry per row of ``rows``, in
        that order; index targets with `take(tensor, rows)`.
        """
        seq = self.sequences
        if seq is None:
            if selection is None:
                return PolicyInputs(self.obs, self.context), None
            context = None if self.context is None else self.context[selection]
            return PolicyInputs(self.obs[selection], context), selection
        grid = seq.rows if selection is None else seq.rows[:, selection]
        flat = grid.reshape(-1)
        first = grid[0]
        return PolicyInputs(
            obs=self.obs[grid],
            context=None if self.context is None else self.context[grid],
            episode_start=seq.episode_start[grid],
            state={k: v[first] for k, v in seq.state.items()},
        ), flat

    @staticmethod
    def take(tensor: Tensor, rows: Tensor | None) -> Tensor:
        return tensor if rows is None else tensor[rows]


class NonFiniteLossError(RuntimeError):
    """A loss, KL or gradient became NaN/inf; ``stats`` holds what the update had so far.

    Raised before the offending optimiser step, so parameters are never corrupted.
    """

    def __init__(self, message: str, stats: Mapping[str, float]) -> None:
        super().__init__(message)
        self.stats: dict[str, float] = dict(stats)


def check_finite(where: str, stats: Mapping[str, float]) -> None:
    """Raise NonFiniteLossError if any value in ``stats`` is NaN/inf."""
    bad = sorted(k for k, v in stats.items() if not math.isfinite(float(v)))
    if bad:
        raise NonFiniteLossError(f"non-finite {', '.join(bad)} in {where}", stats)


@runtime_checkable
class Algorithm(Protocol):
    """What the learner drives, in two phases per epoch.

    ``update_policy`` changes only what rollouts use (the policy); ``fit`` then fits the
    critics and any auxiliary models on the same batch. The trial loop sends the new policy
    to the workers between the two, so fitting overlaps the next epoch's sampling; an
    algorithm whose ``update_policy`` also changes critics would break nothing but that
    overlap. Together they return at least loss_pi, loss_v_r, loss_v_c, kl, entropy,
    clip_frac and lagrange (the λ used; 0 when unconstrained).

    ``state_dict`` covers optimiser states, multiplier state, auxiliary models and the
    shuffling generator — not the actor-critic weights, which the learner checkpoints with
    the models. `AlgorithmBase` supplies the optional hooks.
    """

    def __init__(self, config: Any, models: ActorCritic, seed: int) -> None: ...

    def update_policy(self, batch: Batch) -> dict[str, float]: ...

    def fit(self, batch: Batch) -> dict[str, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...


class Auxiliary(Protocol):
    """A learned model an algorithm owns besides the actor-critic (a dynamics model, a
    trajectory decoder, a failure predictor), with its own optimiser.

    ``transform`` runs between sampling and GAE: it may rewrite the rewards and costs GAE
    will see (intrinsic rewards, shaped costs; (T, N) float64 arrays per chunk, edited in
    place) and returns statistics, logged as they are named (e.g. ``explore/bonus``).
    ``fit`` trains the model on the epoch's batch (``batch.chunks`` has the raw
    trajectories, with `Trajectory.next_obs`) during the fit phase.
    """

    name: str

    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]: ...

    def fit(self, batch: Batch) -> dict[str, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...


class AlgorithmBase:
    """The optional parts of `Algorithm`, with defaults: no auxiliary models, nothing for
    rollouts beyond the weights, and `update` as both phases at once."""

    auxiliaries: tuple[Auxiliary, ...] = ()

    def rollout_spec(self) -> dict[str, Any]:
        """Plain values the workers need to act (e.g. ``num_contexts`` in use)."""
        return {}

    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]:
        """The config's reward scale ρ first (everything after sees ρ·r, as from an env
        with scaled rewards), then the auxiliaries' transforms in order."""
        stats: dict[str, float] = {}
        scale = float(getattr(getattr(self, "config", None), "reward_scale", 1.0))
        if scale != 1.0:
            for reward in rewards:
                reward *= scale
            returns = [ep.ret for chunk in chunks for ep in chunk.episodes]
            stats["reward/scale"] = scale
            stats["reward/ep_ret_scaled"] = (scale * float(np.mean(returns)) if returns
                                             else float("nan"))
        for aux in self.auxiliaries:
            stats.update(aux.transform(chunks, rewards, costs))
        return stats

    def fit_auxiliaries(self, batch: Batch) -> dict[str, float]:
        stats: dict[str, float] = {}
        for aux in self.auxiliaries:
            stats.update(aux.fit(batch))
        return stats

    def advantage_bonuses(self, chunks: Sequence[Trajectory]) -> list[np.ndarray] | None:
        """Per chunk, what auxiliaries add to the reward channel's GAE deltas only (an
        exploration bonus: advantages see it, the critic's targets stay extrinsic); None
        when no auxiliary has one. Called after `transform` on the same chunks."""
        parts = [aux.advantage_bonus(chunks) for aux in self.auxiliaries
                 if hasattr(aux, "advantage_bonus")]
        if not parts:
            return None
        return [sum(p[i] for p in parts) for i in range(len(chunks))]

    def auxiliary_state(self) -> dict[str, Any]:
        return {aux.name: aux.state_dict() for aux in self.auxiliaries}

    def load_auxiliary_state(self, state: Mapping[str, Any]) -> None:
        for aux in self.auxiliaries:
            aux.load_state_dict(state[aux.name])

    def build_auxiliaries(self, config: Any, models: ActorCritic, seed: int) -> None:
        """The auxiliaries the config asks for (``cost_shaping``: the failure predictor;
        ``exploration``: the dynamics model and its intrinsic reward), so every algorithm
        gets them from one place."""
        from safex.algorithms.exploration.bonus import build_exploration
        from safex.algorithms.shaping import build_shaping

        self.auxiliaries = (*self.auxiliaries, *build_shaping(config, models, seed),
                            *build_exploration(config, models, seed))

    def constraint_batch(self, batch: Batch) -> Batch:
        """``batch`` with J_C raised by what auxiliaries add to the episodic cost (shaped
        costs, C⁺), so multipliers and CPO's constraint see the cost GAE saw."""
        offset = sum(float(getattr(aux, "ep_cost_offset", 0.0)) for aux in self.auxiliaries)
        if not offset:
            return batch
        return replace(batch, mean_ep_cost=batch.mean_ep_cost + offset)

    def update_policy(self, batch: Batch) -> dict[str, float]:
        raise NotImplementedError

    def fit(self, batch: Batch) -> dict[str, float]:
        return self.fit_auxiliaries(batch)

    def update(self, batch: Batch) -> dict[str, float]:
        """Both phases back to back (tests, benchmarks, simple callers)."""
        stats = self.update_policy(batch)
        stats.update(self.fit(batch))
        return stats


def standardize(x: Tensor) -> Tensor:
    """(x − mean) / (population std + 1e-8): the batch normalisation of advantages."""
    return (x - x.mean()) / (x.std(unbiased=False) + 1e-8)


def normalize_advantages(batch: Batch) -> tuple[Tensor, Tensor]:
    """(standardised A_r, centred A_c); see the module docstring for why they differ."""
    adv_c = batch.adv_c.float()
    return standardize(batch.adv_r.float()), adv_c - adv_c.mean()


def explained_variance(values: Tensor, targets: Tensor) -> float:
    """1 − Var[target − value]/Var[target]; NaN when the targets are constant."""
    var = float(targets.var(unbiased=False))
    if var == 0.0:
        return math.nan
    return 1.0 - float((targets - values).var(unbiased=False)) / var


def minibatches(n: int, size: int, generator: torch.Generator) -> Iterator[Tensor]:
    """Index tensors of one shuffled epoch; ``size`` must divide ``n`` (check_batch)."""
    if n % size:
        raise ValueError(f"minibatch size {size} does not divide batch size {n}")
    perm = torch.randperm(n, generator=generator)
    yield from perm.split(size)


def clip_and_step(optimizer: torch.optim.Optimizer, params: list[Tensor], max_norm: Any) -> None:
    if max_norm is not None:
        nn.utils.clip_grad_norm_(params, float(max_norm))
    optimizer.step()


class CriticFitter:
    """Fits V and V_C by MSE regression on (ret_r, ret_c) with Adam and shuffled minibatches.

    Both critics see the same permutation (one draw from the algorithm's generator per
    epoch), which halves generator use and keeps determinism simple.
    """

    def __init__(self, models: ActorCritic, config: Any) -> None:
        self.reward_critic = models.reward_critic
        self.cost_critic = models.cost_critic
        self.epochs = int(config.vf_epochs)
        self.minibatches = int(config.vf_minibatches)
        self.max_grad_norm = config.max_grad_norm
        self.opt_r = torch.optim.Adam(self.reward_critic.parameters(), lr=config.vf_lr)
        self.opt_c = torch.optim.Adam(self.cost_critic.parameters(), lr=config.vf_lr)

    def fit(self, batch: Batch, generator: torch.Generator) -> dict[str, float]:
        """Returns the mean minibatch losses of the last epoch, plus explained variances."""
        stats = {
            "explained_var_r": explained_variance(batch.values_r, batch.ret_r),
            "explained_var_c": explained_variance(batch.values_c, batch.ret_c),
        }
        pairs = (
            (self.reward_critic, self.opt_r, batch.ret_r.float(), "loss_v_r"),
            (self.cost_critic, self.opt_c, batch.ret_c.float(), "loss_v_c"),
        )
        for _ in range(self.epochs):
            sums = {"loss_v_r": 0.0, "loss_v_c": 0.0}
            count = 0
            for idx in minibatches(batch.size, batch.size // self.minibatches, generator):
                obs = batch.obs[idx]
                context = None if batch.context is None else batch.context[idx]
                for critic, opt, target, name in pairs:
                    loss = (critic(obs, context) - target[idx]).pow(2).mean()
                    value = loss.detach().item()
                    check_finite("critic fit", {name: value})
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    clip_and_step(opt, list(critic.parameters()), self.max_grad_norm)
                    sums[name] += value
                count += 1
        stats.update({k: v / count for k, v in sums.items()})
        return stats

    def state_dict(self) -> dict[str, Any]:
        return {"opt_r": self.opt_r.state_dict(), "opt_c": self.opt_c.state_dict()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.opt_r.load_state_dict(state["opt_r"])
        self.opt_c.load_state_dict(state["opt_c"])
