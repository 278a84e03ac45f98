"""Meshes and the collision body of a world's static scenery.

Turns a :class:`sim.layout.Layout` into the merged visual meshes (roads and junctions,
pavements, building facades, trees, lamp posts, the bridge; colours from a
:class:`sim.assets.Palette`) and one compound static PyBullet collision body. Frames and
units: world x east, y north, z up, metres; albedo linear RGB.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from sim import assets
from sim.assets import Mesh
from sim.layout import Box, Layout

#: Heights of the stacked ground layers over the grass (z = 0), metres: pavement,
#: road surface, junction patches. 6 cm apart so that depth buffers of limited
#: precision (the EGL plugin's) do not mix them at the usual viewing distances.
PAVEMENT_Z = 0.06
ROAD_Z = 0.12
JUNCTION_Z = 0.18
#: Facade tiling: window bay width and floor height, metres.
FACADE_TILE_M = (3.0, 3.2)
CONCRETE = (0.3, 0.3, 0.29)
PAVEMENT_ALBEDO = (0.24, 0.235, 0.23)
BARK = (0.09, 0.06, 0.04)
FOLIAGE = (0.035, 0.08, 0.03)
POLE = (0.2, 0.21, 0.22)
LAMP_LENS = (0.9, 0.85, 0.7)


def road_meshes(layout: Layout) -> tuple[Mesh, Mesh | None]:
    """Road surface mesh (road texture) and pavement mesh (palette UV set by the caller).

    The pavement mesh is None for a layout without pavements (rural).
    """
    graph = layout.graph
    w = graph.width_m
    strips = []
    for a, b in graph.edges:
        strips.append(assets.strip_mesh(graph.nodes[a], graph.nodes[b], w, ROAD_Z, 10.0, 12.0))
    plain_u = 0.25  # a column of the road texture without markings
    octagon = np.array([[math.cos(t), math.sin(t)] for t in np.arange(8) * math.pi / 4 +
                        math.pi / 8]) * (w / 2) / math.cos(math.pi / 8)
    for node in range(len(graph.nodes)):
        c = graph.nodes[node]
        ring = np.column_stack([c + octagon, np.full(8, JUNCTION_Z)])
        verts = np.vstack([[*c, JUNCTION_Z], ring])
        uvs = np.column_stack([plain_u + 0.04 * (verts[:, 0] - c[0]) / w,
                               (verts[:, 1] - c[1]) / 12.0])
        k = np.arange(8)
        tris = np.column_stack([np.zeros(8, int), k + 1, (k + 1) % 8 + 1])
        strips.append(Mesh(verts, np.tile([0.0, 0.0, 1.0], (9, 1)), uvs, tris))
    road = Mesh.concat(strips)
    pavements = []
    if layout.pavement_m > 0:
        pw = w + 2 * layout.pavement_m
        for a, b in graph.edges:
            pa, pb = graph.nodes[a], graph.nodes[b]
            d = (pb - pa) / np.linalg.norm(pb - pa)
            pavements.append(assets.strip_mesh(pa - d * pw / 2, pb + d * pw / 2, pw, PAVEMENT_Z,
                                               10.0, 10.0))
    pavement = Mesh.concat(pavements) if pavements else None
    return road, pavement


def facade_mesh(box: Box, rng: np.random.Generator) -> Mesh:
    """A building's box with facade UVs, shifted by a random whole number of bays.

    The shift (drawn from ``rng``) gives each building another part of the lit-window
    pattern of its facade texture; whole bays keep the windows aligned with the floors.
    """
    bays = np.asarray(assets.FACADE_BAYS)
    block = (FACADE_TILE_M[0] * bays[0], FACADE_TILE_M[1] * bays[1])
    mesh = assets.box_mesh(box.half, tile_m=block, top_uv=assets.FACADE_WALL_UV)
    shift = rng.integers(bays) / bays
    return Mesh(mesh.vertices + np.asarray(box.centre), mesh.normals, mesh.uvs + shift,
                mesh.indices)


def props_mesh(layout: Layout, palette: assets.Palette, pavement: Mesh | None) -> Mesh:
    """Trees, lamp posts, the bridge and pavements, coloured from the palette."""
    parts = []
    bark, leaves = palette.uv(BARK), palette.uv(FOLIAGE)
    pole, lens, concrete = palette.uv(POLE), palette.uv(LAMP_LENS), palette.uv(CONCRETE)
    for tree in layout.trees:
        parts.append(assets.cylinder_mesh(tree.trunk_radius_m, tree.trunk_m + 0.5, bark, 6)
                     .transformed(tree.base))
        radii = (tree.crown_radius_m, tree.crown_radius_m, tree.crown_height_m)
        parts.append(assets.ellipsoid_mesh(radii, leaves, 5, 9).transformed(tree.crown_centre))
    for lamp in layout.lamps:
        parts.append(assets.cylinder_mesh(0.09, lamp.height_m, pole, 6, top_radius=0.06)
                     .transformed(lamp.base))
        arm = np.asarray(lamp.arm)
        length = float(np.linalg.norm(arm))
        mid = np.asarray(lamp.base) + np.array([arm[0] / 2, arm[1] / 2, lamp.height_m])
        yaw = math.atan2(arm[1], arm[0])
        parts.append(assets.box_mesh((length / 2, 0.04, 0.04), pole)
                     .transformed(mid, assets.rotation_z(yaw)))
        head = lamp.head + np.array([0.0, 0.0, 0.1])
        parts.append(assets.box_mesh((0.35, 0.18, 0.08), pole)
                     .transformed(head, assets.rotation_z(yaw)))
        parts.append(assets.box_mesh((0.3, 0.14, 0.01), lens)
                     .transformed(head - np.array([0.0, 0.0, 0.085]), assets.rotation_z(yaw)))
    for box in layout.bridge:
        parts.append(assets.box_mesh(box.half, concrete).transformed(box.centre))
    if pavement is not None:
        flat = palette.uv(PAVEMENT_ALBEDO)
        parts.append(Mesh(pavement.vertices, pavement.normals,
                          np.tile(flat, (len(pavement.vertices), 1)), pavement.indices))
    return Mesh.concat(parts)


def static_collision(client: int, layout: Layout) -> int:
    """One compound static body with the buildings, bridge, trunks, crowns and poles."""
    types, half, radii, lengths, frames = [], [], [], [], []

    def add(shape, position, half_extents=(0.0, 0.0, 0.0), radius=0.0, length=0.0):
        types.append(shape)
        half.append(list(half_extents))
        radii.append(radius)
        lengths.append(length)
        frames.append(list(position))

    for box in (*layout.buildings, *layout.bridge):
        add(p.GEOM_BOX, box.centre, half_extents=box.half)
    for tree in layout.trees:
        b = np.asarray(tree.base)
        add(p.GEOM_CYLINDER, b + np.array([0.0, 0.0, tree.trunk_m / 2]), radius=tree.trunk_radius_m,
            length=tree.trunk_m)
        add(p.GEOM_SPHERE, tree.crown_centre, radius=tree.crown_radius_m)
    for lamp in layout.lamps:
        add(p.GEOM_CYLINDER, np.asarray(lamp.base) + np.array([0.0, 0.0, lamp.height_m / 2]),
            radius=0.09,
            length=lamp.height_m)
    if not types:
        return -1
    shape = p.createCollisionShapeArray(types, radii=radii, halfExtents=half, lengths=lengths,
                                        collisionFramePositions=frames, physicsClientId=client)
    return p.createMultiBody(0.0, shape, assets.hidden_visual(client), physicsClientId=client)
