r"""Measure what the real tracker does in the closed loop and fit :mod:`envs.tracker_model` to it.

Two steps (both deterministic):

``collect``
    Runs the full loop (:class:`envs.loop.PursuitLoop`: rendered night frames, the
    scenario's tracker preset, the IBVS servo) on every shipped scenario for a few
    seeds and writes one CSV row per frame: the ground truth (visible and projected
    boxes, visibility, distance, the mean illuminance on the target's visible pixels
    from the session metadata, the best IoU of the track with a distractor's visible
    box) and the track (box, confidence, loss status, IoU).

``fit``
    Reads those rows and fits :class:`envs.tracker_model.TrackerErrorModel`
    (:func:`envs.tracker_model.fit_error_model`), writes the parameters as JSON
    (default ``envs/data/tracker_error.json``, the file the privileged env loads),
    prints the residual table and plots the residuals to ``--plot``.

Run::

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/fit_tracker_error.py collect \
        --seeds 1000 1001 --resolution 160x120 --out /tmp/fit/frames.csv
    .venv/bin/python benchmarks/fit_tracker_error.py fit /tmp/fit/frames.csv \
        --plot docs/img/tracker_error_fit.png
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import csv
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from adtrack.arguments import image_size
from adtrack.eval.metrics import iou as box_iou
from envs.loop import LoopConfig, PursuitLoop
from envs.tracker_model import (
    DEFAULT_PARAMETERS,
    ErrorSample,
    error_residuals,
    fit_error_model,
    light_level_lux,
)

#: Columns written by ``collect``.
COLUMNS = ("scenario", "seed", "frame", "vis_x", "vis_y", "vis_w", "vis_h", "proj_x", "proj_y",
           "proj_w", "proj_h", "visibility", "distance_m", "lux_visible", "lux", "track_x",
           "track_y", "track_w", "track_h", "confidence", "status", "iou", "distractor_iou",
           "distractor_visible")


def collect(scenarios: Sequence[str], seeds: Sequence[int], resolution: tuple[int, int],
            out: Path) -> None:
    """Run the loop on each scenario and seed; write one row per frame to ``out``."""
    from scenarios.schema import load_scenario

    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        for name in scenarios:
            scenario = load_scenario(name)
            config = LoopConfig.from_scenario(scenario)
            for seed in seeds:
                started = time.process_time()
                loop = PursuitLoop(config, tracker=scenario.tracker.preset, controller="ibvs",
                                   resolution=resolution)
                frames: list[object] = []
                session_step = loop.session.step

                def step_and_keep(step=session_step, kept=frames):  # the frame's metadata
                    frame = step()
                    kept.append(frame)
                    return frame

                loop.session.step = step_and_keep  # type: ignore[method-assign]
                with loop:
                    step = loop.reset(seed)
                    rows = 0
                    for _ in range(config.frames):
                        step = loop.step()
                        frame = frames[-1]
                        exposure = loop.session.night.sensor.exposure.exposure_s
                        lux = light_level_lux(loop.world, loop.world.targets[0].position,
                                              exposure)
                        writer.writerow(_row(name, seed, step, frame, lux))
                        frames.clear()
                        rows += 1
                        if step.crashed:
                            break
                print(f"{name} seed {seed}: {rows} frames, "
                      f"{time.process_time() - started:.1f} s CPU", flush=True)


def _row(name: str, seed: int, step: object, frame: object, lux: float) -> list[object]:
    truth = step.truth  # type: ignore[attr-defined]
    track = step.track  # type: ignore[attr-defined]
    seen = frame.metadata["targets"][0]["illuminance_lux"]  # type: ignore[attr-defined]
    box = np.asarray(track.box, dtype=np.float64) if track is not None else np.full(4, np.nan)
    others = [o.visible_box for o in frame.others if o.visible]  # type: ignore[attr-defined]
    distractor = float(box_iou(np.repeat(box[None], len(others), 0), np.asarray(others)).max()) \
        if others and track is not None else 0.0
    return [name, seed, step.index, *truth.visible_box, *truth.projected_box,  # type: ignore
            truth.visibility, truth.distance_m, math.nan if seen is None else seen, lux, *box,
            math.nan if track is None else track.confidence,
            int(step.status), step.iou, distractor, int(bool(others))]  # type: ignore


def read_samples(path: Path) -> ErrorSample:
    """The per-frame table written by ``collect`` as an :class:`ErrorSample`."""
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"{path}: no frames")

    def column(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] not in ("", "nan") else math.nan
                         for r in rows])

    episode = np.array([hash((r["scenario"], r["seed"])) for r in rows])
    return ErrorSample(
        episode=np.unique(episode, return_inverse=True)[1],
        visible_box=np.column_stack([column(f"vis_{k}") for k in "xywh"]),
        projected_box=np.column_stack([column(f"proj_{k}") for k in "xywh"]),
        visibility=column("visibility"), lux=column("lux"),
        track_box=np.column_stack([column(f"track_{k}") for k in "xywh"]),
        confidence=column("confidence"), iou=column("iou"),
        distractor_iou=column("distractor_iou"),
        distractor_visible=column("distractor_visible") > 0)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("collect", help="run the loop and write per-frame rows")
    run.add_argument("--scenarios", nargs="+", default=None,
                     help="scenario names (default: every shipped scenario)")
    run.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001])
    run.add_argument("--resolution", type=image_size, default=(160, 120), metavar="WxH")
    run.add_argument("--out", type=Path, required=True)
    fit = sub.add_parser("fit", help="fit the error model to collected rows")
    fit.add_argument("frames", type=Path, nargs="+")
    fit.add_argument("--json", type=Path, default=DEFAULT_PARAMETERS)
    fit.add_argument("--plot", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.command == "collect":
        from scenarios.schema import list_scenarios

        names = args.scenarios or [name for name, _ in list_scenarios()]
        collect(names, args.seeds, args.resolution, args.out)
        return
    samples = [read_samples(path) for path in args.frames]
    sample = ErrorSample.concatenate(samples)
    model = fit_error_model(sample)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(model.to_json())
    print(f"fitted on {len(sample.iou)} frames -> {args.json}")
    print(model.to_json())
    residuals = error_residuals(model, sample)
    for name, value in residuals.items():
        if isinstance(value, float):
            print(f"{name}: {float(value):.4g}")
    if args.plot is not None:
        _plot(residuals, args.plot)


def _plot(residuals: dict[str, object], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    z = np.asarray(residuals["centre_z"])
    axes[0].hist(z[np.isfinite(z)], bins=60, density=True, alpha=0.7, label="measured")
    grid = np.linspace(-4, 4, 200)
    axes[0].plot(grid, np.exp(-grid ** 2 / 2) / math.sqrt(2 * math.pi), "k-", label="N(0, 1)")
    axes[0].set(title="centre error / fitted sigma (held frames)", xlabel="z")
    axes[0].legend()
    bins = residuals["size_bins"]  # type: ignore[index]
    axes[1].plot(bins["side_px"], bins["measured_sigma"], "o", label="measured")
    axes[1].plot(bins["side_px"], bins["model_sigma"], "-", label="model")
    axes[1].set(xscale="log", yscale="log", title="centre error sigma vs target side",
                xlabel="visible box side sqrt(w h), px", ylabel="sigma, box sides")
    axes[1].legend()
    lux = residuals["lux_bins"]  # type: ignore[index]
    axes[2].plot(lux["lux"], lux["measured_loss_rate"], "o", label="measured")
    axes[2].plot(lux["lux"], lux["model_loss_rate"], "-", label="model")
    axes[2].set(xscale="log", title="loss onsets per held frame vs light",
                xlabel="mean illuminance on the target, lux", ylabel="hazard per frame")
    axes[2].legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    print(f"plot -> {path}")


if __name__ == "__main__":
    main()
