"""The docs' pictures: the committed PNGs, the PNG writer and the pursuit frame (--quick).

The whole ``python -m scenarios.doc_images --quick`` takes 25-40 s on 2 cores, so only
its own piece runs here (the pursuit frame, through the run observer); the OPE and
sweep pieces are ``adtrack`` commands tested elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from envs.hud import MIN_VIDEO_WIDTH, video_scale
from scenarios.doc_images import MAX_BYTES, PIECES, QUICK, make, write_png

IMG_DIR = Path(__file__).resolve().parents[1] / "docs" / "img"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name", [name for names in PIECES.values() for name in names])
def test_committed_picture_is_a_small_png(name):
    path = IMG_DIR / name
    assert path.is_file(), f"{path} missing: run python -m scenarios.doc_images"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert path.stat().st_size < MAX_BYTES
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None
    assert image.shape[1] >= MIN_VIDEO_WIDTH  # not downscaled below the video's width


def test_committed_pictures_are_referenced_by_the_docs():
    root = IMG_DIR.parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    for names in PIECES.values():
        for name in names:
            assert f"docs/img/{name}" in readme
    assert "python -m scenarios.doc_images" in readme
    for doc, names in (("evaluation.md", PIECES["ope"]), ("sweeps.md", PIECES["sweep"]),
                       ("scenarios.md", PIECES["pursuit"])):
        text = (root / "docs" / doc).read_text(encoding="utf-8")
        for name in names:
            assert f"img/{name}" in text, (doc, name)


def test_write_png_keeps_the_budget_on_noise(tmp_path):
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)  # ~900 kB as PNG
    size = write_png(tmp_path / "noise.png", noise, max_bytes=100_000)
    assert size == (tmp_path / "noise.png").stat().st_size <= 100_000
    assert cv2.imread(str(tmp_path / "noise.png")) is not None
    flat = np.full((120, 160, 3), 40, np.uint8)
    write_png(tmp_path / "flat.png", flat)
    assert np.array_equal(cv2.imread(str(tmp_path / "flat.png")), flat)  # lossless when small
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "bad.png", flat.astype(np.float32))


def test_quick_pursuit_frame_is_the_composed_video_frame(tmp_path):
    written = make(tmp_path, QUICK, ["pursuit"])
    assert written == [tmp_path / "pursuit_frame.png"]
    image = cv2.imread(str(written[0]), cv2.IMREAD_COLOR)
    width, height = QUICK.pursuit_resolution
    scale = video_scale(width)
    assert image.shape == (height * scale, width * scale, 3)
    assert written[0].stat().st_size < MAX_BYTES
