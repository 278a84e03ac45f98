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

from adtrack.fields import InvalidField, check_fields, invalid, required, spec

TARGET_KINDS = ("car", "pedestrian", "drone")
GROUND_KINDS = ("car", "pedestrian")

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class WaypointMotion:
    """Follow waypoints with a speed profile (linear in arc length between waypoints)."""

    waypoints: tuple[Vec3, ...] = required(
        "Reference points (east, north, up; see the module docstring); at least 2, "
        "consecutive ones distinct.", unit="m", min_items=2)
    speeds_mps: tuple[float, ...] = required("Speed at each waypoint (one per waypoint).",
                                             unit="m/s", low=0.0, low_open=True)
    loop: bool = spec(False, "Return to the first waypoint and go round again (otherwise "
                      "stop at the last).")

    def __post_init__(self) -> None:
        check_fields(self)
        points = self.waypoints
        for i in range(1, len(points)):
            if np.allclose(points[i], points[i - 1]):
                raise InvalidField(f"WaypointMotion.waypoints[{i}]",
                                   f"got {points[i]}, which repeats it",
                                   f"distinct from waypoints[{i - 1}]")
        if len(self.speeds_mps) != len(points):
            invalid(self, "speeds_mps", f"one speed per waypoint ({len(points)})")


@dataclass(frozen=True)
class RoadMotion:
    """Drive (``lane="drive"``) or walk (``lane="pavement"``) on the world's road graph."""

    cruise_speed_mps: float = spec(9.0, "Speed on straight road.", unit="m/s", low=0.0,
                                   low_open=True)
    lane: str = spec("drive", "Right-hand driving lane (a quarter of the road width right of "
                     "the centreline) or the pavement beyond the right kerb.",
                     choices=("drive", "pavement"))
    lateral_accel_mps2: float = spec(3.0, "Comfort limit of the lateral acceleration in "
                                     "turns.", unit="m/s^2", low=0.0, low_open=True)
    accel_mps2: float = spec(2.0, "Comfort limit of the speed ramps.", unit="m/s^2", low=0.0,
                             low_open=True)
    start_edge: int | None = spec(None, "Road (edge index) to start on; None: random.", low=0)
    start_fraction: float | None = spec(None, "Where along that road to start; None: random "
                                        "in [0.2, 0.8].", low=0.0, high=1.0)
    evade_radius_m: float = spec(0.0, "Chaser distance below which the target evades (0: "
                                 "never).", unit="m", low=0.0)
    evade_speed_mps: float = spec(14.0, "Cruise speed while evading (>= cruise_speed_mps).",
                                  unit="m/s", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.evade_speed_mps < self.cruise_speed_mps:
            invalid(self, "evade_speed_mps", f"at least cruise_speed_mps "
                                             f"({self.cruise_speed_mps:g})")


@dataclass(frozen=True)
class EvasiveFlight:
    """Free flight for a drone target, evading the chaser."""

    start: Vec3 | None = spec(None, "Start position (box centre; east, north, up); None: a "
                              "random free point in the area.", unit="m")
    cruise_speed_mps: float = spec(4.0, "Wandering speed.", unit="m/s", low=0.0, low_open=True)
    evade_speed_mps: float = spec(10.0, "Evading speed.", unit="m/s", low=0.0, low_open=True)
    evade_radius_m: float = spec(25.0, "Chaser distance below which it evades (0: never).",
                                 unit="m", low=0.0)
    max_accel_mps2: float = spec(5.0, "Acceleration limit.", unit="m/s^2", low=0.0,
                                 low_open=True)
    altitude_m: tuple[float, float] = spec((8.0, 30.0), "Lowest and highest altitude of the "
                                           "centre.", unit="m", low=0.0)
    jink_angle_rad: float = spec(0.8, "Heading offset of the jinks while evading.", unit="rad",
                                 low=0.0)
    jink_interval_s: float = spec(1.5, "Mean time between jink direction changes "
                                  "(exponential).", unit="s", low=0.0, low_open=True)
    wander_rate: float = spec(0.4, "Heading random-walk intensity while wandering.",
                              unit="rad/sqrt(s)", low=0.0)
    area_half_m: float = spec(150.0, "Stay within |x|, |y| <= this (a margin of 10 m is "
                              "kept).", unit="m", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        low, high = self.altitude_m
        if low > high:
            invalid(self, "altitude_m", "(low, high) with low <= high")


MotionSpec = WaypointMotion | RoadMotion | EvasiveFlight


@dataclass(frozen=True)
class TargetSpec:
    """One target or distractor."""

    kind: str = required("What it is (sets its size, mesh and lights).", choices=TARGET_KINDS)
    motion: MotionSpec = required("How it moves (RoadMotion for ground kinds, EvasiveFlight "
                                  "for drones only).")
    colour: Vec3 = spec((0.5, 0.05, 0.04), "Main albedo (car paint, clothing, drone body), "
                        "linear RGB.", low=0.0, high=1.0)
    lights_on: bool = spec(True, "Headlights / tail lights / navigation lights on.")
    name: str = spec("", "Name for metadata and errors (empty: the kind).")

    def __post_init__(self) -> None:
        check_fields(self)
        if isinstance(self.motion, RoadMotion) and self.kind not in GROUND_KINDS:
            invalid(self, "motion", f"WaypointMotion or EvasiveFlight for kind {self.kind!r} "
                                    f"(RoadMotion needs a ground kind {GROUND_KINDS})")
        if isinstance(self.motion, EvasiveFlight) and self.kind != "drone":
            invalid(self, "motion", f"WaypointMotion or RoadMotion for kind {self.kind!r} "
                                    "(EvasiveFlight needs kind 'drone')")
        if not self.name:
            object.__setattr__(self, "name", self.kind)
