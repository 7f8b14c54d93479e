"""VALOR, VIC and DIAYN (thesis ch. 4, Algorithm 3) on the trial loop.

Per epoch: complete episodes of a context-conditioned recurrent policy; the decoder scores
them (`transform`, with the decoder as the previous epoch left it); the curriculum may grow
K (eq. 4.5) and the policy takes vanilla policy-gradient Adam steps (`update_policy`); the
critic V(s, c) and the decoder then fit on the same batch while the workers sample the
next epoch (`fit`). Advantages (§4.8.1, spec §5.5):

* VALOR, VIC: Â_t = normalize(log P_D(c|τ)) + normalize(G_t − V(s_t, c)), the first term one
  number per trajectory; G_t is the discounted extrinsic return (GAE with λ = 1);
* DIAYN: the decoder's per-state log P_D(c|s_t) joins the reward before GAE (critic targets
  included), Â_t = normalize(G_t − V(s_t, c)). The sum Σ_{t=0}^{T} has T + 1 states for T
  actions: step t gets log P_D(c|s_t), the last step also log P_D(c|s_T).

The extrinsic reward is the env's (zero on the option tasks but for the Ant fall penalty).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from safex.algorithms.base import Batch, check_finite, standardize
from safex.algorithms.errors import IncompleteEpisodesError
from safex.algorithms.options.config import OptionConfig
from safex.algorithms.options.curriculum import THRESHOLD, grow
from safex.algorithms.options.decoders import MLPDecoder, SequenceDecoder
from safex.algorithms.options.episodes import Episode, complete_episodes, valor_deltas
from safex.algorithms.skeleton import ActorCriticAlgorithm
from safex.core.normalizer import RunningMeanStd
from safex.core.types import Trajectory
from safex.models.actor_critic import ActorCritic

__all__ = ["DIAYN", "VALOR", "VIC"]


class _OptionDiscovery(ActorCriticAlgorithm):
    kind = ""

    def __init__(self, config: OptionConfig, models: ActorCritic, seed: int) -> None:
        if models.spec is None or models.spec.num_contexts < 1:
            raise ValueError("option discovery needs a context-conditioned policy")
        obs_dim, k_max = models.spec.obs_dim, config.num_contexts
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed + 31_337)
            self.decoder: torch.nn.Module = (
                SequenceDecoder(obs_dim, k_max, config.decoder_cells) if self.kind == "valor"
                else MLPDecoder(obs_dim, k_max, config.decoder_hidden))
        self.decoder_opt = torch.optim.Adam(self.decoder.parameters(), lr=config.decoder_lr)
        # Statistics of the decoder's inputs (`decoder_input_norm`); exact, no prior count.
        self.decoder_norm = RunningMeanStd(obs_dim, epsilon=1e-8)
        self.pi_opt = torch.optim.Adam(models.actor.parameters(), lr=config.pi_lr)
        self.k = config.k_init if config.curriculum else k_max
        self._episodes: list[tuple[int, Episode]] = []
        self._scores = np.zeros(0)
        self._k_batch = min(self.k, k_max)
        super().__init__(config, models, seed)

    def rollout_spec(self) -> dict[str, Any]:
        return {"num_contexts": int(min(self.k, self.config.num_contexts))}

    # ------------------------------------------------------------ decoder
    def _decoder_inputs(self, episodes: Sequence[Episode]) -> np.ndarray:
        """What the decoder reads, raw: VALOR (E, N − 1, D) deltas, VIC (E, D) final states,
        DIAYN (ΣT + 1, D) states."""
        if self.kind == "valor":
            return np.stack([valor_deltas(e.states, self.config.decoder_points)
                             for e in episodes])
        if self.kind == "vic":
            return np.stack([e.states[-1] for e in episodes])
        return np.concatenate([e.states for e in episodes])

    def _decode(self, raw: np.ndarray) -> Tensor:
        """Logits over the batch's K contexts in use, inputs standardised if configured."""
        if self.config.decoder_input_norm:
            raw = self.decoder_norm.normalize(raw)
        return self.decoder(torch.as_tensor(raw, dtype=torch.float32))[..., :self._k_batch]

    def _decoder_logits(self, episodes: Sequence[Episode]) -> Tensor:
        """Logits of P_D(·|τ) per episode (VALOR: the trajectory; VIC: its final state)."""
        return self._decode(self._decoder_inputs(episodes))

    @staticmethod
    def _true_log_probs(logits: Tensor, contexts: Tensor) -> Tensor:
        return torch.log_softmax(logits, -1).gather(1, contexts[:, None]).squeeze(1)

    def _state_log_probs(self, episode: Episode) -> Tensor:
        """DIAYN: log P_D(c|s_t) for t = 0 … T."""
        logits = self._state_logits(episode)
        return torch.log_softmax(logits, -1)[:, episode.context]

    def _state_logits(self, episode: Episode) -> Tensor:
        """DIAYN's per-state logits over the batch's K contexts in use."""
        return self._decode(episode.states)

    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]:
        """Every algorithm's transform (ρ·r, the auxiliaries: `exploration`, ...), then the
        decoder's scores of the batch's complete episodes."""
        stats = super().transform(chunks, rewards, costs)
        self._episodes = []
        # The decoder's softmax runs over the contexts the batch could have drawn (K of the
        # curriculum when it was sampled), not all K_max: P_D(c|τ) of a K-way choice.
        self._k_batch = self.rollout_spec()["num_contexts"]
        for i, chunk in enumerate(chunks):
            episodes = complete_episodes(chunk)
            covered = sum(e.stop - e.start for e in episodes)
            if covered != chunk.num_steps:
                raise IncompleteEpisodesError(
                    f"{self.kind}: a worker chunk holds {chunk.num_steps - covered} steps of "
                    "unfinished episodes; choose steps_per_epoch so that each env's rows "
                    "per chunk are a multiple of the episode length")
            self._episodes += [(i, e) for e in episodes]
        episodes = [e for _, e in self._episodes]
        with torch.no_grad():
            if self.kind == "diayn":
                per_state = [self._state_log_probs(e).numpy() for e in episodes]
                for (i, e), logp in zip(self._episodes, per_state, strict=True):
                    bonus = logp[:-1].astype(np.float64)
                    bonus[-1] += float(logp[-1])
                    rewards[i][e.start:e.stop, e.column] += bonus
                scores = np.array([float(p.mean()) for p in per_state])
                hits = [float((self._state_logits(e).argmax(-1) == e.context).float().mean())
                        for e in episodes]
            else:
                contexts = torch.as_tensor([e.context for e in episodes])
                logits = self._decoder_logits(episodes)
                scores = self._true_log_probs(logits, contexts).numpy().astype(np.float64)
                hits = (logits.argmax(-1) == contexts).float().numpy()
        self._scores = scores
        return {**stats, "options/log_p": float(scores.mean()),
                "options/accuracy": float(np.mean(hits)), "options/episodes": float(len(episodes))}

    # ------------------------------------------------------------ policy
    def _trajectory_term(self, batch: Batch) -> Tensor:
        """normalize(log P_D(c|τ)) on every step of its trajectory (VALOR, VIC)."""
        term = torch.zeros(batch.size)
        if self.kind == "diayn" or not len(self._scores):
            return term
        scores = torch.as_tensor(self._scores, dtype=torch.float32)
        scores = standardize(scores)
        offsets = np.cumsum([0] + [c.num_steps for c in batch.chunks])
        for (i, e), score in zip(self._episodes, scores, strict=True):
            n = batch.chunks[i].rewards.shape[1]
            rows = offsets[i] + np.arange(e.start, e.stop) * n + e.column
            term[torch.as_tensor(rows)] = score
        return term

    def advantages(self, batch: Batch) -> Tensor:
        """Â_t of §4.8.1 per batch row (see the module doc and `extrinsic_advantage`). An
        exploration bonus lives in ``adv_r`` (its GAE deltas), so a batch with one counts
        as rewarded: "when_rewarded" must not drop the bonus with the critic's residual."""
        term = self._trajectory_term(batch)
        bonus = any(hasattr(aux, "advantage_bonus") for aux in self.auxiliaries)
        if (self.kind != "diayn" and self.config.extrinsic_advantage == "when_rewarded"
                and not bonus and not any(np.any(chunk.rewards) for chunk in batch.chunks)):
            return term
        return standardize(batch.adv_r.float()) + term

    def update_policy(self, batch: Batch) -> dict[str, float]:
        cfg = self.config
        adv = self.advantages(batch)
        inputs, rows = batch.policy_inputs()
        actions, adv = batch.take(batch.actions, rows), batch.take(adv, rows)
        actor = self.models.actor
        for _ in range(cfg.pi_steps):
            dist = actor.distribution(inputs)
            entropy = dist.entropy().mean()
            loss = -(dist.log_prob(actions) * adv).mean() - cfg.entropy_coef * entropy
            check_finite(f"{self.kind} policy step", {"loss_pi": float(loss.detach())})
            self.pi_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.pi_opt.step()
        with torch.no_grad():
            dist = actor.distribution(inputs)
            kl = float((batch.take(batch.logp_old, rows) - dist.log_prob(actions)).mean())
            entropy_after = float(dist.entropy().mean())
        mean_log_p = float(self._scores.mean()) if len(self._scores) else -math.inf
        k_before = self.k
        if cfg.curriculum:  # here, not in fit: the next epoch's sampling uses the new K
            self.k = grow(self.k, cfg.num_contexts, mean_log_p, THRESHOLD)
        return {"loss_pi": float(loss.detach()), "kl": kl, "entropy": entropy_after,
                "clip_frac": 0.0, "lagrange": 0.0, "options/K": float(self.k),
                "options/K_grew": float(self.k > k_before)}

    # ------------------------------------------------------------ fit
    def fit_extras(self, batch: Batch) -> dict[str, float]:
        """The decoder, after the critics (the skeleton's fit phase)."""
        episodes = [e for _, e in self._episodes]
        contexts = torch.as_tensor([e.context for e in episodes])
        raw = self._decoder_inputs(episodes)
        # The statistics take this batch in before the decoder fits it, so the decoder is
        # fitted on the scale it will score the next batch with.
        self.decoder_norm.update(raw.reshape(-1, raw.shape[-1]))
        loss = torch.zeros(())
        for _ in range(self.config.decoder_steps):
            logits = self._decode(raw)
            if self.kind == "diayn":
                labels = torch.as_tensor(np.concatenate(
                    [np.full(len(e.states), e.context) for e in episodes]))
                loss = torch.nn.functional.cross_entropy(logits, labels)
            else:
                loss = -self._true_log_probs(logits, contexts).mean()
            check_finite(f"{self.kind} decoder", {"decoder_loss": float(loss.detach())})
            self.decoder_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.decoder_opt.step()
        return {"options/decoder_loss": float(loss.detach())}

    # ------------------------------------------------------------ checkpoints
    def extra_state(self) -> dict[str, Any]:
        return {"decoder": self.decoder.state_dict(),
                "decoder_opt": self.decoder_opt.state_dict(),
                "pi_opt": self.pi_opt.state_dict(), "k": self.k,
                "decoder_norm": self.decoder_norm.state_dict()}

    def load_extra_state(self, state: Mapping[str, Any]) -> None:
        self.decoder.load_state_dict(state["decoder"])
        self.decoder_opt.load_state_dict(state["decoder_opt"])
        self.pi_opt.load_state_dict(state["pi_opt"])
        self.k = int(state["k"])
        if "decoder_norm" in state:  # checkpoints from before decoder_input_norm lack it
            self.decoder_norm.load_state_dict(state["decoder_norm"])


class VALOR(_OptionDiscovery):
    """Decoder on the trajectory's state differences (bidirectional LSTM)."""

    kind = "valor"


class VIC(_OptionDiscovery):
    """Decoder on the final state."""

    kind = "vic"


class DIAYN(_OptionDiscovery):
    """Decoder on every state; its log-likelihood is a per-step reward."""

    kind = "diayn"
