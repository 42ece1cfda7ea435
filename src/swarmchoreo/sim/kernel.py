"""The closed loop compiled: the fast backend's semi-implicit Euler flight, one drone at a time.

The same arithmetic as :class:`~swarmchoreo.sim.plant.FastPlant`, :class:`~swarmchoreo.sim.controller.FastMellinger`,
:func:`~swarmchoreo.sim.plant.quat_to_matrix`, :func:`~swarmchoreo.sim.plant.quat_exp_step` and
:class:`~swarmchoreo.sim.simulate.SetpointDelay`, term by term, compiled with Numba: the drones of a
batch never interact, so each is flown through the whole show in scalar code (no (N, ...) temporaries
per step). The NumPy loop stays the reference it is tested against (and flies the RK4 integrator);
results agree to rounding (the order of a few sums differs).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from swarmchoreo.core.types import FloatArray
from swarmchoreo.sim.controller import ATTITUDE_RATE_HZ, POSITION_RATE_HZ, FastMellinger
from swarmchoreo.sim.plant import FastPlant, PlantParams


def fly_euler(plant: FastPlant, ctrl: FastMellinger, params: PlantParams, setpoint: FloatArray,
              delay_steps: Any, substeps: int) -> dict[str, FloatArray]:
    """The recorded flight (``simulate._loop``'s dict) of the setpoints (T, N, 9) with per-drone
    ``delay_steps`` (N,), semi-implicit Euler at ``500 * substeps`` Hz."""
    n_samples, n = setpoint.shape[0], setpoint.shape[1]
    out = {
        "positions": np.empty((n_samples, n, 3)), "velocities": np.empty((n_samples, n, 3)),
        "attitudes": np.empty((n_samples, n, 4)), "body_rates": np.empty((n_samples, n, 3)),
        "rotor_speeds": np.empty((n_samples, n, 4)), "thrust": np.empty((n_samples, n)),
    }
    const = np.zeros((n, 8)) if plant.curve_const is None else np.ascontiguousarray(plant.curve_const)
    plant_c = np.asarray(plant.c, dtype=float)
    ctrl_v = np.array([
        ctrl.mass, ctrl.mass_thrust, ctrl.sp_pwm_max, ctrl.sp_thrust_max, ctrl.pos_dt, ctrl.att_dt,
        ctrl.thrust_to_pwm, ctrl.pwm_max, ctrl.pwm_min, ctrl.pwm_to_force, ctrl.thrust_min, ctrl.thrust_max,
        ctrl.minus_b, ctrl.b2, ctrl.c4, ctrl.curve_a, ctrl.c2, float(plant.prop_inertia),
        float(params.rotor_min), float(params.rotor_max),
    ])
    gains = np.ascontiguousarray(np.stack([
        ctrl.kp, ctrl.kd, ctrl.ki, ctrl.pos_int_max, ctrl.gravity_vec, ctrl.minus_kR, ctrl.kw, ctrl.ki_m,
        ctrl.d_gain, ctrl.att_int_max, ctrl.torque_pwm_max,
    ]).astype(float))
    _fly(
        np.ascontiguousarray(setpoint, dtype=float),
        np.broadcast_to(np.asarray(delay_steps, dtype=np.int64), (n,)).copy(),
        np.ascontiguousarray(params.hover_rotor_speed(), dtype=float), int(ATTITUDE_RATE_HZ // POSITION_RATE_HZ),
        int(substeps), 1.0 / (ATTITUDE_RATE_HZ * substeps),
        np.ascontiguousarray(plant.mass[:, 0]), np.ascontiguousarray(plant.gravity_force),
        np.ascontiguousarray(plant.curve_lin), np.ascontiguousarray(plant.curve_quad), const, plant_c,
        np.ascontiguousarray(plant.drag), plant.J_T, plant.J_inv_T, plant.torque_map,
        np.ascontiguousarray(plant.mz_rad), np.ascontiguousarray(plant.spin_dot_map),
        ctrl_v, gains, np.ascontiguousarray(ctrl.torque_mix), bool(ctrl.rows_sum_to_zero),
        bool(ctrl.thrust_capping),
        out["positions"], out["velocities"], out["attitudes"], out["body_rates"], out["rotor_speeds"],
        out["thrust"],
    )
    return out


@njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@njit(cache=True)
def _rotation(q: Any, r: Any) -> None:
    """``quat_to_matrix`` of one xyzw quaternion into r (3, 3), in its homogeneous form."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    r[0, 0] = w * w + x * x - y * y - z * z
    r[1, 1] = w * w - x * x + y * y - z * z
    r[2, 2] = w * w - x * x - y * y + z * z
    r[0, 1] = 2.0 * x * y - 2.0 * z * w
    r[1, 0] = 2.0 * x * y + 2.0 * z * w
    r[0, 2] = 2.0 * x * z + 2.0 * y * w
    r[2, 0] = 2.0 * x * z - 2.0 * y * w
    r[1, 2] = 2.0 * y * z - 2.0 * x * w
    r[2, 1] = 2.0 * y * z + 2.0 * x * w


@njit(cache=True)
def _fly(sp_all: Any, delay: Any, rotor0: Any, steps_per_cmd: int, substeps: int, h: float,
         mass: Any, gravity_force: Any, lin: Any, quad: Any, const: Any, cc: Any, drag: Any, j_t: Any,
         j_inv_t: Any, torque_map: Any, mz_rad: Any, spin_dot_map: Any, cv: Any, gains: Any, mix: Any,
         rows_sum_to_zero: bool, capping: bool,
         rec_pos: Any, rec_vel: Any, rec_quat: Any, rec_rate: Any, rec_rotor: Any, rec_thrust: Any) -> None:
    n_samples, n = sp_all.shape[0], sp_all.shape[1]
    c_mass, mass_thrust, sp_pwm_max, sp_thrust_max, pos_dt, att_dt = cv[0], cv[1], cv[2], cv[3], cv[4], cv[5]
    thrust_to_pwm, pwm_max, pwm_min, pwm_to_force, thrust_min, thrust_max = cv[6], cv[7], cv[8], cv[9], cv[10], cv[11]
    minus_b, b2, c4, curve_a, c2, prop_inertia, r_min, r_max = cv[12], cv[13], cv[14], cv[15], cv[16], cv[17], \
        cv[18], cv[19]
    kp, kd, ki, pos_int_max, gvec = gains[0], gains[1], gains[2], gains[3], gains[4]
    minus_kr, kw, ki_m, d_gain, att_int_max, torque_pwm_max = gains[5], gains[6], gains[7], gains[8], gains[9], \
        gains[10]
    c0, c1, c2r, c3 = cc[0], cc[1], cc[2], cc[3]
    pos = np.empty(3)
    vel = np.empty(3)
    quat = np.empty(4)
    ang = np.empty(3)
    prev_ang = np.empty(3)
    rotor = np.empty(4)
    pos_int = np.empty(3)
    att_int = np.empty(3)
    rot = np.empty((3, 3))
    rot_des_t = np.empty((3, 3))
    target = np.empty(3)
    e_r = np.empty(3)
    torque_pwm = np.empty(3)
    pwms = np.empty(4)
    cmd = np.empty(4)
    rotor_dot = np.empty(4)
    ft = np.empty(8)
    v_body = np.empty(3)
    drag_body = np.empty(3)
    torque = np.empty(3)
    jw = np.empty(3)
    delta = np.empty((3, 3))
    qn = np.empty(4)
    for d in range(n):
        for a in range(3):
            pos[a] = sp_all[0, d, a]
            vel[a] = 0.0
            ang[a] = 0.0
            prev_ang[a] = 0.0
            pos_int[a] = 0.0
            att_int[a] = 0.0
        quat[0] = quat[1] = quat[2] = 0.0
        quat[3] = 1.0
        for m in range(4):
            rotor[m] = rotor0[d, m]
        lag = delay[d]
        for k in range(n_samples):
            for a in range(3):
                rec_pos[k, d, a] = pos[a]
                rec_vel[k, d, a] = vel[a]
                rec_rate[k, d, a] = ang[a]
            for m in range(4):
                rec_quat[k, d, m] = quat[m]
                rec_rotor[k, d, m] = rotor[m]
            src = k - lag if k >= lag else 0
            # -- position loop (FastMellinger.position)
            _rotation(quat, rot)
            norm2 = 0.0
            current = 0.0
            for a in range(3):
                pe = sp_all[src, d, a] - pos[a]
                ve = sp_all[src, d, 3 + a] - vel[a]
                pos_int[a] = _clip(pos_int[a] + pe * pos_dt, -pos_int_max[a], pos_int_max[a])
                target[a] = c_mass * (sp_all[src, d, 6 + a] - gvec[a]) + kp[a] * pe + kd[a] * ve + ki[a] * pos_int[a]
                current += target[a] * rot[a, 2]
                norm2 += target[a] * target[a]
            scale = math.sqrt(norm2)
            zx, zy, zz = target[0] / scale, target[1] / scale, target[2] / scale
            norm_y = math.sqrt(zz * zz + zy * zy)
            yy, yz = zz / norm_y, -zy / norm_y
            rot_des_t[0, 0] = yy * zz - yz * zy
            rot_des_t[0, 1] = yz * zx
            rot_des_t[0, 2] = -(yy * zx)
            rot_des_t[1, 0] = 0.0
            rot_des_t[1, 1] = yy
            rot_des_t[1, 2] = yz
            rot_des_t[2, 0] = zx
            rot_des_t[2, 1] = zy
            rot_des_t[2, 2] = zz
            thrust = mass_thrust * current / sp_pwm_max * (sp_thrust_max * 4)
            rec_thrust[k, d] = thrust
            if k == n_samples - 1:
                break
            for j in range(steps_per_cmd):
                if j > 0:
                    _rotation(quat, rot)
                # -- attitude loop and mixing (FastMellinger.attitude)
                for a in range(3):
                    for b in range(3):
                        delta[a, b] = rot_des_t[a, 0] * rot[0, b] + rot_des_t[a, 1] * rot[1, b] \
                            + rot_des_t[a, 2] * rot[2, b]
                e_r[0] = delta[2, 1] - delta[1, 2]
                e_r[1] = delta[0, 2] - delta[2, 0]
                e_r[2] = delta[1, 0] - delta[0, 1]
                for a in range(3):
                    d_err = (prev_ang[a] - ang[a]) * d_gain[a]
                    att_int[a] = _clip(att_int[a] - e_r[a] * att_dt, -att_int_max[a], att_int_max[a])
                    tp = minus_kr[a] * e_r[a] - kw[a] * ang[a] + ki_m[a] * att_int[a] + d_err
                    torque_pwm[a] = _clip(tp, -torque_pwm_max[a], torque_pwm_max[a])
                on = 1.0 if thrust > 0 else 0.0
                all_zero = True
                top = -np.inf
                for m in range(4):
                    pwms[m] = thrust * thrust_to_pwm + (torque_pwm[0] * on * mix[0, m] + torque_pwm[1] * on
                                                        * mix[1, m] + torque_pwm[2] * on * mix[2, m])
                    all_zero = all_zero and pwms[m] == 0
                    top = max(top, pwms[m])
                running = (thrust != 0) if rows_sum_to_zero else not all_zero
                excess = max(top - pwm_max, 0.0) if capping else 0.0
                for m in range(4):
                    p = _clip(pwms[m] - excess, pwm_min, pwm_max)
                    force = _clip(p * pwm_to_force, thrust_min, thrust_max) * (1.0 if running else 0.0)
                    cmd[m] = _clip((minus_b + math.sqrt(b2 - c4 * (curve_a - force))) / c2, r_min, r_max)
                for a in range(3):
                    prev_ang[a] = ang[a]
                for s in range(substeps):
                    if s > 0:
                        _rotation(quat, rot)
                    # -- plant (FastPlant.derivatives)
                    spin = 0.0
                    for m in range(4):
                        w = rotor[m]
                        d1 = cmd[m] - w
                        d2 = d1 * (cmd[m] + w)
                        rotor_dot[m] = c0 * d1 + c1 * d2 if cmd[m] > w else c2r * d1 + c3 * d2
                        ft[m] = w * (lin[d, m] + quad[d, m] * w) + const[d, m]
                        ft[4 + m] = w * (lin[d, 4 + m] + quad[d, 4 + m] * w) + const[d, 4 + m]
                        spin += w * mz_rad[m]
                    total = ft[0] + ft[1] + ft[2] + ft[3]
                    for b in range(3):
                        v_body[b] = vel[0] * rot[0, b] + vel[1] * rot[1, b] + vel[2] * rot[2, b]
                    for a in range(3):
                        drag_body[a] = drag[d, a, 0] * v_body[0] + drag[d, a, 1] * v_body[1] + drag[d, a, 2] * v_body[2]
                    for b in range(3):
                        acc = 0.0
                        for m in range(8):
                            acc += ft[m] * torque_map[m, b]
                        for m in range(4):
                            acc += rotor_dot[m] * spin_dot_map[m, b]
                        torque[b] = acc
                        jw[b] = ang[0] * j_t[0, b] + ang[1] * j_t[1, b] + ang[2] * j_t[2, b]
                    torque[0] += -ang[1] * (prop_inertia * spin)
                    torque[1] += -ang[0] * (prop_inertia * spin)
                    torque[0] -= ang[1] * jw[2] - ang[2] * jw[1]
                    torque[1] -= ang[2] * jw[0] - ang[0] * jw[2]
                    torque[2] -= ang[0] * jw[1] - ang[1] * jw[0]
                    # semi-implicit Euler: velocity, body rate, rotor speed, then position and attitude
                    for a in range(3):
                        force_a = rot[a, 2] * total + gravity_force[d, a] + (rot[a, 0] * drag_body[0] + rot[a, 1]
                                                                             * drag_body[1] + rot[a, 2] * drag_body[2])
                        vel[a] = vel[a] + h * (force_a / mass[d])
                    wd0 = torque[0] * j_inv_t[0, 0] + torque[1] * j_inv_t[1, 0] + torque[2] * j_inv_t[2, 0]
                    wd1 = torque[0] * j_inv_t[0, 1] + torque[1] * j_inv_t[1, 1] + torque[2] * j_inv_t[2, 1]
                    wd2 = torque[0] * j_inv_t[0, 2] + torque[1] * j_inv_t[1, 2] + torque[2] * j_inv_t[2, 2]
                    ang[0] = ang[0] + h * wd0
                    ang[1] = ang[1] + h * wd1
                    ang[2] = ang[2] + h * wd2
                    for m in range(4):
                        rotor[m] = rotor[m] + h * rotor_dot[m]
                    for a in range(3):
                        pos[a] = pos[a] + h * vel[a]
                    # quat_exp_step: q <- q (x) exp([w h / 2, 0]), renormalized
                    hx, hy, hz = ang[0] * (0.5 * h), ang[1] * (0.5 * h), ang[2] * (0.5 * h)
                    angle = math.sqrt(hx * hx + hy * hy + hz * hz)
                    sinc = math.sin(angle) / angle if angle > 1e-8 else 1.0
                    dx, dy, dz, dw = hx * sinc, hy * sinc, hz * sinc, math.cos(angle)
                    px, py, pz, pw = quat[0], quat[1], quat[2], quat[3]
                    qn[0] = pw * dx + px * dw + py * dz - pz * dy
                    qn[1] = pw * dy + py * dw + pz * dx - px * dz
                    qn[2] = pw * dz + pz * dw + px * dy - py * dx
                    qn[3] = pw * dw - px * dx - py * dy - pz * dz
                    norm = math.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
                    for m in range(4):
                        quat[m] = qn[m] / norm
                    for m in range(4):
                        rotor[m] = _clip(rotor[m], r_min, r_max)
