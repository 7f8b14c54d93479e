"""The decoders P_D(c|·) of VALOR, VIC and DIAYN (thesis §4.3, §4.8.2).

VALOR: a bidirectional LSTM (64 cells per direction) over the N − 1 state differences of
the trajectory, never its actions; the two directions' last hidden states are concatenated
and mapped linearly to K logits (how the directions are combined is unconfirmed). VIC: an
MLP (180, 180) on the final state. DIAYN: the same MLP on every state.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from safex.models.networks import mlp

__all__ = ["MLPDecoder", "SequenceDecoder"]


class SequenceDecoder(nn.Module):
    """Logits over K contexts from (B, L, D) sequences of state differences."""

    def __init__(self, obs_dim: int, num_contexts: int, cells: int = 64) -> None:
        super().__init__()
        self.lstm = nn.LSTM(obs_dim, cells, batch_first=True, bidirectional=True)
        self.out = nn.Linear(2 * cells, num_contexts)

    def forward(self, deltas: Tensor) -> Tensor:
        _, (h, _) = self.lstm(deltas)  # h: (2, B, cells), forward then backward direction
        return self.out(torch.cat([h[0], h[1]], dim=-1))


class MLPDecoder(nn.Module):
    """Logits over K contexts from (B, D) states."""

    def __init__(self, obs_dim: int, num_contexts: int,
                 hidden_sizes: Sequence[int] = (180, 180)) -> None:
        super().__init__()
        self.net = mlp(obs_dim, num_contexts, hidden_sizes, "relu", out_gain=1.0)

    def forward(self, states: Tensor) -> Tensor:
        return self.net(states)
