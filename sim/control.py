"""Cascaded velocity controller of the simulated quadrotor.

Frames and signs
----------------
World frame ``W``
    PyBullet axes: x east, y north, z up (ENU), metres.
Body frame ``B``
    The drone's PyBullet link frame: x forward, y left, z up (FLU). ``R`` maps
    body coordinates to world coordinates (``v_W = R @ v_B``).
Body-yaw frame (the setpoint frame)
    x forward (the heading, horizontal), y right, z down: the frame that MAVLink
    ``SET_POSITION_TARGET_LOCAL_NED`` with ``MAV_FRAME_BODY_NED`` (8) means in PX4,
    i.e. NED rotated by the current heading only. With heading ``psi`` (ENU yaw,
    counter-clockwise from east, ``psi = atan2(R[1, 0], R[0, 0])``)::

        forward = ( cos psi,  sin psi, 0)   (world ENU)
        right   = ( sin psi, -cos psi, 0)
        down    = ( 0,        0,      -1)
        v_W = vx_forward * forward + vy_right * right + vz_down * down

Yaw rate
    ``yaw_rate`` is the NED yaw rate: positive turns clockwise seen from above
    (towards the right), so ``d psi / dt = -yaw_rate``.

The setpoint is re-rotated by the current heading at every control step, which is
what PX4 does with a BODY_NED velocity setpoint streamed at the control rate.

Cascade (all loops at the physics rate)
---------------------------------------
1. Velocity PI (world frame) -> commanded acceleration, limited vertically to
   ``[-max_accel_down, max_accel_up]`` and horizontally to the tilt limit
   ``|a_xy| <= (g + a_z) tan(max_tilt)`` (and to ``max_accel_xy_mps2`` if set); the
   integrator stops when the output saturates in the direction of the error
   (conditional integration) and is clamped to ``velocity_i_limit``. Before that, the
   horizontal part of the setpoint is scaled down to ``max_speed_xy_mps`` if set, as
   an autopilot caps a velocity setpoint at its own speed limit.
2. Thrust vector ``f = m (a + g e_z)``: desired body z is ``f / |f|``, collective
   thrust is ``f . (R e_z)``; desired heading is the integral of the yaw rate,
   kept within ``max_yaw_lead`` of the actual heading.
3. Attitude P on the geometric error ``e_R = vee(R_d^T R - R^T R_d) / 2`` (Lee,
   Leok and McClamroch, CDC 2010) plus the yaw-rate feed-forward -> body-rate
   setpoint, limited to ``max_rates``.
4. Body-rate PI -> angular acceleration -> torque ``I alpha + w x I w``.
5. Mixer: rotor speeds squared from the allocation matrix, yaw torque reduced
   first when a rotor would leave ``[omega_min, omega_max]``, then clipped; the
   rate integrator is frozen while the mixer saturates.

Setpoint semantics match MAVLink ``type_mask`` :data:`MAVLINK_TYPE_MASK` (1479:
ignore position, acceleration and yaw; use velocity and yaw rate).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from adtrack.fields import check_argument, check_fields, spec

if TYPE_CHECKING:
    from sim.quadrotor import QuadrotorParams

#: Standard gravity, m/s^2 (PyBullet's gravity is set to the same value).
GRAVITY = 9.80665

#: MAVLink SET_POSITION_TARGET_LOCAL_NED type_mask for velocity + yaw rate.
MAVLINK_TYPE_MASK = 1479

#: MAVLink MAV_FRAME_BODY_NED.
MAVLINK_FRAME_BODY_NED = 8


@dataclass(frozen=True)
class VelocitySetpoint:
    """Velocity and yaw-rate setpoint in the body-yaw frame (forward, right, down).

    Parameters
    ----------
    vx_forward : float
        Speed along the heading, m/s (MAVLink ``vx``).
    vy_right : float
        Speed to the right of the heading, m/s (MAVLink ``vy``).
    vz_down : float
        Vertical speed, positive descending, m/s (MAVLink ``vz``).
    yaw_rate : float
        Heading rate, rad/s, positive clockwise seen from above (MAVLink ``yaw_rate``).
    """

    vx_forward: float = 0.0
    vy_right: float = 0.0
    vz_down: float = 0.0
    yaw_rate: float = 0.0

    def __post_init__(self) -> None:
        # A per-frame value, not a config: its fields carry no spec (check_fields).
        for name, unit in (("vx_forward", "m/s"), ("vy_right", "m/s"), ("vz_down", "m/s"),
                           ("yaw_rate", "rad/s")):
            value = getattr(self, name)
            if type(value) is not float or not math.isfinite(value):  # floats pass as they are
                object.__setattr__(self, name, check_argument(value, f"VelocitySetpoint.{name}",
                                                              unit=unit))

    @classmethod
    def from_world(cls, velocity_enu: object, yaw_enu: float, yaw_rate: float = 0.0
                   ) -> VelocitySetpoint:
        """The setpoint whose :meth:`world_velocity` at heading ``yaw_enu`` is ``velocity_enu``.

        Parameters
        ----------
        velocity_enu : (3,) float
            Wanted velocity, world ENU, m/s.
        yaw_enu : float
            Current heading, radians counter-clockwise from east.
        yaw_rate : float
            NED yaw rate, rad/s (clockwise positive).
        """
        v = np.asarray(velocity_enu, dtype=float)
        c, s = math.cos(yaw_enu), math.sin(yaw_enu)
        return cls(float(v[0] * c + v[1] * s), float(v[0] * s - v[1] * c), float(-v[2]),
                   yaw_rate)

    def world_velocity(self, yaw_enu: float) -> np.ndarray:
        """Return the velocity in the world frame (ENU), (3,) float64, m/s.

        Parameters
        ----------
        yaw_enu : float
            Current heading, radians counter-clockwise from east.
        """
        c, s = math.cos(yaw_enu), math.sin(yaw_enu)
        return np.array(
            [
                self.vx_forward * c + self.vy_right * s,
                self.vx_forward * s - self.vy_right * c,
                -self.vz_down,
            ]
        )


@dataclass(frozen=True)
class ControllerGains:
    """Gains and limits of the cascaded controller (SI units, per-axis where noted)."""

    velocity_p: tuple[float, float, float] = spec((2.4, 2.4, 4.0), "Velocity P gains (east, "
                                                  "north, up).", unit="1/s", low=0.0)
    velocity_i: tuple[float, float, float] = spec((0.4, 0.4, 1.0), "Velocity I gains.",
                                                  unit="1/s^2", low=0.0)
    velocity_i_limit: tuple[float, float, float] = spec(
        (3.0, 3.0, 4.0), "Clamp of the velocity integrator output.", unit="m/s^2", low=0.0)
    max_tilt_rad: float = spec(0.6, "Tilt limit.", unit="rad", low=0.0, high=math.pi / 2,
                               low_open=True, high_open=True)
    max_accel_up: float = spec(6.0, "Upward acceleration limit.", unit="m/s^2", low=0.0,
                               low_open=True)
    max_accel_down: float = spec(6.0, "Downward acceleration limit (below g).", unit="m/s^2",
                                 low=0.0, high=GRAVITY, low_open=True, high_open=True)
    attitude_p: tuple[float, float, float] = spec(
        (8.0, 8.0, 4.0), "Attitude P gains (roll, pitch, yaw about body FLU axes).", unit="1/s",
        low=0.0)
    max_rates: tuple[float, float, float] = spec((3.5, 3.5, 2.0), "Body-rate setpoint limits.",
                                                 unit="rad/s", low=0.0)
    max_yaw_lead_rad: float = spec(0.5, "Largest allowed lead of the desired heading over the "
                                   "actual one.", unit="rad", low=0.0, low_open=True)
    rate_p: tuple[float, float, float] = spec((22.0, 22.0, 10.0), "Body-rate P gains.",
                                              unit="1/s", low=0.0)
    rate_i: tuple[float, float, float] = spec((5.0, 5.0, 2.0), "Body-rate I gains.",
                                              unit="1/s^2", low=0.0)
    rate_i_limit: tuple[float, float, float] = spec(
        (20.0, 20.0, 10.0), "Clamp of the rate integrator output.", unit="rad/s^2", low=0.0)
    max_speed_xy_mps: float | None = spec(
        None, "Horizontal speed limit of the autopilot (ArduCopter WPNAV_SPEED, PX4 "
        "MPC_XY_VEL_MAX): a faster setpoint is flown at this speed in its direction; None: "
        "no limit.", unit="m/s", low=0.0, low_open=True)
    max_accel_xy_mps2: float | None = spec(
        None, "Horizontal acceleration limit (WPNAV_ACCEL, MPC_ACC_HOR), on top of the tilt "
        "limit; None: the tilt limit only.", unit="m/s^2", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

    def limited(self, speed_mps: float | None = None, accel_mps2: float | None = None,
                lean_rad: float | None = None) -> ControllerGains:
        """These gains with a vehicle's limits: each the smaller of its own and the given one.

        Parameters
        ----------
        speed_mps, accel_mps2 : float or None
            Horizontal speed (m/s) and acceleration (m/s^2) limits; None keeps this one.
        lean_rad : float or None
            Tilt limit, radians; None keeps ``max_tilt_rad``.
        """
        def tighter(own: float | None, given: float | None) -> float | None:
            return own if given is None else given if own is None else min(own, given)

        return replace(self, max_speed_xy_mps=tighter(self.max_speed_xy_mps, speed_mps),
                       max_accel_xy_mps2=tighter(self.max_accel_xy_mps2, accel_mps2),
                       max_tilt_rad=self.max_tilt_rad if lean_rad is None
                       else min(self.max_tilt_rad, lean_rad))


@dataclass(frozen=True)
class PursuitGains:
    """Gains of :func:`pursuit_setpoint`, the oracle follower used for scripted runs."""

    standoff_m: float = spec(15.0, "Horizontal distance to keep from the target.", unit="m",
                             low=0.0)
    height_m: float = spec(12.0, "Height above the target's reference point.", unit="m",
                           low=0.0, low_open=True)
    position_gain: float = spec(0.8, "Gain on the position error.", unit="1/s", low=0.0,
                                low_open=True)
    yaw_gain: float = spec(2.0, "Gain on the bearing error.", unit="1/s", low=0.0,
                           low_open=True)
    max_speed_mps: float = spec(15.0, "Largest commanded speed.", unit="m/s", low=0.0,
                                low_open=True)
    max_yaw_rate: float = spec(1.5, "Largest commanded yaw rate.", unit="rad/s", low=0.0,
                               low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)


def pursuit_setpoint(position: np.ndarray, rotation: np.ndarray, target_position: np.ndarray,
                     target_velocity: np.ndarray,
                     gains: PursuitGains = PursuitGains()) -> VelocitySetpoint:
    """Velocity setpoint that keeps the drone ``standoff_m`` behind a target, facing it.

    The drone aims for the point ``standoff_m`` behind the target along the target's
    horizontal velocity (along the line of sight when the target is nearly still),
    ``height_m`` above it, with the target's velocity as feed-forward plus
    ``position_gain`` times the position error (speed limited); it yaws towards the
    target at ``yaw_gain`` times the bearing error plus the line-of-sight rate.
    Aiming behind along the track keeps the aim point on the road a car just left,
    which cuts fewer corners than following the line of sight; there is no
    obstacle avoidance.

    Parameters
    ----------
    position : (3,) float
        Drone position, world ENU, metres.
    rotation : (3, 3) float
        Drone body FLU to world rotation (:attr:`sim.quadrotor.QuadState.rotation`).
    target_position, target_velocity : (3,) float
        Target reference point (metres) and velocity (m/s), world ENU.
    gains : PursuitGains
        Standoff, height, gains and limits.
    """
    pos = np.asarray(position, dtype=float)
    tgt = np.asarray(target_position, dtype=float)
    vel = np.asarray(target_velocity, dtype=float)
    sight = tgt[:2] - pos[:2]
    track = vel[:2] if math.hypot(vel[0], vel[1]) > 0.5 else sight
    norm = math.hypot(track[0], track[1])
    behind = track / norm if norm > 1e-6 else np.array([rotation[0, 0], rotation[1, 0]])
    goal = np.array([*(tgt[:2] - gains.standoff_m * behind), tgt[2] + gains.height_m])
    command = vel + gains.position_gain * (goal - pos)
    speed = float(np.linalg.norm(command))
    if speed > gains.max_speed_mps:
        command *= gains.max_speed_mps / speed
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    dist2 = float(sight @ sight)
    bearing = math.atan2(sight[1], sight[0]) if dist2 > 1e-12 else yaw
    # Feed-forward: the line of sight turns at (sight x relative velocity) / |sight|^2,
    # with the commanded velocity standing in for the drone's.
    rel = vel[:2] - command[:2]
    turning = (sight[0] * rel[1] - sight[1] * rel[0]) / dist2 if dist2 > 1.0 else 0.0
    yaw_rate_enu = turning + gains.yaw_gain * _wrap(bearing - yaw)
    yaw_rate_enu = min(max(yaw_rate_enu, -gains.max_yaw_rate), gains.max_yaw_rate)
    return VelocitySetpoint.from_world(command, yaw, -yaw_rate_enu)


Vec3 = tuple[float, float, float]


def _cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """``a x b`` of two 3-vectors as a tuple of floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    """``a . b`` of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to ``[low, high]`` (``np.clip`` of one float)."""
    return min(max(value, low), high)


def attitude_axes(
    thrust_direction: Sequence[float] | np.ndarray, yaw_enu: float
) -> tuple[Vec3, Vec3, Vec3]:
    """Body x, y, z axes (world ENU unit vectors) of :func:`attitude_from_thrust`, as tuples."""
    tx, ty, tz = thrust_direction
    norm = math.sqrt(tx * tx + ty * ty + tz * tz)
    b3 = (tx / norm, ty / norm, tz / norm)
    b2 = _cross(b3, (math.cos(yaw_enu), math.sin(yaw_enu), 0.0))
    norm = math.sqrt(_dot(b2, b2))
    b2 = (b2[0] / norm, b2[1] / norm, b2[2] / norm)
    return _cross(b2, b3), b2, b3


def attitude_from_thrust(thrust_direction: np.ndarray, yaw_enu: float) -> np.ndarray:
    """Body FLU -> world ENU rotation whose z axis is ``thrust_direction`` and heading ``yaw_enu``.

    Parameters
    ----------
    thrust_direction : (3,) float
        Desired body z axis (any positive length), world ENU.
    yaw_enu : float
        Heading, radians counter-clockwise from east: body x is the unit vector in the
        plane of ``(cos yaw, sin yaw, 0)`` and the body z axis, orthogonal to body z.

    Returns
    -------
    (3, 3) float64
        Columns are body x, y, z in world coordinates.
    """
    b1, b2, b3 = attitude_axes(thrust_direction, yaw_enu)
    return np.array([[b1[0], b2[0], b3[0]], [b1[1], b2[1], b3[1]], [b1[2], b2[2], b3[2]]])


def _wrap(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class VelocityController:
    """Velocity -> attitude/thrust -> body rates -> rotor speeds (see module docstring).

    Parameters
    ----------
    gains : ControllerGains
        Gains and limits.
    params : QuadrotorParams
        Vehicle parameters (mass, inertia, allocation, rotor speed limits).
    dt : float
        Control period, seconds (the physics step).

    Notes
    -----
    One step works on a handful of 3-vectors, so it is written in float arithmetic
    (tuples) rather than numpy, whose per-call overhead would dominate.
    """

    def __init__(self, gains: ControllerGains, params: QuadrotorParams, dt: float) -> None:
        self.gains = gains
        self.params = params
        self.dt = check_argument(dt, "VelocityController.dt", unit="s", low=0.0, low_open=True)
        self._kv = tuple(gains.velocity_p)
        self._kvi = tuple(gains.velocity_i)
        self._vi_lim = tuple(gains.velocity_i_limit)
        self._katt = tuple(-k for k in gains.attitude_p)
        self._rate_lim = tuple(gains.max_rates)
        self._kw = tuple(gains.rate_p)
        self._kwi = tuple(gains.rate_i)
        self._wi_lim = tuple(gains.rate_i_limit)
        self._tan_tilt = math.tan(gains.max_tilt_rad)
        self._max_speed_xy = math.inf if gains.max_speed_xy_mps is None else gains.max_speed_xy_mps
        self._max_accel_xy = math.inf if gains.max_accel_xy_mps2 is None else \
            gains.max_accel_xy_mps2
        self._inertia = tuple(params.inertia_kg_m2)
        self._alloc_inv = tuple(tuple(row) for row in np.linalg.inv(params.allocation_matrix())
                                .tolist())
        self._w2_min = params.omega_min_rad_s**2
        self._w2_max = params.omega_max_rad_s**2
        self.reset(0.0)

    def reset(self, yaw_enu: float) -> None:
        """Clear the integrators and set the desired heading to ``yaw_enu`` (radians)."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._rate_int = [0.0, 0.0, 0.0]
        self._yaw_des = float(yaw_enu)
        self._mixer_saturated = False
        self.last_thrust_n = self.params.mass_kg * GRAVITY
        self.last_rate_setpoint = np.zeros(3)

    def _acceleration(self, error: Vec3) -> list[float]:
        """Velocity PI with limits and conditional integration; returns [ax, ay, az] m/s^2."""
        g = self.gains
        kv, kvi, vel_int, lim = self._kv, self._kvi, self._vel_int, self._vi_lim
        raw = [kv[i] * error[i] + vel_int[i] for i in range(3)]
        accel = raw.copy()
        accel[2] = _clamp(raw[2], -g.max_accel_down, g.max_accel_up)
        limit = min((GRAVITY + accel[2]) * self._tan_tilt, self._max_accel_xy)
        norm_xy = math.hypot(raw[0], raw[1])
        if norm_xy > limit:
            shrink = limit / norm_xy
            accel[0] *= shrink
            accel[1] *= shrink
        excess = [raw[i] - accel[i] for i in range(3)]
        grow = [kvi[i] * error[i] * self.dt for i in range(3)]
        # Integrate an axis group only when it is unsaturated or the error unwinds it.
        if norm_xy <= limit or excess[0] * error[0] + excess[1] * error[1] < 0.0:
            vel_int[0] += grow[0]
            vel_int[1] += grow[1]
        if excess[2] == 0.0 or excess[2] * error[2] < 0.0:
            vel_int[2] += grow[2]
        for i in range(3):
            vel_int[i] = _clamp(vel_int[i], -lim[i], lim[i])
        return accel

    def _mix(self, thrust: float, torque: Vec3) -> list[float]:
        """Rotor speeds (4,) rad/s for a wrench, reducing yaw torque first on saturation."""
        tx, ty, tz = torque
        base = [a[0] * thrust + a[1] * tx + a[2] * ty for a in self._alloc_inv]
        yaw = [a[3] * tz for a in self._alloc_inv]
        w2 = [b + y for b, y in zip(base, yaw, strict=True)]
        lo, hi = self._w2_min, self._w2_max
        saturated = not all(lo <= w <= hi for w in w2)
        if saturated and all(lo <= b <= hi for b in base):
            scale = 1.0
            for b, y in zip(base, yaw, strict=True):
                if b + y > hi:
                    scale = min(scale, (hi - b) / y)
                elif b + y < lo:
                    scale = min(scale, (lo - b) / y)
            w2 = [b + scale * y for b, y in zip(base, yaw, strict=True)]
        self._mixer_saturated = saturated
        return [math.sqrt(_clamp(w, lo, hi)) for w in w2]

    def update(
        self,
        setpoint: VelocitySetpoint,
        velocity: Sequence[float],
        rotation: np.ndarray | Sequence[Sequence[float]],
        body_rates_flu: Sequence[float],
    ) -> np.ndarray:
        """Run one control step and return rotor speed commands.

        Parameters
        ----------
        setpoint : VelocitySetpoint
            Body-yaw frame velocity (forward, right, down) and NED yaw rate.
        velocity : (3,) float
            Velocity of the centre of mass in the world frame (ENU), m/s.
        rotation : (3, 3) float
            Body (FLU) to world (ENU) rotation matrix (an array or its rows).
        body_rates_flu : (3,) float
            Angular velocity in body FLU axes, rad/s.

        Returns
        -------
        (4,) float64
            Commanded rotor speeds, rad/s, in ``[omega_min, omega_max]`` (rotor order of
            :class:`sim.quadrotor.QuadrotorParams`).
        """
        R = rotation.tolist() if isinstance(rotation, np.ndarray) else rotation
        w = body_rates_flu.tolist() if isinstance(body_rates_flu, np.ndarray) else body_rates_flu
        m = self.params.mass_kg
        yaw = math.atan2(R[1][0], R[0][0])
        c, s = math.cos(yaw), math.sin(yaw)
        sp = setpoint
        east, north = sp.vx_forward * c + sp.vy_right * s, sp.vx_forward * s - sp.vy_right * c
        speed_xy = math.hypot(east, north)
        if speed_xy > self._max_speed_xy:
            east, north = (v * self._max_speed_xy / speed_xy for v in (east, north))
        wanted = (east, north, -sp.vz_down)
        accel = self._acceleration((wanted[0] - velocity[0], wanted[1] - velocity[1],
                                    wanted[2] - velocity[2]))
        f = (m * accel[0], m * accel[1], m * accel[2] + m * GRAVITY)

        yaw_rate_enu = -setpoint.yaw_rate
        lead = _wrap(self._yaw_des + yaw_rate_enu * self.dt - yaw)
        lead = _clamp(lead, -self.gains.max_yaw_lead_rad, self.gains.max_yaw_lead_rad)
        self._yaw_des = _wrap(yaw + lead)
        d = attitude_axes(f, self._yaw_des)  # columns of R_d

        r = tuple(zip(*R, strict=True))  # columns of R
        thrust = _dot(f, r[2])
        # e_R = vee(R_d^T R - R^T R_d) / 2, with (R_d^T R)_ij = d_i . r_j.
        e_R = (0.5 * (_dot(d[2], r[1]) - _dot(r[2], d[1])),
               0.5 * (_dot(d[0], r[2]) - _dot(r[0], d[2])),
               0.5 * (_dot(d[1], r[0]) - _dot(r[1], d[0])))
        rate_sp = [_clamp(self._katt[i] * e_R[i] + R[2][i] * yaw_rate_enu,
                          -self._rate_lim[i], self._rate_lim[i]) for i in range(3)]

        rate_err = [rate_sp[i] - w[i] for i in range(3)]
        rate_int = self._rate_int
        if not self._mixer_saturated:
            for i in range(3):
                rate_int[i] = _clamp(rate_int[i] + self._kwi[i] * rate_err[i] * self.dt,
                                     -self._wi_lim[i], self._wi_lim[i])
        inertia = self._inertia
        alpha = [self._kw[i] * rate_err[i] + rate_int[i] for i in range(3)]
        gyro = _cross(w, [inertia[i] * w[i] for i in range(3)])
        torque = (inertia[0] * alpha[0] + gyro[0], inertia[1] * alpha[1] + gyro[1],
                  inertia[2] * alpha[2] + gyro[2])
        self.last_thrust_n = thrust
        self.last_rate_setpoint = np.array(rate_sp)
        return np.array(self._mix(thrust, torque))
