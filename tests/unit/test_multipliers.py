"""Lagrange-multiplier controllers: eq. 8.12, Algorithm 6, Algorithm 5 scale, β∇ (§8.7)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safex.core.multipliers import (
    GradientMultiplier,
    Multiplier,
    PIDMultiplier,
    lagrangian_objective_scale,
    reward_scale_invariance_beta,
)


def _costs(seed, n=300, d=25.0):
    rng = np.random.default_rng(seed)
    return d + rng.normal(scale=10.0, size=n) + 8.0 * np.sin(np.arange(n) / 10.0)


def test_both_satisfy_protocol():
    assert isinstance(GradientMultiplier(1.0, 0.1), Multiplier)
    assert isinstance(PIDMultiplier(1.0, 0.1, 0.1, 0.1), Multiplier)


def test_gradient_multiplier_closed_form_recursion():
    d, lr, lam0 = 25.0, 0.037, 0.5
    costs = _costs(0, d=d)
    m = GradientMultiplier(d, lr, init=lam0)
    lam = lam0
    for j in costs:
        lam = max(0.0, lam + lr * (j - d))
        assert abs(m.update(j) - lam) <= 1e-12
    assert m.value == pytest.approx(lam, abs=1e-12)


def test_gradient_multiplier_unprojected_sum_and_max_value():
    d, lr = 1.0, 0.1
    costs = np.linspace(1.5, 4.0, 20)  # always violating: no projection, λ_k = λ0 + lr Σ Δ
    m = GradientMultiplier(d, lr, init=0.2)
    lams = [m.update(j) for j in costs]
    np.testing.assert_allclose(lams, 0.2 + lr * np.cumsum(costs - d), rtol=0, atol=1e-12)
    capped = GradientMultiplier(d, lr, max_value=1.0)
    assert max(capped.update(j) for j in costs) == 1.0
    assert GradientMultiplier(d, lr, init=0.05).update(0.0) == 0.0  # projected at 0


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(("init", "max_value"), [(0.0, None), (0.7, None), (0.3, 2.0)])
def test_pid_with_zero_kp_kd_is_exactly_gradient(seed, init, max_value):
    d, ki = 25.0, 0.013
    grad = GradientMultiplier(d, ki, init=init, max_value=max_value)
    pid = PIDMultiplier(d, kp=0.0, ki=ki, kd=0.0, init=init, max_value=max_value)
    for j in _costs(seed, d=d):
        assert pid.update(j) == grad.update(j)  # bit-for-bit


def test_pid_verbatim_algorithm_6_without_smoothing():
    """d_delay=1, no EMA: literal Algorithm 6 with K_I·I, I ← (I + Δ)₊, ∂ ← (J − J_prev)₊."""
    d, kp, ki, kd = 10.0, 0.3, 0.05, 0.2
    pid = PIDMultiplier(d, kp, ki, kd, d_delay=1, ema_alpha_p=0.0, ema_alpha_d=0.0)
    integral, prev = 0.0, 0.0
    for j in _costs(1, d=d):
        delta = j - d
        deriv = max(0.0, j - prev)
        integral = max(0.0, integral + delta)
        lam = max(0.0, kp * delta + ki * integral + kd * deriv)
        prev = j
        assert pid.update(j) == pytest.approx(lam, rel=1e-12, abs=1e-12)


def test_proportional_jump_without_smoothing():
    d, kp = 20.0, 0.4
    pid = PIDMultiplier(d, kp=kp, ki=0.0, kd=0.0, ema_alpha_p=0.0)
    for _ in range(5):
        assert pid.update(15.0) == 0.0  # below the limit: P < 0, projected away
    assert pid.update(32.0) == pytest.approx(kp * (32.0 - d), rel=1e-12)
    assert pid.update(20.0) == 0.0  # P reacts instantly, no memory


def test_proportional_term_is_ema_smoothed():
    d, kp, a = 0.0, 1.0, 0.95
    pid = PIDMultiplier(d, kp=kp, ki=0.0, kd=0.0, ema_alpha_p=a)
    lams = [pid.update(10.0) for _ in range(4)]
    np.testing.assert_allclose(lams, [10.0 * (1 - a ** (k + 1)) for k in range(4)], rtol=1e-12)


def test_derivative_uses_delayed_smoothed_cost():
    n, a, kd = 3, 0.5, 1.0
    pid = PIDMultiplier(1e6, kp=0.0, ki=0.0, kd=kd, d_delay=n, ema_alpha_d=a)
    costs = [4.0, 8.0, 2.0, 6.0, 6.0, 1.0, 0.0, 9.0]
    smoothed, s = [], 0.0
    for j in costs:
        s = a * s + (1 - a) * j
        smoothed.append(s)
    for k, j in enumerate(costs):
        old = smoothed[k - n] if k >= n else 0.0
        assert pid.update(j) == pytest.approx(kd * max(0.0, smoothed[k] - old), abs=1e-12)
        assert pid.last_terms["d"] >= 0.0


@pytest.mark.parametrize("seed", range(4))
def test_derivative_never_pushes_lambda_down_and_lambda_nonnegative(seed):
    rng = np.random.default_rng(seed)
    d = 25.0
    costs = d + rng.normal(scale=30.0, size=400)
    kp, ki, kd = rng.uniform(0.0, 1.0, size=3)
    with_d = PIDMultiplier(d, kp, ki, kd)
    without_d = PIDMultiplier(d, kp, ki, 0.0)
    for j in costs:
        lam_d, lam = with_d.update(j), without_d.update(j)
        assert lam_d >= lam >= 0.0
        assert with_d.last_terms["d"] >= 0.0 and with_d.last_terms["i"] >= 0.0


def test_falling_cost_gives_zero_derivative():
    pid = PIDMultiplier(0.0, kp=0.0, ki=0.0, kd=5.0, d_delay=2, ema_alpha_d=0.0)
    pid.update(100.0)  # first step compares with J_prev = 0 (Algorithm 6 line 3)
    pid.update(100.0)
    assert [pid.update(j) for j in (90.0, 80.0, 10.0)] == [0.0, 0.0, 0.0]


def test_pid_state_round_trip_continues_identically():
    costs = _costs(5)
    a = PIDMultiplier(25.0, 0.2, 0.01, 0.1, d_delay=4)
    for j in costs[:50]:
        a.update(j)
    b = PIDMultiplier(25.0, 0.2, 0.01, 0.1, d_delay=4)
    b.load_state_dict(a.state_dict())
    assert b.value == a.value
    for j in costs[50:]:
        assert a.update(j) == b.update(j)
    g = GradientMultiplier(1.0, 0.1, init=0.4)
    h = GradientMultiplier(1.0, 0.1)
    h.load_state_dict(g.state_dict())
    assert h.value == 0.4


def test_invalid_inputs():
    with pytest.raises(ValueError):
        PIDMultiplier(1.0, -0.1, 0.1, 0.1)
    with pytest.raises(ValueError):
        GradientMultiplier(1.0, 0.1).update(float("nan"))
    with pytest.raises(ValueError):
        GradientMultiplier(1.0, 0.1, init=-1.0)


def test_objective_scale():
    assert lagrangian_objective_scale(0.0) == 1.0
    assert lagrangian_objective_scale(3.0) == 0.25
    lam = 1.7  # (A_r − λA_c)/(1+λ) weights reward and cost as 1−u and u, u = λ/(1+λ)
    s = lagrangian_objective_scale(lam)
    assert s + lam * s == pytest.approx(1.0)


def test_beta_is_ratio_of_gradient_norms():
    rng = np.random.default_rng(9)
    gr, gc = rng.normal(size=50), rng.normal(size=50) * 0.01
    expected = np.linalg.norm(gr) / np.linalg.norm(gc)
    assert reward_scale_invariance_beta(gr, gc) == pytest.approx(expected, rel=1e-12)
    assert reward_scale_invariance_beta(10 * gr, gc) == pytest.approx(10 * expected, rel=1e-12)
    # per-parameter torch gradients give the global-norm ratio
    parts_r = [torch.tensor(gr[:20]).view(4, 5), torch.tensor(gr[20:])]
    parts_c = [torch.tensor(gc[:7]), torch.tensor(gc[7:], requires_grad=True)]
    assert reward_scale_invariance_beta(parts_r, parts_c) == pytest.approx(expected, rel=1e-12)
    assert np.isfinite(reward_scale_invariance_beta(gr, np.zeros(50)))
