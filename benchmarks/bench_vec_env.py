"""Env steps per second of ``adtrack/NightPursuit-v0``: one env in this process, and N envs in
worker processes (SB3 ``SubprocVecEnv`` through :func:`envs.vector.night_pursuit_vec_env`).

Each configuration steps random actions (fixed seed; episode ends reset automatically) for
``--steps`` vector steps after ``--warmup`` untimed ones and prints env steps per second by
the wall clock (all sub-envs counted), the CPU milliseconds per env step of the processes
that run the envs (Linux ``/proc``), and the machine's load average before and after: on a
shared machine the wall clock includes waiting for a core, the CPU time does not. Every
process runs one compute thread.

Run: ``.venv/bin/python benchmarks/bench_vec_env.py --resolution 64x48 --envs 2``
(needs the ``rl`` extra for the worker-process case).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy sizes its thread pools

import argparse
import time
from pathlib import Path

import numpy as np

from adtrack.arguments import image_size
from adtrack.workers import limit_threads
from envs.vector import night_pursuit_vec_env


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU seconds used so far by these processes (Linux ``/proc``)."""
    ticks = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks += int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15)
    return ticks / os.sysconf("SC_CLK_TCK")


def measure(num_envs: int, processes: bool, steps: int, warmup: int,
            env_kwargs: dict[str, object]) -> tuple[float, float]:
    """Env steps per wall-clock second and CPU ms per env step over ``steps`` vector steps.

    The CPU time is that of the processes running the envs (the workers, or this one).
    """
    vec = night_pursuit_vec_env(num_envs, seed=0, processes=processes, **env_kwargs)
    pids = [proc.pid for proc in vec.processes] if processes else [os.getpid()]
    rng = np.random.default_rng(0)
    try:
        vec.reset()
        actions = rng.uniform(-0.3, 0.3, (warmup + steps, num_envs, 4)).astype(np.float32)
        for action in actions[:warmup]:
            vec.step(action)
        start, cpu_start = time.perf_counter(), cpu_seconds(pids)
        for action in actions[warmup:]:
            vec.step(action)
        elapsed, cpu = time.perf_counter() - start, cpu_seconds(pids) - cpu_start
    finally:
        vec.close()
    return num_envs * steps / elapsed, 1e3 * cpu / (num_envs * steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban_night_car")
    parser.add_argument("--resolution", type=image_size, default=None, metavar="WxH",
                        help="camera resolution (default: the scenario's)")
    parser.add_argument("--envs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--steps", type=int, default=200, help="timed vector steps")
    parser.add_argument("--warmup", type=int, default=10, help="untimed vector steps")
    args = parser.parse_args()
    limit_threads()
    env_kwargs: dict[str, object] = {"scenario": args.scenario, "resolution": args.resolution}
    label = "scenario's" if args.resolution is None else "x".join(map(str, args.resolution))
    for num_envs, processes in ((1, False), (args.envs, True)):
        load_before = os.getloadavg()[0]
        rate, cpu_ms = measure(num_envs, processes, args.steps, args.warmup, env_kwargs)
        where = f"{num_envs} worker processes" if processes else "1 env, this process"
        print(f"{args.scenario} {label}: {where}: {rate:6.1f} env steps/s wall, "
              f"{cpu_ms:5.1f} CPU ms per env step "
              f"(load average {load_before:.2f} -> {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
