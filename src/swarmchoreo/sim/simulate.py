"""Closed-loop simulation of a Crazyflie swarm following a reference (primitive, plan, choreography).

Loop structure (all N drones advance together, one array operation per step, no per-drone loop):

* every 10 ms (100 Hz, the command rate): the ground station streams the reference setpoint; it goes
  through a transport delay (radio + motion capture) modelled as a ring buffer of
  ``round(delay / 10 ms)`` command periods, so the drone sees the setpoint streamed that many periods
  earlier (before ``t_start`` it sees the initial setpoint). The onboard Mellinger position loop runs
  on the delayed setpoint and the true state;
* every 2 ms (500 Hz): the Mellinger attitude loop and motor mixing give four rotor-speed commands,
  clipped to the rotor limits of the model (speeds at the per-motor thrust limits), and the plant is
  integrated over 2 ms with the commands held.

Integrator (default): semi-implicit (symplectic) Euler at 500 Hz on ``drone_models``' first-principles
right-hand side: velocity, body rate and rotor speed are advanced with their derivatives at the start
of the step, position with the new velocity, and the attitude with the body-rate exponential map
``q <- q ⊗ exp(ω dt / 2)`` (new ω), renormalized. A Lie-group RK4 (``integrator="rk4"``: classic RK4
on position, velocity, body rate and rotor speed; stage and final attitudes by the exponential map of
the stage / RK4-weighted mean body rate) and physics sub-steps are available through
:func:`run_simulation` to check convergence. (The RK4 attitude update drops the ``dexp^-1``
correction, so its attitude is second order.) Measured: the x-axis frequency response at 0.5-1.5 Hz
with Euler at 500 Hz and with RK4 at 2 kHz agree within 0.002 in gain and 0.5 degrees in phase.

Not modelled: the ground, collisions and downwash between drones, battery sag, sensor noise and the
onboard state estimator (the controller sees the true state). A drone whose motors saturate for long
enough loses control and keeps falling; nothing stops it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from swarmchoreo.core.errors import ChoreoError, SimulationError
from swarmchoreo.core.types import FloatArray, IntArray
from swarmchoreo.sim import _deps
from swarmchoreo.sim.controller import ATTITUDE_RATE_HZ, POSITION_RATE_HZ, FastMellinger, PackageMellinger, _clip
from swarmchoreo.sim.kernel import fly_euler
from swarmchoreo.sim.plant import (
    FastPlant,
    PlantParams,
    package_derivatives,
    plant_params,
    quat_exp_step,
    quat_to_matrix,
)

COMMAND_PERIOD = 1.0 / POSITION_RATE_HZ
"""Period of the setpoint stream and of the position loop, s (10 ms)."""
SETPOINT_MODES = ("position", "full")


class Reference(Protocol):
    """Anything with ``evaluate(t (T,), derivative=k) -> (T, N, 3)`` (m, m/s, m/s²)."""

    def evaluate(self, t: Any, derivative: int = 0) -> Any: ...


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated flight, sampled at the position-loop rate (100 Hz).

    Attributes (T samples, N drones; sample k is the state at ``t[k]``, just before the command
    computed at ``t[k]`` is applied):

    * ``t`` (T,) absolute show time, s, ``t[0] = t_start``;
    * ``positions``, ``velocities`` (T, N, 3), m and m/s, world frame (z up);
    * ``attitudes`` (T, N, 4) unit quaternions, ``xyzw`` (scalar last, scipy's ``Rotation``
      convention), rotating body-frame vectors into the world frame;
    * ``body_rates`` (T, N, 3) body-frame angular velocity, rad/s;
    * ``rotor_speeds`` (T, N, 4) rotor speeds, RPM (the ``drone_models`` convention);
    * ``thrust`` (T, N) collective thrust commanded by the position loop at ``t[k]``, N;
    * ``reference`` (T, N, 3) the desired positions ``reference.evaluate(t)`` streamed at ``t[k]``
      (before the transport delay), m;
    * ``metadata``: drone, setpoints, delay (asked), delay_steps and delay_effective (s, after
      rounding to the 10 ms command period), variation, seed, integrator, rates (Hz), rotor limits,
      and ``parameter_scale`` (N, 3): each drone's factors on mass, thrust curve and drag.
    """

    t: FloatArray
    positions: FloatArray
    velocities: FloatArray
    attitudes: FloatArray
    body_rates: FloatArray
    rotor_speeds: FloatArray
    thrust: FloatArray
    reference: FloatArray
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_drones(self) -> int:
        return int(self.positions.shape[1])

    @property
    def tracking_error(self) -> FloatArray:
        """``positions - reference`` (T, N, 3), m (the desired positions, not the delayed ones)."""
        return np.asarray(self.positions - self.reference)

    def __repr__(self) -> str:
        return (f"SimResult(drone={self.metadata.get('drone')!r}, drones={self.n_drones}, samples={self.t.shape[0]}, "
                f"t=[{self.t[0]:g}, {self.t[-1]:g}])")


class SetpointDelay:
    """Transport delay of the setpoint stream: a ring buffer of ``steps`` command periods.

    ``push(sp)`` stores the setpoints (N, ...) streamed now and returns, per drone, the one streamed
    ``steps`` pushes ago (the ``initial`` setpoint until that many have been pushed). ``steps`` is one
    count for every drone or (N,) counts, one per drone; 0 is no delay.
    """

    def __init__(self, initial: FloatArray, steps: int | IntArray) -> None:
        init = np.asarray(initial, dtype=float)
        per = np.broadcast_to(np.asarray(steps, dtype=np.intp), init.shape[:1]).copy()
        self._size = int(per.max(initial=0)) + 1
        self._buf = np.repeat(init[None], self._size, axis=0)
        self._steps = per
        self._rows = np.arange(init.shape[0])
        self._uniform = bool(np.all(per == per[0])) if per.size else True
        self._head = 0

    def push(self, setpoint: FloatArray) -> FloatArray:
        self._buf[self._head] = setpoint
        if self._uniform:
            out = self._buf[(self._head - int(self._steps[0] if self._steps.size else 0)) % self._size].copy()
        else:
            out = self._buf[(self._head - self._steps) % self._size, self._rows]
        self._head = (self._head + 1) % self._size
        return out


# --------------------------------------------------------------------------------------------------
# Backends: the packages' functions (reference) or the NumPy fast path (default)
# --------------------------------------------------------------------------------------------------
class _FastBackend:
    def __init__(self, params: PlantParams, thrust_capping: bool = True) -> None:
        self.plant = FastPlant(params)
        self.ctrl = FastMellinger(params.drone, mass=params.nominal_mass, thrust_capping=thrust_capping)

    @staticmethod
    def rot(quat: FloatArray) -> FloatArray | None:
        return quat_to_matrix(quat)

    def derivatives(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                    rotor: FloatArray, cmd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.plant.derivatives(rot, vel, ang_vel, rotor, cmd)

    def position(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                 sp: FloatArray, int_err: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.ctrl.position(pos, rot, vel, sp[:, 0:3], sp[:, 3:6], sp[:, 6:9], int_err)

    def attitude(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                 prev_ang_vel: FloatArray, att_cmd: FloatArray, thrust: FloatArray,
                 int_err: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.ctrl.attitude(rot, ang_vel, prev_ang_vel, att_cmd, thrust, int_err)


class _PackageBackend:
    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self.ctrl = PackageMellinger(params.drone, mass=params.nominal_mass)

    @staticmethod
    def rot(quat: FloatArray) -> FloatArray | None:
        return None

    def derivatives(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                    rotor: FloatArray, cmd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return package_derivatives(self.params, pos, quat, vel, ang_vel, rotor, cmd)

    def position(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                 sp: FloatArray, int_err: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.ctrl.position(pos, quat, vel, ang_vel, sp[:, 0:3], sp[:, 3:6], sp[:, 6:9], int_err)

    def attitude(self, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
                 prev_ang_vel: FloatArray, att_cmd: FloatArray, thrust: FloatArray,
                 int_err: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.ctrl.attitude(pos, quat, vel, ang_vel, prev_ang_vel, att_cmd, int_err)


_Backend = _FastBackend | _PackageBackend


# --------------------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------------------
def _finite(value: Any, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise SimulationError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise SimulationError(f"{name} must be finite, got {out}")
    return out


def _evaluate(reference: Any, t: FloatArray, derivative: int, n_drones: int | None) -> FloatArray:
    try:
        raw = reference.evaluate(t, derivative=derivative)
    except ChoreoError as exc:
        raise SimulationError(f"reference.evaluate(t, derivative={derivative}) failed: {exc}") from exc
    except Exception as exc:
        raise SimulationError(
            f"reference.evaluate(t, derivative={derivative}) failed: {type(exc).__name__}: {exc}"
        ) from exc
    try:
        out = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise SimulationError(
            f"reference.evaluate(t, derivative={derivative}) must return a numeric (T, N, 3) array"
        ) from None
    want_n = "N" if n_drones is None else str(n_drones)
    if out.ndim != 3 or out.shape[0] != t.shape[0] or out.shape[2] != 3 or out.shape[1] < 1 or (
        n_drones is not None and out.shape[1] != n_drones
    ):
        raise SimulationError(
            f"reference.evaluate(t, derivative={derivative}) must return shape (T, {want_n}, 3) = "
            f"({t.shape[0]}, {want_n}, 3) for t of shape ({t.shape[0]},), got {out.shape}"
        )
    if not np.all(np.isfinite(out)):
        raise SimulationError(f"reference.evaluate(t, derivative={derivative}) returned non-finite values")
    return out


def _drone_name(drone: Any) -> str:
    names = _deps.available_drones()
    if not isinstance(drone, str) or drone not in names:
        raise SimulationError(f"unknown drone {drone!r}; available drones: {', '.join(names)}")
    return drone


# --------------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------------
def simulate(
    reference: Reference,
    *,
    t_start: float,
    t_end: float,
    drone: str = "cf2x_L250",
    setpoints: Literal["position", "full"] = "position",
    delay: float | FloatArray = 0.02,
    variation: float = 0.0,
    seed: int | np.random.Generator = 0,
) -> SimResult:
    """Fly ``reference`` on a simulated Crazyflie swarm in closed loop; see the module docstring.

    ``reference.evaluate(t (T,), derivative=k)`` must return (T, N, 3) (m, m/s, m/s²). Each drone
    starts at rest, level (identity attitude, rotors at its hover speed) at ``reference`` position at
    ``t_start``; the flight is sampled at 100 Hz from ``t_start`` to the last command instant
    ``<= t_end``. ``drone`` names a model with fitted parameters (``cf2x_L250``, ...). ``setpoints``:
    ``"position"`` streams positions only (velocity and acceleration feed-forward zero, as in the
    paper's experiments); ``"full"`` adds ``evaluate(t, 1)`` and ``evaluate(t, 2)`` as feed-forward.
    ``delay`` >= 0 s (one for all drones, or (N,), one per drone) is the transport delay of the
    setpoint stream, rounded to the 10 ms command
    period. ``variation`` in [0, 0.5) draws per-drone factors ``1 + U(-variation, variation)`` on mass,
    thrust curve and drag (one draw per drone from ``seed``, an int or a ``numpy.random.Generator``);
    the controller keeps nominal values (configured with the drone's nominal mass). Yaw is held at 0.

    Cost: about 0.55 us of one core per drone and 2 ms physics step (the compiled loop: 1000 drones
    fly at about 3.6x real time on one core); the recorded result takes ``T * N * 21 * 8`` bytes (60 s of 1000 drones:
    about 1 GB).

    Raises :class:`~swarmchoreo.core.errors.SimulationError` for an unknown drone (the message lists the
    available ones), ``t_end <= t_start`` (or a flight shorter than one command period), ``delay < 0``,
    ``variation`` outside [0, 0.5), an unknown ``setpoints`` mode, or a reference that fails or returns
    the wrong shape.
    """
    return run_simulation(
        reference, t_start=t_start, t_end=t_end, drone=drone, setpoints=setpoints, delay=delay,
        variation=variation, seed=seed,
    )


def run_simulation(
    reference: Reference,
    *,
    t_start: float,
    t_end: float,
    drone: str = "cf2x_L250",
    setpoints: str = "position",
    delay: float | FloatArray = 0.02,
    variation: float = 0.0,
    seed: int | np.random.Generator = 0,
    integrator: Literal["euler", "rk4"] = "euler",
    substeps: int = 1,
    backend: Literal["compiled", "fast", "package"] = "compiled",
    parameter_scale: FloatArray | None = None,
    thrust_capping: bool = True,
) -> SimResult:
    """:func:`simulate` with the numerical choices exposed (for convergence checks and tests).

    ``integrator``: ``"euler"`` (semi-implicit Euler, default) or ``"rk4"`` (Lie-group RK4);
    ``substeps``: physics steps per 2 ms attitude step (physics rate ``500 * substeps`` Hz);
    ``backend``: ``"compiled"`` (the NumPy re-implementation's arithmetic compiled per drone,
    :mod:`swarmchoreo.sim.kernel`; with ``"rk4"`` it is ``"fast"``), ``"fast"`` (the NumPy
    re-implementation, the compiled loop's reference) or ``"package"`` (calls ``drone_models`` and
    ``drone_controllers`` every step; slow, the reference the fast path is tested against);
    ``parameter_scale`` (N, 3): the drones' factors on mass, thrust curve and drag, given instead of
    drawn (then ``variation`` is not used); ``thrust_capping`` (compiled and fast backends): the firmware's thrust
    capping when a motor saturates (:mod:`swarmchoreo.sim.controller`); the package backend clips
    each motor alone, as ``thrust_capping=False`` does.
    """
    name = _drone_name(drone)
    t0 = _finite(t_start, "t_start")
    t1 = _finite(t_end, "t_end")
    if t1 <= t0:
        raise SimulationError(f"t_end ({t1:g}) must be after t_start ({t0:g})")
    n_cmd = math.floor((t1 - t0) / COMMAND_PERIOD + 1e-9)
    if n_cmd < 1:
        raise SimulationError(
            f"the flight [{t0:g}, {t1:g}] s is shorter than one command period ({COMMAND_PERIOD * 1e3:g} ms)"
        )
    try:
        lags = np.asarray(delay, dtype=float)
    except (TypeError, ValueError):
        raise SimulationError(f"delay must be a number of seconds or one per drone, got {delay!r}") from None
    if lags.ndim > 1 or not np.all(np.isfinite(lags)) or np.any(lags < 0):
        raise SimulationError(f"delay must be >= 0 s (one, or one per drone), got {np.atleast_1d(lags).tolist()[:5]}")
    var = _finite(variation, "variation")
    if not 0.0 <= var < 0.5:
        raise SimulationError(f"variation must be in [0, 0.5), got {var:g}")
    if setpoints not in SETPOINT_MODES:
        raise SimulationError(f"unknown setpoints mode {setpoints!r}; use one of {', '.join(SETPOINT_MODES)}")
    if integrator not in ("euler", "rk4"):
        raise SimulationError(f"unknown integrator {integrator!r}; use 'euler' or 'rk4'")
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise SimulationError(f"substeps must be a positive integer, got {substeps!r}")
    if backend not in ("compiled", "fast", "package"):
        raise SimulationError(f"unknown backend {backend!r}; use 'compiled', 'fast' or 'package'")
    if backend == "compiled" and integrator != "euler":
        backend = "fast"
    if not callable(getattr(reference, "evaluate", None)):
        raise SimulationError(f"reference must have an evaluate(t, derivative) method, got {type(reference).__name__}")
    if not isinstance(seed, np.random.Generator) and not isinstance(seed, (int, np.integer)):
        raise SimulationError(f"seed must be an int or a numpy Generator, got {seed!r}")

    # k / rate, not k * period: the same ticks, bit for bit, as the setpoint export's stream
    t = np.minimum(t0 + np.arange(n_cmd + 1) / POSITION_RATE_HZ, t1)
    ref_pos = _evaluate(reference, t, 0, None)
    n = ref_pos.shape[1]
    setpoint = np.zeros((t.shape[0], n, 9))
    setpoint[:, :, 0:3] = ref_pos
    if setpoints == "full":
        setpoint[:, :, 3:6] = _evaluate(reference, t, 1, n)
        setpoint[:, :, 6:9] = _evaluate(reference, t, 2, n)

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    params = plant_params(name, n_drones=n, variation=var, rng=rng, scale=parameter_scale)
    if lags.ndim == 1 and lags.shape != (n,):
        raise SimulationError(f"delay has {lags.size} values but the reference has {n} drones")
    delay_steps = np.rint(lags / COMMAND_PERIOD).astype(np.intp)
    if backend == "compiled":
        fast = _FastBackend(params, thrust_capping)
        out = fly_euler(fast.plant, fast.ctrl, params, setpoint, delay_steps, substeps)
    else:
        out = _loop(
            _FastBackend(params, thrust_capping) if backend == "fast" else _PackageBackend(params),
            params, setpoint, delay_steps, integrator, substeps,
        )
    integ = (
        "semi-implicit Euler (velocity, body rate, rotor speed, then position; attitude q <- q ⊗ exp(ω dt/2))"
        if integrator == "euler" else
        "Lie-group RK4 (RK4 on position, velocity, body rate, rotor speed; attitude by exp map of stage rates)"
    )
    metadata: dict[str, Any] = {
        "drone": name,
        "setpoints": setpoints,
        "delay": lags.tolist(),
        "delay_steps": delay_steps.tolist(),
        "delay_effective": (delay_steps * COMMAND_PERIOD).tolist(),
        "variation": var,
        "seed": seed if isinstance(seed, np.random.Generator) else int(seed),
        "integrator": f"{integ} at {ATTITUDE_RATE_HZ * substeps} Hz",
        "rates": {"position": POSITION_RATE_HZ, "attitude": ATTITUDE_RATE_HZ, "physics": ATTITUDE_RATE_HZ * substeps},
        "rotor_limits_rpm": (params.rotor_min, params.rotor_max),
        "parameter_scale": params.scale.copy(),
        "backend": backend,
        "model": "drone_models.first_principles (rotor dynamics) + drone_controllers.mellinger",
    }
    return SimResult(t=t, reference=ref_pos, metadata=metadata, **out)


def _loop(
    be: _Backend, params: PlantParams, setpoint: FloatArray, delay_steps: IntArray, integrator: str, substeps: int
) -> dict[str, FloatArray]:
    n_samples, n = setpoint.shape[0], setpoint.shape[1]
    pos = setpoint[0, :, 0:3].copy()
    vel = np.zeros((n, 3))
    quat = np.zeros((n, 4))
    quat[:, 3] = 1.0
    ang_vel = np.zeros((n, 3))
    rotor = params.hover_rotor_speed()
    prev_ang_vel = np.zeros((n, 3))
    pos_int = np.zeros((n, 3))
    att_int = np.zeros((n, 3))
    r_min, r_max = params.rotor_min, params.rotor_max

    rec_pos = np.empty((n_samples, n, 3))
    rec_vel = np.empty((n_samples, n, 3))
    rec_quat = np.empty((n_samples, n, 4))
    rec_rate = np.empty((n_samples, n, 3))
    rec_rotor = np.empty((n_samples, n, 4))
    rec_thrust = np.empty((n_samples, n))

    stream = SetpointDelay(setpoint[0], delay_steps)
    steps_per_cmd = ATTITUDE_RATE_HZ // POSITION_RATE_HZ
    h = 1.0 / (ATTITUDE_RATE_HZ * substeps)
    rk4 = integrator == "rk4"

    for k in range(n_samples):
        rec_pos[k] = pos
        rec_vel[k] = vel
        rec_quat[k] = quat
        rec_rate[k] = ang_vel
        rec_rotor[k] = rotor
        sp = stream.push(setpoint[k])
        rot = be.rot(quat)
        att_cmd, thrust, pos_int = be.position(pos, quat, rot, vel, ang_vel, sp, pos_int)
        rec_thrust[k] = thrust
        if k == n_samples - 1:
            break
        for j in range(steps_per_cmd):
            if j > 0:
                rot = be.rot(quat)
            cmd, att_int = be.attitude(pos, quat, rot, vel, ang_vel, prev_ang_vel, att_cmd, thrust, att_int)
            prev_ang_vel = ang_vel
            cmd = _clip(cmd, r_min, r_max)  # rotor saturation (commanded speed)
            for s in range(substeps):
                if s > 0:
                    rot = be.rot(quat)
                if rk4:
                    pos, quat, vel, ang_vel, rotor = _rk4_step(be, pos, quat, rot, vel, ang_vel, rotor, cmd, h)
                else:
                    vd, wd, rd = be.derivatives(pos, quat, rot, vel, ang_vel, rotor, cmd)
                    vel = vel + h * vd
                    ang_vel = ang_vel + h * wd
                    rotor = rotor + h * rd
                    pos = pos + h * vel
                    quat = quat_exp_step(quat, ang_vel, h)
                rotor = _clip(rotor, r_min, r_max)  # rotor saturation (state)
    return {
        "positions": rec_pos, "velocities": rec_vel, "attitudes": rec_quat, "body_rates": rec_rate,
        "rotor_speeds": rec_rotor, "thrust": rec_thrust,
    }


def _rk4_step(
    be: _Backend, pos: FloatArray, quat: FloatArray, rot: Any, vel: FloatArray, ang_vel: FloatArray,
    rotor: FloatArray, cmd: FloatArray, h: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    vd1, wd1, rd1 = be.derivatives(pos, quat, rot, vel, ang_vel, rotor, cmd)
    p2, v2, w2, r2 = pos + 0.5 * h * vel, vel + 0.5 * h * vd1, ang_vel + 0.5 * h * wd1, rotor + 0.5 * h * rd1
    q2 = quat_exp_step(quat, ang_vel, 0.5 * h)
    vd2, wd2, rd2 = be.derivatives(p2, q2, be.rot(q2), v2, w2, r2, cmd)
    p3, v3, w3, r3 = pos + 0.5 * h * v2, vel + 0.5 * h * vd2, ang_vel + 0.5 * h * wd2, rotor + 0.5 * h * rd2
    q3 = quat_exp_step(quat, w2, 0.5 * h)
    vd3, wd3, rd3 = be.derivatives(p3, q3, be.rot(q3), v3, w3, r3, cmd)
    p4, v4, w4, r4 = pos + h * v3, vel + h * vd3, ang_vel + h * wd3, rotor + h * rd3
    q4 = quat_exp_step(quat, w3, h)
    vd4, wd4, rd4 = be.derivatives(p4, q4, be.rot(q4), v4, w4, r4, cmd)
    sixth = h / 6.0
    pos = pos + sixth * (vel + 2 * v2 + 2 * v3 + v4)
    vel = vel + sixth * (vd1 + 2 * vd2 + 2 * vd3 + vd4)
    rotor = rotor + sixth * (rd1 + 2 * rd2 + 2 * rd3 + rd4)
    quat = quat_exp_step(quat, (ang_vel + 2 * w2 + 2 * w3 + w4) / 6.0, h)
    ang_vel = ang_vel + sixth * (wd1 + 2 * wd2 + 2 * wd3 + wd4)
    return pos, quat, vel, ang_vel, rotor
