r"""Calibration report: our night camera's frame statistics next to real night UAV frames.

Usage::

    python benchmarks/night_calibration.py --real ../shared/data/night_frames \
        --preset urban_night --preset moonless_rural --out /tmp/calibration
    python benchmarks/night_calibration.py --real DIR --ours runs/export/SEQ/img --out DIR

For the real frames (every .jpg/.png under ``--real``) and for each rendered preset
(``--preset``: ``--seeds`` sequences of ``--frames`` frames at ``--resolution``
(default 640x480, the matched width: no resampling of our noise) exported with
:func:`scenarios.export.export_sequence` into ``OUT/sim/``, the first ``--warmup`` frames of
each skipped while the auto-exposure settles, then every ``--stride``-th) or each
folder of our frames (``--ours``), the statistics of :mod:`sim.imagestats` at 640 px
wide. Prints a table of the real 10th/50th/90th percentiles and ours, and writes into
``--out``: ``stats.json`` (every frame's statistics), ``distributions.png`` (the
distributions, real vs ours) and ``side_by_side_<name>.jpg`` (real frames next to
ours, for the user only: the real frames belong to their authors, never commit
them). The target of issue 13: median luma and dark fraction of each night preset
inside the real 10th-90th percentile range, noise within 2x of the real one in the
same luma band.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.imagestats import (
    NOISE_BANDS,
    FrameStats,
    frame_stats,
    image_files,
    matched,
    read_rgb,
)

PERCENTILES = (10, 50, 90)


def stats_of_files(files: list[Path]) -> list[FrameStats]:
    """:func:`sim.imagestats.frame_stats` of every file."""
    return [frame_stats(read_rgb(path)) for path in files]


def render_preset(preset: str, out: Path, seeds: int, frames: int, warmup: int,
                  stride: int, size: tuple[int, int]) -> list[Path]:
    """Export ``seeds`` sequences of ``preset`` at ``size`` (W, H) under ``out``.

    Returns the frames to measure: per sequence, every ``stride``-th after ``warmup``.
    """
    from scenarios.export import export_sequence, preset_spec

    picked: list[Path] = []
    for seed in range(seeds):
        spec = preset_spec(preset, frames=frames, seed=seed, width=size[0], height=size[1])
        export_sequence(spec, out, overwrite=True)
        images = sorted((out / spec.name / "img").glob("*.jpg"))
        picked.extend(images[warmup::stride])
    return picked


def columns(stats: list[FrameStats]) -> dict[str, np.ndarray]:
    """Per-statistic arrays over frames (``noise_LOW_HIGH`` one per band)."""
    out = {
        "luma": np.array([s.luma for s in stats]),
        "dark_fraction": np.array([s.dark_fraction for s in stats]),
        "blobs_per_mpix": np.array([s.blobs_per_mpix for s in stats]),
        "blob_area_px": np.array([s.blob_area_px for s in stats]),
    }
    for i, (low, high) in enumerate(NOISE_BANDS):
        out[f"noise_{low:g}_{high:g}"] = np.array([s.noise[i] for s in stats])
    return out


def percentiles(values: np.ndarray) -> tuple[float, float, float]:
    """10th, 50th, 90th percentiles of the finite values (NaN when none)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return (math.nan, math.nan, math.nan)
    return tuple(float(v) for v in np.percentile(finite, PERCENTILES))  # type: ignore[return-value]


def verdict(key: str, real: tuple[float, float, float], ours: tuple[float, float, float]) -> str:
    """Whether ``ours`` meets the issue's target for ``key`` ('' where none is set)."""
    if key in ("luma", "dark_fraction"):
        return "in" if real[0] <= ours[1] <= real[2] else "OUT"
    if key.startswith("noise_"):
        if not (math.isfinite(real[1]) and math.isfinite(ours[1])):
            return "n/a"
        return "in" if 0.5 <= ours[1] / real[1] <= 2.0 else "OUT"
    return ""


def table(real: dict[str, np.ndarray], ours: dict[str, dict[str, np.ndarray]]) -> str:
    """The report table: per statistic, real p10/p50/p90 and each of ours."""
    names = list(ours)
    head = "| statistic | real p10 / p50 / p90 | " + " | ".join(
        f"{n} p10 / p50 / p90 | target" for n in names) + " |"
    rule = "|---|---|" + "---|---|" * len(names)
    lines = [head, rule]
    for key, values in real.items():
        r = percentiles(values)
        cells = [key, " / ".join(f"{v:.3g}" for v in r)]
        for name in names:
            o = percentiles(ours[name][key])
            cells += [" / ".join(f"{v:.3g}" for v in o), verdict(key, r, o)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(real: dict[str, np.ndarray], ours: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """Histograms (luma, dark fraction, blobs, blob size) and noise per band, real vs ours."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["luma", "dark_fraction", "blobs_per_mpix", "blob_area_px"]
    fig, axes = plt.subplots(1, 5, figsize=(19, 3.6))
    for ax, key in zip(axes, keys, strict=False):
        series = {"real": real[key], **{n: o[key] for n, o in ours.items()}}
        finite = np.concatenate([v[np.isfinite(v)] for v in series.values()])
        bins = np.linspace(0.0, max(float(finite.max()) if finite.size else 1.0, 1e-6), 21)
        for label, values in series.items():
            v = values[np.isfinite(values)]
            ax.hist(v, bins=bins, histtype="step", density=True, linewidth=1.6,
                    label=f"{label} (n={v.size})")
        ax.set_title(key)
    axes[0].legend(fontsize=7)
    ax = axes[4]
    centres = [0.5 * (lo + hi) for lo, hi in NOISE_BANDS]
    noise_keys = [k for k in real if k.startswith("noise_")]
    for label, cols in {"real": real, **ours}.items():
        med = [percentiles(cols[k])[1] for k in noise_keys]
        ax.plot(centres, med, marker="o", label=label)
    ax.set_xlabel("luma band centre")
    ax.set_ylabel("median noise std (levels)")
    ax.set_title("noise in flat regions")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def side_by_side(real_files: list[Path], our_files: list[Path], path: Path,
                 pairs: int = 4) -> None:
    """Rows of (real | ours) frames at 640 px wide, as a JPEG at ``path``."""
    picks_r = [real_files[i] for i in np.linspace(0, len(real_files) - 1, pairs).astype(int)]
    picks_o = [our_files[i] for i in np.linspace(0, len(our_files) - 1, pairs).astype(int)]
    rows = []
    for a, b in zip(picks_r, picks_o, strict=True):
        left, right = matched(read_rgb(a)), matched(read_rgb(b))
        height = max(left.shape[0], right.shape[0])
        pad = [np.pad(im, ((0, height - im.shape[0]), (0, 0), (0, 0))) for im in (left, right)]
        rows.append(np.concatenate([pad[0], np.full((height, 8, 3), 128, np.uint8), pad[1]],
                                   axis=1))
    canvas = np.concatenate(rows, axis=0)
    if not cv2.imwrite(str(path), canvas[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90]):
        raise OSError(f"could not write {path}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--real", type=Path, required=True, help="directory of real frames")
    parser.add_argument("--preset", action="append", default=[],
                        help="night-camera preset to render and measure (repeatable)")
    parser.add_argument("--ours", type=Path, action="append", default=[],
                        help="directory of our frames to measure (repeatable)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--resolution", default="640x480",
                        help="render size WxH (default 640x480: the matched width, so our "
                             "frames are measured without resampling)")
    parser.add_argument("--seeds", type=int, default=4, help="sequences per preset")
    parser.add_argument("--frames", type=int, default=40, help="frames per sequence")
    parser.add_argument("--warmup", type=int, default=15, help="frames skipped per sequence")
    parser.add_argument("--stride", type=int, default=5, help="measure every N-th frame")
    args = parser.parse_args(argv)
    if not args.preset and not args.ours:
        parser.error("give at least one --preset or --ours")
    for name in ("seeds", "frames", "stride"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if not 0 <= args.warmup < args.frames:
        parser.error("--warmup must be in [0, --frames)")
    try:
        size = tuple(int(v) for v in args.resolution.lower().split("x"))
        if len(size) != 2 or min(size) < 16:
            raise ValueError
    except ValueError:
        parser.error(f"--resolution must be WxH with sides >= 16, got {args.resolution!r}")
    args.out.mkdir(parents=True, exist_ok=True)
    real_files = image_files(args.real)
    real = stats_of_files(real_files)
    ours_files: dict[str, list[Path]] = {}
    for preset in args.preset:
        ours_files[preset] = render_preset(preset, args.out / "sim", args.seeds, args.frames,
                                           args.warmup, args.stride, size)
    for folder in args.ours:
        ours_files[folder.name] = image_files(folder)
    ours = {name: stats_of_files(files) for name, files in ours_files.items()}
    real_cols = columns(real)
    ours_cols = {name: columns(s) for name, s in ours.items()}
    print(f"real: {len(real)} frames from {args.real}; "
          + ", ".join(f"{n}: {len(s)} frames" for n, s in ours.items()))
    print(table(real_cols, ours_cols))
    document = {"real": {"source": str(args.real), "frames": [asdict(s) for s in real]},
                **{n: {"frames": [asdict(s) for s in st]} for n, st in ours.items()}}
    (args.out / "stats.json").write_text(json.dumps(document, indent=1) + "\n",
                                         encoding="utf-8")
    plot(real_cols, ours_cols, args.out / "distributions.png")
    for name, files in ours_files.items():
        side_by_side(real_files, files, args.out / f"side_by_side_{name}.jpg")
    print(f"wrote {args.out}/stats.json, distributions.png, side_by_side_*.jpg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
