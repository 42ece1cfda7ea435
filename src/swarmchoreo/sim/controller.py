"""The Crazyflie firmware Mellinger controller from ``drone_controllers``, batched over drones.

Two cascaded loops, as on the Crazyflie: the position loop (``state2attitude``, 100 Hz) turns a
position/velocity/acceleration setpoint into a desired attitude and collective thrust; the attitude
loop (``attitude2force_torque`` followed by ``force_torque2rotor_vel``, 500 Hz) turns that into four
commanded rotor speeds (RPM). Gains and the thrust/PWM limits come from ``drone_controllers``'
parameter files. The controller's mass is the one its user configures: by default the plant's
nominal mass (the packages' files ship a firmware default that is off by 9%, which leaves a
~2 cm hover sag that the clamped integrator cannot remove); ``mass=None`` keeps the file's value.
Yaw setpoint and desired body rates are zero.

Conventions as in :mod:`swarmchoreo.sim.plant`: SI units, rotor speeds in RPM, xyzw quaternions
body -> world, body rates in rad/s, arrays (N, ...) with the drone index first.

:class:`PackageMellinger` calls the package functions (source of truth). :class:`FastMellinger`
performs the same arithmetic with plain NumPy and per-drone reductions, plus the firmware's thrust
capping (``powerDistributionCap`` in ``power_distribution_quadrotor.c``: a saturating motor lowers
every motor by its excess, so attitude control survives saturation; the package clips each motor on
its own, and a drone asked for more thrust than it has then loses attitude and flips). Without
saturation it differs from the package only in three places, all equal up to rounding (checked to
1e-12 by the tests):

* the desired attitude is passed to the attitude loop as a rotation matrix instead of the package's
  round trip matrix -> roll/pitch/yaw -> matrix;
* the package's PWM -> (force, torque) -> motor force round trip (an identity for this mixing matrix)
  is replaced by the motor forces themselves, clipped to the same limits;
* norms and the "all PWMs zero" test are taken per drone. (The package normalizes the desired thrust
  axis with ``vector_norm`` over the whole batch and tests ``all(pwms == 0)`` over the whole batch; the
  first only rescales the columns of an orthogonal matrix, which scipy's ``Rotation.from_matrix``
  removes, the second can couple drones only when every PWM of every drone is exactly zero.)
"""

from __future__ import annotations

import functools

import numpy as np

from swarmchoreo.core.types import FloatArray
from swarmchoreo.sim import _deps

try:  # the ufunc behind np.clip, without its Python wrapper (several times faster on small arrays)
    from numpy._core.umath import clip as _clip  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - other NumPy layouts
    _clip = np.clip


_ONES3 = np.ones(3)
_vee = np.zeros((3, 3, 3))  # (row, column, component): vee(D - D^T) = D.reshape(9) @ _VEE
_vee[2, 1, 0], _vee[1, 2, 0] = 1.0, -1.0
_vee[0, 2, 1], _vee[2, 0, 1] = 1.0, -1.0
_vee[1, 0, 2], _vee[0, 1, 2] = 1.0, -1.0
_VEE = _vee.reshape(9, 3)

POSITION_RATE_HZ = 100
"""Rate of the position loop (and of setpoint streaming), Hz."""
ATTITUDE_RATE_HZ = 500
"""Rate of the attitude loop, Hz."""


class FastMellinger:
    """NumPy re-implementation of ``drone_controllers``' Mellinger position and attitude loops, with the
    firmware's thrust capping (``thrust_capping=False``: the package's per-motor clipping alone)."""

    def __init__(self, drone: str, mass: float | None = None, *, thrust_capping: bool = True) -> None:
        sp = _deps.mellinger_params.StateParams.load(drone)
        ap = _deps.mellinger_params.AttitudeParams.load(drone)
        fp = _deps.mellinger_params.ForceTorqueParams.load(drone)
        self.drone = drone
        self.thrust_capping = bool(thrust_capping)
        # position loop
        self.mass = float(sp.mass) if mass is None else float(mass)
        self.kp = np.asarray(sp.kp, dtype=float)
        self.kd = np.asarray(sp.kd, dtype=float)
        self.ki = np.asarray(sp.ki, dtype=float)
        self.pos_int_max = np.asarray(sp.int_err_max, dtype=float)
        self.gravity_vec = np.asarray(sp.gravity_vec, dtype=float)
        self.mass_thrust = float(sp.mass_thrust)
        self.sp_thrust_max = float(sp.thrust_max)
        self.sp_pwm_max = float(sp.pwm_max)
        self.pos_dt = 1 / POSITION_RATE_HZ
        # attitude loop
        self.kR = np.asarray(ap.kR, dtype=float)
        self.kw = np.asarray(ap.kw, dtype=float)
        self.ki_m = np.asarray(ap.ki_m, dtype=float)
        self.kd_omega = np.asarray(ap.kd_omega, dtype=float)
        self.att_int_max = np.asarray(ap.int_err_max, dtype=float)
        self.torque_pwm_max = np.asarray(ap.torque_pwm_max, dtype=float)
        self.att_thrust_max = float(ap.thrust_max)
        self.pwm_min = float(ap.pwm_min)
        self.pwm_max = float(ap.pwm_max)
        self.torque_mix = np.ascontiguousarray(np.asarray(ap.mixing_matrix, dtype=float)
                                                * np.array([0.5, 0.5, 1.0])[:, None])  # (3, 4)
        self.att_dt = 1 / ATTITUDE_RATE_HZ
        self.rows_sum_to_zero = bool(np.all(np.asarray(ap.mixing_matrix, dtype=float).sum(axis=1) == 0))
        self.d_mask = np.array([1.0, 1.0, 0.0])
        # motor forces -> rotor speeds
        self.thrust_min = float(fp.thrust_min)
        self.thrust_max = float(fp.thrust_max)
        a, b, c = (float(v) for v in np.asarray(fp.rpm2thrust, dtype=float))
        self.curve_a, self.minus_b, self.b2, self.c4, self.c2 = a, -b, b * b, 4 * c, 2 * c
        # derived constants (equal to the package's step-by-step arithmetic up to rounding)
        self.minus_kR = -self.kR
        self.minus_pos_int_max = -self.pos_int_max
        self.minus_att_int_max = -self.att_int_max
        self.minus_torque_pwm_max = -self.torque_pwm_max
        self.d_gain = self.kd_omega * self.d_mask / self.att_dt
        self.thrust_to_pwm = self.pwm_max / (4 * self.att_thrust_max)
        self.pwm_to_force = self.att_thrust_max / self.pwm_max

    def position(
        self,
        pos: FloatArray,
        rot: FloatArray,
        vel: FloatArray,
        sp_pos: FloatArray,
        sp_vel: FloatArray,
        sp_acc: FloatArray,
        int_err: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position loop: ``(rot_des (N, 3, 3), thrust (N,) N, int_err (N, 3))``.

        ``rot`` (N, 3, 3) is the current attitude; setpoints (N, 3) in m, m/s, m/s²; ``int_err`` (N, 3)
        the position integral error carried between calls.
        """
        pos_err = sp_pos - pos
        vel_err = sp_vel - vel
        int_err = _clip(int_err + pos_err * self.pos_dt, self.minus_pos_int_max, self.pos_int_max)
        target = self.mass * (sp_acc - self.gravity_vec) + self.kp * pos_err + self.kd * vel_err + self.ki * int_err
        z_axis = rot[:, :, 2]
        current = (target * z_axis) @ _ONES3
        z_des = target / np.sqrt(np.square(target) @ _ONES3)[:, None]
        # y_des = z_des x [cos(yaw), sin(yaw), 0] with yaw = 0, normalized; x_des = y_des x z_des
        zx, zy, zz = z_des[:, 0], z_des[:, 1], z_des[:, 2]
        norm_y = np.sqrt(zz * zz + zy * zy)
        yy, yz = zz / norm_y, -zy / norm_y
        # built transposed (rows x, y, z) so that the attitude loop's R_des^T R reads contiguous memory
        rot_des_t = np.empty((pos.shape[0], 3, 3))
        rot_des_t[:, 0, 0] = yy * zz - yz * zy
        rot_des_t[:, 0, 1] = yz * zx
        rot_des_t[:, 0, 2] = -(yy * zx)
        rot_des_t[:, 1, 0] = 0.0
        rot_des_t[:, 1, 1] = yy
        rot_des_t[:, 1, 2] = yz
        rot_des_t[:, 2, :] = z_des
        rot_des = np.swapaxes(rot_des_t, -1, -2)
        thrust = self.mass_thrust * current / self.sp_pwm_max * (self.sp_thrust_max * 4)
        return rot_des, thrust, int_err

    def attitude(
        self,
        rot: FloatArray,
        ang_vel: FloatArray,
        prev_ang_vel: FloatArray,
        rot_des: FloatArray,
        thrust: FloatArray,
        int_err: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Attitude loop and motor mixing: ``(rotor_cmd (N, 4) RPM, int_err (N, 3))``.

        ``rot``/``rot_des`` (N, 3, 3) current and desired attitude, ``ang_vel``/``prev_ang_vel`` (N, 3)
        body rates now and at the previous attitude step, ``thrust`` (N,) desired collective thrust N.
        """
        delta = np.swapaxes(rot_des, -1, -2) @ rot
        e_r = delta.reshape(-1, 9) @ _VEE  # vee(delta - delta^T)
        d_err = (prev_ang_vel - ang_vel) * self.d_gain  # kd_omega * d/dt(-omega), no yaw term
        int_err = _clip(int_err - e_r * self.att_dt, self.minus_att_int_max, self.att_int_max)
        torque_pwm = self.minus_kR * e_r - self.kw * ang_vel + self.ki_m * int_err + d_err
        torque_pwm = _clip(torque_pwm, self.minus_torque_pwm_max, self.torque_pwm_max)
        on = (thrust > 0)[:, None]
        pwms = (thrust * self.thrust_to_pwm)[:, None] + (torque_pwm * on) @ self.torque_mix
        # The package zeroes all motors when every PWM is exactly 0; for this mixing matrix (rows
        # summing to 0, full rank) that happens exactly when the thrust command is 0.
        running = (thrust != 0) if self.rows_sum_to_zero else ~np.all(pwms == 0, axis=-1)
        # The firmware's thrust capping (power_distribution_quadrotor.c, powerDistributionCap): when a
        # motor would exceed its maximum, every motor gives up that excess, so the torques (attitude
        # control) are kept and only the collective thrust is cut. Without saturation this is a no-op.
        if self.thrust_capping:
            pwms = pwms - np.maximum(pwms.max(axis=-1, keepdims=True) - self.pwm_max, 0.0)
        pwms = _clip(pwms, self.pwm_min, self.pwm_max)
        forces = _clip(pwms * self.pwm_to_force, self.thrust_min, self.thrust_max)
        forces = forces * running[:, None]
        rotor_cmd = (self.minus_b + np.sqrt(self.b2 - self.c4 * (self.curve_a - forces))) / self.c2
        return rotor_cmd, int_err


class PackageMellinger:
    """The package's own functions (``state2attitude``, ``attitude2force_torque``,
    ``force_torque2rotor_vel``), parametrized for ``drone``. Slow; the reference for the fast path."""

    def __init__(self, drone: str, mass: float | None = None) -> None:
        param = _deps.drone_controllers.parametrize
        self.state2attitude = param(_deps.state2attitude, drone)
        if mass is not None:
            self.state2attitude = functools.partial(self.state2attitude, mass=float(mass))
        self.attitude2force_torque = param(_deps.attitude2force_torque, drone)
        self.force_torque2rotor_vel = param(_deps.force_torque2rotor_vel, drone)

    def position(
        self,
        pos: FloatArray,
        quat: FloatArray,
        vel: FloatArray,
        ang_vel: FloatArray,
        sp_pos: FloatArray,
        sp_vel: FloatArray,
        sp_acc: FloatArray,
        int_err: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(rpyt (N, 4) [rad, rad, rad, N], thrust (N,) N, int_err (N, 3))``."""
        n = pos.shape[0]
        cmd = np.zeros((n, 13))
        cmd[:, 0:3] = sp_pos
        cmd[:, 3:6] = sp_vel
        cmd[:, 6:9] = sp_acc
        rpyt, int_err = self.state2attitude(
            pos, quat, vel, ang_vel, cmd, ctrl_errors=(int_err,), ctrl_freq=POSITION_RATE_HZ
        )
        rpyt = np.asarray(rpyt)
        return rpyt, rpyt[:, 3].copy(), np.asarray(int_err)

    def attitude(
        self,
        pos: FloatArray,
        quat: FloatArray,
        vel: FloatArray,
        ang_vel: FloatArray,
        prev_ang_vel: FloatArray,
        rpyt: FloatArray,
        int_err: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """``(rotor_cmd (N, 4) RPM, int_err (N, 3))``."""
        force, torque, int_err = self.attitude2force_torque(
            pos, quat, vel, ang_vel, rpyt, prev_ang_vel=prev_ang_vel, ctrl_errors=(int_err,),
            ctrl_freq=ATTITUDE_RATE_HZ,
        )
        rotor_cmd = self.force_torque2rotor_vel(force, torque)
        return np.asarray(rotor_cmd), np.asarray(int_err)
