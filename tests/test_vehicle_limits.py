"""The autopilot's limits in the loop: the servo asks no more, the simulated drone flies no more."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import pytest

from envs.loop import LoopConfig
from scenarios.runner import RunOptions, configured_scenario, register, run


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="adtrack")
    register(root.add_subparsers(dest="command"))
    return root


def test_controller_option_reaches_the_servo_and_the_simulated_drone() -> None:
    args = parser().parse_args(["run", "--controller-option", "vehicle_max_speed_mps=6",
                                "--controller-option", "vehicle_max_lean_rad=0.4"])
    assert dict(args.controller_option) == {"vehicle_max_speed_mps": 6, "vehicle_max_lean_rad": 0.4}
    scenario = configured_scenario(RunOptions(controller_options=dict(args.controller_option)))
    config = LoopConfig.from_scenario(scenario)
    assert config.servo.vehicle_max_speed_mps == 6.0
    gains = config.vehicle_world().controller
    assert (gains.max_speed_xy_mps, gains.max_tilt_rad) == (6.0, 0.4)
    # the simulated drone's own tilt limit (0.6 rad) stays when the vehicle's is looser
    loose = LoopConfig.from_scenario(configured_scenario(RunOptions(
        controller_options={"vehicle_max_lean_rad": 0.9})))
    assert loose.vehicle_world().controller.max_tilt_rad == pytest.approx(0.6)


def test_controller_option_is_key_value() -> None:
    with pytest.raises(SystemExit):
        parser().parse_args(["run", "--controller-option", "vehicle_max_speed_mps"])


def test_unknown_controller_option_names_the_key() -> None:
    with pytest.raises(ValueError, match="vehicle_top_speed"):
        configured_scenario(RunOptions(controller_options={"vehicle_top_speed": 3.0}))


def test_run_never_flies_faster_than_the_vehicle_limit(tmp_path: Path) -> None:
    limit = 3.0
    result = run(RunOptions(controller_options={"vehicle_max_speed_mps": limit}, video=False,
                            resolution=(96, 72), duration_s=4.0, progress=False,
                            out=tmp_path / "run"))
    with open(result.directory / "frames.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    commanded = [math.hypot(float(r["sp_forward_mps"]), float(r["sp_right_mps"])) for r in rows]
    flown = [math.hypot(float(r["drone_vx_mps"]), float(r["drone_vy_mps"])) for r in rows]
    assert max(commanded) <= limit + 1e-6
    assert max(flown) <= limit * 1.15   # the velocity loop's overshoot only
    assert max(flown) > 0.8 * limit     # the car is faster: the drone flies at the limit
