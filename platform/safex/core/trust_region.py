"""Trust-region machinery shared by TRPO, TRPO-Lagrangian and CPO (torch).

Natural-gradient methods need H⁻¹g for H = ∇²KL (the Fisher matrix at θ_old), which is
far too large to materialise for a neural policy. We therefore only ever touch H through
Hessian-vector products (double backprop) and solve H x = g with conjugate gradient,
as in TRPO and thesis §6.5.1 ("we approximately compute them using the conjugate
gradient method").
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import torch
from torch import Tensor, nn

__all__ = [
    "backtracking_line_search",
    "conjugate_gradient",
    "fisher_vector_product",
    "flat_grad",
    "flat_params",
    "set_flat_params",
]


def conjugate_gradient(
    Avp: Callable[[Tensor], Tensor],
    b: Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
) -> Tensor:
    """Approximately solve A x = b for symmetric positive-definite A given only x ↦ A x.

    Starts from x₀ = 0 and stops after ``iters`` iterations or once the squared residual
    ‖b − A x‖² drops below ``residual_tol``. Exact (in exact arithmetic) after n = dim(b)
    iterations; TRPO/CPO use ~10 because a rough H⁻¹g is enough for a step direction.
    """
    b = b.detach()
    x = torch.zeros_like(b)
    r = b.clone()  # residual b − A x for x = 0
    p = r.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        if rr.item() < residual_tol:
            break
        Ap = Avp(p).detach()
        pAp = torch.dot(p, Ap)
        if pAp.item() <= 0.0:
            # A is not positive-definite along p (bad damping): stop with what we have.
            break
        alpha = rr / pAp
        x = x + alpha * p
        r = r - alpha * Ap
        rr_new = torch.dot(r, r)
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def _params_of(module_or_params: nn.Module | Iterable[Tensor]) -> list[Tensor]:
    if isinstance(module_or_params, nn.Module):
        return list(module_or_params.parameters())
    return list(module_or_params)


def flat_params(module: nn.Module | Iterable[Tensor]) -> Tensor:
    """All parameters concatenated into one detached 1-D tensor (a copy, safe to keep)."""
    params = _params_of(module)
    return torch.cat([p.detach().reshape(-1) for p in params]).clone()


@torch.no_grad()
def set_flat_params(module: nn.Module | Iterable[Tensor], flat: Tensor) -> None:
    """Write a flat vector back into the parameters, in ``parameters()`` order, in place."""
    params = _params_of(module)
    total = sum(p.numel() for p in params)
    if flat.numel() != total:
        raise ValueError(f"flat vector has {flat.numel()} entries, parameters need {total}")
    offset = 0
    for p in params:
        n = p.numel()
        p.copy_(flat[offset : offset + n].view_as(p))
        offset += n


def flat_grad(
    output: Tensor,
    params: Sequence[Tensor],
    retain_graph: bool = False,
    create_graph: bool = False,
) -> Tensor:
    """∂output/∂params as one flat vector; parameters the output does not use get zeros.

    Zeros (rather than an error) because e.g. the cost surrogate may not touch a
    reward-only head, yet CPO needs g and b in the same coordinates. ``create_graph``
    implies ``retain_graph`` (as in torch): a differentiable gradient needs the forward graph.
    """
    params = list(params)
    grads = torch.autograd.grad(
        output,
        params,
        retain_graph=retain_graph or create_graph,
        create_graph=create_graph,
        allow_unused=True,
    )
    return torch.cat(
        [
            (torch.zeros_like(p) if g is None else g).reshape(-1)
            for g, p in zip(grads, params, strict=True)
        ]
    )


def fisher_vector_product(
    kl_fn: Callable[[], Tensor],
    params: Sequence[Tensor],
    damping: float,
) -> Callable[[Tensor], Tensor]:
    """Return v ↦ (H + damping·I) v with H = ∇²_θ mean-KL at the current parameters.

    ``kl_fn()`` must return the scalar mean KL(π_old ‖ π_θ) over the batch with π_old
    detached. The first-order gradient graph is built once here and reused by every call
    (one extra backward per product instead of a full forward + two backwards), so the
    returned closure is only valid while the parameters keep their current values:
    build a new one after each policy update. Damping keeps CG well-posed when the
    sample Fisher is (near-)singular.
    """
    params = list(params)
    kl = kl_fn()
    grad_kl = flat_grad(kl, params, create_graph=True)

    def fvp(v: Tensor) -> Tensor:
        v = v.detach().to(dtype=grad_kl.dtype, device=grad_kl.device)
        if not grad_kl.requires_grad:  # KL independent of θ: H = 0
            return damping * v
        hv = flat_grad(torch.dot(grad_kl, v), params, retain_graph=True)
        return hv.detach() + damping * v

    return fvp


def backtracking_line_search(
    evaluate: Callable[[float], tuple[bool, dict[str, Any]]],
    max_backtracks: int = 10,
    decay: float = 0.8,
) -> tuple[float | None, dict[str, Any]]:
    """Try step fractions 1, decay, decay², … and return the first one ``evaluate`` accepts.

    ``evaluate(frac)`` applies θ_old + frac·x itself and checks its own criteria (KL ≤ δ,
    surrogate improved, CPO cost constraint, ...), so this helper stays algorithm-agnostic.
    ``max_backtracks`` is the total number of evaluations (fractions decay⁰ … decay^(n−1)).
    Returns ``(fraction, info)`` with the accepted evaluation's info plus ``"backtracks"``
    (index of the accepted fraction), or ``(None, info)`` of the last try when all are
    rejected — the caller must then restore θ_old, since the last try left its step applied.
    """
    if max_backtracks < 1:
        raise ValueError("max_backtracks must be >= 1")
    if not 0.0 < decay < 1.0:
        raise ValueError("decay must lie in (0, 1)")
    info: dict[str, Any] = {}
    for j in range(max_backtracks):
        frac = decay**j
        accepted, info = evaluate(frac)
        if accepted:
            return frac, {**info, "backtracks": j, "step_fraction": frac}
    return None, {**info, "backtracks": max_backtracks, "step_fraction": None}
