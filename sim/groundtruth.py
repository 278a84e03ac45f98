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


def projected_bounds(centres: np.ndarray, rotations: np.ndarray, half_extents: np.ndarray,
                     pose: CameraPose, intrinsics: Intrinsics,
                     near_m: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image bounds of many boxes at once: those of :func:`clipped_projection`'s points.

    Parameters
    ----------
    centres : (N, 3) float
        Box centres, world frame, metres.
    rotations : (N, 3, 3) float
        Box-to-world rotations.
    half_extents : (N, 3) float
        Half sizes, metres.
    pose, intrinsics, near_m
        As for :func:`clipped_projection`.

    Returns
    -------
    lo, hi : (N, 2) float64
        Smallest and largest image ``(u, v)`` of each box's clipped silhouette, pixels;
        NaN for a box wholly behind ``near_m``.
    distance : (N,) float64
        Camera-to-centre distance, metres.
    """
    corners = centres[:, None, :] + (_CORNERS[None] * half_extents[:, None, :]) \
        @ rotations.transpose(0, 2, 1)
    cam = (corners - pose.position) @ pose.rotation
    z = cam[..., 2]
    uv = np.stack([intrinsics.fx * cam[..., 0] / z + intrinsics.cx,
                   intrinsics.fy * cam[..., 1] / z + intrinsics.cy], axis=-1)
    lo, hi = uv.min(axis=1), uv.max(axis=1)
    behind = z < near_m
    lo[behind.all(axis=1)] = hi[behind.all(axis=1)] = math.nan  # no point, no crossing
    for i in np.flatnonzero(behind.any(axis=1) & ~behind.all(axis=1)):  # crossing the plane
        points = clipped_projection(OrientedBox(centres[i], rotations[i], half_extents[i]),
                                    pose, intrinsics, near_m)
        lo[i], hi[i] = points.min(axis=0), points.max(axis=0)
    distance = np.linalg.norm(pose.world_to_camera(centres), axis=1)
    return lo, hi, distance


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
