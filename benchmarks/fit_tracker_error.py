r"""Measure what the real tracker does in the closed loop and fit :mod:`envs.tracker_model` to it.

Two steps (both deterministic):

``collect``
    Runs the full loop (:class:`envs.loop.PursuitLoop`: rendered night frames, the
    scenario's tracker preset) on every shipped scenario for a few seeds and
    controllers and writes one CSV row per frame: the ground truth (visible and
    projected boxes, visibility, distance, the mean illuminance on the target's visible
    pixels from the session metadata, the best IoU of the track with a distractor's
    visible box, the target's image motion since the previous frame and its offset
    from the image centre, :func:`envs.tracker_model.image_motion` and
    :func:`~envs.tracker_model.centre_offset`) and the track (box, confidence, loss
    status, IoU). The controllers vary how the target moves in the image: ``ibvs``
    (the servo on the track), ``oracle`` (on the truth) and ``ibvs@G`` / ``oracle@G``,
    the servo with its steering gains (:data:`STEERING_GAINS`) times ``G``.

``fit``
    Reads those rows and fits :class:`envs.tracker_model.TrackerErrorModel`
    (:func:`envs.tracker_model.fit_error_model`), writes the parameters as JSON
    (default ``envs/data/tracker_error.json``, the file the privileged env loads),
    prints the residual table and plots the residuals to ``--plot``.

Run::

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/fit_tracker_error.py collect \
        --seeds 1000 1001 --controllers ibvs oracle ibvs@0.4 ibvs@2.5 \
        --resolution 160x120 --out /tmp/fit/frames.csv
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
from dataclasses import replace
from pathlib import Path

import numpy as np

from adtrack.arguments import image_size
from adtrack.eval.metrics import iou as box_iou
from envs.loop import LoopConfig, PursuitLoop, finite_box
from envs.tracker_model import (
    DEFAULT_PARAMETERS,
    ErrorSample,
    centre_offset,
    error_residuals,
    fit_with_errors,
    image_motion,
    light_level_lux,
)

#: Columns written by ``collect``.
COLUMNS = ("scenario", "seed", "frame", "vis_x", "vis_y", "vis_w", "vis_h", "proj_x", "proj_y",
           "proj_w", "proj_h", "visibility", "distance_m", "lux_visible", "lux", "track_x",
           "track_y", "track_w", "track_h", "confidence", "status", "iou", "distractor_iou",
           "distractor_visible", "controller", "motion", "offset")
#: The servo gains that ``ibvs@G`` scales: how hard it turns the drone and the gimbal
#: towards the target (:class:`envs.servo.ServoConfig`).
STEERING_GAINS = ("yaw_gain", "yaw_integral_gain", "los_rate_gain", "pan_gain", "pitch_gain")


def parse_controller(spec: str) -> tuple[str, float]:
    """The servo name and steering-gain factor of a controller ``spec``.

    ``"ibvs"``, ``"oracle"`` (factor 1), or either followed by ``@G``: the servo with
    every gain of :data:`STEERING_GAINS` multiplied by ``G`` (> 0).

    Raises
    ------
    ValueError
        For another name or a factor that is not a positive number.
    """
    name, at, factor = spec.partition("@")
    if name not in ("ibvs", "oracle"):
        raise ValueError(f"controller {spec!r}: the name must be ibvs or oracle")
    try:
        gain = float(factor) if at else 1.0
    except ValueError:
        gain = math.nan
    if not (math.isfinite(gain) and gain > 0):
        raise ValueError(f"controller {spec!r}: the gain factor must be a positive number")
    return name, gain


def controller_config(config: LoopConfig, spec: str) -> tuple[LoopConfig, str]:
    """``config`` with the servo of controller ``spec`` (:func:`parse_controller`), and its name."""
    name, gain = parse_controller(spec)
    servo = replace(config.servo, **{k: gain * getattr(config.servo, k) for k in STEERING_GAINS})
    return replace(config, servo=servo), name


def collect(scenarios: Sequence[str], seeds: Sequence[int], resolution: tuple[int, int],
            out: Path, controllers: Sequence[str] = ("ibvs",)) -> None:
    """Run the loop on each scenario, controller and seed; write one row per frame to ``out``."""
    from scenarios.schema import load_scenario

    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        for name, spec, seed in ((n, c, s) for n in scenarios for c in controllers
                                 for s in seeds):
            scenario = load_scenario(name)
            config, controller = controller_config(LoopConfig.from_scenario(scenario), spec)
            started = time.process_time()
            loop = PursuitLoop(config, tracker=scenario.tracker.preset,
                               controller=controller, resolution=resolution)
            frames: list[object] = []
            session_step = loop.session.step

            def step_and_keep(step=session_step, kept=frames):  # the frame's metadata
                frame = step()
                kept.append(frame)
                return frame

            loop.session.step = step_and_keep  # type: ignore[method-assign]
            with loop:
                step = loop.reset(seed)
                rows, previous = 0, finite_box(step.truth.visible_box)
                for _ in range(config.frames):
                    step = loop.step()
                    frame = frames[-1]
                    exposure = loop.session.night.sensor.exposure.exposure_s
                    lux = light_level_lux(loop.world, loop.world.targets[0].position,
                                          exposure)
                    box = finite_box(step.truth.visible_box)
                    motion = image_motion(previous, box)
                    offset = math.nan if box is None else \
                        centre_offset(box, loop.width, loop.height)
                    writer.writerow([*_row(name, seed, step, frame, lux), spec, motion,
                                     offset])
                    previous = box
                    frames.clear()
                    rows += 1
                    if step.crashed:
                        break
            print(f"{name} {spec} seed {seed}: {rows} frames, "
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
    missing = [name for name in COLUMNS if name not in rows[0]]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)} (collect it again with "
                         f"this script)")

    def column(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] not in ("", "nan") else math.nan
                         for r in rows])

    labels: dict[tuple[str, str, str], int] = {}
    episode = np.array([labels.setdefault((r["scenario"], r["seed"], r["controller"]),
                                          len(labels)) for r in rows])
    return ErrorSample(
        episode=episode,
        visible_box=np.column_stack([column(f"vis_{k}") for k in "xywh"]),
        projected_box=np.column_stack([column(f"proj_{k}") for k in "xywh"]),
        visibility=column("visibility"), lux=column("lux"),
        track_box=np.column_stack([column(f"track_{k}") for k in "xywh"]),
        confidence=column("confidence"), iou=column("iou"),
        distractor_iou=column("distractor_iou"),
        distractor_visible=column("distractor_visible") > 0, motion=column("motion"),
        offset=column("offset"))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("collect", help="run the loop and write per-frame rows")
    run.add_argument("--scenarios", nargs="+", default=None,
                     help="scenario names (default: every shipped scenario)")
    run.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001])
    run.add_argument("--controllers", nargs="+", default=["ibvs"],
                     help="ibvs, oracle, or either with @G: its steering gains times G "
                          "(default: ibvs)")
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
        for spec in args.controllers:  # refuse a bad spec before any frame is rendered
            parse_controller(spec)
        collect(names, args.seeds, args.resolution, args.out, args.controllers)
        return
    samples = [read_samples(path) for path in args.frames]
    sample = ErrorSample.concatenate(samples)
    model, errors = fit_with_errors(sample)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(model.to_json())
    print(f"fitted on {len(sample.iou)} frames -> {args.json}")
    print(model.to_json())
    for name, labels in (("centre_log_sigma", ("c0", "c1 ln s", "c2 ln(L+L0)", "c3 m")),
                         ("loss_logit", ("h0", "h1 ln s", "h2 ln(L+L0)", "h3 (1-V)",
                                         "h4 ln(m+M0)", "h5 ln(r+R0)"))):
        print(f"{name} (coefficient +- standard error):")
        for label, value, se in zip(labels, getattr(model, name), errors[name], strict=True):
            print(f"  {label:12s} {value:+.3f} +- {se:.3f}")
    residuals = error_residuals(model, sample)
    for name, value in residuals.items():
        if isinstance(value, float):
            print(f"{name}: {float(value):.4g}")
    for name, rows in residuals["hazard_bins"].items():
        print(f"loss onsets by {name} bin (median value: frames, measured, model):")
        for value, frames, measured, predicted in zip(*rows.values(), strict=True):
            print(f"  {value:10.4g}: {frames:6.0f} {measured:4.0f} {predicted:6.1f}")
    if args.plot is not None:
        _plot(residuals, args.plot)


def _plot(residuals: dict[str, object], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid_axes = plt.subplots(2, 3, figsize=(13, 7.2))
    axes = grid_axes.ravel()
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
    titles = {"side_px": ("visible box side sqrt(w h), px", "log"),
              "lux": ("illuminance at the target, lux", "log"),
              "motion": ("image motion |dc| / s, target sides per frame", "linear"),
              "offset": ("offset from the image centre, half-diagonals", "linear")}
    hazard_bins = residuals["hazard_bins"]  # type: ignore[index]
    for ax, (name, (label, scale)) in zip(axes[2:], titles.items(), strict=True):
        rows = hazard_bins[name]
        frames = np.asarray(rows["frames"])
        measured = np.asarray(rows["measured_onsets"])
        # 95 % interval of a Poisson count (normal approximation with a floor of 0)
        half = 1.96 * np.sqrt(np.maximum(measured, 1.0)) / frames
        ax.errorbar(rows["value"], measured / frames, yerr=half, fmt="o", label="measured")
        ax.plot(rows["value"], np.asarray(rows["model_onsets"]) / frames, "s-", label="model")
        ax.set(xscale=scale, title=f"loss onsets per frame at risk vs {name}", xlabel=label,
               ylabel="onsets per frame")
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    print(f"plot -> {path}")


if __name__ == "__main__":
    main()
