"""Observation encoders: what the policy and critics put before their MLPs.

An encoder maps the flat observation (…, obs_dim) to features (…, out_dim) that a policy
family or a critic then reads as if they were the observation, so every family (`mlp`,
`lstm`, a registered one) and every algorithm trains on them unchanged. `build_models`
wraps the policy in `EncodedPolicy` and gives each critic its own encoder (separate
networks, as the MLP critics are).

Built in: "cnn", for the Safety Gym vision variants, whose flat observation ends with a
(H, W, 3) camera image in [0, 1] (`EnvShape.image_shape`). It is the Nature-DQN
convolutions (Mnih et al. 2015) shrunk to 60x40 frames: 8x8 stride 4 and 4x4 stride 2 with
16 and 32 channels (a 60x40 image becomes 14x9 then 6x3 cells), then a linear layer to 64
features; the vector part (the proprioceptive sensors) bypasses the convolutions and is
concatenated with those features. About 0.6 M multiply-adds per frame, so a worker's
10-env inference and a learner's batch stay cheap on one CPU thread. Initialisation follows
`networks.mlp`: orthogonal weights with gain √2, zero biases, drawn from torch's global RNG
in a fixed order (deterministic under ``torch.manual_seed``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor, nn
from torch.distributions import Distribution

from safex.models.policies import ActResult, Policy, PolicyInputs

if TYPE_CHECKING:
    from safex.models.actor_critic import ModelSpec

__all__ = ["ENCODERS", "CNNEncoder", "EncodedPolicy", "ObsEncoder", "register_encoder"]

CNN_CHANNELS = (16, 32)
CNN_KERNELS = (8, 4)
CNN_STRIDES = (4, 2)
CNN_FEATURES = 64


class ObsEncoder(nn.Module):
    """Base of encoders: `forward(obs (…, obs_dim)) -> (…, out_dim)`."""

    out_dim: int


class CNNEncoder(ObsEncoder):
    """[vector | image] → [vector | conv features]; the image is the observation's last
    H·W·C entries, channels last (how the vision envs and `EnvShape` lay it out)."""

    def __init__(self, obs_dim: int, image_shape: tuple[int, ...],
                 channels: tuple[int, ...] = CNN_CHANNELS,
                 kernels: tuple[int, ...] = CNN_KERNELS,
                 strides: tuple[int, ...] = CNN_STRIDES,
                 features: int = CNN_FEATURES) -> None:
        super().__init__()
        if len(image_shape) != 3:
            raise ValueError(f"the cnn encoder needs an (H, W, C) image, got {image_shape!r}")
        self.height, self.width, self.channels = (int(n) for n in image_shape)
        self.vector_dim = int(obs_dim) - self.height * self.width * self.channels
        if self.vector_dim < 0:
            raise ValueError(f"image {image_shape} does not fit in {obs_dim} observation entries")
        layers: list[nn.Module] = []
        size, in_ch = (self.height, self.width), self.channels
        for out_ch, k, s in zip(channels, kernels, strides, strict=True):
            size = ((size[0] - k) // s + 1, (size[1] - k) // s + 1)
            if min(size) < 1:
                raise ValueError(f"image {image_shape} is too small for the cnn encoder's "
                                 f"{k}x{k} stride-{s} layer")
            conv = nn.Conv2d(in_ch, out_ch, k, stride=s)
            nn.init.orthogonal_(conv.weight, gain=math.sqrt(2.0))
            nn.init.zeros_(conv.bias)
            layers += [conv, nn.ReLU()]
            in_ch = out_ch
        self.convs = nn.Sequential(*layers)
        self.proj = nn.Linear(in_ch * size[0] * size[1], int(features))
        nn.init.orthogonal_(self.proj.weight, gain=math.sqrt(2.0))
        nn.init.zeros_(self.proj.bias)
        self.out_dim = self.vector_dim + int(features)

    def forward(self, obs: Tensor) -> Tensor:
        lead = obs.shape[:-1]
        flat = obs.reshape(-1, obs.shape[-1])
        vector, pixels = flat[:, :self.vector_dim], flat[:, self.vector_dim:]
        image = pixels.reshape(-1, self.height, self.width, self.channels).permute(0, 3, 1, 2)
        features = torch.relu(self.proj(self.convs(image).flatten(1)))
        return torch.cat([vector, features], dim=-1).reshape(*lead, self.out_dim)


class EncodedPolicy(Policy):
    """Any policy family acting on an encoder's features instead of the raw observation.

    The inner policy is built for observations of the encoder's `out_dim`; the encoder's
    parameters are the policy's (`parameters()`), so policy steps (PPO's clip, TRPO's and
    CPO's natural gradient) train the convolutions with the rest.
    """

    def __init__(self, encoder: ObsEncoder, policy: Policy) -> None:
        super().__init__()
        self.encoder = encoder
        self.policy = policy
        self.recurrent = policy.recurrent

    def initial_state(self, n: int) -> dict[str, Tensor]:
        return self.policy.initial_state(n)

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        x = inputs if isinstance(inputs, PolicyInputs) else PolicyInputs(inputs)
        return self.policy.distribution(dataclasses.replace(x, obs=self.encoder(x.obs)))

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        return self.policy.act(self.encoder(obs), generator, context=context, state=state,
                               deterministic=deterministic)


def _cnn(spec: ModelSpec) -> ObsEncoder:
    if not spec.image_shape:
        raise ValueError("encoder 'cnn' needs an observation with an image (a vision env "
                         "such as PointGoal1Vision); this env has none")
    return CNNEncoder(spec.obs_dim, spec.image_shape)


ENCODERS: dict[str, Callable[[Any], ObsEncoder]] = {"cnn": _cnn}


def register_encoder(name: str, builder: Callable[[Any], ObsEncoder]) -> None:
    """Add an encoder (`builder(spec: ModelSpec) -> ObsEncoder`); names are never reused,
    and "none" / "auto" are the ModelSpec's own choices."""
    if name in ENCODERS or name in ("none", "auto"):
        raise ValueError(f"encoder {name!r} is already registered")
    ENCODERS[name] = builder
