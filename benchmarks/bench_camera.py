"""Camera frame cost: physics, render, geometry, lighting, blur, sensor, ground truth (ms/frame).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_camera.py [--frames 30] [--preset NAME]

For each renderer (OpenGL when an EGL context starts; TinyRenderer; PyBullet's EGL
plugin when it loads) and size (320x240,
640x480) it flies the drone after the preset's target for a warm-up, then reports
the median per frame of

* ``session``: a whole :meth:`sim.session.Session.step` (physics to the next frame,
  render, night model, truth), thread CPU time and wall time;
* its stages: ``physics``, ``render`` (``getCameraImage`` + albedo/depth/normals),
  ``night`` (lighting + blur + sensor) and ``truth``;
* the night model split on one captured frame: ``lighting`` (illuminance, electron
  rate, light sources in view), ``blur`` (flow + motion blur at the frame's motion),
  ``sensor`` (auto-exposure, noise, ADC, tone map), ``isp`` (the preset's
  :mod:`sim.isp` steps on the sensor's frame: denoise, tone curve, sharpening,
  JPEG; after a first frame, so a temporal filter blends every time).

Times are thread CPU time (``time.thread_time``) of this process's thread; the EGL
plugin's llvmpipe renders on its own threads, so its wall time is shown too (the
OpenGL renderer rasterises in the calling thread, ``LP_NUM_THREADS=0``). Figures, not
assertions: the machine is shared.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np

from sim import glrender
from sim.control import pursuit_setpoint
from sim.isp import Isp
from sim.nightcam import electron_rate, exposure_flow, illuminance, motion_blur, splat_emitters
from sim.presets import world_config
from sim.render import load_egl
from sim.session import Session, SessionConfig
from sim.world import World


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        times.append(1e3 * (time.thread_time() - t0))
    return statistics.median(times)


def _aim(session: Session, world: World) -> None:
    state = world.drone.state()
    target = world.targets[0]
    world.drone.set_velocity_setpoint(pursuit_setpoint(state.position, state.rotation,
                                                       target.state.position, target.velocity))
    cam = session.camera.pose_in(world)
    d = np.asarray(target.position) - cam.position
    heading = np.arctan2(state.rotation[1, 0], state.rotation[0, 0])
    pan = (heading - np.arctan2(d[1], d[0]) + np.pi) % (2 * np.pi) - np.pi
    session.camera.gimbal.set_angles(float(np.arctan2(d[2], np.hypot(d[0], d[1]))), float(pan))


def bench(preset: str, renderer: str, size: tuple[int, int], frames: int) -> dict[str, float]:
    """Run one configuration; return median ms per stage."""
    world = World(world_config(preset), seed=0, egl=renderer == "egl")
    try:
        if renderer == "egl" and world.egl_plugin is None:
            raise RuntimeError("EGL plugin did not load")
        config = SessionConfig.preset(preset, width=size[0], height=size[1], renderer=renderer)
        session = Session(world, config, seed=0)
        session.reset(0)
        for _ in range(10):
            _aim(session, world)
            session.step()
        stages: dict[str, list[float]] = {}
        for _ in range(frames):
            _aim(session, world)
            t0, w0 = time.thread_time(), time.perf_counter()
            session.step()
            stages.setdefault("session", []).append(1e3 * (time.thread_time() - t0))
            stages.setdefault("session_wall", []).append(1e3 * (time.perf_counter() - w0))
            for key, value in session.last_timing_ms.items():
                stages.setdefault(key, []).append(value)
        out = {key: statistics.median(values) for key, values in stages.items()}
        # Split of the night model on the current view.
        view = session.camera.view(world)
        b, pose, intr = view.buffers, view.pose, session.camera.intrinsics
        night = session.night
        lights = world.lights()
        env = session.environment
        cfg = night.config

        def lighting() -> np.ndarray:
            lux = illuminance(b.geometry, pose, intr, lights, env, cfg.lighting,
                              night.noise_floor_lux())
            rate = electron_rate(b.albedo, lux, b.sky, env, intr, cfg.sensor)
            splat_emitters(rate, b.depth_m, pose, intr, lights, cfg.sensor, cfg.lighting)
            return rate

        rate = lighting()
        out["lighting"] = _median_ms(lighting, 10)
        motion = session._motion(pose, night.sensor.exposure.exposure_s, [])
        rot = pose.rotation.T
        flow = exposure_flow(b.geometry, intr, night.sensor.exposure.exposure_s,
                             rot @ motion.camera_velocity, rot @ motion.camera_angular_velocity)
        cap = cfg.sensor.motion_blur_max_samples
        out["blur"] = _median_ms(lambda: motion_blur(rate, flow, cap), 10)
        out["blur_samples"] = float(motion_blur(rate, flow, cap)[1])

        def sensor() -> None:
            night.sensor.next_exposure(rate)
            night.sensor.read_out(rate)

        out["sensor"] = _median_ms(sensor, 10)
        sensor_image = night.sensor.read_out(rate)[1]
        isp = Isp(cfg.isp)
        isp.process(sensor_image)
        out["isp"] = _median_ms(lambda: isp.process(sensor_image), 20)
        out["lights"] = float(len(lights))
        return out
    finally:
        world.close()


def _egl_loads() -> bool:
    """Whether PyBullet's EGL plugin loads in this process."""
    import pybullet as p

    probe = p.connect(p.DIRECT)
    try:
        return load_egl(probe) is not None
    finally:
        p.disconnect(probe)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--preset", default="urban_night")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    renderers = ["gl", "tiny", "egl"] if glrender.available() else ["tiny", "egl"]
    columns = ("session", "session_wall", "physics", "render", "night", "truth", "lighting",
               "blur", "sensor", "isp")
    print(f"preset {args.preset}, {args.frames} frames; median ms per frame "
          "(thread CPU; session_wall is wall clock)")
    print(f"{'renderer':8s} {'size':>8s} " + " ".join(f"{c:>12s}" for c in columns)
          + "  blur_samples lights")
    for renderer in renderers:
        # The EGL plugin is probed last: once it has started Mesa in this process,
        # LP_NUM_THREADS is fixed, and the OpenGL renderer's rasteriser would run on
        # threads this benchmark does not time.
        if renderer == "egl" and not _egl_loads():
            continue
        for size in ((320, 240), (640, 480)):
            r = bench(args.preset, renderer, size, args.frames)
            print(f"{renderer:8s} {size[0]:>4d}x{size[1]:<3d} "
                  + " ".join(f"{r[c]:12.1f}" for c in columns)
                  + f"  {r['blur_samples']:12.0f} {r['lights']:6.0f}", flush=True)


if __name__ == "__main__":
    main()
