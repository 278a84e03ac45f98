"""Runtimes of the target motion models: exact path following, road driving, evasive flight.

:func:`build_mover` makes the runtime of a motion spec (:mod:`sim.target_specs`):
:class:`WaypointMover`, :class:`RoadDriver` or :class:`EvasiveFlyer`, each returning the
:class:`Kinematics` of the target's reference point per step. All randomness comes from
the generator passed to ``reset``. Frames and units: world x east, y north, z up (ENU),
metres, seconds; yaw counter-clockwise from east, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from adtrack.errors import InvalidValue
from sim import assets
from sim.roads import LaneStyle, RoadGraph, lane_segment, ramp_speeds, turn_curve
from sim.target_specs import EvasiveFlight, MotionSpec, RoadMotion, Vec3, WaypointMotion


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
        self._arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def knot_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc lengths (K,) m, speeds (K,) m/s and knots (K, 3) m as arrays (:func:`_follow`)."""
        if self._arrays is None:
            self._arrays = (np.array(self._s), np.array(self._speeds), np.array(self._points))
        return self._arrays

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


# Layout of the state vector of :func:`_follow` (path, driver, kinematics, target filter).
_DISTANCE, _SEGMENT, _FINISHED, _SCALE, _YAW, _TIME = 0, 1, 2, 3, 4, 5
_POSITION, _VELOCITY, _RAW_ACCEL, _ACCEL = 6, 9, 12, 15


@dataclass(frozen=True)
class FollowState:
    """What a target carries from step to step besides its mover (:meth:`sim.targets.Target.step`).

    Attributes
    ----------
    time_s : float
        Target time, seconds.
    kinematics : Kinematics
        The mover's last state.
    acceleration : (3,) float
        The low-pass filtered acceleration, m/s^2.
    """

    time_s: float
    kinematics: Kinematics
    acceleration: np.ndarray

    def pack(self) -> np.ndarray:
        """The state vector of :func:`_follow` with these values (path fields left 0)."""
        state = np.zeros(18)
        state[_TIME], state[_YAW] = self.time_s, self.kinematics.yaw
        state[_VELOCITY:_VELOCITY + 3] = self.kinematics.velocity
        state[_ACCEL:_ACCEL + 3] = self.acceleration
        return state


def _unpack(state: np.ndarray) -> tuple[float, Kinematics, np.ndarray]:
    """Time (s), kinematics and filtered acceleration of a :func:`_follow` state vector."""
    kinematics = Kinematics(state[_POSITION:_POSITION + 3].copy(),
                            state[_VELOCITY:_VELOCITY + 3].copy(), float(state[_YAW]),
                            state[_RAW_ACCEL:_RAW_ACCEL + 3].copy())
    return float(state[_TIME]), kinematics, state[_ACCEL:_ACCEL + 3].copy()


@numba.njit(cache=True, nogil=True)
def _follow(start: int, steps: int, dt: float, blend: float, rate: float, lookahead: float,
            waypoint: bool, loop: bool, arc: np.ndarray, speeds: np.ndarray,
            points: np.ndarray, state: np.ndarray) -> int:
    """Steps ``start`` .. ``steps - 1`` of a path follower and its target, in place.

    The arithmetic of :meth:`PathFollower.advance`, :meth:`PathFollower.sample_floats`,
    ``_state`` and :func:`_kinematics` of :class:`WaypointMover` (``waypoint``) or of a
    :class:`RoadDriver` without evasion (its speed scale approaching 1 by ``rate`` per
    step), and the target's acceleration filter (``blend``, :meth:`sim.targets.Target.step`),
    so bit for bit the Python steps: a compiled copy of them, so a change there must be
    made here too (``tests/test_drone_kernel.py`` compares the two). ``state`` holds (see
    ``_DISTANCE`` ...): distance,
    segment, finished, scale, yaw, time, position (3), velocity (3), raw acceleration (3),
    filtered acceleration (3). Returns the first step not taken: ``steps``, or the step
    at which a road driver has less than ``lookahead`` metres of path left (its caller
    plans more and calls again from there).
    """
    last = len(arc) - 1
    distance, segment, finished = state[_DISTANCE], int(state[_SEGMENT]), state[_FINISHED] != 0.0
    scale, yaw, time_s = state[_SCALE], state[_YAW], state[_TIME]
    for k in range(start, steps):
        if arc[last] - distance < lookahead:
            state[_DISTANCE], state[_SEGMENT] = distance, segment
            state[_FINISHED] = 1.0 if finished else 0.0
            state[_SCALE], state[_YAW], state[_TIME] = scale, yaw, time_s
            return k
        if not waypoint:
            scale += min(max(1.0 - scale, -rate), rate)
        # PathFollower.advance(dt, scale)
        remaining = dt
        while remaining > 0.0 and not finished:
            while segment < last - 1 and distance >= arc[segment + 1]:
                segment += 1
            j = segment
            s0, s1 = arc[j], arc[j + 1]
            length = s1 - s0
            if length <= 0.0:
                finished = not loop
                if finished:
                    distance, segment = s1, j
                else:
                    distance, segment = 0.0, 0
                continue
            v0, v1 = speeds[j] * scale, speeds[j + 1] * scale
            g = (v1 - v0) / length
            x = distance - s0
            v = v0 + g * x
            flat = abs(g) < 1e-12
            t_end = (length - x) / v if flat else math.log((v0 + g * length) / v) / g
            if t_end > remaining:
                x_new = x + v * remaining if flat else (v * math.exp(g * remaining) - v0) / g
                distance = s0 + min(x_new, length)
                break
            remaining -= t_end
            distance = s1
            if j + 1 >= last:
                if loop:
                    distance = 0.0
                    segment = 0
                else:
                    finished = True
        if finished:
            distance = arc[last]
        # PathFollower.sample_floats
        while segment < last - 1 and distance >= arc[segment + 1]:
            segment += 1
        j = segment
        s0, s1 = arc[j], arc[j + 1]
        length = max(s1 - s0, 1e-12)
        f = (distance - s0) / length
        speed = 0.0 if finished else speeds[j] + f * (speeds[j + 1] - speeds[j])
        for i in range(3):
            ab = points[j + 1, i] - points[j, i]
            tangent = ab / length
            velocity = tangent * speed if waypoint else tangent * speed * scale
            state[_POSITION + i] = points[j, i] + f * ab
            state[_RAW_ACCEL + i] = (velocity - state[_VELOCITY + i]) / dt
            state[_VELOCITY + i] = velocity
        tx = (points[j + 1, 0] - points[j, 0]) / length
        ty = (points[j + 1, 1] - points[j, 1]) / length
        if not waypoint or math.hypot(tx, ty) > 1e-9:
            yaw = math.atan2(ty, tx)
        # sim.targets.Target.step: time and the acceleration filter
        time_s += dt
        for i in range(3):
            old = state[_ACCEL + i]
            state[_ACCEL + i] = old + blend * (state[_RAW_ACCEL + i] - old)
    state[_DISTANCE], state[_SEGMENT] = distance, segment
    state[_FINISHED] = 1.0 if finished else 0.0
    state[_SCALE], state[_YAW], state[_TIME] = scale, yaw, time_s
    return steps


def _load_path(path: PathFollower, state: np.ndarray, scale: float) -> None:
    """Put ``path``'s place (distance, segment, finished) and the speed ``scale`` in ``state``."""
    state[_DISTANCE], state[_SEGMENT], state[_SCALE] = path.distance, path._segment, scale
    state[_FINISHED] = path.finished


def _store_path(path: PathFollower, state: np.ndarray) -> None:
    """Take ``path``'s place back from a :func:`_follow` state vector."""
    path.distance, path._segment = float(state[_DISTANCE]), int(state[_SEGMENT])
    path.finished = bool(state[_FINISHED])


@numba.njit(cache=True, nogil=True)
def _follow_all(steps: int, dt: float, blend: float, rates: np.ndarray,
                lookaheads: np.ndarray, waypoint: np.ndarray, loop: np.ndarray,
                arcs: np.ndarray, speeds: np.ndarray, points: np.ndarray, first: np.ndarray,
                states: np.ndarray, done: np.ndarray) -> None:
    """:func:`_follow` from step 0 for every row of ``states``, in place.

    Mover ``t`` has the knots ``first[t]:first[t + 1]`` of the concatenated ``arcs``,
    ``speeds`` and ``points``, and its own ``rates``, ``lookaheads``, ``waypoint`` and
    ``loop``; ``done[t]`` receives the first step it did not take.
    """
    for t in range(states.shape[0]):
        a, b = first[t], first[t + 1]
        done[t] = _follow(0, steps, dt, blend, rates[t], lookaheads[t], waypoint[t], loop[t],
                          arcs[a:b], speeds[a:b], points[a:b], states[t])


class PathSteps:
    """Path movers (waypoints, road driving without evasion) stepped over a frame together.

    :meth:`advance` is each mover's ``advance_steps`` with one compiled call for all of
    them (:func:`_follow_all`; a road driver that runs out of planned road then plans
    and finishes its steps alone, as in :meth:`RoadDriver.advance_steps`): the same
    steps, bit for bit, without a call and a state vector per mover. The kinematics
    returned for a frame are views of one array made for that frame.

    Parameters
    ----------
    movers : list of WaypointMover or RoadDriver
        Compiled movers (:attr:`RoadDriver.compiled`).
    """

    def __init__(self, movers: list[WaypointMover | RoadDriver]) -> None:
        if not all(isinstance(m, (WaypointMover, RoadDriver)) and m.compiled for m in movers):
            raise InvalidValue("PathSteps takes waypoint movers and road drivers without "
                               "evasion only")
        self.movers = list(movers)
        count = len(self.movers)
        self._states = np.zeros((count, 18))
        self._done = np.zeros(count, dtype=np.int64)
        self._waypoint = np.array([isinstance(m, WaypointMover) for m in self.movers])
        self._lookaheads = np.array([-math.inf if isinstance(m, WaypointMover) else
                                     m.LOOKAHEAD_M for m in self.movers])
        self._knots: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._joined: tuple[np.ndarray, ...] = ()

    def _joined_knots(self) -> tuple[np.ndarray, ...]:
        """The movers' knots concatenated, remade when one of them replanned or was reset."""
        knots = [m._path.knot_arrays() for m in self.movers]
        if len(knots) != len(self._knots) or any(
                a is not b for a, b in zip(knots, self._knots, strict=True)):
            self._knots = knots
            first = np.cumsum([0] + [len(arc) for arc, _, _ in knots])
            self._joined = (np.concatenate([k[0] for k in knots]),
                            np.concatenate([k[1] for k in knots]),
                            np.concatenate([k[2] for k in knots]), first.astype(np.int64),
                            np.array([m._path.loop for m in self.movers]))
        return self._joined

    def advance(self, starts: list[FollowState], dt: float, blend: float, steps: int,
                chasers: np.ndarray) -> list[tuple[float, Kinematics, np.ndarray]]:
        """Each mover's ``advance_steps(starts[i], dt, blend, steps, chasers)``, together.

        Returns the targets' times (s), kinematics and filtered accelerations, in order.
        """
        if not self.movers:
            return []
        states = self._states
        rates = np.empty(len(self.movers))
        for i, (mover, start) in enumerate(zip(self.movers, starts, strict=True)):
            states[i] = start.pack()
            scale, rates[i] = mover.follow_scale_rate(dt)
            _load_path(mover._path, states[i], scale)
        arcs, speeds, points, first, loop = self._joined_knots()
        _follow_all(steps, dt, blend, rates, self._lookaheads, self._waypoint, loop, arcs,
                    speeds, points, first, states, self._done)
        for i, mover in enumerate(self.movers):
            mover.finish_steps(states[i], int(self._done[i]), dt, blend, steps, chasers)
        out = states.copy()
        return [(float(row[_TIME]), Kinematics(row[_POSITION:_POSITION + 3],
                                               row[_VELOCITY:_VELOCITY + 3], float(row[_YAW]),
                                               row[_RAW_ACCEL:_RAW_ACCEL + 3]),
                 row[_ACCEL:_ACCEL + 3]) for row in out]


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

    #: :meth:`advance_steps` can always run (the chaser plays no part).
    compiled = True

    def advance_steps(self, start: FollowState, dt: float, blend: float, steps: int,
                      chasers: np.ndarray) -> tuple[float, Kinematics, np.ndarray]:
        """``steps`` calls of :meth:`advance` and the target's filter, compiled (:func:`_follow`).

        The chasers are ignored. Returns the target's time (s), kinematics and filtered
        acceleration.
        """
        path, state = self._path, start.pack()
        _load_path(path, state, 1.0)
        arc, speeds, points = path.knot_arrays()
        done = _follow(0, steps, dt, blend, 0.0, -math.inf, True, path.loop, arc, speeds,
                       points, state)
        self.finish_steps(state, done, dt, blend, steps, chasers)
        return _unpack(state)

    def follow_scale_rate(self, dt: float) -> tuple[float, float]:
        """The speed scale and its rate per step of :func:`_follow`: 1 and 0 (fixed speeds)."""
        return 1.0, 0.0

    def finish_steps(self, state: np.ndarray, done: int, dt: float, blend: float, steps: int,
                     chasers: np.ndarray) -> None:
        """Take the path's place back after :func:`_follow` (a waypoint path takes every step)."""
        _store_path(self._path, state)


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
            raise InvalidValue(f"RoadMotion.start_edge must be < {len(graph.edges)} (edges in the "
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
        self._plan_ahead()
        self._path.advance(dt, self._scale)
        return self._state(state, dt)

    def _plan_ahead(self) -> None:
        """Plan roads until :attr:`LOOKAHEAD_M` of path lies ahead."""
        while self._path.remaining_m < self.LOOKAHEAD_M:
            lane = lane_segment(self.graph, self._prev, self._node, self.style)
            points, speeds = self._plan(self._path.end_point[:2], lane[1], self._entry_speed)
            self._path.extend(self._lift(points), speeds)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`advance_steps` can run (no evasion: the chaser plays no part)."""
        return self.spec.evade_radius_m == 0.0

    def advance_steps(self, start: FollowState, dt: float, blend: float, steps: int,
                      chasers: np.ndarray) -> tuple[float, Kinematics, np.ndarray]:
        """``steps`` calls of :meth:`advance` and the target's filter, compiled (:func:`_follow`).

        Only without evasion (:attr:`compiled`); ``chasers`` (steps, 3) are the chaser's
        positions at each step (m: only the last is kept). Returns the target's time (s),
        kinematics and filtered acceleration.
        """
        scale, rate = self.follow_scale_rate(dt)
        path, state = self._path, start.pack()
        _load_path(path, state, scale)
        arc, speeds, points = path.knot_arrays()
        done = _follow(0, steps, dt, blend, rate, self.LOOKAHEAD_M, False, path.loop, arc,
                       speeds, points, state)
        self.finish_steps(state, done, dt, blend, steps, chasers)
        return _unpack(state)

    def follow_scale_rate(self, dt: float) -> tuple[float, float]:
        """The speed scale now and its approach to 1 per step of ``dt`` s (:func:`_follow`)."""
        return self._scale, self.spec.accel_mps2 / self.spec.cruise_speed_mps * dt

    def finish_steps(self, state: np.ndarray, done: int, dt: float, blend: float, steps: int,
                     chasers: np.ndarray) -> None:
        """After :func:`_follow` stopped at step ``done``: plan roads and run the rest, in place.

        Takes the path's place and the speed scale back from ``state`` and keeps the last
        chaser position.
        """
        path = self._path
        _store_path(path, state)
        rate = self.spec.accel_mps2 / self.spec.cruise_speed_mps * dt
        while done < steps:
            self._plan_ahead()
            state[_SEGMENT] = path._segment
            arc, speeds, points = path.knot_arrays()
            done = _follow(done, steps, dt, blend, rate, self.LOOKAHEAD_M, False, path.loop,
                           arc, speeds, points, state)
            _store_path(path, state)
        self._scale = float(state[_SCALE])
        self._chaser = np.asarray(chasers[-1], dtype=float)


# Packed EvasiveFlight values of :func:`_evade`, and the flyer's own state there.
_EVADE_RADIUS, _JINK_ANGLE, _EVADE_SPEED, _WANDER, _CRUISE, _AREA_LIMIT = 0, 1, 2, 3, 4, 5
_ALT_LOW, _ALT_HIGH, _MAX_ACCEL, _JINK_INTERVAL, _REACH = 6, 7, 8, 9, 10
_HEADING, _JINK_SIGN, _NEXT_JINK, _CLIMB = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True)
def _path_blocked(x: float, y: float, z: float, heading: float, reach: float,
                  fractions: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """:meth:`EvasiveFlyer._path_blocked` from ``(x, y, z)`` (m), compiled."""
    sx, sy, sz = math.cos(heading) * reach, math.sin(heading) * reach, 0.0 * reach
    for f in fractions:
        qx, qy, qz = x + f * sx, y + f * sy, z + f * sz
        for o in range(lower.shape[0]):
            if (lower[o, 0] < qx < upper[o, 0] and lower[o, 1] < qy < upper[o, 1]
                    and lower[o, 2] < qz < upper[o, 2]):
                return True
    return False


@numba.njit(cache=True, nogil=True)
def _evade(dt: float, blend: float, chasers: np.ndarray, params: np.ndarray,
           turns: np.ndarray, fractions: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           rng: np.random.Generator, flyer: np.ndarray, state: np.ndarray) -> None:
    """``len(chasers)`` steps of :meth:`EvasiveFlyer.advance` and the target's filter, in place.

    The same arithmetic and the same draws from ``rng`` in the same order (numba's
    Generator methods are NumPy's); the two norms are ``sqrt`` of ``np.dot``, as
    :func:`numpy.linalg.norm` computes them, so the steps are the Python steps bit for
    bit where the dot products agree (the same BLAS). A compiled copy: a change to
    :meth:`EvasiveFlyer.advance` must be made here too (``tests/test_drone_kernel.py``
    compares them). ``params``: the packed spec (``_EVADE_RADIUS`` ...); ``turns``: 0
    then :attr:`EvasiveFlyer.TURNS`; ``flyer``: heading, jink sign, time to the next
    jink, climb; ``state``: the layout of :func:`_follow` (time, yaw, position,
    velocity, raw and filtered acceleration).
    """
    away = np.empty(2)
    step = np.empty(3)
    max_dv = params[_MAX_ACCEL] * dt
    for k in range(chasers.shape[0]):
        px, py, pz = state[_POSITION], state[_POSITION + 1], state[_POSITION + 2]
        away[0], away[1] = px - chasers[k, 0], py - chasers[k, 1]
        dist = math.sqrt(np.dot(away, away))
        flyer[_NEXT_JINK] -= dt
        if flyer[_NEXT_JINK] <= 0.0:
            flyer[_JINK_SIGN] = -flyer[_JINK_SIGN]
            flyer[_NEXT_JINK] = rng.exponential(params[_JINK_INTERVAL])
            flyer[_CLIMB] = rng.uniform(-1.0, 1.0)
        if params[_EVADE_RADIUS] > 0.0 and dist < params[_EVADE_RADIUS]:
            heading = math.atan2(away[1], away[0]) + flyer[_JINK_SIGN] * params[_JINK_ANGLE]
            speed = params[_EVADE_SPEED]
        else:
            heading = flyer[_HEADING] + params[_WANDER] * math.sqrt(dt) * rng.standard_normal()
            speed = params[_CRUISE]
        if abs(px) > params[_AREA_LIMIT] or abs(py) > params[_AREA_LIMIT]:
            heading = math.atan2(-py, -px)
        for turn in turns:
            if not _path_blocked(px, py, pz, heading + turn, params[_REACH], fractions, lower,
                                 upper):
                heading += turn
                break
        flyer[_HEADING] = heading
        vz = 0.3 * speed * flyer[_CLIMB]
        if pz < params[_ALT_LOW] + 1.0:
            vz = abs(vz) + 0.5
        elif pz > params[_ALT_HIGH] - 1.0:
            vz = -abs(vz) - 0.5
        step[0] = speed * math.cos(heading) - state[_VELOCITY]
        step[1] = speed * math.sin(heading) - state[_VELOCITY + 1]
        step[2] = vz - state[_VELOCITY + 2]
        norm = math.sqrt(np.dot(step, step))
        if norm > max_dv:
            scale = max_dv / norm
            for i in range(3):
                step[i] *= scale
        for i in range(3):
            state[_VELOCITY + i] += step[i]
            state[_POSITION + i] += state[_VELOCITY + i] * dt
            state[_RAW_ACCEL + i] = step[i] / dt
        vx, vy = state[_VELOCITY], state[_VELOCITY + 1]
        if math.hypot(vx, vy) > 0.3:
            state[_YAW] = math.atan2(vy, vx)
        # sim.targets.Target.step: time and the acceleration filter
        state[_TIME] += dt
        for i in range(3):
            old = state[_ACCEL + i]
            state[_ACCEL + i] = old + blend * (state[_RAW_ACCEL + i] - old)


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
        self._params = np.array([
            spec.evade_radius_m, spec.jink_angle_rad, spec.evade_speed_mps, spec.wander_rate,
            spec.cruise_speed_mps, spec.area_half_m - 10.0, spec.altitude_m[0],
            spec.altitude_m[1], spec.max_accel_mps2, spec.jink_interval_s, self._reach_m])
        self._turns = np.array((0.0, *self.TURNS))
        self._fractions = np.ascontiguousarray(self._PATH_FRACTIONS[:, 0])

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

    #: :meth:`advance_steps` can always run (:func:`_evade`).
    compiled = True

    def advance_steps(self, start: FollowState, dt: float, blend: float, steps: int,
                      chasers: np.ndarray) -> tuple[float, Kinematics, np.ndarray]:
        """``steps`` calls of :meth:`advance` and the target's filter, compiled (:func:`_evade`).

        ``chasers`` (steps, 3): the chaser's position at each step, metres. Returns the
        target's time (s), kinematics and filtered acceleration.
        """
        state = start.pack()
        state[_POSITION:_POSITION + 3] = start.kinematics.position
        flyer = np.array([self._heading, self._jink_sign, self._next_jink, self._climb])
        _evade(dt, blend, np.ascontiguousarray(chasers[:steps], dtype=np.float64),
               self._params, self._turns, self._fractions, self._grown_lower,
               self._grown_upper, self._rng, flyer, state)
        self._heading, self._jink_sign, self._next_jink, self._climb = flyer.tolist()
        return _unpack(state)


Mover = WaypointMover | RoadDriver | EvasiveFlyer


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
