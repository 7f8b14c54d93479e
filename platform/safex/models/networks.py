"""Plain MLPs with the initialisation every safex network uses.

Orthogonal weights with gain √2 on hidden layers (ReLU/tanh), a chosen gain on the output
(0.01 for policy outputs, 1.0 for values), zero biases. The small policy output makes the
initial policy nearly state-independent around 0, which Andrychowicz et al. 2021 ("What
matters in on-policy RL?") found to help PPO; orthogonal init is the PPO baselines
convention. Construction draws only from torch's global RNG, in a fixed order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from torch import nn

__all__ = ["ACTIVATIONS", "mlp"]

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def mlp(
    in_dim: int,
    out_dim: int,
    hidden_sizes: Sequence[int],
    activation: str,
    out_gain: float,
) -> nn.Sequential:
    """Linear layers with ``activation`` between them, orthogonally initialised."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    sizes = [int(in_dim), *(int(h) for h in hidden_sizes), int(out_dim)]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, gain=out_gain if last else math.sqrt(2.0))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(ACTIVATIONS[activation]())
    return nn.Sequential(*layers)
