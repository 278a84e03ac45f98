"""Cost of building validated configs and per-frame values (CPU microseconds each).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_configs.py [--reps 3000]

Configs check every field through :func:`adtrack.fields.check_fields` when they are
built; most are built once per run, a few per frame. This reports the median of five
rounds of ``--reps`` constructions each, in process CPU time (``time.process_time``):

* once per run: ``SensorConfig``, ``IspConfig``, ``LightingConfig``, ``CameraConfig``,
  ``SessionConfig``, and the world side: ``LayoutConfig`` (with its ``LampConfig`` and
  ``EmissiveConfig``), ``QuadrotorParams``, ``ControllerGains``, a ``TargetSpec`` with its
  ``RoadMotion``, ``WorldConfig`` (its parts built already);
* per captured frame: ``Environment`` (``Session.environment`` replaces the ambient
  and the sun), and the lights a world re-creates each frame (``PointLight`` /
  ``SpotLight``: target lights, flickering lamps, the drone spotlight; 12 per frame
  in ``urban_night_car``; checked by ``check_fields`` like the configs); the
  servo's ``VelocitySetpoint`` (fields checked by ``check_argument``, no specs) and the
  export pilot's ``PursuitGains``;
* the tracker and loop side: ``TrackerConfig`` and ``PlusConfig`` (once per tracker
  start), ``ServoConfig``, ``LossConfig``, ``BridgeConfig`` (no url) and ``LoopConfig``
  (its parts built already) once per run, and the servo's per-frame ``ServoInput``.

Figures, not assertions: the machine is shared; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from adtrack.config import PlusConfig, TrackerConfig
from envs.loop import LoopConfig
from envs.loss import LossConfig, TrackStatus
from envs.mavlink_config import BridgeConfig
from envs.servo import ServoConfig, ServoInput
from sim.camera import CameraConfig
from sim.control import ControllerGains, PursuitGains, VelocitySetpoint
from sim.emissive import EmissiveConfig
from sim.illumination import ENVIRONMENT_PRESETS, LightingConfig
from sim.isp import IspConfig
from sim.lamps import LampConfig
from sim.layout import LayoutConfig
from sim.lights import AmbientLight, DirectionalLight, PointLight, SpotLight
from sim.quadrotor import QuadrotorParams
from sim.sensor_config import SensorConfig
from sim.session import SessionConfig
from sim.target_specs import RoadMotion, TargetSpec
from sim.world import WorldConfig


def per_call_us(build: Callable[[], object], reps: int) -> float:
    """Median over five rounds of the CPU time of one ``build()``, microseconds."""
    rounds = []
    for _ in range(5):
        start = time.process_time()
        for _ in range(reps):
            build()
        rounds.append((time.process_time() - start) / reps * 1e6)
    return statistics.median(rounds)


def main() -> None:
    """Print one line per config: name and CPU microseconds per construction."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3000, help="constructions per round")
    args = parser.parse_args()
    sky = ENVIRONMENT_PRESETS["urban_night"]
    target, layout = TargetSpec("car", RoadMotion()), LayoutConfig()
    quad, gains = QuadrotorParams(), ControllerGains()
    ambient = AmbientLight(0.05, (0.3, 0.3, 0.4))
    sun = DirectionalLight((0.0, 0.0, -1.0), 1.0)
    world = WorldConfig(target, layout=layout, quadrotor=quad, controller=gains)
    session, servo, loss = SessionConfig(), ServoConfig(), LossConfig()
    box = np.array([10.0, 20.0, 30.0, 40.0])
    cases: dict[str, Callable[[], object]] = {
        "SensorConfig": SensorConfig,
        "IspConfig": IspConfig,
        "LightingConfig": LightingConfig,
        "CameraConfig": CameraConfig,
        "SessionConfig": SessionConfig,
        "LayoutConfig": lambda: LayoutConfig(lamps=LampConfig(), emissive=EmissiveConfig()),
        "QuadrotorParams": QuadrotorParams,
        "ControllerGains": ControllerGains,
        "TargetSpec + RoadMotion": lambda: TargetSpec("car", RoadMotion(cruise_speed_mps=9.0)),
        "WorldConfig": lambda: WorldConfig(target, layout=layout, quadrotor=quad,
                                           controller=gains),
        "Environment (per frame)": lambda: replace(sky, ambient=ambient, celestial=(sun,)),
        "PointLight (per frame)": lambda: PointLight((1.0, 2.0, 3.0), 10.0, (1.0, 0.1, 0.1)),
        "SpotLight (per frame)": lambda: SpotLight((1.0, 2.0, 3.0), (1.0, 0.0, -0.2), 900.0,
                                                   0.15, 0.45),
        "VelocitySetpoint (frame)": lambda: VelocitySetpoint(3.0, 0.5, -0.2, 0.1),
        "PursuitGains (export)": lambda: PursuitGains(standoff_m=15.0, height_m=12.0),
        "TrackerConfig": TrackerConfig,
        "PlusConfig": PlusConfig,
        "ServoConfig": ServoConfig,
        "LossConfig": LossConfig,
        "BridgeConfig": BridgeConfig,
        "LoopConfig": lambda: LoopConfig(world, session=session, servo=servo, loss=loss),
        "ServoInput (per frame)": lambda: ServoInput(box, TrackStatus.TRACKING, -0.5, 0.1,
                                                     12.0, 0.3),
    }
    for name, build in cases.items():
        print(f"{name:<26} {per_call_us(build, args.reps):8.1f} us")


if __name__ == "__main__":
    main()
