"""A synthetic night sequence made from scratch: no files needed.

The scene is built in linear light and passed through the low-light camera
model of :mod:`adtrack.eval.darken`:

* background: a procedural reflectance texture (smoothed noise, a road band
  with lane marks), values in [0, 1];
* illumination: a faint ambient level plus a few street-lamp pools
  (Gaussian in image space), so the lighting is uneven;
* target: a textured rectangle (a car-like body with a checker pattern and two
  bright headlights) moving along a smooth seeded path with a slow scale change;
* camera: exposure, Poisson shot noise, read noise, gain, quantisation, sRGB.

Everything is drawn from one ``numpy.random.Generator`` seeded by ``seed``,
so a sequence is a pure function of its arguments.  Ground-truth boxes are
exact ``(x, y, w, h)`` 0-based pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from adtrack.eval.darken import LowLightParams, frame_rng, linear_to_srgb, sensor_response


@dataclass(frozen=True)
class SyntheticSequence:
    """Frames ``(N, H, W, 3)`` uint8 RGB and their ground truth ``(N, 4)`` 0-based boxes."""

    frames: np.ndarray
    ground_truth: np.ndarray


def _texture(rng: np.random.Generator, shape: tuple[int, int], blur: float) -> np.ndarray:
    """Smoothed uniform noise rescaled to [0, 1], float32."""
    noise = rng.random(shape, dtype=np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), blur)
    lo, hi = float(smooth.min()), float(smooth.max())
    return (smooth - lo) / max(hi - lo, 1e-6)


def _background(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Reflectance of the ground: grass-like texture with a road band and lane marks."""
    grass = 0.15 + 0.25 * _texture(rng, (height, width), 3.0)
    base = np.stack([grass * 0.7, grass, grass * 0.6], axis=2)
    top, bottom = int(height * 0.35), int(height * 0.65)
    road = 0.18 + 0.06 * _texture(rng, (bottom - top, width), 1.5)
    base[top:bottom] = road[..., None]
    mid = (top + bottom) // 2
    for x0 in range(0, width, 40):
        base[mid - 1 : mid + 2, x0 : x0 + 20] = 0.8
    return base


def _illumination(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Relative irradiance: ambient plus a few lamp pools, float32 (H, W)."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    light = np.full((height, width), 0.03, dtype=np.float32)
    for _ in range(4):
        cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        sigma = rng.uniform(0.12, 0.25) * width
        light += rng.uniform(0.3, 0.8) * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma**2))
    return light


def _target_texture(
    rng: np.random.Generator, height: int, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """Reflectance (coloured body, checker pattern) and emission (two headlights) of the target."""
    colour = rng.uniform(0.3, 0.9, size=3).astype(np.float32)
    yy, xx = np.mgrid[0:height, 0:width]
    checker = ((yy // max(height // 4, 1) + xx // max(width // 6, 1)) % 2).astype(np.float32)
    body = colour[None, None, :] * (0.55 + 0.45 * checker[..., None])
    body[: max(height // 6, 1), :] *= 0.4
    emission = np.zeros_like(body)
    lamp = max(min(height, width) // 5, 1)
    rows = slice(height // 2 - lamp, height // 2 + lamp)
    emission[rows, :lamp] = 0.9
    emission[rows, width - lamp :] = 0.9
    return body, emission


def night_sequence(
    n_frames: int = 150,
    size: tuple[int, int] = (640, 360),
    seed: int = 0,
    camera: LowLightParams | None = None,
) -> SyntheticSequence:
    """Synthesise a night sequence with a moving textured target.

    Parameters
    ----------
    n_frames : int
        Number of frames (>= 2).
    size : (int, int)
        Frame ``(width, height)`` in pixels (each >= 64).
    seed : int
        Seed of the scene, the path and the sensor noise (>= 0).
    camera : LowLightParams, optional
        Sensor model; default: 1/16 exposure, gain 2, 10-bit ADC.

    Returns
    -------
    SyntheticSequence
        Frames ``(N, H, W, 3)`` uint8 RGB and exact boxes ``(N, 4)`` (0-based pixels).

    Raises
    ------
    ValueError
        For fewer than 2 frames, a frame smaller than 64 px, or a negative seed.
    """
    width, height = int(size[0]), int(size[1])
    if n_frames < 2:
        raise InvalidValue(f"n_frames must be >= 2, got {n_frames}")
    if width < 64 or height < 64:
        raise InvalidValue(f"frame size must be at least 64x64, got {width}x{height}")
    if seed < 0:
        raise InvalidValue(f"seed must be >= 0, got {seed}")
    camera = camera or LowLightParams(exposure=1 / 16, gain=2.0)
    rng = np.random.default_rng(seed)
    light = _illumination(rng, height, width)
    scene = _background(rng, height, width) * light[..., None]
    tw0, th0 = width * 0.08, width * 0.05
    reflectance, emission = _target_texture(rng, 64, 96)

    t = np.arange(n_frames) / max(n_frames - 1, 1)
    phase = rng.uniform(0, 2 * np.pi, size=2)
    cx = width * (0.5 + 0.32 * np.sin(2 * np.pi * 0.8 * t + phase[0]))
    cy = height * (0.5 + 0.25 * np.sin(2 * np.pi * 0.55 * t + phase[1]))
    zoom = 1.0 + 0.3 * np.sin(2 * np.pi * 0.5 * t)

    frames = np.empty((n_frames, height, width, 3), dtype=np.uint8)
    boxes = np.empty((n_frames, 4))
    for i in range(n_frames):
        w = max(round(tw0 * zoom[i]), 4)
        h = max(round(th0 * zoom[i]), 4)
        x0 = round(cx[i] - w / 2)
        y0 = round(cy[i] - h / 2)
        linear = scene.copy()
        x1, y1 = max(x0, 0), max(y0, 0)
        x2, y2 = min(x0 + w, width), min(y0 + h, height)
        r = int(np.clip(cy[i], 0, height - 1)), int(np.clip(cx[i], 0, width - 1))
        lit = cv2.resize(reflectance, (w, h), interpolation=cv2.INTER_AREA) * light[r]
        lit += cv2.resize(emission, (w, h), interpolation=cv2.INTER_AREA)
        linear[y1:y2, x1:x2] = lit[y1 - y0 : y2 - y0, x1 - x0 : x2 - x0]
        codes = sensor_response(linear, camera, frame_rng(seed, i, "synthetic-night"))
        frames[i] = np.round(linear_to_srgb(codes) * 255.0).astype(np.uint8)
        boxes[i] = (x0, y0, w, h)
    return SyntheticSequence(frames=frames, ground_truth=boxes)

