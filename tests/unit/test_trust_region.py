"""Conjugate gradient, Fisher-vector products, flat-parameter helpers and line search."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from torch.func import functional_call

from safex.core.trust_region import (
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)


@pytest.mark.parametrize(("n", "seed"), [(5, 0), (8, 1), (20, 2)])
def test_cg_matches_numpy_solve(n, seed):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, n))
    a = m @ m.T + n * np.eye(n)
    b = rng.normal(size=n)
    A = torch.tensor(a)
    x = conjugate_gradient(lambda v: A @ v, torch.tensor(b), iters=3 * n, residual_tol=1e-20)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(a, b), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("n", [6, 12])
def test_cg_converges_in_about_n_iterations_on_ill_conditioned_spd(n):
    """Conjugacy matters: ~n iterations solve a condition-1e3 system; steepest descent cannot."""
    rng = np.random.default_rng(n)
    basis, _ = np.linalg.qr(rng.normal(size=(n, n)))
    a = basis @ np.diag(np.logspace(0, 3, n)) @ basis.T
    b = rng.normal(size=n)
    A = torch.tensor(a)
    # n + 3: finite precision delays the exact-in-n-steps termination a little
    x = conjugate_gradient(lambda v: A @ v, torch.tensor(b), iters=n + 3, residual_tol=1e-30)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(a, b), rtol=1e-6, atol=1e-6)


def test_cg_few_iterations_is_approximate_and_zero_rhs_is_zero():
    rng = np.random.default_rng(3)
    m = rng.normal(size=(30, 30))
    A = torch.tensor(m @ m.T + 0.1 * np.eye(30))
    b = torch.tensor(rng.normal(size=30))
    x2 = conjugate_gradient(lambda v: A @ v, b, iters=2)
    assert not torch.allclose(A @ x2, b, atol=1e-3)
    assert torch.count_nonzero(conjugate_gradient(lambda v: A @ v, torch.zeros(30))) == 0


class TinyGaussian(nn.Module):
    """3 → 4 → 2 linear-tanh mean with a state-independent log-std."""

    def __init__(self) -> None:
        super().__init__()
        self.l1 = nn.Linear(3, 4)
        self.l2 = nn.Linear(4, 2)
        self.log_std = nn.Parameter(torch.tensor([-0.3, 0.2]))

    def forward(self, obs):
        return self.l2(torch.tanh(self.l1(obs))), self.log_std.expand(obs.shape[0], 2)


def gaussian_kl(mu_old, logstd_old, mu, logstd):
    """Mean over the batch of KL(N_old ‖ N_θ) for diagonal Gaussians."""
    var_old, var = torch.exp(2 * logstd_old), torch.exp(2 * logstd)
    kl = logstd - logstd_old + (var_old + (mu_old - mu) ** 2) / (2 * var) - 0.5
    return kl.sum(-1).mean()


def _unflatten(module, flat):
    out, off = {}, 0
    for name, p in module.named_parameters():
        out[name] = flat[off : off + p.numel()].view_as(p)
        off += p.numel()
    return out


@pytest.mark.parametrize("perturb", [0.0, 0.3])
def test_fvp_matches_full_kl_hessian(perturb):
    torch.manual_seed(0)
    pi = TinyGaussian().double()
    obs = torch.randn(7, 3, dtype=torch.float64)
    with torch.no_grad():  # clone: log_std.expand is a view that set_flat_params would mutate
        mu_old, ls_old = (t.clone() for t in pi(obs))
    if perturb:  # Hessian away from θ_old (not just the Fisher) must match too
        set_flat_params(pi, flat_params(pi) + perturb * torch.randn(flat_params(pi).numel()))
    theta = flat_params(pi)

    def kl_of_flat(flat):
        mu, ls = functional_call(pi, _unflatten(pi, flat), (obs,))
        return gaussian_kl(mu_old, ls_old, mu, ls)

    hess = torch.autograd.functional.hessian(kl_of_flat, theta)
    damping = 0.1
    params = list(pi.parameters())
    fvp = fisher_vector_product(lambda: gaussian_kl(mu_old, ls_old, *pi(obs)), params, damping)
    for _ in range(3):
        v = torch.randn(theta.numel(), dtype=torch.float64)
        expected = hess @ v + damping * v
        torch.testing.assert_close(fvp(v), expected, rtol=1e-10, atol=1e-10)
    if perturb:
        return  # away from θ_old the KL Hessian may be indefinite; CG needs SPD
    # at θ_old H is the (PSD) Fisher: the closure feeds CG, which solves (H + damping·I) x = g
    g = torch.randn(theta.numel(), dtype=torch.float64)
    x = conjugate_gradient(fvp, g, iters=200, residual_tol=1e-24)
    full = hess + damping * torch.eye(theta.numel(), dtype=torch.float64)
    torch.testing.assert_close(x, torch.linalg.solve(full, g), rtol=1e-6, atol=1e-6)


def test_flat_params_round_trip_and_flat_grad():
    torch.manual_seed(1)
    pi = TinyGaussian()
    theta = flat_params(pi)
    assert theta.numel() == sum(p.numel() for p in pi.parameters())
    new = torch.arange(theta.numel(), dtype=theta.dtype)
    set_flat_params(pi, new)
    torch.testing.assert_close(flat_params(pi), new)
    # parameters() order: own parameters (log_std) first, then children
    assert torch.equal(pi.log_std.data, new[:2])
    theta[0] = 123.0  # flat_params returns a copy
    assert pi.l1.weight.data.view(-1)[0] != 123.0
    with pytest.raises(ValueError):
        set_flat_params(pi, new[:-1])
    # unused parameters (log_std here) get zero gradient, not an error
    out = pi.l2(torch.tanh(pi.l1(torch.ones(1, 3)))).sum()
    g = flat_grad(out, list(pi.parameters()))
    assert g.shape == theta.shape and torch.count_nonzero(g[:2]) == 0
    assert torch.count_nonzero(g[2:]) > 0


def test_line_search_order_accept_and_reject():
    tried = []

    def accept_third(frac):
        tried.append(frac)
        return len(tried) == 3, {"kl": frac}

    frac, info = backtracking_line_search(accept_third, max_backtracks=10, decay=0.5)
    assert tried == [1.0, 0.5, 0.25]
    assert frac == 0.25 and info["backtracks"] == 2 and info["kl"] == 0.25

    tried.clear()

    def reject_all(frac):
        tried.append(frac)
        return False, {"kl": frac}

    frac, info = backtracking_line_search(reject_all, max_backtracks=4, decay=0.8)
    assert frac is None and info["backtracks"] == 4 and info["kl"] == pytest.approx(0.512)
    np.testing.assert_allclose(tried, [1.0, 0.8, 0.64, 0.512])

    frac, _ = backtracking_line_search(lambda f: (True, {}))
    assert frac == 1.0
