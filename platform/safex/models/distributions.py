"""The two action distributions safex policies produce, and the operations the trust-region
steps need on them (a detached copy, a row subset), in one place.

Every policy returns a distribution whose `log_prob(a)` and `entropy()` are already one
value per row: `Independent(Normal, 1)` for Box actions (the diagonal Gaussian's terms
summed over action dimensions, exactly `Normal(...).log_prob(a).sum(-1)`) and
`Categorical` for Discrete ones. `kl_divergence` works on both.
"""

from __future__ import annotations

from torch import Tensor
from torch.distributions import Categorical, Distribution, Independent, Normal

__all__ = ["detached", "diagonal_gaussian", "rows_of"]


def diagonal_gaussian(mean: Tensor, std: Tensor) -> Independent:
    return Independent(Normal(mean, std, validate_args=False), 1, validate_args=False)


def detached(dist: Distribution) -> Distribution:
    """The same distribution with its parameters cut from the graph (π_old)."""
    if isinstance(dist, Independent) and isinstance(dist.base_dist, Normal):
        base = dist.base_dist
        return diagonal_gaussian(base.loc.detach(), base.scale.detach())
    if isinstance(dist, Categorical):
        return Categorical(logits=dist.logits.detach(), validate_args=False)
    raise TypeError(f"unsupported action distribution {type(dist).__name__}")


def rows_of(dist: Distribution, rows: Tensor) -> Distribution:
    """The distribution of the given rows only (a Fisher-product subset of π_old)."""
    if isinstance(dist, Independent) and isinstance(dist.base_dist, Normal):
        base = dist.base_dist
        return diagonal_gaussian(base.loc[rows], base.scale.expand_as(base.loc)[rows])
    if isinstance(dist, Categorical):
        return Categorical(logits=dist.logits[rows], validate_args=False)
    raise TypeError(f"unsupported action distribution {type(dist).__name__}")
