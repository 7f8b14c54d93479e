"""Analytic CPO step against a numerical solution of the QP (6.11)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.optimize import minimize

from safex.core.cpo_step import cpo_direction

DIM = 6


def instance(seed, n=DIM):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, n))
    H = m @ m.T + 0.3 * np.eye(n)
    g, b = rng.normal(size=n), rng.normal(size=n)
    delta = float(rng.uniform(0.005, 0.05))
    return H, g, b, delta


def solves(H, g, b):
    hig, hib = np.linalg.solve(H, g), np.linalg.solve(H, b)
    return hig, hib, float(g @ hig), float(g @ hib), float(b @ hib)


def slsqp(objective_vec, H, delta, b=None, c=None):
    """Maximise vᵀx s.t. ½xᵀHx ≤ δ (and bᵀx + c ≤ 0) numerically; x₀ = 0 is feasible-ish."""
    cons = [{"type": "ineq", "fun": lambda x: delta - 0.5 * x @ H @ x, "jac": lambda x: -H @ x}]
    if b is not None:
        cons.append({"type": "ineq", "fun": lambda x: -(b @ x + c), "jac": lambda x: -b})
    res = minimize(
        lambda x: -objective_vec @ x,
        np.zeros_like(objective_vec),
        jac=lambda x: -objective_vec,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 1000},
    )
    assert res.success, res.message
    return res.x


def exact_qp(H, g, b, c, delta):
    """Independent geometric solve of (6.11) in whitened coordinates y = Lᵀx (H = LLᵀ).

    The trust region becomes the ball ½‖y‖² ≤ δ. If the ball's best point √(2δ)·ĝ is safe it
    is optimal; otherwise the optimum lies on the circle where the plane cuts the ball:
    centre y₀ = −c·b̃/‖b̃‖², radius √(2δ − ‖y₀‖²), moving along ĝ projected onto the plane.
    """
    L = np.linalg.cholesky(H)
    gt, bt = np.linalg.solve(L, g), np.linalg.solve(L, b)
    y = np.sqrt(2 * delta) * gt / np.linalg.norm(gt)
    if bt @ y + c > 0:
        y0 = -c * bt / (bt @ bt)
        pg = gt - (gt @ bt) / (bt @ bt) * bt
        y = y0 + np.sqrt(2 * delta - y0 @ y0) * pg / np.linalg.norm(pg)
    return np.linalg.solve(L.T, y)


def check_feasible_optimum(step, H, g, b, c, delta):
    x_num = slsqp(g, H, delta, b, c)
    np.testing.assert_allclose(step.x, x_num, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(step.x, exact_qp(H, g, b, c, delta), rtol=1e-9, atol=1e-11)
    assert b @ step.x + c <= 1e-6
    assert 0.5 * step.x @ H @ step.x <= delta * (1 + 1e-6)
    assert g @ step.x >= g @ x_num - 1e-8  # at least as good as the numerical optimum
    # KKT stationarity with the returned multipliers: g = λ*Hx + ν*b
    np.testing.assert_allclose(step.lam * H @ step.x + step.nu * b, g, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("seed", range(12))
def test_inactive_far_from_constraint_is_trpo_step(seed):
    H, g, b, delta = instance(seed)
    hig, hib, q, _, s = solves(H, g, b)
    c = -2.0 * np.sqrt(2 * delta * s)  # c²/s > 2δ: trust region inside the safe half-space
    step = cpo_direction(g, b, c, hig, hib, delta)
    assert step.case == "inactive" and step.nu == 0.0
    np.testing.assert_allclose(step.x, np.sqrt(2 * delta / q) * hig, rtol=1e-12)
    check_feasible_optimum(step, H, g, b, c, delta)


def _safe_trpo_instances():
    """(seed, c) with B > 0 where the TRPO step already satisfies bᵀx + c ≤ 0, c of both signs."""
    out, seed = [], 100
    while len(out) < 16:
        H, g, b, delta = instance(seed)
        _, _, q, r, s = solves(H, g, b)
        c = [-0.3, 0.3][len(out) % 2] * np.sqrt(2 * delta * s)
        if c - np.sqrt(2 * delta / q) * abs(r) < -1e-3 * np.sqrt(2 * delta * s):
            out.append((seed, c))
        seed += 1
    return out


@pytest.mark.parametrize(("seed", "c"), _safe_trpo_instances())
def test_inactive_plane_cuts_region_but_trpo_step_is_safe(seed, c):
    H, g, b, delta = instance(seed)
    hig, hib, q, r, s = solves(H, g, b)
    if r > 0:  # make the reward step decrease the cost
        b, hib, r = -b, -hib, -r
    assert c * c / s < 2 * delta  # the plane intersects the trust region (B > 0)
    step = cpo_direction(g, b, c, hig, hib, delta)
    assert step.case == "inactive" and step.nu == 0.0
    assert (step.q, step.r, step.s) == pytest.approx((q, r, s), rel=1e-12)
    np.testing.assert_allclose(step.x, np.sqrt(2 * delta / q) * hig, rtol=1e-12)
    check_feasible_optimum(step, H, g, b, c, delta)


def _active_instances():
    """Seeds/c's where the plain TRPO step would violate the linearised constraint."""
    out = []
    seed = 200
    while len(out) < 24:
        H, g, b, delta = instance(seed)
        _, _, q, r, s = solves(H, g, b)
        frac = [-0.6, -0.1, 0.0, 0.4, 0.9][len(out) % 5]
        c = frac * np.sqrt(2 * delta * s)
        if c + np.sqrt(2 * delta / q) * r > 1e-3 * np.sqrt(2 * delta * s):
            out.append((seed, c))
        seed += 1
    return out


@pytest.mark.parametrize(("seed", "c"), _active_instances())
def test_active_matches_numerical_qp(seed, c):
    H, g, b, delta = instance(seed)
    hig, hib, *_ = solves(H, g, b)
    step = cpo_direction(g, b, c, hig, hib, delta)
    assert step.case == "active" and step.nu > 0.0 and step.lam > 0.0
    check_feasible_optimum(step, H, g, b, c, delta)
    # both constraints bind at the optimum
    assert b @ step.x + c == pytest.approx(0.0, abs=1e-9)
    assert 0.5 * step.x @ H @ step.x == pytest.approx(delta, rel=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_infeasible_recovery_step(seed):
    H, g, b, delta = instance(300 + seed)
    hig, hib, _, _, s = solves(H, g, b)
    c = 1.5 * np.sqrt(2 * delta * s)  # c²/s > 2δ with c > 0: no feasible point
    step = cpo_direction(g, b, c, hig, hib, delta)
    assert step.case == "infeasible_recovery"
    np.testing.assert_allclose(step.x, -np.sqrt(2 * delta / s) * hib, rtol=1e-12)  # (6.14)
    # it is the steepest cost decrease inside the trust region
    np.testing.assert_allclose(step.x, slsqp(-b, H, delta), rtol=1e-5, atol=1e-6)
    assert 0.5 * step.x @ H @ step.x == pytest.approx(delta, rel=1e-9)
    assert step.expected_cost_change == pytest.approx(-np.sqrt(2 * delta * s), rel=1e-9)


def test_boundary_single_feasible_point_is_recovery():
    H, g, b, delta = instance(400)
    hig, hib, _, _, s = solves(H, g, b)
    c = np.sqrt(2 * delta * s)  # plane tangent to the trust region
    step = cpo_direction(g, b, c, hig, hib, delta)
    np.testing.assert_allclose(step.x, -(c / s) * hib, rtol=1e-9)  # the only feasible point


@pytest.mark.parametrize("k", [2.0, -2.0])
@pytest.mark.parametrize("c_frac", [-0.5, 0.5])
def test_degenerate_reward_parallel_to_cost(k, c_frac):
    """A = q − r²/s = 0 (g = k·b): the objective is constant on the constraint plane."""
    H, _, b, delta = instance(500)
    g = k * b
    hig, hib, *_ = solves(H, g, b)
    s = float(b @ hib)
    c = c_frac * np.sqrt(2 * delta * s)
    step = cpo_direction(g, b, c, hig, hib, delta)
    # max k·bᵀx: bᵀx ranges over [−√(2δs), √(2δs)] in the trust region, capped at −c
    t_max = np.sqrt(2 * delta * s)
    best = k * (-c if k > 0 else -t_max)
    assert np.all(np.isfinite(step.x))
    assert g @ step.x == pytest.approx(best, rel=1e-9)
    assert b @ step.x + c <= 1e-9
    assert 0.5 * step.x @ H @ step.x <= delta * (1 + 1e-9)


def test_degenerate_zero_gradients():
    H, g, b, delta = instance(600)
    hig, hib, q, _, s = solves(H, g, b)
    z = np.zeros(DIM)
    # no cost gradient: feasible → plain TRPO step; violated → nothing first-order can do
    step = cpo_direction(g, z, -1.0, hig, z, delta)
    assert step.case == "inactive"
    np.testing.assert_allclose(step.x, np.sqrt(2 * delta / q) * hig)
    step = cpo_direction(g, z, 1.0, hig, z, delta)
    assert step.case == "infeasible_recovery" and np.count_nonzero(step.x) == 0
    # no reward gradient, violated but recoverable: move to the closest feasible point
    c = 0.5 * np.sqrt(2 * delta * s)
    step = cpo_direction(z, b, c, z, hib, delta)
    assert step.case == "active"
    np.testing.assert_allclose(step.x, -(c / s) * hib, rtol=1e-12)
    # no reward gradient and feasible: stay put
    assert np.count_nonzero(cpo_direction(z, b, -c, z, hib, delta).x) == 0


def test_torch_inputs_give_same_step():
    H, g, b, delta = instance(700)
    hig, hib, _, _, s = solves(H, g, b)
    c = 0.2 * np.sqrt(2 * delta * s)
    ref = cpo_direction(g, b, c, hig, hib, delta)
    t = [torch.tensor(v) for v in (g, b, hig, hib)]
    out = cpo_direction(t[0], t[1], c, t[2], t[3], delta)
    assert isinstance(out.x, torch.Tensor) and out.x.dtype == torch.float64
    np.testing.assert_allclose(out.x.numpy(), ref.x, rtol=1e-12)
    assert out.case == ref.case and out.lam == pytest.approx(ref.lam)


def test_rejects_bad_delta():
    H, g, b, _ = instance(0)
    hig, hib, *_ = solves(H, g, b)
    with pytest.raises(ValueError):
        cpo_direction(g, b, 0.0, hig, hib, 0.0)


def test_tangent_plane_gives_one_step_whichever_side_the_rounding_of_b_lands():
    """c²/s = 2δ is decided by the last bits of B, which differ between CPUs: c one ulp
    either side of the tangent must give the same single feasible point."""
    H, g, b, delta = instance(400)
    hig, hib, _, _, s = solves(H, g, b)
    tangent = np.sqrt(2 * delta * s)
    for c in (np.nextafter(tangent, 0.0), tangent, np.nextafter(tangent, 1.0)):
        step = cpo_direction(g, b, float(c), hig, hib, delta)
        assert step.case == "infeasible_recovery"
        np.testing.assert_allclose(step.x, -(tangent / s) * hib, rtol=1e-9)


def test_gradients_parallel_up_to_noise_give_the_closest_point_of_the_plane():
    """g = 1.5·b plus float32-sized noise: no reward is gained along the plane, so the step
    is the plane's closest point, not a full-length move along the noise direction."""
    H, _, b, delta = instance(401)
    g = 1.5 * b + 1e-7 * np.random.default_rng(0).normal(size=b.shape)
    hig, hib, _, _, s = solves(H, g, b)
    c = 0.5 * np.sqrt(2 * delta * s)  # violated, the plane cuts the trust region
    step = cpo_direction(g, b, c, hig, hib, delta)
    assert step.case == "active"
    np.testing.assert_allclose(step.x, -(c / s) * hib, rtol=1e-6)
    assert step.expected_cost_change == pytest.approx(-c, rel=1e-9)
