"""The closed pursuit loop: camera frame -> tracker -> loss status -> controller -> setpoint.

One :meth:`PursuitLoop.step` is one camera frame:

1. the drone flies the setpoint in force (the controller's last command, or the one
   passed to :meth:`~PursuitLoop.step`) while the physics advances to the next
   frame time, the gimbal moving at its commanded rates
   (:meth:`sim.session.Session.step`: physics, render, night camera model, truth);
2. the tracker updates on the 8-bit frame (any tracker of :mod:`adtrack.interface`,
   named by a spec: an ADTrack preset, an adapter or a plugin); a tracker with a
   ``camera_motion`` method is first given the homography of the camera's rotation
   since the previous frame (:attr:`LoopStep.camera_homography`);
3. the loss detector turns its confidence into a status (:mod:`envs.loss`);
4. the controller (:mod:`envs.servo`) computes the next vehicle setpoint and gimbal
   rates from the tracked box (``"ibvs"``) or from the ground-truth box
   (``"oracle"``), and they are sent to the drone and the gimbal.

:meth:`PursuitLoop.reset` returns frame 0, on which the tracker is initialised
with the target's ground-truth visible box (the only use of ground truth outside
the oracle and the scoring). Between steps an operator (e.g. a ground station over
MAVLink, :mod:`envs.mavlink`) may restart the tracker on another region of the last
frame (:meth:`PursuitLoop.retarget`) or stop it (:meth:`PursuitLoop.stop_tracking`:
no tracker updates, status ``LOST``, so the servo holds and then searches).

The oracle servoes on the target's projected 3-D box
(:attr:`sim.groundtruth.GroundTruth.projected_box`, stable under partial occlusion),
with status ``TRACKING`` while that box overlaps the image and ``LOST`` otherwise;
the tracker, if any, still runs on every frame so that it can be scored on an
ideally flown trajectory.

A tracker that fails on a frame (its ``camera_motion`` or ``update`` raises, or
``update`` returns a box that is not finite, has no area or lies wholly outside the
image, or a confidence that is not finite) does not stop the loop: the frame has no
track and status ``LOST``, the failure is logged once per run (tracker spec, frame
index, reason) and counted (:attr:`PursuitLoop.tracker_errors`,
:attr:`LoopStep.tracker_error`), and the tracker is asked again on the next frame.

The camera-motion homography is ``K R K^-1``
(:func:`adtrack.camera_motion.rotation_homography`) of the rotation between the camera
orientations of the two frames, from the drone's attitude and the gimbal angles as the
simulator has them: what an IMU and the gimbal encoders measure.
``LoopConfig.gyro_noise_rad`` adds a measurement error: each frame's rotation is
composed with a random rotation whose axis-angle vector has that standard deviation per
axis (seeded by the episode seed, as the world is).

Coordinates and units are those of :mod:`sim`: boxes ``(x, y, w, h)`` in 0-based
pixels, world ENU metres, setpoints in the body-yaw frame (:mod:`sim.control`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TypeVar

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from adtrack.camera_motion import rotation_homography
from adtrack.errors import InvalidType, InvalidValue
from adtrack.eval.metrics import iou as box_iou
from adtrack.fields import InvalidFieldType, check_fields, excerpt, required, spec, spec_factory
from adtrack.interface import Tracker, TrackOutput, check_spec, confidence_level, create_tracker
from envs.loss import LossConfig, LossDetector, TrackStatus
from envs.servo import ServoCommand, ServoConfig, ServoInput, VisualServo
from sim.camera import needs_egl_plugin
from sim.control import VelocitySetpoint
from sim.groundtruth import GroundTruth
from sim.quadrotor import QuadState
from sim.render import RendererPolicy
from sim.session import Session, SessionConfig
from sim.world import World, WorldConfig

#: Built-in controllers (None: no controller, setpoints come from :meth:`PursuitLoop.step`).
CONTROLLERS = ("ibvs", "oracle")
#: Logger of tracker failures (one warning per run, :meth:`PursuitLoop.step`).
LOG = logging.getLogger(__name__)
#: A loop's own type (what ``with`` gives back).
_Loop = TypeVar("_Loop", bound="LoopBase")
#: Stages timed per frame, milliseconds, in :attr:`LoopStep.stage_ms`.
STAGES = ("physics", "render", "night", "truth", "tracker", "controller")
#: Stream of the gyro-noise generator among the episode seed's children (apart from the
#: world's and the sensor's streams).
_GYRO_STREAM = 0x67797230


@dataclass(frozen=True)
class LoopConfig:
    """Everything a :class:`PursuitLoop` is built from, in simulator terms.

    ``tracker_overrides`` may be given as a mapping; it is stored as a sorted tuple of
    pairs (immutable and picklable, so that a configuration can go to a subprocess).
    """

    world: WorldConfig = required("World, target, lights, drone and its start.")
    session: SessionConfig = spec_factory(SessionConfig, "Camera, gimbal, night camera model "
                                                         "and frame rate.")
    servo: ServoConfig = spec_factory(ServoConfig, "Visual-servo gains and limits.")
    loss: LossConfig = spec_factory(LossConfig, "Loss-detector thresholds.")
    tracker_overrides: tuple[tuple[str, Any], ...] = spec(
        (), "Keyword overrides of the tracker's factory: TrackerConfig fields for a preset, "
            "the factory's own arguments for another tracker.")
    seed: int = spec(0, "Seed of the first episode (world and sensor).", low=0)
    duration_s: float = spec(30.0, "Episode length (the env's truncation; the loop itself "
                                   "runs as long as it is stepped).", unit="s", low=0.0,
                             low_open=True)
    gyro_noise_rad: float = spec(0.0, "Error of the camera rotation given to the tracker: "
                                      "standard deviation per axis and frame (IMU and "
                                      "gimbal encoders).", unit="rad", low=0.0)

    def __post_init__(self) -> None:
        try:  # a mapping or pairs, made the stored form before the field checks
            pairs = dict(self.tracker_overrides)
        except (TypeError, ValueError):
            raise InvalidFieldType("LoopConfig.tracker_overrides",
                                   f"got {excerpt(self.tracker_overrides)}",
                                   "a mapping or (name, value) pairs") from None
        object.__setattr__(self, "tracker_overrides", tuple(sorted(pairs.items())))
        check_fields(self)

    @classmethod
    def from_scenario(cls, scenario: Any) -> LoopConfig:
        """The loop configuration of a scenario: ``scenario.loop_config()``.

        Kept for callers of earlier versions; a :class:`scenarios.schema.Scenario`
        makes its own with :meth:`~scenarios.schema.Scenario.loop_config`.
        """
        return loop_config_of(scenario)

    @property
    def frame_period_s(self) -> float:
        """Camera frame period, seconds."""
        return 1.0 / self.session.camera_hz

    @property
    def frames(self) -> int:
        """Camera frames in an episode after frame 0: ``round(duration_s * camera_hz)``, >= 1."""
        return max(1, round(self.duration_s * self.session.camera_hz))

    def with_resolution(self, width: int, height: int) -> LoopConfig:
        """The same configuration with another camera image size (pixels)."""
        camera = replace(self.session.camera, width=width, height=height)
        return replace(self, session=replace(self.session, camera=camera))

    def with_renderer(self, renderer: RendererPolicy) -> LoopConfig:
        """The same configuration with another renderer policy (see :mod:`sim.render`)."""
        camera = replace(self.session.camera, renderer=renderer)
        return replace(self, session=replace(self.session, camera=camera))

    def vehicle_world(self) -> WorldConfig:
        """The world with the simulated drone's autopilot held to the servo's vehicle limits.

        ``servo.vehicle_max_speed_mps``, ``vehicle_max_accel_mps2`` and
        ``vehicle_max_lean_rad`` (when set) tighten the drone's horizontal speed,
        horizontal acceleration and tilt limits
        (:meth:`sim.control.ControllerGains.limited`), so the simulated vehicle flies
        within the limits the servo assumes, as a real autopilot does.
        """
        servo = self.servo
        gains = self.world.controller.limited(speed_mps=servo.vehicle_max_speed_mps,
                                              accel_mps2=servo.vehicle_max_accel_mps2,
                                              lean_rad=servo.vehicle_max_lean_rad)
        return replace(self.world, controller=gains)


def loop_config_of(source: Any) -> LoopConfig:
    """``source`` itself if it is a :class:`LoopConfig`, else ``source.loop_config()``.

    Raises
    ------
    TypeError
        When ``source`` is neither (the message names its type).
    """
    if isinstance(source, LoopConfig):
        return source
    make = getattr(source, "loop_config", None)
    if not callable(make):
        raise InvalidType(f"expected a LoopConfig or an object with loop_config() (such as a "
                        f"scenarios.schema.Scenario), got {type(source).__name__}")
    config = make()
    if not isinstance(config, LoopConfig):
        raise InvalidType(f"{type(source).__name__}.loop_config() returned "
                        f"{type(config).__name__}, not a LoopConfig")
    return config


@dataclass(frozen=True)
class LoopStep:
    """One camera frame of the loop.

    Attributes
    ----------
    index : int
        Frame index since the reset (0 for the frame :meth:`PursuitLoop.reset` returns).
    time_s : float
        Simulated time, seconds since the reset.
    image : (H, W, 3) uint8
        The camera frame (RGB).
    truth : sim.groundtruth.GroundTruth
        Ground truth of the target (visible and projected boxes, visibility).
    track : adtrack.interface.TrackOutput or None
        The tracker's result (its init result on frame 0; ADTrack's is an
        :class:`adtrack.TrackResult`); None without a tracker, while it is stopped
        (:meth:`PursuitLoop.stop_tracking`) and on a frame it failed on.
    status : TrackStatus
        Loss-detector status (the oracle's visibility status without a tracker).
    iou : float
        IoU of the track box with ``truth.visible_box``; NaN when the target has no
        visible pixel or there is no tracker.
    setpoint : sim.control.VelocitySetpoint
        The vehicle setpoint in force after this frame: the controller's new
        command, or without a controller the last one given to :meth:`PursuitLoop.step`.
    gimbal_rates : (float, float)
        Gimbal (pitch, yaw) rate commands in force after this frame, rad/s.
    servo_mode : str or None
        ``"track"``, ``"hold"`` or ``"search"`` (None without a controller).
    gimbal_pitch_rad, gimbal_yaw_rad : float
        Gimbal angles at this frame, radians (:mod:`sim.camera`).
    drone : sim.quadrotor.QuadState
        Drone state at this frame.
    crashed : bool
        The drone touched the ground, a building, a tree, a pole or a target.
    stage_ms : dict of str to float
        Thread CPU milliseconds of the stages of this frame (:data:`STAGES`):
        physics, render, night and truth as timed by the session, tracker and
        controller by the loop (``time.thread_time``, the session's clock: on a
        shared machine CPU time does not include waiting for a core).
    tracker_error : str or None
        Why the tracker failed on this frame (see the module docstring), else None.
    camera_homography : (3, 3) float64 or None
        Image-to-image homography of the camera's rotation from the previous frame to
        this one (pixels, 0-based; with ``LoopConfig.gyro_noise_rad``, as measured), the
        matrix a tracker's ``camera_motion`` got; None on frame 0.
    """

    index: int
    time_s: float
    image: np.ndarray
    truth: GroundTruth
    track: TrackOutput | None
    status: TrackStatus
    iou: float
    setpoint: VelocitySetpoint
    gimbal_rates: tuple[float, float]
    servo_mode: str | None
    gimbal_pitch_rad: float
    gimbal_yaw_rad: float
    drone: QuadState
    crashed: bool
    stage_ms: dict[str, float]
    tracker_error: str | None = None
    camera_homography: np.ndarray | None = None

    @property
    def terminated(self) -> bool:
        """Whether the run cannot go on (the drone crashed)."""
        return self.crashed


def finite_box(box: tuple[float, ...] | np.ndarray) -> np.ndarray | None:
    """``box`` (x, y, w, h) as a (4,) float64 array when finite with w, h > 0, else None."""
    x, y, w, h = box
    if w > 0.0 and h > 0.0 and math.isfinite(x) and math.isfinite(y) and math.isfinite(w) \
            and math.isfinite(h):
        return np.array(box, dtype=np.float64)
    return None


def overlaps_image(box: np.ndarray, width: int, height: int) -> bool:
    """Whether an ``(x, y, w, h)`` box (pixels) overlaps a ``width x height`` image."""
    x, y, w, h = box
    return bool(x < width and y < height and x + w > 0 and y + h > 0)


class LoopBase:
    """What both pursuit loops are built on: the world, a camera session, loss detector, servo.

    :class:`PursuitLoop` (rendered frames, a real tracker) and
    :class:`envs.privileged.PrivilegedLoop` (geometry only, the tracker's error model)
    share this construction, the image size, the setpoint and gimbal overrides of a
    step, the servo's command, the crash test and closing.

    Parameters
    ----------
    config : LoopConfig
    session : callable
        Makes the camera session of the world (``session(world)``); the world is closed
        when it raises.
    with_servo : bool
        Build the visual servo (False: setpoints come from :meth:`step`'s caller).
    egl : bool
        Load PyBullet's EGL plugin into the world (:func:`sim.camera.needs_egl_plugin`).
    """

    def __init__(self, config: LoopConfig, session: Callable[[World], Session],
                 with_servo: bool = True, egl: bool = False) -> None:
        self.config = config
        self.world = World(config.vehicle_world(), seed=config.seed, egl=egl)
        try:
            self.session = session(self.world)
        except BaseException:
            self.world.close()
            raise
        self.intrinsics = self.session.camera.intrinsics
        period = config.frame_period_s
        self.loss = LossDetector(config.loss, period)
        self.servo = VisualServo(config.servo, self.intrinsics, period) if with_servo else None
        self._setpoint = VelocitySetpoint()
        self._gimbal_rates = (0.0, 0.0)
        self.last: LoopStep | None = None

    @property
    def width(self) -> int:
        """Image width, pixels."""
        return self.intrinsics.width

    @property
    def height(self) -> int:
        """Image height, pixels."""
        return self.intrinsics.height

    def _hover(self) -> None:
        """A new episode's commands: zero setpoint, gimbal still."""
        self._setpoint = VelocitySetpoint()
        self._gimbal_rates = (0.0, 0.0)
        self.world.drone.set_velocity_setpoint(self._setpoint)

    def _override(self, setpoint: VelocitySetpoint | None,
                  gimbal_rates: tuple[float, float] | None) -> None:
        """The caller's setpoint and gimbal (pitch, yaw) rates (rad/s) for the coming frame."""
        if setpoint is not None:
            if not isinstance(setpoint, VelocitySetpoint):
                raise InvalidType(f"setpoint must be a VelocitySetpoint, got {setpoint!r}")
            self._setpoint = setpoint
            self.world.drone.set_velocity_setpoint(setpoint)
        if gimbal_rates is not None:
            pitch_rate, yaw_rate = (float(v) for v in gimbal_rates)
            self._gimbal_rates = (pitch_rate, yaw_rate)
            self.session.camera.gimbal.set_rates(pitch_rate, yaw_rate)

    def _command(self, command: ServoCommand) -> None:
        """Send the servo's setpoint and gimbal rates to the drone and the gimbal."""
        self._setpoint = command.setpoint
        self._gimbal_rates = (command.gimbal_pitch_rate, command.gimbal_yaw_rate)
        self.world.drone.set_velocity_setpoint(command.setpoint)
        self.session.camera.gimbal.set_rates(*self._gimbal_rates)

    def _crashed(self, drone: QuadState) -> bool:
        world = self.world
        touching = p.getContactPoints(bodyA=world.drone.body_id, physicsClientId=world.client)
        return bool(touching) or drone.position[2] <= 0.0

    def close(self) -> None:
        """Disconnect the simulator (idempotent)."""
        self.world.close()

    def __enter__(self: _Loop) -> _Loop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PursuitLoop(LoopBase):
    """A chasing drone, its camera, a tracker and a visual-servo controller.

    Parameters
    ----------
    scenario : LoopConfig or an object with ``loop_config()``
        What to simulate: a :class:`LoopConfig`, or something that makes one, such as
        a :class:`scenarios.schema.Scenario` (see :func:`loop_config_of`).
    tracker : str or None
        Tracker spec (:mod:`adtrack.interface`: a preset of :data:`adtrack.PRESETS`, an
        adapter such as ``cv2_mil`` or ``dlib``, ``module:factory`` or a plugin name),
        built with the configuration's tracker overrides at each reset and retarget, or
        None for no tracker (then the status is the oracle's).
    controller : {"ibvs", "oracle"} or None
        Servo on the tracked box, on the ground-truth box, or no controller (the
        caller passes setpoints to :meth:`step`). ``"ibvs"`` needs a tracker.
    resolution : (int, int) or None
        Camera ``(width, height)`` in pixels instead of the configuration's.

    Raises
    ------
    ValueError
        For an unknown tracker or controller, ``"ibvs"`` without a tracker, or a
        world the simulator rejects.
    """

    def __init__(self, scenario: Any, tracker: str | None = "adtrack",
                 controller: str | None = "ibvs",
                 resolution: tuple[int, int] | None = None) -> None:
        config = loop_config_of(scenario)
        if resolution is not None:
            width, height = resolution
            config = config.with_resolution(width, height)
        if tracker is not None:
            check_spec(tracker)
        if controller is not None and controller not in CONTROLLERS:
            raise InvalidValue(f"controller must be one of {CONTROLLERS} or None, "
                             f"got {controller!r}")
        if controller == "ibvs" and tracker is None:
            raise InvalidValue("controller 'ibvs' servoes on the tracked box and needs a tracker; "
                             "use controller='oracle' or None without a tracker")
        super().__init__(config, lambda world: Session(world, config.session, seed=config.seed),
                         with_servo=controller is not None,
                         egl=needs_egl_plugin(config.session.camera))
        self.tracker_name = tracker
        self.controller_name = controller
        self.tracker: Tracker | None = None
        #: Frames of this episode the tracker failed on, and the first failure
        #: (``{"frame": index, "error": reason}``) or None.
        self.tracker_errors = 0
        self.first_tracker_error: dict[str, Any] | None = None
        self._tracking = False
        self._camera_matrix = self.intrinsics.matrix()
        self._rotation = np.eye(3)
        self._gyro_episodes = np.random.SeedSequence([config.seed, _GYRO_STREAM])
        self._gyro = np.random.default_rng(0)

    @property
    def tracking(self) -> bool:
        """Whether the tracker runs (False without one and after :meth:`stop_tracking`)."""
        return self._tracking

    def reset(self, seed: int | None = None) -> LoopStep:
        """Start an episode; return frame 0 with the tracker initialised on its truth.

        Parameters
        ----------
        seed : int or None
            Episode seed (world, wind, sensor noise); None continues the world's
            episode sequence (see :meth:`sim.world.World.reset`).

        Raises
        ------
        ValueError
            When the target has no visible pixel in frame 0 (change the drone start
            or the gimbal's initial pitch).
        """
        frame = self.session.reset(seed)
        if seed is not None:
            self._gyro_episodes = np.random.SeedSequence([int(seed), _GYRO_STREAM])
        self._gyro = np.random.default_rng(self._gyro_episodes.spawn(1)[0])
        self._rotation = self.session.camera.pose_in(self.world).rotation
        truth = frame.truth
        box = finite_box(truth.visible_box)
        if box is None:
            raise InvalidValue(
                f"the target is not visible in the first frame (projected box "
                f"{truth.projected_box}, visibility {truth.visibility:.2f}); change the "
                f"drone start or the gimbal's initial pitch")
        self.tracker_errors = 0
        self.first_tracker_error = None
        track = None
        start = time.thread_time()
        if self.tracker_name is not None:
            self.tracker, track = self._start_tracker(frame.image, box, frame.index)
        else:
            self.loss.reset()
        self._tracking = self.tracker is not None
        tracker_ms = 1e3 * (time.thread_time() - start)
        start = time.thread_time()
        if self.servo is not None:
            self.servo.reset(box if self.controller_name == "ibvs" else
                             finite_box(truth.projected_box))
        self._hover()
        controller_ms = 1e3 * (time.thread_time() - start)
        status = TrackStatus.TRACKING
        iou = math.nan if track is None else self._iou(track.box, truth)
        self.last = self._record(frame, track, status, iou, None, tracker_ms, controller_ms)
        return self.last

    def step(self, setpoint: VelocitySetpoint | None = None,
             gimbal_rates: tuple[float, float] | None = None) -> LoopStep:
        """Advance one camera frame (see the module docstring).

        Parameters
        ----------
        setpoint : VelocitySetpoint or None
            Fly this over the coming frame interval instead of the controller's
            command (the drone keeps it until another one arrives).
        gimbal_rates : (float, float) or None
            Gimbal (pitch, yaw) rates, rad/s, instead of the controller's.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`.
        """
        if self.last is None:
            raise RuntimeError("PursuitLoop.step() called before reset()")
        self._override(setpoint, gimbal_rates)
        frame = self.session.step()
        truth = frame.truth
        homography = self._camera_homography()

        start = time.thread_time()
        track, error = self._update_tracker(frame.image, frame.index, homography) \
            if self._tracking else (None, None)
        tracker_ms = 1e3 * (time.thread_time() - start)

        start = time.thread_time()
        if self.tracker_name is not None and not self._tracking:
            status = TrackStatus.LOST
        elif error is not None:
            status = self.loss.fail()
        elif track is not None:
            status = self.loss.update(track.confidence,
                                      overlaps_image(track.box, self.width, self.height))
        else:
            status = self._oracle_status(truth)
        command = None
        if self.servo is not None:
            command = self.servo.update(self._servo_input(track, status, truth))
            self._command(command)
        controller_ms = 1e3 * (time.thread_time() - start)
        iou = math.nan if track is None else self._iou(track.box, truth)
        self.last = self._record(frame, track, status, iou, command, tracker_ms, controller_ms,
                                 error, homography)
        return self.last

    def retarget(self, box: object) -> None:
        """Restart the tracker on ``box`` of the last frame; the servo follows it from now.

        A tracker with a ``retarget(frame, box)`` method is restarted through it;
        otherwise a fresh one is built from the spec and initialised. The loss
        detector restarts (status ``TRACKING``) and, with the ``"ibvs"`` controller,
        the servo restarts with ``box`` as its reference size. The next :meth:`step`
        tracks the region into the next frame.

        Parameters
        ----------
        box : (x, y, w, h) float
            0-based pixels of the last frame; finite, ``w, h > 0``, overlapping the image.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`, without a tracker, or when the tracker fails to start.
        ValueError
            For a box that is not finite, has no area or lies outside the image.
        """
        if self.last is None:
            raise RuntimeError("PursuitLoop.retarget() called before reset()")
        if self.tracker_name is None:
            raise RuntimeError("PursuitLoop.retarget() needs a tracker (tracker=None)")
        region = np.asarray(box, dtype=np.float64)
        if region.shape != (4,) or finite_box(region) is None:
            raise InvalidValue(f"retarget box must be a finite (x, y, w, h) with w, h > 0, "
                             f"got {box!r}")
        if not overlaps_image(region, self.width, self.height):
            raise InvalidValue(f"retarget box {tuple(region.tolist())} lies outside the "
                             f"{self.width}x{self.height} image")
        restart = getattr(self.tracker, "retarget", None)
        if callable(restart):
            try:
                restart(self.last.image, tuple(float(v) for v in region))
            except Exception as exc:
                raise RuntimeError(f"tracker {self.tracker_name!r} failed to retarget on "
                                   f"frame {self.last.index}: {type(exc).__name__}: "
                                   f"{exc}") from exc
            self.loss.reset(confidence_level(self.tracker))
        else:
            self.tracker, _ = self._start_tracker(self.last.image, region, self.last.index)
        self._tracking = True
        if self.servo is not None and self.controller_name == "ibvs":
            self.servo.reset(region)

    def stop_tracking(self) -> None:
        """Stop updating the tracker.

        From the next step the status is ``LOST`` and there is no track, so the servo holds and then
        searches (:mod:`envs.servo`) until :meth:`retarget` or :meth:`reset`.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`, or without a tracker.
        """
        if self.last is None:
            raise RuntimeError("PursuitLoop.stop_tracking() called before reset()")
        if self.tracker_name is None:
            raise RuntimeError("PursuitLoop.stop_tracking() needs a tracker (tracker=None)")
        self._tracking = False

    # -- helpers

    def _start_tracker(self, image: np.ndarray, box: np.ndarray,
                       index: int) -> tuple[Tracker, Any]:
        """A new tracker from the spec, initialised on ``box``.

        The loss detector restarts with the tracker's declared confidence level, or to
        calibrate one.
        """
        name = self.tracker_name
        assert name is not None
        tracker = create_tracker(name, **dict(self.config.tracker_overrides))
        try:
            x, y, w, h = (float(v) for v in box)
            result = tracker.init(image, (x, y, w, h))
        except Exception as exc:
            raise RuntimeError(f"tracker {name!r} failed to initialise on frame {index}: "
                               f"{type(exc).__name__}: {exc}") from exc
        self.loss.reset(confidence_level(tracker))
        return tracker, result

    def _camera_homography(self) -> np.ndarray:
        """The homography of the camera's rotation since the last frame, as measured.

        From the camera orientation (drone attitude and gimbal angles) at the last frame
        and now, the current one composed with the gyro error (see the module docstring).
        """
        rotation = self.session.camera.pose_in(self.world).rotation
        previous, self._rotation = self._rotation, rotation
        sigma = self.config.gyro_noise_rad
        if sigma > 0:
            error = Rotation.from_rotvec(self._gyro.normal(0.0, sigma, 3)).as_matrix()
            rotation = rotation @ error.T
        return rotation_homography(self._camera_matrix, previous, rotation)

    def _update_tracker(self, image: np.ndarray, index: int,
                        homography: np.ndarray) -> tuple[Any, str | None]:
        """The tracker's result on this frame, or ``(None, reason)`` when it failed.

        A tracker with a ``camera_motion`` method gets ``homography`` first (its failure
        there is a failure on the frame too).
        """
        assert self.tracker is not None
        method = "camera_motion"
        try:
            move = getattr(self.tracker, "camera_motion", None)
            if callable(move):
                move(homography)
            method = "update"
            result = self.tracker.update(image)
            reason = self._bad_result(result)
        except Exception as exc:  # a plugin's failure is a lost frame, not a crashed run
            reason = f"{method} raised {type(exc).__name__}: {exc}"
        if reason is None:
            return result, None
        self.tracker_errors += 1
        if self.first_tracker_error is None:
            self.first_tracker_error = {"frame": index, "error": reason}
            LOG.warning("tracker %r failed on frame %d: %s (the frame counts as lost; "
                        "later failures are counted, not logged)", self.tracker_name, index,
                        reason)
        return None, reason

    def _bad_result(self, result: Any) -> str | None:
        """Why a tracker result is unusable (see the module docstring), or None."""
        try:
            box = np.asarray(result.box, dtype=np.float64).reshape(4)
            confidence = float(result.confidence)
        except (AttributeError, TypeError, ValueError) as exc:
            return f"update returned no (x, y, w, h) box and confidence ({exc})"
        if finite_box(box) is None:
            return f"update returned the box {tuple(box.tolist())} (not finite or no area)"
        x, y, w, h = box
        if x > self.width or y > self.height or x + w < 0 or y + h < 0:
            return (f"update returned the box {tuple(box.tolist())} outside the "
                    f"{self.width}x{self.height} image")
        if not math.isfinite(confidence):
            return f"update returned the confidence {confidence!r}"
        return None

    def _oracle_status(self, truth: GroundTruth) -> TrackStatus:
        box = finite_box(truth.projected_box)
        seen = box is not None and overlaps_image(box, self.width, self.height)
        return TrackStatus.TRACKING if seen else TrackStatus.LOST

    def _servo_input(self, track: TrackOutput | None, status: TrackStatus,
                     truth: GroundTruth) -> ServoInput:
        if self.controller_name == "oracle":
            status = self._oracle_status(truth)
            box = finite_box(truth.projected_box) if status != TrackStatus.LOST else None
        else:
            box = None if status == TrackStatus.LOST or track is None else np.asarray(track.box)
        gimbal = self.session.camera.gimbal
        drone = self.world.drone.state()
        return ServoInput(box=box, status=status, gimbal_pitch_rad=gimbal.pitch_rad,
                          gimbal_yaw_rad=gimbal.yaw_rad, height_m=float(drone.position[2]),
                          heading_rad=float(drone.euler[2]))

    def _iou(self, box: np.ndarray, truth: GroundTruth) -> float:
        gt = np.asarray(truth.visible_box, dtype=np.float64)
        return float(box_iou(np.asarray(box, dtype=np.float64)[None], gt[None])[0])

    def _record(self, frame: Any, track: TrackOutput | None, status: TrackStatus, iou: float,
                command: ServoCommand | None, tracker_ms: float,
                controller_ms: float, tracker_error: str | None = None,
                homography: np.ndarray | None = None) -> LoopStep:
        drone = self.world.drone.state()
        gimbal = self.session.camera.gimbal
        stage = {name: float(self.session.last_timing_ms.get(name, 0.0)) for name in STAGES}
        stage["tracker"] = tracker_ms
        stage["controller"] = controller_ms
        return LoopStep(
            index=frame.index, time_s=frame.time_s, image=frame.image, truth=frame.truth,
            track=track, status=status, iou=iou, setpoint=self._setpoint,
            gimbal_rates=self._gimbal_rates,
            servo_mode=None if command is None else command.mode,
            gimbal_pitch_rad=gimbal.pitch_rad, gimbal_yaw_rad=gimbal.yaw_rad, drone=drone,
            crashed=self._crashed(drone), stage_ms=stage, tracker_error=tracker_error,
            camera_homography=homography,
        )
