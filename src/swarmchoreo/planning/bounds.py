"""Continuous-time bounds from the Bernstein convex hull, and their linear (QP) form.

Every trajectory of a transition has control points ``c = M d + Nz z`` per axis (see
:class:`~swarmchoreo.planning.basis.BasisData`). The curve, its velocity and its acceleration lie in the
convex hulls of the control points of sub-curves (de Casteljau, breakpoints ``BOUND_PIECES``), so

* box: every position "bound point" inside the box  =>  the curve is inside the box for all t;
* speed: every velocity bound point with norm <= v_max  =>  ||v(t)|| <= v_max for all t (the norm is
  convex, its maximum over a hull is at a vertex); likewise for acceleration.

* thrust floor: the thrust per kg ``g + a_z`` stays at least :data:`THRUST_FLOOR` at every acceleration bound
  point (a half-space: linear), so the thrust never nears zero, where its direction, the tilt, cannot
  be bounded and the proof refuses the trajectory (:data:`~swarmchoreo.core.proof.MIN_THRUST`); only a
  ``max_acceleration`` above ``g - THRUST_FLOOR`` can reach it;
* tilt: the thrust direction ``a + g e_z`` of a quadrotor is within ``max_tilt_deg`` of vertical iff
  ``||a_xy|| <= tan(theta) (g + a_z)``, a convex cone in the acceleration: every acceleration bound
  point inside it  =>  the tilt stays within the limit for all t;
* thrust ceiling: the thrust per kg ``||a + g e_z||`` at most ``max_thrust / mass`` (when the limits set
  ``max_thrust``; a show's planner limits always do:
  :meth:`~swarmchoreo.core.limits.Limits.with_thrust_ceiling`), a ball centred at ``-g e_z``: every
  acceleration bound point inside it  =>  the collective thrust stays within ``max_thrust`` for all t.

Checks use the exact norms. The QPs use linear constraints (the tilt cone is replaced by an inscribed
``TILT_FACETS``-sided pyramid, again an inner approximation): the box is exact, and the norm balls (the
thrust ball too, shifted to its centre ``-g e_z``) are replaced by an inscribed polytope (convex hull of a
geodesic icosphere with 642 vertices on the sphere, 1280 facets, every facet at >= 0.9955 of the radius:
:func:`ball_polytope`), an *inner* approximation, so QP-feasible points satisfy the exact limits. Rows
are added lazily (cutting planes): only for bound points whose exact norm is violated, and only the facets
that point violates, which keeps the QPs small. A fine polytope matters: near the ends the bound points
are pinned by the boundary states, and a coarse polytope (the cube, ``v_max / sqrt(3)`` per axis, or 80
facets at 0.934) would reject primitives that fly near the speed limit. The thrust ball's polytope is
the same icosphere (:data:`THRUST_POLYTOPE_LEVEL`): it has a vertex straight up, so a vertical thrust
(takeoffs, landings) may use the whole ceiling, and every direction at least 0.9955 of it. (A single
plane along the tilt cone, ``a_z + g <= cos(theta) max_thrust / mass``, is inside the ball too, but it
gives up ``1 - cos(theta)`` of the ceiling straight up: at 35 degrees and 0.40 N that leaves 0.328 N,
less than a 34 g drone's weight.)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from swarmchoreo.core.limits import GRAVITY, Limits
from swarmchoreo.core.proof import MIN_THRUST
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import _frozen, basis_data, derivative_matrix, subdivision_matrices

Pieces = int | tuple[float, ...]
_GVEC = np.array([0.0, 0.0, GRAVITY])

BOUND_PIECES: Pieces = (0.0, 0.01, 0.04, 0.15, 0.5, 0.85, 0.96, 0.99, 1.0)
"""Breakpoints (tau) of the sub-curves used for every hull bound: short pieces at both ends, where the
control points are pinned by the boundary conditions (a drone leaving a primitive near the box edge, or near
the speed limit, would otherwise look infeasible), longer ones inside."""

_TOL = 1e-9
TILT_FACETS = 64
"""Sides of the inscribed pyramid that stands for the tilt cone in the QPs (apothem cos(pi/64) = 0.9988)."""
THRUST_FLOOR = 2.0 * MIN_THRUST
"""The planner keeps ``g + a_z`` (m/s^2) at least this at every acceleration bound point: twice the
proof's :data:`~swarmchoreo.core.proof.MIN_THRUST`, so the proof's certified minimum clears it."""
THRUST_POLYTOPE_LEVEL = 3
"""Subdivisions of the icosphere inscribed in the thrust ball (:func:`ball_polytope`): 1280 facets at >= 0.9955
of the radius, a vertex straight up. Level 4 (5120 facets at >= 0.9989) measured hardly closer and slower:
a 36-drone transition held to 0.40 N was proven at 0.3980 N (level 4: 0.3986 N) in 21 ms (34 ms), a
25-drone landing held to 0.4169 N at 0.4163 N (0.4164 N) in 75 ms (150 ms): what is left is mostly the
hull's control points lying outside the curve, not the polytope."""
_MARGIN = 1e-7  # QP rows are tightened by this much so solver tolerances never break the exact checks


@lru_cache(maxsize=4)
def ball_polytope(level: int = 1) -> tuple[FloatArray, FloatArray]:
    """Inscribed polytope of the unit ball: facet normals (F, 3) and offsets (F,) with ``n_f . x <= h_f``.

    Vertices lie on the unit sphere (geodesic icosphere, ``level`` subdivisions), so the polytope is inside
    the ball. ``level=1``: 80 facets, ``min(h) ~ 0.94``."""
    phi = (1 + 5**0.5) / 2
    v = [(-1, phi, 0), (1, phi, 0), (-1, -phi, 0), (1, -phi, 0), (0, -1, phi), (0, 1, phi),
         (0, -1, -phi), (0, 1, -phi), (phi, 0, -1), (phi, 0, 1), (-phi, 0, -1), (-phi, 0, 1)]
    verts = np.array(v, dtype=float)
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    for _ in range(level):
        hull = ConvexHull(verts)
        new = [verts]
        for a, b, c in hull.simplices:
            for i, j in ((a, b), (b, c), (c, a)):
                m = verts[i] + verts[j]
                new.append((m / np.linalg.norm(m))[None])
        verts = np.unique(np.round(np.concatenate(new), 12), axis=0)
    hull = ConvexHull(verts)
    normals = hull.equations[:, :3]
    offsets = -hull.equations[:, 3]
    return _frozen(normals), _frozen(offsets)


@dataclass(frozen=True)
class BoundMaps:
    """Linear maps from control points (P+1,) to bound points, per derivative 0, 1, 2 (in tau units).

    ``S[k]`` (R_k, P+1): bound points of the k-th tau-derivative; ``A[k] = S[k] @ Nz`` (R_k, nf) and
    ``B[k] = S[k] @ M`` (R_k, 10) split them into the free-variable and boundary parts."""

    S: tuple[FloatArray, FloatArray, FloatArray]
    A: tuple[FloatArray, FloatArray, FloatArray]
    B: tuple[FloatArray, FloatArray, FloatArray]


@lru_cache(maxsize=16)
def bound_maps(degree: int, pieces: Pieces = BOUND_PIECES) -> BoundMaps:
    bd = basis_data(degree)
    s_list, a_list, b_list = [], [], []
    for k in range(3):
        sub = subdivision_matrices(degree - k, pieces)  # (S, P-k+1, P-k+1)
        s = np.concatenate(list(sub), axis=0) @ derivative_matrix(degree, k)
        s_list.append(_frozen(s))
        a_list.append(_frozen(s @ bd.Nz))
        b_list.append(_frozen(s @ bd.M))
    return BoundMaps(S=tuple(s_list), A=tuple(a_list), B=tuple(b_list))  # type: ignore[arg-type]


def bound_points(control_points: FloatArray, duration: float, pieces: Pieces = BOUND_PIECES) -> list[FloatArray]:
    """Position, velocity (m/s) and acceleration (m/s^2) bound points, each (N, R_k, 3)."""
    maps = bound_maps(control_points.shape[-2] - 1, pieces)
    return [np.einsum("rp,npd->nrd", maps.S[k], control_points) / duration**k for k in range(3)]


def tilt_excess(acc: FloatArray, limits: Limits) -> FloatArray:
    """``||a_xy|| - tan(theta) (g + a_z)`` of acceleration points (..., 3), m/s^2 (> 0: tilt limit violated;
    ``-inf`` without a tilt limit)."""
    if limits.max_tilt_deg is None:
        return np.full(acc.shape[:-1], -np.inf)
    t = np.tan(np.radians(limits.max_tilt_deg))
    return np.asarray(np.hypot(acc[..., 0], acc[..., 1]) - t * (GRAVITY + acc[..., 2]))


def thrust_excess(acc: FloatArray, limits: Limits) -> FloatArray:
    """``||a + g e_z|| - max_thrust / mass`` of acceleration points (..., 3), m/s^2 (> 0: more thrust than
    ``max_thrust``; ``-inf`` without a thrust limit)."""
    ceiling = limits.thrust_per_kg
    if ceiling is None:
        return np.full(acc.shape[:-1], -np.inf)
    return np.asarray(np.linalg.norm(acc + _GVEC, axis=-1) - ceiling)


def thrust_deficit(acc: FloatArray) -> FloatArray:
    """``THRUST_FLOOR - (g + a_z)`` of acceleration points (..., 3), m/s^2 (> 0: below the thrust floor)."""
    return np.asarray(THRUST_FLOOR - GRAVITY - acc[..., 2])


@lru_cache(maxsize=4)
def tilt_pyramid(max_tilt_deg: float) -> tuple[FloatArray, float]:
    """Rows ``(F, 3)`` and offset ``h`` of the inscribed pyramid ``R a <= h``: ``u_f . a_xy - c t a_z <= c t g``
    with ``u_f`` the unit directions at angles 2 pi f / F, ``t = tan(theta)``, ``c = cos(pi / F)``."""
    ang = 2 * np.pi * np.arange(TILT_FACETS) / TILT_FACETS
    ct = float(np.cos(np.pi / TILT_FACETS) * np.tan(np.radians(max_tilt_deg)))
    rows = np.stack([np.cos(ang), np.sin(ang), np.full(TILT_FACETS, -ct)], axis=1)
    return _frozen(rows), ct * GRAVITY


@dataclass(frozen=True)
class HullBounds:
    """Certified per-drone bounds (N,) valid for every t in the window (convex hull of sub-curves)."""

    lower: FloatArray  # (N, 3) position lower bound, m
    upper: FloatArray  # (N, 3) position upper bound, m
    speed: FloatArray  # (N,) upper bound on ||v||, m/s
    acceleration: FloatArray  # (N,) upper bound on ||a||, m/s^2
    acceleration_points: FloatArray  # (N, R, 3) acceleration bound points (for the tilt cone), m/s^2


def hull_bounds(control_points: FloatArray, duration: float, pieces: Pieces = BOUND_PIECES) -> HullBounds:
    pos, vel, acc = bound_points(control_points, duration, pieces)
    return HullBounds(
        lower=pos.min(axis=1),
        upper=pos.max(axis=1),
        speed=np.linalg.norm(vel, axis=-1).max(axis=1),
        acceleration=np.linalg.norm(acc, axis=-1).max(axis=1),
        acceleration_points=acc,
    )


def violations(
    control_points: FloatArray, duration: float, limits: Limits, pieces: Pieces = BOUND_PIECES
) -> FloatArray:
    """Per drone, True where some certified bound is violated, (N,) bool."""
    hb = hull_bounds(control_points, duration, pieces)
    tol_box = _TOL * (1.0 + np.abs(limits.upper - limits.lower))
    bad = np.any(hb.lower < limits.lower - tol_box, axis=1) | np.any(hb.upper > limits.upper + tol_box, axis=1)
    bad |= hb.speed > limits.max_velocity * (1 + _TOL)
    bad |= hb.acceleration > limits.max_acceleration * (1 + _TOL)
    bad |= np.any(tilt_excess(hb.acceleration_points, limits) > _TOL, axis=1)
    bad |= np.any(thrust_deficit(hb.acceleration_points) > _TOL, axis=1)
    bad |= np.any(_over_ceiling(hb.acceleration_points, limits), axis=1)
    return np.asarray(bad)


def _over_ceiling(acc: FloatArray, limits: Limits) -> NDArray[np.bool_]:
    """Acceleration points (..., 3) whose thrust per kg exceeds the ceiling (relative tolerance, as the
    norms; the same test, in the same floating-point order, as :func:`_above_ceiling`); all False without
    a thrust limit."""
    ceiling = limits.thrust_per_kg
    if ceiling is None:
        return np.zeros(acc.shape[:-1], dtype=bool)
    wz = acc[..., 2] + GRAVITY
    return np.asarray(np.sqrt(acc[..., 0] * acc[..., 0] + acc[..., 1] * acc[..., 1] + wz * wz) > ceiling * (1 + _TOL))


class LinearBounds:
    """Lazily generated linear constraints ``lo <= G x <= hi`` enforcing the limits for one drone.

    ``x`` stacks the free control points of the three axes, (3 nf,). ``d`` is the drone's boundary
    vector (3, 10) in tau units, ``duration`` the transition length T (s)."""

    def __init__(
        self, d: FloatArray, duration: float, limits: Limits, degree: int, pieces: Pieces = BOUND_PIECES
    ) -> None:
        self.maps = bound_maps(degree, pieces)
        self.nf = basis_data(degree).n_free
        self.limits = limits
        self.scale = [duration**-k for k in range(3)]
        self.base = [self.scale[k] * (self.maps.B[k] @ d.T) for k in range(3)]  # (R_k, 3)
        self.lin = [self.scale[k] * self.maps.A[k] for k in range(3)]  # (R_k, nf)
        self.normals, self.offsets = ball_polytope(3)
        self._tan_tilt = -1.0 if limits.max_tilt_deg is None else float(np.tan(np.radians(limits.max_tilt_deg)))
        ceiling = limits.thrust_per_kg
        self._ceiling = -1.0 if ceiling is None else float(ceiling)  # m/s^2 per kg, negative: no thrust limit
        n_pts = [self.base[k].shape[0] for k in range(3)]
        # Active rows as masks: box rows per bound point, norm-ball facets, tilt-pyramid facets and
        # thrust-ball facets per (bound point, facet) with the points that have any (``*_points``),
        # thrust-floor rows per acceleration bound point. A row is never dropped.
        self.box = np.zeros(n_pts[0], dtype=bool)
        self.facets = [np.zeros((0, 0), dtype=bool)] + [
            np.zeros((n_pts[k], self.normals.shape[0]), dtype=bool) for k in (1, 2)]
        self.facet_points = [np.zeros(n_pts[k], dtype=bool) for k in range(3)]
        self.tilt = np.zeros((n_pts[2], TILT_FACETS), dtype=bool)
        self.tilt_points = np.zeros(n_pts[2], dtype=bool)
        self.floor = np.zeros(n_pts[2], dtype=bool)
        self.thrust_normals, self.thrust_offsets = ball_polytope(THRUST_POLYTOPE_LEVEL)
        n_thrust = self.thrust_normals.shape[0] if ceiling is not None else 0  # no masks without a limit
        self.thrust = np.zeros((n_pts[2], n_thrust), dtype=bool)
        self.thrust_points = np.zeros(n_pts[2], dtype=bool)
        self._rows: tuple[FloatArray, FloatArray, FloatArray] | None = None  # rows() until update() adds one
        self._unit: tuple[int, tuple[FloatArray, FloatArray, FloatArray]] | None = None  # unit_rows(), likewise
        # The rows per kind (box, velocity facets, acceleration facets, tilt, floor, thrust), each built again only
        # after update() added one of its kind; and the bound points of the last x.
        self._blocks: dict[str, tuple[FloatArray, FloatArray, FloatArray] | None] = dict.fromkeys(_KINDS)
        self._points: tuple[bytes, list[FloatArray]] | None = None
        self.movable = [np.abs(self.lin[k]).max(axis=1) >= 1e-12 for k in range(3)]  # bound points x can move

    def points(self, x: FloatArray) -> list[FloatArray]:
        key = np.ascontiguousarray(x).tobytes()
        if self._points is None or self._points[0] != key:
            z = x.reshape(3, self.nf)
            self._points = (key, [self.base[k] + self.lin[k] @ z.T for k in range(3)])
        return self._points[1]

    def fixed_violation(self) -> str | None:
        """A limit violated by bound points that no free variable can move (the boundary states), else None."""
        lim = self.limits
        fixed = [~m for m in self.movable]
        p = self.base[0][fixed[0]]
        if p.size and (np.any(p < lim.lower - 1e-9) or np.any(p > lim.upper + 1e-9)):
            return "boundary position outside the flight box"
        v = self.base[1][fixed[1]]
        if v.size and np.linalg.norm(v, axis=1).max() > lim.max_velocity * (1 + _TOL):
            return "boundary velocity bound exceeds max_velocity"
        a = self.base[2][fixed[2]]
        if a.size and np.linalg.norm(a, axis=1).max() > lim.max_acceleration * (1 + _TOL):
            return "boundary acceleration bound exceeds max_acceleration"
        if a.size and np.max(tilt_excess(a, lim)) > _TOL:
            return "boundary acceleration needs more tilt than max_tilt_deg"
        if a.size and np.max(thrust_deficit(a)) > _TOL:
            return f"boundary acceleration nears free fall (thrust below {THRUST_FLOOR:.2f} m/s^2 per kg)"
        if a.size and np.any(_over_ceiling(a, lim)):
            need = lim.mass * float(np.linalg.norm(a + _GVEC, axis=1).max())
            return f"boundary acceleration needs more thrust than max_thrust ({need:.3f} > {lim.max_thrust:.3f} N)"
        return None

    def update(self, x: FloatArray) -> bool:
        """Activate rows for every bound point violated at ``x``; True if any new row was added. Bound points
        pinned by the boundary states are checked exactly by the caller: nothing to constrain there.
        A norm, thrust or tilt violation activates the (up to 6, 6, resp. 4) facets that the point violates
        most."""
        lim = self.limits
        pts = self.points(x)
        box_bad, v_bad, a_bad, tilt_bad, low = _violated(
            pts[0], pts[1], pts[2], lim.lower, lim.upper, lim.max_velocity * (1 + _TOL),
            lim.max_acceleration * (1 + _TOL), self._tan_tilt, self.movable[0], self.movable[1], self.movable[2])
        new = {"box": bool(np.any(box_bad & ~self.box))}
        self.box |= box_bad
        for k, vmax, kind, mask in ((1, lim.max_velocity, "velocity", v_bad),
                                    (2, lim.max_acceleration, "acceleration", a_bad)):
            bad = np.flatnonzero(mask)
            if bad.size:
                excess = pts[k][bad] @ self.normals.T - self.offsets * vmax * (1 - _MARGIN)  # (B, facets)
                new[kind] = _activate(self.facets[k], self.facet_points[k], bad, excess, 6)
        if lim.max_tilt_deg is not None:
            rows, h = tilt_pyramid(lim.max_tilt_deg)
            bad = np.flatnonzero(tilt_bad)
            if bad.size:
                new["tilt"] = _activate(self.tilt, self.tilt_points, bad, pts[2][bad] @ rows.T - h * (1 - _MARGIN), 4)
        new["floor"] = bool(np.any(low & ~self.floor))
        self.floor |= low
        if self._ceiling >= 0:
            bad = np.flatnonzero(_above_ceiling(pts[2], self._ceiling * (1 + _TOL), self.movable[2]))
        else:
            bad = np.zeros(0, dtype=np.intp)
        if bad.size:
            excess = (pts[2][bad] + _GVEC) @ self.thrust_normals.T - self.thrust_offsets * self._ceiling * (1 - _MARGIN)
            new["thrust"] = _activate(self.thrust, self.thrust_points, bad, excess, 6)
        for kind, changed in new.items():
            if changed:
                self._blocks[kind] = None
                self._rows = None
                self._unit = None
        return any(new.values())

    def satisfied(self, x: FloatArray) -> bool:
        lim = self.limits
        pts = self.points(x)
        tol_box = 1e-9
        return bool(
            np.all(pts[0] >= lim.lower - tol_box)
            and np.all(pts[0] <= lim.upper + tol_box)
            and np.linalg.norm(pts[1], axis=1).max() <= lim.max_velocity * (1 + _TOL)
            and np.linalg.norm(pts[2], axis=1).max() <= lim.max_acceleration * (1 + _TOL)
            and np.max(tilt_excess(pts[2], lim)) <= _TOL
            and np.max(thrust_deficit(pts[2])) <= _TOL
            and not np.any(_over_ceiling(pts[2], lim))
        )

    def rows(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Active constraint rows ``(G, lo, hi)`` with ``lo <= G x <= hi``: box rows (bound point, then
        axis), then velocity and acceleration facets (bound point, then facet), then tilt facets, then
        thrust-floor rows (``a_z >= THRUST_FLOOR - g``, bound point order), then thrust-ball facets
        (``n_f . (a + g e_z) <= h_f max_thrust / mass``, bound point, then facet). Built
        again only after :meth:`update` added a row."""
        if self._rows is None:
            self._rows = self._build_rows()
        return self._rows

    def unit_rows(self, n_aux: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`rows` as the QPs take them: ``n_aux`` zero columns appended, each row scaled to unit norm
        (:func:`unit_rows`). Built again only after :meth:`update` added a row."""
        if self._unit is None or self._unit[0] != n_aux:
            g, lo, hi = self.rows()
            if n_aux:
                g = np.hstack([g, np.zeros((g.shape[0], n_aux))])
            self._unit = (n_aux, unit_rows(g, lo, hi))
        return self._unit[1]

    def _build_rows(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        parts = []
        for kind in _KINDS:
            block = self._blocks[kind]
            if block is None:
                block = self._blocks[kind] = self._build_block(kind)
            parts.append(block)
        return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
                np.concatenate([p[2] for p in parts]))

    def _build_block(self, kind: str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The active rows of one kind of :data:`_KINDS`, in the order :meth:`rows` gives."""
        nf = self.nf
        lim = self.limits
        empty = (np.zeros((0, 3 * nf)), np.zeros(0), np.zeros(0))
        if kind == "box":
            box = np.flatnonzero(self.box)
            if not box.size:
                return empty
            eye = np.eye(3)
            return (np.einsum("ab,rf->rabf", eye, self.lin[0][box]).reshape(-1, 3 * nf),
                    (lim.lower[None, :] + _MARGIN - self.base[0][box]).reshape(-1),
                    (lim.upper[None, :] - _MARGIN - self.base[0][box]).reshape(-1))
        if kind == "floor":
            floor = np.flatnonzero(self.floor)
            if not floor.size:
                return empty
            return (np.concatenate([np.zeros((floor.size, 2 * nf)), self.lin[2][floor]], axis=1),
                    THRUST_FLOOR - GRAVITY + _MARGIN - self.base[2][floor, 2], np.full(floor.size, np.inf))
        shift = None  # the ball's centre, where it is not the origin (the thrust ball: -g e_z)
        if kind == "tilt":
            if lim.max_tilt_deg is None:
                return empty
            k, on, points = 2, self.tilt, self.tilt_points
            normals, h0 = tilt_pyramid(lim.max_tilt_deg)
            h = np.full(normals.shape[0], h0 * (1 - _MARGIN))
        elif kind == "thrust":
            if self._ceiling < 0:
                return empty
            k, on, points, normals = 2, self.thrust, self.thrust_points, self.thrust_normals
            h = self.thrust_offsets * self._ceiling * (1 - _MARGIN)
            shift = _GVEC
        else:
            k = 1 if kind == "velocity" else 2
            on, points, normals = self.facets[k], self.facet_points[k], self.normals
            h = self.offsets * (lim.max_velocity if k == 1 else lim.max_acceleration) * (1 - _MARGIN)
        have = np.flatnonzero(points)
        if not have.size:
            return empty
        r_sub, f_idx = np.nonzero(on[have])  # bound point, then facet
        r_idx = have[r_sub]
        base = self.base[k][r_idx] if shift is None else self.base[k][r_idx] + shift
        return (np.einsum("ca,cf->caf", normals[f_idx], self.lin[k][r_idx]).reshape(-1, 3 * nf),
                np.full(r_idx.size, -np.inf),
                h[f_idx] - np.einsum("ca,ca->c", normals[f_idx], base))


def unit_rows(g: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rows ``lo <= g x <= hi`` scaled to unit norm: better conditioned, the same feasible set (row by
    row, so rows scaled apart and stacked are the rows of the stack scaled)."""
    nrm = np.maximum(np.linalg.norm(g, axis=1), 1e-300)
    return g / nrm[:, None], lo / nrm, hi / nrm


_KINDS = ("box", "velocity", "acceleration", "tilt", "floor", "thrust")
"""The kinds of limit rows, in the order of :meth:`LinearBounds.rows`."""


@njit(cache=True)
def _violated(
    pos: FloatArray, vel: FloatArray, acc: FloatArray, lower: FloatArray, upper: FloatArray, vmax: float,
    amax: float, tilt: float, mov_p: NDArray[np.bool_], mov_v: NDArray[np.bool_], mov_a: NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """The movable bound points that :meth:`LinearBounds.update` constrains: outside the box (position),
    above ``vmax`` / ``amax`` in norm (already widened by the tolerance), beyond the tilt (``tilt`` =
    tan(max tilt), negative without a limit: no point) and below the thrust floor (acceleration), as
    masks; the same tests, in the same floating-point order, as :func:`tilt_excess` etc. (The thrust
    ceiling: :func:`_above_ceiling`.)"""
    box = np.zeros(pos.shape[0], dtype=np.bool_)
    for r in range(pos.shape[0]):
        if mov_p[r]:
            for a in range(3):
                if pos[r, a] < lower[a] - 1e-9 or pos[r, a] > upper[a] + 1e-9:
                    box[r] = True
    v_bad = np.zeros(vel.shape[0], dtype=np.bool_)
    for r in range(vel.shape[0]):
        v_bad[r] = mov_v[r] and np.sqrt(vel[r, 0] * vel[r, 0] + vel[r, 1] * vel[r, 1] + vel[r, 2] * vel[r, 2]) > vmax
    n_a = acc.shape[0]
    a_bad = np.zeros(n_a, dtype=np.bool_)
    tilt_bad = np.zeros(n_a, dtype=np.bool_)
    low = np.zeros(n_a, dtype=np.bool_)
    for r in range(n_a):
        if not mov_a[r]:
            continue
        a_bad[r] = np.sqrt(acc[r, 0] * acc[r, 0] + acc[r, 1] * acc[r, 1] + acc[r, 2] * acc[r, 2]) > amax
        if tilt >= 0.0:
            tilt_bad[r] = np.hypot(acc[r, 0], acc[r, 1]) - tilt * (GRAVITY + acc[r, 2]) > _TOL
        low[r] = THRUST_FLOOR - GRAVITY - acc[r, 2] > _TOL
    return box, v_bad, a_bad, tilt_bad, low


@njit(cache=True)
def _above_ceiling(acc: FloatArray, ceiling: float, mov_a: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The movable acceleration bound points (R, 3) whose thrust per kg ``||a + g e_z||`` exceeds
    ``ceiling`` (m/s^2, already widened by the tolerance), as a mask: the points :meth:`LinearBounds.update`
    gives thrust-ball facets."""
    high = np.zeros(acc.shape[0], dtype=np.bool_)
    for r in range(acc.shape[0]):
        if mov_a[r]:
            wz = acc[r, 2] + GRAVITY
            high[r] = np.sqrt(acc[r, 0] * acc[r, 0] + acc[r, 1] * acc[r, 1] + wz * wz) > ceiling
    return high


def _activate(
    on: NDArray[np.bool_], points: NDArray[np.bool_], bad: NDArray[np.intp], excess: FloatArray, most: int
) -> bool:
    """Mark in ``on`` (points, facets) the ``most`` facets of largest positive ``excess`` (B, facets) of each
    violated point ``bad`` (B,), and those points in ``points``; True if a facet was new."""
    worst = np.argpartition(-excess, most - 1, axis=1)[:, :most]
    pick = excess[np.arange(bad.size)[:, None], worst] > 0
    r, f = np.broadcast_to(bad[:, None], worst.shape)[pick], worst[pick]
    new = bool(not np.all(on[r, f]))
    on[r, f] = True
    points[r] = True
    return new
