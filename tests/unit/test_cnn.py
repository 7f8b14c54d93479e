"""The "cnn" observation encoder: layout, ModelSpec selection, every policy family and
algorithm through it, and a real PPO step from a real rollout worker on a vision env."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from safex.core.types import EnvShape
from safex.eval.episodes import load_actor
from safex.learners.learner import Learner
from safex.models import (
    ENCODERS,
    CNNEncoder,
    EncodedPolicy,
    ModelSpec,
    PolicyInputs,
    build_models,
    register_encoder,
)
from safex.models.actor_critic import Critic
from safex.workers.rollout import RolloutWorker

IMAGE = (40, 60, 3)
PIXELS = 40 * 60 * 3
VISION = EnvShape(12 + PIXELS, "box", 2, IMAGE)
TINY = {"hidden_sizes": (16,), "pi_minibatches": 2, "vf_minibatches": 2, "vf_epochs": 2}


def _obs(n: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.cat([torch.randn(n, 12, generator=gen), torch.rand(n, PIXELS, generator=gen)], 1)


def test_encoder_reads_the_image_channels_last_and_passes_the_sensors_through() -> None:
    torch.manual_seed(0)
    enc = CNNEncoder(12 + PIXELS, IMAGE)
    assert enc.vector_dim == 12 and enc.out_dim == 12 + 64
    obs = _obs(5)
    out = enc(obs)
    assert out.shape == (5, 76)
    torch.testing.assert_close(out[:, :12], obs[:, :12], rtol=0, atol=0)
    # The block is (H, W, C) row-major: rebuild NCHW by hand and run the layers on it.
    image = obs[:, 12:].reshape(5, 40, 60, 3).permute(0, 3, 1, 2)
    x = image
    for layer in enc.convs:
        x = layer(x)
    assert x.shape[1:] == (32, 3, 6)  # 60x40 -> 14x9 -> 6x3 cells
    torch.testing.assert_close(out[:, 12:], torch.relu(enc.proj(x.flatten(1))))
    # Leading dims (recurrent sequences (T, S, D)) are kept.
    assert enc(obs.reshape(5, 1, -1)).shape == (5, 1, 76)
    # Only the image reaches the convolutions: a pixel change moves the features, a
    # sensor change only the sensor part.
    moved = obs.clone()
    moved[:, 12 + 3 * (20 * 60 + 30)] += 0.5  # the red value of the centre pixel
    assert not torch.equal(enc(moved)[:, 12:], out[:, 12:])
    sensors = obs.clone()
    sensors[:, 0] += 1.0
    assert torch.equal(enc(sensors)[:, 12:], out[:, 12:])


def test_encoder_refuses_images_that_do_not_fit() -> None:
    with pytest.raises(ValueError, match="too small"):
        CNNEncoder(12 + 6 * 6 * 3, (6, 6, 3))
    with pytest.raises(ValueError, match="does not fit"):
        CNNEncoder(100, IMAGE)
    with pytest.raises(ValueError, match="image_shape"):
        EnvShape(100, "box", 2, IMAGE)


def test_model_spec_picks_the_cnn_for_image_observations_only() -> None:
    class Config:
        hidden_sizes = (16,)
        encoder = "auto"

    spec = ModelSpec.from_config(VISION, Config())
    assert spec.encoder == "cnn" and spec.image_shape == IMAGE
    assert ModelSpec.from_dict(spec.as_dict()) == spec
    plain = ModelSpec.from_config(EnvShape(60, "box", 2), Config())
    assert plain.encoder == "none" and plain.image_shape == ()
    # The dict of a model without an encoder is the one written before encoders existed.
    assert "encoder" not in plain.as_dict() and ModelSpec.from_dict(plain.as_dict()) == plain
    Config.encoder = "none"
    assert ModelSpec.from_config(VISION, Config()).encoder == "none"  # an MLP on pixels
    Config.encoder = "cnn"
    with pytest.raises(ValueError, match="needs an observation with an image"):
        build_models(ModelSpec.from_config(EnvShape(60, "box", 2), Config()))
    Config.encoder = "resnet"
    with pytest.raises(ValueError, match="unknown encoder 'resnet'"):
        ModelSpec.from_config(VISION, Config())
    with pytest.raises(ValueError, match="already registered"):
        register_encoder("cnn", ENCODERS["cnn"])


def test_plain_models_keep_their_parameters_and_order() -> None:
    """Models without an image build exactly what they built before encoders existed."""
    spec = ModelSpec(60, "box", 2, hidden_sizes=(16,))
    torch.manual_seed(3)
    models = build_models(spec)
    assert not any("encoder" in k for k in models.state_dict())
    torch.manual_seed(3)
    from safex.models.policies import GaussianActor

    actor = GaussianActor(60, 2, (16,), "tanh", -0.5)
    critics = [Critic(60, (16,), "tanh") for _ in range(2)]
    for mine, ref in ((models.actor, actor), (models.reward_critic, critics[0]),
                      (models.cost_critic, critics[1])):
        for (k, a), (k2, b) in zip(mine.state_dict().items(), ref.state_dict().items(),
                                   strict=True):
            assert k == k2 and torch.equal(a, b)


@pytest.mark.parametrize("policy", ["mlp", "lstm"])
def test_every_family_and_both_critics_see_the_image_through_their_own_encoder(
        policy: str) -> None:
    spec = ModelSpec(12 + PIXELS, "box", 2, hidden_sizes=(16,), policy=policy,
                     recurrent_size=8, encoder="cnn", image_shape=IMAGE)
    torch.manual_seed(0)
    models = build_models(spec)
    assert isinstance(models.actor, EncodedPolicy)
    assert models.actor.recurrent == (policy == "lstm")
    encoders = [models.actor.encoder, models.reward_critic.encoder, models.cost_critic.encoder]
    assert len({id(e) for e in encoders}) == 3  # separate networks, no shared gradients
    conv_params = {id(p) for p in models.actor.encoder.parameters()}
    assert conv_params <= {id(p) for p in models.actor.parameters()}  # trained by the step
    obs = _obs(4)
    state = models.actor.initial_state(4)
    result = models.actor.act(obs, torch.Generator().manual_seed(0), state=state)
    if policy == "lstm":
        inputs = PolicyInputs(obs[None], episode_start=torch.ones(1, 4, dtype=torch.bool),
                              state=state)
    else:
        inputs = PolicyInputs(obs)
    torch.testing.assert_close(models.actor.distribution(inputs).log_prob(result.action),
                               result.logp)
    assert models.reward_critic(obs).shape == (4,)
    # The value depends on the pixels.
    dark = obs.clone()
    dark[:, 12:] = 0.0
    assert not torch.allclose(models.reward_critic(dark), models.reward_critic(obs))


@pytest.fixture(scope="module")
def chunk() -> tuple[RolloutWorker, object]:
    worker = RolloutWorker("PointGoal0Vision", 2, seed=0)
    learner = Learner("ppo", worker.env_shape(), seed=0, config=TINY, batch_size=64)
    worker.set_weights(learner.get_weights())
    return worker, worker.sample(64)


@pytest.mark.parametrize("algo", ["ppo", "trpo", "ppo_lagrangian", "cpo"])
def test_algorithms_train_the_convolutions_from_a_real_rollout(chunk, algo: str) -> None:
    worker, traj = chunk
    assert worker.shape.image_shape == IMAGE and traj.obs.shape == (32, 2, 12 + PIXELS)
    config = {k: v for k, v in TINY.items() if algo.startswith("ppo") or k != "pi_minibatches"}
    learner = Learner(algo, worker.env_shape(), seed=0, config=config, batch_size=64)
    assert learner.model_spec.encoder == "cnn"
    before = {k: v.clone() for k, v in learner.models.state_dict().items()}
    learner.update([traj])
    after = learner.models.state_dict()
    for net in ("actor.encoder.convs.0.weight", "reward_critic.encoder.convs.0.weight",
                "cost_critic.encoder.convs.0.weight"):
        assert not torch.equal(before[net], after[net]), net


def test_ppo_step_through_the_learner_and_back_to_the_worker(chunk) -> None:
    worker, traj = chunk
    learner = Learner("ppo", worker.env_shape(), seed=0, config=TINY, batch_size=64)
    worker.set_weights(learner.get_weights())
    # The worker's log-probabilities are the learner's for the same policy.
    obs = torch.as_tensor(traj.obs.reshape(64, -1))
    with torch.no_grad():
        dist = learner.models.actor.distribution(learner._normalize(traj.obs.reshape(64, -1)))
        logp = dist.log_prob(torch.as_tensor(traj.actions.reshape(64, 2)))
    np.testing.assert_allclose(logp.numpy(), traj.logp.reshape(-1), atol=1e-4)
    stats = learner.update([traj])
    assert np.isfinite(stats.loss_pi) and stats.kl != 0.0
    worker.set_weights(learner.get_weights())
    second = worker.sample(64)
    assert second.obs.shape == traj.obs.shape and np.isfinite(second.logp).all()
    # A checkpoint's learner state rebuilds the same actor for evaluation.
    actor, spec, _ = load_actor(learner.state_dict())
    assert spec.encoder == "cnn" and isinstance(actor, EncodedPolicy)
    mine = learner.models.actor.state_dict()
    for key, value in actor.state_dict().items():
        assert torch.equal(value, mine[key]), key
    assert isinstance(actor.encoder.convs[0], nn.Conv2d)
    del obs
