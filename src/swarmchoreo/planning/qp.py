"""Small dense QPs (DAQP, piqp where it cannot decide), and the lazy cutting-plane loop for the limits."""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
import piqp

from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.bounds import LinearBounds, unit_rows

MAX_ITER = 250
"""Interior-point iterations of a first attempt (a well-posed limits QP takes 10-30)."""
FEASIBILITY_TOL = 1e-9
"""Largest violation of a normalized row for which a solution is accepted (DAQP's, or piqp's iterate that
ran out of iterations)."""
_DAQP_INF = 1e30
"""DAQP's infinite bound."""
_DAQP_INFEASIBLE = -1
"""DAQP's exit flag for a problem it found infeasible."""


@dataclass
class QPResult:
    ok: bool
    x: FloatArray
    status: str
    solves: int


def solve_qp(
    hess: FloatArray, grad: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray, *,
    confirm_infeasible: bool = True,
) -> tuple[bool, FloatArray, str]:
    """``min 0.5 x^T hess x + grad^T x`` s.t. ``lo <= g x <= hi`` (``hess`` positive definite).

    DAQP first: a dual active-set method, the fit for these QPs (tens of variables, hundreds of rows, few
    of them active), several times faster here than an interior point. Its answer is taken when it reports
    an optimum that satisfies every normalized row within ``FEASIBILITY_TOL``; anything else (infeasible,
    cycling, iteration limit) is decided by piqp (dense interior point). ``confirm_infeasible=False``: DAQP's
    verdict "infeasible" is taken as it is, for a caller with its own way on (piqp agreed with all 143 such
    verdicts in seven experiment-radii plans, at about 6 ms each)."""
    p, c = _scaled(hess, grad)
    if not g.shape[0]:
        return _solve_piqp(p, c, g, lo, hi)
    return _solve_unit(p, c, *unit_rows(g, lo, hi), confirm_infeasible=confirm_infeasible)


def _scaled(hess: FloatArray, grad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The objective divided by the largest diagonal entry of ``hess``."""
    scale = max(float(np.max(np.abs(np.diag(hess)))), 1e-300)
    return hess / scale, grad / scale


def _solve_unit(
    p: FloatArray, c: FloatArray, gg: FloatArray, lo_n: FloatArray, hi_n: FloatArray, *, confirm_infeasible: bool,
    start: FloatArray | None = None,
) -> tuple[bool, FloatArray, str]:
    """:func:`solve_qp` of a scaled objective and unit rows (at least one). ``start``: a point whose nearly
    active rows seed DAQP's active set (a warm start: the same optimum, in fewer iterations when the
    problem is close to one solved before)."""
    n = p.shape[0]
    warm = {} if start is None else {"primal_start": np.ascontiguousarray(start, dtype=float)}
    x, _fval, flag, _info = daqp.solve(
        np.ascontiguousarray(p), np.ascontiguousarray(c), np.ascontiguousarray(gg),
        np.minimum(hi_n, _DAQP_INF), np.maximum(lo_n, -_DAQP_INF), primal_tol=FEASIBILITY_TOL * 1e-1, **warm,
    )
    x = np.asarray(x, dtype=float).reshape(n)
    if flag == 1 and bool(np.all(np.isfinite(x))):
        gx = gg @ x
        if bool(np.all(gx >= lo_n - FEASIBILITY_TOL) and np.all(gx <= hi_n + FEASIBILITY_TOL)):
            return True, x, "DAQP_SOLVED"
    if flag == _DAQP_INFEASIBLE and not confirm_infeasible:
        return False, x, "DAQP_INFEASIBLE"
    return _solve_piqp(p, c, gg, lo_n, hi_n)


def _solve_piqp(
    p: FloatArray, c: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[bool, FloatArray, str]:
    """piqp (dense) on a scaled problem with normalized rows."""
    n = p.shape[0]
    solver = piqp.DenseSolver()
    solver.settings.verbose = False
    solver.settings.eps_abs = 1e-9
    solver.settings.eps_rel = 1e-10
    solver.settings.max_iter = MAX_ITER
    if g.shape[0]:
        solver.setup(np.asfortranarray(p), c, None, None, np.asfortranarray(g), lo, hi)
    else:
        solver.setup(np.asfortranarray(p), c)
    status = solver.solve()
    x = np.array(solver.result.x, dtype=float).reshape(n)
    ok = status == piqp.PIQP_SOLVED and bool(np.all(np.isfinite(x)))
    if status == piqp.PIQP_MAX_ITER_REACHED and bool(np.all(np.isfinite(x))) and g.shape[0]:
        # Degenerate instances (rows active at the boundary states, say) can stall the duality gap
        # at ~1e-9 with a feasible iterate: it is the answer (optimality only shapes the smoothness;
        # the caller checks the exact limits).
        gx = g @ x
        ok = bool(np.all(gx >= lo - FEASIBILITY_TOL) and np.all(gx <= hi + FEASIBILITY_TOL))
    return ok, x, str(status).split(".")[-1]


def solve_with_bounds(
    hess: FloatArray,
    grad: FloatArray,
    bounds: LinearBounds,
    x0: FloatArray,
    extra: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    max_rounds: int = 40,
    n_aux: int = 0,
    confirm_infeasible: bool = True,
) -> QPResult:
    """Solve the QP with the extra rows and lazily activated limit rows until the exact limits hold.

    ``x0`` seeds the active set (its violated bound points are activated first, and its nearly active
    rows start DAQP's active set; each round after it starts from the last solution). The last ``n_aux``
    variables (e.g. slacks) take no part in the limits; ``extra`` rows span all variables.
    ``confirm_infeasible``: as for :func:`solve_qp`."""
    nx = hess.shape[0] - n_aux
    bounds.update(x0[:nx])
    solves = 0
    x = x0
    p, c = _scaled(hess, grad)
    # The extra rows once, the limit rows as often as they change, scaled to unit norm (as solve_qp would).
    more = unit_rows(*extra) if extra is not None and extra[0].shape[0] else None
    for _ in range(max_rounds):
        g, lo, hi = bounds.unit_rows(n_aux)
        if more is not None:
            g = np.vstack([g, more[0]])
            lo = np.concatenate([lo, more[1]])
            hi = np.concatenate([hi, more[2]])
        if g.shape[0]:
            ok, x, status = _solve_unit(p, c, g, lo, hi, confirm_infeasible=confirm_infeasible, start=x)
        else:
            ok, x, status = _solve_piqp(p, c, g, lo, hi)
        solves += 1
        if not ok:
            return QPResult(False, x, status, solves)
        if not bounds.update(x[:nx]):
            ok = bounds.satisfied(x[:nx])
            return QPResult(ok, x, "solved" if ok else "bounds", solves)
    return QPResult(bounds.satisfied(x[:nx]), x, "rounds", solves)
