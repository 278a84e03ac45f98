"""Synthetic datasets for the evaluation tests (helpers only; no tests here)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def moving_square(
    n: int, *, size=(72, 96), box=(20.0, 18.0, 16.0, 16.0), step=(2.0, 1.0), seed=0
) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames (RGB uint8) of a bright textured square drifting over a dim textured
    background, and its 0-based ground-truth boxes (N, 4).
    """
    rng = np.random.default_rng(seed)
    background = rng.integers(20, 60, (*size, 3), dtype=np.uint8)
    patch = rng.integers(150, 255, (int(box[3]), int(box[2]), 3), dtype=np.uint8)
    frames, gt = [], []
    for i in range(n):
        x, y = round(box[0] + step[0] * i), round(box[1] + step[1] * i)
        img = background.copy()
        img[y : y + patch.shape[0], x : x + patch.shape[1]] = patch
        frames.append(img)
        gt.append((x, y, box[2], box[3]))
    return frames, np.asarray(gt, dtype=np.float64)


def write_otb_sequence(
    root: Path, name: str, frames: list[np.ndarray], gt0: np.ndarray, *, extra_lines: int = 0
) -> Path:
    """Write ``root/name/img/0001.png...`` and a 1-based ``groundtruth_rect.txt``."""
    img_dir = root / name / "img"
    img_dir.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(frames):
        cv2.imwrite(str(img_dir / f"{i + 1:04d}.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    rows = [f"{x + 1:g},{y + 1:g},{w:g},{h:g}" for x, y, w, h in gt0]
    rows += [rows[-1]] * extra_lines
    (root / name / "groundtruth_rect.txt").write_text("\n".join(rows) + "\n")
    return root / name


def make_dataset(root: Path, names=("alpha", "beta"), n: int = 12) -> dict[str, np.ndarray]:
    """A small OTB-layout dataset; returns the 0-based ground truth per sequence."""
    truth = {}
    for k, name in enumerate(names):
        frames, gt = moving_square(n, seed=k, step=(2.0 - k, 1.0 + k))
        write_otb_sequence(root, name, frames, gt)
        truth[name] = gt
    return truth
