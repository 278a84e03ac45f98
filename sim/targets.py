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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from sim import assets
from sim import validation as check
from sim.control import GRAVITY, attitude_from_thrust
from sim.lights import PointLight, SpotLight
from sim.quadrotor import drone_mesh, quaternion_from_rotation, rotation_from_quaternion
from sim.roads import LaneStyle, RoadGraph, lane_segment, ramp_speeds, turn_curve

TARGET_KINDS = ("car", "pedestrian", "drone")
GROUND_KINDS = ("car", "pedestrian")

Vec3 = tuple[float, float, float]


# ----------------------------------------------------------------------------- motion specs


@dataclass(frozen=True)
class WaypointMotion:
    """Follow waypoints with a speed profile.

    Parameters
    ----------
    waypoints : sequence of (3,) float
        Reference points (see module docstring), metres; at least 2, consecutive ones
        distinct.
    speeds_mps : sequence of float
        Speed at each waypoint, m/s, > 0 (one per waypoint); linear in arc length between.
    loop : bool
        Return to the first waypoint and go round again; otherwise stop at the last.
    """

    waypoints: tuple[Vec3, ...]
    speeds_mps: tuple[float, ...]
    loop: bool = False

    def __post_init__(self) -> None:
        owner = "WaypointMotion"
        points = tuple(
            check.vector(owner, f"waypoints[{i}]", w, 3) for i, w in enumerate(self.waypoints)
        )
        if len(points) < 2:
            raise ValueError(f"{owner}.waypoints needs at least 2 points, got {len(points)}")
        for i in range(1, len(points)):
            if np.allclose(points[i], points[i - 1]):
                raise ValueError(f"{owner}.waypoints[{i}] repeats the previous point {points[i]}")
        speeds = tuple(
            check.positive(owner, f"speeds_mps[{i}]", v) for i, v in enumerate(self.speeds_mps)
        )
        if len(speeds) != len(points):
            raise ValueError(
                f"{owner}.speeds_mps needs one speed per waypoint ({len(points)}), "
                f"got {len(speeds)}"
            )
        object.__setattr__(self, "waypoints", points)
        object.__setattr__(self, "speeds_mps", speeds)


@dataclass(frozen=True)
class RoadMotion:
    """Drive (``lane="drive"``) or walk (``lane="pavement"``) on the world's road graph.

    Parameters
    ----------
    cruise_speed_mps : float
        Speed on straight road, m/s.
    lane : {"drive", "pavement"}
        Right-hand driving lane (a quarter of the road width right of the centreline)
        or the pavement beyond the right kerb.
    lateral_accel_mps2, accel_mps2 : float
        Comfort limits for turns and for speed ramps, m/s^2.
    start_edge : int or None
        Road (edge index) to start on, random when None.
    start_fraction : float or None
        Where along that road to start (0..1), random in [0.2, 0.8] when None.
    evade_radius_m : float
        Chaser distance below which the target evades; 0 disables evasion.
    evade_speed_mps : float
        Cruise speed while evading, m/s (>= ``cruise_speed_mps``).
    """

    cruise_speed_mps: float = 9.0
    lane: str = "drive"
    lateral_accel_mps2: float = 3.0
    accel_mps2: float = 2.0
    start_edge: int | None = None
    start_fraction: float | None = None
    evade_radius_m: float = 0.0
    evade_speed_mps: float = 14.0

    def __post_init__(self) -> None:
        owner = "RoadMotion"
        for name in ("cruise_speed_mps", "lateral_accel_mps2", "accel_mps2"):
            check.positive(owner, name, getattr(self, name))
        check.choice(owner, "lane", self.lane, ("drive", "pavement"))
        if self.start_edge is not None:
            check.integer(owner, "start_edge", self.start_edge)
        if self.start_fraction is not None:
            check.number(owner, "start_fraction", self.start_fraction, low=0.0, high=1.0)
        check.number(owner, "evade_radius_m", self.evade_radius_m, low=0.0)
        check.number(owner, "evade_speed_mps", self.evade_speed_mps, low=self.cruise_speed_mps)


@dataclass(frozen=True)
class EvasiveFlight:
    """Free flight for a drone target, evading the chaser.

    Parameters
    ----------
    start : (3,) float or None
        Start position (box centre), metres; random free point in the area when None.
    cruise_speed_mps, evade_speed_mps : float
        Wandering and evading speeds, m/s.
    evade_radius_m : float
        Chaser distance below which it evades; 0 never evades.
    max_accel_mps2 : float
        Acceleration limit, m/s^2.
    altitude_m : (2,) float
        Lowest and highest altitude of the centre, metres.
    jink_angle_rad : float
        Heading offset of the jinks while evading, radians.
    jink_interval_s : float
        Mean time between jink direction changes (exponential), seconds.
    wander_rate : float
        Heading random-walk intensity while wandering, rad / sqrt(s).
    area_half_m : float
        Stay within ``|x|, |y| <= area_half_m`` (a margin of 10 m is kept), metres.
    """

    start: Vec3 | None = None
    cruise_speed_mps: float = 4.0
    evade_speed_mps: float = 10.0
    evade_radius_m: float = 25.0
    max_accel_mps2: float = 5.0
    altitude_m: tuple[float, float] = (8.0, 30.0)
    jink_angle_rad: float = 0.8
    jink_interval_s: float = 1.5
    wander_rate: float = 0.4
    area_half_m: float = 150.0

    def __post_init__(self) -> None:
        owner = "EvasiveFlight"
        if self.start is not None:
            object.__setattr__(self, "start", check.vector(owner, "start", self.start, 3))
        for name in ("cruise_speed_mps", "evade_speed_mps", "max_accel_mps2",
                     "jink_interval_s", "area_half_m"):
            check.positive(owner, name, getattr(self, name))
        for name in ("evade_radius_m", "jink_angle_rad", "wander_rate"):
            check.number(owner, name, getattr(self, name), low=0.0)
        lo, hi = check.vector(owner, "altitude_m", self.altitude_m, 2, low=0.0)
        if lo > hi:
            raise ValueError(f"{owner}.altitude_m must be (low, high) with low <= high, "
                             f"got {self.altitude_m!r}")


MotionSpec = WaypointMotion | RoadMotion | EvasiveFlight


@dataclass(frozen=True)
class TargetSpec:
    """One target or distractor.

    Parameters
    ----------
    kind : {"car", "pedestrian", "drone"}
        What it is (sets its size, mesh and lights).
    motion : WaypointMotion | RoadMotion | EvasiveFlight
        How it moves (RoadMotion for ground kinds, EvasiveFlight for drones only).
    colour : (3,) float
        Main albedo (car paint, clothing, drone body), linear, 0..1.
    lights_on : bool
        Headlights / tail lights / navigation lights on.
    name : str
        Name for metadata and errors; defaults to the kind.
    """

    kind: str
    motion: MotionSpec
    colour: Vec3 = (0.5, 0.05, 0.04)
    lights_on: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        owner = f"TargetSpec({self.name or self.kind!r})"
        check.choice(owner, "kind", self.kind, TARGET_KINDS)
        if not isinstance(self.motion, (WaypointMotion, RoadMotion, EvasiveFlight)):
            raise TypeError(f"{owner}.motion must be WaypointMotion, RoadMotion or "
                            f"EvasiveFlight, got {type(self.motion).__name__}")
        if isinstance(self.motion, RoadMotion) and self.kind not in GROUND_KINDS:
            raise ValueError(f"{owner}.motion RoadMotion needs a ground kind {GROUND_KINDS}, "
                             f"got kind {self.kind!r}")
        if isinstance(self.motion, EvasiveFlight) and self.kind != "drone":
            raise ValueError(f"{owner}.motion EvasiveFlight needs kind 'drone', "
                             f"got kind {self.kind!r}")
        colour = check.vector(owner, "colour", self.colour, 3, low=0.0)
        if max(colour) > 1.0:
            raise ValueError(f"{owner}.colour must be albedo in [0, 1], got {self.colour!r}")
        object.__setattr__(self, "colour", colour)
        if not self.name:
            object.__setattr__(self, "name", self.kind)


# ----------------------------------------------------------------------------- path following


class PathFollower:
    """Exact motion along a polyline with speeds linear in arc length between knots.

    Knots are polyline vertices ``points`` (K, 3) with speeds ``speeds`` (K,) > 0. The
    path can be extended at its end (:meth:`extend`); consumed knots are dropped.
    """

    def __init__(self, points: np.ndarray, speeds: np.ndarray, loop: bool = False) -> None:
        pts = np.asarray(points, dtype=float)
        spd = np.asarray(speeds, dtype=float)
        if loop:
            pts = np.vstack([pts, pts[:1]])
            spd = np.concatenate([spd, spd[:1]])
        self.loop = loop
        self._set_knots(pts, spd, np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]))
        self.distance = 0.0
        self._segment = 0
        self.finished = False

    def _set_knots(self, points: np.ndarray, speeds: np.ndarray, arc: np.ndarray) -> None:
        """Store knots (K, 3) m, speeds (K,) m/s and arc lengths (K,) m as Python floats.

        The per-step code reads single knots, which is much cheaper from lists than
        from numpy arrays.
        """
        self._points = [tuple(point) for point in points.tolist()]
        self._speeds = speeds.tolist()
        self._s = arc.tolist()

    @property
    def remaining_m(self) -> float:
        """Path length ahead, metres."""
        return self._s[-1] - self.distance

    @property
    def end_point(self) -> np.ndarray:
        """Last knot (3,)."""
        return np.array(self._points[-1])

    def extend(self, points: np.ndarray, speeds: np.ndarray) -> None:
        """Append knots (the first new knot continues from the current end)."""
        pts = np.asarray(points, dtype=float)
        keep = max(0, self._segment - 1)
        knots = np.vstack([np.array(self._points[keep:]), pts])
        steps = np.linalg.norm(np.diff(knots, axis=0), axis=1)
        base = self._s[keep]
        self._set_knots(knots,
                        np.concatenate([self._speeds[keep:], np.asarray(speeds, dtype=float)]),
                        base + np.concatenate([[0.0], np.cumsum(steps)]))
        self._segment -= keep
        self.finished = False

    def _locate(self) -> int:
        while self._segment < len(self._s) - 2 and self.distance >= self._s[self._segment + 1]:
            self._segment += 1
        return self._segment

    def advance(self, dt: float, scale: float = 1.0) -> None:
        """Move on by ``dt`` seconds at ``scale`` times the knot speeds (exactly)."""
        total = self._s[-1]
        while dt > 0.0 and not self.finished:
            j = self._locate()
            s0, s1 = self._s[j], self._s[j + 1]
            length = s1 - s0
            if length <= 0.0:  # only the last segment can be empty (see _locate)
                self.finished = not self.loop
                self.distance, self._segment = (s1, j) if self.finished else (0.0, 0)
                continue
            v0, v1 = self._speeds[j] * scale, self._speeds[j + 1] * scale
            g = (v1 - v0) / length
            x = self.distance - s0
            v = v0 + g * x
            flat = abs(g) < 1e-12
            t_end = (length - x) / v if flat else math.log((v0 + g * length) / v) / g
            if t_end > dt:
                x_new = x + v * dt if flat else (v * math.exp(g * dt) - v0) / g
                self.distance = s0 + min(x_new, length)
                return
            dt -= t_end
            self.distance = s1
            if j + 1 >= len(self._s) - 1:
                if self.loop:
                    self.distance = 0.0
                    self._segment = 0
                else:
                    self.finished = True
        if self.finished:
            self.distance = total

    def sample(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Position (3,), unit tangent (3,) and knot speed (m/s, unscaled) at the current point.

        The speed is 0 once a non-looping path has finished.
        """
        position, tangent, speed = self.sample_floats()
        return np.array(position), np.array(tangent), speed

    def sample_floats(self) -> tuple[Vec3, Vec3, float]:
        """:meth:`sample` as tuples of floats (position m, unit tangent, speed m/s)."""
        j = self._locate()
        s0, s1 = self._s[j], self._s[j + 1]
        length = max(s1 - s0, 1e-12)
        f = (self.distance - s0) / length
        a, b = self._points[j], self._points[j + 1]
        ab = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        tangent = (ab[0] / length, ab[1] / length, ab[2] / length)
        v0, v1 = self._speeds[j], self._speeds[j + 1]
        speed = 0.0 if self.finished else v0 + f * (v1 - v0)
        return (a[0] + f * ab[0], a[1] + f * ab[1], a[2] + f * ab[2]), tangent, speed


@dataclass
class Kinematics:
    """A moving reference point: position (3,), velocity (3,), yaw (ENU rad), accel (3,)."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))


def _kinematics(position: Vec3, velocity: Vec3, yaw: float, previous: Kinematics | None,
                dt: float) -> Kinematics:
    """Kinematics at ``position`` (m) with ``velocity`` (m/s) and ``yaw`` (rad).

    The acceleration is the velocity change since ``previous`` over ``dt`` seconds (zero without a
    previous state or for ``dt <= 0``).
    """
    if previous is None or dt <= 0:
        acc = np.zeros(3)
    else:
        before = previous.velocity.tolist()
        acc = np.array([(velocity[i] - before[i]) / dt for i in range(3)])
    return Kinematics(np.array(position), np.array(velocity), yaw, acc)


class WaypointMover:
    """Runtime of :class:`WaypointMotion`."""

    def __init__(self, spec: WaypointMotion) -> None:
        self.spec = spec

    def reset(self, rng: np.random.Generator) -> Kinematics:
        """Start at the first waypoint (``rng`` unused: the path is fixed)."""
        self._path = PathFollower(np.asarray(self.spec.waypoints), np.asarray(self.spec.speeds_mps),
                                  loop=self.spec.loop)
        return self._state(None)

    def _state(self, previous: Kinematics | None, dt: float = 0.0) -> Kinematics:
        pos, tangent, speed = self._path.sample_floats()
        vel = (tangent[0] * speed, tangent[1] * speed, tangent[2] * speed)
        yaw = math.atan2(tangent[1], tangent[0]) if math.hypot(*tangent[:2]) > 1e-9 else (
            previous.yaw if previous else 0.0)
        return _kinematics(pos, vel, yaw, previous, dt)

    def advance(self, state: Kinematics, dt: float, chaser: np.ndarray) -> Kinematics:
        """Advance by ``dt`` seconds (the chaser is ignored)."""
        self._path.advance(dt)
        return self._state(state, dt)


class RoadDriver:
    """Runtime of :class:`RoadMotion` on a road graph (``ground_z`` is the road height).

    Attributes
    ----------
    route : list of int
        Nodes of the route so far, planned ahead by up to :attr:`LOOKAHEAD_M`
        (``route[0] -> route[1]`` is the start road).
    """

    #: Keep at least this much path planned ahead, metres.
    LOOKAHEAD_M = 40.0

    def __init__(self, spec: RoadMotion, graph: RoadGraph, ground_z: float) -> None:
        if spec.start_edge is not None and spec.start_edge >= len(graph.edges):
            raise ValueError(f"RoadMotion.start_edge must be < {len(graph.edges)} (edges in the "
                             f"road graph), got {spec.start_edge}")
        self.spec = spec
        self.graph = graph
        self.ground_z = ground_z
        offset = graph.width_m / 4 if spec.lane == "drive" else graph.width_m / 2 + 1.5
        self.style = LaneStyle(offset, spec.cruise_speed_mps, spec.lateral_accel_mps2,
                               spec.accel_mps2)

    def reset(self, rng: np.random.Generator) -> Kinematics:
        """Pick the start road, direction and point (random where the spec leaves it open)."""
        self._rng = rng
        spec, graph = self.spec, self.graph
        edge = spec.start_edge if spec.start_edge is not None else int(
            rng.integers(len(graph.edges)))
        a, b = graph.edges[edge]
        if rng.random() < 0.5:
            a, b = b, a
        frac = spec.start_fraction if spec.start_fraction is not None else float(
            rng.uniform(0.2, 0.8))
        lane = lane_segment(graph, a, b, self.style)
        self._prev, self._node = a, b
        self.route = [a, b]
        self._scale = 1.0
        self._chaser: np.ndarray | None = None
        start = lane[0] + frac * (lane[1] - lane[0])
        points, speeds = self._plan(start, lane[1], spec.cruise_speed_mps)
        self._path = PathFollower(self._lift(np.vstack([start, points])),
                                  np.concatenate([[spec.cruise_speed_mps], speeds]))
        return self._state(None)

    def _lift(self, xy: np.ndarray) -> np.ndarray:
        return np.column_stack([xy, np.full(len(xy), self.ground_z)])

    def _next_node(self, position: np.ndarray) -> int:
        """Choose the road after ``self._node``: random, or away from the chaser when evading."""
        options = [n for n in self.graph.neighbours(self._node) if n != self._prev]
        if not options:
            return self._prev
        chaser = self._chaser
        if chaser is not None and self._evading(position):
            far = [np.linalg.norm(self.graph.nodes[n] - chaser[:2]) for n in options]
            return options[int(np.argmax(far))]
        return options[int(self._rng.integers(len(options)))]

    def _plan(self, here: np.ndarray, lane_end: np.ndarray,
              speed: float) -> tuple[np.ndarray, np.ndarray]:
        """Knots (K, 2) and speeds (K,) from ``here`` to the start of the next lane.

        From ``here`` (at ``speed``) to ``lane_end`` and round the next junction; advances the node
        state.
        """
        nxt = self._next_node(here)
        curve, turn_speed = turn_curve(self.graph, self._prev, self._node, nxt, self.style)
        length = float(np.linalg.norm(lane_end - here))
        s, v = ramp_speeds(speed, turn_speed, length, self.style)
        direction = (lane_end - here) / max(length, 1e-12)
        straight = here + s[1:, None] * direction
        self._prev, self._node = self._node, nxt
        self.route.append(nxt)
        self._entry_speed = turn_speed
        return (np.vstack([straight, curve[1:]]),
                np.concatenate([v[1:], np.full(len(curve) - 1, turn_speed)]))

    def _evading(self, position: np.ndarray) -> bool:
        return (self.spec.evade_radius_m > 0.0 and self._chaser is not None
                and float(np.linalg.norm(self._chaser[:2] - position[:2]))
                < self.spec.evade_radius_m)

    def _state(self, previous: Kinematics | None, dt: float = 0.0) -> Kinematics:
        pos, tangent, speed = self._path.sample_floats()
        scale = self._scale
        vel = (tangent[0] * speed * scale, tangent[1] * speed * scale,
               tangent[2] * speed * scale)
        return _kinematics(pos, vel, math.atan2(tangent[1], tangent[0]), previous, dt)

    def advance(self, state: Kinematics, dt: float, chaser: np.ndarray) -> Kinematics:
        """Advance by ``dt`` seconds, planning new roads as needed."""
        self._chaser = np.asarray(chaser, dtype=float)
        evading = self._evading(state.position)
        goal = self.spec.evade_speed_mps / self.spec.cruise_speed_mps if evading else 1.0
        rate = self.spec.accel_mps2 / self.spec.cruise_speed_mps * dt
        self._scale += min(max(goal - self._scale, -rate), rate)
        while self._path.remaining_m < self.LOOKAHEAD_M:
            lane = lane_segment(self.graph, self._prev, self._node, self.style)
            points, speeds = self._plan(self._path.end_point[:2], lane[1], self._entry_speed)
            self._path.extend(self._lift(points), speeds)
        self._path.advance(dt, self._scale)
        return self._state(state, dt)


class EvasiveFlyer:
    """Runtime of :class:`EvasiveFlight`; ``obstacles`` are avoided by turning."""

    #: Look-ahead time of the obstacle check, seconds, and the heading offsets tried
    #: (radians, in order) when the way ahead is blocked.
    LOOKAHEAD_S = 1.5
    TURNS = (0.5, -0.5, 1.0, -1.0, 1.6, -1.6, 2.2, -2.2, math.pi)
    #: Clearance kept from obstacles, metres.
    CLEARANCE_M = 2.0
    #: Points checked along the look-ahead line, as fractions of its length (4, 1).
    _PATH_FRACTIONS = np.array([[0.25], [0.5], [0.75], [1.0]])

    def __init__(self, spec: EvasiveFlight, obstacles: list[assets.Obstacle]) -> None:
        self.spec = spec
        self.obstacles = assets.ObstacleSet(obstacles)
        # Obstacles grown by the clearance, (N, 3) each: _path_blocked tests all its
        # points against them in one pass (the same test as ObstacleSet.overlapping).
        self._grown_lower = self.obstacles.lower - self.CLEARANCE_M
        self._grown_upper = self.obstacles.upper + self.CLEARANCE_M
        # Look far enough to stop: v^2 / (2 a) plus the clearance.
        fast = max(spec.cruise_speed_mps, spec.evade_speed_mps)
        self._reach_m = max(self.LOOKAHEAD_S * fast,
                            fast**2 / (2 * spec.max_accel_mps2) + 2 * self.CLEARANCE_M)

    def _blocked(self, point: np.ndarray) -> bool:
        return self.obstacles.overlapping(point, point, margin=self.CLEARANCE_M).size > 0

    def _path_blocked(self, start: np.ndarray, heading: float) -> bool:
        """Whether the straight line of length ``_reach_m`` along ``heading`` hits an obstacle."""
        step = np.array([math.cos(heading), math.sin(heading), 0.0]) * self._reach_m
        points = (start + self._PATH_FRACTIONS * step)[:, None, :]  # (4, 1, 3)
        inside = (points > self._grown_lower) & (points < self._grown_upper)
        return bool(inside.all(axis=2).any())

    def reset(self, rng: np.random.Generator) -> Kinematics:
        """Start at ``spec.start`` or a random free point, heading random, at rest."""
        self._rng = rng
        spec = self.spec
        if spec.start is not None:
            start = np.asarray(spec.start)
        else:
            half = spec.area_half_m - 10.0
            for _ in range(1000):
                start = np.array([*rng.uniform(-half, half, 2), rng.uniform(*spec.altitude_m)])
                if not self._blocked(start):
                    break
        self._heading = float(rng.uniform(-math.pi, math.pi))
        self._jink_sign = 1.0
        self._next_jink = float(rng.exponential(spec.jink_interval_s))
        self._climb = 0.0
        return Kinematics(start.astype(float), np.zeros(3), self._heading, np.zeros(3))

    def advance(self, state: Kinematics, dt: float, chaser: np.ndarray) -> Kinematics:
        """Advance by ``dt`` seconds."""
        spec, rng = self.spec, self._rng
        pos = state.position
        away = pos[:2] - np.asarray(chaser)[:2]
        dist = float(np.linalg.norm(away))
        self._next_jink -= dt
        if self._next_jink <= 0.0:
            self._jink_sign = -self._jink_sign
            self._next_jink = float(rng.exponential(spec.jink_interval_s))
            self._climb = float(rng.uniform(-1.0, 1.0))
        if spec.evade_radius_m > 0.0 and dist < spec.evade_radius_m:
            heading = math.atan2(away[1], away[0]) + self._jink_sign * spec.jink_angle_rad
            speed = spec.evade_speed_mps
        else:
            heading = self._heading + spec.wander_rate * math.sqrt(dt) * float(
                rng.standard_normal())
            speed = spec.cruise_speed_mps
        limit = spec.area_half_m - 10.0
        if np.any(np.abs(pos[:2]) > limit):
            heading = math.atan2(-pos[1], -pos[0])
        for turn in (0.0, *self.TURNS):
            if not self._path_blocked(pos, heading + turn):
                heading += turn
                break
        self._heading = heading
        lo, hi = spec.altitude_m
        vz = 0.3 * speed * self._climb
        if pos[2] < lo + 1.0:
            vz = abs(vz) + 0.5
        elif pos[2] > hi - 1.0:
            vz = -abs(vz) - 0.5
        desired = np.array([speed * math.cos(heading), speed * math.sin(heading), vz])
        step = desired - state.velocity
        norm = float(np.linalg.norm(step))
        max_dv = spec.max_accel_mps2 * dt
        if norm > max_dv:
            step *= max_dv / norm
        vel = state.velocity + step
        new_pos = pos + vel * dt
        yaw = math.atan2(vel[1], vel[0]) if math.hypot(vel[0], vel[1]) > 0.3 else state.yaw
        return Kinematics(new_pos, vel, yaw, step / dt)


Mover = WaypointMover | RoadDriver | EvasiveFlyer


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
        self._offset = (0.0, 0.0, float(self.half_extents[2]) if spec.kind in GROUND_KINDS
                        else 0.0)
        self.state = Kinematics()
        self.time_s = 0.0
        self.acceleration = np.zeros(3)

    @property
    def reference_offset(self) -> np.ndarray:
        """Box centre minus the motion reference point, (3,) metres."""
        return np.array(self._offset)

    def reset(self, rng: np.random.Generator) -> None:
        """Restart the motion model from ``rng`` and place the body."""
        self.state = self.mover.reset(rng)
        self.time_s = 0.0
        self.acceleration = np.zeros(3)
        self._place()

    def step(self, dt: float, chaser_position: np.ndarray) -> None:
        """Advance the motion by ``dt`` seconds given the chaser position (3,) and move the body."""
        self.state = self.mover.advance(self.state, dt, chaser_position)
        self.time_s += dt
        blend = 1.0 - math.exp(-dt / ACCEL_FILTER_S)
        old, raw = self.acceleration.tolist(), self.state.acceleration.tolist()
        self.acceleration = np.array([old[i] + blend * (raw[i] - old[i]) for i in range(3)])
        self._place()

    def _place(self) -> None:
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
        """Body to world rotation, PyBullet ``(x, y, z, w)``; drones tilt with acceleration."""
        if self.kind != "drone":
            return (0.0, 0.0, math.sin(self.yaw / 2), math.cos(self.yaw / 2))
        thrust = self.acceleration + np.array([0.0, 0.0, GRAVITY])
        return quaternion_from_rotation(attitude_from_thrust(thrust, self.yaw))

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounds of the oriented box (lower, upper), (3,) each, metres."""
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        hx, hy, hz = self.half_extents
        half = np.array([c * hx + s * hy, s * hx + c * hy, hz])
        return self.position - half, self.position + half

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
            pos = tuple(centre + rot @ np.asarray(local))
            name = f"{self.name} {suffix}"
            if role == "head":
                out.append(SpotLight(pos, tuple(rot @ np.asarray(direction)), HEADLIGHT_CD,
                                     0.15, 0.45, HEADLIGHT_COLOUR, name))
            elif role == "tail":
                out.append(PointLight(pos, BRAKE_CD if braking else TAIL_CD, RED_LIGHT, name))
            elif role == "port":
                out.append(PointLight(pos, NAV_CD, RED_LIGHT, name))
            elif role == "starboard":
                out.append(PointLight(pos, NAV_CD, GREEN_LIGHT, name))
            elif strobe:
                out.append(PointLight(pos, STROBE_CD, (1.0, 1.0, 1.0), name))
        return out


def build_mover(spec: MotionSpec, graph: RoadGraph, obstacles: list[assets.Obstacle],
                ground_z: float) -> Mover:
    """Create the runtime motion model for ``spec`` in a world with ``graph`` and ``obstacles``.

    ``ground_z`` is the height of the road surface, metres (road drivers' reference points).
    """
    if isinstance(spec, WaypointMotion):
        return WaypointMover(spec)
    if isinstance(spec, RoadMotion):
        return RoadDriver(spec, graph, ground_z)
    return EvasiveFlyer(spec, obstacles)
