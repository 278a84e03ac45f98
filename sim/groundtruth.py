"""Exact per-frame ground truth of the target from the simulator's own state.

Boxes are ``(x, y, w, h)`` in continuous 0-based image coordinates (pixel
``(col i, row j)`` covers ``[i, i+1) x [j, j+1)``, see :mod:`sim.camera`), NaN when
undefined.

* ``visible_box``: tight box of the target's pixels in the segmentation render
  (what is actually seen: not occluded, inside the frame); NaN without any pixel.
* ``projected_box``: box of the target's whole oriented 3-D bounding box projected
  through the pinhole (its 8 corners; edges crossing the camera's near plane are
  clipped there), not clipped to the frame; NaN when the box is entirely behind the
  camera.
* ``visibility``: fraction of the projected box silhouette (the convex hull of the
  projected corners, in pixels) whose pixels are inside the frame and not hidden:
  a pixel counts when its ray meets the 3-D box and the depth buffer there is not
  nearer than the box's entry point (by more than the tolerance).
* ``in_frame``: the projected silhouette overlaps the image;
  ``in_frame_fraction``: the part of the silhouette's area inside the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from adtrack.errors import InvalidValue
from sim.camera import CameraPose, Intrinsics

NAN_BOX: tuple[float, float, float, float] = (math.nan, math.nan, math.nan, math.nan)

#: Unit-cube corner signs, (8, 3).
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                    dtype=np.float64)
#: The 12 edges of the cube as corner index pairs (corners differing in one sign).
_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8)
          if np.count_nonzero(_CORNERS[i] != _CORNERS[j]) == 1]


@dataclass(frozen=True)
class OrientedBox:
    """A 3-D oriented bounding box.

    Parameters
    ----------
    centre : (3,) float
        World position of the box centre, metres.
    rotation : (3, 3) float
        Box-to-world rotation (columns: the box axes in world coordinates).
    half_extents : (3,) float
        Half sizes along the box axes, metres, > 0.
    """

    centre: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", np.asarray(self.centre, dtype=np.float64))
        object.__setattr__(self, "rotation", np.asarray(self.rotation, dtype=np.float64))
        half = np.asarray(self.half_extents, dtype=np.float64)
        if half.shape != (3,) or not np.all(half > 0):
            raise InvalidValue(f"OrientedBox.half_extents must be 3 positive numbers, got {half!r}")
        object.__setattr__(self, "half_extents", half)

    def corners(self) -> np.ndarray:
        """The 8 corners in the world frame, (8, 3) metres."""
        return self.centre + (_CORNERS * self.half_extents) @ self.rotation.T


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth of one target in one frame (see the module docstring).

    Attributes
    ----------
    visible_box, projected_box : (x, y, w, h) float
        Pixels; NaN when undefined.
    visibility : float
        In [0, 1].
    in_frame : bool
    in_frame_fraction : float
        Fraction of the projected silhouette's area inside the image, [0, 1].
    visible_pixels : int
        Number of segmentation pixels of the target.
    distance_m : float
        Camera centre to box centre, metres.
    centre_px : (u, v) float
        Projection of the box centre (NaN behind the camera).
    """

    visible_box: tuple[float, float, float, float]
    projected_box: tuple[float, float, float, float]
    visibility: float
    in_frame: bool
    in_frame_fraction: float
    visible_pixels: int
    distance_m: float
    centre_px: tuple[float, float]

    @property
    def visible(self) -> bool:
        """Whether any pixel of the target is seen."""
        return self.visible_pixels > 0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready values (NaN as None)."""

        def clean(values: tuple[float, ...]) -> list[float | None]:
            return [None if math.isnan(v) else float(v) for v in values]

        return {
            "visible_box": clean(self.visible_box),
            "projected_box": clean(self.projected_box),
            "visibility": self.visibility,
            "in_frame": self.in_frame,
            "in_frame_fraction": self.in_frame_fraction,
            "visible_pixels": self.visible_pixels,
            "distance_m": self.distance_m,
            "centre_px": clean(self.centre_px),
        }


def target_masks(body_ids: np.ndarray, groups: list[tuple[int, ...]]) -> list[np.ndarray]:
    """Segmentation mask (H, W) bool of each group of body ids, in order.

    One comparison pass per single-body group (``np.isin`` only for several bodies).
    """
    return [body_ids == group[0] if len(group) == 1 else np.isin(body_ids, group)
            for group in groups]


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """Tight box ``(x, y, w, h)`` of the True pixels of an (H, W) mask; NaN when empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return NAN_BOX
    cols = np.flatnonzero(mask.any(axis=0))
    return (float(cols[0]), float(rows[0]), float(cols[-1] + 1 - cols[0]),
            float(rows[-1] + 1 - rows[0]))


def clipped_projection(box: OrientedBox, pose: CameraPose, intrinsics: Intrinsics,
                       near_m: float = 0.05) -> np.ndarray:
    """Image points (n, 2) of the box's corners in front of ``near_m``, plus edge crossings.

    The convex hull of these points is the box's silhouette clipped to the region
    in front of the camera; (0, 2) when the box lies entirely behind it.
    """
    cam = pose.world_to_camera(box.corners())
    points = [cam[i] for i in range(8) if cam[i, 2] >= near_m]
    for i, j in _EDGES:
        zi, zj = cam[i, 2], cam[j, 2]
        if (zi - near_m) * (zj - near_m) < 0.0:
            t = (near_m - zi) / (zj - zi)
            points.append(cam[i] + t * (cam[j] - cam[i]))
    if not points:
        return np.zeros((0, 2))
    pts = np.array(points)
    u = intrinsics.fx * pts[:, 0] / pts[:, 2] + intrinsics.cx
    v = intrinsics.fy * pts[:, 1] / pts[:, 2] + intrinsics.cy
    return np.column_stack([u, v])


#: Columns of a :func:`frame_truths` row.
TRUTH_COLUMNS = ("u_min", "v_min", "u_max", "v_max", "distance_m", "centre_u", "centre_v",
                 "in_frame_fraction")
#: Corner index pairs of :data:`_EDGES` as an array (the compiled kernels' edge order).
_EDGE_PAIRS = np.array(_EDGES, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def camera_pose_of(position: np.ndarray, quaternion: np.ndarray, pitch_rad: float,
                   yaw_rad: float, mount_m: np.ndarray, stabilised: bool,
                   rotation_out: np.ndarray, position_out: np.ndarray) -> None:
    """The gimbal camera's pose, compiled: :meth:`sim.camera.Gimbal.pose_at`'s arithmetic.

    Parameters
    ----------
    position : (3,) float
        Drone centre of mass, world ENU, metres.
    quaternion : (4,) float
        Drone attitude, PyBullet ``(x, y, z, w)`` (body FLU to world).
    pitch_rad, yaw_rad : float
        Gimbal angles (:mod:`sim.camera`: elevation, pan right of the heading).
    mount_m : (3,) float
        Centre of projection in the body frame (``GimbalConfig.mount_offset_m``).
    stabilised : bool
        ``GimbalConfig.stabilised``.
    rotation_out : (3, 3) float64
        Receives the camera-to-world rotation (columns right, down, forward).
    position_out : (3,) float64
        Receives the centre of projection, metres.
    """
    qx, qy, qz, qw = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    body = np.empty((3, 3))
    body[0, 0], body[0, 1], body[0, 2] = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw),
                                          2 * (qx * qz + qy * qw))
    body[1, 0], body[1, 1], body[1, 2] = (2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz),
                                          2 * (qy * qz - qx * qw))
    body[2, 0], body[2, 1], body[2, 2] = (2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw),
                                          1 - 2 * (qx * qx + qy * qy))
    for i in range(3):
        position_out[i] = position[i] + (body[i, 0] * mount_m[0] + body[i, 1] * mount_m[1]
                                         + body[i, 2] * mount_m[2])
    if stabilised:
        heading = math.atan2(body[1, 0], body[0, 0]) - yaw_rad
        heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
    else:
        heading = -yaw_rad
    # sim.camera.look_rotation(heading, pitch)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    ch, sh = math.cos(heading), math.sin(heading)
    fx, fy, fz = cp * ch, cp * sh, sp
    rx, ry, rz = sh, -ch, 0.0
    dx, dy, dz = fy * rz - fz * ry, fz * rx - fx * rz, fx * ry - fy * rx
    look = np.empty((3, 3))
    look[0, 0], look[0, 1], look[0, 2] = rx, dx, fx
    look[1, 0], look[1, 1], look[1, 2] = ry, dy, fy
    look[2, 0], look[2, 1], look[2, 2] = rz, dz, fz
    if stabilised:
        rotation_out[:, :] = look
    else:
        for i in range(3):
            for j in range(3):
                rotation_out[i, j] = (body[i, 0] * look[0, j] + body[i, 1] * look[1, j]
                                      + body[i, 2] * look[2, j])


@numba.njit(cache=True, nogil=True, inline="always")
def _cross(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@numba.njit(cache=True, nogil=True)
def _area(poly: np.ndarray, m: int) -> float:
    """:func:`_polygon_area` of the first ``m`` vertices of ``poly``."""
    if m < 3:
        return 0.0
    a = 0.0
    b = 0.0
    for k in range(m - 1):
        a += poly[k, 0] * poly[k + 1, 1]
        b += poly[k, 1] * poly[k + 1, 0]
    return 0.5 * abs(a - b + poly[m - 1, 0] * poly[0, 1] - poly[m - 1, 1] * poly[0, 0])


@numba.njit(cache=True, nogil=True)
def _in_frame_fraction(points: np.ndarray, count: int, width: float, height: float,
                       inside: bool) -> float:
    """Area of the hull of ``points[:count]`` inside the image over its whole area.

    :func:`_hull`, :func:`_clip_to_rect` and :func:`_polygon_area`, compiled; 0 for a
    hull without area, 1 for one ``inside`` the image (it clips to itself).
    """
    pts = points[:count].copy()
    for i in range(1, count):  # insertion sort by (u, v), as sorted() orders tuples
        u, v = pts[i, 0], pts[i, 1]
        j = i - 1
        while j >= 0 and (pts[j, 0] > u or (pts[j, 0] == u and pts[j, 1] > v)):
            pts[j + 1, 0], pts[j + 1, 1] = pts[j, 0], pts[j, 1]
            j -= 1
        pts[j + 1, 0], pts[j + 1, 1] = u, v
    hull = np.empty((2 * count + 2, 2))
    if count <= 2:
        return 0.0
    m = 0
    for i in range(count):  # lower chain
        while m >= 2 and _cross(hull[m - 2, 0], hull[m - 2, 1], hull[m - 1, 0], hull[m - 1, 1],
                                pts[i, 0], pts[i, 1]) <= 0:
            m -= 1
        hull[m, 0], hull[m, 1] = pts[i, 0], pts[i, 1]
        m += 1
    lower = m - 1
    upper = np.empty((count, 2))
    n = 0
    for i in range(count - 1, -1, -1):  # upper chain
        while n >= 2 and _cross(upper[n - 2, 0], upper[n - 2, 1], upper[n - 1, 0],
                                upper[n - 1, 1], pts[i, 0], pts[i, 1]) <= 0:
            n -= 1
        upper[n, 0], upper[n, 1] = pts[i, 0], pts[i, 1]
        n += 1
    m = lower
    for i in range(n - 1):
        hull[m, 0], hull[m, 1] = upper[i, 0], upper[i, 1]
        m += 1
    area = _area(hull, m)
    if area <= 0.0:
        return 0.0
    if inside:
        return 1.0
    # Sutherland-Hodgman against x >= 0, x <= width, y >= 0, y <= height
    size = m + 5
    src = np.empty((size, 2))
    dst = np.empty((size, 2))
    src[:m] = hull[:m]
    for edge in range(4):
        if m == 0:
            break
        axis = 0 if edge < 2 else 1
        sign = 1.0 if edge % 2 == 0 else -1.0
        limit = 0.0 if edge % 2 == 0 else (width if axis == 0 else height)
        out = 0
        for k in range(m):
            p = k - 1 if k > 0 else m - 1
            cur_in = sign * (src[k, axis] - limit) >= 0.0
            prev_in = sign * (src[p, axis] - limit) >= 0.0
            if cur_in != prev_in:
                t = (limit - src[p, axis]) / (src[k, axis] - src[p, axis])
                dst[out, 0] = src[p, 0] + t * (src[k, 0] - src[p, 0])
                dst[out, 1] = src[p, 1] + t * (src[k, 1] - src[p, 1])
                out += 1
            if cur_in:
                dst[out, 0], dst[out, 1] = src[k, 0], src[k, 1]
                out += 1
        src, dst = dst, src
        m = out
    return min(1.0, _area(src, m) / area)


@numba.njit(cache=True, nogil=True)
def frame_truths(rotation: np.ndarray, position: np.ndarray, intrinsics: np.ndarray,
                 centres: np.ndarray, quaternions: np.ndarray, half_extents: np.ndarray,
                 fraction_rows: int, out: np.ndarray, near_m: float = 0.05) -> None:
    """Geometry-only ground truth of many boxes in one camera, compiled.

    Per box the values :func:`ground_truth` computes without a render or a depth map
    (from :func:`clipped_projection`'s points: corners in front of ``near_m`` and the
    edges' crossings of that plane), in :data:`TRUTH_COLUMNS` order: the image bounds
    ``u_min, v_min, u_max, v_max`` of the clipped silhouette (pixels; NaN when the box
    is wholly behind ``near_m``), the camera-to-centre distance (metres), the projected
    centre ``u, v`` (NaN behind the camera) and, for the first ``fraction_rows`` boxes,
    the in-frame fraction of the silhouette (0 outside the image; NaN in later rows).

    Parameters
    ----------
    rotation : (3, 3) float
        Camera-to-world rotation (:class:`sim.camera.CameraPose`).
    position : (3,) float
        Centre of projection, world frame, metres.
    intrinsics : (6,) float
        ``fx, fy, cx, cy, width, height`` (:class:`sim.camera.Intrinsics`), pixels.
    centres : (N, 3) float
        Box centres, world frame, metres.
    quaternions : (N, 4) float
        Box-to-world rotations, PyBullet ``(x, y, z, w)``.
    half_extents : (N, 3) float
        Half sizes along the box axes, metres.
    fraction_rows : int
        How many leading boxes get their in-frame fraction.
    out : (N, 8) float64
        Receives the rows.
    near_m : float
        Near plane of the silhouette clip, metres.
    """
    fx, fy, cx, cy = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    width, height = intrinsics[4], intrinsics[5]
    cam = np.empty((8, 3))
    points = np.empty((20, 2))  # 8 corners and at most 12 crossings
    for n in range(centres.shape[0]):
        qx, qy, qz, qw = quaternions[n, 0], quaternions[n, 1], quaternions[n, 2], \
            quaternions[n, 3]
        r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), \
            2 * (qx * qz + qy * qw)
        r10, r11, r12 = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), \
            2 * (qy * qz - qx * qw)
        r20, r21, r22 = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), \
            1 - 2 * (qx * qx + qy * qy)
        c0, c1, c2 = centres[n, 0], centres[n, 1], centres[n, 2]
        h0, h1, h2 = half_extents[n, 0], half_extents[n, 1], half_extents[n, 2]
        for k in range(8):  # the order of _CORNERS: sx, sy, sz in (-1, 1), sz fastest
            l0 = h0 if k & 4 else -h0
            l1 = h1 if k & 2 else -h1
            l2 = h2 if k & 1 else -h2
            w0 = c0 + (l0 * r00 + l1 * r01 + l2 * r02) - position[0]
            w1 = c1 + (l0 * r10 + l1 * r11 + l2 * r12) - position[1]
            w2 = c2 + (l0 * r20 + l1 * r21 + l2 * r22) - position[2]
            for j in range(3):
                cam[k, j] = w0 * rotation[0, j] + w1 * rotation[1, j] + w2 * rotation[2, j]
        e0, e1, e2 = c0 - position[0], c1 - position[1], c2 - position[2]
        z0 = e0 * rotation[0, 0] + e1 * rotation[1, 0] + e2 * rotation[2, 0]
        z1 = e0 * rotation[0, 1] + e1 * rotation[1, 1] + e2 * rotation[2, 1]
        z2 = e0 * rotation[0, 2] + e1 * rotation[1, 2] + e2 * rotation[2, 2]
        out[n, 4] = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
        if z2 > 0.0:
            out[n, 5], out[n, 6] = fx * z0 / z2 + cx, fy * z1 / z2 + cy
        else:
            out[n, 5], out[n, 6] = math.nan, math.nan
        count = 0
        for k in range(8):
            if cam[k, 2] >= near_m:
                points[count, 0] = fx * cam[k, 0] / cam[k, 2] + cx
                points[count, 1] = fy * cam[k, 1] / cam[k, 2] + cy
                count += 1
        for e in range(_EDGE_PAIRS.shape[0]):
            i, j = _EDGE_PAIRS[e, 0], _EDGE_PAIRS[e, 1]
            zi, zj = cam[i, 2], cam[j, 2]
            if (zi - near_m) * (zj - near_m) < 0.0:
                t = (near_m - zi) / (zj - zi)
                x = cam[i, 0] + t * (cam[j, 0] - cam[i, 0])
                y = cam[i, 1] + t * (cam[j, 1] - cam[i, 1])
                z = cam[i, 2] + t * (cam[j, 2] - cam[i, 2])
                points[count, 0], points[count, 1] = fx * x / z + cx, fy * y / z + cy
                count += 1
        if count == 0:
            out[n, 0] = out[n, 1] = out[n, 2] = out[n, 3] = math.nan
            out[n, 7] = 0.0 if n < fraction_rows else math.nan
            continue
        u_min, v_min, u_max, v_max = points[0, 0], points[0, 1], points[0, 0], points[0, 1]
        for k in range(1, count):
            u_min, u_max = min(u_min, points[k, 0]), max(u_max, points[k, 0])
            v_min, v_max = min(v_min, points[k, 1]), max(v_max, points[k, 1])
        out[n, 0], out[n, 1], out[n, 2], out[n, 3] = u_min, v_min, u_max, v_max
        if n >= fraction_rows:
            out[n, 7] = math.nan
        elif not (u_max > 0.0 and u_min < width and v_max > 0.0 and v_min < height):
            out[n, 7] = 0.0
        else:
            inside = u_min >= 0.0 and v_min >= 0.0 and u_max <= width and v_max <= height
            out[n, 7] = _in_frame_fraction(points, count, width, height, inside)


#: Columns of a light row of :func:`unshadowed_illuminance`.
LIGHT_COLUMNS = ("x", "y", "z", "intensity_cd", "axis_x", "axis_y", "axis_z", "cos_outer",
                 "cos_inner")


@numba.njit(cache=True, nogil=True)
def unshadowed_illuminance(point: np.ndarray, lights: np.ndarray, base_lux: float) -> float:
    """Illuminance at ``point`` from point lights and spotlights, no shadows, lux, compiled.

    ``base_lux`` plus, light by light in order, ``I f / max(d^2, 1e-4)``: ``d`` the
    distance (m), ``f`` 1 for a point light and for a spotlight the smoothstep
    ``t^2 (3 - 2 t)`` of ``t = (cos a - cos outer) / (cos inner - cos outer)`` clipped
    to [0, 1] (``a`` the angle off its axis; ``t = 1`` when ``cos inner <= cos outer``).
    The dot products are ``np.dot`` of the 3-vectors (``a @ b``).

    Parameters
    ----------
    point : (3,) float
        Where, world frame, metres.
    lights : (k, 9) float
        One row per light, :data:`LIGHT_COLUMNS`: position (m), (on-axis) intensity (cd),
        the unit beam axis and ``cos(outer_angle), cos(inner_angle)`` of a spotlight;
        NaN cosines (and any axis) for a point light.
    base_lux : float
        Light from elsewhere (ambient sky, sun), lux.
    """
    total = base_lux
    offset = np.empty(3)
    axis = np.empty(3)
    for i in range(lights.shape[0]):
        for j in range(3):
            offset[j] = point[j] - lights[i, j]
        dist2 = max(np.dot(offset, offset), 1e-4)
        factor = 1.0
        lo, hi = lights[i, 7], lights[i, 8]
        if not math.isnan(lo):
            for j in range(3):
                axis[j] = lights[i, 4 + j]
            cos = np.dot(offset, axis) / math.sqrt(dist2)
            t = 1.0 if hi <= lo else min(max((cos - lo) / (hi - lo), 0.0), 1.0)
            factor = t * t * (3.0 - 2.0 * t)
        total += lights[i, 3] * factor / dist2
    return total


def geometry_truth(row: np.ndarray, width: int, height: int) -> GroundTruth:
    """The :class:`GroundTruth` of a :func:`frame_truths` row with its in-frame fraction.

    What :func:`ground_truth` returns without a render or a depth map (``width`` x
    ``height`` pixels): no visible pixel (``visible_box`` NaN), the visibility equal to
    the in-frame fraction.
    """
    u_min, v_min, u_max, v_max, distance, u, v, fraction = row.tolist()
    if not math.isfinite(u_min):
        return GroundTruth(NAN_BOX, NAN_BOX, 0.0, False, 0.0, 0, distance, (u, v))
    in_frame = u_max > 0.0 and u_min < width and v_max > 0.0 and v_min < height
    return GroundTruth(NAN_BOX, (u_min, v_min, u_max - u_min, v_max - v_min), fraction,
                       in_frame, fraction, 0, distance, (u, v))


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, (m, 2)) by Andrew's monotone chain."""
    pts = sorted(map(tuple, points))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def _clip_to_rect(polygon: np.ndarray, width: float, height: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon (m, 2) to ``[0, width] x [0, height]``."""
    edges = ((0, 1.0, 0.0), (0, -1.0, width), (1, 1.0, 0.0), (1, -1.0, height))
    pts = [tuple(q) for q in polygon]
    for axis, sign, limit in edges:
        if not pts:
            break

        def inside(q, axis=axis, sign=sign, limit=limit) -> bool:
            return sign * (q[axis] - limit) >= 0.0

        out = []
        for k, cur in enumerate(pts):
            prev = pts[k - 1]
            if inside(cur) != inside(prev):
                t = (limit - prev[axis]) / (cur[axis] - prev[axis])
                out.append((prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])))
            if inside(cur):
                out.append(cur)
        pts = out
    return np.array(pts).reshape(-1, 2)


def _polygon_area(polygon: np.ndarray) -> float:
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]))


def _unoccluded_pixels(box: OrientedBox, pose: CameraPose, intrinsics: Intrinsics,
                       depth_m: np.ndarray, rect: tuple[int, int, int, int],
                       tolerance_m: float, tolerance_rel: float) -> int:
    """Count pixels of ``rect`` (c0, r0, c1, r1) whose ray meets the box unhidden."""
    c0, r0, c1, r1 = rect
    gx, gy = intrinsics.rays
    gx, gy = gx[r0:r1, c0:c1].astype(np.float64), gy[r0:r1, c0:c1].astype(np.float64)
    # Ray in the box frame, parametrised by camera depth z: p(z) = o + z d.
    to_box = box.rotation.T
    origin = to_box @ (pose.position - box.centre)
    dirs_world = np.stack([gx, gy, np.ones_like(gx)], axis=-1) @ pose.rotation.T
    dirs = dirs_world @ to_box.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-box.half_extents - origin) / dirs
        t2 = (box.half_extents - origin) / dirs
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (t_near <= t_far) & (t_far > 0.0)
    entry = np.maximum(t_near, 0.0)
    scene = depth_m[r0:r1, c0:c1]
    clear = scene >= entry - (tolerance_m + tolerance_rel * entry)
    return int(np.count_nonzero(hit & clear))


def ground_truth(
    target_mask: np.ndarray | None,
    box: OrientedBox,
    pose: CameraPose,
    intrinsics: Intrinsics,
    depth_m: np.ndarray | None,
    occlusion_tolerance_m: float = 0.05,
    occlusion_tolerance_rel: float = 0.003,
) -> GroundTruth:
    """Ground truth of one target.

    Parameters
    ----------
    target_mask : (H, W) bool or None
        Segmentation pixels of the target's bodies; None without a render (no visible
        pixel, the image size from ``intrinsics``).
    box : OrientedBox
        The target's 3-D bounds, world frame.
    pose : CameraPose
    intrinsics : Intrinsics
    depth_m : (H, W) float32 or None
        Metric depth of the same render (for the occlusion test); None: no occlusion
        test, the visibility is the in-frame fraction.
    occlusion_tolerance_m, occlusion_tolerance_rel : float
        A pixel is hidden when the scene is nearer than the box's entry depth by more
        than ``tol_m + tol_rel * depth``.

    Returns
    -------
    GroundTruth
    """
    if target_mask is None:
        h, w = intrinsics.height, intrinsics.width
        visible_pixels = 0
    else:
        h, w = target_mask.shape
        visible_pixels = int(np.count_nonzero(target_mask))
    visible_box = mask_box(target_mask) if target_mask is not None and visible_pixels \
        else NAN_BOX
    centre_cam = pose.world_to_camera(box.centre)
    distance = float(np.linalg.norm(centre_cam))
    if centre_cam[2] > 0.0:
        centre_px = (float(intrinsics.fx * centre_cam[0] / centre_cam[2] + intrinsics.cx),
                     float(intrinsics.fy * centre_cam[1] / centre_cam[2] + intrinsics.cy))
    else:
        centre_px = (math.nan, math.nan)
    points = clipped_projection(box, pose, intrinsics)
    if len(points) == 0:
        return GroundTruth(visible_box, NAN_BOX, 0.0, False, 0.0, visible_pixels, distance,
                           centre_px)
    lo, hi = points.min(axis=0), points.max(axis=0)
    projected_box = (float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    in_frame = bool(hi[0] > 0.0 and lo[0] < w and hi[1] > 0.0 and lo[1] < h)
    visibility = 0.0
    fraction = 0.0
    if in_frame:
        hull = _hull(points)
        area = _polygon_area(hull)
        if area > 0.0:
            # a hull inside the image clips to itself: the ratio is exactly 1
            inside = lo[0] >= 0.0 and lo[1] >= 0.0 and hi[0] <= w and hi[1] <= h
            fraction = 1.0 if inside else \
                min(1.0, _polygon_area(_clip_to_rect(hull, w, h)) / area)
        rect = (max(math.floor(lo[0]), 0), max(math.floor(lo[1]), 0),
                min(math.ceil(hi[0]), w), min(math.ceil(hi[1]), h))
        if depth_m is None:
            visibility = fraction
        elif area > 0.0 and rect[0] < rect[2] and rect[1] < rect[3]:
            seen = _unoccluded_pixels(box, pose, intrinsics, depth_m, rect,
                                      occlusion_tolerance_m, occlusion_tolerance_rel)
            visibility = min(1.0, seen / area)
    return GroundTruth(visible_box, projected_box, visibility, in_frame, fraction,
                       visible_pixels, distance, centre_px)
