"""End to end on the shared real sequences: bench two trackers, recompute the scores here.

The scores are recomputed from the written result files with plain Python (no toolkit
code), following the OTB definitions: IoU of (x, y, w, h) rectangles, centre distance,
DP = fraction of frames within 20 px, AUC = mean over t in 0:0.05:1 of the fraction of
frames with IoU > t, each averaged over sequences.
"""

from __future__ import annotations

import importlib
import json
import math

import pytest

from adtrack.eval.runner import BenchConfig, run_bench
from scenarios.cli import main

SEQUENCES = ("car16_1", "MountainBike6")
FRAMES = 30


def _presets():
    try:
        return list(importlib.import_module("adtrack").PRESETS)
    except (ImportError, AttributeError):
        return []


def _read_rows(path):
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            rows.append(
                [float(v) for v in line.replace("\t", ",").replace(" ", ",").split(",") if v]
            )
    return rows


def _scores(result_rows, gt_rows):
    dp_hits, overlaps = [], []
    for (px, py, pw, ph), (gx, gy, gw, gh) in zip(result_rows, gt_rows, strict=True):
        dx = (px + pw / 2) - (gx + gw / 2)
        dy = (py + ph / 2) - (gy + gh / 2)
        dp_hits.append(math.hypot(dx, dy) <= 20)
        iw = max(0.0, min(px + pw, gx + gw) - max(px, gx))
        ih = max(0.0, min(py + ph, gy + gh) - max(py, gy))
        overlaps.append(iw * ih / (pw * ph + gw * gh - iw * ih))
    dp = sum(dp_hits) / len(dp_hits)
    thresholds = [k / 20 for k in range(21)]
    auc = sum(sum(o > t for o in overlaps) / len(overlaps) for t in thresholds) / 21
    return dp, auc


def _check_summary(root, out, trackers):
    summary = json.loads((out / "summary.json").read_text())["trackers"]
    assert set(summary) == set(trackers)
    gt_files = {p.parent.name: p for p in root.glob("*/*/groundtruth_rect.txt")}
    for tracker in trackers:
        per_seq = {}
        for name in SEQUENCES:
            rows = _read_rows(out / "results" / tracker / f"{name}.txt")
            gt = _read_rows(gt_files[name])[:FRAMES]
            assert len(rows) == FRAMES
            assert rows[0] == pytest.approx(gt[0], abs=1e-3)  # frame 1 is the init box
            per_seq[name] = _scores(rows, gt)  # both 1-based: the origin cancels
            entry = summary[tracker]["sequences"][name]
            assert entry["dp"] == pytest.approx(per_seq[name][0], abs=1e-6)
            assert entry["auc"] == pytest.approx(per_seq[name][1], abs=1e-6)
            assert entry["frames"] == FRAMES and entry["fps"] > 0
        assert summary[tracker]["dp"] == pytest.approx(
            sum(v[0] for v in per_seq.values()) / len(SEQUENCES), abs=1e-6
        )
        assert summary[tracker]["auc"] == pytest.approx(
            sum(v[1] for v in per_seq.values()) / len(SEQUENCES), abs=1e-6
        )
    return summary


def test_two_presets_on_shared_sequences(shared, tmp_path):
    root = shared("sequences")
    presets = _presets()
    if len(presets) < 2:
        pytest.skip("the adtrack package does not provide two presets yet")
    trackers = ("adtrack", "bacf") if {"adtrack", "bacf"} <= set(presets) else tuple(presets[:2])
    out = tmp_path / "out"
    run = run_bench(BenchConfig(
        dataset=root, out=out, trackers=trackers, workers=2, sequences=SEQUENCES,
        max_frames=FRAMES, progress=False,
    ))  # fmt: skip
    assert run.problems == [] and len(run.outcomes) == 4
    code = main(["score", str(out), "--dataset", str(root), "--sequences", ",".join(SEQUENCES),
                 "--max-frames", str(FRAMES), "--out", str(out)])  # fmt: skip
    assert code == 0
    summary = _check_summary(root, out, trackers)
    # the tracker tracks: far better than the no-motion baseline would on car16_1's scale change
    assert all(summary[t]["dp"] > 0.5 for t in trackers)


def test_opencv_and_static_on_shared_sequences(shared, tmp_path):
    root = shared("sequences")
    from adtrack.eval.trackers import opencv_trackers

    trackers = (*sorted(opencv_trackers())[:1], "static")
    out = tmp_path / "out"
    code = main(["bench", str(root), "--trackers", ",".join(trackers), "--out", str(out),
                 "--sequences", ",".join(SEQUENCES), "--max-frames", str(FRAMES),
                 "--workers", "2", "--no-progress"])  # fmt: skip
    assert code == 0
    _check_summary(root, out, trackers)
