"""The context curriculum of eq. 4.5 (thesis §4.3.1).

Start with few contexts; whenever the decoder tells them apart well enough,
K ← min(int(1.5·K + 1), K_max). The thesis states the threshold as "P_D(c|τ) ≈ 0.86"; read
in log space (spec §5.4) it is E[log P_D(c|τ)] ≥ log 0.86 ≈ −0.151 on the epoch's batch.
From K = 1 the chain is 1, 2, 4, 7, 11, 17, 26, 40, 61, 64 (for K_max = 64): the K = 40 of
the thesis's figure 4.4g lies on it.
"""

from __future__ import annotations

import math

__all__ = ["THRESHOLD", "grow", "next_k"]

THRESHOLD = math.log(0.86)


def next_k(k: int, k_max: int) -> int:
    return min(int(1.5 * k + 1), k_max)


def grow(k: int, k_max: int, mean_log_p: float, threshold: float = THRESHOLD) -> int:
    """The next K given the decoder's mean log-likelihood of the true contexts."""
    return next_k(k, k_max) if mean_log_p >= threshold else k
