"""The chasing drone's flight over one camera frame in one compiled call (privileged mode).

:class:`DroneIntegrator` flies :class:`sim.quadrotor.Quadrotor` in velocity mode for
``n`` physics steps without PyBullet: per step the cascaded controller
(:class:`sim.control.VelocityController`, the same arithmetic), the first-order motors
with their exact step means (:meth:`sim.quadrotor.Quadrotor.apply_forces`), the
quadratic air drag against the wind, then PyBullet's integration of a free
floating-base body (Bullet's ``btMultiBody``: semi-implicit Euler, gravity as a
force ``m g``, the gyroscopic term ``w x I w`` in body axes, the base quaternion
turned by the exponential of ``w dt``, clamped as Bullet clamps it, and normalised).
It reproduces PyBullet's trajectory up to round-off, contacts excepted: it has none,
so the caller checks collisions itself (:mod:`envs.privileged`). It is a second,
compiled copy of that arithmetic: a change to the controller or the force model in
:mod:`sim` must be made here too, and ``tests/test_drone_kernel.py``, which flies both
for 10 s, fails until it is.

Frames and units are those of :mod:`sim.quadrotor`: world ENU metres, quaternions
``(x, y, z, w)`` body FLU to world, angular velocity in world axes, rad/s.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from adtrack.errors import InvalidValue
from sim.control import GRAVITY, ControllerGains, VelocitySetpoint
from sim.quadrotor import Quadrotor, QuadrotorParams, rotation_rows

#: Bullet's ANGULAR_MOTION_THRESHOLD: the largest rotation of one step, radians.
ANGULAR_MOTION_THRESHOLD = 0.25 * math.pi

# Indices into the packed constants of :func:`_fly`.
_MASS, _DT, _DECAY, _MEAN1, _MEAN2 = 0, 1, 2, 3, 4
_TAN_TILT, _MAX_SPEED_XY, _MAX_ACCEL_XY, _W2_MIN, _W2_MAX = 5, 6, 7, 8, 9
_ACCEL_DOWN, _ACCEL_UP, _YAW_LEAD = 10, 11, 12
# Rows of the packed per-axis constants (3 columns each).
_INERTIA, _DRAG, _KV, _KVI, _VI_LIM, _KATT, _RATE_LIM, _KW, _KWI, _WI_LIM = range(10)


@numba.njit(cache=True, nogil=True, inline="always")
def _clamp(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True)
def _fly(steps: int, scalars: np.ndarray, axes: np.ndarray, alloc: np.ndarray,
         alloc_inv: np.ndarray, setpoint: np.ndarray, winds: np.ndarray, body: np.ndarray,
         motors: np.ndarray, control: np.ndarray, positions: np.ndarray) -> None:
    """Fly ``steps`` physics steps in place (see the module docstring).

    ``body`` (13,): position (3), quaternion (4), velocity (3), angular velocity (3,
    world); ``control`` (8,): velocity integrator (3), rate integrator (3), desired
    ENU yaw, mixer saturated (0/1); ``winds`` (steps, 3) the air velocity of each
    step, m/s; ``positions`` (steps + 1, 3) receives the position before each step
    and after the last.
    """
    m, dt = scalars[_MASS], scalars[_DT]
    inertia = axes[_INERTIA]
    px, py, pz = body[0], body[1], body[2]
    qx, qy, qz, qw = body[3], body[4], body[5], body[6]
    vx, vy, vz = body[7], body[8], body[9]
    ox, oy, oz = body[10], body[11], body[12]
    positions[0, 0], positions[0, 1], positions[0, 2] = px, py, pz
    mean_w2 = np.empty(4)
    w2 = np.empty(4)
    base = np.empty(4)
    yawt = np.empty(4)
    wrench = np.empty(4)
    for k in range(steps):
        wind_x, wind_y, wind_z = winds[k, 0], winds[k, 1], winds[k, 2]
        # rotation rows (sim.quadrotor.rotation_rows)
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qz * qw)
        r02 = 2 * (qx * qz + qy * qw)
        r10 = 2 * (qx * qy + qz * qw)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qx * qw)
        r20 = 2 * (qx * qz - qy * qw)
        r21 = 2 * (qy * qz + qx * qw)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        w0 = r00 * ox + r10 * oy + r20 * oz
        w1 = r01 * ox + r11 * oy + r21 * oz
        w2b = r02 * ox + r12 * oy + r22 * oz
        # -- controller (sim.control.VelocityController.update)
        yaw = math.atan2(r10, r00)
        c, s = math.cos(yaw), math.sin(yaw)
        east = setpoint[0] * c + setpoint[1] * s
        north = setpoint[0] * s - setpoint[1] * c
        speed_xy = math.hypot(east, north)
        if speed_xy > scalars[_MAX_SPEED_XY]:
            east, north = (east * scalars[_MAX_SPEED_XY] / speed_xy,
                           north * scalars[_MAX_SPEED_XY] / speed_xy)
        e0, e1, e2 = east - vx, north - vy, -setpoint[2] - vz
        kv, kvi, lim = axes[_KV], axes[_KVI], axes[_VI_LIM]
        raw0 = kv[0] * e0 + control[0]
        raw1 = kv[1] * e1 + control[1]
        raw2 = kv[2] * e2 + control[2]
        a0, a1 = raw0, raw1
        a2 = _clamp(raw2, -scalars[_ACCEL_DOWN], scalars[_ACCEL_UP])
        limit = min((GRAVITY + a2) * scalars[_TAN_TILT], scalars[_MAX_ACCEL_XY])
        norm_xy = math.hypot(raw0, raw1)
        if norm_xy > limit:
            shrink = limit / norm_xy
            a0 *= shrink
            a1 *= shrink
        x0, x1, x2 = raw0 - a0, raw1 - a1, raw2 - a2
        if norm_xy <= limit or x0 * e0 + x1 * e1 < 0.0:
            control[0] += kvi[0] * e0 * dt
            control[1] += kvi[1] * e1 * dt
        if x2 == 0.0 or x2 * e2 < 0.0:
            control[2] += kvi[2] * e2 * dt
        for i in range(3):
            control[i] = _clamp(control[i], -lim[i], lim[i])
        f0, f1, f2 = m * a0, m * a1, m * a2 + m * GRAVITY
        yaw_rate_enu = -setpoint[3]
        lead = _wrap(control[6] + yaw_rate_enu * dt - yaw)
        lead = _clamp(lead, -scalars[_YAW_LEAD], scalars[_YAW_LEAD])
        control[6] = _wrap(yaw + lead)
        # attitude_axes(f, yaw_des): columns of R_d
        norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        b30, b31, b32 = f0 / norm, f1 / norm, f2 / norm
        h0, h1 = math.cos(control[6]), math.sin(control[6])
        b20, b21, b22 = b31 * 0.0 - b32 * h1, b32 * h0 - b30 * 0.0, b30 * h1 - b31 * h0
        norm = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        b20, b21, b22 = b20 / norm, b21 / norm, b22 / norm
        b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
        thrust = f0 * r02 + f1 * r12 + f2 * r22
        er0 = 0.5 * ((b30 * r01 + b31 * r11 + b32 * r21) - (r02 * b20 + r12 * b21 + r22 * b22))
        er1 = 0.5 * ((b10 * r02 + b11 * r12 + b12 * r22) - (r00 * b30 + r10 * b31 + r20 * b32))
        er2 = 0.5 * ((b20 * r00 + b21 * r10 + b22 * r20) - (r01 * b10 + r11 * b11 + r21 * b12))
        katt, rlim = axes[_KATT], axes[_RATE_LIM]
        sp0 = _clamp(katt[0] * er0 + r20 * yaw_rate_enu, -rlim[0], rlim[0])
        sp1 = _clamp(katt[1] * er1 + r21 * yaw_rate_enu, -rlim[1], rlim[1])
        sp2 = _clamp(katt[2] * er2 + r22 * yaw_rate_enu, -rlim[2], rlim[2])
        re0, re1, re2 = sp0 - w0, sp1 - w1, sp2 - w2b
        kw, kwi, wlim = axes[_KW], axes[_KWI], axes[_WI_LIM]
        if control[7] == 0.0:
            control[3] = _clamp(control[3] + kwi[0] * re0 * dt, -wlim[0], wlim[0])
            control[4] = _clamp(control[4] + kwi[1] * re1 * dt, -wlim[1], wlim[1])
            control[5] = _clamp(control[5] + kwi[2] * re2 * dt, -wlim[2], wlim[2])
        al0 = kw[0] * re0 + control[3]
        al1 = kw[1] * re1 + control[4]
        al2 = kw[2] * re2 + control[5]
        iw0, iw1, iw2 = inertia[0] * w0, inertia[1] * w1, inertia[2] * w2b
        tx = inertia[0] * al0 + (w1 * iw2 - w2b * iw1)
        ty = inertia[1] * al1 + (w2b * iw0 - w0 * iw2)
        tz = inertia[2] * al2 + (w0 * iw1 - w1 * iw0)
        # mixer (VelocityController._mix)
        lo, hi = scalars[_W2_MIN], scalars[_W2_MAX]
        saturated = False
        inside = True
        for j in range(4):
            base[j] = alloc_inv[j, 0] * thrust + alloc_inv[j, 1] * tx + alloc_inv[j, 2] * ty
            yawt[j] = alloc_inv[j, 3] * tz
            w2[j] = base[j] + yawt[j]
            if not lo <= w2[j] <= hi:
                saturated = True
            if not lo <= base[j] <= hi:
                inside = False
        if saturated and inside:
            scale = 1.0
            for j in range(4):
                if base[j] + yawt[j] > hi:
                    scale = min(scale, (hi - base[j]) / yawt[j])
                elif base[j] + yawt[j] < lo:
                    scale = min(scale, (lo - base[j]) / yawt[j])
            for j in range(4):
                w2[j] = base[j] + scale * yawt[j]
        control[7] = 1.0 if saturated else 0.0
        # -- motors and wrench (sim.quadrotor.Quadrotor.apply_forces)
        for j in range(4):
            cmd = math.sqrt(_clamp(w2[j], lo, hi))
            gap = motors[j] - cmd
            mean_w2[j] = cmd * cmd + 2.0 * cmd * gap * scalars[_MEAN1] + gap * gap * scalars[_MEAN2]
            motors[j] = cmd + gap * scalars[_DECAY]
        for i in range(4):
            wrench[i] = (alloc[i, 0] * mean_w2[0] + alloc[i, 1] * mean_w2[1]
                         + alloc[i, 2] * mean_w2[2] + alloc[i, 3] * mean_w2[3])
        lx, ly, lz = vx - wind_x, vy - wind_y, vz - wind_z
        air0 = r00 * lx + r10 * ly + r20 * lz
        air1 = r01 * lx + r11 * ly + r21 * lz
        air2 = r02 * lx + r12 * ly + r22 * lz
        drag = axes[_DRAG]
        fb0 = drag[0] * abs(air0) * air0
        fb1 = drag[1] * abs(air1) * air1
        fb2 = drag[2] * abs(air2) * air2 + wrench[0]
        fx = r00 * fb0 + r01 * fb1 + r02 * fb2
        fy = r10 * fb0 + r11 * fb1 + r12 * fb2
        fz = r20 * fb0 + r21 * fb1 + r22 * fb2
        tqx = r00 * wrench[1] + r01 * wrench[2] + r02 * wrench[3]
        tqy = r10 * wrench[1] + r11 * wrench[2] + r12 * wrench[3]
        tqz = r20 * wrench[1] + r21 * wrench[2] + r22 * wrench[3]
        # -- rigid body: Bullet's floating base, semi-implicit Euler
        fz = fz - m * GRAVITY
        vx += dt * (fx / m)
        vy += dt * (fy / m)
        vz += dt * (fz / m)
        # body-axis torque and rates (rotation^T), Euler's equations
        lt0 = r00 * tqx + r10 * tqy + r20 * tqz
        lt1 = r01 * tqx + r11 * tqy + r21 * tqz
        lt2 = r02 * tqx + r12 * tqy + r22 * tqz
        dw0 = (lt0 - (w1 * iw2 - w2b * iw1)) / inertia[0]
        dw1 = (lt1 - (w2b * iw0 - w0 * iw2)) / inertia[1]
        dw2 = (lt2 - (w0 * iw1 - w1 * iw0)) / inertia[2]
        ox += dt * (r00 * dw0 + r01 * dw1 + r02 * dw2)
        oy += dt * (r10 * dw0 + r11 * dw1 + r12 * dw2)
        oz += dt * (r20 * dw0 + r21 * dw1 + r22 * dw2)
        px += dt * vx
        py += dt * vy
        pz += dt * vz
        angle = math.sqrt(ox * ox + oy * oy + oz * oz)
        if angle * dt > ANGULAR_MOTION_THRESHOLD:
            angle = ANGULAR_MOTION_THRESHOLD / dt
        if angle < 0.001:
            f = 0.5 * dt - dt * dt * dt * 0.020833333333 * angle * angle
        else:
            f = math.sin(0.5 * angle * dt) / angle
        ax, ay, az, aw = ox * f, oy * f, oz * f, math.cos(0.5 * angle * dt)
        nx = aw * qx + ax * qw + ay * qz - az * qy
        ny = aw * qy + ay * qw + az * qx - ax * qz
        nz = aw * qz + az * qw + ax * qy - ay * qx
        nw = aw * qw - ax * qx - ay * qy - az * qz
        inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
        qx, qy, qz, qw = nx * inv, ny * inv, nz * inv, nw * inv
        positions[k + 1, 0], positions[k + 1, 1], positions[k + 1, 2] = px, py, pz
    body[0], body[1], body[2] = px, py, pz
    body[3], body[4], body[5], body[6] = qx, qy, qz, qw
    body[7], body[8], body[9] = vx, vy, vz
    body[10], body[11], body[12] = ox, oy, oz


class DroneIntegrator:
    """Flies a :class:`sim.quadrotor.Quadrotor` in velocity mode with :func:`_fly`.

    The integrator holds the body state while it flies: PyBullet is neither read nor
    stepped between :meth:`load` and the caller's write-back of :attr:`body`.

    Parameters
    ----------
    params : QuadrotorParams
    gains : ControllerGains
    dt : float
        Physics step, seconds.
    """

    def __init__(self, params: QuadrotorParams, gains: ControllerGains, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise InvalidValue(f"DroneIntegrator dt must be > 0 s, got {dt!r}")
        ratio = dt / params.motor_tau_s
        inf = math.inf
        self._scalars = np.array([
            params.mass_kg, dt, math.exp(-ratio), (1.0 - math.exp(-ratio)) / ratio,
            (1.0 - math.exp(-2.0 * ratio)) / (2.0 * ratio), math.tan(gains.max_tilt_rad),
            inf if gains.max_speed_xy_mps is None else gains.max_speed_xy_mps,
            inf if gains.max_accel_xy_mps2 is None else gains.max_accel_xy_mps2,
            params.omega_min_rad_s**2, params.omega_max_rad_s**2, gains.max_accel_down,
            gains.max_accel_up, gains.max_yaw_lead_rad])
        self._axes = np.array([
            params.inertia_kg_m2, [-c for c in params.drag_coeff], gains.velocity_p,
            gains.velocity_i, gains.velocity_i_limit, [-k for k in gains.attitude_p],
            gains.max_rates, gains.rate_p, gains.rate_i, gains.rate_i_limit], dtype=np.float64)
        self._alloc = params.allocation_matrix()
        self._alloc_inv = np.linalg.inv(self._alloc)
        self._body = np.zeros(13)
        self._motors = np.zeros(4)
        self._control = np.zeros(8)
        self._setpoint = np.zeros(4)

    def load(self, drone: Quadrotor) -> None:
        """Take ``drone``'s body state and rotor speeds from PyBullet.

        The controller starts as :meth:`sim.control.VelocityController.reset` leaves it
        (integrators cleared, not saturated), aiming at the drone's current heading.
        """
        position, quaternion, velocity, angular = drone.body_state()
        self._body[:] = (*position, *quaternion, *velocity, *angular)
        self._motors[:] = drone.motor_speeds
        self._control[:] = 0.0
        rows = rotation_rows(quaternion)
        self._control[6] = math.atan2(rows[1][0], rows[0][0])

    def fly(self, setpoint: VelocitySetpoint, winds: np.ndarray) -> np.ndarray:
        """Fly ``setpoint`` for ``len(winds)`` steps; return positions before each and after.

        Parameters
        ----------
        setpoint : VelocitySetpoint
            Body-yaw frame velocity (m/s) and NED yaw rate (rad/s), as the drone's.
        winds : (n, 3) float
            Air velocity at the drone in each step, world ENU, m/s
            (:meth:`sim.wind.WindModel.steps`).

        Returns
        -------
        (n + 1, 3) float64
            Centre of mass before each step and after the last, ENU metres.
        """
        self._setpoint[:] = (setpoint.vx_forward, setpoint.vy_right, setpoint.vz_down,
                             setpoint.yaw_rate)
        positions = np.empty((len(winds) + 1, 3))
        _fly(len(winds), self._scalars, self._axes, self._alloc, self._alloc_inv,
             self._setpoint, np.ascontiguousarray(winds, dtype=np.float64), self._body,
             self._motors, self._control, positions)
        return positions

    @property
    def body(self) -> np.ndarray:
        """Position (3), quaternion (4), velocity (3), world angular velocity (3): (13,) copy."""
        return self._body.copy()

    @property
    def motor_speeds(self) -> np.ndarray:
        """Rotor speeds, rad/s, (4,) copy."""
        return self._motors.copy()
