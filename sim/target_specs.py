"""What a target is and how it moves, as validated configuration (no PyBullet).

:class:`TargetSpec` names a target's kind (car, pedestrian, drone), colour and motion;
the motion specs are :class:`WaypointMotion`, :class:`RoadMotion` and
:class:`EvasiveFlight` (their runtimes are in :mod:`sim.movers`, the bodies in
:mod:`sim.targets`). Frames and units: world x east, y north, z up (ENU), metres,
seconds, radians; waypoints are reference points (see :mod:`sim.targets`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from sim import validation as check

TARGET_KINDS = ("car", "pedestrian", "drone")
GROUND_KINDS = ("car", "pedestrian")

Vec3 = tuple[float, float, float]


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
            raise InvalidValue(f"{owner}.waypoints needs at least 2 points, got {len(points)}")
        for i in range(1, len(points)):
            if np.allclose(points[i], points[i - 1]):
                raise InvalidValue(f"{owner}.waypoints[{i}] repeats the previous point {points[i]}")
        speeds = tuple(
            check.positive(owner, f"speeds_mps[{i}]", v) for i, v in enumerate(self.speeds_mps)
        )
        if len(speeds) != len(points):
            raise InvalidValue(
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
            raise InvalidValue(f"{owner}.altitude_m must be (low, high) with low <= high, "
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
            raise InvalidType(f"{owner}.motion must be WaypointMotion, RoadMotion or "
                            f"EvasiveFlight, got {type(self.motion).__name__}")
        if isinstance(self.motion, RoadMotion) and self.kind not in GROUND_KINDS:
            raise InvalidValue(f"{owner}.motion RoadMotion needs a ground kind {GROUND_KINDS}, "
                             f"got kind {self.kind!r}")
        if isinstance(self.motion, EvasiveFlight) and self.kind != "drone":
            raise InvalidValue(f"{owner}.motion EvasiveFlight needs kind 'drone', "
                             f"got kind {self.kind!r}")
        colour = check.vector(owner, "colour", self.colour, 3, low=0.0)
        if max(colour) > 1.0:
            raise InvalidValue(f"{owner}.colour must be albedo in [0, 1], got {self.colour!r}")
        object.__setattr__(self, "colour", colour)
        if not self.name:
            object.__setattr__(self, "name", self.kind)
