"""RunningMeanStd: exact statistics, parallel merge, persistence, frozen copies."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from safex.core.normalizer import RunningMeanStd


def _data(seed=0, n=1000, shape=(3,)):
    rng = np.random.default_rng(seed)
    return rng.normal(loc=[5.0, -2.0, 0.1], scale=[0.01, 3.0, 100.0], size=(n, *shape))


def test_update_gives_exact_population_statistics():
    x = _data()
    rms = RunningMeanStd(3)
    for chunk in np.array_split(x, 7):
        rms.update(chunk)
    np.testing.assert_allclose(rms.mean, x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(rms.var, x.var(0), rtol=1e-10)
    assert rms.count == len(x)


@pytest.mark.parametrize("split", [1, 137, 500, 999])
def test_merge_two_halves_equals_whole(split):
    x = _data(1)
    whole = RunningMeanStd(3)
    whole.update(x)
    a, b = RunningMeanStd(3), RunningMeanStd(3)
    a.update(x[:split])
    b.update(x[split:])
    a.merge(b)
    np.testing.assert_allclose(a.mean, whole.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.var, whole.var, rtol=1e-10)
    assert a.count == whole.count


def test_merge_many_workers_and_state_dicts():
    x = _data(2)
    whole = RunningMeanStd(3)
    whole.update(x)
    learner = RunningMeanStd(3)
    for part in np.array_split(x, 5):
        worker = RunningMeanStd(3)
        worker.update(part)
        learner.merge(pickle.loads(pickle.dumps(worker.state_dict())))  # as sent over Ray
    np.testing.assert_allclose(learner.mean, whole.mean, rtol=1e-12)
    np.testing.assert_allclose(learner.var, whole.var, rtol=1e-10)
    empty = RunningMeanStd(3)
    learner.merge(empty)  # merging nothing changes nothing
    np.testing.assert_allclose(learner.var, whole.var, rtol=1e-10)


def test_state_round_trip():
    rms = RunningMeanStd(3, epsilon=1e-6, clip=4.0)
    rms.update(_data(3))
    state = rms.state_dict()
    assert isinstance(state["count"], float) and isinstance(state["mean"], np.ndarray)
    other = RunningMeanStd(3)
    other.load_state_dict(state)
    probe = _data(4, n=10)
    np.testing.assert_array_equal(other.normalize(probe), rms.normalize(probe))
    assert other.clip == 4.0 and other.epsilon == 1e-6
    state["mean"][0] = 1e9  # the state is a copy
    assert rms.mean[0] != 1e9
    with pytest.raises(ValueError):
        RunningMeanStd(2).load_state_dict(rms.state_dict())


def test_normalize_clips_and_keeps_dtype():
    rms = RunningMeanStd(2, clip=5.0)
    rms.update(np.array([[0.0, 1.0], [2.0, 3.0]]))  # mean (1, 2), var (1, 1)
    out = rms.normalize(np.array([[1.0, 2.0], [1000.0, -1000.0]], dtype=np.float32))
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[0], [0.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(out[1], [5.0, -5.0])
    np.testing.assert_allclose(rms.normalize(np.array([3.0, 4.0])), 2 / np.sqrt(1 + 1e-4))


def test_frozen_copy_is_independent_and_read_only():
    rms = RunningMeanStd(3)
    rms.update(_data(5))
    frozen = rms.frozen()
    probe = _data(6, n=4)
    before = frozen.normalize(probe)
    rms.update(_data(7) * 3.0)
    np.testing.assert_array_equal(frozen.normalize(probe), before)
    assert frozen.is_frozen and not rms.is_frozen
    for call in (lambda: frozen.update(probe), lambda: frozen.merge(rms)):
        with pytest.raises(RuntimeError):
            call()
    with pytest.raises(ValueError):
        frozen.mean[0] = 0.0


def test_scalar_shape():
    rms = RunningMeanStd(())
    x = np.random.default_rng(8).exponential(size=50)
    rms.update(x[:20])
    rms.update(x[20:])
    assert rms.mean.shape == ()
    np.testing.assert_allclose([rms.mean, rms.var], [x.mean(), x.var()], rtol=1e-12)
