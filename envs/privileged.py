"""The privileged (fast) pursuit loop: same physics, targets and servo, no camera frame.

:class:`PrivilegedLoop` steps the world of :class:`envs.loop.PursuitLoop` (the same
:class:`sim.world.World`, vehicle limits, gimbal and frame timing, so the same
dynamics for the same setpoints and seeds), but instead of rendering a night frame
and running the tracker on it, it makes the track from the ground truth through the
fitted tracker-error model (:mod:`envs.tracker_model`).

Physics (:meth:`GeometrySession.step`): in velocity mode the drone is flown over the
whole frame by one compiled call (:class:`envs.drone_kernel.DroneIntegrator`: the same
controller, motors, drag, wind draws and Bullet's integration, so PyBullet's
trajectory to round-off), the targets step at the physics rate as in the world
(:class:`sim.targets.FrameSteps`: the path followers in one compiled call, evasive
flight compiled per target, bit for bit; at the frame's end only the PyBullet bodies
the drone could touch are placed, :data:`CONTACT_REACH_MARGIN_M`), and then one
PyBullet contact query gives the crash flag. There is no
contact response: a drone that touches something in the middle of a frame and leaves
it before the frame's end is not reported (the full loop reads its contacts after the
frame's last step too, but bounces). With open-loop motor commands or the thrust cut,
PyBullet steps the world.

The confidence goes through the real loss detector (:class:`envs.loss.LossDetector`)
and the visual servo runs on the modelled track (``"ibvs"``) or on the projected
ground-truth box (``"oracle"``), as in the full loop.

Ground truth without a render (:class:`GeometrySession`): the camera pose and every
target's projected 3-D box, centre, distance and (for the target) in-frame fraction
come from one compiled call per frame (:func:`sim.groundtruth.frame_truths`: the
arithmetic of :func:`sim.groundtruth.ground_truth` without a render, equal to it to
round-off, 1e-12 relative); the visible box is the projected box shrunk
around its centre by the fitted
:attr:`~envs.tracker_model.TrackerErrorModel.silhouette_fill` and clipped to the image
(the median ratio of the segmentation box to the projected box in the full loop).
Occlusion is not modelled: the visibility is the in-frame fraction (PyBullet rays
were tried and dropped: the collision shapes of the static scene are coarser than
what is drawn, so rays report a target hidden that the camera sees). Frames carry
an empty ``(0, 0, 3)`` image.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numba
import numpy as np
import pybullet as p

from adtrack.errors import InvalidType, InvalidValue
from envs.drone_kernel import DroneIntegrator
from envs.loop import (
    CONTROLLERS,
    LoopBase,
    LoopConfig,
    LoopStep,
    finite_box,
    loop_config_of,
    overlaps_image,
)
from envs.loss import TrackStatus
from envs.records import pair_iou
from envs.servo import ServoInput, VisualServo
from envs.tracker_model import ModelTracker, TrackerErrorModel
from sim.control import VelocitySetpoint
from sim.groundtruth import NAN_BOX, GroundTruth, camera_pose_of, frame_truths, geometry_truth
from sim.quadrotor import QuadState
from sim.session import CameraFrame, Session
from sim.targets import FrameSteps
from sim.world import World

#: The image of a privileged frame (no camera frame is made).
EMPTY_IMAGE = np.zeros((0, 0, 3), np.uint8)
#: The light level at the target is recomputed every this many frames (0.2 s at 30 Hz;
#: :func:`envs.tracker_model.light_level_lux` costs about as much as the physics).
LIGHT_PERIOD_FRAMES = 6
#: A target's PyBullet body is placed at a frame's end only while it (at its new or its
#: last placed pose) is within the two bounding spheres' radii plus this of the drone,
#: metres: farther, it cannot touch the drone (Bullet reports contacts within about
#: 0.02 m), and nothing else reads the target bodies in the privileged mode.
CONTACT_REACH_MARGIN_M = 1.0


class GeometrySession(Session):
    """A :class:`sim.session.Session` whose frames hold ground truth from geometry only.

    Physics and gimbal stepping are the session's own (:meth:`Session.step`); the
    capture renders nothing (see the module docstring).

    Parameters
    ----------
    world, config, seed
        As for :class:`sim.session.Session`.
    silhouette_fill : (float, float)
        Visible over projected box width and height.
    """

    def __init__(self, world: World, config: Any, seed: int = 0,
                 silhouette_fill: tuple[float, float] = (1.0, 1.0)) -> None:
        super().__init__(world, config, seed)
        self.silhouette_fill = (float(silhouette_fill[0]), float(silhouette_fill[1]))
        self._lux = math.nan
        # No frame is exposed, so the exposure stays the sensor's starting one.
        self._exposure_s = self.night.sensor.exposure.exposure_s
        self.integrator = DroneIntegrator(world.config.quadrotor, world.config.controller,
                                          world.dt)
        self._flying = False  # whether the integrator holds the drone's state
        self._target_steps = FrameSteps(world.targets)
        # frame_truths' inputs and output, filled in place every frame
        targets = world.targets
        intr = self.camera.intrinsics
        self._intrinsics = np.array([intr.fx, intr.fy, intr.cx, intr.cy, intr.width,
                                     intr.height], dtype=np.float64)
        gimbal = self.camera.gimbal.config
        self._mount = np.array(gimbal.mount_offset_m, dtype=np.float64)
        self._stabilised = bool(gimbal.stabilised)
        self._drone = np.zeros(7)  # position, quaternion
        self._camera = (np.zeros((3, 3)), np.zeros(3))  # rotation, position
        self._halves = np.array([t.half_extents for t in targets], dtype=np.float64)
        drone_radius = math.hypot(*world.config.quadrotor.half_extents_m)
        self._reach2 = (np.linalg.norm(self._halves, axis=1) + drone_radius
                        + CONTACT_REACH_MARGIN_M) ** 2
        #: where each target body was last placed (box centres, (N, 3) m)
        self._placed = np.zeros((len(targets), 3))
        self._centres = np.zeros((len(targets), 3))
        self._offsets = np.array([t.reference_offset for t in targets], dtype=np.float64)
        self._near = np.zeros(len(targets), dtype=np.bool_)
        self._truths = np.zeros((len(targets), 8))
        #: The distractors' visible boxes in the last frame, (4,) float64 pixels each, None
        #: when not in the image, in ``world.targets[1:]`` order (what the error model takes).
        self.distractor_boxes: list[np.ndarray | None] = []

    def reset(self, seed: int | None = None) -> CameraFrame:
        """Reset the world and the gimbal (not the sensor: nothing is exposed); frame 0."""
        self.world.reset(seed)
        self.camera.gimbal.reset()
        self.index = 0
        self._flying = False
        self._placed = self._target_centres()  # the world placed every body
        return self._capture({"physics": 0.0})

    def step(self) -> CameraFrame:
        """Advance to the next camera frame (module docstring: the physics) and return it."""
        world = self.world
        drone = world.drone
        t0 = time.thread_time()
        self.index += 1
        frame_time = self.index / self.config.camera_hz
        dt = world.dt
        steps, clock = 0, world.time_s
        while clock < frame_time - 1e-9:  # the step count of Session.step
            clock += dt
            steps += 1
        if drone.mode != "velocity":  # open-loop motors or thrust cut: PyBullet flies them
            self._flying = False
            for _ in range(steps):
                world.step()
                self.camera.gimbal.step(dt)
            self._placed = self._target_centres()  # World.step placed every body
            return self._capture({"physics": 1e3 * (time.thread_time() - t0)})
        if not self._flying:
            self.integrator.load(drone)
            self._flying = True
        chasers = self.integrator.fly(drone.setpoint, world.wind.steps(steps))
        self._target_steps.step(dt, chasers[:-1])
        self.camera.gimbal.steps(dt, steps)
        for _ in range(steps):  # the clock as World.step advances it
            world.time_s += dt
        body = self.integrator.body
        drone.set_body_state(body, self.integrator.motor_speeds)
        self._place_near(body[:3])
        p.performCollisionDetection(physicsClientId=world.client)
        return self._capture({"physics": 1e3 * (time.thread_time() - t0)})

    def _target_centres(self) -> np.ndarray:
        """The targets' box centres now, (N, 3) metres (also kept for :meth:`_frame_truths`)."""
        # Target.position's sum, one array for all
        self._centres = np.array([target.state.position for target in self.world.targets],
                                 dtype=np.float64) + self._offsets
        return self._centres

    def _place_near(self, drone_position: np.ndarray) -> None:
        """Place the bodies of the targets the drone could touch (:data:`CONTACT_REACH_MARGIN_M`).

        ``drone_position`` is the drone's (3,) position now, metres.
        """
        centres = self._target_centres()
        if not _within_reach(centres, self._placed, drone_position, self._reach2, self._near):
            return
        targets = self.world.targets
        for i in np.flatnonzero(self._near).tolist():
            targets[i].place()
            self._placed[i] = centres[i]

    def _capture(self, timing: dict[str, float]) -> CameraFrame:
        world = self.world
        t0 = time.thread_time()
        truths = self._frame_truths()
        intr = self.camera.intrinsics
        target = world.targets[0]
        truth = self._visible(geometry_truth(truths[0], intr.width, intr.height))
        distractors = [self._distractor(row, intr.width, intr.height)
                       for row in truths[1:].tolist()]
        others = tuple(truth for truth, _ in distractors)
        self.distractor_boxes = [box for _, box in distractors]
        if self.index % LIGHT_PERIOD_FRAMES == 0:  # light_level_lux's sum, from cached rows
            self._lux = world.illuminance_lux(target.position, self._exposure_s)
        lux = self._lux
        self.last_timing_ms = {**timing, "render": 0.0, "night": 0.0,
                               "truth": 1e3 * (time.thread_time() - t0)}
        return CameraFrame(image=EMPTY_IMAGE, time_s=world.time_s, index=self.index,
                           metadata={"frame": self.index, "time_s": world.time_s,
                                     "light_lux": lux},
                           truth=truth, others=others)

    @property
    def light_lux(self) -> float:
        """Light level at the target in the last frame, lux (:func:`light_level_lux`)."""
        return self._lux

    def _frame_truths(self) -> np.ndarray:
        """Every target's :func:`sim.groundtruth.frame_truths` row in this frame, (N, 8).

        The camera pose is the gimbal's (:func:`sim.groundtruth.camera_pose_of`, the
        compiled :meth:`sim.camera.Gimbal.pose_at`) at the drone's PyBullet pose; only
        the first row (the target) gets its in-frame fraction.
        """
        position, quaternion = self.world.drone.pose()
        drone = self._drone
        drone[:3] = position
        drone[3:] = quaternion
        gimbal = self.camera.gimbal
        rotation, centre = self._camera
        camera_pose_of(drone[:3], drone[3:], gimbal.pitch_rad, gimbal.yaw_rad, self._mount,
                       self._stabilised, rotation, centre)
        targets = self.world.targets
        quaternions = np.array([target.quaternion for target in targets], dtype=np.float64)
        frame_truths(rotation, centre, self._intrinsics, self._centres, quaternions,
                     self._halves, 1, self._truths)
        return self._truths

    @staticmethod
    def _distractor(row: list[float], width: int,
                    height: int) -> tuple[GroundTruth, np.ndarray | None]:
        """A distractor's truth from its :func:`frame_truths` row (no occlusion test).

        With its visible box as a (4,) float64 array (None when none is in the image).
        """
        u_min, v_min, u_max, v_max, distance = row[:5]
        if not math.isfinite(u_min):
            return GroundTruth(NAN_BOX, NAN_BOX, 0.0, False, 0.0, 0, distance,
                               (math.nan, math.nan)), None
        projected = (u_min, v_min, u_max - u_min, v_max - v_min)
        x0, y0 = max(u_min, 0.0), max(v_min, 0.0)
        x1, y1 = min(u_max, width), min(v_max, height)
        if x1 <= x0 or y1 <= y0:
            return GroundTruth(NAN_BOX, projected, 0.0, False, 0.0, 0, distance,
                               (math.nan, math.nan)), None
        pixels = round((x1 - x0) * (y1 - y0))
        visible = (x0, y0, x1 - x0, y1 - y0)
        return GroundTruth(visible, projected, 1.0, True, 1.0, pixels, distance,
                           (0.5 * (x0 + x1), 0.5 * (y0 + y1))), np.array(visible)

    def _visible(self, truth: GroundTruth) -> GroundTruth:
        """``truth`` with the visible box from the fill ratio (visibility: in-frame fraction)."""
        intr = self.camera.intrinsics
        if not truth.in_frame:
            return truth
        visibility = truth.in_frame_fraction
        x, y, w, h = truth.projected_box
        fw, fh = self.silhouette_fill
        cx, cy = x + 0.5 * w, y + 0.5 * h
        x0, x1 = max(cx - 0.5 * fw * w, 0.0), min(cx + 0.5 * fw * w, intr.width)
        y0, y1 = max(cy - 0.5 * fh * h, 0.0), min(cy + 0.5 * fh * h, intr.height)
        pixels = round(visibility * max(x1 - x0, 0.0) * max(y1 - y0, 0.0))
        if visibility <= 0.0 or x1 <= x0 or y1 <= y0 or pixels == 0:
            return GroundTruth(NAN_BOX, truth.projected_box, visibility, truth.in_frame,
                               truth.in_frame_fraction, 0, truth.distance_m, truth.centre_px)
        return GroundTruth((x0, y0, x1 - x0, y1 - y0), truth.projected_box, visibility,
                           truth.in_frame, truth.in_frame_fraction, pixels, truth.distance_m,
                           truth.centre_px)


@numba.njit(cache=True, nogil=True)
def _within_reach(centres: np.ndarray, placed: np.ndarray, point: np.ndarray,
                  reach2: np.ndarray, near: np.ndarray) -> bool:
    """``near[i]``: row ``i`` of ``centres`` or of ``placed`` (m) is within ``sqrt(reach2[i])``.

    Of ``point`` (m), in place; whether any is.
    """
    found = False
    for i in range(centres.shape[0]):
        now = old = 0.0
        for j in range(3):
            now += (centres[i, j] - point[j]) ** 2
            old += (placed[i, j] - point[j]) ** 2
        near[i] = now < reach2[i] or old < reach2[i]
        found = found or near[i]
    return found


class PrivilegedLoop(LoopBase):
    """The pursuit loop with the tracker replaced by its error model (module docstring).

    The interface the env uses of :class:`envs.loop.PursuitLoop`: ``config``,
    ``width``, ``height``, ``servo``, ``tracker_name``, ``reset``, ``step``, ``close``;
    steps are :class:`envs.loop.LoopStep` with an empty image.

    Parameters
    ----------
    scenario : LoopConfig or an object with ``loop_config()``
    model : TrackerErrorModel or None
        The error model (None: the fitted parameters, :meth:`TrackerErrorModel.load`).
    controller : {"ibvs", "oracle"}
    resolution : (int, int) or None
        Camera ``(width, height)``, pixels (the model's errors scale with the target's
        size in pixels; it was fitted at 160x120).
    imitated : str
        Name of the tracker the model stands for (a label for ``tracker_name``).
    """

    def __init__(self, scenario: Any, model: TrackerErrorModel | None = None,
                 controller: str = "ibvs", resolution: tuple[int, int] | None = None,
                 imitated: str = "adtrack") -> None:
        config: LoopConfig = loop_config_of(scenario)
        if resolution is not None:
            config = config.with_resolution(*resolution)
        if controller not in CONTROLLERS:
            raise InvalidValue(f"controller must be one of {CONTROLLERS}, got {controller!r}")
        self.model = TrackerErrorModel.load() if model is None else model
        if not isinstance(self.model, TrackerErrorModel):
            raise InvalidType(f"model must be a TrackerErrorModel, got {type(model).__name__}")
        fill = self.model.silhouette_fill
        super().__init__(config, lambda world: GeometrySession(
            world, config.session, seed=config.seed, silhouette_fill=fill))
        self.session: GeometrySession
        self.servo: VisualServo
        self.controller_name = controller
        self.tracker_name = f"model of {imitated}"
        self.tracker = ModelTracker(self.model, config.seed, (self.width, self.height))

    def reset(self, seed: int | None = None) -> LoopStep:
        """Start an episode (the world's episode ``seed``); the model starts on the truth.

        The model's generator is seeded from ``seed`` (None: the configuration's seed).

        Raises
        ------
        ValueError
            When the target is not visible in frame 0.
        """
        frame = self.session.reset(seed)
        box = finite_box(frame.truth.visible_box)
        if box is None:
            raise InvalidValue(f"the target is not visible in the first frame (projected box "
                             f"{frame.truth.projected_box})")
        episode = self.config.seed if seed is None else int(seed)
        self.tracker = ModelTracker(self.model, np.random.SeedSequence([episode, 1]),
                                    (self.width, self.height))
        track = self.tracker.init(box)
        self.loss.reset()
        self.servo.reset(box if self.controller_name == "ibvs" else
                         finite_box(frame.truth.projected_box))
        self._hover()
        self.last = self._record(frame, track, TrackStatus.TRACKING, None, 0.0)
        return self.last

    def step(self, setpoint: VelocitySetpoint | None = None,
             gimbal_rates: tuple[float, float] | None = None) -> LoopStep:
        """Advance one camera frame (as :meth:`envs.loop.PursuitLoop.step`).

        Raises
        ------
        RuntimeError
            Before :meth:`reset`.
        """
        if self.last is None:
            raise RuntimeError("PrivilegedLoop.step() called before reset()")
        self._override(setpoint, gimbal_rates)
        frame = self.session.step()
        truth = frame.truth
        start = time.thread_time()
        others = self.session.distractor_boxes
        track = self.tracker.update(finite_box(truth.visible_box), truth.visibility,
                                    self.session.light_lux, others)
        tracker_ms = 1e3 * (time.thread_time() - start)
        status = self.loss.update(track.confidence,
                                  overlaps_image(track.box, self.width, self.height))
        gimbal = self.session.camera.gimbal
        drone = self.world.drone.state()
        if self.controller_name == "oracle":
            box = finite_box(truth.projected_box)
            seen = box is not None and overlaps_image(box, self.width, self.height)
            servo_status, servo_box = (TrackStatus.TRACKING, box) if seen else \
                (TrackStatus.LOST, None)
        else:
            servo_status = status
            servo_box = None if status == TrackStatus.LOST else np.asarray(track.box)
        command = self.servo.update(ServoInput(
            box=servo_box, status=servo_status, gimbal_pitch_rad=gimbal.pitch_rad,
            gimbal_yaw_rad=gimbal.yaw_rad, height_m=float(drone.position[2]),
            heading_rad=float(drone.euler[2])))
        self._command(command)
        self.last = self._record(frame, track, status, command.mode, tracker_ms, drone)
        return self.last

    def _record(self, frame: CameraFrame, track: Any, status: TrackStatus,
                mode: str | None, tracker_ms: float, drone: QuadState | None = None) -> LoopStep:
        """The step's record; ``drone`` is the drone's state now (None: read it)."""
        drone = self.world.drone.state() if drone is None else drone
        gimbal = self.session.camera.gimbal
        truth = frame.truth
        iou = pair_iou(track.box, truth.visible_box)
        crashed = self._crashed(drone)
        stage = {**{k: 0.0 for k in ("physics", "render", "night", "truth", "controller")},
                 **self.session.last_timing_ms, "tracker": tracker_ms}
        return LoopStep(
            index=frame.index, time_s=frame.time_s, image=frame.image, truth=truth,
            track=track, status=status, iou=iou, setpoint=self._setpoint,
            gimbal_rates=self._gimbal_rates, servo_mode=mode,
            gimbal_pitch_rad=gimbal.pitch_rad, gimbal_yaw_rad=gimbal.yaw_rad, drone=drone,
            crashed=crashed, stage_ms=stage)

