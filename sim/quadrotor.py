"""Quadrotor rigid body: rotor model, air drag and wind, integrated by PyBullet.

Frames (see also :mod:`sim.control`)
------------------------------------
* World ``W``: PyBullet axes x east, y north, z up (ENU). NED coordinates of a
  world vector ``(e, n, u)`` are ``(n, e, -u)`` (:func:`enu_to_ned`).
* Body ``B``: the PyBullet link frame, x forward, y left, z up (FLU). The
  aerospace body frame FRD has axes ``(x, -y, -z)`` of FLU.
* PyBullet quaternions are ``(x, y, z, w)`` and rotate body FLU into world ENU.
* :attr:`QuadState.euler` is the aerospace ZYX triple of the FRD body in NED:
  roll positive right wing down, pitch positive nose up, yaw the heading
  clockwise from north. ENU yaw ``psi_enu`` (counter-clockwise from east) and NED
  yaw are related by ``yaw_ned = pi/2 - psi_enu``.
* :attr:`QuadState.body_rates` are FRD rates ``(p, q, r)``; ``r > 0`` turns
  clockwise seen from above, the sign of :attr:`VelocitySetpoint.yaw_rate`.

Rotor model
-----------
X configuration, arm length ``L`` at 45 degrees, PX4 "quad X" numbering, FLU
positions and spin (seen from above)::

    0 front-right (+a, -a)  CCW        2 front-left (+a, +a)  CW
    1 rear-left   (-a, +a)  CCW        3 rear-right (-a, -a)  CW      a = L / sqrt(2)

Rotor ``i`` at speed ``w_i`` (rad/s) gives thrust ``k_f w_i^2`` along body +z and
reaction torque ``-s_i k_m w_i^2`` about body +z (``s_i = +1`` for CCW), so the
body wrench in FLU is::

    T     = sum k_f w_i^2
    tau_x = sum  y_i k_f w_i^2
    tau_y = sum -x_i k_f w_i^2
    tau_z = sum -s_i k_m w_i^2

Motors follow their command with a first-order lag ``tau``, integrated exactly
over a step (``w(t) = w_cmd + (w0 - w_cmd) exp(-t / tau)``), and the wrench
applied during the step uses the exact step mean of ``w(t)^2``, so the impulse of
the rotor forces matches the continuous model whatever the step; commands are
limited to ``[omega_min, omega_max]`` (0 when thrust is cut). Air drag is quadratic in the
air-relative velocity in body axes, ``F_B = -c * |v_B| * v_B`` (per axis), with
``v = v_drone - v_wind``. Rotor gyroscopic and blade-flapping effects are not
modelled. Forces and torques are applied every step in WORLD_FRAME at the centre
of mass; PyBullet adds gravity (-g z) and integrates; its default linear and
angular damping are switched off so that drag comes only from this model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from adtrack.fields import check_argument, check_fields, invalid, spec
from sim import assets
from sim.control import GRAVITY, ControllerGains, VelocityController, VelocitySetpoint

#: Rotor spin directions seen from above, +1 counter-clockwise, in rotor order.
ROTOR_SPIN = np.array([1.0, 1.0, -1.0, -1.0])
#: Rotor position directions (FLU, unit arm) in rotor order.
ROTOR_DIRECTIONS = np.array([[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0], [-1.0, -1.0]]) / math.sqrt(2)

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(vector: object) -> np.ndarray:
    """World ENU vector(s) (..., 3) to NED (north, east, down)."""
    return np.asarray(vector, dtype=float) @ _ENU_TO_NED.T


def ned_to_enu(vector: object) -> np.ndarray:
    """NED vector(s) (..., 3) to world ENU (the map is its own inverse)."""
    return np.asarray(vector, dtype=float) @ _ENU_TO_NED.T


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """NED heading (clockwise from north) to ENU yaw (counter-clockwise from east), radians."""
    return (math.pi / 2 - yaw_ned + math.pi) % (2 * math.pi) - math.pi


def rotation_rows(
    quaternion: Sequence[float] | np.ndarray,
) -> tuple[tuple[float, float, float], ...]:
    """Rows of the (3, 3) rotation matrix of a PyBullet quaternion ``(x, y, z, w)``, as tuples."""
    x, y, z, w = quaternion
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def rotation_from_quaternion(quaternion: Sequence[float] | np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a PyBullet quaternion ``(x, y, z, w)``."""
    return np.array(rotation_rows(quaternion))


def quaternion_from_rotation(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet quaternion ``(x, y, z, w)`` (w >= 0) of a (3, 3) rotation matrix."""
    r = rotation
    w = 0.5 * math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2]))
    x = 0.5 * math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2]))
    y = 0.5 * math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2]))
    z = 0.5 * math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2]))
    x = math.copysign(x, r[2, 1] - r[1, 2])
    y = math.copysign(y, r[0, 2] - r[2, 0])
    z = math.copysign(z, r[1, 0] - r[0, 1])
    return (x, y, z, w)


def euler_ned_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Aerospace ZYX (roll, pitch, yaw) of the FRD body in NED from an FLU->ENU rotation."""
    r = _ENU_TO_NED @ rotation @ _FLU_TO_FRD
    return np.array(
        [
            math.atan2(r[2, 1], r[2, 2]),
            -math.asin(max(-1.0, min(1.0, r[2, 0]))),
            math.atan2(r[1, 0], r[0, 0]),
        ]
    )


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of the quadrotor (SI units).

    The defaults describe a 1.2 kg, 0.25 m arm (about 500 mm motor-to-motor) quad
    with 10-inch propellers: 0.6 kg core (battery, electronics) and four 0.1 kg motors
    at the arm ends give ``Ixx = Iyy ~ 4 * 0.1 * (0.25 / sqrt 2)^2 + core ~ 0.014`` and
    ``Izz ~ 0.026`` kg m^2; a 10x4.5 propeller (C_T ~ 0.1, D = 0.254 m) gives
    ``k_f = C_T rho D^4 / (4 pi^2) ~ 1.3e-5`` N s^2, hover at ~480 rad/s (4.6 krpm),
    and ``k_m / k_f ~ 0.015`` m; ``omega_max`` 800 rad/s gives a thrust-to-weight of
    2.8; a motor time constant of 30 ms is typical for this size. Drag coefficients
    ``c = rho C_d A / 2`` use ~0.04 m^2 frontal and ~0.09 m^2 top area.
    """

    mass_kg: float = spec(1.2, "Total mass.", unit="kg", low=0.0, low_open=True)
    arm_length_m: float = spec(0.25, "Centre to rotor axis.", unit="m", low=0.0, low_open=True)
    inertia_kg_m2: tuple[float, float, float] = spec(
        (0.014, 0.014, 0.026), "Principal moments about body x, y, z.", unit="kg m^2", low=0.0,
        low_open=True)
    k_f: float = spec(1.3e-5, "Thrust coefficient.", unit="N / (rad/s)^2", low=0.0,
                      low_open=True)
    k_m: float = spec(2.0e-7, "Drag-torque coefficient.", unit="N m / (rad/s)^2", low=0.0,
                      low_open=True)
    motor_tau_s: float = spec(0.03, "First-order motor time constant.", unit="s", low=0.0,
                              low_open=True)
    omega_min_rad_s: float = spec(80.0, "Idle rotor speed while armed (below "
                                  "omega_max_rad_s).", unit="rad/s", low=0.0)
    omega_max_rad_s: float = spec(800.0, "Full-throttle rotor speed.", unit="rad/s", low=0.0,
                                  low_open=True)
    drag_coeff: tuple[float, float, float] = spec(
        (0.025, 0.025, 0.06), "Quadratic drag coefficients along body x, y, z.",
        unit="N / (m/s)^2", low=0.0)
    half_extents_m: tuple[float, float, float] = spec(
        (0.22, 0.22, 0.05), "Collision box half sizes.", unit="m", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.omega_min_rad_s >= self.omega_max_rad_s:
            invalid(self, "omega_min_rad_s", f"below omega_max_rad_s ({self.omega_max_rad_s:g})")
        hover = self.hover_omega_rad_s
        if not self.omega_min_rad_s < hover < self.omega_max_rad_s:
            invalid(self, "mass_kg", f"such that the hover rotor speed sqrt(m g / (4 k_f)) "
                    f"({hover:.1f} rad/s with k_f={self.k_f:g}) lies inside (omega_min_rad_s, "
                    f"omega_max_rad_s) = ({self.omega_min_rad_s:g}, {self.omega_max_rad_s:g})")

    @property
    def hover_omega_rad_s(self) -> float:
        """Rotor speed at which the four rotors carry the weight, rad/s."""
        return math.sqrt(self.mass_kg * GRAVITY / (4.0 * self.k_f))

    def rotor_positions(self) -> np.ndarray:
        """Rotor hub positions in body FLU, (4, 2) metres (x, y), rotor order."""
        return ROTOR_DIRECTIONS * self.arm_length_m

    def allocation_matrix(self) -> np.ndarray:
        """(4, 4) map from squared rotor speeds to ``(T, tau_x, tau_y, tau_z)`` (FLU)."""
        xy = self.rotor_positions()
        return np.vstack(
            [
                np.full(4, self.k_f),
                xy[:, 1] * self.k_f,
                -xy[:, 0] * self.k_f,
                -ROTOR_SPIN * self.k_m,
            ]
        )


@dataclass(frozen=True)
class QuadState:
    """Snapshot of the quadrotor.

    Attributes
    ----------
    position : (3,) float64
        Centre of mass, world ENU, metres.
    velocity : (3,) float64
        Velocity of the centre of mass, world ENU, m/s.
    quaternion : (4,) float64
        PyBullet ``(x, y, z, w)``, body FLU to world ENU.
    euler : (3,) float64
        (roll, pitch, yaw) aerospace ZYX of FRD in NED, radians (see module docstring).
    body_rates : (3,) float64
        (p, q, r) about FRD axes, rad/s.
    rotation : (3, 3) float64
        Body FLU to world ENU rotation matrix.
    motor_speeds : (4,) float64
        Rotor speeds, rad/s, rotor order.
    """

    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    euler: np.ndarray
    body_rates: np.ndarray
    rotation: np.ndarray
    motor_speeds: np.ndarray


def drone_mesh(arm_length_m: float, palette: assets.Palette,
               body_colour: assets.Colour = (0.04, 0.04, 0.045)) -> assets.Mesh:
    """Quad-X drone in body FLU centred on its centre of mass: core, arms, motors, rotor discs.

    Sizes scale with ``arm_length_m`` (the default quad: 0.25 m arms, 10-inch discs).
    """
    k = arm_length_m / 0.25
    body = palette.uv(body_colour)
    grey = palette.uv((0.25, 0.25, 0.27))
    prop = palette.uv((0.1, 0.1, 0.1))
    parts = [assets.box_mesh((0.09 * k, 0.07 * k, 0.035 * k), body)]
    for x, y in ROTOR_DIRECTIONS * arm_length_m:
        arm = assets.box_mesh((arm_length_m / 2, 0.012 * k, 0.01 * k), grey)
        parts.append(arm.transformed((x / 2, y / 2, 0.0), assets.rotation_z(math.atan2(y, x))))
        motor = assets.cylinder_mesh(0.018 * k, 0.04 * k, body, segments=8)
        parts.append(motor.transformed((x, y, 0.0)))
        disc = assets.cylinder_mesh(0.127 * k, 0.004, prop, segments=12)
        parts.append(disc.transformed((x, y, 0.045 * k)))
    return assets.Mesh.concat(parts)


class Quadrotor:
    """The chasing drone: a dynamic PyBullet body driven by four modelled rotors.

    Parameters
    ----------
    client : int
        PyBullet physics client id.
    params : QuadrotorParams
        Vehicle parameters.
    gains : ControllerGains
        Gains of the built-in velocity controller.
    dt : float
        Physics step, seconds.
    builder : sim.assets.AssetBuilder
        Loads the body mesh; its colours go into ``builder.palette``, whose texture the
        world applies once every palette body exists.

    Notes
    -----
    Modes: ``"velocity"`` (the cascaded controller tracks the last
    :class:`VelocitySetpoint`), ``"motors"`` (open-loop rotor speed commands) and
    ``"off"`` (thrust cut: rotors spin down with the motor lag, the drone falls).
    """

    def __init__(self, client: int, params: QuadrotorParams, gains: ControllerGains, dt: float,
                 builder: assets.AssetBuilder) -> None:
        self.client = client
        self.params = params
        self.dt = check_argument(dt, "Quadrotor.dt", unit="s", low=0.0, low_open=True)
        self.controller = VelocityController(gains, params, dt)
        ratio = dt / params.motor_tau_s
        self._decay = math.exp(-ratio)
        self._mean1 = (1.0 - math.exp(-ratio)) / ratio  # step mean of exp(-t / tau)
        self._mean2 = (1.0 - math.exp(-2.0 * ratio)) / (2.0 * ratio)  # of exp(-2 t / tau)
        self._alloc = tuple(tuple(row) for row in params.allocation_matrix().tolist())
        self._drag = tuple(-c for c in params.drag_coeff)  # force = drag * |v| v, N
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(params.half_extents_m),
                                           physicsClientId=client)
        visual = builder.visual_shape(drone_mesh(params.arm_length_m, builder.palette), "drone")
        self.body_id = p.createMultiBody(params.mass_kg, collision, visual,
                                         basePosition=[0.0, 0.0, 10.0], physicsClientId=client)
        p.changeDynamics(self.body_id, -1, localInertiaDiagonal=list(params.inertia_kg_m2),
                         linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        self.reset((0.0, 0.0, 10.0), 0.0)

    def reset(self, position: object, yaw_ned: float, velocity: object = (0.0, 0.0, 0.0)) -> None:
        """Place the drone level at ``position`` (ENU, m) with heading ``yaw_ned`` (rad).

        Rotors start at hover speed, the controller integrators are cleared and the
        mode becomes ``"velocity"`` with a zero setpoint.
        """
        pos = check_argument(position, "Quadrotor.reset.position",
                             tuple[float, float, float], unit="m")
        vel = check_argument(velocity, "Quadrotor.reset.velocity",
                             tuple[float, float, float], unit="m/s")
        yaw_enu = yaw_ned_to_enu(check_argument(yaw_ned, "Quadrotor.reset.yaw_ned", unit="rad"))
        quat = p.getQuaternionFromEuler([0.0, 0.0, yaw_enu])
        p.resetBasePositionAndOrientation(self.body_id, pos, quat, physicsClientId=self.client)
        p.resetBaseVelocity(self.body_id, vel, [0.0, 0.0, 0.0], physicsClientId=self.client)
        self.motor_speeds = np.full(4, self.params.hover_omega_rad_s)
        self._command = self.motor_speeds.tolist()
        self.controller.reset(yaw_enu)
        self.setpoint = VelocitySetpoint()
        self.mode = "velocity"

    def set_velocity_setpoint(self, setpoint: VelocitySetpoint) -> None:
        """Track ``setpoint`` (body-yaw frame, see :mod:`sim.control`) from the next step on."""
        check_argument(setpoint, "Quadrotor.set_velocity_setpoint.setpoint", VelocitySetpoint)
        if self.mode != "velocity":
            self.controller.reset(self._yaw_enu())
        self.setpoint = setpoint
        self.mode = "velocity"

    def set_motor_commands(self, omega_rad_s: object) -> None:
        """Command the four rotor speeds directly (rad/s, rotor order), bypassing the controller."""
        cmd = np.asarray(check_argument(omega_rad_s, "Quadrotor.set_motor_commands.omega_rad_s",
                                        tuple[float, float, float, float], unit="rad/s",
                                        low=0.0), dtype=float)
        self._command = np.minimum(cmd, self.params.omega_max_rad_s).tolist()
        self.mode = "motors"

    def cut_thrust(self) -> None:
        """Command all rotors to stop (motors spin down with their lag); the drone falls."""
        self._command = [0.0] * 4
        self.mode = "off"

    def _yaw_enu(self) -> float:
        _, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        r = rotation_from_quaternion(quat)
        return math.atan2(r[1, 0], r[0, 0])

    def pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Centre of mass (world ENU, metres) and PyBullet quaternion ``(x, y, z, w)`` now.

        The cheap part of :meth:`state` (one PyBullet query, no arrays), for callers
        that record the pose every physics step.
        """
        return p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)

    def body_state(self) -> tuple[tuple[float, ...], ...]:
        """PyBullet's base state as it stores it, for an integrator that flies the body itself.

        Returns
        -------
        position, quaternion, velocity, angular_velocity : tuple of float
            Centre of mass (ENU m), ``(x, y, z, w)``, velocity (ENU m/s) and angular
            velocity (world axes, rad/s).
        """
        position, quaternion = p.getBasePositionAndOrientation(self.body_id,
                                                               physicsClientId=self.client)
        velocity, angular = p.getBaseVelocity(self.body_id, physicsClientId=self.client)
        return position, quaternion, velocity, angular

    def set_body_state(self, body: np.ndarray, motor_speeds: np.ndarray) -> None:
        """Put the body where an outside integrator flew it (:mod:`envs.drone_kernel`).

        Parameters
        ----------
        body : (13,) float
            Position (ENU m), quaternion ``(x, y, z, w)``, velocity (m/s), angular
            velocity (world axes, rad/s), the layout of :meth:`body_state`.
        motor_speeds : (4,) float
            Rotor speeds, rad/s, rotor order.
        """
        values = np.asarray(body, dtype=np.float64).tolist()
        p.resetBasePositionAndOrientation(self.body_id, values[0:3], values[3:7],
                                          physicsClientId=self.client)
        p.resetBaseVelocity(self.body_id, values[7:10], values[10:13], physicsClientId=self.client)
        self.motor_speeds = np.array(motor_speeds, dtype=np.float64)

    def state(self) -> QuadState:
        """Current state (see :class:`QuadState`)."""
        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        lin, ang = p.getBaseVelocity(self.body_id, physicsClientId=self.client)
        rot = rotation_from_quaternion(quat)
        rates_flu = rot.T @ np.asarray(ang)
        return QuadState(
            position=np.asarray(pos),
            velocity=np.asarray(lin),
            quaternion=np.asarray(quat),
            euler=euler_ned_from_rotation(rot),
            body_rates=_FLU_TO_FRD @ rates_flu,
            rotation=rot,
            motor_speeds=self.motor_speeds.copy(),
        )

    def apply_forces(self, wind_mps: np.ndarray) -> None:
        """Run the controller and motors for one step and apply the rotor, drag forces.

        Call once per physics step, right before ``stepSimulation`` (PyBullet clears
        external forces after each step).

        Parameters
        ----------
        wind_mps : (3,) float
            Air velocity at the drone, world ENU, m/s.
        """
        client = self.client
        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=client)
        lin, ang = p.getBaseVelocity(self.body_id, physicsClientId=client)
        rot = rotation_rows(quat)
        if self.mode == "velocity":
            rates_flu = _transpose_times(rot, ang)
            self._command = self.controller.update(self.setpoint, lin, rot, rates_flu).tolist()
        mean_w2 = []
        speeds = []
        for cmd, speed in zip(self._command, self.motor_speeds.tolist(), strict=True):
            gap = speed - cmd
            mean_w2.append(cmd * cmd + 2.0 * cmd * gap * self._mean1 + gap * gap * self._mean2)
            speeds.append(cmd + gap * self._decay)
        self.motor_speeds = np.array(speeds)
        thrust, *torque = (_dot4(row, mean_w2) for row in self._alloc)
        wind = wind_mps.tolist() if isinstance(wind_mps, np.ndarray) else wind_mps
        air = _transpose_times(rot, [lin[i] - wind[i] for i in range(3)])
        force_body = [self._drag[i] * abs(air[i]) * air[i] for i in range(3)]
        force_body[2] += thrust
        p.applyExternalForce(self.body_id, -1, _times(rot, force_body), pos, p.WORLD_FRAME,
                             physicsClientId=client)
        p.applyExternalTorque(self.body_id, -1, _times(rot, torque), p.WORLD_FRAME,
                              physicsClientId=client)


def _times(rows: Sequence[Sequence[float]], v: Sequence[float]) -> list[float]:
    """``M v`` for a 3x3 matrix given by its rows and a 3-vector."""
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in rows]


def _transpose_times(rows: Sequence[Sequence[float]], v: Sequence[float]) -> list[float]:
    """``M^T v`` for a 3x3 matrix given by its rows and a 3-vector."""
    a, b, c = rows
    return [a[i] * v[0] + b[i] * v[1] + c[i] * v[2] for i in range(3)]


def _dot4(a: Sequence[float], b: Sequence[float]) -> float:
    """``a . b`` of two 4-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
