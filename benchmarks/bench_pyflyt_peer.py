"""Per-frame cost of the closed loop as a ratio to PyFlyt's camera step, measured in one run.

PyFlyt (PyPI ``PyFlyt``, a PyBullet UAV gym) is the peer: its quadrotor with a
gimballed camera is what a PyBullet camera step costs with nothing else in it. It
is NOT a dependency of this project: the script installs the pinned version
(:data:`PYFLYT_VERSION`) into a side venv (default ``/tmp/pyflyt-venv``, created
on the first run; ``--venv`` to put it elsewhere) and runs it there, in a worker
subprocess (this same file with ``--worker``).

Run (from the repository root, in the project venv)::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_pyflyt_peer.py

Options: ``--resolutions 320x240,640x480`` (default), ``--frames 100`` (counted
camera frames per side and resolution), ``--rounds 5``, ``--warmup 10``,
``--scenario urban_night_car``, ``--pyflyt-camera-fps 24``, ``--venv PATH``.

What is measured, per resolution, on three sides kept open at once:

* ``pyflyt``: PyFlyt 0.29's ``Aviary`` with one ``quadx`` drone, ``use_camera=True``,
  ``use_gimbal=True``, ``camera_resolution=(H, W)`` (PyFlyt's order), hovering in a
  slow circle 10 m over its ground plane in position mode (7). PyFlyt renders in
  ``QuadX.update_last`` after every ``physics_hz / camera_fps`` physics step
  (``Camera.capture_image``: ``pybullet.getCameraImage`` on the DIRECT client
  with no renderer flag, i.e. TinyRenderer on the CPU: RGBA, depth and
  segmentation). Its default ``camera_fps=None`` renders at the physics rate
  (240 Hz, two frames per ``Aviary.step`` at the 120 Hz control rate); here
  ``camera_fps`` is 24 Hz (the divisor of 240 nearest our 25 Hz camera), so one
  camera frame is 10 physics steps, 5 control steps and one render. Figures per
  camera frame: ``frame`` (the ``Aviary.step`` calls that produce it, physics and
  control included) and ``capture`` (``capture_image`` alone, thread CPU).
* ``ours camera``: :class:`envs.loop.PursuitLoop` with ``tracker=None,
  controller="oracle"``: physics to the next 25 Hz frame, render, night camera
  model, ground truth, and the oracle servo (< 0.3 ms) that keeps the target in view.
* ``ours loop``: ``PursuitLoop(tracker="adtrack", controller="ibvs")``, the whole
  closed-loop step (camera as above, tracker, loss detector, IBVS controller).

Each figure is milliseconds per camera frame of *process CPU time*
(``time.process_time``: all threads of that process, so renderer threads count)
summed over the counted frames; ``thread`` is the calling thread alone
(``time.thread_time``) and ``wall`` is ``time.perf_counter``. The counted frames
are run in ``--rounds`` rounds, each round running a chunk of every side one after
the other (their order rotating), so that load on the shared machine falls on
all sides alike; the other sides wait idle meanwhile. Ratios are ours / PyFlyt
``frame`` CPU; ``spread`` is the min-max of the per-round ratio of the loop.
``--warmup`` frames (>= 1: PyFlyt's first step compiles its numba kernels)
per side are run first and not counted; a crashed drone or an
episode past its duration is reset outside the timed spans.

The scenes are not alike: PyFlyt renders a textured plane and nothing else, the
project a town with cars, lamps and shadows, then a night sensor model on top; the
ratio is what the testbed costs per frame over a bare PyBullet camera, not a
renderer-for-renderer comparison. ``renderer`` is what the project's session
reports it uses at that size (TinyRenderer, or an EGL renderer whose threads are
in the process CPU). The last lines are one JSON object per resolution with all
figures.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import IO, Any  # noqa: E402

#: The PyFlyt release this benchmark was written and run against.
PYFLYT_VERSION = "0.29.0"
#: Where the side venv goes unless ``--venv`` says otherwise.
DEFAULT_VENV = Path(tempfile.gettempdir()) / "pyflyt-venv"
#: The sides, in the order of the first round.
SIDES = ("pyflyt", "camera", "loop")


def _parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)``, both positive (stdlib only: the worker has no project)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive WxH, got {text!r}")
    return w, h


def _parse_sizes(text: str) -> list[tuple[int, int]]:
    """``"320x240,640x480"`` -> ``[(320, 240), (640, 480)]``."""
    return [_parse_size(part) for part in text.split(",") if part.strip()]


# -- the PyFlyt side (runs in the side venv)


def _worker(width: int, height: int, camera_fps: int, warmup: int) -> None:
    """Serve timed PyFlyt camera frames: read ``N`` per line on stdin, answer a JSON line.

    The protocol goes over a copy of the original stdout; fd 1 itself is pointed at
    stderr so that what PyBullet and PyFlyt print does not mix with it.
    """
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    import numpy as np
    import pybullet
    from PyFlyt.core import Aviary

    options: dict[str, Any] = {"use_camera": True, "use_gimbal": True,
                               "camera_resolution": (height, width)}
    if camera_fps > 0:
        options["camera_fps"] = camera_fps
    env = Aviary(start_pos=np.array([[0.0, 0.0, 10.0]]), start_orn=np.zeros((1, 3)),
                 drone_type="quadx", drone_options=options, render=False, seed=1)
    env.set_mode(7)
    drone = env.drones[0]
    capture = drone.camera.capture_image
    state = {"captures": 0, "capture_cpu": 0.0}

    def timed_capture() -> tuple[Any, Any, Any]:
        t0 = time.thread_time()
        out = capture()
        state["capture_cpu"] += time.thread_time() - t0
        state["captures"] += 1
        return out

    drone.camera.capture_image = timed_capture

    def frames(n: int) -> None:
        goal = state["captures"] + n
        while state["captures"] < goal:
            t = env.elapsed_time
            env.set_setpoint(0, np.array([3.0 * math.cos(0.2 * t), 3.0 * math.sin(0.2 * t),
                                          0.2 * t, 10.0]))
            env.step()

    frames(warmup)
    import importlib.metadata as metadata

    rgba = drone.rgbaImg
    proto.write(json.dumps({
        "ready": True, "pyflyt": metadata.version("PyFlyt"),
        "pybullet": metadata.version("pybullet"), "physics_hz": env.physics_hz,
        "control_hz": round(1.0 / drone.control_period),
        "physics_steps_per_frame": drone.physics_camera_ratio,
        "image_shape": list(np.asarray(rgba).shape),
        "numpy_images": bool(pybullet.isNumpyEnabled()),
    }) + "\n")
    for line in sys.stdin:
        command = line.strip()
        if command in ("", "quit"):
            break
        n = int(command)
        captures, capture_cpu = state["captures"], state["capture_cpu"]
        steps = env.aviary_steps
        c0, t0, w0 = time.process_time(), time.thread_time(), time.perf_counter()
        frames(n)
        c1, t1, w1 = time.process_time(), time.thread_time(), time.perf_counter()
        done = state["captures"] - captures
        proto.write(json.dumps({
            "frames": done, "cpu_s": c1 - c0, "thread_s": t1 - t0, "wall_s": w1 - w0,
            "capture_s": state["capture_cpu"] - capture_cpu,
            "aviary_steps": env.aviary_steps - steps,
        }) + "\n")
    env.disconnect()


def ensure_venv(venv: Path) -> Path:
    """The side venv's python, with PyFlyt :data:`PYFLYT_VERSION` installed (created if missing)."""
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"creating the side venv {venv} ...", file=sys.stderr, flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    probe = subprocess.run(
        [str(python), "-c", "import importlib.metadata as m; print(m.version('PyFlyt'))"],
        capture_output=True, text=True)
    if probe.returncode != 0 or probe.stdout.strip() != PYFLYT_VERSION:
        print(f"installing PyFlyt=={PYFLYT_VERSION} into {venv} ...", file=sys.stderr,
              flush=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q",
                        f"PyFlyt=={PYFLYT_VERSION}"], check=True)
    return python


class PyFlytWorker:
    """A worker subprocess in the side venv holding one PyFlyt ``Aviary`` at one size."""

    def __init__(self, python: Path, size: tuple[int, int], camera_fps: int,
                 warmup: int) -> None:
        # The worker's stderr, read back only if it dies; open while the worker lives.
        self._log: IO[str] = tempfile.TemporaryFile("w+")  # noqa: SIM115
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}
        env.pop("PYTHONPATH", None)
        self._proc = subprocess.Popen(
            [str(python), str(Path(__file__).resolve()), "--worker",
             "--resolutions", f"{size[0]}x{size[1]}", "--pyflyt-camera-fps", str(camera_fps),
             "--warmup", str(warmup)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True,
            bufsize=1, env=env, cwd=tempfile.gettempdir())
        self.info = self._read()

    def _read(self) -> dict[str, Any]:
        assert self._proc.stdout is not None
        line = self._proc.stdout.readline()
        if not line:
            self._proc.wait()
            self._log.seek(0)
            raise RuntimeError(f"PyFlyt worker exited ({self._proc.returncode}):\n"
                               + self._log.read()[-4000:])
        return json.loads(line)

    def run(self, frames: int) -> dict[str, float]:
        """Time ``frames`` camera frames in the worker; seconds per chunk."""
        assert self._proc.stdin is not None
        self._proc.stdin.write(f"{frames}\n")
        self._proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        """Stop the worker."""
        if self._proc.poll() is None:
            assert self._proc.stdin is not None
            self._proc.stdin.write("quit\n")
            self._proc.stdin.close()
            try:
                self._proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._log.close()


# -- the project's side


class OurSide:
    """One open :class:`envs.loop.PursuitLoop`, stepped in timed chunks."""

    def __init__(self, scenario_name: str, size: tuple[int, int], tracker: str | None,
                 controller: str, seed: int) -> None:
        from envs.loop import PursuitLoop
        from scenarios.schema import load_scenario

        self.seed = seed
        self.loop = PursuitLoop(load_scenario(scenario_name), tracker=tracker,
                                controller=controller, resolution=size)
        self.loop.reset(seed)
        self.resets = 0
        self.camera_hz = float(self.loop.config.session.camera_hz)
        try:
            self.renderer = str(self.loop.session.describe()["camera"]["renderer"])
        except (AttributeError, KeyError, TypeError):
            self.renderer = "?"

    def run(self, frames: int) -> dict[str, float]:
        """Step ``frames`` camera frames; seconds per chunk (resets are not timed)."""
        loop = self.loop
        done = 0
        cpu = thread = wall = 0.0
        while done < frames:
            c0, t0, w0 = time.process_time(), time.thread_time(), time.perf_counter()
            step = loop.step()
            c1, t1, w1 = time.process_time(), time.thread_time(), time.perf_counter()
            cpu, thread, wall = cpu + c1 - c0, thread + t1 - t0, wall + w1 - w0
            done += 1
            if step.crashed or step.index >= loop.config.frames:
                loop.reset(self.seed + self.resets + 1)
                self.resets += 1
        return {"frames": done, "cpu_s": cpu, "thread_s": thread, "wall_s": wall}

    def close(self) -> None:
        """Close the loop's simulator."""
        self.loop.close()


def _chunks(total: int, rounds: int) -> list[int]:
    base, extra = divmod(total, rounds)
    return [base + (1 if i < extra else 0) for i in range(rounds) if base or i < extra]


def measure(python: Path, size: tuple[int, int], args: argparse.Namespace) -> dict[str, Any]:
    """All sides at one size, interleaved in rounds; per-frame figures in ms."""
    sides: dict[str, Any] = {}
    try:
        sides["pyflyt"] = PyFlytWorker(python, size, args.pyflyt_camera_fps, args.warmup)
        sides["camera"] = OurSide(args.scenario, size, None, "oracle", args.seed)
        sides["loop"] = OurSide(args.scenario, size, "adtrack", "ibvs", args.seed)
        for name in ("camera", "loop"):
            sides[name].run(args.warmup)
        totals = {name: {"frames": 0, "cpu_s": 0.0, "thread_s": 0.0, "wall_s": 0.0,
                         "capture_s": 0.0} for name in SIDES}
        per_round: dict[str, list[float]] = {name: [] for name in SIDES}
        for index, chunk in enumerate(_chunks(args.frames, args.rounds)):
            order = SIDES[index % 3:] + SIDES[:index % 3]
            for name in order:
                got = sides[name].run(chunk)
                for key in totals[name]:
                    totals[name][key] += got.get(key, 0.0)
                per_round[name].append(1e3 * got["cpu_s"] / got["frames"])
        out: dict[str, Any] = {"resolution": f"{size[0]}x{size[1]}",
                               "renderer": sides["camera"].renderer,
                               "camera_hz": sides["camera"].camera_hz,
                               "pyflyt_info": sides["pyflyt"].info,
                               "resets": {n: sides[n].resets for n in ("camera", "loop")}}
        for name, total in totals.items():
            n = total["frames"]
            out[name] = {"frames": n, "cpu_ms": 1e3 * total["cpu_s"] / n,
                         "thread_ms": 1e3 * total["thread_s"] / n,
                         "wall_ms": 1e3 * total["wall_s"] / n}
        out["pyflyt"]["capture_ms"] = 1e3 * totals["pyflyt"]["capture_s"] / totals["pyflyt"][
            "frames"]
        base = out["pyflyt"]["cpu_ms"]
        out["ratio_camera"] = out["camera"]["cpu_ms"] / base
        out["ratio_loop"] = out["loop"]["cpu_ms"] / base
        round_ratios = [ours / peer for ours, peer in zip(per_round["loop"],
                                                          per_round["pyflyt"], strict=True)]
        out["ratio_loop_spread"] = [min(round_ratios), max(round_ratios)]
        out["ratio_loop_round_median"] = statistics.median(round_ratios)
        return out
    finally:
        for side in sides.values():
            side.close()


def _table(rows: list[dict[str, Any]], write: Callable[[str], None]) -> None:
    head = (f"{'size':>8s} {'renderer':>8s} | {'pyflyt':>7s} {'capture':>7s} {'wall':>6s} | "
            f"{'camera':>7s} {'wall':>6s} | {'loop':>7s} {'wall':>6s} | "
            f"{'camera/pf':>9s} {'loop/pf':>7s} {'spread':>11s}")
    write(head)
    write("-" * len(head))
    for r in rows:
        pf, cam, loop = r["pyflyt"], r["camera"], r["loop"]
        lo, hi = r["ratio_loop_spread"]
        write(f"{r['resolution']:>8s} {r['renderer']:>8s} | {pf['cpu_ms']:7.2f} "
              f"{pf['capture_ms']:7.2f} {pf['wall_ms']:6.1f} | {cam['cpu_ms']:7.2f} "
              f"{cam['wall_ms']:6.1f} | {loop['cpu_ms']:7.2f} {loop['wall_ms']:6.1f} | "
              f"{r['ratio_camera']:9.2f} {r['ratio_loop']:7.2f} {lo:5.2f}-{hi:5.2f}")


def main() -> None:
    """Parse the options; run the worker, or the whole comparison."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--resolutions", type=_parse_sizes, default=[(320, 240), (640, 480)],
                        metavar="WxH[,WxH...]")
    parser.add_argument("--frames", type=int, default=100,
                        help="counted camera frames per side and resolution")
    parser.add_argument("--rounds", type=int, default=5,
                        help="interleaved rounds the counted frames are split into")
    parser.add_argument("--warmup", type=int, default=10, help="uncounted frames per side")
    parser.add_argument("--scenario", default="urban_night_car")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pyflyt-camera-fps", type=int, default=24,
                        help="PyFlyt camera_fps (must divide its 240 Hz physics; 0: PyFlyt's "
                             "default, a render every physics step)")
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV,
                        help="side venv for PyFlyt (created and filled if missing)")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.frames < 1 or args.rounds < 1 or args.warmup < 1:
        # PyFlyt's first step compiles its numba kernels (seconds): never count it.
        parser.error("--frames, --rounds and --warmup must be >= 1")
    if args.worker:
        (width, height), = args.resolutions
        _worker(width, height, args.pyflyt_camera_fps, args.warmup)
        return

    # While measuring, fd 1 goes to stderr so that what PyBullet and the renderers
    # print from C does not mix with the table; it is restored for the results.
    sys.stdout.flush()
    saved_stdout = os.dup(1)
    os.dup2(2, 1)
    try:
        import cv2

        cv2.setNumThreads(1)
        python = ensure_venv(args.venv.resolve())
        rows = []
        for size in args.resolutions:
            rows.append(measure(python, size, args))
            print(f"measured {rows[-1]['resolution']}", file=sys.stderr, flush=True)
    finally:
        sys.stdout.flush()
        os.dup2(saved_stdout, 1)
        os.close(saved_stdout)
    info = rows[0]["pyflyt_info"]
    fps = args.pyflyt_camera_fps
    print(f"PyFlyt {info['pyflyt']} (pybullet {info['pybullet']}, TinyRenderer), camera every "
          f"{info['physics_steps_per_frame']} physics steps at {info['physics_hz']} Hz "
          f"(camera_fps {fps if fps > 0 else 'None'}); ours: {args.scenario}, "
          f"{rows[0]['camera_hz']:g} Hz camera")
    print(f"{args.frames} counted frames per side in {args.rounds} interleaved rounds; "
          "ms per camera frame, process CPU (all threads) unless 'wall'")
    _table(rows, print)
    print("pyflyt: Aviary.step()s per frame (physics + control + render); capture: its "
          "getCameraImage alone; camera: our session step (physics, render, night model, "
          "truth, oracle servo); loop: our full closed-loop step; ratios: ours / pyflyt CPU; "
          "spread: min-max of the per-round loop ratio")
    for row in rows:
        print(json.dumps(row, sort_keys=True))


if __name__ == "__main__":
    main()
