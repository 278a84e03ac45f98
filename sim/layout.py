"""The static scenery of a world as data: its configuration and its generation.

:class:`LayoutConfig` fixes the scenery (an urban street grid or a rural road network,
buildings, a bridge, trees, street lamps, with its own ``layout_seed``);
:func:`build_layout` turns it into a :class:`Layout` of named boxes, trees and lamp posts
on a :class:`sim.roads.RoadGraph`, without PyBullet. Frames and units: world x east,
y north, z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adtrack.fields import check_fields, invalid, spec, spec_factory
from sim import assets
from sim.assets import Obstacle
from sim.emissive import EmissiveConfig
from sim.lamps import LampConfig
from sim.roads import RoadGraph

#: Pavement width each side of a road (urban layouts), metres.
PAVEMENT_M = 3.0
#: Facade wall albedo of the building styles (linear RGB).
FACADE_WALLS = ((0.32, 0.3, 0.27), (0.22, 0.2, 0.19), (0.4, 0.38, 0.36))


LAYOUT_KINDS = ("urban", "rural")


@dataclass(frozen=True)
class LayoutConfig:
    """Static scenery (world frame, metres)."""

    kind: str = spec("urban", "A street grid with blocks of buildings, a park and street lamps "
                     "(urban), or a country road with a junction, a few farm buildings, "
                     "hedgerow trees and groves (rural).", choices=LAYOUT_KINDS)
    blocks: tuple[int, int] = spec((3, 3), "Urban only: blocks east-west and north-south.",
                                   low=1)
    block_m: float = spec(70.0, "Urban only: distance between road centrelines (at least the "
                          "road width + 20).", unit="m")
    road_width_m: float = spec(8.0, "Carriageway width.", unit="m", low=0.0, low_open=True)
    building_height_m: tuple[float, float] = spec((8.0, 32.0), "Range of building heights "
                                                  "(low, high).", unit="m", low=2.0)
    trees: int = spec(30, "Number of trees (urban: park and street trees; rural: hedgerows "
                      "and groves).", low=0)
    bridge: bool = spec(True, "Put a bridge across a road (a deck with two abutments; the "
                        "road runs under it).")
    lamps: LampConfig | None = spec_factory(LampConfig, "Street lamps (None: no lamps at all).")
    margin_m: float = spec(60.0, "Grass beyond the outermost roads.", unit="m", low=10.0)
    layout_seed: int = spec(0, "Seed of the scenery (fixed across World.reset).", low=0)
    emissive: EmissiveConfig | None = spec_factory(
        EmissiveConfig, "Lit windows, shop signs and LED strips (None: nothing emits).")

    def __post_init__(self) -> None:
        check_fields(self)
        least = self.road_width_m + 2 * PAVEMENT_M + 14
        if self.block_m < least:
            invalid(self, "block_m", f"at least road_width_m + {2 * PAVEMENT_M + 14:g} "
                                     f"({least:g})")
        low, high = self.building_height_m
        if low > high:
            invalid(self, "building_height_m", "(low, high) with low <= high")


@dataclass(frozen=True)
class Box:
    """A named axis-aligned solid box: centre and half sizes (3,) each, metres."""

    name: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    style: int = 0

    def obstacle(self) -> Obstacle:
        """The box as an :class:`Obstacle`."""
        c, h = np.asarray(self.centre), np.asarray(self.half)
        return Obstacle(self.name, tuple(c - h), tuple(c + h))


@dataclass(frozen=True)
class Tree:
    """A tree: trunk cylinder from ``base`` up ``trunk_m``, ellipsoidal crown above it."""

    name: str
    base: tuple[float, float, float]
    trunk_m: float
    trunk_radius_m: float
    crown_radius_m: float
    crown_height_m: float

    @property
    def crown_centre(self) -> np.ndarray:
        """Centre of the crown ellipsoid (3,), metres."""
        return np.asarray(self.base) + np.array([0.0, 0.0, self.trunk_m + self.crown_height_m])

    def obstacles(self) -> list[Obstacle]:
        """Trunk and crown bounds."""
        b = np.asarray(self.base)
        r = self.trunk_radius_m
        c = self.crown_centre
        crown = np.array([self.crown_radius_m, self.crown_radius_m, self.crown_height_m])
        return [
            Obstacle(f"{self.name} trunk", (b[0] - r, b[1] - r, b[2]),
                     (b[0] + r, b[1] + r, b[2] + self.trunk_m)),
            Obstacle(f"{self.name} crown", tuple(c - crown), tuple(c + crown)),
        ]


@dataclass(frozen=True)
class StreetLamp:
    """A lamp post at ``base`` with an arm reaching ``arm`` (2,) metres to the luminaire."""

    name: str
    base: tuple[float, float, float]
    arm: tuple[float, float]
    height_m: float

    @property
    def head(self) -> np.ndarray:
        """Luminaire position (3,), metres (just below the lamp head)."""
        return np.asarray(self.base) + np.array([self.arm[0], self.arm[1], self.height_m - 0.15])

    def obstacles(self) -> list[Obstacle]:
        """Pole bounds (the thin arm is not an obstacle)."""
        b = np.asarray(self.base)
        return [Obstacle(f"{self.name} pole", (b[0] - 0.1, b[1] - 0.1, b[2]),
                         (b[0] + 0.1, b[1] + 0.1, b[2] + self.height_m))]


@dataclass(frozen=True)
class Layout:
    """The static scenery of a world as data (no PyBullet)."""

    graph: RoadGraph
    half_extent_m: float
    buildings: tuple[Box, ...]
    bridge: tuple[Box, ...]
    trees: tuple[Tree, ...]
    lamps: tuple[StreetLamp, ...]
    pavement_m: float

    def obstacles(self) -> list[Obstacle]:
        """Every solid static object as a named box."""
        out = [b.obstacle() for b in (*self.buildings, *self.bridge)]
        for tree in self.trees:
            out.extend(tree.obstacles())
        for lamp in self.lamps:
            out.extend(lamp.obstacles())
        return out


def _clear_of(boxes: list[Box], centre: np.ndarray, half: np.ndarray, margin: float) -> bool:
    found = assets.ObstacleSet([b.obstacle() for b in boxes])
    return found.overlapping(centre - half, centre + half, margin).size == 0


def _bridge_boxes(centre_xy: np.ndarray, along: np.ndarray, road_width: float,
                  clearance: float = 5.5) -> tuple[Box, ...]:
    """Deck across a road running along ``along`` (a unit axis vector) at ``centre_xy``."""
    across = np.array([abs(along[1]), abs(along[0])])
    span = road_width / 2 + PAVEMENT_M + 2.0
    deck_half = 3.0 * np.abs(along) + (span + 2.0) * across
    deck = Box("bridge deck", (*centre_xy, clearance + 0.5), (*deck_half, 0.5))
    parts = [deck]
    for side in (1.0, -1.0):
        c = centre_xy + side * (span + 1.0) * across
        half = 3.0 * np.abs(along) + 1.0 * across
        name = f"bridge abutment {'north/east' if side > 0 else 'south/west'}"
        parts.append(Box(name, (*c, clearance / 2), (*half, clearance / 2)))
    return tuple(parts)


def _lamps_along(graph: RoadGraph, cfg: LampConfig, blocked: list[Box],
                 setback: float) -> list[StreetLamp]:
    lamps: list[StreetLamp] = []
    offset = graph.width_m / 2 + 0.6
    for a, b in graph.edges:
        pa, pb = graph.nodes[a], graph.nodes[b]
        length = float(np.linalg.norm(pb - pa))
        d = (pb - pa) / length
        right = np.array([d[1], -d[0]])
        n = int((length - 2 * setback) // cfg.spacing_m) + 1
        for k in range(n):
            s = setback + (length - 2 * setback - (n - 1) * cfg.spacing_m) / 2 + k * cfg.spacing_m
            side = 1.0 if (k + a) % 2 == 0 else -1.0
            base = pa + s * d + side * offset * right
            if not _clear_of(blocked, np.array([*base, 3.0]), np.array([0.5, 0.5, 3.0]), 4.0):
                continue
            arm = -side * 1.5 * right
            lamps.append(StreetLamp(f"lamp {len(lamps)}", (*base, 0.0), tuple(arm),
                                    cfg.height_m))
    return lamps


def _random_tree(rng: np.random.Generator, name: str, xy: np.ndarray) -> Tree:
    trunk = float(rng.uniform(2.0, 3.5))
    return Tree(name, (float(xy[0]), float(xy[1]), 0.0), trunk, float(rng.uniform(0.15, 0.25)),
                float(rng.uniform(1.6, 2.6)), float(rng.uniform(2.0, 3.0)))


def _place_trees(rng: np.random.Generator, count: int, sample, graph: RoadGraph,
                 boxes: list[Box], trees: list[Tree], road_clear: float) -> None:
    """Add up to ``count`` trees at points drawn by ``sample()`` clear of roads, boxes, trees."""
    for _ in range(count * 30):
        if count <= 0:
            return
        xy = sample()
        if graph.distance_to_centreline(xy)[0] < road_clear:
            continue
        if not _clear_of(boxes, np.array([*xy, 3.0]), np.array([2.7, 2.7, 3.0]), 0.5):
            continue
        if any(np.hypot(*(xy - np.asarray(t.base[:2]))) < 5.0 for t in trees):
            continue
        trees.append(_random_tree(rng, f"tree {len(trees)}", xy))
        count -= 1


def build_layout(config: LayoutConfig) -> Layout:
    """Generate the static scenery for ``config`` (deterministic in ``config.layout_seed``)."""
    rng = np.random.default_rng(config.layout_seed)
    if config.kind == "urban":
        return _urban_layout(config, rng)
    return _rural_layout(config, rng)


def _urban_layout(config: LayoutConfig, rng: np.random.Generator) -> Layout:
    nx, ny = config.blocks
    w = config.road_width_m
    graph = RoadGraph.grid(nx, ny, config.block_m, w)
    half_extent = max(nx, ny) * config.block_m / 2 + config.margin_m
    cells = [(i, j) for i in range(nx) for j in range(ny)]
    park = cells[int(rng.integers(len(cells)))]
    bridge: tuple[Box, ...] = ()
    if config.bridge:
        inner = [e for e in graph.edges
                 if all(graph.degree(n) == 4 for n in e)] or list(graph.edges)
        edge = inner[int(rng.integers(len(inner)))]
        pa, pb = graph.nodes[edge[0]], graph.nodes[edge[1]]
        bridge = _bridge_boxes((pa + pb) / 2, (pb - pa) / np.linalg.norm(pb - pa), w)
    lot_half = config.block_m / 2 - w / 2 - PAVEMENT_M - 1.0
    buildings: list[Box] = []
    lo_h, hi_h = config.building_height_m
    for i, j in cells:
        if (i, j) == park:
            continue
        centre = (np.array([i + 0.5, j + 0.5]) - np.array([nx, ny]) / 2) * config.block_m
        splits = (2, 2) if rng.random() < 0.6 else (1, 2) if rng.random() < 0.5 else (2, 1)
        sub = 2 * lot_half / np.array(splits)
        for a in range(splits[0]):
            for b in range(splits[1]):
                c = centre - lot_half + sub * (np.array([a, b]) + 0.5)
                half_xy = sub / 2 - rng.uniform(0.5, 2.5, 2)
                height = float(rng.uniform(lo_h, hi_h))
                box_c, box_h = np.array([*c, height / 2]), np.array([*half_xy, height / 2])
                if not _clear_of(list(bridge), box_c, box_h, 1.0):
                    continue
                buildings.append(Box(f"building {len(buildings)}", tuple(box_c), tuple(box_h),
                                     int(rng.integers(len(FACADE_WALLS)))))
    solid = buildings + list(bridge)
    lamps = [] if config.lamps is None else _lamps_along(graph, config.lamps, list(bridge), w)
    trees: list[Tree] = []
    park_centre = (np.array(park) + 0.5 - np.array([nx, ny]) / 2) * config.block_m
    n_park = config.trees * 2 // 3
    _place_trees(rng, n_park, lambda: park_centre + rng.uniform(-lot_half, lot_half, 2), graph,
                 solid, trees, w / 2 + PAVEMENT_M + 1.5)
    lamp_boxes = [Box(o.name, tuple((np.asarray(o.lower) + o.upper) / 2),
                      tuple((np.asarray(o.upper) - o.lower) / 2))
                  for lamp in lamps for o in lamp.obstacles()]

    def street_point() -> np.ndarray:
        a, b = graph.edges[int(rng.integers(len(graph.edges)))]
        pa, pb = graph.nodes[a], graph.nodes[b]
        d = (pb - pa) / np.linalg.norm(pb - pa)
        side = 1.0 if rng.random() < 0.5 else -1.0
        return pa + rng.uniform(0.15, 0.85) * (pb - pa) + side * (
            w / 2 + PAVEMENT_M - 0.5) * np.array([d[1], -d[0]])

    _place_trees(rng, config.trees - len(trees), street_point, graph, solid + lamp_boxes, trees,
                 w / 2 + PAVEMENT_M - 0.6)
    return Layout(graph, half_extent, tuple(buildings), bridge, tuple(trees), tuple(lamps),
                  PAVEMENT_M)


def _rural_layout(config: LayoutConfig, rng: np.random.Generator) -> Layout:
    w = config.road_width_m
    nodes = np.array([
        [-180.0, 0.0], [-120.0, 0.0], [-60.0, 0.0], [0.0, 0.0], [60.0, 0.0], [120.0, 18.0],
        [180.0, 50.0],                       # main road, bending north-east
        [60.0, 70.0], [85.0, 130.0],          # side road north from the junction at node 4
        [-65.0, -70.0], [-90.0, -140.0],     # farm track south from node 2
    ])
    edges = ((0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (4, 7), (7, 8), (2, 9), (9, 10))
    graph = RoadGraph(nodes, edges, w)
    half_extent = 180.0 + config.margin_m
    bridge = _bridge_boxes(np.array([-30.0, 0.0]), np.array([1.0, 0.0]), w) if config.bridge \
        else ()
    buildings: list[Box] = []
    lo_h, hi_h = config.building_height_m
    farm_sites = ([20.0, 22.0], [32.0, 30.0], [-100.0, -25.0], [95.0, 60.0], [-40.0, -80.0])
    for site in farm_sites:
        half_xy = rng.uniform(4.0, 9.0, 2)
        height = float(rng.uniform(lo_h, min(hi_h, lo_h + 6.0)))
        c = np.array([*site, height / 2])
        h = np.array([*half_xy, height / 2])
        if graph.distance_to_centreline(site)[0] > w / 2 + max(half_xy) * 1.5 + 2.0 and _clear_of(
                buildings + list(bridge), c, h, 3.0):
            buildings.append(Box(f"building {len(buildings)}", tuple(c), tuple(h),
                                 int(rng.integers(len(FACADE_WALLS)))))
    solid = buildings + list(bridge)
    lamps = [] if config.lamps is None else _lamps_along(graph, config.lamps, list(bridge), w)
    trees: list[Tree] = []
    hedge = config.trees // 2

    def hedge_point() -> np.ndarray:
        a, b = graph.edges[int(rng.integers(len(graph.edges)))]
        pa, pb = graph.nodes[a], graph.nodes[b]
        d = (pb - pa) / np.linalg.norm(pb - pa)
        side = 1.0 if rng.random() < 0.5 else -1.0
        return pa + rng.uniform(0.05, 0.95) * (pb - pa) + side * rng.uniform(
            w / 2 + 3.0, w / 2 + 6.0) * np.array([d[1], -d[0]])

    _place_trees(rng, hedge, hedge_point, graph, solid, trees, w / 2 + 2.5)
    groves = rng.uniform(-140.0, 140.0, (3, 2))

    def grove_point() -> np.ndarray:
        return groves[int(rng.integers(len(groves)))] + rng.normal(0.0, 15.0, 2)

    _place_trees(rng, config.trees - len(trees), grove_point, graph, solid, trees, w / 2 + 3.0)
    return Layout(graph, half_extent, tuple(buildings), tuple(bridge), tuple(trees), tuple(lamps),
                  0.0)
