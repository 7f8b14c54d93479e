"""Configs of VALOR, VIC and DIAYN (pydantic only, no torch), §4.8.2's values as defaults."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from safex.algorithms.config import AlgoConfig

__all__ = ["OptionConfig", "VICConfig"]


class OptionConfig(AlgoConfig):
    """Option discovery with the §4.8.2 hyperparameters as defaults."""

    gamma: float = Field(0.97, ge=0.0, le=1.0)
    """Discount of the returns in the advantage (0.97, §4.8.2)."""

    lam: float = Field(1.0, ge=0.0, le=1.0)
    """GAE λ; 1 gives the thesis's G_t − V(s_t, c) (Monte-Carlo returns)."""

    policy: str = "lstm"
    """LSTM(64) then an MLP(32) with tanh (§4.8.2)."""

    hidden_sizes: tuple[int, ...] = (32,)
    """The MLP after the LSTM, and the critic's hidden layers."""

    num_contexts: int = Field(64, ge=1)
    """K_max: contexts the policy can be conditioned on (64 in the core comparison)."""

    context_encoding: Literal["onehot", "embedding"] = "embedding"
    """A learned 32-dim context embedding, which consistently helped (§4.5)."""

    normalize_obs: bool = False
    """The decoders see raw states, and so does the policy."""

    vf_epochs: int = Field(1, ge=1)
    """One pass: V(s, c) takes one gradient step per iteration (§4.8.1)."""

    vf_minibatches: int = Field(1, ge=1)
    """One minibatch: that step uses the whole batch (§4.8.1)."""

    pi_lr: float = Field(1e-3, gt=0.0)
    """Adam learning rate of the policy (10⁻³, §4.8.2)."""

    pi_steps: int = Field(1, ge=1)
    """Vanilla policy-gradient Adam steps per iteration."""

    entropy_coef: float = Field(1e-3, ge=0.0)
    """Entropy bonus β (10⁻³ for VALOR and DIAYN; VIC's canonical form uses 0)."""

    decoder_lr: float = Field(1e-3, gt=0.0)
    """Adam learning rate of the decoder (unconfirmed in the thesis; its policy rate)."""

    decoder_steps: int = Field(10, ge=1)
    """Supervised decoder steps per iteration on the epoch's episodes. Unconfirmed in the
    thesis; 10 chosen after a run with 1 step in which the point task's curriculum did not
    grow (that run's results file was not kept; benchmarks/README, VALOR section)."""

    decoder_input_norm: bool = True
    """Standardise what the decoder reads (VALOR's deltas, VIC's and DIAYN's states) by the
    running mean and std of every input it has been fitted on. Not in the thesis (which
    does not describe its decoder's inputs beyond §4.8.2). Why: the point task's deltas are
    small (hundredths), and Adam at 10⁻³ moves each input weight by at most ~10⁻³ a step, so a
    decoder on raw deltas needs thousands of steps before its inputs move its LSTM at all.
    Measured (benchmarks/README.md, the VALOR section): point task, curriculum, seed 10,
    50 paths per iteration: without it K stayed 2 for 1,649 iterations; with it K reached
    61 by iteration 1,083."""

    extrinsic_advantage: Literal["always", "when_rewarded"] = "always"
    """VALOR, VIC: "always" adds normalize(G_t − V(s_t, c)) as §4.8.1 writes it;
    "when_rewarded" leaves it out of a batch whose extrinsic rewards are all zero (the option
    tasks but Ant), where it is only the critic's residual −V scaled to unit variance: noise
    as large as the decoder's signal. DIAYN's return holds its decoder reward: always kept.
    With an `exploration` block the term holds the bonus, so it is always kept then too."""

    curriculum: bool = True
    """Grow K by eq. 4.5 when E[log P_D(c|τ)] ≥ log 0.86; False samples all K_max contexts."""

    k_init: int = Field(1, ge=1)
    """Initial K of the curriculum (1 lies on the chain that shows the thesis's K = 40)."""

    decoder_points: int = Field(11, ge=2)
    """VALOR: states the decoder sees per trajectory (N = 11, so 10 differences)."""

    decoder_cells: int = Field(64, ge=1)
    """VALOR: LSTM cells per direction of the bidirectional decoder (64)."""

    decoder_hidden: tuple[int, ...] = (180, 180)
    """VIC and DIAYN: hidden layers of the MLP decoder (180, 180)."""


class VICConfig(OptionConfig):
    """VIC's canonical form (§4.3): no entropy bonus."""

    entropy_coef: float = Field(0.0, ge=0.0)
    """Entropy bonus β; VIC's canonical form omits it (§4.3)."""
