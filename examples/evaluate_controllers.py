r"""Compare controllers on the same episodes: a learned policy, the visual servo, the oracle.

Run (the policy folder is an ``examples/train_ppo.py`` output)::

    python examples/evaluate_controllers.py --policy runs/ppo --seeds 20000-20009 \
        --mode full --out runs/eval_full

For every scenario (default: every shipped one), seed and controller it runs one
episode of :class:`envs.night_pursuit.NightPursuitEnv` through
:func:`envs.controller.run_episode` and appends a JSON line to ``OUT/episodes.jsonl``
(episode reward, lock fraction, first loss, steps, CPU seconds; or the error of an
episode the world cannot start, left out of the table and counted); a second run with
the same ``--out`` skips the episodes already there (resumable). Then it writes
``OUT/table.md``, ``OUT/table.json`` and ``OUT/paired.json``: per scenario and
controller the mean with its 95 % t-interval (:func:`scenarios.sweep_report.estimate`)
of the lock fraction, the episode reward and the first-loss time (over the episodes
with a loss; their count beside it), and each controller minus ``ibvs`` paired over
the episodes both ran (reward and lock-fraction differences with 95 % intervals,
episodes better / worse; ``paired.json``). ``--compare OTHER`` (another run's ``--out``,
e.g. the full loop against this privileged run) adds ``OUT/compare.md``: per scenario
and controller the mean episode reward here and there over the seeds both ran, and
their ratio (how well the error model stands in for the tracker).

Controllers (``--controllers``): ``ppo`` (:class:`envs.controller.PolicyController`
of ``--policy``), ``ibvs`` (the servo on the tracked box) and ``oracle`` (the same law
on the ground-truth box; the env made with ``servo="oracle"``, so its gimbal follows
the truth too). ``--mode full`` renders the night frames and runs the scenario's
tracker (the honest test); ``--mode privileged`` uses the tracker-error model.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adtrack.arguments import image_size
from adtrack.workers import limit_threads
from envs.controller import PolicyController, ServoController, run_episode
from envs.loop import LoopConfig
from envs.night_pursuit import NightPursuitEnv
from scenarios.runner import RunOptions, configured_scenario
from scenarios.sweep import parse_seeds
from scenarios.sweep_report import estimate

#: Controllers this script knows.
CONTROLLERS = ("ppo", "ibvs", "oracle")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=None,
                        help="train_ppo.py output folder (needed for the ppo controller)")
    parser.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    parser.add_argument("--scenarios", nargs="+", default=None,
                        help="scenario names or paths (default: every shipped scenario)")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("20000-20009"),
                        help="episode seeds, e.g. 20000-20009 (default; never trained on)")
    parser.add_argument("--mode", choices=("full", "privileged"), default="full")
    parser.add_argument("--resolution", type=image_size, default=(160, 120), metavar="WxH")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="episode length of every scenario (default: each scenario's)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--compare", type=Path, default=None, metavar="OTHER",
                        help="another run's --out folder: write OUT/compare.md, the mean "
                             "rewards of both on their common episodes")
    args = parser.parse_args(argv)
    if args.compare is not None and not (args.compare / "episodes.jsonl").is_file():
        parser.error(f"--compare: no {args.compare / 'episodes.jsonl'}")
    if "ppo" in args.controllers and args.policy is None:
        parser.error("the ppo controller needs --policy")
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be > 0 seconds, got {args.duration}")
    if args.scenarios is None:
        from scenarios.schema import list_scenarios

        args.scenarios = [name for name, _ in list_scenarios()]
    return args


def _env(name: str, servo: str, args: argparse.Namespace) -> NightPursuitEnv:
    scenario = configured_scenario(RunOptions(scenario=name, resolution=args.resolution,
                                              duration_s=args.duration))
    return NightPursuitEnv(LoopConfig.from_scenario(scenario), tracker=scenario.tracker.preset,
                           servo=servo,
                           observation_source="tracker" if args.mode == "full" else "model")


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Run the missing episodes; return every record of ``OUT/episodes.jsonl``."""
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "episodes.jsonl"
    records = [json.loads(line) for line in path.read_text().splitlines()] \
        if path.exists() else []
    done = {(r["scenario"], r["controller"], r["seed"]) for r in records}
    policy = PolicyController.load(args.policy) if "ppo" in args.controllers else None
    with path.open("a") as handle:
        for name in args.scenarios:
            for label in args.controllers:
                todo = [s for s in args.seeds if (name, label, s) not in done]
                if not todo:
                    continue
                env = _env(name, "oracle" if label == "oracle" else "ibvs", args)
                controller = policy if label == "ppo" else ServoController(
                    "oracle" if label == "oracle" else "ibvs")
                try:
                    for seed in todo:
                        start = time.process_time()
                        try:
                            result = run_episode(env, controller, seed)
                        except ValueError as error:  # an episode the world cannot start
                            record = {"scenario": name, "controller": label, "seed": seed,
                                      "mode": args.mode, "error": str(error)}
                            handle.write(json.dumps(record) + "\n")
                            records.append(record)
                            print(f"{name} {label} seed {seed}: failed: {error}", flush=True)
                            continue
                        record = {"scenario": name, "controller": label, "seed": seed,
                                  "mode": args.mode, "duration_s": args.duration,
                                  "reward": result.reward,
                                  "lock_fraction": result.lock_fraction,
                                  "first_loss_s": result.first_loss_s, "steps": result.steps,
                                  "terminated": result.terminated,
                                  "cpu_s": round(time.process_time() - start, 2)}
                        handle.write(json.dumps(record) + "\n")
                        handle.flush()
                        records.append(record)
                        print(f"{name} {label} seed {seed}: reward {result.reward:.1f} lock "
                              f"{result.lock_fraction:.2f} ({record['cpu_s']} s CPU)",
                              flush=True)
                finally:
                    env.close()
    return records


def table(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (scenario, controller): n, lock fraction, reward, first loss with 95 % intervals."""
    rows = []
    keys = sorted({(r["scenario"], r["controller"]) for r in records},
                  key=lambda k: (k[0], CONTROLLERS.index(k[1])))
    for scenario, controller in keys:
        both = [r for r in records if r["scenario"] == scenario and
                r["controller"] == controller]
        chosen = [r for r in both if "error" not in r]
        losses = [r["first_loss_s"] for r in chosen if r["first_loss_s"] is not None]
        rows.append({"scenario": scenario, "controller": controller,
                     "episodes": len(chosen),
                     "lock_fraction": estimate([r["lock_fraction"] for r in chosen]).__dict__,
                     "reward": estimate([r["reward"] for r in chosen], bounds=None).__dict__,
                     "first_loss_s": estimate(losses, bounds=None).__dict__,
                     "lost_episodes": len(losses), "failed": len(both) - len(chosen)})
    return rows


def paired(records: list[dict[str, Any]], baseline: str = "ibvs") -> list[dict[str, Any]]:
    """Each controller minus ``baseline`` over the episodes both ran (same scenario and seed).

    Per controller: the number of pairs, the mean difference of episode reward and of
    lock fraction with 95 % t-intervals (:func:`scenarios.sweep_report.estimate`), and
    how many episodes it scored more / less reward than the baseline.
    """
    done = {(r["scenario"], r["controller"], r["seed"]): r for r in records if "error" not in r}
    rows = []
    for controller in CONTROLLERS:
        if controller == baseline:
            continue
        pairs = [(r, done[(s, baseline, seed)]) for (s, c, seed), r in sorted(done.items())
                 if c == controller and (s, baseline, seed) in done]
        if not pairs:
            continue
        reward = [a["reward"] - b["reward"] for a, b in pairs]
        lock = [a["lock_fraction"] - b["lock_fraction"] for a, b in pairs]
        rows.append({"controller": controller, "baseline": baseline, "pairs": len(pairs),
                     "mean_reward": float(np.mean([a["reward"] for a, _ in pairs])),
                     "baseline_mean_reward": float(np.mean([b["reward"] for _, b in pairs])),
                     "reward_difference": estimate(reward, bounds=None).__dict__,
                     "lock_fraction_difference": estimate(lock, bounds=(-1.0, 1.0)).__dict__,
                     "better": sum(d > 0 for d in reward), "worse": sum(d < 0 for d in reward)})
    return rows


def _cell(est: dict[str, Any], digits: int) -> str:
    if est["mean"] is None:
        return "-"
    if est["low"] is None:
        return f"{est['mean']:.{digits}f}"
    return f"{est['mean']:.{digits}f} [{est['low']:.{digits}f}, {est['high']:.{digits}f}]"


def markdown(rows: list[dict[str, Any]], pairs: Sequence[dict[str, Any]] = ()) -> str:
    """The table of :func:`table` (and the paired differences of :func:`paired`) as Markdown."""
    lines = ["| scenario | controller | n (failed) | lock fraction | episode reward | "
             "first loss s (lost runs) |", "|---|---|---:|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['scenario']} | {row['controller']} | {row['episodes']} "
                     f"({row['failed']}) | "
                     f"{_cell(row['lock_fraction'], 2)} | {_cell(row['reward'], 1)} | "
                     f"{_cell(row['first_loss_s'], 1)} ({row['lost_episodes']}) |")
    if pairs:
        lines += ["", "| controller - baseline | pairs | mean reward (baseline) | "
                      "reward difference | lock fraction difference | better / worse |",
                  "|---|---:|---|---|---|---|"]
    for row in pairs:
        lines.append(f"| {row['controller']} - {row['baseline']} | {row['pairs']} | "
                     f"{row['mean_reward']:.1f} ({row['baseline_mean_reward']:.1f}) | "
                     f"{_cell(row['reward_difference'], 1)} | "
                     f"{_cell(row['lock_fraction_difference'], 3)} | "
                     f"{row['better']} / {row['worse']} |")
    return "\n".join(lines) + "\n"


def compare(records: list[dict[str, Any]], other: list[dict[str, Any]],
            labels: tuple[str, str]) -> str:
    """Mean episode reward of two runs per scenario and controller, on their common episodes.

    A Markdown table: scenario, controller, episodes, the two means (columns named by
    ``labels``) and their ratio (first over second), with an "all" row per controller.
    """
    mine = {(r["scenario"], r["controller"], r["seed"]): r["reward"] for r in records
            if "error" not in r}
    theirs = {(r["scenario"], r["controller"], r["seed"]): r["reward"] for r in other
              if "error" not in r}
    common = sorted(set(mine) & set(theirs))
    lines = [f"| scenario | controller | episodes | {labels[0]} | {labels[1]} | ratio |",
             "|---|---|---:|---:|---:|---:|"]
    groups = sorted({(s, c) for s, c, _ in common}, key=lambda k: (k[0], CONTROLLERS.index(k[1])))
    groups += [("all", c) for c in CONTROLLERS if any(k[1] == c for k in common)]
    for scenario, controller in groups:
        keys = [k for k in common if k[1] == controller and scenario in ("all", k[0])]
        a, b = (float(np.mean([d[k] for k in keys])) for d in (mine, theirs))
        ratio = f"{a / b:.2f}" if b > 0 else "-"
        lines.append(f"| {scenario} | {controller} | {len(keys)} | {a:.1f} | {b:.1f} | "
                     f"{ratio} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    args = parse_args(argv)
    limit_threads()
    records = run(args)
    rows, pairs = table(records), paired(records)
    (args.out / "table.json").write_text(json.dumps(rows, indent=2) + "\n")
    (args.out / "paired.json").write_text(json.dumps(pairs, indent=2) + "\n")
    (args.out / "table.md").write_text(markdown(rows, pairs))
    print(markdown(rows, pairs))
    if args.compare is not None:
        other = [json.loads(line) for line in
                 (args.compare / "episodes.jsonl").read_text().splitlines()]
        text = compare(records, other, (str(args.out), str(args.compare)))
        (args.out / "compare.md").write_text(text)
        print(text)
    return rows


if __name__ == "__main__":
    main()
