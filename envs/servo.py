"""Image-based visual servoing (IBVS) on the tracked box, with lost-track hold and search.

Conventions
-----------
Boxes are ``(x, y, w, h)`` in 0-based continuous pixels (:mod:`sim.camera`). The
setpoint is a :class:`sim.control.VelocitySetpoint` (body-yaw frame: forward,
right, down, m/s; NED yaw rate, rad/s, positive clockwise seen from above). Gimbal
angles are those of :class:`sim.camera.Gimbal`: pitch is the elevation of the
optical axis (negative below the horizon), pan (yaw) is relative to the drone
heading, positive right; the gimbal is commanded by rates, rad/s.

Control law (one update per camera frame, period ``dt``)
--------------------------------------------------------
From the box centre ``(u, v)`` and size, with intrinsics ``fx, fy, cx, cy``:

* bearing of the target right of the heading ``b = pan + atan((u - cx) / fx)``:
  yaw rate ``r = k_yaw b + k_los w_az + I_yaw``, ``I_yaw += k_yaw_i b dt``; the gimbal
  pan returns to the heading at ``-k_pan pan`` (the body turns, not the gimbal);
* elevation error ``e_v = atan((v - cy) / fy)`` (positive below the optical axis):
  gimbal pitch rate ``-k_pitch e_v + k_los w_el``;
* elevation of the target ``el = pitch - e_v``: vertical speed
  ``vz_down = k_climb (desired_pitch - el)`` (seen too steeply -> too high -> descend);
* size ``s = sqrt(w h) / width`` against the reference ``s_ref`` (``desired_size`` or
  the size at :meth:`VisualServo.reset`): forward speed
  ``vx = k_range ln(s_ref / s) + I_range``, ``I_range += k_range_i ln(s_ref / s) dt``
  (the integral learns the target's speed).

``w_az`` and ``w_el`` are line-of-sight rate feed-forwards: the frame-to-frame
differences of the target's azimuth ``heading + b`` (the drone's own heading, from
its attitude estimate) and elevation ``el``, divided by ``dt`` and low-passed with
time constant ``los_rate_tau_s`` (``k_los = los_rate_gain``; 0 turns them off). They
let the camera keep up with a target that crosses the view (a turning car) without
a steady bearing error. They restart after every ``LOST`` frame.

Then the vertical speed is bounded so that the drone stays within
``[min_height_m, max_height_m]`` (``vz_down <= height_gain (h - min_height)`` and
``>= -height_gain (max_height - h)``, ``h`` the drone's own altitude), every output
is saturated (speeds, yaw rate, gimbal rates) and the setpoint is rate limited
(``max_accel_mps2`` on the speeds, ``max_yaw_accel`` on the yaw rate). The
integrators are clamped to the saturation limits and only run while the status is
``TRACKING`` (not on ``UNCERTAIN`` measurements).

Vehicle limits
--------------
The autopilot flies a velocity setpoint only within its own limits; asking for more
leaves a steady error (an ArduCopter at its default 30 degree lean limit levels off at
about 10 m/s). Given the vehicle's limits, the servo never asks for more
(:attr:`ServoConfig.forward_limit_mps`, ``backward_limit_mps``, ``accel_limit_mps2``;
each None of them is no limit):

* ``vehicle_max_speed_mps`` (ArduCopter ``WPNAV_SPEED``, PX4 ``MPC_XY_VEL_MAX``) bounds
  the forward and backward speeds;
* ``vehicle_max_accel_mps2`` (``WPNAV_ACCEL``, ``MPC_ACC_HOR``) bounds the rate limit
  of the forward speed;
* ``vehicle_max_lean_rad`` (``ANGLE_MAX``, ``MPC_TILT_MAX_AIR``) bounds the horizontal
  acceleration to ``g tan(lean)``, the level speed to the one where quadratic drag
  balances that lean, ``sqrt(g tan(lean) / vehicle_drag_per_m)``, and the yaw rate
  at forward speed ``v`` to the coordinated turn ``g tan(lean) / |v|`` (centripetal
  acceleration ``v r``).

Lost track
----------
While the status is ``LOST`` the controller never looks at ground truth:

1. *hold* for ``hold_s``: coast along the predicted path (e.g. under a bridge) on the
   last forward speed and yaw rate ``(v0, r0)`` of the track, both scaled by
   ``max(0, 1 - t / hold_decay_s)`` at ``t`` seconds after the loss, so the drone
   slows to a hover within ``hold_decay_s`` on the same arc (the curvature ``r / v``
   stays); the speed rate limit still applies, so the hover comes at
   ``max(hold_decay_s, |v0| / accel limit)``. ``hold_decay_s`` None keeps ``(v0, r0)``
   for the whole hold (the behaviour before issue 17: the last speed stayed in force).
   Altitude and the gimbal hold;
2. *search* afterwards: slow to a hover (if not there yet), hold altitude, yaw at
   ``search_yaw_rate`` towards the side where the target was last seen, and sweep
   the gimbal pitch between ``search_pitch_rad`` with period ``search_period_s``
   (triangle wave), pan back to the heading.

Re-acquisition is the tracker's: it keeps updating on every frame, and once the
loss detector (:mod:`envs.loss`) reports ``TRACKING`` again, servoing resumes.

The ``oracle`` mode of :class:`envs.loop.PursuitLoop` runs this same law on the
ground-truth box, so that tracker failures and controller failures separate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_argument, check_fields, from_mapping, invalid, spec
from envs.loss import TrackStatus
from sim.camera import Intrinsics
from sim.control import VelocitySetpoint

SERVO_MODES = ("track", "hold", "search")
#: Standard gravity, m/s^2 (the lean limit's acceleration ``g tan(lean)``).
GRAVITY = 9.80665


@dataclass(frozen=True)
class ServoConfig:
    """Gains, limits and lost-track behaviour of :class:`VisualServo` (SI units).

    Each field's meaning, unit and range are in its spec (``field_rows(ServoConfig)``).

    Notes
    -----
    ``hold_decay_s``: the default 2 s is ArduCopter's default speed limit (``WPNAV_SPEED``
    10 m/s) over the default 5 m/s^2 rate limit: up to 10 m/s the drone hovers within 2 s
    of the loss, still coasting at half speed at the end of the default 1 s hold (a short
    occlusion is bridged); faster, it slows at the rate limit from the loss (15 m/s: hover
    after 3 s and 22.5 m, where keeping the speed for the hold took 4 s and 37.5 m).
    ``vehicle_max_*``: the autopilot's limits (module docstring, Vehicle limits).
    ``vehicle_drag_per_m``: the default 0.056 matches ArduCopter SITL's default copter
    (30 degrees: 10.06 m/s, as flown in issue 17).
    """

    yaw_gain: float = spec(2.0, "Yaw rate per radian of bearing error.", unit="1/s", low=0.0)
    yaw_integral_gain: float = spec(0.5, "Integral gain on the bearing error.", unit="1/s^2",
                                    low=0.0)
    los_rate_gain: float = spec(1.0, "Gain of the line-of-sight rate feed-forwards (0: off).",
                                low=0.0)
    los_rate_tau_s: float = spec(0.3, "Low-pass time constant of the line-of-sight rate "
                                      "estimates.", unit="s", low=0.0)
    pan_gain: float = spec(2.0, "Rate at which the gimbal pan returns to the heading.",
                           unit="1/s", low=0.0)
    pitch_gain: float = spec(3.0, "Gimbal pitch rate per radian of elevation error.",
                             unit="1/s", low=0.0)
    desired_pitch_rad: float = spec(-0.6, "Elevation at which the drone keeps seeing the "
                                          "target (< 0: below the horizon).", unit="rad",
                                    low=-math.pi / 2, high=math.pi / 2)
    climb_gain: float = spec(4.0, "Vertical speed per radian of elevation error.", unit="m/s",
                             low=0.0)
    range_gain: float = spec(16.0, "Forward speed per unit of log size error.", unit="m/s",
                             low=0.0)
    range_integral_gain: float = spec(5.0, "Integral gain on the log size error.",
                                      unit="m/s^2", low=0.0)
    desired_size: float | None = spec(None, "Wanted sqrt(w h) / image width; null keeps the "
                                            "size at reset.", low=0.0, high=1.0, low_open=True)
    max_forward_mps: float = spec(15.0, "Forward speed limit.", unit="m/s", low=0.0,
                                  low_open=True)
    max_backward_mps: float = spec(4.0, "Backward speed limit (the command lies in "
                                        "[-backward, forward]).", unit="m/s", low=0.0)
    max_climb_mps: float = spec(3.0, "Vertical speed limit.", unit="m/s", low=0.0,
                                low_open=True)
    max_yaw_rate: float = spec(1.5, "Yaw-rate limit.", unit="rad/s", low=0.0, low_open=True)
    max_gimbal_rate: float = spec(1.5, "Gimbal rate limit (the gimbal applies its own limits "
                                       "too).", unit="rad/s", low=0.0, low_open=True)
    max_accel_mps2: float = spec(5.0, "Rate limit of the speed setpoints.", unit="m/s^2",
                                 low=0.0, low_open=True)
    max_yaw_accel: float = spec(4.0, "Rate limit of the yaw-rate setpoint.", unit="rad/s^2",
                                low=0.0, low_open=True)
    min_height_m: float = spec(3.0, "Lowest altitude the vertical command keeps, above the "
                                    "ground.", unit="m", low=0.0)
    max_height_m: float = spec(80.0, "Highest altitude the vertical command keeps (> "
                                     "min_height_m).", unit="m", low=0.0)
    height_gain: float = spec(1.0, "Gain of the altitude bounds.", unit="1/s", low=0.0,
                              low_open=True)
    hold_s: float = spec(1.0, "How long to coast on the last command after a loss.", unit="s",
                         low=0.0)
    search_yaw_rate: float = spec(0.6, "Yaw rate of the search pattern (the sign follows the "
                                       "last bearing).", unit="rad/s", low=0.0, low_open=True)
    search_pitch_rad: tuple[float, float] = spec((-1.2, -0.3), "Gimbal pitch range swept "
                                                 "while searching (low < high).", unit="rad",
                                                 low=-math.pi / 2, high=math.pi / 2)
    search_period_s: float = spec(4.0, "Period of the pitch sweep.", unit="s", low=0.0,
                                  low_open=True)
    hold_decay_s: float | None = spec(2.0, "Time in which the coasting speed and yaw rate ramp "
                                           "down to a hover (null: no decay).", unit="s",
                                      low=0.0, low_open=True)
    vehicle_max_speed_mps: float | None = spec(None, "The autopilot's horizontal speed "
                                                     "limit.", unit="m/s", low=0.0,
                                               low_open=True)
    vehicle_max_accel_mps2: float | None = spec(None, "The autopilot's horizontal "
                                                      "acceleration limit.", unit="m/s^2",
                                                low=0.0, low_open=True)
    vehicle_max_lean_rad: float | None = spec(None, "The autopilot's lean (tilt) limit.",
                                              unit="rad", low=0.0, high=math.pi / 2,
                                              low_open=True, high_open=True)
    vehicle_drag_per_m: float = spec(0.056, "Quadratic drag over mass (drag acceleration "
                                            "k v^2), for the speed at the lean limit.",
                                     unit="1/m", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.max_height_m > self.min_height_m:
            invalid(self, "max_height_m", f"above min_height_m ({self.min_height_m:g})")
        lo, hi = self.search_pitch_rad
        if not lo < hi:
            invalid(self, "search_pitch_rad", "(low, high) with low < high")

    @property
    def lean_accel_mps2(self) -> float:
        """Horizontal acceleration at the lean limit, ``g tan(lean)``, m/s^2 (inf: none)."""
        if self.vehicle_max_lean_rad is None:
            return math.inf
        return GRAVITY * math.tan(self.vehicle_max_lean_rad)

    @property
    def forward_limit_mps(self) -> float:
        """The forward speed limit: ``max_forward_mps`` within the vehicle's limits, m/s."""
        return min(self.max_forward_mps, self._vehicle_speed())

    @property
    def backward_limit_mps(self) -> float:
        """The backward speed limit: ``max_backward_mps`` within the vehicle's limits, m/s."""
        return min(self.max_backward_mps, self._vehicle_speed())

    @property
    def accel_limit_mps2(self) -> float:
        """The rate limit of the speed setpoints within the vehicle's limits, m/s^2."""
        vehicle = math.inf if self.vehicle_max_accel_mps2 is None else \
            self.vehicle_max_accel_mps2
        return min(self.max_accel_mps2, vehicle, self.lean_accel_mps2)

    def _vehicle_speed(self) -> float:
        speed = math.inf if self.vehicle_max_speed_mps is None else self.vehicle_max_speed_mps
        return min(speed, math.sqrt(self.lean_accel_mps2 / self.vehicle_drag_per_m))

    @classmethod
    def from_mapping(cls, values: dict[str, object]) -> ServoConfig:
        """Build from a scenario's ``controller`` mapping (unknown keys raise, naming them)."""
        return from_mapping(cls, values)


@dataclass(frozen=True)
class ServoInput:
    """What the servo sees at one camera frame.

    Parameters
    ----------
    box : (4,) float or None
        Tracked (or, for the oracle, ground-truth) box ``(x, y, w, h)``, pixels; None
        when there is none (then ``status`` must be ``LOST``).
    status : TrackStatus
    gimbal_pitch_rad, gimbal_yaw_rad : float
        Current gimbal angles, radians.
    height_m : float
        The drone's own altitude above the ground, metres.
    heading_rad : float
        The drone's own heading, radians, clockwise from north (NED yaw).
    """

    box: np.ndarray | None
    status: TrackStatus
    gimbal_pitch_rad: float
    gimbal_yaw_rad: float
    height_m: float
    heading_rad: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.status, TrackStatus):
            raise InvalidType(f"ServoInput.status must be a TrackStatus, got {self.status!r}")
        if self.box is None:
            if self.status != TrackStatus.LOST:
                raise InvalidValue(f"ServoInput.box is None but status is {self.status.label!r}; "
                                 f"a missing box must come with status 'lost'")
        else:
            box = np.asarray(self.box, dtype=np.float64)
            if box.shape != (4,) or not all(map(math.isfinite, box.tolist())) or box[2] <= 0 \
                    or box[3] <= 0:
                raise InvalidValue(f"ServoInput.box must be a finite (x, y, w, h) with w, h > 0, "
                                 f"got {self.box!r}")
            object.__setattr__(self, "box", box)
        for name in ("gimbal_pitch_rad", "gimbal_yaw_rad", "height_m", "heading_rad"):
            value = getattr(self, name)
            if type(value) is not float or not math.isfinite(value):  # floats pass as they are
                object.__setattr__(self, name, check_argument(value, f"ServoInput.{name}"))


@dataclass(frozen=True)
class ServoCommand:
    """Output of :meth:`VisualServo.update`.

    Attributes
    ----------
    setpoint : VelocitySetpoint
        Vehicle velocity / yaw-rate setpoint.
    gimbal_pitch_rate, gimbal_yaw_rate : float
        Gimbal rate commands, rad/s.
    mode : {"track", "hold", "search"}
    """

    setpoint: VelocitySetpoint
    gimbal_pitch_rate: float
    gimbal_yaw_rate: float
    mode: str


def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


def _slew(value: float, previous: float, step: float) -> float:
    return _clip(value, previous - step, previous + step)


def _wrap(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class RateEstimator:
    """Low-passed finite-difference rate of an angle sampled every ``dt`` seconds.

    ``rate += dt / (tau + dt) * (wrap(angle - previous) / dt - rate)``; the first
    sample after :meth:`reset` only sets ``previous`` (rate 0).

    Parameters
    ----------
    dt : float
        Sample period, seconds.
    tau : float
        Low-pass time constant, seconds (0: the raw difference).
    """

    def __init__(self, dt: float, tau: float) -> None:
        self.dt = dt
        self._alpha = dt / (tau + dt)
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self.rate = 0.0
        self._previous: float | None = None

    def update(self, angle: float) -> float:
        """Add a sample (radians); return the rate estimate, rad/s."""
        if self._previous is not None:
            raw = _wrap(angle - self._previous) / self.dt
            self.rate += self._alpha * (raw - self.rate)
        self._previous = angle
        return self.rate


class VisualServo:
    """The IBVS controller with lost-track hold and search (see the module docstring).

    Parameters
    ----------
    config : ServoConfig
    intrinsics : sim.camera.Intrinsics
        Camera intrinsics (pixels).
    frame_period_s : float
        Time between updates, seconds (the camera frame period).
    """

    def __init__(self, config: ServoConfig, intrinsics: Intrinsics,
                 frame_period_s: float) -> None:
        if not isinstance(config, ServoConfig):
            raise InvalidType(f"config must be a ServoConfig, got {type(config).__name__}")
        if not isinstance(intrinsics, Intrinsics):
            raise InvalidType(f"intrinsics must be a sim.camera.Intrinsics, "
                            f"got {type(intrinsics).__name__}")
        self.config = config
        self.intrinsics = intrinsics
        self.dt = check_argument(frame_period_s, "VisualServo.frame_period_s", low=0.0,
                                 low_open=True)
        self.reset(None)

    def reset(self, initial_box: object | None) -> None:
        """Start a pursuit: zero setpoint and integrators, reference size from ``initial_box``.

        Parameters
        ----------
        initial_box : (4,) float or None
            The box the track starts from, pixels; sets the reference size when
            ``desired_size`` is None (then it is required).
        """
        cfg = self.config
        if cfg.desired_size is not None:
            self.reference_size = cfg.desired_size
        elif initial_box is not None:
            box = np.asarray(initial_box, dtype=np.float64)
            if box.shape != (4,) or not np.all(np.isfinite(box)) or box[2] <= 0 or box[3] <= 0:
                raise InvalidValue(f"initial_box must be a finite (x, y, w, h) with w, h > 0, "
                                 f"got {initial_box!r}")
            self.reference_size = self._size(box)
        else:
            self.reference_size = math.nan
        self._yaw_int = 0.0
        self._range_int = 0.0
        self._azimuth = RateEstimator(self.dt, self.config.los_rate_tau_s)
        self._elevation = RateEstimator(self.dt, self.config.los_rate_tau_s)
        self._lost_s = 0.0
        self._last_bearing = 0.0
        self._sweep_phase = 0.0
        self.command = ServoCommand(VelocitySetpoint(), 0.0, 0.0, "track")
        self._coast = self.command.setpoint

    def _size(self, box: np.ndarray) -> float:
        return math.sqrt(box[2] * box[3]) / self.intrinsics.width

    def update(self, measurement: ServoInput) -> ServoCommand:
        """Next command from this frame's measurement (see the module docstring).

        Raises
        ------
        RuntimeError
            When servoing on a box before a reference size exists (``desired_size``
            None and :meth:`reset` had no box).
        """
        if measurement.status == TrackStatus.LOST:
            self._azimuth.reset()
            self._elevation.reset()
            if self._lost_s == 0.0:
                self._coast = self.command.setpoint  # what the hold decays from
            self._lost_s += self.dt
            if self._lost_s <= self.config.hold_s + 1e-9:
                command = self._hold()
            else:
                command = self._search(measurement)
        else:
            self._lost_s = 0.0
            command = self._track(measurement)
        self.command = command
        return command

    # -- modes

    def _finish(self, vx: float, vz: float, yaw_rate: float, pitch_rate: float,
                pan_rate: float, height_m: float, mode: str) -> ServoCommand:
        """Altitude bounds, saturation and rate limits, then the command."""
        cfg = self.config
        vz = _clip(vz, -cfg.height_gain * (cfg.max_height_m - height_m),
                   cfg.height_gain * (height_m - cfg.min_height_m))
        vz = _clip(vz, -cfg.max_climb_mps, cfg.max_climb_mps)
        vx = _clip(vx, -cfg.backward_limit_mps, cfg.forward_limit_mps)
        yaw_rate = _clip(yaw_rate, -cfg.max_yaw_rate, cfg.max_yaw_rate)
        last = self.command.setpoint
        dv, dr = cfg.max_accel_mps2 * self.dt, cfg.max_yaw_accel * self.dt
        vx = _slew(vx, last.vx_forward, cfg.accel_limit_mps2 * self.dt)
        yaw_rate = _slew(yaw_rate, last.yaw_rate, dr)
        turn = cfg.lean_accel_mps2  # coordinated turn: |vx r| <= g tan(lean)
        if abs(vx) * abs(yaw_rate) > turn:
            yaw_rate = math.copysign(turn / abs(vx), yaw_rate)
        setpoint = VelocitySetpoint(
            vx_forward=vx,
            vy_right=0.0,
            vz_down=_slew(vz, last.vz_down, dv),
            yaw_rate=yaw_rate,
        )
        g = cfg.max_gimbal_rate
        return ServoCommand(setpoint, _clip(pitch_rate, -g, g), _clip(pan_rate, -g, g), mode)

    def _track(self, m: ServoInput) -> ServoCommand:
        cfg, intr = self.config, self.intrinsics
        if not math.isfinite(self.reference_size):
            raise RuntimeError("VisualServo has no reference size: set ServoConfig.desired_size "
                               "or call reset() with the initial box")
        box = m.box
        assert box is not None  # guaranteed by ServoInput for a non-lost status
        u, v = box[0] + 0.5 * box[2], box[1] + 0.5 * box[3]
        bearing = m.gimbal_yaw_rad + math.atan((u - intr.cx) / intr.fx)
        e_v = math.atan((v - intr.cy) / intr.fy)
        elevation = m.gimbal_pitch_rad - e_v
        e_range = math.log(self.reference_size / self._size(box))
        if m.status == TrackStatus.TRACKING:
            self._yaw_int = _clip(self._yaw_int + cfg.yaw_integral_gain * bearing * self.dt,
                                  -cfg.max_yaw_rate, cfg.max_yaw_rate)
            self._range_int = _clip(
                self._range_int + cfg.range_integral_gain * e_range * self.dt,
                -cfg.max_backward_mps, cfg.max_forward_mps)
        self._last_bearing = bearing
        azimuth_rate = self._azimuth.update(m.heading_rad + bearing)
        elevation_rate = self._elevation.update(elevation)
        return self._finish(
            vx=cfg.range_gain * e_range + self._range_int,
            vz=cfg.climb_gain * (cfg.desired_pitch_rad - elevation),
            yaw_rate=cfg.yaw_gain * bearing + cfg.los_rate_gain * azimuth_rate + self._yaw_int,
            pitch_rate=-cfg.pitch_gain * e_v + cfg.los_rate_gain * elevation_rate,
            pan_rate=-cfg.pan_gain * m.gimbal_yaw_rad,
            height_m=m.height_m, mode="track",
        )

    def _hold(self) -> ServoCommand:
        cfg, coast = self.config, self._coast
        # Coast on the track's last speed and yaw rate, ramped down to a hover over
        # hold_decay_s (module docstring); altitude and gimbal hold.
        scale = 1.0 if cfg.hold_decay_s is None else \
            max(0.0, 1.0 - self._lost_s / cfg.hold_decay_s)
        last = self.command.setpoint
        vx = _slew(scale * coast.vx_forward, last.vx_forward, cfg.accel_limit_mps2 * self.dt)
        if scale == 1.0 and vx == coast.vx_forward:  # no decay: the coasting yaw rate
            yaw_rate = coast.yaw_rate
        elif coast.vx_forward == 0.0 or vx == 0.0:
            yaw_rate = scale * coast.yaw_rate
        else:  # the same arc, also while the decay is slew-limited
            yaw_rate = coast.yaw_rate * vx / coast.vx_forward
        yaw_rate = _slew(yaw_rate, last.yaw_rate, cfg.max_yaw_accel * self.dt)
        return ServoCommand(VelocitySetpoint(vx, 0.0, 0.0, yaw_rate), 0.0, 0.0, "hold")

    def _search(self, m: ServoInput) -> ServoCommand:
        cfg = self.config
        lo, hi = cfg.search_pitch_rad
        self._sweep_phase = (self._sweep_phase + self.dt / cfg.search_period_s) % 1.0
        wanted = lo + (hi - lo) * (1.0 - abs(2.0 * self._sweep_phase - 1.0))
        side = 1.0 if self._last_bearing >= 0.0 else -1.0
        return self._finish(
            vx=0.0, vz=0.0, yaw_rate=side * cfg.search_yaw_rate,
            pitch_rate=cfg.pitch_gain * (wanted - m.gimbal_pitch_rad),
            pan_rate=-cfg.pan_gain * m.gimbal_yaw_rad,
            height_m=m.height_m, mode="search",
        )
