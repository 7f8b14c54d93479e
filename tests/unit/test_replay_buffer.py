"""The replay buffer, its memory check, and the off-policy configs' combination errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safex.algorithms import ConfigError, make_config
from safex.core.replay import ReplayBuffer, ReplayBufferTooLarge, replay_bytes
from safex.core.types import EnvShape
from safex.learners import make_learner


def _rows(start, n, obs_dim=2, act_dim=1):
    idx = np.arange(start, start + n, dtype=np.float32)
    return (np.stack([idx] * obs_dim, 1), idx[:, None].repeat(act_dim, 1), idx, -idx,
            np.stack([idx + 0.5] * obs_dim, 1), (idx % 2).astype(np.float32))


def test_ring_overwrites_the_oldest_rows_in_order():
    buf = ReplayBuffer(5, 2, 1)
    buf.add(*_rows(0, 3))
    buf.add(*_rows(3, 4))  # rows 3..6 wrap: slots 3, 4, 0, 1
    assert len(buf) == 5 and buf.cursor == 2
    assert buf.rewards.tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]
    assert buf.costs.tolist() == [-5.0, -6.0, -2.0, -3.0, -4.0]
    buf.add(*_rows(10, 12))  # more than the capacity: the newest 5 survive
    assert sorted(buf.rewards.tolist()) == [17.0, 18.0, 19.0, 20.0, 21.0]


def test_sampling_is_seeded_and_state_round_trips():
    buf = ReplayBuffer(8, 2, 1)
    buf.add(*_rows(0, 6))
    a = buf.sample(4, torch.Generator().manual_seed(1))
    b = buf.sample(4, torch.Generator().manual_seed(1))
    for key in a:
        assert torch.equal(a[key], b[key])
    # rows stay aligned: next_obs = obs + 0.5, cost = −reward
    torch.testing.assert_close(a["next_obs"], a["obs"] + 0.5)
    torch.testing.assert_close(a["costs"], -a["rewards"])
    copy = ReplayBuffer(8, 2, 1)
    copy.load_state_dict(buf.state_dict())
    assert (copy.size, copy.cursor) == (6, 6)
    for name in ("obs", "actions", "rewards", "costs", "next_obs", "done"):
        assert np.array_equal(getattr(copy, name), getattr(buf, name))
    with pytest.raises(ValueError, match="holds 8 transitions"):
        ReplayBuffer(9, 2, 1).load_state_dict(buf.state_dict())


def test_a_buffer_larger_than_memory_is_refused_with_its_size():
    assert replay_bytes(1000, 10, 2) == 1000 * 4 * (2 * 10 + 2 + 3)
    with pytest.raises(ReplayBufferTooLarge, match=r"replay_size 10,000,000,000 .* GiB"):
        ReplayBuffer.check_fits(10**10, 60, 2)
    # the learner refuses before it allocates anything
    with pytest.raises(ReplayBufferTooLarge, match="lower replay_size"):
        make_learner("sac", EnvShape(60, "box", 2), 0, config={"replay_size": 10**10},
                     batch_size=1000)


@pytest.mark.parametrize(("overrides", "window", "field"), [
    ({"warmup_steps": 1500}, 1000, "warmup_steps"),
    ({"warmup_steps": 0, "batch_size": 512}, 256, "batch_size"),
    ({"replay_size": 100, "batch_size": 256}, 1000, "replay_size"),
    ({"update_to_data": 0.001}, 100, "update_to_data"),
])
def test_bad_schedule_combinations_name_the_field(overrides, window, field):
    config = make_config("td3", {"warmup_steps": 1000, **overrides})
    with pytest.raises(ConfigError, match=field):
        config.check_batch(window)


def test_configs_refuse_a_wrong_actor_and_observation_normalisation():
    with pytest.raises(ConfigError, match="squashed_gaussian"):
        make_config("sac", {"policy": "deterministic"})
    with pytest.raises(ConfigError, match="normalize_obs"):
        make_config("td3", {"normalize_obs": True})
    with pytest.raises(ValueError, match="Box action space"):
        make_learner("td3", EnvShape(4, "discrete", 2), 0, config={"warmup_steps": 1000},
                     batch_size=1000)
