"""Road graph and the lane paths that vehicles and pedestrians follow on it.

Geometry is 2-D in the world's horizontal plane (x east, y north, metres). Roads
are undirected edges between nodes; traffic keeps to the right: a vehicle going
from node ``a`` to node ``b`` drives on the line offset by ``lane_offset_m`` to the
right of ``a -> b`` (right of direction ``(dx, dy)`` is ``(dy, -dx)``). At a node the
path leaves the incoming lane a little before the node and joins the outgoing lane
after it along a quadratic Bezier curve whose control point is where the two lane
lines meet (a half-circle for a U-turn at a dead end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, required, spec


@dataclass(frozen=True)
class RoadGraph:
    """Roads as an undirected graph (x east, y north, metres)."""

    nodes: np.ndarray = required("Node positions, (N >= 2, 2) float.", unit="m")
    edges: tuple[tuple[int, int], ...] = required(
        "Undirected edges between node indices (no duplicates, no self-loops).", low=0)
    width_m: float = required("Carriageway width (two lanes).", unit="m", low=0.0,
                              low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        nodes = np.asarray(self.nodes, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 2 or len(nodes) < 2:
            raise InvalidValue(f"RoadGraph.nodes must be (N >= 2, 2), got shape {nodes.shape}")
        object.__setattr__(self, "nodes", nodes)
        seen = set()
        for a, b in self.edges:
            if not (0 <= a < len(nodes) and 0 <= b < len(nodes)) or a == b:
                raise InvalidValue(f"RoadGraph.edges has an invalid edge {(a, b)!r}")
            if frozenset((a, b)) in seen:
                raise InvalidValue(f"RoadGraph.edges repeats the edge {(a, b)!r}")
            seen.add(frozenset((a, b)))
        adjacency: list[list[int]] = [[] for _ in nodes]
        for a, b in self.edges:
            adjacency[a].append(b)
            adjacency[b].append(a)
        object.__setattr__(self, "_adjacency", tuple(tuple(sorted(n)) for n in adjacency))

    @staticmethod
    def grid(nx: int, ny: int, spacing_m: float, width_m: float) -> RoadGraph:
        """A rectangular street grid of ``nx`` by ``ny`` blocks centred on the origin."""
        xs = (np.arange(nx + 1) - nx / 2) * spacing_m
        ys = (np.arange(ny + 1) - ny / 2) * spacing_m
        nodes = np.array([(x, y) for x in xs for y in ys])
        edges = []
        for i in range(nx + 1):
            for j in range(ny + 1):
                k = i * (ny + 1) + j
                if j < ny:
                    edges.append((k, k + 1))
                if i < nx:
                    edges.append((k, k + ny + 1))
        return RoadGraph(nodes, tuple(edges), width_m)

    def neighbours(self, node: int) -> tuple[int, ...]:
        """Nodes joined to ``node`` by an edge, sorted."""
        return self._adjacency[node]  # type: ignore[attr-defined]

    def degree(self, node: int) -> int:
        """Number of roads meeting at ``node``."""
        return len(self.neighbours(node))

    def segments(self) -> np.ndarray:
        """Edge centrelines, (E, 2, 2) metres: ``[e, 0]`` start, ``[e, 1]`` end."""
        return np.array([[self.nodes[a], self.nodes[b]] for a, b in self.edges])

    def distance_to_centreline(self, points: object) -> np.ndarray:
        """Distance of each point (K, 2) to the nearest road centreline, (K,) metres."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        seg = self.segments()
        a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
        rel = pts[:, None, :] - a[None]
        t = np.clip(np.einsum("kej,ej->ke", rel, d) / np.einsum("ej,ej->e", d, d), 0.0, 1.0)
        nearest = a[None] + t[..., None] * d[None]
        return np.min(np.linalg.norm(pts[:, None, :] - nearest, axis=-1), axis=1)


def _right(direction: np.ndarray) -> np.ndarray:
    return np.array([direction[1], -direction[0]])


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


@dataclass(frozen=True)
class LaneStyle:
    """How a road user follows the graph."""

    lane_offset_m: float = required("Offset of the path to the right of the centreline (a "
                                    "car: a quarter of the road width; a pedestrian: beyond "
                                    "the kerb).", unit="m")
    cruise_speed_mps: float = required("Speed on straight road.", unit="m/s", low=0.0,
                                       low_open=True)
    lateral_accel_mps2: float = spec(3.0, "Largest lateral acceleration in turns; sets the "
                                     "turn speed min(cruise, sqrt(a_lat R)) from the curve "
                                     "radius R.", unit="m/s^2", low=0.0, low_open=True)
    accel_mps2: float = spec(2.0, "Acceleration / braking that ramps between cruise and turn "
                             "speed.", unit="m/s^2", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)


#: Polyline segments along each turn curve (equal heading change per vertex).
TURN_SAMPLES = 12


def turn_curve(graph: RoadGraph, a: int, b: int, c: int, style: LaneStyle) -> tuple[
        np.ndarray, float]:
    """Path from lane ``a -> b`` to lane ``b -> c`` around node ``b``.

    Returns
    -------
    points : (TURN_SAMPLES + 1, 2) float
        From the exit point of lane ``a -> b`` to the entry point of lane ``b -> c``.
    speed : float
        Speed through the curve, m/s (the cruise speed when nearly straight).
    """
    pa, pb, pc = graph.nodes[a], graph.nodes[b], graph.nodes[c]
    d_in, d_out = _unit(pb - pa), _unit(pc - pb)
    off = style.lane_offset_m
    start = pb - _setback(graph, a, b, style) * d_in + off * _right(d_in)
    end = pb + _setback(graph, c, b, style) * d_out + off * _right(d_out)
    t = np.linspace(0.0, 1.0, TURN_SAMPLES + 1)[:, None]
    cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]
    if a == c:  # U-turn at a dead end: half circle around the node
        centre = 0.5 * (start + end)
        radius = 0.5 * float(np.linalg.norm(end - start))
        phi = np.pi * t[:, 0]
        points = centre + radius * (np.cos(phi)[:, None] * _unit(start - centre)
                                    + np.sin(phi)[:, None] * d_in)
        curve_radius = radius
    elif abs(cross) < 1e-6:  # straight on
        points = start + t * (end - start)
        curve_radius = math.inf
    else:
        # Control point where start + u d_in meets end - w d_out.
        rhs = end - start
        u = (rhs[0] * d_out[1] - rhs[1] * d_out[0]) / cross
        ctrl = start + u * d_in
        # Sample where the tangent turns by equal angles, so every polyline vertex turns
        # the path by the same amount: tangent (1 - t) A + t B is parallel to q when
        # t = (A x q) / (A x q - B x q).
        leg_a, leg_b = ctrl - start, end - ctrl
        angle_a = math.atan2(leg_a[1], leg_a[0])
        turn = math.atan2(cross, float(d_in @ d_out))
        q = angle_a + turn * t[:, 0]
        qx, qy = np.cos(q), np.sin(q)
        ca = leg_a[0] * qy - leg_a[1] * qx
        cb = leg_b[0] * qy - leg_b[1] * qx
        tq = np.clip(ca / np.where(np.abs(ca - cb) > 1e-12, ca - cb, 1.0), 0.0, 1.0)[:, None]
        tq[0], tq[-1] = 0.0, 1.0
        points = (1 - tq) ** 2 * start + 2 * (1 - tq) * tq * ctrl + tq**2 * end
        # Smallest radius of curvature |B'|^3 / |B' x B''| of the quadratic Bezier.
        tt = np.linspace(0.0, 1.0, 65)[:, None]
        d1 = 2 * (1 - tt) * (ctrl - start) + 2 * tt * (end - ctrl)
        d2 = 2 * (end - 2 * ctrl + start)
        bend = np.abs(d1[:, 0] * d2[1] - d1[:, 1] * d2[0])
        curve_radius = float(np.min(np.linalg.norm(d1, axis=1) ** 3 / np.maximum(bend, 1e-12)))
    speed = min(style.cruise_speed_mps, math.sqrt(style.lateral_accel_mps2 * curve_radius))
    return points, speed


def _setback(graph: RoadGraph, other: int, node: int, style: LaneStyle) -> float:
    """Distance before ``node`` where the lane from ``other`` ends (and the turn begins).

    Beyond the junction box (half the road width + 1 m) and beyond the lane offset + 1 m
    (so that a right turn has room to curve), shortened to 30 % of short edges.
    """
    length = float(np.linalg.norm(graph.nodes[node] - graph.nodes[other]))
    box = max(0.5 * graph.width_m, abs(style.lane_offset_m)) + 1.0
    return min(box, 0.3 * length)


def lane_segment(graph: RoadGraph, a: int, b: int, style: LaneStyle) -> np.ndarray:
    """Straight part of lane ``a -> b`` between the two junction setbacks, (2, 2) metres."""
    pa, pb = graph.nodes[a], graph.nodes[b]
    d = _unit(pb - pa)
    shift = style.lane_offset_m * _right(d)
    start = pa + _setback(graph, b, a, style) * d + shift
    return np.array([start, pb - _setback(graph, a, b, style) * d + shift])


def ramp_speeds(start_speed: float, end_speed: float, length: float,
                style: LaneStyle) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths and speeds of a straight piece that ramps to cruise and back.

    Returns ``(s, v)`` knots (both (K,)), ``s`` from 0 to ``length``: accelerate from
    ``start_speed`` to cruise, hold, brake to ``end_speed``, with ramp lengths
    ``(cruise^2 - v^2) / (2 accel)`` shortened proportionally on short pieces.
    """
    cruise = style.cruise_speed_mps
    up = (cruise**2 - start_speed**2) / (2.0 * style.accel_mps2)
    down = (cruise**2 - end_speed**2) / (2.0 * style.accel_mps2)
    if up + down <= length:
        s = [0.0, up, length - down, length]
        v = [start_speed, cruise, cruise, end_speed]
    else:
        # Peak where the two ramps meet (speed squared linear in distance).
        peak_s = (length + (end_speed**2 - start_speed**2) / (2.0 * style.accel_mps2)) / 2.0
        peak_s = min(max(peak_s, 0.0), length)
        peak_v = math.sqrt(max(start_speed**2 + 2.0 * style.accel_mps2 * peak_s,
                               min(start_speed, end_speed) ** 2))
        s = [0.0, peak_s, length]
        v = [start_speed, min(peak_v, cruise), end_speed]
    s_arr, v_arr = np.asarray(s), np.asarray(v)
    keep = np.concatenate([[True], np.diff(s_arr) > 1e-9])
    return s_arr[keep], v_arr[keep]
