"""CPU time per env step of the privileged mode against the full loop, and where it goes.

Steps ``adtrack/NightPursuit-v0`` with the built-in servo's actions, in the privileged
mode (``observation_source="model"``) and, with ``--full``, in the full loop (rendered
frames, the real tracker), resets included (after a few warm-up steps), and prints steps
per CPU second and the mean per-stage milliseconds of :attr:`envs.loop.LoopStep.stage_ms`
(physics, truth, tracker or its model) plus the rest (servo, reward, observation, resets).

``--profile N`` also prints the N costliest functions of the privileged run (cProfile on
CPU time, by own time). ``--scenarios all`` runs every shipped scenario.

``--baseline CHECKOUT`` times another checkout (a worktree of an older commit) against
this one: ``--rounds`` rounds, each running this script's privileged timing once with
the checkout's packages and once with these, one child process after the other (on a
shared machine the load changes from minute to minute: alternating keeps both versions
under the same load), then per scenario the median and the best (the least disturbed)
steps per CPU second of each and their ratios (new over baseline).

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_privileged.py --full``, or
``... --scenarios urban_night_car --baseline /tmp/old --rounds 3``
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from adtrack.arguments import image_size
from envs.loop import LoopConfig
from envs.night_pursuit import NightPursuitEnv
from scenarios.runner import RunOptions, configured_scenario
from scenarios.schema import scenario_names

#: Steps run before the timing (and a reset): numba loads its cached kernels on first use.
WARM_UP_STEPS = 5


def bench(scenario: str, source: str, steps: int, resolution: tuple[int, int],
          profile: int = 0) -> None:
    config = configured_scenario(RunOptions(scenario=scenario, resolution=resolution))
    env = NightPursuitEnv(LoopConfig.from_scenario(config), tracker=config.tracker.preset,
                          observation_source=source)
    stages: dict[str, list[float]] = {}
    profiler = cProfile.Profile(time.process_time) if profile else None
    try:
        env.reset(seed=0)
        for _ in range(WARM_UP_STEPS):  # load the compiled kernels (once per process)
            env.step(env.servo_action())
        env.reset(seed=0)
        if profiler is not None:
            profiler.enable()
        start = time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.servo_action())
            for name, ms in env.last_step.stage_ms.items():
                stages.setdefault(name, []).append(ms)
            if terminated or truncated:
                env.reset()
        cpu = time.process_time() - start
        if profiler is not None:
            profiler.disable()
    finally:
        env.close()
    means = {name: float(np.mean(v)) for name, v in stages.items() if np.mean(v) > 0.005}
    rest = 1e3 * cpu / steps - sum(means.values())
    parts = ", ".join(f"{name} {ms:.2f}" for name, ms in means.items())
    print(f"{scenario:>24} {source:>8}: {steps / cpu:7.1f} steps per CPU s "
          f"({1e3 * cpu / steps:.2f} ms: {parts}, rest {rest:.2f})")
    if profiler is not None:
        print("  (times under cProfile, which slows the Python parts most)")
        pstats.Stats(profiler).sort_stats("tottime").print_stats(profile)


#: This checkout (the packages a child process of ``--baseline`` imports for "new").
ROOT = Path(__file__).resolve().parents[1]
#: A timing line of :func:`bench`: scenario, source, steps per CPU second.
RESULT = re.compile(r"^\s*(\S+)\s+model:\s+([0-9.]+) steps per CPU s")


def compare(baseline: Path, scenarios: list[str], steps: int, resolution: tuple[int, int],
            rounds: int) -> None:
    """Alternate child processes on ``baseline``'s packages and this checkout's (docstring)."""
    if not (baseline / "envs" / "privileged.py").is_file():
        raise SystemExit(f"--baseline {baseline}: no envs/privileged.py there")
    command = [sys.executable, __file__, "--scenarios", *scenarios, "--steps", str(steps),
               "--resolution", f"{resolution[0]}x{resolution[1]}"]
    rates: dict[tuple[str, str], list[float]] = {}
    for round_ in range(1, rounds + 1):
        for label, tree in (("baseline", baseline), ("new", ROOT)):
            env = {**os.environ, "PYTHONPATH": str(tree)}
            run = subprocess.run(command, env=env, cwd=tree, capture_output=True, text=True,
                                 check=True)
            for line in run.stdout.splitlines():
                match = RESULT.match(line)
                if match:
                    print(f"round {round_} {label:>8}: {line.strip()}", flush=True)
                    rates.setdefault((match[1], label), []).append(float(match[2]))
    print(f"{'steps per CPU s':>24} {'median: baseline':>16} {'new':>7} {'ratio':>6}"
          f" {'best: baseline':>15} {'new':>7} {'ratio':>6}")
    for scenario in scenarios:
        old, new = rates[(scenario, "baseline")], rates[(scenario, "new")]
        mid_old, mid_new = statistics.median(old), statistics.median(new)
        print(f"{scenario:>24} {mid_old:16.1f} {mid_new:7.1f} {mid_new / mid_old:6.2f}"
              f" {max(old):15.1f} {max(new):7.1f} {max(new) / max(old):6.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["urban_night_car"],
                        help="scenario names, or 'all' for every shipped one")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--resolution", type=image_size, default=(160, 120), metavar="WxH")
    parser.add_argument("--full", action="store_true", help="also time the full loop")
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="print the N costliest functions of the privileged run")
    parser.add_argument("--baseline", type=Path, default=None, metavar="CHECKOUT",
                        help="time this other checkout's privileged mode against this one, "
                             "alternating child processes")
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds of --baseline (each version once per round)")
    args = parser.parse_args()
    names = scenario_names() if args.scenarios == ["all"] else args.scenarios
    if args.baseline is not None:
        compare(args.baseline.resolve(), names, args.steps, args.resolution, args.rounds)
        return
    for scenario in names:
        bench(scenario, "model", args.steps, args.resolution, args.profile)
        if args.full:
            bench(scenario, "tracker", args.steps // 4, args.resolution)


if __name__ == "__main__":
    main()
