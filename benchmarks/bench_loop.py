"""Closed-loop figures: camera frames per second and the per-stage breakdown of a pursuit.

Runs :class:`envs.loop.PursuitLoop` on a scenario (default ``urban_night_car`` at
320x240 with ADTrack and the IBVS controller) for a number of camera frames and
prints, per camera frame:

* the renderer that served the frames (``--renderer``: ``auto``, ``gl``, ``tiny``,
  ``egl``; see :mod:`sim.render`);
* the stages as timed by the loop (thread CPU time, :attr:`envs.loop.LoopStep.stage_ms`):
  physics, render, night model, ground truth (inside :class:`sim.session.Session`),
  tracker and controller;
* the process CPU time per step (``time.process_time`` read before and after the
  counted frames: every thread of the process, so renderer threads count too) and
  what the stages do not account for (``other``: frame metadata, drone state, crash
  check, Python overhead, work of other threads);
* the wall time per step (``time.perf_counter`` around ``PursuitLoop.step``; on a
  shared machine it includes waiting for a core, the CPU time does not);
* the camera frame rate from the CPU time (what one free core sustains) and from
  the wall time, the real-time factor for the scenario's camera rate, and the
  tracker + controller share of the step CPU time (goal: >= 25 fps at 320x240 on
  one core, share <= 15 %).

The first ``--warmup`` frames are run but not counted (caches, FFT plans).

Run: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_loop.py``
(``--help`` for the scenario, resolution, tracker, controller and frame count).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from adtrack.arguments import image_size  # noqa: E402
from envs.loop import STAGES, LoopConfig, PursuitLoop  # noqa: E402
from scenarios.schema import load_scenario  # noqa: E402


def run(scenario_name: str, resolution: tuple[int, int], tracker: str | None,
        controller: str, frames: int, warmup: int, seed: int,
        renderer: str = "auto") -> dict[str, float | str]:
    """Mean per-frame figures of ``frames`` counted frames (see the module docstring)."""
    config = LoopConfig.from_scenario(load_scenario(scenario_name))
    config = config.with_resolution(*resolution).with_renderer(renderer)
    with PursuitLoop(config, tracker=tracker, controller=controller) as loop:
        loop.reset(seed)
        for _ in range(warmup):
            loop.step()
        stages = {name: [] for name in STAGES}
        walls = []
        crashed = False
        cpu_start = time.process_time()
        for _ in range(frames):
            start = time.perf_counter()
            step = loop.step()
            walls.append(time.perf_counter() - start)
            for name in STAGES:
                stages[name].append(step.stage_ms[name])
            if step.crashed:
                crashed = True
                break
        counted = len(walls)
        cpu_ms = 1e3 * (time.process_time() - cpu_start) / counted
        wall_ms = 1e3 * float(np.mean(walls))
        out = {name: float(np.mean(values)) for name, values in stages.items()}
        out["other"] = cpu_ms - sum(out.values())
        out["step_cpu"] = cpu_ms
        out["step_wall"] = wall_ms
        out["camera_fps_cpu"] = 1e3 / cpu_ms
        out["camera_fps_wall"] = 1e3 / wall_ms
        out["realtime_factor"] = out["camera_fps_cpu"] / loop.config.session.camera_hz
        out["tracker_controller_share"] = (out["tracker"] + out["controller"]) / cpu_ms
        out["frames"] = counted
        out["crashed"] = float(crashed)
        out["renderer"] = loop.session.camera.renderer_for(loop.world)
        return out


def main() -> None:
    cv2.setNumThreads(1)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="urban_night_car")
    parser.add_argument("--resolution", type=image_size, default=(320, 240), metavar="WxH")
    parser.add_argument("--tracker", default="adtrack",
                        help="tracker preset, or 'none' (then the oracle controller)")
    parser.add_argument("--controller", default="ibvs", choices=("ibvs", "oracle"))
    parser.add_argument("--frames", type=int, default=250)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--renderer", default="auto", choices=("auto", "gl", "tiny", "egl"),
                        help="camera renderer policy (sim.render; default: auto)")
    args = parser.parse_args()
    tracker = None if args.tracker == "none" else args.tracker
    controller = "oracle" if tracker is None else args.controller
    fig = run(args.scenario, args.resolution, tracker, controller, args.frames, args.warmup,
              args.seed, args.renderer)
    w, h = args.resolution
    print(f"{args.scenario}  {w}x{h}  renderer {fig['renderer']}  tracker {tracker}  "
          f"controller {controller}  "
          f"{int(fig['frames'])} frames{'  (stopped: crash)' if fig['crashed'] else ''}")
    print("per camera frame, CPU ms:")
    for name in (*STAGES, "other"):
        print(f"  {name:<12s} {fig[name]:7.2f}")
    print(f"  {'step':<12s} {fig['step_cpu']:7.2f}   (wall {fig['step_wall']:.2f})")
    print(f"camera fps {fig['camera_fps_cpu']:.1f} on one free core (real-time factor "
          f"{fig['realtime_factor']:.2f}), {fig['camera_fps_wall']:.1f} by the wall clock")
    print(f"tracker + controller: {100 * fig['tracker_controller_share']:.1f} % of the step")

if __name__ == "__main__":
    main()
