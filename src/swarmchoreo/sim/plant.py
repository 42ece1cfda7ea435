"""The Crazyflie plant: ``drone_models``' first-principles dynamics, per drone, batched.

Conventions: SI units except rotor speeds, which are in RPM (the ``drone_models`` convention).
Quaternions are ``xyzw`` (scalar last, as scipy's ``Rotation``) and rotate body-frame vectors into the
world frame (z up, gravity ``-9.81 m/s^2`` along z). Angular velocity ``ang_vel`` is the body rate in
rad/s. Batched arrays have the drone index first: positions (N, 3), quaternions (N, 4), rotor speeds
(N, 4).

Two implementations of the same right-hand side are provided:

* :func:`package_derivatives` calls ``drone_models.first_principles.dynamics`` (the source of truth)
  with per-drone parameters broadcast along the drone axis;
* :class:`FastPlant` re-implements the same model term by term with plain NumPy on pre-converted
  constants, without the per-call array-API dispatch and scipy ``Rotation`` objects that dominate the
  package function's cost at swarm sizes (tens of drones); the arithmetic is regrouped into a few
  small matrix products (equal up to rounding). The test suite checks both agree to 1e-12 on random
  states, for every drone model.

The package's ``quat_dot`` is not used: it applies the scalar-first quaternion matrix to an ``xyzw``
quaternion. Attitude is integrated with the body-rate exponential map instead (see
:func:`quat_exp_step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sim import _deps

RPM_TO_RAD_S = 2.0 * np.pi / 60.0
"""Conversion factor from RPM to rad/s (the package's constant)."""


# --------------------------------------------------------------------------------------------------
# Quaternion helpers (xyzw, body -> world)
# --------------------------------------------------------------------------------------------------
def _quat_matrix_coefficients() -> FloatArray:
    """(16, 9) matrix ``C`` with ``R.reshape(9) = (q q^T).reshape(16) @ C`` for a unit quaternion q."""
    c = np.zeros((4, 4, 3, 3))
    x, y, z, w = range(4)

    def put(i: int, j: int, a: int, b: int, value: float) -> None:
        c[a, b, i, j] += value

    # R00 = 1 - 2(y^2 + z^2)      written homogeneously as w^2 + x^2 - y^2 - z^2
    for a, s in ((w, 1), (x, 1), (y, -1), (z, -1)):
        put(0, 0, a, a, s)
    for a, s in ((w, 1), (x, -1), (y, 1), (z, -1)):
        put(1, 1, a, a, s)
    for a, s in ((w, 1), (x, -1), (y, -1), (z, 1)):
        put(2, 2, a, a, s)
    put(0, 1, x, y, 2.0)
    put(0, 1, z, w, -2.0)
    put(1, 0, x, y, 2.0)
    put(1, 0, z, w, 2.0)
    put(0, 2, x, z, 2.0)
    put(0, 2, y, w, 2.0)
    put(2, 0, x, z, 2.0)
    put(2, 0, y, w, -2.0)
    put(1, 2, y, z, 2.0)
    put(1, 2, x, w, -2.0)
    put(2, 1, y, z, 2.0)
    put(2, 1, x, w, 2.0)
    return c.reshape(16, 9)


_QUAT_TO_MATRIX = _quat_matrix_coefficients()


def quat_to_matrix(quat: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3), body -> world, of unit ``xyzw`` quaternions (..., 4)."""
    q = np.asarray(quat, dtype=float)
    outer = (q[..., :, None] * q[..., None, :]).reshape(*q.shape[:-1], 16)
    return (outer @ _QUAT_TO_MATRIX).reshape(*q.shape[:-1], 3, 3)


def _left_product_basis() -> FloatArray:
    """(4, 16) matrix ``B`` with ``(p @ B).reshape(4, 4) @ q = p ⊗ q`` (xyzw Hamilton product)."""
    b = np.zeros((4, 4, 4))  # [component of p, row, column]
    x, y, z, w = range(4)
    # p ⊗ q = [pw qv + qw pv + pv x qv, pw qw - pv . qv]
    rows = {
        x: {w: (x, 1), x: (w, 1), y: (z, 1), z: (y, -1)},  # out_x = pw qx + px qw + py qz - pz qy
        y: {w: (y, 1), y: (w, 1), z: (x, 1), x: (z, -1)},  # out_y = pw qy + py qw + pz qx - px qz
        z: {w: (z, 1), z: (w, 1), x: (y, 1), y: (x, -1)},  # out_z = pw qz + pz qw + px qy - py qx
        w: {w: (w, 1), x: (x, -1), y: (y, -1), z: (z, -1)},  # out_w = pw qw - px qx - py qy - pz qz
    }
    for row, terms in rows.items():
        for p_comp, (q_comp, sign) in terms.items():
            b[p_comp, row, q_comp] = sign
    return b.reshape(4, 16)


_LEFT_PRODUCT = _left_product_basis()
_ONES3 = np.ones(3)
_ONES4 = np.ones(4)


def quat_multiply(p: FloatArray, q: FloatArray) -> FloatArray:
    """Hamilton product ``p ⊗ q`` of ``xyzw`` quaternions (N, 4)."""
    left = (p @ _LEFT_PRODUCT).reshape(p.shape[0], 4, 4)
    return np.asarray((left @ q[:, :, None])[:, :, 0])


def quat_exp_step(quat: FloatArray, ang_vel: FloatArray, dt: float) -> FloatArray:
    """Advance unit quaternions by constant body rates: ``q ⊗ exp([ω dt / 2, 0])``, renormalized.

    ``quat`` (N, 4) xyzw, ``ang_vel`` (N, 3) body rates in rad/s, ``dt`` in s. Exact for a constant
    body rate over the step; the result is renormalized to unit length.
    """
    half = ang_vel * (0.5 * dt)
    angle = np.sqrt(np.square(half) @ _ONES3)  # (N,)
    sinc = np.ones_like(angle)  # sin(a)/a, = 1 to 1e-17 for a <= 1e-8
    np.divide(np.sin(angle), angle, out=sinc, where=angle > 1e-8)
    delta = np.empty((quat.shape[0], 4))
    delta[:, :3] = half * sinc[:, None]
    delta[:, 3] = np.cos(angle)
    out = quat_multiply(quat, delta)
    return np.asarray(out / np.sqrt(np.square(out) @ _ONES4)[:, None])


# --------------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlantParams:
    """Per-drone first-principles parameters (from ``drone_models``' registry, optionally varied).

    Shapes: ``mass`` (N,) kg; ``rpm2thrust`` (N, 3) thrust curve ``f = a + b Ω + c Ω²`` (N per
    motor, Ω in RPM); ``drag_matrix`` (N, 3, 3) body-frame linear drag (N s/m, negative diagonal).
    Shared: ``J``/``J_inv`` (3, 3) kg m² and its inverse, ``L`` arm length (m), ``prop_inertia``
    (kg m²), ``gravity_vec`` (3,) m/s², ``rpm2torque`` (3,) yaw torque curve, ``mixing_matrix`` (3, 4),
    ``rotor_dyn_coef`` (4,) spin-up/down coefficients. ``rotor_min``/``rotor_max`` are the rotor speed
    limits (RPM) at the model's per-motor thrust limits ``thrust_min``/``thrust_max`` (N) on the
    nominal thrust curve. ``scale`` (N, 3) are the factors applied to mass, thrust curve and drag.
    """

    drone: str
    mass: FloatArray
    rpm2thrust: FloatArray
    drag_matrix: FloatArray
    J: FloatArray
    J_inv: FloatArray
    L: float
    prop_inertia: float
    gravity_vec: FloatArray
    rpm2torque: FloatArray
    mixing_matrix: FloatArray
    rotor_dyn_coef: FloatArray
    thrust_min: float
    thrust_max: float
    rotor_min: float
    rotor_max: float
    scale: FloatArray
    nominal_mass: float = 0.0

    @property
    def n_drones(self) -> int:
        return int(self.mass.shape[0])

    def hover_rotor_speed(self) -> FloatArray:
        """Rotor speed (N, 4) RPM at which each drone's four rotors carry its weight."""
        g = float(-self.gravity_vec[2])
        force = self.mass * g / 4.0
        a, b, c = self.rpm2thrust[:, 0], self.rpm2thrust[:, 1], self.rpm2thrust[:, 2]
        omega = (-b + np.sqrt(b * b - 4.0 * c * (a - force))) / (2.0 * c)
        return np.repeat(omega[:, None], 4, axis=1)

    def select(self, index: int) -> PlantParams:
        """The parameters of drone ``index`` alone (N = 1)."""
        sl = slice(index, index + 1)
        return PlantParams(
            drone=self.drone, mass=self.mass[sl], rpm2thrust=self.rpm2thrust[sl], drag_matrix=self.drag_matrix[sl],
            J=self.J, J_inv=self.J_inv, L=self.L, prop_inertia=self.prop_inertia, gravity_vec=self.gravity_vec,
            rpm2torque=self.rpm2torque, mixing_matrix=self.mixing_matrix, rotor_dyn_coef=self.rotor_dyn_coef,
            thrust_min=self.thrust_min, thrust_max=self.thrust_max, rotor_min=self.rotor_min,
            rotor_max=self.rotor_max, scale=self.scale[sl],
        )


def _rotor_speed_at(force: float, curve: FloatArray) -> float:
    a, b, c = (float(v) for v in curve)
    return (-b + float(np.sqrt(b * b - 4.0 * c * (a - force)))) / (2.0 * c)


def parameter_scales(n_drones: int, variation: float, rng: np.random.Generator) -> FloatArray:
    """Per-drone factors (N, 3) on mass, thrust curve and drag: ``1 + U(-variation, variation)`` drawn
    from ``rng`` (row n belongs to drone n), or all 1 (nothing drawn) for ``variation == 0``."""
    if variation > 0:
        return np.asarray(1.0 + rng.uniform(-variation, variation, size=(n_drones, 3)))
    return np.ones((n_drones, 3))


def plant_params(
    drone: str, *, n_drones: int, variation: float, rng: np.random.Generator, scale: FloatArray | None = None
) -> PlantParams:
    """Load ``drone``'s first-principles parameters for ``n_drones`` drones.

    With ``variation > 0`` each drone gets one draw of three factors ``1 + u``, ``u ~ U(-variation,
    variation)``, drawn as an (N, 3) array from ``rng`` (row n belongs to drone n, so drone n's factors
    do not depend on the swarm size): column 0 scales the mass, column 1 the whole thrust curve
    ``rpm2thrust``, column 2 the linear drag matrix. Inertia, arm length, yaw-torque curve and rotor
    time constants stay nominal. With ``variation == 0`` nothing is drawn and all factors are 1.
    ``scale`` (N, 3) gives the factors instead of drawing them.
    """
    raw = _deps.load_params("first_principles", drone)
    p = {k: np.asarray(v, dtype=float) for k, v in raw.items()}
    if scale is None:
        scale = parameter_scales(n_drones, variation, rng)
    else:
        scale = np.asarray(scale, dtype=float)
        if scale.shape != (n_drones, 3) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise SimulationError(f"parameter scales must be positive, one row (mass, thrust, drag) per drone: "
                                  f"(N, 3) = ({n_drones}, 3), got {scale.shape}")
    thrust_min, thrust_max = float(p["thrust_min"]), float(p["thrust_max"])
    return PlantParams(
        drone=drone,
        mass=float(p["mass"]) * scale[:, 0],
        rpm2thrust=p["rpm2thrust"][None, :] * scale[:, 1:2],
        drag_matrix=p["drag_matrix"][None, :, :] * scale[:, 2, None, None],
        J=p["J"],
        J_inv=p["J_inv"],
        L=float(p["L"]),
        prop_inertia=float(p["prop_inertia"]),
        gravity_vec=p["gravity_vec"],
        rpm2torque=p["rpm2torque"],
        mixing_matrix=p["mixing_matrix"],
        rotor_dyn_coef=p["rotor_dyn_coef"],
        thrust_min=thrust_min,
        thrust_max=thrust_max,
        rotor_min=_rotor_speed_at(thrust_min, p["rpm2thrust"]),
        rotor_max=_rotor_speed_at(thrust_max, p["rpm2thrust"]),
        scale=scale,
        nominal_mass=float(p["mass"]),
    )


# --------------------------------------------------------------------------------------------------
# Right-hand side: the package function (source of truth) ...
# --------------------------------------------------------------------------------------------------
def package_derivatives(
    params: PlantParams,
    pos: FloatArray,
    quat: FloatArray,
    vel: FloatArray,
    ang_vel: FloatArray,
    rotor_vel: FloatArray,
    rotor_cmd: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(vel_dot, ang_vel_dot, rotor_vel_dot)`` from ``drone_models.first_principles.dynamics``.

    Shapes (N, 3), (N, 3), (N, 4); inputs as in the module docstring, ``rotor_cmd`` (N, 4) RPM. The
    per-drone parameters are broadcast along the drone axis (mass (N, 1), thrust curve (3, N, 1),
    drag (N, 3, 3)).
    """
    _, _, vel_dot, ang_vel_dot, rotor_dot = _deps.first_principles_dynamics(
        pos, quat, vel, ang_vel, rotor_cmd, rotor_vel,
        mass=params.mass[:, None],
        L=params.L,
        prop_inertia=params.prop_inertia,
        gravity_vec=params.gravity_vec,
        J=params.J,
        J_inv=params.J_inv,
        rpm2thrust=params.rpm2thrust.T[:, :, None],
        rpm2torque=params.rpm2torque,
        mixing_matrix=params.mixing_matrix,
        drag_matrix=params.drag_matrix,
        rotor_dyn_coef=params.rotor_dyn_coef,
    )
    return np.asarray(vel_dot), np.asarray(ang_vel_dot), np.asarray(rotor_dot)


# --------------------------------------------------------------------------------------------------
# ... and the same arithmetic without dispatch overhead
# --------------------------------------------------------------------------------------------------
class FastPlant:
    """NumPy re-implementation of ``drone_models.first_principles.dynamics`` (with rotor dynamics).

    Same model, term by term (including its propeller gyroscopic term, whose second component uses
    ``-ω_x`` exactly as the package does, although ``-ω × h`` would give ``+ω_x``); constants are
    converted once, exact zero coefficients are dropped, and the per-motor thrust and yaw-torque curves
    are evaluated side by side as one (N, 8) array. Inputs: ``rot`` (N, 3, 3)
    body -> world rotation matrices (see :func:`quat_to_matrix`), ``vel`` (N, 3) m/s, ``ang_vel``
    (N, 3) rad/s body rates, ``rotor_vel`` and ``rotor_cmd`` (N, 4) RPM.
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        p = params
        self.mass = p.mass[:, None]  # (N, 1)
        self.gravity_force = p.gravity_vec[None, :] * self.mass  # (N, 3)
        n = p.n_drones
        ones = np.ones((n, 4))
        # [f | tau] = a + w (b + c w) per motor, thrust curve per drone, yaw-torque curve shared
        self.curve_lin = np.hstack((p.rpm2thrust[:, 1:2] * ones, p.rpm2torque[1] * ones))  # (N, 8)
        self.curve_quad = np.hstack((p.rpm2thrust[:, 2:3] * ones, p.rpm2torque[2] * ones))
        const = np.hstack((p.rpm2thrust[:, 0:1] * ones, p.rpm2torque[0] * ones))
        self.curve_const = None if np.all(const == 0) else const
        self.thrust_sum = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        self.c = tuple(float(v) for v in p.rotor_dyn_coef)
        self.simple_rotor = self.c[1] == 0 and self.c[2] == 0
        self.drag = p.drag_matrix  # (N, 3, 3)
        self.J_T = np.ascontiguousarray(p.J.T)
        self.J_inv_T = np.ascontiguousarray(p.J_inv.T)
        mix = p.mixing_matrix
        # torque_thrust = (M f) * [L, L, 0];  torque_drag = (M tau) * [0, 0, 1]
        thrust_torque_map = (mix * np.array([p.L, p.L, 0.0])[:, None]).T  # (4, 3)
        drag_torque_map = (mix * np.array([0.0, 0.0, 1.0])[:, None]).T  # (4, 3)
        self.torque_map = np.ascontiguousarray(np.vstack((thrust_torque_map, drag_torque_map)))  # (8, 3)
        self.mz_rad = mix[-1, :] * RPM_TO_RAD_S  # (4,)
        self.prop_inertia = p.prop_inertia
        self.swap_neg = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # w -> [-w_y, -w_x, 0]
        self.spin_dot_map = np.outer(self.mz_rad, [0.0, 0.0, p.prop_inertia])  # (4, 3)
        off_diag = self.drag - self.drag * np.eye(3)
        self.drag_diag = (
            None if np.any(off_diag != 0) else np.ascontiguousarray(np.diagonal(self.drag, axis1=1, axis2=2))
        )

    def derivatives(
        self, rot: FloatArray, vel: FloatArray, ang_vel: FloatArray, rotor_vel: FloatArray, rotor_cmd: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(vel_dot, ang_vel_dot, rotor_vel_dot)``, shapes (N, 3), (N, 3), (N, 4)."""
        c0, c1, c2, c3 = self.c
        w = rotor_vel
        d1 = rotor_cmd - w
        d2 = d1 * (rotor_cmd + w)  # cmd^2 - w^2
        up = rotor_cmd > w
        if self.simple_rotor:  # c1 == c2 == 0 (exact zeros dropped)
            rotor_dot = np.where(up, c0 * d1, c3 * d2)
        else:
            rotor_dot = np.where(up, c0 * d1 + c1 * d2, c2 * d1 + c3 * d2)

        # per-motor thrust f (N) and yaw torque tau (N m) side by side: (N, 8) = [f | tau]
        ww = np.concatenate((w, w), axis=1)
        ft = ww * (self.curve_lin + self.curve_quad * ww)
        if self.curve_const is not None:
            ft += self.curve_const
        thrust = ft @ self.thrust_sum  # (N,)
        v_body = (vel[:, None, :] @ rot)[:, 0, :]  # R^T v
        if self.drag_diag is not None:
            drag_body = (self.drag_diag * v_body)[:, :, None]
        else:
            drag_body = self.drag @ v_body[:, :, None]
        force = rot[:, :, 2] * thrust[:, None] + self.gravity_force + (rot @ drag_body)[:, :, 0]
        vel_dot = force / self.mass

        torque = ft @ self.torque_map  # (M f) * [L, L, 0] + (M tau) * [0, 0, 1]
        # propeller gyroscopic term, as in the package: Jp [-w_y s, -w_x s, s_dot], s = m_z . rotor (rad/s)
        spin = w @ self.mz_rad  # (N,)
        torque += (ang_vel @ self.swap_neg) * (self.prop_inertia * spin)[:, None] + rotor_dot @ self.spin_dot_map
        # - w x (J w)
        jw = ang_vel @ self.J_T
        torque -= (ang_vel[:, :, None] * jw[:, None, :]).reshape(-1, 9) @ _CROSS
        ang_vel_dot = torque @ self.J_inv_T
        return vel_dot, ang_vel_dot, rotor_dot


def _cross_matrix() -> FloatArray:
    """(9, 3) matrix with ``(a ⊗ b).reshape(9) @ C = a x b``."""
    c = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        c[i, j, k] = 1.0  # (a x b)_k += a_i b_j
        c[j, i, k] = -1.0
    return c.reshape(9, 3)


_CROSS = _cross_matrix()
