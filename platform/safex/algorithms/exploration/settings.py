"""The `exploration:` block of an algorithm config (pydantic only: importing a config
class stays free of torch)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["BONUSES", "ExplorationConfig"]

BONUSES = ("surprisal", "learning_progress", "prediction_error", "random")


class ExplorationConfig(BaseModel):
    """The `exploration:` block of an algorithm config (defaults: sparse HalfCheetah's row
    of thesis §3.7.4)."""

    model_config = ConfigDict(frozen=True, extra="forbid", use_attribute_docstrings=True)

    bonus: Literal["surprisal", "learning_progress", "prediction_error", "random"] = "surprisal"
    """Which intrinsic reward (eq. 3.5, 3.8, 3.12, or surprisal under the untrained model)."""

    k: int = Field(1, ge=1)
    """Learning progress compares the model with the one k updates earlier (1 or 10, §3.3.3)."""

    eta0: float = Field(0.001, ge=0.0)
    """η₀ of the bonus scale η₀/max(1, |mean r⁺|): 0.001 for the continuous tasks (§3.7.4)."""

    nonnegative_mean: bool = False
    """Shift scaled bonuses so a negative batch mean becomes 0 (§3.2.2, for tasks with death);
    off, as in the chapter's published script."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layers of the mean and log-std networks ((32,) for MountainCar/Cartpole)."""

    kappa: float = Field(0.001, gt=0.0)
    """KL step size κ of the model update (3.11): 0.001 on the continuous tasks."""

    l2: float = Field(1.0, ge=0.0)
    """L2 penalty α on the model's weight matrices (biases unpenalised), 1 on control tasks."""

    model_batch: int = Field(5000, ge=1)
    """Transitions |d| drawn from the replay memory for each model update (5,000)."""

    subsample: float = Field(1.0, gt=0.0, le=1.0)
    """Fraction of d the KL Hessian is estimated on (1; 0.5 for SwimmerGather and Venture)."""

    memory_steps: int = Field(5_000_000, ge=2)
    """Replay memory capacity in steps (5,000,000 continuous, 1,000,000 Atari)."""

    memory_max_bytes: int = Field(8 * 2**30, ge=1)
    """Refuse memories larger than this many bytes (a typo in memory_steps fails at start)."""

    memory_ram_bytes: int = Field(1 * 2**30, ge=0)
    """Memories up to this size live in RAM; larger ones in memory-mapped files."""

    memory_dir: str | None = None
    """Where memory-mapped replay files go; a fresh temporary directory when None."""
