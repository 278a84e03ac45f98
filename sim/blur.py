"""Motion blur of the night camera: image motion during the exposure and a blur along it.

:func:`exposure_flow` gives the image motion of every pixel during the exposure from the
camera's linear and angular velocity and the targets' velocities (first order);
:func:`motion_blur` averages the electron-rate image along it (a box blur along each
pixel's path). Both are single compiled (numba) passes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.camera import Intrinsics
from sim.kernels import VECTOR_KERNEL
from sim.render import SurfaceGeometry


@numba.njit(**VECTOR_KERNEL)
def _flow_kernel(position: np.ndarray, sky: np.ndarray, point_velocity: np.ndarray,
                 v_cam: np.ndarray, w_cam: np.ndarray, exposure_s: float, fx: float, fy: float,
                 cx: float, cy: float, flow: np.ndarray) -> None:  # pragma: no cover - compiled
    """Fill ``flow`` (2, H, W) with the law of :func:`exposure_flow`, float32 throughout.

    ``point_velocity`` is (3, H, W) or (3, 1, 1) (static scene: not read). The ray
    slopes are computed as in :attr:`sim.camera.Intrinsics.rays` and the operations
    keep numpy's order, so the result equals the array expression bit for bit.
    """
    _, h, w = position.shape
    vx, vy, vz = np.float32(v_cam[0]), np.float32(v_cam[1]), np.float32(v_cam[2])
    wx, wy, wz = np.float32(w_cam[0]), np.float32(w_cam[1]), np.float32(w_cam[2])
    moving = point_velocity.shape[1] == h
    t = np.float32(exposure_s)
    ffx, ffy = np.float32(fx), np.float32(fy)
    zero, z_min = np.float32(0.0), np.float32(1e-3)
    gxs = np.empty(w, np.float32)
    for c in range(w):
        gxs[c] = np.float32((c + 0.5 - cx) / fx)
    for r in range(h):
        gy = np.float32((r + 0.5 - cy) / fy)
        for c in range(w):
            x, y, z = position[0, r, c], position[1, r, c], position[2, r, c]
            # dP/dt = v_point - v_cam - w x P
            dx = y * wz - z * wy - vx
            dy = z * wx - x * wz - vy
            dz = x * wy - y * wx - vz
            if moving:
                dx += point_velocity[0, r, c]
                dy += point_velocity[1, r, c]
                dz += point_velocity[2, r, c]
            # du = fx (dX - X/Z dZ) / Z t, X/Z = gx the ray slope (likewise dv)
            scale = t / max(z, z_min)
            u = (dx - gxs[c] * dz) * scale * ffx
            v = (dy - gy * dz) * scale * ffy
            flow[0, r, c] = zero if sky[r, c] else u
            flow[1, r, c] = zero if sky[r, c] else v


def exposure_flow(
    geometry: SurfaceGeometry,
    intrinsics: Intrinsics,
    exposure_s: float,
    camera_velocity: np.ndarray,
    camera_angular_velocity: np.ndarray,
    point_velocity: np.ndarray | None = None,
) -> np.ndarray:
    """Image motion of every pixel during the exposure (first order in time).

    Parameters
    ----------
    geometry : SurfaceGeometry
    intrinsics : Intrinsics
    exposure_s : float
        Exposure time, seconds.
    camera_velocity : (3,) float
        Camera linear velocity in the optical frame, m/s.
    camera_angular_velocity : (3,) float
        Camera angular velocity in the optical frame, rad/s.
    point_velocity : (3, H, W) float32 or None
        Velocity of the scene point seen at each pixel, optical-frame axes, m/s
        (zero for static geometry).

    Returns
    -------
    (2, H, W) float32
        Displacement ``(du, dv)`` in pixels accumulated over the exposure:
        ``du = fx t (dX/dt - (X/Z) dZ/dt) / Z`` (likewise ``dv`` with ``fy``, ``Y``)
        with ``dP/dt = v_point - v_cam - w x P``, ``Z`` floored at 1 mm; zero on sky
        pixels. One compiled pass (numba, float32).
    """
    position = geometry.position
    h, w = position.shape[1:]
    moving = (np.zeros((3, 1, 1), np.float32) if point_velocity is None
              else np.ascontiguousarray(point_velocity, dtype=np.float32))
    flow = np.empty((2, h, w), dtype=np.float32)
    _flow_kernel(np.ascontiguousarray(position, dtype=np.float32),
                 np.ascontiguousarray(geometry.sky, dtype=np.bool_), moving,
                 np.asarray(camera_velocity, dtype=np.float64),
                 np.asarray(camera_angular_velocity, dtype=np.float64), float(exposure_s),
                 float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx),
                 float(intrinsics.cy), flow)
    return flow


#: Pixels of a row that :func:`motion_blur` samples together (the length of its scratch rows).
BLUR_SEGMENT = 64


@numba.njit(inline="always", **VECTOR_KERNEL)
def _add_run(flat: np.ndarray, plane: int, w: int, start: int, scratch: np.ndarray, first: int,
             count: int) -> None:  # pragma: no cover - compiled
    """Add the bilinear samples of a run of segment pixels to their accumulators.

    Pixel ``first + q`` (``q < count``) samples the 2 x 2 cell whose top-left is at
    flat index ``start + q`` of each of the three planes of ``flat`` (``plane``
    values apart); ``scratch`` holds per segment pixel ``k`` its fractions
    ``fx = scratch[k]``, ``fy = scratch[S + k]`` and its accumulators
    ``scratch[(2 + ch) S + k]``, ``S`` = :data:`BLUR_SEGMENT`. Unsigned indices
    and one scratch array let the loop vectorise with contiguous loads.
    """
    one, seg = np.uint64(1), np.uint64(BLUR_SEGMENT)
    down, c1 = np.uint64(w), np.uint64(plane)
    c2 = c1 + c1
    base, at = np.uint64(start), np.uint64(first)
    for q in range(count):
        i, k = base + np.uint64(q), at + np.uint64(q)
        fx, fy = scratch[k], scratch[k + seg]
        for ch_offset, acc in ((np.uint64(0), np.uint64(2)), (c1, np.uint64(3)),
                               (c2, np.uint64(4))):
            j = i + ch_offset
            top = flat[j] + fx * (flat[j + one] - flat[j])
            bottom = flat[j + down] + fx * (flat[j + down + one] - flat[j + down])
            scratch[k + acc * seg] += top + fy * (bottom - top)


@numba.njit(**VECTOR_KERNEL)
def _blur_kernel(rate: np.ndarray, flow: np.ndarray, offsets: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Average of bilinear samples of ``rate`` at ``p + s flow(p)``, ``s`` in ``offsets``.

    ``rate`` (3, H, W) C-contiguous, H, W >= 2. Coordinates are clamped to
    ``[0, W - 1] x [0, H - 1]`` (``BORDER_REPLICATE``); the cell of a sample at
    ``(x, y)`` is ``(min(floor(x), W - 2), min(floor(y), H - 2))``. Row by row, in
    segments of :data:`BLUR_SEGMENT` pixels, each sample offset first computes
    the fractions and the cell offset (cell index minus pixel index) of every
    pixel, then splits the segment into runs of equal offset, each read from
    contiguous memory (:func:`_add_run`); in a smooth flow a segment is one run or
    two.
    """
    _, h, w = rate.shape
    plane = h * w
    flat = rate.ravel()
    zero = np.float32(0.0)
    wm1, hm1 = np.float32(w - 1), np.float32(h - 1)
    xmax, ymax, iw = np.int32(w - 2), np.int32(h - 2), np.int32(w)
    inv = np.float32(1.0 / offsets.size)
    seg = BLUR_SEGMENT
    scratch = np.zeros(5 * seg, np.float32)  # fx, fy, three accumulators
    rel = np.zeros(seg, np.int32)  # cell index minus segment pixel index
    steps = np.arange(seg).astype(np.int32)
    cols = steps.astype(np.float32)
    for r in range(h):
        fr = np.float32(r)
        for c0 in range(0, w, seg):
            n = min(seg, w - c0)
            du, dv = flow[0, r, c0:c0 + n], flow[1, r, c0:c0 + n]
            fc0 = np.float32(c0)
            scratch[2 * seg:] = 0.0
            for i in range(offsets.size):
                s = offsets[i]
                for k in range(n):
                    x = min(max((fc0 + cols[k]) + s * du[k], zero), wm1)
                    y = min(max(fr + s * dv[k], zero), hm1)
                    ix, iy = min(np.int32(x), xmax), min(np.int32(y), ymax)
                    scratch[k] = x - np.float32(ix)
                    scratch[seg + k] = y - np.float32(iy)
                    rel[k] = iy * iw + ix - steps[k]
                same = True
                for k in range(n):
                    same &= rel[k] == rel[0]
                if same:
                    _add_run(flat, plane, w, rel[0], scratch, 0, n)
                    continue
                k0 = 0
                for k in range(1, n + 1):
                    if k == n or rel[k] != rel[k0]:
                        _add_run(flat, plane, w, rel[k0] + k0, scratch, k0, k - k0)
                        k0 = k
            o0, o1, o2 = out[0, r, c0:c0 + n], out[1, r, c0:c0 + n], out[2, r, c0:c0 + n]
            for k in range(n):
                o0[k] = scratch[2 * seg + k] * inv
                o1[k] = scratch[3 * seg + k] * inv
                o2[k] = scratch[4 * seg + k] * inv


@numba.njit(**VECTOR_KERNEL)
def _longest_squared(flow: np.ndarray) -> np.float32:  # pragma: no cover - compiled
    """Largest ``du^2 + dv^2`` of a (2, H, W) flow."""
    best = np.float32(0.0)
    du, dv = flow[0], flow[1]
    for r in range(du.shape[0]):
        for c in range(du.shape[1]):
            best = max(best, du[r, c] * du[r, c] + dv[r, c] * dv[r, c])
    return best


def motion_blur(rate: np.ndarray, flow: np.ndarray, max_samples: int) -> tuple[np.ndarray, int]:
    """Average ``rate`` along each pixel's exposure path.

    Parameters
    ----------
    rate : (3, H, W) float32
    flow : (2, H, W) float32
        Exposure displacement from :func:`exposure_flow`, pixels.
    max_samples : int
        Cap on the number of samples along the path (>= 2).

    Returns
    -------
    (blurred (3, H, W) float32, samples used)
        ``N = min(max(2, ceil(L) + 1), max_samples)`` bilinear samples at ``p + s f(p)``,
        ``s`` evenly spaced in ``[-1/2, 1/2]``, ``L`` the longest path (pixels), the
        image border replicated (coordinates clamped to the image). With one sample
        (``L < 1/2``) the input is returned. One compiled pass (numba).
    """
    flow = np.ascontiguousarray(flow, dtype=np.float32)
    longest = math.sqrt(float(_longest_squared(flow))) if flow.size else 0.0
    if longest < 0.5:
        return rate, 1
    samples = int(min(max(2, math.ceil(longest) + 1), max_samples))
    src = np.ascontiguousarray(rate, dtype=np.float32)
    h, w = src.shape[1:]
    if h < 2 or w < 2:  # the kernel reads 2 x 2 cells: replicate a 1-pixel image edge
        src = np.pad(src, ((0, 0), (0, int(h < 2)), (0, int(w < 2))), mode="edge")
        flow = np.pad(flow, ((0, 0), (0, int(h < 2)), (0, int(w < 2))), mode="edge")
    out = np.empty_like(src)
    _blur_kernel(src, flow, np.linspace(-0.5, 0.5, samples, dtype=np.float32), out)
    return out[:, :h, :w], samples

