"""Procedural assets: triangle meshes with UVs, a colour palette texture, tiling textures.

Everything the world shows is made here from primitives; no mesh or image file is
read. Conventions:

* Meshes are in metres, in the frame of the body they are attached to; triangles
  are counter-clockwise seen from outside; normals are unit length.
* Albedo: texture texels hold linear albedo ``rho`` as ``round(255 * rho)`` and
  bodies get ``rgbaColor = (1, 1, 1, 1)``, so an unlit render (ambient 1, diffuse 0,
  specular 0) returns ``255 * rho`` per channel. PyBullet multiplies texel and
  ``rgbaColor``, and textures wrap (repeat) outside ``[0, 1]``.
* A :class:`Palette` is one texture of flat colour patches; a mesh part coloured
  from it maps all its vertices to the centre of one patch. Tiling textures
  (grass, asphalt, facades) use metric UVs instead (``u = metres / tile``).

Meshes reach PyBullet as OBJ files (:class:`AssetBuilder`), which both the CPU
renderer and the EGL plugin draw (the plugin ignores vertex-array meshes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from adtrack.errors import InvalidValue

Colour = tuple[float, float, float]

@dataclass(frozen=True)
class Mesh:
    """An indexed triangle mesh.

    Attributes
    ----------
    vertices : (N, 3) float64
        Positions, metres.
    normals : (N, 3) float64
        Unit normals.
    uvs : (N, 2) float64
        Texture coordinates.
    indices : (M, 3) int64
        Triangles, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    indices: np.ndarray

    def transformed(self, position: object = (0.0, 0.0, 0.0),
                    rotation: np.ndarray | None = None) -> Mesh:
        """Return the mesh rotated by ``rotation`` (3, 3) then moved to ``position`` (3,)."""
        rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        return Mesh(
            self.vertices @ rot.T + np.asarray(position, dtype=float),
            self.normals @ rot.T,
            self.uvs,
            self.indices,
        )

    @staticmethod
    def concat(meshes: list[Mesh]) -> Mesh:
        """Join meshes into one (indices renumbered)."""
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        return Mesh(
            np.concatenate([m.vertices for m in meshes]),
            np.concatenate([m.normals for m in meshes]),
            np.concatenate([m.uvs for m in meshes]),
            np.concatenate([m.indices + o for m, o in zip(meshes, offsets, strict=True)]),
        )


@dataclass(frozen=True)
class Obstacle:
    """A named static solid as an axis-aligned box (world frame, metres).

    Attributes
    ----------
    name : str
        Human-readable name used in error messages (``"building 3"``).
    lower, upper : (3,) float
        Opposite corners, ``lower <= upper`` element-wise.
    """

    name: str
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]


class ObstacleSet:
    """Many obstacles as arrays, for vectorised point tests.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The boxes (may be empty).
    """

    def __init__(self, obstacles: list[Obstacle]) -> None:
        self.obstacles = list(obstacles)
        self.lower = np.array([o.lower for o in self.obstacles], dtype=float).reshape(-1, 3)
        self.upper = np.array([o.upper for o in self.obstacles], dtype=float).reshape(-1, 3)

    def overlapping(self, lower: object, upper: object, margin: float = 0.0) -> np.ndarray:
        """Indices of the obstacles (grown by ``margin``) that meet a box.

        The box is ``[lower, upper]``, (3,) each; a point is the box ``[point, point]``.
        """
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        hit = np.all((hi > self.lower - margin) & (lo < self.upper + margin), axis=1)
        return np.flatnonzero(hit)

    def first_overlap(self, lower: object, upper: object,
                      margin: float = 0.0) -> Obstacle | None:
        """The first obstacle that :meth:`overlapping` finds, or None."""
        hits = self.overlapping(lower, upper, margin)
        return self.obstacles[int(hits[0])] if hits.size else None


def rotation_z(yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +z by ``yaw`` radians (counter-clockwise from above)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quad_mesh(corners: np.ndarray, uvs: np.ndarray) -> Mesh:
    """One planar quad from 4 corners (4, 3) counter-clockwise seen from the front, UVs (4, 2)."""
    corners = np.asarray(corners, dtype=float)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    return Mesh(corners, np.tile(normal, (4, 1)), np.asarray(uvs, dtype=float),
                np.array([[0, 1, 2], [0, 2, 3]]))


def grid_mesh(x0: float, y0: float, x1: float, y1: float, z: float, cell_m: float,
              tile_m: tuple[float, float]) -> Mesh:
    """Horizontal upward-facing rectangle split into cells of about ``cell_m`` metres.

    UVs are world metres divided by ``tile_m`` (u along x, v along y). Splitting keeps
    triangles small, which the CPU renderer needs when the camera is close.
    """
    nx = max(1, math.ceil((x1 - x0) / cell_m))
    ny = max(1, math.ceil((y1 - y0) / cell_m))
    xs, ys = np.meshgrid(np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1), indexing="ij")
    vertices = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)])
    uvs = np.column_stack([xs.ravel() / tile_m[0], ys.ravel() / tile_m[1]])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    a = (i * (ny + 1) + j).ravel()
    b, c, d = a + (ny + 1), a + (ny + 2), a + 1
    indices = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    normals = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    return Mesh(vertices, normals, uvs, indices)


def strip_mesh(start: np.ndarray, end: np.ndarray, width: float, z: float, cell_m: float,
               tile_along_m: float, v_offset: float = 0.0) -> Mesh:
    """Upward-facing strip of ``width`` metres from ``start`` to ``end`` (2,) at height ``z``.

    ``u`` runs 0..1 across the strip (left edge 0 looking from start to end), ``v`` is
    ``v_offset + distance along / tile_along_m``.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    length = float(np.linalg.norm(end - start))
    along = (end - start) / length
    left = np.array([-along[1], along[0]])
    n = max(1, math.ceil(length / cell_m))
    s = np.linspace(0.0, length, n + 1)
    centre = start + s[:, None] * along
    lv = centre + 0.5 * width * left
    rv = centre - 0.5 * width * left
    vertices = np.empty((2 * (n + 1), 3))
    vertices[0::2, :2], vertices[1::2, :2] = lv, rv
    vertices[:, 2] = z
    uvs = np.empty((2 * (n + 1), 2))
    uvs[0::2, 0], uvs[1::2, 0] = 0.0, 1.0
    uvs[0::2, 1] = uvs[1::2, 1] = v_offset + s / tile_along_m
    k = np.arange(n) * 2
    indices = np.concatenate(
        [np.column_stack([k, k + 1, k + 3]), np.column_stack([k, k + 3, k + 2])]
    )
    normals = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    return Mesh(vertices, normals, uvs, indices)


_BOX_FACES = (
    # (normal axis, sign, u axis, v axis)
    (0, 1.0, 1, 2), (0, -1.0, 1, 2), (1, 1.0, 0, 2), (1, -1.0, 0, 2), (2, 1.0, 0, 1),
    (2, -1.0, 0, 1),
)


def box_mesh(half_extents: object, uv: tuple[float, float] = (0.5, 0.5),
             tile_m: tuple[float, float] | None = None,
             top_uv: tuple[float, float] | None = None) -> Mesh:
    """Axis-aligned box centred at the origin.

    Parameters
    ----------
    half_extents : (3,) float
        Half sizes, metres.
    uv : (2,) float
        UV of every vertex when ``tile_m`` is None (a palette patch).
    tile_m : (2,) float or None
        Metric tiling ``(horizontal, vertical)`` in metres for the side faces: ``u`` is
        the horizontal distance along the face, ``v`` the height above the box bottom.
    top_uv : (2,) float or None
        With ``tile_m``: the single UV of the top and bottom faces (e.g. a plain wall
        texel for a roof); None tiles them in x, y like the walls.
    """
    h = np.asarray(half_extents, dtype=float)
    meshes = []
    for axis, sign, ua, va in _BOX_FACES:
        corners = np.zeros((4, 3))
        for k, (su, sv) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
            corners[k, axis] = sign * h[axis]
            corners[k, ua] = su * h[ua]
            corners[k, va] = sv * h[va]
        outward = np.zeros(3)
        outward[axis] = sign
        if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ outward < 0:
            corners = corners[::-1]
        if tile_m is None:
            uvs = np.tile(uv, (4, 1))
        elif axis == 2 and top_uv is not None:
            uvs = np.tile(top_uv, (4, 1))
        elif axis == 2:
            uvs = corners[:, :2] / np.asarray(tile_m)
        else:
            uvs = np.column_stack(
                [(corners[:, ua] + h[ua]) / tile_m[0], (corners[:, va] + h[va]) / tile_m[1]]
            )
        meshes.append(quad_mesh(corners, uvs))
    return Mesh.concat(meshes)


def cylinder_mesh(radius: float, length: float, uv: tuple[float, float],
                  segments: int = 10, top_radius: float | None = None) -> Mesh:
    """Closed cylinder (or cone frustum with ``top_radius``) along +z from z=0 to z=length."""
    r1 = radius if top_radius is None else top_radius
    theta = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    slope = (radius - r1) / length
    side_n = np.column_stack([c, s, np.full(segments, slope)])
    side_n /= np.linalg.norm(side_n, axis=1, keepdims=True)
    bottom = np.column_stack([radius * c, radius * s, np.zeros(segments)])
    top = np.column_stack([r1 * c, r1 * s, np.full(segments, length)])
    k = np.arange(segments)
    kn = (k + 1) % segments
    side = Mesh(np.concatenate([bottom, top]), np.concatenate([side_n, side_n]),
                np.tile(uv, (2 * segments, 1)),
                np.concatenate([np.column_stack([k, kn, kn + segments]),
                                np.column_stack([k, kn + segments, k + segments])]))
    parts = [side]
    for ring, z_normal in ((bottom, -1.0), (top, 1.0)):
        if z_normal > 0 and r1 <= 0.0:
            continue
        centre = np.array([[0.0, 0.0, ring[0, 2]]])
        verts = np.concatenate([centre, ring])
        tris = np.column_stack([np.zeros(segments, int), k + 1, kn + 1])
        if z_normal < 0:
            tris = tris[:, [0, 2, 1]]
        parts.append(Mesh(verts, np.tile([0.0, 0.0, z_normal], (segments + 1, 1)),
                          np.tile(uv, (segments + 1, 1)), tris))
    return Mesh.concat(parts)


def ellipsoid_mesh(radii: object, uv: tuple[float, float], rings: int = 6,
                   segments: int = 10) -> Mesh:
    """Ellipsoid centred at the origin with semi-axes ``radii`` (3,), a UV-sphere tessellation."""
    a = np.asarray(radii, dtype=float)
    phi = np.linspace(0.0, math.pi, rings + 1)
    theta = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    ph, th = np.meshgrid(phi, theta, indexing="ij")
    unit = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], axis=-1)
    unit = unit.reshape(-1, 3)
    vertices = unit * a
    normals = unit / a
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    v00 = (i * segments + j).ravel()
    v01 = (i * segments + (j + 1) % segments).ravel()
    v10, v11 = v00 + segments, v01 + segments
    indices = np.concatenate([np.column_stack([v00, v10, v11]), np.column_stack([v00, v11, v01])])
    # Drop the degenerate triangles at the poles.
    area = np.linalg.norm(
        np.cross(vertices[indices[:, 1]] - vertices[indices[:, 0]],
                 vertices[indices[:, 2]] - vertices[indices[:, 0]]), axis=1)
    return Mesh(vertices, normals, np.tile(uv, (len(vertices), 1)), indices[area > 1e-12])


class Palette:
    """A texture of flat colour patches; :meth:`uv` gives the UV of a colour's patch.

    Colours are linear albedo triples in [0, 1]; the palette holds up to
    ``SIDE * SIDE`` patches. Patches are ``patch_px`` texels wide so that texture
    filtering at the patch centre returns the flat colour. A patch may also emit:
    its luminance per channel (cd/m^2, the convention of the lights: a white
    emitter of luminance ``L`` has ``L`` in each channel) is held by
    :meth:`emission_image`, an image with the same layout.
    """

    SIDE = 16

    def __init__(self, patch_px: int = 8) -> None:
        self.patch_px = patch_px
        self._colours: dict[tuple[float, ...], int] = {}

    def uv(self, colour: Colour | np.ndarray,
           emission_cd_m2: Colour = (0.0, 0.0, 0.0)) -> tuple[float, float]:
        """UV of the patch centre for ``colour`` emitting ``emission_cd_m2`` (added on first use).

        ``colour`` is a (3,) linear albedo (a tuple or an array), clipped to [0, 1].

        Raises
        ------
        ValueError
            When the palette is full or the luminance is negative or not finite.
        """
        glow = tuple(float(c) for c in emission_cd_m2)
        if len(glow) != 3 or not all(math.isfinite(c) and c >= 0.0 for c in glow):
            raise InvalidValue(f"Palette.uv: emission_cd_m2 must be 3 finite numbers >= 0, "
                             f"got {emission_cd_m2!r}")
        key = tuple(float(np.clip(c, 0.0, 1.0)) for c in colour) + glow
        if key not in self._colours and len(self._colours) == self.SIDE**2:
            raise InvalidValue(f"palette is full ({self.SIDE**2} colours)")
        index = self._colours.setdefault(key, len(self._colours))
        col, row = index % self.SIDE, index // self.SIDE
        # PyBullet puts v = 1 at the first image row.
        return ((col + 0.5) / self.SIDE, 1.0 - (row + 0.5) / self.SIDE)

    def _fill(self, dtype: type, values) -> np.ndarray:
        size = self.patch_px
        img: np.ndarray = np.zeros((self.SIDE * size, self.SIDE * size, 3), dtype)
        for key, index in self._colours.items():
            col, row = index % self.SIDE, index // self.SIDE
            img[row * size:(row + 1) * size, col * size:(col + 1) * size] = values(key)
        return img

    def image(self) -> np.ndarray:
        """The palette texture, (H, W, 3) uint8 RGB (image row 0 is v = 1)."""
        return self._fill(np.uint8, lambda key: _to_uint8(np.asarray(key[:3])))

    def emission_image(self) -> np.ndarray | None:
        """Luminance of the patches, (H, W, 3) float32 cd/m^2 per channel; None if none emits."""
        if not any(any(key[3:]) for key in self._colours):
            return None
        return self._fill(np.float32, lambda key: np.asarray(key[3:], np.float32))


def periodic_noise(rng: np.random.Generator, shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """Seamlessly tiling Gaussian noise of unit variance, smoothed over ``scale_px`` texels.

    White noise filtered with a Gaussian in the Fourier domain is periodic by
    construction, so textures made from it tile without seams.
    """
    white = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.fftfreq(shape[1])[None, :]
    kernel = np.exp(-2.0 * (math.pi * scale_px) ** 2 * (fx**2 + fy**2))
    field = np.real(np.fft.ifft2(np.fft.fft2(white) * kernel))
    return (field - field.mean()) / (field.std() + 1e-12)


def _to_uint8(albedo: np.ndarray) -> np.ndarray:
    return np.round(255.0 * np.clip(albedo, 0.0, 1.0)).astype(np.uint8)


def grass_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Grass albedo (size, size, 3) uint8: green, mean albedo ~0.1, patchy at two scales."""
    base = np.array([0.07, 0.13, 0.045])
    shade = 1.0 + 0.18 * periodic_noise(rng, (size, size), 12.0) + 0.12 * periodic_noise(
        rng, (size, size), 1.5
    )
    dry = np.clip(periodic_noise(rng, (size, size), 20.0), 0.0, None)[..., None]
    albedo = base * shade[..., None] + 0.03 * dry * np.array([1.0, 0.6, 0.1])
    return _to_uint8(albedo)


#: Layout of the road texture across its width (u = 0..1): edge lines and centre dashes.
ROAD_EDGE_LINE_U = 0.04
ROAD_CENTRE_LINE_HALF_U = 0.012
#: Fraction of the road texture's period (along v) that is a painted centre dash.
ROAD_DASH_FRACTION = 0.25


def road_texture(rng: np.random.Generator, width_px: int = 128, length_px: int = 256) -> np.ndarray:
    """Asphalt albedo ~0.09 with white (0.65) edge lines and a dashed centre line.

    Returns (length_px, width_px, 3) uint8: rows run along the road (v), columns across (u).
    """
    u = (np.arange(width_px) + 0.5) / width_px
    v = (np.arange(length_px) + 0.5) / length_px
    grain = 1.0 + 0.15 * periodic_noise(rng, (length_px, width_px), 0.8) + 0.1 * periodic_noise(
        rng, (length_px, width_px), 10.0
    )
    albedo = np.full((length_px, width_px, 3), 0.09) * grain[..., None]
    edge = (u < ROAD_EDGE_LINE_U) | (u > 1.0 - ROAD_EDGE_LINE_U)
    centre = np.abs(u - 0.5) < ROAD_CENTRE_LINE_HALF_U
    dash = v < ROAD_DASH_FRACTION
    paint = edge[None, :] | (centre[None, :] & dash[:, None])
    albedo[paint] = 0.65 * grain[paint][:, None]
    return _to_uint8(albedo)


#: Window bays per facade texture (across, up): each bay is one window, lit or not, so
#: a facade shows its lit pattern repeat only every 16 bays (48 m) and 8 floors.
FACADE_BAYS = (16, 8)
#: Where in a facade texture the plain wall is (used for roofs and plain faces): a texel
#: left of and below the first bay's window.
FACADE_WALL_UV = (0.005, 0.005)


@dataclass(frozen=True)
class FacadeTextures:
    """A facade texture of :data:`FACADE_BAYS` window bays and its emission.

    Attributes
    ----------
    albedo : (H, W, 3) uint8
        Wall with one dark glass window (albedo 0.05-0.08) per bay.
    emission : (H, W, 3) float32
        Luminance per channel of the lit windows, cd/m^2 (0 elsewhere); same layout.
    lit : (rows, cols) bool
        Which bays are lit, image row 0 at the top (the top floor of the repeat).
    """

    albedo: np.ndarray
    emission: np.ndarray
    lit: np.ndarray


def facade_textures(rng: np.random.Generator, wall: Colour, lit_fraction: float = 0.0,
                    luminance_cd_m2: float = 0.0, colours: tuple[Colour, ...] = ((1.0, 1.0, 1.0),),
                    bay_px: int = 32, spread: float = 0.5) -> FacadeTextures:
    """A block of window bays tiling horizontally and vertically, with lit windows.

    Each window is lit independently with probability ``lit_fraction``; a lit one
    emits ``luminance_cd_m2 * exp(spread * N(0, 1) - spread^2 / 2)`` (a lognormal
    spread, mean ``luminance_cd_m2``: curtains, room depth, lamp power) in one of
    ``colours`` (weights normalised to sum 3, so a luminance ``L`` is ``L`` per channel
    on average). The wall texel at :data:`FACADE_WALL_UV` is plain wall.
    """
    cols, rows = FACADE_BAYS
    height, width = rows * bay_px, cols * bay_px
    albedo = np.asarray(wall, dtype=float) * (
        1.0 + 0.08 * periodic_noise(rng, (height, width), 2.0)[..., None]
    )
    lo, hi = int(0.25 * bay_px), int(0.75 * bay_px)
    top, bottom = int(0.3 * bay_px), int(0.85 * bay_px)
    lit = rng.random((rows, cols)) < lit_fraction
    level = luminance_cd_m2 * np.exp(spread * rng.standard_normal((rows, cols))
                                     - 0.5 * spread**2)
    tint = np.asarray(colours, dtype=float)
    tint = 3.0 * tint / tint.sum(axis=1, keepdims=True)
    choice = rng.integers(len(tint), size=(rows, cols))
    emission = np.zeros((height, width, 3), np.float32)
    for r in range(rows):
        for c in range(cols):
            y, x = r * bay_px, c * bay_px
            albedo[y + top:y + bottom, x + lo:x + hi] = (0.05, 0.06, 0.08)
            albedo[y + top - 1:y + top + 1, x + lo - 1:x + hi + 1] = 0.6 * np.asarray(wall)
            if lit[r, c]:
                emission[y + top:y + bottom, x + lo:x + hi] = level[r, c] * tint[choice[r, c]]
    return FacadeTextures(_to_uint8(albedo), emission, lit)


def write_obj(path: Path, mesh: Mesh) -> None:
    """Write ``mesh`` as a Wavefront OBJ file with positions, UVs and normals."""
    fmt = "{:.6f}".format
    lines = [f"v {fmt(x)} {fmt(y)} {fmt(z)}" for x, y, z in mesh.vertices]
    lines += [f"vt {fmt(u)} {fmt(v)}" for u, v in mesh.uvs]
    lines += [f"vn {fmt(x)} {fmt(y)} {fmt(z)}" for x, y, z in mesh.normals]
    lines += ["f " + " ".join(f"{k}/{k}/{k}" for k in tri) for tri in mesh.indices + 1]
    path.write_text("\n".join(lines) + "\n")


def hidden_visual(client: int) -> int:
    """A visual shape that renders nothing visible (a 0.1 mm sphere 1 km below ground).

    PyBullet draws the collision shapes of a body created without a visual shape;
    collision-only bodies get this one instead.
    """
    return p.createVisualShape(p.GEOM_SPHERE, radius=1e-4, visualFramePosition=[0.0, 0.0, -1e3],
                               physicsClientId=client)


@dataclass(frozen=True)
class AssetRegistry:
    """What PyBullet cannot give back about visual shapes: mesh data and texture images.

    Attributes
    ----------
    meshes : dict of str to Mesh
        Mesh of every OBJ file a visual shape was made from, by the file's path.
    textures : dict of int to (H, W, 3) uint8
        RGB image of every texture id loaded through :class:`sim.assets.AssetBuilder`.
    body_textures : dict of int to int
        Texture id shown on each body's base (PyBullet's visual shape data does not
        report textures set by ``changeVisualShape``).
    emission : dict of int to (H, W, 3) float32
        Luminance map (cd/m^2 per channel) of an emissive texture id, in the texture's
        UV layout (lit windows, signs, LED strips); textures without one do not emit.
    """

    meshes: dict[str, Mesh]
    textures: dict[int, np.ndarray]
    body_textures: dict[int, int]
    emission: dict[int, np.ndarray] = field(default_factory=dict)


class AssetBuilder:
    """Loads procedural meshes and textures into a PyBullet client through files.

    Meshes go through OBJ files and textures through PNG files in ``folder`` (which
    can be deleted once the world is built: PyBullet keeps what it loaded; the
    :attr:`registry` keeps the meshes and images for the OpenGL renderer). Files
    are used rather than vertex arrays because the EGL renderer plugin only draws
    file meshes. The shared :attr:`palette` collects the flat colours of palette
    bodies; :meth:`palette_texture` loads it once every such body exists.

    Parameters
    ----------
    client : int
        PyBullet client id.
    folder : pathlib.Path
        Existing writable directory for the files.
    """

    def __init__(self, client: int, folder: Path) -> None:
        self.client = client
        self.folder = Path(folder)
        self.palette = Palette()
        self.registry = AssetRegistry(meshes={}, textures={}, body_textures={})
        self._count = 0
        self._palette_id: int | None = None

    def _path(self, stem: str, suffix: str) -> Path:
        self._count += 1
        return self.folder / f"{stem}-{self._count}{suffix}"

    def visual_shape(self, mesh: Mesh, name: str = "mesh") -> int:
        """Create a visual shape (white, untextured) showing ``mesh``."""
        path = self._path(name, ".obj")
        write_obj(path, mesh)
        self.registry.meshes[str(path)] = mesh
        shape = p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=[1.0, 1.0, 1.0, 1.0],
                                    physicsClientId=self.client)
        if shape < 0:
            raise RuntimeError(f"PyBullet could not load the mesh {path}")
        return shape

    def texture(self, name: str, image_rgb: np.ndarray,
                emission: np.ndarray | None = None) -> int:
        """Load an RGB uint8 image (H, W, 3) as a texture; return its id.

        ``emission`` (H', W', 3) float32, cd/m^2 per channel, in the same UV layout,
        makes the texture emissive (kept in :attr:`AssetRegistry.emission` for the
        OpenGL renderer; PyBullet's own renderers do not show emission).
        """
        path = self._path(name, ".png")
        if not cv2.imwrite(str(path), np.ascontiguousarray(image_rgb[..., ::-1])):
            raise OSError(f"could not write texture {path}")
        texture_id = p.loadTexture(str(path), physicsClientId=self.client)
        self.registry.textures[texture_id] = np.ascontiguousarray(image_rgb, dtype=np.uint8)
        if emission is not None:
            self.registry.emission[texture_id] = np.ascontiguousarray(emission, dtype=np.float32)
        return texture_id

    def palette_texture(self) -> int:
        """The palette as a texture (loaded on first call; add no colours after it)."""
        if self._palette_id is None:
            self._palette_id = self.texture("palette", self.palette.image(),
                                            self.palette.emission_image())
        return self._palette_id

    def apply_texture(self, body_id: int, texture_id: int) -> None:
        """Show ``texture_id`` on the base of ``body_id`` with a white ``rgbaColor``."""
        p.changeVisualShape(body_id, -1, textureUniqueId=texture_id,
                            rgbaColor=[1.0, 1.0, 1.0, 1.0], physicsClientId=self.client)
        self.registry.body_textures[body_id] = texture_id

    def static_body(self, mesh: Mesh, texture_id: int, name: str = "static") -> int:
        """A fixed visual-only body (no collision) showing ``mesh`` with ``texture_id``."""
        body = p.createMultiBody(0.0, -1, self.visual_shape(mesh, name),
                                 physicsClientId=self.client)
        self.apply_texture(body, texture_id)
        return body
