"""Analytic CPO step for one constraint (thesis §6.5, Theorem 2 of §6.10, eq. 6.14).

Solves the linear-quadratic sub-problem (6.11) around θ_k,

    max_x gᵀx   s.t.   bᵀx + c ≤ 0,   ½ xᵀHx ≤ δ,          c = J_C(π_k) − d,

through its two-variable dual, so H is only needed through the CG solutions H⁻¹g, H⁻¹b.

Conventions. Theorem 2 is stated for *min* gᵀx with xᵀHx ≤ δ; (6.11) maximises and keeps
the ½. Substituting g → −g (hence r → −r) and δ → 2δ, the dual of (6.11) is

    max_{λ>0, ν≥0}  −(q − 2νr + ν²s)/(2λ) + νc − λδ,      x* = (H⁻¹g − ν*H⁻¹b)/λ*   (6.13)

with q = gᵀH⁻¹g, r = gᵀH⁻¹b, s = bᵀH⁻¹b. For fixed λ the best ν is ν(λ) = ((λc + r)/s)₊,
splitting λ ≥ 0 into Λ_a = {λc + r > 0} (constraint pushes, ν > 0) and
Λ_b = {λc + r ≤ 0} (ν = 0), where the dual reads

    f_a(λ) = −½(A/λ + Bλ) + rc/s,  A = q − r²/s ≥ 0 (Cauchy–Schwarz),  B = 2δ − c²/s,
    f_b(λ) = −½(q/λ + 2δλ),

maximised on each piece by Proj(√(A/B), Λ_a) and Proj(√(q/2δ), Λ_b); the larger value
wins (ties → a, as in the proof). B compares the trust region with the constraint
plane: c²/(2s) is ½xᵀHx of the closest point of {bᵀx + c = 0}. Hence

* B ≤ 0, c < 0: the trust region lies inside the safe half-space → plain TRPO step;
* B ≤ 0, c > 0: no feasible point → recovery step (6.14) x = −√(2δ/s)·H⁻¹b, the limit
  of the feasible solution as the feasible set shrinks to a point;
* B > 0: the piecewise dual above.

Both degenerate limits are decided with a relative tolerance, not at exactly 0, so the
step does not depend on a CPU's rounding: B ≤ TANGENT_RTOL·2δ is the tangent plane (its
single point), and A ≤ ALIGNED_RTOL·q is g ∥ b (A = 0: the plane's closest point).

Array-agnostic: all scalar work is in Python floats and x is a linear combination of the
given H⁻¹g, H⁻¹b, so 1-D numpy arrays and torch tensors both work and x comes back in
the input's type, dtype and device (the CPO learner keeps everything in torch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["CPOCase", "CPOStep", "cpo_direction"]

CPOCase = Literal["inactive", "active", "infeasible_recovery"]
#: B below this fraction of 2δ counts as 0: the plane touches the trust region at one point.
TANGENT_RTOL = 1e-12
#: A = q − r²/s below this fraction of q counts as 0 (g and b parallel in the H⁻¹ metric,
#: cos² > 1 − 10⁻⁴): moving along the plane gains a negligible √(AB) of reward.
ALIGNED_RTOL = 1e-4


@dataclass(frozen=True)
class CPOStep:
    """Result of :func:`cpo_direction`.

    ``case``: "inactive" — the cost constraint does not bind (ν* = 0, plain trust-region
    step); "active" — it binds (ν* > 0, or the degenerate A = 0 limit); "infeasible_recovery"
    — (6.11) has no feasible point and ``x`` is the pure cost-decrease step (6.14).
    ``lam``/``nu`` are the dual optimum λ*, ν* of (6.11). In the recovery case (6.11) has no
    dual optimum: ``lam`` is 0 and ``nu`` is the step length √(2δ/s), x = −ν·H⁻¹b.
    ``expected_improve`` = gᵀx and ``expected_cost_change`` = bᵀx are the linear model's
    predictions, handy for line-search acceptance ratios.
    """

    x: Any
    case: CPOCase
    nu: float
    lam: float
    q: float
    r: float
    s: float
    expected_improve: float
    expected_cost_change: float


def _dot(a: Any, b: Any) -> float:
    return float((a * b).sum())


def _proj(x: float, lo: float, hi: float) -> float:
    return max(lo, min(hi, x))


def cpo_direction(
    g: Any,
    b: Any,
    c: float,
    H_inv_g: Any,
    H_inv_b: Any,
    delta: float,
    eps: float = 1e-8,
) -> CPOStep:
    """Solve (6.11) for one constraint analytically (Theorem 2, adapted as in the module doc).

    ``eps`` is the threshold below which q or s count as zero (no reward / no cost
    gradient): with s ≤ eps the constraint is treated as inactive if c ≤ 0, and if c > 0
    (violated, yet no first-order way to reduce it) a zero recovery step is returned.
    """
    if delta <= 0.0:
        raise ValueError("trust-region size delta must be > 0")
    c = float(c)
    q, r, s = _dot(g, H_inv_g), _dot(g, H_inv_b), _dot(b, H_inv_b)

    def result(x: Any, case: CPOCase, nu: float, lam: float) -> CPOStep:
        return CPOStep(x, case, nu, lam, q, r, s, _dot(g, x), _dot(b, x))

    def trust_region_step() -> CPOStep:
        # Λ_b optimum without the constraint: λ = √(q/2δ), x = √(2δ/q)·H⁻¹g, ½xᵀHx = δ.
        if q <= eps:
            return result(H_inv_g * 0.0, "inactive", 0.0, math.sqrt(max(q, 0.0) / (2 * delta)))
        lam = math.sqrt(q / (2.0 * delta))
        return result(H_inv_g * (1.0 / lam), "inactive", 0.0, lam)

    if s <= eps:  # constraint gradient vanishes: the linear model cannot change the cost
        if c <= 0.0:
            return trust_region_step()
        return result(H_inv_b * 0.0, "infeasible_recovery", 0.0, 0.0)

    B = 2.0 * delta - c * c / s
    if B <= TANGENT_RTOL * 2.0 * delta:  # tangent plane: its single feasible point
        if c < 0.0:  # trust region entirely inside the safe half-space
            return trust_region_step()
        nu = math.sqrt(2.0 * delta / s)  # eq. 6.14
        return result(H_inv_b * (-nu), "infeasible_recovery", nu, 0.0)

    lam, nu, active = _solve_dual(q, r, s, c, delta, B)
    if active:
        # x = (H⁻¹g − νH⁻¹b)/λ rewritten with ν = (λc + r)/s: the part of H⁻¹g orthogonal
        # to b (H-norm² = A) scaled by 1/λ, plus the closest point of the constraint plane.
        # Stable for small λ; at λ = 0 (only when A = 0) the first part vanishes.
        x = H_inv_b * (-c / s)
        if lam > 0.0:
            x = x + (H_inv_g - H_inv_b * (r / s)) * (1.0 / lam)
        return result(x, "active", nu, lam)
    if lam == 0.0 or q <= eps:  # no reward gradient: nothing to gain
        return result(H_inv_g * 0.0, "inactive", 0.0, lam)
    return result(H_inv_g * (1.0 / lam), "inactive", 0.0, lam)


def _solve_dual(
    q: float, r: float, s: float, c: float, delta: float, B: float
) -> tuple[float, float, bool]:
    """Theorem 2's piecewise dual for B > 0: returns (λ*, ν*, whether piece a won)."""
    A = q - r * r / s
    # A noise-level A > 0 would give λ = √(A/B) ≈ 0: a full-length step along the noise.
    if A <= ALIGNED_RTOL * q:  # also A < 0, which inexact CG can give
        A = 0.0
    inf = math.inf
    # Λ_a = {λ ≥ 0: λc + r > 0}, Λ_b = {λ ≥ 0: λc + r ≤ 0}, as closed intervals or None.
    seg_a: tuple[float, float] | None
    seg_b: tuple[float, float] | None
    if c > 0.0:
        thr = -r / c
        seg_a = (max(0.0, thr), inf)
        seg_b = (0.0, thr) if thr > 0.0 else None
    elif c < 0.0:
        thr = -r / c
        seg_a = (0.0, thr) if thr > 0.0 else None
        seg_b = (max(0.0, thr), inf)
    else:
        seg_a, seg_b = ((0.0, inf), None) if r > 0.0 else (None, (0.0, inf))

    def f_a(lam: float) -> float:
        if lam == 0.0:
            return r * c / s if A == 0.0 else -inf
        return -0.5 * (A / lam + B * lam) + r * c / s

    def f_b(lam: float) -> float:
        if lam == 0.0:
            return 0.0 if q <= 0.0 else -inf
        return -0.5 * (q / lam + 2.0 * delta * lam)

    lam_a = _proj(math.sqrt(A / B), *seg_a) if seg_a is not None else None
    lam_b = _proj(math.sqrt(max(q, 0.0) / (2.0 * delta)), *seg_b) if seg_b is not None else None
    val_a = f_a(lam_a) if lam_a is not None else -inf
    val_b = f_b(lam_b) if lam_b is not None else -inf
    if lam_a is not None and val_a >= val_b:  # ties → a, as in the proof
        return lam_a, max(0.0, (lam_a * c + r) / s), True
    assert lam_b is not None  # Λ_a ∪ Λ_b = [0, ∞), so one piece is non-empty
    return lam_b, 0.0, False
