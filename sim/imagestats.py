"""Image statistics for calibrating the night camera against real frames.

Every statistic is computed on a frame resized to :data:`MATCHED_WIDTH` (640) pixels
wide with area averaging (``cv2.INTER_AREA``; the height keeps the aspect ratio), so
real 4K footage and 320x240 renders are compared at the same scale. Luma is the mean
of the three 8-bit channels (the definition of issue 13, not Rec. 709).

=================== ==========================================================
``luma``            mean luma of the frame, 8-bit levels
``dark_fraction``   fraction of pixels with luma < :data:`DARK_LEVEL` (20)
``blobs_per_mpix``  8-connected blobs of saturated pixels (some channel >=
                    :data:`SATURATED_LEVEL`, 250) per megapixel of the matched frame
``blob_area_px``    median area of those blobs, matched pixels (NaN without any)
``noise``           noise standard deviation (8-bit levels) in flat regions per
                    luma band (:data:`NOISE_BANDS`), NaN where a band has fewer
                    than :data:`MIN_NOISE_PIXELS` flat pixels
=================== ==========================================================

Noise estimate: the response ``r`` of Immerkaer's Laplacian-difference kernel
``[[1, -2, 1], [-2, 4, -2], [1, -2, 1]]`` cancels every surface that is locally
linear in x and y, and on white noise of standard deviation ``s`` has standard
deviation ``6 s`` (the kernel's L2 norm). On the pixels that are flat (gradient
magnitude of the luma smoothed by a Gaussian of 2 px below :data:`FLAT_GRADIENT`
levels per pixel) and whose smoothed luma lies in the band, Immerkaer's estimate
``s = sqrt(pi / 2) mean(|r|) / 6`` (the mean absolute value of a zero-mean normal is
``sqrt(2 / pi)`` of its standard deviation; a mean rather than a median, which on
8-bit images moves in steps of 1/3 level of ``|r|``). (J. Immerkaer, "Fast noise
variance estimation", CVIU 64(2), 1996.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from adtrack.errors import InvalidValue

#: Width every frame is resized to before measuring, pixels.
MATCHED_WIDTH = 640
#: Luma below which a pixel counts as dark, 8-bit levels.
DARK_LEVEL = 20.0
#: Channel value from which a pixel counts as saturated, 8-bit levels.
SATURATED_LEVEL = 250
#: Luma bands (low, high) of the smoothed image in which noise is measured, 8-bit levels.
NOISE_BANDS: tuple[tuple[float, float], ...] = ((4.0, 12.0), (12.0, 24.0), (24.0, 48.0))
#: Largest smoothed-luma gradient magnitude of a flat pixel, levels per pixel.
FLAT_GRADIENT = 1.5
#: Fewest flat pixels a band needs for a noise estimate.
MIN_NOISE_PIXELS = 500

_IMMERKAER = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]], np.float32)
_MEAN_ABS_TO_SIGMA = math.sqrt(math.pi / 2.0)


@dataclass(frozen=True)
class FrameStats:
    """Statistics of one frame at matched resolution (see the module docstring)."""

    luma: float
    dark_fraction: float
    blobs_per_mpix: float
    blob_area_px: float
    noise: tuple[float, ...]


def matched(image: np.ndarray, width: int = MATCHED_WIDTH) -> np.ndarray:
    """Resize an (H, W, 3) uint8 frame to ``width`` pixels wide with area averaging."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InvalidValue(f"expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    h, w = image.shape[:2]
    if w == width:
        return image
    height = max(1, round(h * width / w))
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def luma_of(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 luma: the mean of the three 8-bit channels."""
    return image.astype(np.float32).mean(axis=2)


def saturated_blobs(image: np.ndarray) -> np.ndarray:
    """Areas (pixels) of the 8-connected blobs where some channel is >= SATURATED_LEVEL."""
    mask = (image.max(axis=2) >= SATURATED_LEVEL).astype(np.uint8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return stats[1:count, cv2.CC_STAT_AREA].astype(np.int64)


def noise_in_bands(luma: np.ndarray,
                   bands: tuple[tuple[float, float], ...] = NOISE_BANDS) -> tuple[float, ...]:
    """Noise standard deviation (levels) of the flat pixels in each smoothed-luma band."""
    response = cv2.filter2D(luma, cv2.CV_32F, _IMMERKAER, borderType=cv2.BORDER_REFLECT_101)
    smooth = cv2.GaussianBlur(luma, (0, 0), 2.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    flat = np.hypot(gx, gy) < FLAT_GRADIENT
    flat[[0, -1], :] = False
    flat[:, [0, -1]] = False
    out = []
    for low, high in bands:
        pick = flat & (smooth >= low) & (smooth < high)
        if int(pick.sum()) < MIN_NOISE_PIXELS:
            out.append(math.nan)
        else:
            mean_abs = float(np.abs(response[pick]).mean(dtype=np.float64))
            out.append(mean_abs * _MEAN_ABS_TO_SIGMA / 6.0)
    return tuple(out)


def frame_stats(image: np.ndarray) -> FrameStats:
    """Statistics of an (H, W, 3) uint8 RGB (or BGR: every statistic is symmetric) frame."""
    small = matched(image)
    luma = luma_of(small)
    areas = saturated_blobs(small)
    mpix = small.shape[0] * small.shape[1] / 1e6
    return FrameStats(
        luma=float(luma.mean()),
        dark_fraction=float((luma < DARK_LEVEL).mean()),
        blobs_per_mpix=float(areas.size / mpix),
        blob_area_px=float(np.median(areas)) if areas.size else math.nan,
        noise=noise_in_bands(luma),
    )


def image_files(folder: Path) -> list[Path]:
    """The .jpg/.jpeg/.png files of ``folder`` (recursively), sorted.

    Raises
    ------
    FileNotFoundError
        When ``folder`` is not a directory or holds no image.
    """
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a directory of frames")
    files = sorted(p for p in folder.rglob("*")
                   if p.suffix.lower() in (".jpg", ".jpeg", ".png") and p.is_file())
    if not files:
        raise FileNotFoundError(f"{folder}: no .jpg/.jpeg/.png frame in it")
    return files


def read_rgb(path: Path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB; OSError naming the file when unreadable."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise OSError(f"{path}: not a readable image")
    return np.ascontiguousarray(image[:, :, ::-1])
