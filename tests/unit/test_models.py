"""The acting path of the Gaussian actor agrees with its `torch.distributions` form."""

from __future__ import annotations

import torch

from safex.models import ModelSpec, build_models


def test_sample_is_bit_identical_to_the_distribution_path() -> None:
    torch.manual_seed(0)
    actor = build_models(ModelSpec(7, "box", 3, (16, 16), "tanh")).actor
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.5, 0.3, -1.7]))
    obs = torch.randn(11, 7)
    with torch.no_grad():
        action, logp = actor.sample(obs, torch.Generator().manual_seed(5))
        dist = actor.distribution(obs)
        noise = torch.randn(dist.mean.shape, generator=torch.Generator().manual_seed(5))
        expected = dist.mean + dist.stddev * noise
        assert torch.equal(action, expected)
        # The learner recomputes log π(a|s) through `log_prob`: PPO's first ratio is exactly 1.
        assert torch.equal(logp, actor.log_prob(obs, action))
        assert logp.shape == (11,)
