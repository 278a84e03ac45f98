"""``adtrack/NightPursuit-v0``: keep a moving target in view at night, the tracker in the loop."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_argument, check_fields, from_mapping, spec
from envs.hud import compose, overlay_of
from envs.loop import LoopConfig, LoopStep, PursuitLoop, loop_config_of
from envs.loss import TrackStatus
from envs.privileged import PrivilegedLoop
from envs.records import record_of
from envs.scenario_loaders import load_loop_config
from envs.tracker_model import TrackerErrorModel
from sim.control import VelocitySetpoint

#: Bound of the velocity observation, m/s (values are clipped to it).
MAX_OBS_SPEED_MPS = 50.0
#: Bound of the confidence observation (values are clipped to it).
MAX_OBS_CONFIDENCE = 10.0


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the reward (see :class:`NightPursuitEnv`, Rewards)."""

    centre_weight: float = spec(0.5, "Weight of the centring term (centre_weight + "
                                     "range_weight is the best step reward).", low=0.0)
    range_weight: float = spec(0.5, "Weight of the range term.", low=0.0)
    centre_sigma: float = spec(0.1, "Scale of the centring error, as a fraction of the image "
                                    "width.", low=0.0, low_open=True)
    range_sigma: float = spec(0.25, "Scale of the range error, in ln(d / d*).", low=0.0,
                              low_open=True)
    desired_range_m: float | None = spec(None, "Wanted camera-to-target distance d*; null: "
                                               "the distance at reset.", unit="m", low=0.0,
                                         low_open=True)
    smooth_weight: float = spec(0.05, "Weight of the action-change penalty.", low=0.0)
    loss_penalty: float = spec(1.0, "Reward of a step on which the target is lost (replaces "
                                    "the two terms).", low=0.0)
    crash_penalty: float = spec(10.0, "Added on the step the drone crashes.", low=0.0)

    def __post_init__(self) -> None:
        check_fields(self)


class NightPursuitEnv(gym.Env[dict[str, Any], np.ndarray]):
    """Chase a target at night with a gimbal camera, the tracker in the loop.

    ## Description

    A quadrotor with a stabilised pan/tilt camera follows a target (a car, a
    pedestrian or a drone) through a PyBullet night world: street lamps, headlights,
    a physically modelled low-light camera (:mod:`sim`). Each step is one camera
    frame: the drone flies the agent's velocity setpoint while the physics advances
    one frame period, the camera renders and exposes the frame, the ADTrack tracker
    updates on it (:mod:`adtrack`) and a loss detector classifies the track
    (:mod:`envs.loss`). The agent sees the track and the vehicle state (optionally
    the image) and must keep the target centred at the desired range. The tracker
    is initialised on the target's ground-truth box in the first frame; after that
    only the reward, the termination and ``info`` use ground truth.

    With ``tracker=None`` (the raw-image variant, for end-to-end learning) there is
    no track in the observation: the agent sees the image and the vehicle state.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, or ``(6,)`` with ``agent_gimbal=True``; values are
    clipped to [-1, 1] and scaled:

    | index | meaning                                 | scale            | unit  |
    |-------|-----------------------------------------|------------------|-------|
    | 0     | forward speed (along the heading)       | max_speed_mps    | m/s   |
    | 1     | speed to the right of the heading       | max_lateral_mps  | m/s   |
    | 2     | vertical speed, positive down           | max_climb_mps    | m/s   |
    | 3     | yaw rate, positive clockwise from above | max_yaw_rate     | rad/s |
    | 4     | gimbal pitch rate, positive up          | max_gimbal_rate  | rad/s |
    | 5     | gimbal pan rate, positive right         | max_gimbal_rate  | rad/s |

    Indices 0-3 form a :class:`sim.control.VelocitySetpoint` (the body-yaw frame of
    MAVLink ``SET_POSITION_TARGET_LOCAL_NED`` with ``MAV_FRAME_BODY_NED``), tracked by
    the drone's cascaded controller. Without ``agent_gimbal`` the gimbal is driven by
    the visual servo's gimbal law on the tracked box (pitch follows the target,
    pan returns to the heading, a pitch sweep while the track is lost; see
    :mod:`envs.servo`); without a tracker it then holds its initial angles.

    ## Observation Space

    ``Dict`` with these keys (``box``, ``confidence`` and ``status`` only with a
    tracker; ``image`` with ``include_image=True`` or ``tracker=None``):

    | key        | index | name                         | min   | max   | unit              |
    |------------|-------|------------------------------|-------|-------|-------------------|
    | box        | 0     | track box left ``x / W``     | 0     | 1     | image widths      |
    | box        | 1     | track box top ``y / H``      | 0     | 1     | image heights     |
    | box        | 2     | track box width ``w / W``    | 0     | 1     | image widths      |
    | box        | 3     | track box height ``h / H``   | 0     | 1     | image heights     |
    | confidence | 0     | tracker confidence           | 0     | 10    | (~1 tracking)     |
    | status     | -     | 0 tracking, 1 uncertain, 2 lost (``Discrete(3)``) | | |           |
    | velocity   | 0     | forward speed                | -50   | 50    | m/s               |
    | velocity   | 1     | speed to the right           | -50   | 50    | m/s               |
    | velocity   | 2     | vertical speed, down         | -50   | 50    | m/s               |
    | attitude   | 0     | roll (NED, FRD)              | -pi   | pi    | rad               |
    | attitude   | 1     | pitch                        | -pi   | pi    | rad               |
    | attitude   | 2     | yaw (heading from north)     | -pi   | pi    | rad               |
    | gimbal     | 0     | gimbal pitch (elevation)     | limit | limit | rad               |
    | gimbal     | 1     | gimbal pan, right of heading | limit | limit | rad               |
    | image      | -     | camera frame (H, W, 3) RGB   | 0     | 255   | uint8             |

    The box is the tracked ``(x, y, w, h)`` (0-based pixels) clipped to the image and
    divided by the image size (zeros, with confidence 0, on a frame without a track:
    one the tracker failed on, or after ``loop.stop_tracking()``); every Box entry is
    float32 and clipped to its bounds; the gimbal bounds are the gimbal's angle limits.

    ## Rewards

    With ``e_c`` the distance of the target's projected centre from the image centre
    in image widths, ``d`` the camera-to-target distance and ``d*`` the desired range
    (``RewardConfig.desired_range_m``, default: the distance at reset)::

        r = w_c exp(-(e_c / s_c)^2 / 2) + w_r exp(-(ln(d / d*) / s_r)^2 / 2)   if held
        r = -loss_penalty                                                     if lost
        r -= smooth_weight * mean((a_t - a_{t-1})^2)           (normalised actions)
        r -= crash_penalty                                     on a crash

    The target is *lost* on a step when the track's IoU with the ground-truth visible
    box is below 0.1 (with a tracker) or when the target has no visible pixel
    (without one). Defaults: ``w_c = w_r = 0.5`` (best step reward 1), ``s_c = 0.1``,
    ``s_r = 0.25``, ``smooth_weight = 0.05``, ``loss_penalty = 1``, ``crash_penalty = 10``.

    ## Starting State

    The scenario's: the drone hovers behind the target at the scenario's distance
    and height, facing it, with the gimbal aimed at it; the target's route, the wind
    and the sensor noise are drawn from the episode seed.

    ## Episode End

    The episode terminates when

    1. the drone crashes (touches the ground, a building, a tree, a pole or a
       target), or
    2. the target has been lost (see Rewards) for more than ``lost_timeout_s``.

    It is truncated when the scenario's duration is reached
    (``round(duration_s * fps)`` steps).

    After a step that returned ``terminated`` or ``truncated``, ``step`` raises
    ``gymnasium.error.ResetNeeded`` until ``reset`` (Gymnasium's contract: the
    episode is over). After ``close``, ``step`` and ``reset`` raise
    ``gymnasium.error.ClosedEnvironmentError``.

    ``info`` holds the ground truth of the frame: ``time_s``; ``truth_box`` (the
    target's visible pixels, ``(x, y, w, h)`` pixels, zeros when ``truth_visible`` is
    False); ``projected_box`` (its projected 3-D box, zeros when behind the camera);
    ``visibility`` (unoccluded fraction of its silhouette in the frame, [0, 1]);
    ``iou`` (track vs ``truth_box``, 0 when undefined); ``distance_m``; ``status``
    (label); ``lost_s`` (how long the target has been lost); ``crashed``. Stage
    timings are in ``env.unwrapped.last_step.stage_ms``.

    ## Arguments

    | parameter       | type                  | default           | meaning                       |
    |-----------------|-----------------------|-------------------|-------------------------------|
    | scenario        | name, path, Scenario, | "urban_night_car" | built-in scenario name, YAML  |
    |                 | LoopConfig            |                   | path, or a configuration      |
    | tracker         | str or None           | "adtrack"         | spec; None: raw images        |
    | resolution      | (int, int) or None    | None              | camera (W, H), px; None: the  |
    |                 |                       |                   | scenario's                    |
    | render_mode     | "rgb_array" or None   | None              | HUD frame from ``render()``   |
    | include_image   | bool                  | False             | camera frame in the obs       |
    | agent_gimbal    | bool                  | False             | actions 4-5 drive the gimbal  |
    | lost_timeout_s  | float                 | 2.0               | lost this long: terminate, s  |
    | max_speed_mps   | float                 | 15.0              | forward speed scale, m/s      |
    | max_lateral_mps | float                 | 5.0               | lateral speed scale, m/s      |
    | max_climb_mps   | float                 | 3.0               | vertical speed scale, m/s     |
    | max_yaw_rate    | float                 | 1.5               | yaw-rate scale, rad/s         |
    | max_gimbal_rate | float                 | 1.5               | gimbal-rate scale, rad/s      |
    | reward          | RewardConfig, mapping | None              | reward weights (None: the     |
    |                 | or None               |                   | defaults)                     |
    | observation_    | "tracker" or "model"  | "tracker"         | "model": privileged fast mode |
    | source          |                       |                   | (:mod:`envs.privileged`)      |
    | error_model     | TrackerErrorModel,    | None              | "model" mode's parameters     |
    |                 | JSON path or None     |                   | (None: the fitted ones)       |
    | servo           | "ibvs" or "oracle"    | "ibvs"            | law of ``servo_action()`` and |
    |                 |                       |                   | of the gimbal                 |

    ``reset(seed=s)`` starts the episode of seed ``s`` (the same episode as
    ``adtrack run --seed s``); the first ``reset()`` of an env never seeded runs the
    scenario's seed, and later ``reset()`` calls without a seed draw the episode seed
    from the env's generator (``np_random``).

    ## Vectorized environment

    No vectorised implementation: use
    ``gymnasium.make_vec("adtrack/NightPursuit-v0", num_envs, vectorization_mode="async",
    ...)``, which runs each env in its own process with its own PyBullet client (the
    simulation is CPU bound; ``"sync"`` works too, in one process), or
    :mod:`envs.vector` (picklable factories, one thread per worker, Stable-Baselines3's
    ``SubprocVecEnv``).

    ## Privileged mode

    ``observation_source="model"`` (the id ``adtrack/NightPursuitPrivileged-v0``)
    keeps the world, dynamics, targets, reward and episode ends, but renders no
    frame and runs no tracker: the track is the ground truth passed through the
    fitted tracker-error model (:mod:`envs.tracker_model`, :mod:`envs.privileged`),
    about 14 times faster. For training; evaluate in the full loop.

    ## Version History

    * v0: initial version; ``observation_source``, ``error_model`` and ``servo``
      added later (defaults unchanged).
    """

    # gymnasium declares ``metadata`` an instance attribute with a class-level default (read
    # before construction); __init__ replaces it with a copy, so the class dict is never changed.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012
    observation_space: spaces.Dict
    action_space: spaces.Box

    def __init__(self, scenario: Any = "urban_night_car", tracker: str | None = "adtrack",
                 resolution: tuple[int, int] | None = None, render_mode: str | None = None,
                 include_image: bool = False, agent_gimbal: bool = False,
                 lost_timeout_s: float = 2.0, max_speed_mps: float = 15.0,
                 max_lateral_mps: float = 5.0, max_climb_mps: float = 3.0,
                 max_yaw_rate: float = 1.5, max_gimbal_rate: float = 1.5,
                 reward: RewardConfig | dict[str, Any] | None = None,
                 observation_source: str = "tracker", error_model: Any = None,
                 servo: str = "ibvs") -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidValue(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.lost_timeout_s = check_argument(lost_timeout_s, "NightPursuitEnv.lost_timeout_s",
                                             low=0.0)
        scales = [check_argument(value, f"NightPursuitEnv.{name}", low=0.0, low_open=True)
                  for name, value in (
            ("max_speed_mps", max_speed_mps), ("max_lateral_mps", max_lateral_mps),
            ("max_climb_mps", max_climb_mps), ("max_yaw_rate", max_yaw_rate))]
        if agent_gimbal:
            gimbal_scale = check_argument(max_gimbal_rate, "NightPursuitEnv.max_gimbal_rate",
                                          low=0.0, low_open=True)
            scales += [gimbal_scale, gimbal_scale]
        self._scale = np.array(scales)
        if reward is None:
            reward = RewardConfig()
        elif not isinstance(reward, RewardConfig):
            reward = from_mapping(RewardConfig, reward)
        self.reward_config = reward
        self.render_mode = render_mode
        self.agent_gimbal = bool(agent_gimbal)
        self.include_image = bool(include_image) or tracker is None
        self.loop = _make_loop(_loop_config(scenario), tracker, resolution, observation_source,
                               error_model, servo, self.include_image or render_mode is not None)
        self.metadata = {**self.metadata, "render_fps": self.loop.config.session.camera_hz}
        if isinstance(self.loop, PrivilegedLoop):
            self.metadata["render_modes"] = []  # no camera frame to show
        w, h = self.loop.width, self.loop.height
        gimbal = self.loop.config.session.camera.gimbal
        low_pitch, high_pitch = gimbal.pitch_limits_rad
        low_pan, high_pan = gimbal.yaw_limits_rad
        obs: dict[str, spaces.Space[Any]] = {}
        if tracker is not None:
            obs["box"] = spaces.Box(0.0, 1.0, (4,), np.float32)
            obs["confidence"] = spaces.Box(0.0, MAX_OBS_CONFIDENCE, (1,), np.float32)
            obs["status"] = spaces.Discrete(len(TrackStatus))
        obs["velocity"] = spaces.Box(-MAX_OBS_SPEED_MPS, MAX_OBS_SPEED_MPS, (3,), np.float32)
        obs["attitude"] = spaces.Box(-math.pi, math.pi, (3,), np.float32)
        obs["gimbal"] = spaces.Box(np.array([low_pitch, low_pan], np.float32),
                                   np.array([high_pitch, high_pan], np.float32), (2,),
                                   np.float32)
        if self.include_image:
            obs["image"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (len(scales),), np.float32)
        self.last_step: LoopStep | None = None
        self._last_action = np.zeros(len(scales))
        self._desired_range = math.nan
        self._lost_s = 0.0
        self._episode_steps = 0
        self._ended: str | None = None  # "terminated" / "truncated" once the episode is over
        self._closed = False

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode (see the class docstring for the seeding rule)."""
        if self._closed:
            raise gym.error.ClosedEnvironmentError(
                "NightPursuitEnv.reset() called after close(): make a new env")
        if seed is None and self._np_random is None:
            seed = self.loop.config.seed
        super().reset(seed=seed)
        episode = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        step = self.loop.reset(episode)
        self.last_step = step
        self._last_action = np.zeros(self.action_space.shape)
        desired = self.reward_config.desired_range_m
        self._desired_range = step.truth.distance_m if desired is None else desired
        self._lost_s = 0.0
        self._episode_steps = 0
        self._ended = None
        return self._observation(step), self._info(step)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Fly ``action`` for one camera frame.

        Returns ``(observation, reward, terminated, truncated, info)``.

        Raises
        ------
        gymnasium.error.ResetNeeded
            After a step that ended the episode (``terminated`` or ``truncated``).
        gymnasium.error.ClosedEnvironmentError
            After :meth:`close`.
        RuntimeError
            Before the first :meth:`reset`.
        """
        if self._closed:
            raise gym.error.ClosedEnvironmentError(
                "NightPursuitEnv.step() called after close(): make a new env")
        if self.last_step is None:
            raise RuntimeError("NightPursuitEnv.step() called before reset()")
        if self._ended is not None:
            raise gym.error.ResetNeeded(
                f"NightPursuitEnv.step() called after the episode ended ({self._ended}=True "
                f"at step {self._episode_steps}): call reset() first")
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.action_space.shape),
                    -1.0, 1.0)
        setpoint, gimbal = self._scaled_command(a)
        step = self.loop.step(setpoint, gimbal)
        self.last_step = step
        self._episode_steps += 1
        lost = self._target_lost(step)
        self._lost_s = self._lost_s + self.loop.config.frame_period_s if lost else 0.0
        reward = self._reward(step, lost, a)
        self._last_action = a
        terminated = step.crashed or self._lost_s > self.lost_timeout_s + 1e-9
        truncated = not terminated and self._episode_steps >= self.loop.config.frames
        if terminated or truncated:
            self._ended = "terminated" if terminated else "truncated"
        return self._observation(step), reward, bool(terminated), bool(truncated), \
            self._info(step)

    def servo_action(self) -> np.ndarray:
        """The built-in visual servo's latest command as a normalised action (a baseline).

        The velocity setpoint (and, with ``agent_gimbal``, the gimbal rates) that
        :mod:`envs.servo` computed from the tracked box on the last frame, divided by
        the action scales and clipped to [-1, 1]: stepping with it flies what
        ``adtrack run --controller ibvs`` flies (up to that clipping). Shape of the
        action space, float32.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`, or without a tracker (no servo then).
        """
        if self.loop.servo is None:
            raise RuntimeError("servo_action() needs the visual servo, which needs a tracker "
                               "(this env was made with tracker=None)")
        if self.last_step is None:
            raise RuntimeError("NightPursuitEnv.servo_action() called before reset()")
        sp = self.last_step.setpoint
        command = [sp.vx_forward, sp.vy_right, sp.vz_down, sp.yaw_rate]
        if self.agent_gimbal:
            command += list(self.last_step.gimbal_rates)
        return np.clip(np.array(command) / self._scale, -1.0, 1.0).astype(np.float32)

    def command_of(self, action: Any) -> tuple[VelocitySetpoint, tuple[float, float] | None]:
        """What a normalised action commands (clipped to [-1, 1], times the action scales).

        Returns the velocity setpoint (m/s forward, right, down; yaw rate rad/s) and,
        with ``agent_gimbal``, the gimbal (pitch, yaw) rates in rad/s (None without).
        """
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.action_space.shape),
                    -1.0, 1.0)
        return self._scaled_command(a)

    def _scaled_command(self, action: np.ndarray) -> tuple[VelocitySetpoint,
                                                           tuple[float, float] | None]:
        """:meth:`command_of` of an action already clipped to [-1, 1] (float64)."""
        command = (action * self._scale).tolist()
        setpoint = VelocitySetpoint(command[0], command[1], command[2], command[3])
        gimbal = (command[4], command[5]) if self.agent_gimbal else None
        return setpoint, gimbal

    def render(self) -> np.ndarray | None:
        """The HUD frame (``render_mode="rgb_array"``): (H', W', 3) uint8 RGB, else None.

        The camera frame scaled up to at least 640 pixels wide with the ground-truth
        box, the tracked box coloured by status, the response-map inset and the HUD
        of :func:`envs.hud.compose` (the run videos' HUD, from the same builder).
        """
        if self.render_mode is None or self.last_step is None:
            return None
        step = self.last_step
        overlay = overlay_of(record_of(step), float(self.metadata["render_fps"]))
        title = f"NightPursuit-v0  {self.loop.tracker_name or 'raw image'}"
        response = None if step.track is None else getattr(step.track, "response", None)
        bgr = compose(step.image, overlay, response, title)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        """Disconnect the simulator (idempotent); ``step`` and ``reset`` raise after it."""
        self._closed = True
        self.loop.close()

    # ------------------------------------------------------------------ helpers

    def _target_lost(self, step: LoopStep) -> bool:
        if step.track is not None:
            return not step.iou >= 0.1  # NaN (no ground truth) counts as lost
        return not step.truth.visible

    def _reward(self, step: LoopStep, lost: bool, action: np.ndarray) -> float:
        cfg = self.reward_config
        if lost:
            reward = -cfg.loss_penalty
        else:
            u, v = step.truth.centre_px
            e_c = math.hypot(u - 0.5 * self.loop.width, v - 0.5 * self.loop.height) / \
                self.loop.width if math.isfinite(u) else math.inf
            e_r = math.log(step.truth.distance_m / self._desired_range)
            reward = cfg.centre_weight * math.exp(-0.5 * (e_c / cfg.centre_sigma) ** 2) + \
                cfg.range_weight * math.exp(-0.5 * (e_r / cfg.range_sigma) ** 2)
        reward -= cfg.smooth_weight * _mean_square_change(action, self._last_action)
        if step.crashed:
            reward -= cfg.crash_penalty
        return float(reward)

    def _observation(self, step: LoopStep) -> dict[str, Any]:
        w, h = self.loop.width, self.loop.height
        obs: dict[str, Any] = {}
        if step.track is None and "box" in self.observation_space.spaces:
            # a frame without a track (the tracker failed on it, or was stopped)
            obs["box"] = np.zeros(4, np.float32)
            obs["confidence"] = np.zeros(1, np.float32)
            obs["status"] = np.int64(step.status)
        elif step.track is not None:
            x, y, bw, bh = np.asarray(step.track.box, dtype=np.float64).tolist()
            x0, y0 = min(max(x, 0.0), w), min(max(y, 0.0), h)
            x1, y1 = min(max(x + bw, 0.0), w), min(max(y + bh, 0.0), h)
            obs["box"] = np.array([x0 / w, y0 / h, (x1 - x0) / w, (y1 - y0) / h], np.float32)
            obs["confidence"] = np.array(
                [min(max(step.track.confidence, 0.0), MAX_OBS_CONFIDENCE)], np.float32)
            obs["status"] = np.int64(step.status)
        drone = step.drone
        rot = drone.rotation
        body = VelocitySetpoint.from_world(drone.velocity, math.atan2(rot[1, 0], rot[0, 0]))
        obs["velocity"] = np.array([min(max(v, -MAX_OBS_SPEED_MPS), MAX_OBS_SPEED_MPS)
                                    for v in (body.vx_forward, body.vy_right, body.vz_down)],
                                   np.float32)
        obs["attitude"] = np.clip(drone.euler, -math.pi, math.pi).astype(np.float32)
        space = cast(spaces.Box, self.observation_space["gimbal"])
        obs["gimbal"] = np.clip(np.array([step.gimbal_pitch_rad, step.gimbal_yaw_rad],
                                         np.float32), space.low, space.high)
        if self.include_image:
            obs["image"] = step.image.copy()
        return obs

    def _info(self, step: LoopStep) -> dict[str, Any]:
        truth = step.truth

        def box(values: tuple[float, ...]) -> np.ndarray:
            return np.array(values, dtype=np.float64) if all(map(math.isfinite, values)) \
                else np.zeros(4)

        return {
            "time_s": float(step.time_s),
            "truth_box": box(truth.visible_box),
            "truth_visible": bool(truth.visible),
            "projected_box": box(truth.projected_box),
            "visibility": float(truth.visibility),
            "iou": float(step.iou) if math.isfinite(step.iou) else 0.0,
            "distance_m": float(truth.distance_m),
            "status": step.status.label,
            "lost_s": float(self._lost_s),
            "crashed": bool(step.crashed),
        }


def _mean_square_change(action: np.ndarray, previous: np.ndarray) -> float:
    """``mean((action - previous)^2)`` of two (n,) float64 arrays, in scalar arithmetic.

    NumPy's mean of fewer than 8 values: the squares summed in order from 0, over ``n``
    (the same value to the last bit).
    """
    total = 0.0
    for a, b in zip(action.tolist(), previous.tolist(), strict=True):
        total += (a - b) * (a - b)
    return total / len(action)


#: Where the observation's track comes from (``observation_source``).
OBSERVATION_SOURCES = ("tracker", "model")


def _make_loop(config: LoopConfig, tracker: str | None, resolution: tuple[int, int] | None,
               source: str, error_model: Any, servo: str,
               needs_image: bool) -> PursuitLoop | PrivilegedLoop:
    """The full loop (rendered frames, real tracker) or the privileged one (error model)."""
    if source not in OBSERVATION_SOURCES:
        raise InvalidValue(f"observation_source must be one of {OBSERVATION_SOURCES}, "
                         f"got {source!r}")
    if servo not in ("ibvs", "oracle"):
        raise InvalidValue(f"servo must be 'ibvs' or 'oracle', got {servo!r}")
    if source == "tracker":
        return PursuitLoop(config, tracker=tracker,
                           controller=servo if tracker is not None else None,
                           resolution=resolution)
    if tracker is None or needs_image:
        raise InvalidValue("observation_source='model' makes no camera frame: it needs a tracker "
                         "to imitate and no include_image / render_mode")
    if error_model is not None and not isinstance(error_model, TrackerErrorModel):
        error_model = TrackerErrorModel.load(error_model)
    return PrivilegedLoop(config, error_model, controller=servo, resolution=resolution,
                          imitated=tracker)


def _loop_config(scenario: Any) -> LoopConfig:
    """A :class:`LoopConfig` from what the env was given.

    A scenario name or path (:mod:`envs.scenario_loaders`), a :class:`LoopConfig`, or an object with
    ``loop_config()`` (a Scenario).
    """
    if isinstance(scenario, (str, Path)):
        return load_loop_config(scenario)
    try:
        return loop_config_of(scenario)
    except TypeError:
        raise InvalidType(f"scenario must be a name, a path, a Scenario or a LoopConfig, "
                        f"got {type(scenario).__name__}") from None
