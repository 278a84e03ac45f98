"""Image motion of a rotating camera: the homography ``H = K R K^-1`` and its checks.

A camera that only rotates maps every scene point (and, for a camera that also
translates, every point far enough away) from its previous image to the current one
by the 3x3 homography ``H = K R K^-1``, where ``K`` is the camera matrix and ``R``
the rotation taking directions in the previous optical frame to the current one.
A drone knows ``R`` from its IMU (attitude) and the gimbal encoders; trackers
receive ``H`` through the optional ``camera_motion`` method of
:mod:`adtrack.interface`.

Conventions: optical frames are OpenCV's (x right, y down, z forward); image points
are ``(u, v)`` = (column, row) in continuous 0-based pixels (the centre of pixel
``(i, j)`` is ``(i + 0.5, j + 0.5)``), the coordinates of the boxes ``(x, y, w, h)``;
a homography maps homogeneous ``(u, v, 1)`` of the previous frame to the current one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from adtrack.errors import InvalidValue

#: Smallest ``|det|`` of a homography scaled to ``H[2, 2] = 1`` that counts as invertible.
_MIN_DETERMINANT = 1e-9


def rotation_homography(camera_matrix: Any, rotation_previous: Any,
                        rotation_current: Any) -> np.ndarray:
    """The image-to-image homography of a camera rotation, previous frame -> current.

    Parameters
    ----------
    camera_matrix : (3, 3) float
        Intrinsics ``K`` (pixels, principal point in continuous 0-based coordinates).
    rotation_previous, rotation_current : (3, 3) float
        Camera-to-world rotations of the two frames (columns: the optical axes in the
        world frame).

    Returns
    -------
    (3, 3) float64
        ``K R_current^T R_previous K^-1``, scaled so that ``H[2, 2] = 1`` when it is
        not 0.
    """
    k = np.asarray(camera_matrix, dtype=np.float64)
    relative = np.asarray(rotation_current, dtype=np.float64).T @ np.asarray(
        rotation_previous, dtype=np.float64)
    return normalised(k @ relative @ np.linalg.inv(k))


def normalised(homography: np.ndarray) -> np.ndarray:
    """``homography`` divided by ``H[2, 2]`` (unchanged when that is 0)."""
    scale = homography[2, 2]
    return homography / scale if scale != 0 else homography


def check_homography(homography: Any, name: str = "homography") -> np.ndarray:
    """``homography`` as a (3, 3) float64 array scaled to ``H[2, 2] = 1``, validated.

    Raises
    ------
    InvalidValue
        For anything but a 3x3 array of finite numbers, or a matrix that is not
        invertible (``|det| < 1e-9`` after the scaling, or ``H[2, 2] = 0``); the message
        names ``name`` and the problem.
    """
    try:
        matrix = np.asarray(homography, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidValue(f"{name} must be a 3x3 array of numbers, got "
                           f"{type(homography).__name__}") from None
    if matrix.shape != (3, 3):
        raise InvalidValue(f"{name} must be a 3x3 matrix, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise InvalidValue(f"{name} must be finite, got {matrix.tolist()}")
    if matrix[2, 2] == 0:
        raise InvalidValue(f"{name}[2, 2] is 0 (maps points to infinity), got "
                           f"{matrix.tolist()}")
    matrix = normalised(matrix)
    if abs(float(np.linalg.det(matrix))) < _MIN_DETERMINANT:
        raise InvalidValue(f"{name} is not invertible (determinant "
                           f"{float(np.linalg.det(matrix)):.3g}), got {matrix.tolist()}")
    return matrix


def map_points(homography: np.ndarray, points_uv: Any) -> np.ndarray:
    """Map ``(..., 2)`` image points ``(u, v)`` (pixels) by a homography.

    Points whose image is at infinity (homogeneous scale 0) come back non-finite.
    """
    points = np.asarray(points_uv, dtype=np.float64)
    h = homography
    u, v = points[..., 0], points[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = h[2, 0] * u + h[2, 1] * v + h[2, 2]
        mapped_u = (h[0, 0] * u + h[0, 1] * v + h[0, 2]) / w
        mapped_v = (h[1, 0] * u + h[1, 1] * v + h[1, 2]) / w
    return np.stack([mapped_u, mapped_v], axis=-1)


def map_centre(homography: np.ndarray, centre_rc: np.ndarray) -> np.ndarray:
    """Map a centre ``(row, col)`` (pixels; the trackers' internal order) by a homography."""
    col, row = map_points(homography, np.asarray(centre_rc, dtype=np.float64)[::-1])
    return np.array([row, col])


__all__ = ["check_homography", "map_centre", "map_points", "normalised", "rotation_homography"]
