"""Statistics of the calibration report (sim.imagestats) on hand-built images and real frames."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.imagestats import (
    NOISE_BANDS,
    frame_stats,
    image_files,
    luma_of,
    matched,
    noise_in_bands,
    read_rgb,
)

NIGHT_FRAMES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "night_frames"


def test_luma_and_dark_fraction_of_a_known_image() -> None:
    image = np.zeros((480, 640, 3), np.uint8)
    image[:, :] = (30, 60, 90)  # luma = mean of the channels = 60
    image[:120] = (5, 10, 15)  # luma 10 < 20 on a quarter of the rows
    stats = frame_stats(image)
    assert stats.luma == pytest.approx(0.25 * 10 + 0.75 * 60)
    assert stats.dark_fraction == pytest.approx(0.25)
    assert stats.blobs_per_mpix == 0.0 and math.isnan(stats.blob_area_px)


def test_matched_resolution_is_area_averaging_to_640_wide() -> None:
    image = np.zeros((720, 1280, 3), np.uint8)
    image[::2, ::2] = 200  # one of each 2 x 2 block: the area average is 50
    small = matched(image)
    assert small.shape == (360, 640, 3)
    assert np.all(small == 50)
    assert matched(small) is small
    with pytest.raises(ValueError, match=r"expected an \(H, W, 3\) uint8 image"):
        matched(np.zeros((4, 4), np.uint8))


def test_saturated_blobs_are_counted_per_megapixel_with_their_size() -> None:
    image = np.full((480, 640, 3), 5, np.uint8)
    for k in range(5):  # five 3 x 3 blobs (9 px), one 2 x 2 (4 px), apart
        image[40 + 60 * k: 43 + 60 * k, 100:103] = (255, 180, 60)  # red channel saturated
    image[400:402, 500:502] = 255
    image[300, 300] = (240, 240, 240)  # bright but not saturated: no blob
    stats = frame_stats(image)
    assert stats.blobs_per_mpix == pytest.approx(6 / (640 * 480 / 1e6))
    assert stats.blob_area_px == 9.0


@pytest.mark.parametrize("sigma, band", [(1.0, 0), (2.0, 1), (3.0, 2)])
def test_noise_estimate_recovers_a_known_sigma_on_a_ramp(sigma: float, band: int) -> None:
    low, high = NOISE_BANDS[band]
    rng = np.random.default_rng(band)
    rows = np.linspace(low + 0.5, high - 0.5, 480)[:, None] * np.ones((1, 640))
    grey = np.clip(np.round(rows + sigma * rng.standard_normal(rows.shape)), 0, 255)
    image = np.repeat(grey.astype(np.uint8)[..., None], 3, axis=2)
    estimate = frame_stats(image).noise
    # Equal channels: luma noise = sigma, plus the 1/12 level^2 of 8-bit rounding; the
    # Laplacian-difference kernel cancels the ramp.
    assert estimate[band] == pytest.approx(math.sqrt(sigma**2 + 1.0 / 12.0), rel=0.05)
    others = [v for i, v in enumerate(estimate) if i != band]
    assert all(math.isnan(v) for v in others)  # no flat pixel in the other bands


def test_noise_of_independent_channels_is_divided_by_sqrt3_in_luma() -> None:
    rng = np.random.default_rng(7)
    image = np.clip(np.round(18.0 + 3.0 * rng.standard_normal((480, 640, 3))), 0, 255)
    luma = luma_of(image.astype(np.uint8))
    # Each channel: variance 9 + 1/12; the mean of three: a third of it.
    assert noise_in_bands(luma)[1] == pytest.approx(math.sqrt((9.0 + 1.0 / 12.0) / 3.0), rel=0.05)


def test_edges_are_not_taken_for_noise() -> None:
    image = np.full((480, 640, 3), 16, np.uint8)
    image[:, 320:] = 40  # a step of 24 levels: not flat near it, flat elsewhere
    assert noise_in_bands(luma_of(image))[1] == pytest.approx(0.0, abs=1e-6)


def test_bad_folders_and_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not a directory"):
        image_files(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match=r"no \.jpg/\.jpeg/\.png frame"):
        image_files(tmp_path)
    bad = tmp_path / "x.jpg"
    bad.write_bytes(b"not a jpeg")
    with pytest.raises(OSError, match=r"x\.jpg: not a readable image"):
        read_rgb(bad)


@pytest.mark.skipif(not NIGHT_FRAMES.is_dir(), reason=f"{NIGHT_FRAMES} absent (shared data)")
def test_real_night_frames_match_the_published_luma_statistics() -> None:
    """The shared data README: median frame luma 23.6, 10th-90th percentile 10.7-46.4.

    Decoded at half size by the JPEG decoder's DCT scaling (6x faster; 1920 px is still
    3x the matched width, and area averaging keeps the mean).
    """
    lumas = [frame_stats(np.ascontiguousarray(cv2.imread(str(p), cv2.IMREAD_REDUCED_COLOR_2)
                                              [:, :, ::-1])).luma
             for p in image_files(NIGHT_FRAMES)]
    assert len(lumas) == 61
    p10, p50, p90 = np.percentile(lumas, [10, 50, 90])
    assert p50 == pytest.approx(23.6, abs=0.15)
    assert p10 == pytest.approx(10.7, abs=0.15) and p90 == pytest.approx(46.4, abs=0.15)
