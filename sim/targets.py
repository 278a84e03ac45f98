"""Moving targets (car, pedestrian, small drone), their lights and motion models.

Targets are kinematic: a motion model computes the pose every physics step and the
PyBullet body (mass 0) is teleported there with ``resetBasePositionAndOrientation``;
the chasing drone can still collide with them. Targets do not collide with one
another.

Frames and reference points
---------------------------
* World: x east, y north, z up, metres; yaw counter-clockwise from east (ENU).
* Target body frame: x forward, y left, z up; the body origin is the centre of its
  bounding box (half sizes :attr:`Target.half_extents`).
* Motion models move a reference point: for ground targets (car, pedestrian) the
  ground contact point below the box centre; for drones the box centre.
  Waypoints are reference points.

Motion models
-------------
:class:`WaypointMotion`
    A polyline with a speed at each waypoint, linear in arc length between them,
    integrated exactly (``ds/dt = v0 + g s`` has the closed form
    ``s(t) = (v0 / g)(exp(g t) - 1)``); optionally looping.
:class:`RoadMotion`
    Driving (or walking on the pavement) along a :class:`sim.roads.RoadGraph`,
    choosing a random next road at each node (never a U-turn unless at a dead end),
    slowing for turns; optionally evasive: while the chaser is within
    ``evade_radius_m`` it speeds up to ``evade_speed_mps`` and at each junction takes
    the road leading farthest from the chaser.
:class:`EvasiveFlight`
    Free 3-D flight for drones: wanders at cruise speed; while the chaser is within
    ``evade_radius_m`` it flies away from it at ``evade_speed_mps`` with random
    jinks; avoids obstacles by turning and stays inside the area and altitude band.
All randomness comes from the generator passed to :meth:`Target.reset`.

The motion specs and :class:`TargetSpec` live in :mod:`sim.target_specs`, their runtimes
(:func:`build_mover`) in :mod:`sim.movers`; both are re-exported here. This module holds the
target bodies, meshes and lights.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from sim import assets
from sim.control import GRAVITY, attitude_from_thrust
from sim.lights import PointLight, SpotLight
from sim.movers import (
    EvasiveFlyer,
    FollowState,
    Kinematics,
    Mover,
    PathFollower,
    PathSteps,
    RoadDriver,
    WaypointMover,
    build_mover,
)
from sim.quadrotor import drone_mesh, quaternion_from_rotation, rotation_from_quaternion
from sim.target_specs import (
    GROUND_KINDS,
    TARGET_KINDS,
    EvasiveFlight,
    MotionSpec,
    RoadMotion,
    TargetSpec,
    Vec3,
    WaypointMotion,
)

#: The bodies' own names and those re-exported from the modules the motion code was split
#: into (:mod:`sim.target_specs`, :mod:`sim.movers`), which stay importable from here.
__all__ = [
    "ACCEL_FILTER_S", "BRAKE_CD", "BRAKE_DECEL_MPS2", "GREEN_LIGHT", "GROUND_KINDS",
    "HALF_EXTENTS", "HEADLIGHT_CD", "HEADLIGHT_COLOUR", "NAV_CD", "RED_LIGHT", "STROBE_CD",
    "STROBE_ON_S", "STROBE_PERIOD_S", "TAIL_CD", "TARGET_KINDS", "EvasiveFlight", "EvasiveFlyer",
    "FrameSteps", "Kinematics", "MotionSpec", "Mover", "PathFollower", "RoadDriver", "RoadMotion",
    "Target", "TargetSpec", "Vec3", "WaypointMotion", "WaypointMover", "build_mover",
]

# ----------------------------------------------------------------------------- bodies and lights

#: Bounding-box half sizes (forward, left, up) of each kind, metres.
HALF_EXTENTS: dict[str, Vec3] = {
    "car": (2.25, 0.9, 0.74),
    "pedestrian": (0.22, 0.28, 0.88),
    "drone": (0.3, 0.3, 0.06),
}

#: Warm-white halogen/LED low beam colour weights; red tail-light weights.
HEADLIGHT_COLOUR: Vec3 = (0.36, 0.34, 0.30)
RED_LIGHT: Vec3 = (0.90, 0.08, 0.02)
GREEN_LIGHT: Vec3 = (0.05, 0.80, 0.15)

#: Low-beam peak intensity, cd (ECE R112 low beams peak at 10-30 kcd).
HEADLIGHT_CD = 15_000.0
#: Low-beam half-angles (inner full-intensity core, outer cut-off), radians.
HEADLIGHT_ANGLES_RAD = (0.15, 0.45)
#: Their cosines in a light row's order (outer, inner; :func:`sim.lights.light_row`).
_HEADLIGHT_COS = (math.cos(HEADLIGHT_ANGLES_RAD[1]), math.cos(HEADLIGHT_ANGLES_RAD[0]))
#: Tail and brake light intensity, cd (ECE R7: tail 4-17 cd, stop 60-185 cd).
TAIL_CD = 8.0
BRAKE_CD = 80.0
#: Braking (deceleration along the heading) above this turns the brake lights on, m/s^2.
BRAKE_DECEL_MPS2 = 0.8
#: Small-drone navigation lights and the anti-collision strobe, cd; strobe 1 Hz, 0.1 s on.
NAV_CD = 15.0
STROBE_CD = 100.0
STROBE_PERIOD_S = 1.0
STROBE_ON_S = 0.1
#: Time constant of the low-pass filter on the acceleration used for brake lights and
#: drone tilt, seconds (polyline paths change velocity in steps at their vertices).
ACCEL_FILTER_S = 0.2


def _car_mesh(palette: assets.Palette, paint: Vec3) -> assets.Mesh:
    hx, hy, hz = HALF_EXTENTS["car"]
    body = palette.uv(paint)
    glass = palette.uv((0.03, 0.035, 0.04))
    tyre = palette.uv((0.03, 0.03, 0.03))
    lens = palette.uv((0.85, 0.85, 0.8))
    tail = palette.uv((0.45, 0.02, 0.02))
    ground = -hz
    parts = [
        assets.box_mesh((hx, hy, 0.4), body).transformed((0.0, 0.0, ground + 0.65)),
        # Cabin with a painted roof and a band of windows round it.
        assets.box_mesh((1.2, hy - 0.08, 0.25), body).transformed((-0.25, 0.0, ground + 1.23)),
        assets.box_mesh((1.21, hy - 0.07, 0.14), glass).transformed((-0.25, 0.0, ground + 1.2)),
    ]
    for sy in (1.0, -1.0):
        parts.append(assets.box_mesh((0.02, 0.18, 0.07), lens).transformed(
            (hx + 0.01, sy * 0.65, ground + 0.8)))
        parts.append(assets.box_mesh((0.02, 0.15, 0.06), tail).transformed(
            (-hx - 0.01, sy * 0.7, ground + 0.85)))
        for sx in (1.0, -1.0):
            wheel = assets.cylinder_mesh(0.33, 0.22, tyre, segments=12)
            rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
            parts.append(wheel.transformed((sx * 1.4, sy * (hy - 0.11) + 0.11, ground + 0.33),
                                           rot))
    return assets.Mesh.concat(parts)


def _pedestrian_mesh(palette: assets.Palette, clothes: Vec3) -> assets.Mesh:
    hz = HALF_EXTENTS["pedestrian"][2]
    shirt = palette.uv(clothes)
    legs = palette.uv((0.05, 0.05, 0.08))
    skin = palette.uv((0.45, 0.3, 0.22))
    ground = -hz
    return assets.Mesh.concat([
        assets.box_mesh((0.12, 0.17, 0.42), legs).transformed((0.0, 0.0, ground + 0.42)),
        assets.box_mesh((0.13, 0.25, 0.32), shirt).transformed((0.0, 0.0, ground + 1.16)),
        assets.ellipsoid_mesh((0.1, 0.09, 0.12), skin).transformed((0.0, 0.0, ground + 1.62)),
    ])


def _local_lights(kind: str) -> list[tuple[str, str, Vec3, Vec3 | None]]:
    """Body-frame lights: (role, suffix, position, direction or None for point lights)."""
    if kind == "car":
        hx, _, hz = HALF_EXTENTS["car"]
        down = math.tan(0.02)
        return [
            ("head", "headlight L", (hx, 0.65, 0.8 - hz), (1.0, 0.0, -down)),
            ("head", "headlight R", (hx, -0.65, 0.8 - hz), (1.0, 0.0, -down)),
            ("tail", "tail light L", (-hx, 0.7, 0.85 - hz), None),
            ("tail", "tail light R", (-hx, -0.7, 0.85 - hz), None),
        ]
    if kind == "drone":
        arm = HALF_EXTENTS["drone"][0] * 0.7
        return [
            ("port", "nav light port", (0.0, arm, 0.0), None),
            ("starboard", "nav light starboard", (0.0, -arm, 0.0), None),
            ("strobe", "anti-collision strobe", (0.0, 0.0, 0.05), None),
        ]
    return []


class Target:
    """A kinematic target body with its motion model and lights.

    Parameters
    ----------
    client : int
        PyBullet client id.
    spec : TargetSpec
        What and how it moves.
    mover : WaypointMover | RoadDriver | EvasiveFlyer
        The runtime of ``spec.motion`` (built by the world).
    builder : sim.assets.AssetBuilder
        Loads the body mesh; its colours go into ``builder.palette`` (texture applied by
        the world).

    Attributes
    ----------
    body_id : int
        The PyBullet body (mass 0, moved kinematically).
    half_extents : (3,) float64
        Bounding-box half sizes in the body frame (forward, left, up), metres.
    state : Kinematics
        Reference point, velocity, yaw and raw acceleration of the motion model.
    acceleration : (3,) float64
        The motion's acceleration low-pass filtered with time constant
        :data:`ACCEL_FILTER_S`, m/s^2 (brake lights, drone tilt).
    time_s : float
        Time since the last reset, seconds (strobe timing).
    """

    def __init__(self, client: int, spec: TargetSpec, mover: Mover,
                 builder: assets.AssetBuilder) -> None:
        self.client = client
        self.spec = spec
        self.name = spec.name
        self.kind = spec.kind
        self.mover = mover
        self.half_extents = np.asarray(HALF_EXTENTS[spec.kind])
        palette = builder.palette
        if spec.kind == "car":
            mesh = _car_mesh(palette, spec.colour)
        elif spec.kind == "pedestrian":
            mesh = _pedestrian_mesh(palette, spec.colour)
        else:
            mesh = drone_mesh(0.7 * self.half_extents[0], palette, spec.colour)
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=self.half_extents.tolist(),
                                           physicsClientId=client)
        self.body_id = p.createMultiBody(0.0, collision, builder.visual_shape(mesh, spec.kind),
                                         physicsClientId=client)
        self._lights = _local_lights(spec.kind)
        self._light_arrays = [(role, np.asarray(local),
                               None if direction is None else np.asarray(direction))
                              for role, _, local, direction in self._lights]
        self._offset = (0.0, 0.0, float(self.half_extents[2]) if spec.kind in GROUND_KINDS
                        else 0.0)
        self.state = Kinematics()
        self.time_s = 0.0
        self.acceleration = np.zeros(3)
        self._quaternion_key: tuple[Kinematics, np.ndarray, float] | None = None
        self._quaternion = (0.0, 0.0, 0.0, 1.0)

    @property
    def reference_offset(self) -> np.ndarray:
        """Box centre minus the motion reference point, (3,) metres."""
        return np.array(self._offset)

    def reset(self, rng: np.random.Generator) -> None:
        """Restart the motion model from ``rng`` and place the body."""
        self.state = self.mover.reset(rng)
        self.time_s = 0.0
        self.acceleration = np.zeros(3)
        self.place()

    def step(self, dt: float, chaser_position: np.ndarray, place: bool = True) -> None:
        """Advance the motion by ``dt`` seconds given the chaser position (3,) and move the body.

        ``place=False`` leaves the PyBullet body where it was (a caller that steps no
        PyBullet physics in between places it once, :meth:`place`).
        """
        self.state = self.mover.advance(self.state, dt, chaser_position)
        self.time_s += dt
        blend = 1.0 - math.exp(-dt / ACCEL_FILTER_S)
        old, raw = self.acceleration.tolist(), self.state.acceleration.tolist()
        self.acceleration = np.array([old[i] + blend * (raw[i] - old[i]) for i in range(3)])
        if place:
            self.place()

    def step_many(self, dt: float, chasers: np.ndarray) -> None:
        """``len(chasers)`` calls of :meth:`step` (``place=False``), step ``k`` with ``chasers[k]``.

        Path following that ignores the chaser (waypoints, road driving without evasion)
        and evasive flight run compiled (:func:`sim.movers._follow`,
        :func:`sim.movers._evade`), the same steps; evasive road driving steps in Python.
        """
        mover = self.mover
        steps = len(chasers)
        if not getattr(mover, "compiled", False) or steps == 0:
            for chaser in chasers:
                self.step(dt, chaser, place=False)
            return
        blend = 1.0 - math.exp(-dt / ACCEL_FILTER_S)
        assert isinstance(mover, (WaypointMover, RoadDriver, EvasiveFlyer))
        self.time_s, self.state, self.acceleration = mover.advance_steps(
            FollowState(self.time_s, self.state, self.acceleration), dt, blend, steps,
            chasers)

    def place(self) -> None:
        """Move the PyBullet body to the motion's current pose."""
        centre = [x + o for x, o in zip(self.state.position.tolist(), self._offset, strict=True)]
        p.resetBasePositionAndOrientation(self.body_id, centre, self.quaternion,
                                          physicsClientId=self.client)

    @property
    def position(self) -> np.ndarray:
        """Box centre, world frame, (3,) metres."""
        return self.state.position + self._offset

    @property
    def velocity(self) -> np.ndarray:
        """Velocity, world frame, (3,) m/s."""
        return self.state.velocity

    @property
    def yaw(self) -> float:
        """Heading, radians counter-clockwise from east."""
        return self.state.yaw

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """Body to world rotation, PyBullet ``(x, y, z, w)``; drones tilt with acceleration.

        Computed once per state: kept until :attr:`state`, its yaw or :attr:`acceleration`
        is replaced (the motion steps assign new objects).
        """
        key = self._quaternion_key
        state, acceleration = self.state, self.acceleration
        if key is not None and key[0] is state and key[1] is acceleration \
                and key[2] == state.yaw:
            return self._quaternion
        yaw = state.yaw
        if self.kind != "drone":
            quaternion = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        else:
            thrust = acceleration + np.array([0.0, 0.0, GRAVITY])
            quaternion = quaternion_from_rotation(attitude_from_thrust(thrust, yaw))
        self._quaternion_key = (state, acceleration, yaw)
        self._quaternion = quaternion
        return quaternion

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounds of the oriented box (lower, upper), (3,) each, metres."""
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        hx, hy, hz = self.half_extents
        half = np.array([c * hx + s * hy, s * hx + c * hy, hz])
        return self.position - half, self.position + half

    @property
    def light_count(self) -> int:
        """How many rows :meth:`light_rows` writes (0 when ``lights_on`` is False)."""
        return len(self._lights) if self.spec.lights_on else 0

    def light_rows(self, out: np.ndarray) -> None:
        """Write the target's lights now into ``out``, (:attr:`light_count`, 9), in place.

        The rows of :func:`sim.lights.light_row` of :meth:`lights`, the same floats, except
        that the strobe is always a row (intensity 0 while off).
        """
        if not self.spec.lights_on:
            return
        rot = rotation_from_quaternion(self.quaternion)
        centre = self.position
        braking = float(self.acceleration @ rot[:, 0]) < -BRAKE_DECEL_MPS2
        strobe = (self.time_s % STROBE_PERIOD_S) < STROBE_ON_S
        for i, (role, local, direction) in enumerate(self._light_arrays):
            x, y, z = (centre + rot @ local).tolist()
            if role == "head":
                assert direction is not None
                ax, ay, az = (rot @ direction).tolist()
                norm = math.sqrt(ax * ax + ay * ay + az * az)  # as SpotLight normalises
                out[i] = (x, y, z, HEADLIGHT_CD, ax / norm, ay / norm, az / norm,
                          _HEADLIGHT_COS[0], _HEADLIGHT_COS[1])
                continue
            if role == "tail":
                intensity = BRAKE_CD if braking else TAIL_CD
            elif role in ("port", "starboard"):
                intensity = NAV_CD
            else:
                intensity = STROBE_CD if strobe else 0.0
            out[i] = (x, y, z, intensity, 0.0, 0.0, 0.0, math.nan, math.nan)

    def lights(self) -> list[PointLight | SpotLight]:
        """The target's lights now, world frame (empty when ``lights_on`` is False)."""
        if not self.spec.lights_on:
            return []
        rot = rotation_from_quaternion(self.quaternion)
        centre = self.position
        forward = rot[:, 0]
        braking = float(self.acceleration @ forward) < -BRAKE_DECEL_MPS2
        strobe = (self.time_s % STROBE_PERIOD_S) < STROBE_ON_S
        out: list[PointLight | SpotLight] = []
        for role, suffix, local, direction in self._lights:
            pos = tuple((centre + rot @ np.asarray(local)).tolist())  # floats: cheap checks
            name = f"{self.name} {suffix}"
            if role == "head":
                out.append(SpotLight(pos, tuple((rot @ np.asarray(direction)).tolist()),
                                     HEADLIGHT_CD, *HEADLIGHT_ANGLES_RAD, HEADLIGHT_COLOUR,
                                     name))
            elif role == "tail":
                out.append(PointLight(pos, BRAKE_CD if braking else TAIL_CD, RED_LIGHT, name))
            elif role == "port":
                out.append(PointLight(pos, NAV_CD, RED_LIGHT, name))
            elif role == "starboard":
                out.append(PointLight(pos, NAV_CD, GREEN_LIGHT, name))
            elif strobe:
                out.append(PointLight(pos, STROBE_CD, (1.0, 1.0, 1.0), name))
        return out


class FrameSteps:
    """Every target stepped over a frame, as :meth:`Target.step_many` steps each.

    The path followers (waypoints, road driving without evasion) go through one
    :class:`sim.movers.PathSteps` call, the others through their own
    :meth:`Target.step_many`; the same states, bit for bit. Bodies are not placed.

    Parameters
    ----------
    targets : list of Target
    """

    def __init__(self, targets: list[Target]) -> None:
        self.targets = list(targets)
        self._paths = [t for t in self.targets
                       if isinstance(t.mover, (WaypointMover, RoadDriver)) and t.mover.compiled]
        self._others = [t for t in self.targets if t not in self._paths]
        self._batch = PathSteps([t.mover for t in self._paths
                                 if isinstance(t.mover, (WaypointMover, RoadDriver))])

    def step(self, dt: float, chasers: np.ndarray) -> None:
        """``len(chasers)`` physics steps of ``dt`` s, step ``k`` chased from ``chasers[k]`` (m)."""
        if len(chasers) == 0:
            return
        blend = 1.0 - math.exp(-dt / ACCEL_FILTER_S)
        starts = [FollowState(t.time_s, t.state, t.acceleration) for t in self._paths]
        for target, result in zip(self._paths, self._batch.advance(starts, dt, blend,
                                                                  len(chasers), chasers),
                                  strict=True):
            target.time_s, target.state, target.acceleration = result
        for target in self._others:
            target.step_many(dt, chasers)
