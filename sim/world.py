"""The night-flight world: one PyBullet DIRECT client and what it holds.

Ground, roads, buildings, trees, a bridge, street lamps, the chasing quadrotor and the targets.

Frames and units: world x east, y north, z up (PyBullet axes), metres, seconds;
yaw angles of placed objects counter-clockwise from east. The drone's own
conventions (NED setpoints, FRD rates) are in :mod:`sim.quadrotor` and
:mod:`sim.control`.

Static scenery is fixed by :class:`LayoutConfig` (including its own
``layout_seed``) and built once; :meth:`World.reset` only re-seeds and re-places
the moving parts (drone, targets, wind), so it never rebuilds the client.
Scenery is merged into a few visual-only mesh bodies (one per texture) plus one
compound static collision body, which keeps rendering cheap; per-object names and
bounds are kept as :class:`sim.assets.Obstacle` boxes (:meth:`World.static_aabbs`).

Albedo: every body is white (``rgbaColor`` 1) with a texture holding linear albedo
as ``255 * rho`` (see :mod:`sim.assets`), so a render with ambient 1 and no
diffuse or specular light returns albedo. Light sources are not in the render;
:meth:`World.lights` lists them for the night camera model. Surfaces that glow (lit
windows, shop signs, LED strips; :class:`EmissiveConfig`) carry emission maps next to
their textures (:attr:`sim.assets.AssetRegistry.emission`), which the OpenGL renderer
draws as luminance in cd/m^2.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pybullet as p

from sim import assets
from sim import validation as check
from sim.assets import Mesh, Obstacle
from sim.control import GRAVITY, ControllerGains
from sim.lights import WHITE, AmbientLight, DirectionalLight, PointLight, SpotLight
from sim.quadrotor import Quadrotor, QuadrotorParams, rotation_from_quaternion
from sim.render import load_egl
from sim.roads import RoadGraph
from sim.targets import (
    GROUND_KINDS,
    HALF_EXTENTS,
    Target,
    TargetSpec,
    WaypointMotion,
    build_mover,
)
from sim.wind import WindConfig, WindModel

#: Heights of the stacked ground layers over the grass (z = 0), metres: pavement,
#: road surface, junction patches. 6 cm apart so that depth buffers of limited
#: precision (the EGL plugin's) do not mix them at the usual viewing distances.
PAVEMENT_Z = 0.06
ROAD_Z = 0.12
JUNCTION_Z = 0.18
#: Pavement width each side of a road (urban layouts), metres.
PAVEMENT_M = 3.0
#: Facade wall albedo of the building styles (linear RGB).
FACADE_WALLS = ((0.32, 0.3, 0.27), (0.22, 0.2, 0.19), (0.4, 0.38, 0.36))
#: Facade tiling: window bay width and floor height, metres.
FACADE_TILE_M = (3.0, 3.2)
CONCRETE = (0.3, 0.3, 0.29)
PAVEMENT_ALBEDO = (0.24, 0.235, 0.23)
BARK = (0.09, 0.06, 0.04)
FOLIAGE = (0.035, 0.08, 0.03)
POLE = (0.2, 0.21, 0.22)
LAMP_LENS = (0.9, 0.85, 0.7)
#: Lamp flicker modes (:attr:`LampConfig.flicker`) and supply frequencies, Hz.
FLICKER_MODES = ("none", "mains", "failing")
MAINS_HZ = (50, 60)
#: The failing-lamp processes start this long before each reset, seconds, so that
#: exposure windows reaching back before the reset are defined; also the longest
#: exposure :meth:`World.lights` accepts.
FLICKER_PRE_ROLL_S = 10.0
#: Extra seed word that separates the choice of flickering lamps from the scenery.
_FLICKER_SELECTION_KEY = 0x666C6B


# ----------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class LampConfig:
    """Street lamps along the roads.

    Parameters
    ----------
    spacing_m : float
        Distance between lamps along a road, metres (they alternate sides: a
        staggered arrangement). Urban road lighting puts the poles 3-4 mounting
        heights apart, about 25-40 m for 8-10 m poles (EN 13201 designs; CIE 115);
        the default 35 m at 9 m is 3.9 heights.
    height_m : float
        Height of the luminaire, metres (8-12 m on urban through roads, 4-6 m on
        residential streets).
    intensity_cd : float
        Peak (downward) luminous intensity, cd (a 10 klm LED road luminaire peaks
        at ~3-5 kcd). With the defaults a lamp gives ``I / h^2`` = 37 lux on the road
        below it and, between two lamps (17.5 m along the road each side, beyond
        the inner cone), ``I cos^3(theta) s / h^2`` = 1.1 lux each (``theta`` 63 deg
        off the axis, cone factor ``s`` 0.30): a pool of ~37 lux over a gap of ~2 lux,
        the minimum of the EN 13201-2 pedestrian classes P3-P4 (1-1.5 lux) and a
        uniformity ``E_min / E_avg`` of about 0.2 (poorer than the 0.4 of the
        motorised-traffic classes: pools with dark gaps, as seen from the air).
    inner_angle_rad, outer_angle_rad : float
        Full-intensity and cut-off half-angles of the downward cone, radians
        (defaults 52 and 69 deg: a full cut-off luminaire sends no light above
        90 deg and little above 80 deg; the 69 deg cut-off keeps the pools apart).
    colour : (3,) float
        Colour weights (high-pressure sodium ~ (0.58, 0.34, 0.08); LED ~ white).
    on : bool
        Whether the lamps are lit (the poles are there either way).
    flicker : {"none", "mains", "failing"}
        Flicker of the selected lamps (see :class:`LampFlicker`; the others stay
        steady). "none": steady. "mains": intensity ripple at twice ``mains_hz``.
        "failing": a seeded random on/dim switching (a two-state Markov chain in
        continuous time) with the mains ripple on top while lit. With flicker,
        ``intensity_cd`` is the intensity of a healthy lamp averaged over a ripple
        period.
    mains_hz : {50, 60}
        Supply frequency, Hz; the light ripples at ``2 * mains_hz``.
    modulation_depth : float
        Ripple depth (percent flicker / 100) ``(I_max - I_min) / (I_max + I_min)``
        in [0, 1]: about 0 for a well-driven LED, tens of percent for discharge
        lamps on magnetic ballasts.
    mean_on_s, mean_off_s : float
        Failing lamps: mean durations of the lit and of the dim state, seconds (> 0);
        the long-run lit fraction is ``mean_on_s / (mean_on_s + mean_off_s)``.
    dim_level : float
        Failing lamps: relative intensity in the dim state, in [0, 1) (0: dark).
    flicker_fraction : float
        Fraction of the layout's lamps that flicker, in [0, 1]; which ones is drawn
        with the layout seed (``round(fraction * count)`` lamps).
    flicker_lamps : tuple of int or None
        Explicit indices into :attr:`Layout.lamps` of the flickering lamps instead
        (then ``flicker_fraction`` must stay 1); checked against the lamp count
        when the world is built.
    """

    spacing_m: float = 35.0
    height_m: float = 9.0
    intensity_cd: float = 3000.0
    inner_angle_rad: float = 0.9
    outer_angle_rad: float = 1.2
    colour: tuple[float, float, float] = (0.58, 0.34, 0.08)
    on: bool = True
    flicker: str = "none"
    mains_hz: int = 50
    modulation_depth: float = 0.3
    mean_on_s: float = 1.5
    mean_off_s: float = 0.4
    dim_level: float = 0.0
    flicker_fraction: float = 1.0
    flicker_lamps: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        owner = "LampConfig"
        for name in ("spacing_m", "height_m"):
            check.positive(owner, name, getattr(self, name))
        check.number(owner, "intensity_cd", self.intensity_cd, low=0.0)
        # The SpotLight prototype validates the angles and the colour.
        self.light_at((0.0, 0.0, self.height_m), "LampConfig")
        check.choice(owner, "flicker", self.flicker, FLICKER_MODES)
        if isinstance(self.mains_hz, bool) or self.mains_hz not in MAINS_HZ:
            raise ValueError(f"{owner}.mains_hz must be one of {MAINS_HZ}, got {self.mains_hz!r}")
        object.__setattr__(self, "mains_hz", int(self.mains_hz))
        check.number(owner, "modulation_depth", self.modulation_depth, low=0.0, high=1.0)
        check.positive(owner, "mean_on_s", self.mean_on_s)
        check.positive(owner, "mean_off_s", self.mean_off_s)
        check.number(owner, "dim_level", self.dim_level, low=0.0, high=1.0, high_open=True)
        check.number(owner, "flicker_fraction", self.flicker_fraction, low=0.0, high=1.0)
        if self.flicker_lamps is not None:
            try:
                indices = tuple(self.flicker_lamps)
            except TypeError:
                raise ValueError(f"{owner}.flicker_lamps must be a sequence of lamp indices "
                                 f"or None, got {self.flicker_lamps!r}") from None
            if not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0
                       for i in indices):
                raise ValueError(f"{owner}.flicker_lamps must hold integers >= 0, "
                                 f"got {self.flicker_lamps!r}")
            if len(set(indices)) != len(indices):
                raise ValueError(f"{owner}.flicker_lamps must not repeat a lamp, "
                                 f"got {self.flicker_lamps!r}")
            if self.flicker_fraction != 1.0:
                raise ValueError(f"{owner}.flicker_fraction must stay 1 when flicker_lamps "
                                 f"is given, got {self.flicker_fraction!r}")
            object.__setattr__(self, "flicker_lamps", tuple(int(i) for i in indices))

    def flickering(self, count: int, layout_seed: int) -> tuple[int, ...]:
        """Sorted indices of the flickering lamps among ``count`` lamps (none for "none").

        Raises
        ------
        ValueError
            When an explicit index is not below ``count``.
        """
        if self.flicker == "none" or count == 0:
            return ()
        if self.flicker_lamps is not None:
            bad = [i for i in self.flicker_lamps if i >= count]
            if bad:
                raise ValueError(f"LampConfig.flicker_lamps must index the {count} lamps of "
                                 f"the layout (0..{count - 1}), got {self.flicker_lamps!r}")
            return tuple(sorted(self.flicker_lamps))
        chosen = round(self.flicker_fraction * count)
        rng = np.random.default_rng([int(layout_seed), _FLICKER_SELECTION_KEY])
        return tuple(sorted(int(i) for i in rng.choice(count, chosen, replace=False)))

    def light_at(self, position: object, name: str) -> SpotLight:
        """The downward luminaire light at ``position`` (3,), metres."""
        return SpotLight(position, (0.0, 0.0, -1.0), self.intensity_cd, self.inner_angle_rad,
                         self.outer_angle_rad, self.colour, name)


class LampFlicker:
    """Relative intensity ``f(t)`` of one flickering street lamp (1 for a steady lamp).

    ``f(t) = L(t) * (1 + m cos(2 pi (2 mains_hz) t + phase_rad))`` with ``m`` the
    modulation depth: the mains ripple (a discharge lamp's output follows the
    instantaneous power, twice the supply frequency) has mean 1 over whole ripple
    periods. ``L(t)`` is 1 for flicker "mains"; for "failing" it switches between 1
    (lit) and ``dim_level`` with exponentially distributed dwell times of means
    ``mean_on_s`` and ``mean_off_s`` (a two-state continuous-time Markov chain),
    starting in its stationary distribution at ``start_s``. The switch times are
    drawn from ``rng`` in fixed-size blocks as time advances, so they depend only
    on the generator, never on when or how often the lamp is queried (the render
    rate).

    Parameters
    ----------
    config : LampConfig
        Flicker parameters; ``config.flicker`` must not be "none".
    phase_rad : float
        Ripple phase at ``t = 0``, radians.
    rng : numpy.random.Generator
        Source of the failing process (unused for "mains").
    start_s : float
        Start of the failing process, seconds; :meth:`factor` is defined from there on.
    """

    _BLOCK = 64  # dwell times drawn at a time; even, so the lit/dim pattern repeats per block

    def __init__(self, config: LampConfig, phase_rad: float, rng: np.random.Generator,
                 start_s: float = 0.0) -> None:
        if config.flicker == "none":
            raise ValueError("LampFlicker needs LampConfig.flicker 'mains' or 'failing', "
                             "got 'none'")
        self.depth = config.modulation_depth
        self.omega = 4.0 * math.pi * config.mains_hz
        self.phase_rad = float(phase_rad)
        self.start_s = float(start_s)
        self._rng = rng
        # Segment k spans [edges[k], edges[k + 1]) at level levels[k]; "mains" has one.
        if config.flicker == "failing":
            p_on = config.mean_on_s / (config.mean_on_s + config.mean_off_s)
            order = slice(None) if rng.random() < p_on else slice(None, None, -1)
            self._scale = np.tile((config.mean_on_s, config.mean_off_s)[order], self._BLOCK // 2)
            self._pattern = np.tile((1.0, config.dim_level)[order], self._BLOCK // 2)
            self._edges = np.array([self.start_s])
            self._levels = np.empty(0)
        else:
            self._edges = np.array([self.start_s, math.inf])
            self._levels = np.ones(1)

    def _cover(self, t: float) -> None:
        """Draw dwell times until the switch times reach past ``t``."""
        while self._edges[-1] <= t:
            dwell = self._rng.standard_exponential(self._BLOCK) * self._scale
            self._edges = np.concatenate([self._edges, self._edges[-1] + np.cumsum(dwell)])
            self._levels = np.concatenate([self._levels, self._pattern])

    def _ripple_integral(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Integral of ``1 + m cos(omega t + phase)`` from ``a`` to ``b``, seconds."""
        return (b - a) + self.depth * (np.sin(self.omega * b + self.phase_rad)
                                       - np.sin(self.omega * a + self.phase_rad)) / self.omega

    def factor(self, start_s: float, end_s: float) -> float:
        """Mean of ``f`` over ``[start_s, end_s]`` (analytic), or ``f(end_s)`` when equal.

        Parameters
        ----------
        start_s, end_s : float
            Window, seconds, ``self.start_s <= start_s <= end_s``.

        Raises
        ------
        ValueError
            For a reversed window or one starting before the process.
        """
        if not self.start_s <= start_s <= end_s:
            raise ValueError(f"LampFlicker.factor needs {self.start_s} <= start_s <= end_s, "
                             f"got start_s={start_s!r}, end_s={end_s!r}")
        self._cover(end_s)
        if end_s == start_s:
            k = int(np.searchsorted(self._edges, end_s, side="right")) - 1
            return float(self._levels[k] * (1.0 + self.depth * math.cos(
                self.omega * end_s + self.phase_rad)))
        first = int(np.searchsorted(self._edges, start_s, side="right")) - 1
        last = int(np.searchsorted(self._edges, end_s, side="left"))
        a = np.maximum(self._edges[first:last], start_s)
        b = np.minimum(self._edges[first + 1:last + 1], end_s)
        total = float(np.sum(self._levels[first:last] * self._ripple_integral(a, b)))
        return total / (end_s - start_s)


#: Extra seed word that separates the emissive details (shop signs, LED strips, facade
#: offsets) from the rest of the scenery.
_EMISSIVE_KEY = 0x656D69
#: Colour weights of shop signs (red, blue, green, white, amber) and of LED strips
#: (cool white, blue, magenta, cyan), linear RGB.
SIGN_COLOURS = ((0.8, 0.12, 0.08), (0.1, 0.25, 0.65), (0.1, 0.7, 0.2), (0.33, 0.33, 0.34),
                (0.6, 0.35, 0.05))
STRIP_COLOURS = ((0.3, 0.33, 0.37), (0.08, 0.2, 0.72), (0.55, 0.1, 0.35), (0.1, 0.45, 0.45))
#: Colour weights of lit windows: warm (2700-3000 K lamps) and neutral (4000 K office LED).
WINDOW_COLOURS = ((0.45, 0.34, 0.21), (0.36, 0.34, 0.30))


@dataclass(frozen=True)
class EmissiveConfig:
    """Surfaces that emit light: lit windows, shop signs and LED strips.

    Luminances are per channel for white (a luminance ``L`` in a colour with
    weights ``w`` is ``3 w_c L`` in channel ``c``), in cd/m^2; the night camera adds
    ``k L`` electrons per second (:func:`sim.nightcam.add_emission`). The OpenGL
    renderer draws emission; PyBullet's renderers do not.

    Parameters
    ----------
    window_lit_fraction : float
        Probability that a window is lit, in [0, 1]; windows are drawn independently
        with the layout seed (so the same windows are lit in every episode).
    window_luminance_cd_m2 : float
        Mean luminance of a lit window, >= 0 (a lognormal spread of 0.5 round it).
        An interior at 300-500 lux (EN 12464-1 offices: 500 lux on the desk) on
        surfaces of reflectance ~0.5 has a luminance of ``rho E / pi`` = 50-80 cd/m^2,
        seen through glazing of transmittance ~0.7: 35-55 cd/m^2; homes are dimmer
        (100-200 lux: 10-25 cd/m^2); the default 30 cd/m^2 is between.
    sign_fraction : float
        Probability that a building face looking onto a road has an illuminated shop
        sign above its ground floor, in [0, 1] (urban layouts only).
    sign_luminance_cd_m2 : float
        Luminance of a sign face, >= 0 (the UK Institution of Lighting Professionals'
        PLG05 limits illuminated signs in town centres to 600-1000 cd/m^2, depending
        on their area; 400 cd/m^2 is a typical internally lit sign).
    strip_fraction : float
        Probability that a road-facing face has an LED strip along its roof line,
        in [0, 1] (urban layouts only).
    strip_luminance_cd_m2 : float
        Luminance of an LED strip (LEDs behind a diffuser, of the order of 10^3
        cd/m^2), >= 0.
    """

    window_lit_fraction: float = 0.3
    window_luminance_cd_m2: float = 30.0
    sign_fraction: float = 0.35
    sign_luminance_cd_m2: float = 400.0
    strip_fraction: float = 0.15
    strip_luminance_cd_m2: float = 1500.0

    def __post_init__(self) -> None:
        owner = "EmissiveConfig"
        for name in ("window_lit_fraction", "sign_fraction", "strip_fraction"):
            check.number(owner, name, getattr(self, name), low=0.0, high=1.0)
        for name in ("window_luminance_cd_m2", "sign_luminance_cd_m2", "strip_luminance_cd_m2"):
            check.number(owner, name, getattr(self, name), low=0.0, high=1e6)


LAYOUT_KINDS = ("urban", "rural")


@dataclass(frozen=True)
class LayoutConfig:
    """Static scenery.

    Parameters
    ----------
    kind : {"urban", "rural"}
        A street grid with blocks of buildings, a park and street lamps, or a
        country road with a junction, a few farm buildings, hedgerow trees and groves.
    blocks : (int, int)
        Urban only: blocks east-west and north-south (>= 1 each).
    block_m : float
        Urban only: distance between road centrelines, metres (> road width + 20).
    road_width_m : float
        Carriageway width, metres.
    building_height_m : (2,) float
        Range of building heights, metres.
    trees : int
        Number of trees (urban: park and street trees; rural: hedgerows and groves).
    bridge : bool
        Put a bridge across a road (a deck with two abutments; the road runs under it).
    lamps : LampConfig or None
        Street lamps (None: no lamps at all).
    margin_m : float
        Grass beyond the outermost roads, metres.
    layout_seed : int
        Seed of the scenery (fixed across :meth:`World.reset`).
    emissive : EmissiveConfig or None
        Lit windows, shop signs and LED strips (None: nothing emits).
    """

    kind: str = "urban"
    blocks: tuple[int, int] = (3, 3)
    block_m: float = 70.0
    road_width_m: float = 8.0
    building_height_m: tuple[float, float] = (8.0, 32.0)
    trees: int = 30
    bridge: bool = True
    lamps: LampConfig | None = field(default_factory=LampConfig)
    margin_m: float = 60.0
    layout_seed: int = 0
    emissive: EmissiveConfig | None = field(default_factory=EmissiveConfig)

    def __post_init__(self) -> None:
        owner = "LayoutConfig"
        check.choice(owner, "kind", self.kind, LAYOUT_KINDS)
        if len(self.blocks) != 2:
            raise ValueError(f"{owner}.blocks must be (nx, ny), got {self.blocks!r}")
        for k in self.blocks:
            check.integer(owner, "blocks", k, low=1)
        check.positive(owner, "road_width_m", self.road_width_m)
        check.number(owner, "block_m", self.block_m, low=self.road_width_m + 2 * PAVEMENT_M + 14)
        lo, hi = check.vector(owner, "building_height_m", self.building_height_m, 2, low=2.0)
        if lo > hi:
            raise ValueError(f"{owner}.building_height_m must be (low, high) with low <= high, "
                             f"got {self.building_height_m!r}")
        check.integer(owner, "trees", self.trees)
        check.number(owner, "margin_m", self.margin_m, low=10.0)
        check.integer(owner, "layout_seed", self.layout_seed)
        if self.lamps is not None and not isinstance(self.lamps, LampConfig):
            raise TypeError(f"{owner}.lamps must be a LampConfig or None, got {self.lamps!r}")
        if self.emissive is not None and not isinstance(self.emissive, EmissiveConfig):
            raise TypeError(f"{owner}.emissive must be an EmissiveConfig or None, "
                            f"got {self.emissive!r}")


@dataclass(frozen=True)
class DroneStart:
    """Where the chasing drone starts.

    Parameters
    ----------
    distance_m : float
        Horizontal distance behind the first target (opposite its heading), metres.
    height_m : float
        Height above the target's reference point, metres.
    position : (3,) float or None
        Absolute start position instead (world, metres); then ``yaw_ned`` is used.
    yaw_ned : float
        Heading for an absolute start, radians clockwise from north.
    """

    distance_m: float = 15.0
    height_m: float = 12.0
    position: tuple[float, float, float] | None = None
    yaw_ned: float = 0.0

    def __post_init__(self) -> None:
        owner = "DroneStart"
        check.number(owner, "distance_m", self.distance_m, low=0.0)
        check.positive(owner, "height_m", self.height_m)
        if self.position is not None:
            object.__setattr__(self, "position", check.vector(owner, "position", self.position, 3))
        check.number(owner, "yaw_ned", self.yaw_ned)


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a world (see :mod:`sim.presets` for ready-made ones).

    Parameters
    ----------
    target : TargetSpec
        THE target (index 0 of :attr:`World.targets`).
    distractors : tuple of TargetSpec
        Other moving objects (indices 1.. of :attr:`World.targets`).
    layout : LayoutConfig
        Static scenery.
    ambient : sim.lights.AmbientLight
        Sky / moon ambient light.
    sun : sim.lights.DirectionalLight or None
        Sun or moon as a directional light (None at night without a moon).
    physics_hz : int
        Physics rate, Hz (100-2000).
    quadrotor : QuadrotorParams
        Chasing drone parameters.
    controller : ControllerGains
        Its velocity controller.
    wind : WindConfig
        Wind acting on the drone.
    drone_start : DroneStart
        Where the drone starts on reset.
    drone_spotlight : sim.lights.SpotLight or None
        A light carried by the drone, with ``position`` and ``direction`` in the
        drone's body frame (x forward, y left, z up); None for no spotlight.
    """

    target: TargetSpec
    distractors: tuple[TargetSpec, ...] = ()
    layout: LayoutConfig = field(default_factory=LayoutConfig)
    ambient: AmbientLight = field(default_factory=lambda: AmbientLight(0.05, WHITE))
    sun: DirectionalLight | None = None
    physics_hz: int = 240
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    controller: ControllerGains = field(default_factory=ControllerGains)
    wind: WindConfig = field(default_factory=WindConfig)
    drone_start: DroneStart = field(default_factory=DroneStart)
    drone_spotlight: SpotLight | None = None

    def __post_init__(self) -> None:
        owner = "WorldConfig"
        typed = (
            ("target", TargetSpec), ("layout", LayoutConfig), ("ambient", AmbientLight),
            ("quadrotor", QuadrotorParams), ("controller", ControllerGains),
            ("wind", WindConfig), ("drone_start", DroneStart),
        )
        for name, kind in typed:
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{owner}.{name} must be a {kind.__name__}, "
                                f"got {getattr(self, name)!r}")
        object.__setattr__(self, "distractors", tuple(self.distractors))
        for i, spec in enumerate(self.distractors):
            if not isinstance(spec, TargetSpec):
                raise TypeError(f"{owner}.distractors[{i}] must be a TargetSpec, got {spec!r}")
        if self.sun is not None and not isinstance(self.sun, DirectionalLight):
            raise TypeError(f"{owner}.sun must be a DirectionalLight or None, got {self.sun!r}")
        if self.drone_spotlight is not None and not isinstance(self.drone_spotlight, SpotLight):
            raise TypeError(f"{owner}.drone_spotlight must be a SpotLight or None, "
                            f"got {self.drone_spotlight!r}")
        check.integer(owner, "physics_hz", self.physics_hz, low=100)
        if self.physics_hz > 2000:
            raise ValueError(f"{owner}.physics_hz must be an integer in [100, 2000], "
                             f"got {self.physics_hz!r}")


# ----------------------------------------------------------------------------- layout (data)


@dataclass(frozen=True)
class Box:
    """A named axis-aligned solid box: centre and half sizes (3,) each, metres."""

    name: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    style: int = 0

    def obstacle(self) -> Obstacle:
        """The box as an :class:`Obstacle`."""
        c, h = np.asarray(self.centre), np.asarray(self.half)
        return Obstacle(self.name, tuple(c - h), tuple(c + h))


@dataclass(frozen=True)
class Tree:
    """A tree: trunk cylinder from ``base`` up ``trunk_m``, ellipsoidal crown above it."""

    name: str
    base: tuple[float, float, float]
    trunk_m: float
    trunk_radius_m: float
    crown_radius_m: float
    crown_height_m: float

    @property
    def crown_centre(self) -> np.ndarray:
        """Centre of the crown ellipsoid (3,), metres."""
        return np.asarray(self.base) + np.array([0.0, 0.0, self.trunk_m + self.crown_height_m])

    def obstacles(self) -> list[Obstacle]:
        """Trunk and crown bounds."""
        b = np.asarray(self.base)
        r = self.trunk_radius_m
        c = self.crown_centre
        crown = np.array([self.crown_radius_m, self.crown_radius_m, self.crown_height_m])
        return [
            Obstacle(f"{self.name} trunk", (b[0] - r, b[1] - r, b[2]),
                     (b[0] + r, b[1] + r, b[2] + self.trunk_m)),
            Obstacle(f"{self.name} crown", tuple(c - crown), tuple(c + crown)),
        ]


@dataclass(frozen=True)
class StreetLamp:
    """A lamp post at ``base`` with an arm reaching ``arm`` (2,) metres to the luminaire."""

    name: str
    base: tuple[float, float, float]
    arm: tuple[float, float]
    height_m: float

    @property
    def head(self) -> np.ndarray:
        """Luminaire position (3,), metres (just below the lamp head)."""
        return np.asarray(self.base) + np.array([self.arm[0], self.arm[1], self.height_m - 0.15])

    def obstacles(self) -> list[Obstacle]:
        """Pole bounds (the thin arm is not an obstacle)."""
        b = np.asarray(self.base)
        return [Obstacle(f"{self.name} pole", (b[0] - 0.1, b[1] - 0.1, b[2]),
                         (b[0] + 0.1, b[1] + 0.1, b[2] + self.height_m))]


@dataclass(frozen=True)
class Layout:
    """The static scenery of a world as data (no PyBullet)."""

    graph: RoadGraph
    half_extent_m: float
    buildings: tuple[Box, ...]
    bridge: tuple[Box, ...]
    trees: tuple[Tree, ...]
    lamps: tuple[StreetLamp, ...]
    pavement_m: float

    def obstacles(self) -> list[Obstacle]:
        """Every solid static object as a named box."""
        out = [b.obstacle() for b in (*self.buildings, *self.bridge)]
        for tree in self.trees:
            out.extend(tree.obstacles())
        for lamp in self.lamps:
            out.extend(lamp.obstacles())
        return out


def _clear_of(boxes: list[Box], centre: np.ndarray, half: np.ndarray, margin: float) -> bool:
    found = assets.ObstacleSet([b.obstacle() for b in boxes])
    return found.overlapping(centre - half, centre + half, margin).size == 0


def _bridge_boxes(centre_xy: np.ndarray, along: np.ndarray, road_width: float,
                  clearance: float = 5.5) -> tuple[Box, ...]:
    """Deck across a road running along ``along`` (a unit axis vector) at ``centre_xy``."""
    across = np.array([abs(along[1]), abs(along[0])])
    span = road_width / 2 + PAVEMENT_M + 2.0
    deck_half = 3.0 * np.abs(along) + (span + 2.0) * across
    deck = Box("bridge deck", (*centre_xy, clearance + 0.5), (*deck_half, 0.5))
    parts = [deck]
    for side in (1.0, -1.0):
        c = centre_xy + side * (span + 1.0) * across
        half = 3.0 * np.abs(along) + 1.0 * across
        name = f"bridge abutment {'north/east' if side > 0 else 'south/west'}"
        parts.append(Box(name, (*c, clearance / 2), (*half, clearance / 2)))
    return tuple(parts)


def _lamps_along(graph: RoadGraph, cfg: LampConfig, blocked: list[Box],
                 setback: float) -> list[StreetLamp]:
    lamps: list[StreetLamp] = []
    offset = graph.width_m / 2 + 0.6
    for a, b in graph.edges:
        pa, pb = graph.nodes[a], graph.nodes[b]
        length = float(np.linalg.norm(pb - pa))
        d = (pb - pa) / length
        right = np.array([d[1], -d[0]])
        n = int((length - 2 * setback) // cfg.spacing_m) + 1
        for k in range(n):
            s = setback + (length - 2 * setback - (n - 1) * cfg.spacing_m) / 2 + k * cfg.spacing_m
            side = 1.0 if (k + a) % 2 == 0 else -1.0
            base = pa + s * d + side * offset * right
            if not _clear_of(blocked, np.array([*base, 3.0]), np.array([0.5, 0.5, 3.0]), 4.0):
                continue
            arm = -side * 1.5 * right
            lamps.append(StreetLamp(f"lamp {len(lamps)}", (*base, 0.0), tuple(arm),
                                    cfg.height_m))
    return lamps


def _random_tree(rng: np.random.Generator, name: str, xy: np.ndarray) -> Tree:
    trunk = float(rng.uniform(2.0, 3.5))
    return Tree(name, (float(xy[0]), float(xy[1]), 0.0), trunk, float(rng.uniform(0.15, 0.25)),
                float(rng.uniform(1.6, 2.6)), float(rng.uniform(2.0, 3.0)))


def _place_trees(rng: np.random.Generator, count: int, sample, graph: RoadGraph,
                 boxes: list[Box], trees: list[Tree], road_clear: float) -> None:
    """Add up to ``count`` trees at points drawn by ``sample()`` clear of roads, boxes, trees."""
    for _ in range(count * 30):
        if count <= 0:
            return
        xy = sample()
        if graph.distance_to_centreline(xy)[0] < road_clear:
            continue
        if not _clear_of(boxes, np.array([*xy, 3.0]), np.array([2.7, 2.7, 3.0]), 0.5):
            continue
        if any(np.hypot(*(xy - np.asarray(t.base[:2]))) < 5.0 for t in trees):
            continue
        trees.append(_random_tree(rng, f"tree {len(trees)}", xy))
        count -= 1


def build_layout(config: LayoutConfig) -> Layout:
    """Generate the static scenery for ``config`` (deterministic in ``config.layout_seed``)."""
    rng = np.random.default_rng(config.layout_seed)
    if config.kind == "urban":
        return _urban_layout(config, rng)
    return _rural_layout(config, rng)


def _urban_layout(config: LayoutConfig, rng: np.random.Generator) -> Layout:
    nx, ny = config.blocks
    w = config.road_width_m
    graph = RoadGraph.grid(nx, ny, config.block_m, w)
    half_extent = max(nx, ny) * config.block_m / 2 + config.margin_m
    cells = [(i, j) for i in range(nx) for j in range(ny)]
    park = cells[int(rng.integers(len(cells)))]
    bridge: tuple[Box, ...] = ()
    if config.bridge:
        inner = [e for e in graph.edges
                 if all(graph.degree(n) == 4 for n in e)] or list(graph.edges)
        edge = inner[int(rng.integers(len(inner)))]
        pa, pb = graph.nodes[edge[0]], graph.nodes[edge[1]]
        bridge = _bridge_boxes((pa + pb) / 2, (pb - pa) / np.linalg.norm(pb - pa), w)
    lot_half = config.block_m / 2 - w / 2 - PAVEMENT_M - 1.0
    buildings: list[Box] = []
    lo_h, hi_h = config.building_height_m
    for i, j in cells:
        if (i, j) == park:
            continue
        centre = (np.array([i + 0.5, j + 0.5]) - np.array([nx, ny]) / 2) * config.block_m
        splits = (2, 2) if rng.random() < 0.6 else (1, 2) if rng.random() < 0.5 else (2, 1)
        sub = 2 * lot_half / np.array(splits)
        for a in range(splits[0]):
            for b in range(splits[1]):
                c = centre - lot_half + sub * (np.array([a, b]) + 0.5)
                half_xy = sub / 2 - rng.uniform(0.5, 2.5, 2)
                height = float(rng.uniform(lo_h, hi_h))
                box_c, box_h = np.array([*c, height / 2]), np.array([*half_xy, height / 2])
                if not _clear_of(list(bridge), box_c, box_h, 1.0):
                    continue
                buildings.append(Box(f"building {len(buildings)}", tuple(box_c), tuple(box_h),
                                     int(rng.integers(len(FACADE_WALLS)))))
    solid = buildings + list(bridge)
    lamps = [] if config.lamps is None else _lamps_along(graph, config.lamps, list(bridge), w)
    trees: list[Tree] = []
    park_centre = (np.array(park) + 0.5 - np.array([nx, ny]) / 2) * config.block_m
    n_park = config.trees * 2 // 3
    _place_trees(rng, n_park, lambda: park_centre + rng.uniform(-lot_half, lot_half, 2), graph,
                 solid, trees, w / 2 + PAVEMENT_M + 1.5)
    lamp_boxes = [Box(o.name, tuple((np.asarray(o.lower) + o.upper) / 2),
                      tuple((np.asarray(o.upper) - o.lower) / 2))
                  for lamp in lamps for o in lamp.obstacles()]

    def street_point() -> np.ndarray:
        a, b = graph.edges[int(rng.integers(len(graph.edges)))]
        pa, pb = graph.nodes[a], graph.nodes[b]
        d = (pb - pa) / np.linalg.norm(pb - pa)
        side = 1.0 if rng.random() < 0.5 else -1.0
        return pa + rng.uniform(0.15, 0.85) * (pb - pa) + side * (
            w / 2 + PAVEMENT_M - 0.5) * np.array([d[1], -d[0]])

    _place_trees(rng, config.trees - len(trees), street_point, graph, solid + lamp_boxes, trees,
                 w / 2 + PAVEMENT_M - 0.6)
    return Layout(graph, half_extent, tuple(buildings), bridge, tuple(trees), tuple(lamps),
                  PAVEMENT_M)


def _rural_layout(config: LayoutConfig, rng: np.random.Generator) -> Layout:
    w = config.road_width_m
    nodes = np.array([
        [-180.0, 0.0], [-120.0, 0.0], [-60.0, 0.0], [0.0, 0.0], [60.0, 0.0], [120.0, 18.0],
        [180.0, 50.0],                       # main road, bending north-east
        [60.0, 70.0], [85.0, 130.0],          # side road north from the junction at node 4
        [-65.0, -70.0], [-90.0, -140.0],     # farm track south from node 2
    ])
    edges = ((0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (4, 7), (7, 8), (2, 9), (9, 10))
    graph = RoadGraph(nodes, edges, w)
    half_extent = 180.0 + config.margin_m
    bridge = _bridge_boxes(np.array([-30.0, 0.0]), np.array([1.0, 0.0]), w) if config.bridge \
        else ()
    buildings: list[Box] = []
    lo_h, hi_h = config.building_height_m
    farm_sites = ([20.0, 22.0], [32.0, 30.0], [-100.0, -25.0], [95.0, 60.0], [-40.0, -80.0])
    for site in farm_sites:
        half_xy = rng.uniform(4.0, 9.0, 2)
        height = float(rng.uniform(lo_h, min(hi_h, lo_h + 6.0)))
        c = np.array([*site, height / 2])
        h = np.array([*half_xy, height / 2])
        if graph.distance_to_centreline(site)[0] > w / 2 + max(half_xy) * 1.5 + 2.0 and _clear_of(
                buildings + list(bridge), c, h, 3.0):
            buildings.append(Box(f"building {len(buildings)}", tuple(c), tuple(h),
                                 int(rng.integers(len(FACADE_WALLS)))))
    solid = buildings + list(bridge)
    lamps = [] if config.lamps is None else _lamps_along(graph, config.lamps, list(bridge), w)
    trees: list[Tree] = []
    hedge = config.trees // 2

    def hedge_point() -> np.ndarray:
        a, b = graph.edges[int(rng.integers(len(graph.edges)))]
        pa, pb = graph.nodes[a], graph.nodes[b]
        d = (pb - pa) / np.linalg.norm(pb - pa)
        side = 1.0 if rng.random() < 0.5 else -1.0
        return pa + rng.uniform(0.05, 0.95) * (pb - pa) + side * rng.uniform(
            w / 2 + 3.0, w / 2 + 6.0) * np.array([d[1], -d[0]])

    _place_trees(rng, hedge, hedge_point, graph, solid, trees, w / 2 + 2.5)
    groves = rng.uniform(-140.0, 140.0, (3, 2))

    def grove_point() -> np.ndarray:
        return groves[int(rng.integers(len(groves)))] + rng.normal(0.0, 15.0, 2)

    _place_trees(rng, config.trees - len(trees), grove_point, graph, solid, trees, w / 2 + 3.0)
    return Layout(graph, half_extent, tuple(buildings), tuple(bridge), tuple(trees), tuple(lamps),
                  0.0)


# ----------------------------------------------------------------------------- meshes


def _road_meshes(layout: Layout) -> tuple[Mesh, Mesh]:
    """Road surface mesh (road texture) and pavement mesh (palette UV set by the caller)."""
    graph = layout.graph
    w = graph.width_m
    strips = []
    for a, b in graph.edges:
        strips.append(assets.strip_mesh(graph.nodes[a], graph.nodes[b], w, ROAD_Z, 10.0, 12.0))
    plain_u = 0.25  # a column of the road texture without markings
    octagon = np.array([[math.cos(t), math.sin(t)] for t in np.arange(8) * math.pi / 4 +
                        math.pi / 8]) * (w / 2) / math.cos(math.pi / 8)
    for node in range(len(graph.nodes)):
        c = graph.nodes[node]
        ring = np.column_stack([c + octagon, np.full(8, JUNCTION_Z)])
        verts = np.vstack([[*c, JUNCTION_Z], ring])
        uvs = np.column_stack([plain_u + 0.04 * (verts[:, 0] - c[0]) / w,
                               (verts[:, 1] - c[1]) / 12.0])
        k = np.arange(8)
        tris = np.column_stack([np.zeros(8, int), k + 1, (k + 1) % 8 + 1])
        strips.append(Mesh(verts, np.tile([0.0, 0.0, 1.0], (9, 1)), uvs, tris))
    road = Mesh.concat(strips)
    pavements = []
    if layout.pavement_m > 0:
        pw = w + 2 * layout.pavement_m
        for a, b in graph.edges:
            pa, pb = graph.nodes[a], graph.nodes[b]
            d = (pb - pa) / np.linalg.norm(pb - pa)
            pavements.append(assets.strip_mesh(pa - d * pw / 2, pb + d * pw / 2, pw, PAVEMENT_Z,
                                               10.0, 10.0))
    pavement = Mesh.concat(pavements) if pavements else None
    return road, pavement


def _facade_mesh(box: Box, rng: np.random.Generator) -> Mesh:
    """A building's box with facade UVs, shifted by a random whole number of bays.

    The shift (drawn from ``rng``) gives each building another part of the lit-window
    pattern of its facade texture; whole bays keep the windows aligned with the floors.
    """
    bays = np.asarray(assets.FACADE_BAYS)
    block = (FACADE_TILE_M[0] * bays[0], FACADE_TILE_M[1] * bays[1])
    mesh = assets.box_mesh(box.half, tile_m=block, top_uv=assets.FACADE_WALL_UV)
    shift = rng.integers(bays) / bays
    return Mesh(mesh.vertices + np.asarray(box.centre), mesh.normals, mesh.uvs + shift,
                mesh.indices)


def _road_faces(layout: Layout, box: Box, reach_m: float) -> list[tuple[np.ndarray, np.ndarray,
                                                                        float]]:
    """Side faces of ``box`` whose centre is within ``reach_m`` of a road centreline.

    Returns (face centre (2,), outward unit normal (2,), face half-width) per face.
    """
    c, h = np.asarray(box.centre[:2]), np.asarray(box.half[:2])
    faces = []
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            normal = np.zeros(2)
            normal[axis] = sign
            centre = c + normal * h[axis]
            if layout.graph.distance_to_centreline(centre)[0] <= reach_m:
                faces.append((centre, normal, float(h[1 - axis])))
    return faces


def _sign_meshes(layout: Layout, palette: assets.Palette, config: EmissiveConfig,
                 rng: np.random.Generator) -> list[Mesh]:
    """Illuminated shop signs above the ground floor and LED strips along the roof line.

    Each face of a building looking onto a road (its centre within the carriageway,
    pavement and 4 m of the road centreline) gets a sign with probability
    ``config.sign_fraction`` (0.9 m tall, 2.5-6 m wide, its bottom 3.0 m above the
    pavement, 6 cm proud of the wall) and a 0.12 m strip 0.4 m below the roof with
    probability ``config.strip_fraction``; colours from :data:`SIGN_COLOURS` and
    :data:`STRIP_COLOURS`, emitting as :class:`EmissiveConfig` says.
    """
    reach = layout.graph.width_m / 2 + layout.pavement_m + 4.0
    parts: list[Mesh] = []
    for box in layout.buildings:
        top = box.centre[2] + box.half[2]
        for centre, normal, half_width in _road_faces(layout, box, reach):
            yaw = math.atan2(normal[1], normal[0])
            along = np.array([-normal[1], normal[0]])
            if rng.random() < config.sign_fraction and half_width > 1.5:
                colour = np.asarray(SIGN_COLOURS[int(rng.integers(len(SIGN_COLOURS)))])
                width = float(rng.uniform(2.5, min(6.0, 2 * half_width - 0.5)))
                slide = float(rng.uniform(-1.0, 1.0)) * (half_width - width / 2 - 0.25)
                glow = tuple(3.0 * colour / colour.sum() * config.sign_luminance_cd_m2)
                xy = centre + 0.06 * normal + slide * along
                parts.append(assets.box_mesh((0.04, width / 2, 0.45), palette.uv(
                    0.6 * colour, glow)).transformed((*xy, 3.45), assets.rotation_z(yaw)))
            if rng.random() < config.strip_fraction:
                colour = np.asarray(STRIP_COLOURS[int(rng.integers(len(STRIP_COLOURS)))])
                glow = tuple(3.0 * colour / colour.sum() * config.strip_luminance_cd_m2)
                xy = centre + 0.04 * normal
                parts.append(assets.box_mesh((0.025, half_width, 0.06), palette.uv(
                    0.6 * colour, glow)).transformed((*xy, top - 0.4), assets.rotation_z(yaw)))
    return parts


def _props_mesh(layout: Layout, palette: assets.Palette, pavement: Mesh | None) -> Mesh:
    """Trees, lamp posts, the bridge and pavements, coloured from the palette."""
    parts = []
    bark, leaves = palette.uv(BARK), palette.uv(FOLIAGE)
    pole, lens, concrete = palette.uv(POLE), palette.uv(LAMP_LENS), palette.uv(CONCRETE)
    for tree in layout.trees:
        parts.append(assets.cylinder_mesh(tree.trunk_radius_m, tree.trunk_m + 0.5, bark, 6)
                     .transformed(tree.base))
        radii = (tree.crown_radius_m, tree.crown_radius_m, tree.crown_height_m)
        parts.append(assets.ellipsoid_mesh(radii, leaves, 5, 9).transformed(tree.crown_centre))
    for lamp in layout.lamps:
        parts.append(assets.cylinder_mesh(0.09, lamp.height_m, pole, 6, top_radius=0.06)
                     .transformed(lamp.base))
        arm = np.asarray(lamp.arm)
        length = float(np.linalg.norm(arm))
        mid = np.asarray(lamp.base) + np.array([arm[0] / 2, arm[1] / 2, lamp.height_m])
        yaw = math.atan2(arm[1], arm[0])
        parts.append(assets.box_mesh((length / 2, 0.04, 0.04), pole)
                     .transformed(mid, assets.rotation_z(yaw)))
        head = lamp.head + np.array([0.0, 0.0, 0.1])
        parts.append(assets.box_mesh((0.35, 0.18, 0.08), pole)
                     .transformed(head, assets.rotation_z(yaw)))
        parts.append(assets.box_mesh((0.3, 0.14, 0.01), lens)
                     .transformed(head - np.array([0.0, 0.0, 0.085]), assets.rotation_z(yaw)))
    for box in layout.bridge:
        parts.append(assets.box_mesh(box.half, concrete).transformed(box.centre))
    if pavement is not None:
        flat = palette.uv(PAVEMENT_ALBEDO)
        parts.append(Mesh(pavement.vertices, pavement.normals,
                          np.tile(flat, (len(pavement.vertices), 1)), pavement.indices))
    return Mesh.concat(parts)


def _static_collision(client: int, layout: Layout) -> int:
    """One compound static body with the buildings, bridge, trunks, crowns and poles."""
    types, half, radii, lengths, frames = [], [], [], [], []

    def add(shape, position, half_extents=(0.0, 0.0, 0.0), radius=0.0, length=0.0):
        types.append(shape)
        half.append(list(half_extents))
        radii.append(radius)
        lengths.append(length)
        frames.append(list(position))

    for box in (*layout.buildings, *layout.bridge):
        add(p.GEOM_BOX, box.centre, half_extents=box.half)
    for tree in layout.trees:
        b = np.asarray(tree.base)
        add(p.GEOM_CYLINDER, b + np.array([0.0, 0.0, tree.trunk_m / 2]), radius=tree.trunk_radius_m,
            length=tree.trunk_m)
        add(p.GEOM_SPHERE, tree.crown_centre, radius=tree.crown_radius_m)
    for lamp in layout.lamps:
        add(p.GEOM_CYLINDER, np.asarray(lamp.base) + np.array([0.0, 0.0, lamp.height_m / 2]),
            radius=0.09,
            length=lamp.height_m)
    if not types:
        return -1
    shape = p.createCollisionShapeArray(types, radii=radii, halfExtents=half, lengths=lengths,
                                        collisionFramePositions=frames, physicsClientId=client)
    return p.createMultiBody(0.0, shape, assets.hidden_visual(client), physicsClientId=client)


# ----------------------------------------------------------------------------- the world


def _seed_sequence(seed: object) -> np.random.SeedSequence:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"World seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence(int(seed))


class World:
    """The night world: one PyBullet DIRECT client, reset without rebuilding it.

    Parameters
    ----------
    config : WorldConfig
        What the world contains.
    seed : int
        Seed of the first episode (targets' routes and starts, wind gusts); >= 0.
    egl : bool
        Load PyBullet's EGL renderer plugin into the client before any body is made
        (EGL only draws bodies created after it loads); see :attr:`egl_plugin`.

    Attributes
    ----------
    client : int
        The PyBullet client id (DIRECT).
    physics_hz : int
        Physics steps per second; ``dt = 1 / physics_hz``.
    time_s : float
        Time since the last reset, seconds.
    drone : sim.quadrotor.Quadrotor
        The chasing drone.
    targets : list of sim.targets.Target
        ``targets[0]`` is THE target, the rest are distractors.
    layout : Layout
        The static scenery as data.
    ambient : sim.lights.AmbientLight
        Ambient sky light.
    sun : sim.lights.DirectionalLight or None
        Directional light, if any.
    egl_plugin : int or None
        Id of the loaded EGL plugin, None when not asked for or when it failed to load
        (then only TinyRenderer is available).
    assets : sim.assets.AssetRegistry
        Meshes and texture images of the bodies' visual shapes (for the OpenGL
        renderer, :mod:`sim.glrender`).
    static_body_ids : tuple of int
        Visual bodies of the scenery (ground, roads, buildings, props): the ids that
        static pixels carry in a segmentation render. Collision-only bodies never
        appear in renders.

    Raises
    ------
    ValueError
        For a target or the drone spawned inside an obstacle (naming both and the
        position), an invalid seed, or a motion the layout cannot host.
    """

    def __init__(self, config: WorldConfig, seed: int = 0, egl: bool = False) -> None:
        if not isinstance(config, WorldConfig):
            raise TypeError(f"config must be a WorldConfig, got {type(config).__name__}")
        self._episodes = _seed_sequence(seed)
        self.config = config
        self.physics_hz = config.physics_hz
        self.dt = 1.0 / config.physics_hz
        self.ambient = config.ambient
        self.sun = config.sun
        self.layout = build_layout(config.layout)
        self._obstacles = assets.ObstacleSet(self.layout.obstacles())
        self.client = p.connect(p.DIRECT)
        try:
            self.egl_plugin = load_egl(self.client) if egl else None
            self._build()
            self.reset(seed)
        except BaseException:
            p.disconnect(self.client)
            raise

    # -- construction

    def _build(self) -> None:
        cid = self.client
        p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        cfg, layout = self.config, self.layout
        self._check_motions()
        rng = np.random.default_rng(cfg.layout.layout_seed)
        half = layout.half_extent_m
        ground = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        p.createMultiBody(0.0, ground, assets.hidden_visual(cid), physicsClientId=cid)
        _static_collision(cid, layout)
        road, pavement = _road_meshes(layout)
        bodies: list[int] = []
        with tempfile.TemporaryDirectory(prefix="adtrack-sim-") as tmp:
            build = assets.AssetBuilder(cid, Path(tmp))
            glow = cfg.layout.emissive
            detail = np.random.default_rng([cfg.layout.layout_seed, _EMISSIVE_KEY])
            props = _props_mesh(layout, build.palette, pavement)
            if glow is not None and cfg.layout.kind == "urban":
                props = Mesh.concat([props, *_sign_meshes(layout, build.palette, glow, detail)])
            self.drone = Quadrotor(cid, cfg.quadrotor, cfg.controller, self.dt, build)
            self.targets = [
                Target(cid, spec, build_mover(spec.motion, layout.graph,
                                              self._obstacles.obstacles, JUNCTION_Z), build)
                for spec in (cfg.target, *cfg.distractors)
            ]
            grass = assets.grid_mesh(-half, -half, half, half, 0.0, 10.0, (6.0, 6.0))
            grass_texture = build.texture("grass", assets.grass_texture(rng))
            bodies.append(build.static_body(grass, grass_texture, "grass"))
            road_texture = build.texture("road", assets.road_texture(rng))
            bodies.append(build.static_body(road, road_texture, "road"))
            for style, wall in enumerate(FACADE_WALLS):
                boxes = [b for b in layout.buildings if b.style == style]
                if not boxes:
                    continue
                mesh = Mesh.concat([_facade_mesh(b, detail) for b in boxes])
                textures = assets.facade_textures(
                    rng, wall, glow.window_lit_fraction if glow else 0.0,
                    glow.window_luminance_cd_m2 if glow else 0.0, WINDOW_COLOURS)
                emits = glow is not None and bool(textures.emission.any())
                facade = build.texture(f"facade{style}", textures.albedo,
                                       textures.emission if emits else None)
                bodies.append(build.static_body(mesh, facade, f"buildings{style}"))
            palette = build.palette_texture()
            bodies.append(build.static_body(props, palette, "props"))
            for body in (self.drone.body_id, *[t.body_id for t in self.targets]):
                build.apply_texture(body, palette)
        self.static_body_ids = tuple(bodies)
        self.assets = build.registry
        self.wind = WindModel(cfg.wind, self.dt, np.random.default_rng(0))
        lamps = cfg.layout.lamps
        self._lamp_lights = tuple(
            lamps.light_at(lamp.head, lamp.name) for lamp in layout.lamps
        ) if lamps is not None and lamps.on else ()
        flickering = lamps.flickering(len(layout.lamps), cfg.layout.layout_seed) \
            if lamps is not None else ()
        self._flickering = flickering if self._lamp_lights else ()
        self._flicker: tuple[LampFlicker, ...] = ()

    def _check_motions(self) -> None:
        """Reject waypoint paths that start in or pass through an obstacle.

        The target's box (its horizontal half-diagonal all round, since the heading
        varies) is checked every metre along the path. Other motions are checked
        where they spawn, on every reset.
        """
        for spec in (self.config.target, *self.config.distractors):
            motion = spec.motion
            if not isinstance(motion, WaypointMotion):
                continue
            half = np.asarray(HALF_EXTENTS[spec.kind])
            radius = np.array([math.hypot(half[0], half[1])] * 2 + [half[2]])
            lift = np.array([0.0, 0.0, half[2] if spec.kind in GROUND_KINDS else 0.0])
            pts = np.asarray(motion.waypoints)
            self._check_free(spec, pts[0] + lift, half, "spawned inside")
            if motion.loop:
                pts = np.vstack([pts, pts[:1]])
            for a, b in itertools.pairwise(pts):
                n = max(2, math.ceil(np.linalg.norm(b - a)) + 1)
                for point in np.linspace(a, b, n):
                    self._check_free(spec, point + lift, radius, "has a waypoint path through")

    def _check_free(self, spec: TargetSpec, centre: np.ndarray, half: np.ndarray,
                    verb: str) -> None:
        obstacle = self._obstacles.first_overlap(centre - half, centre + half)
        if obstacle is not None:
            raise ValueError(
                f"target {spec.name!r} ({spec.kind}) {verb} {obstacle.name} at position "
                f"{_fmt(centre)} m; {obstacle.name} spans {_fmt(obstacle.lower)} to "
                f"{_fmt(obstacle.upper)} m"
            )

    # -- episode

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode without rebuilding the client.

        Parameters
        ----------
        seed : int or None
            New episode seed; None continues the sequence of episodes from the last
            seed (so a fixed first seed gives a fixed sequence of episodes).

        Raises
        ------
        ValueError
            When a target or the drone would start inside an obstacle.
        """
        if seed is not None:
            self._episodes = _seed_sequence(seed)
        episode = self._episodes.spawn(1)[0]
        wind_seq, *target_seqs = episode.spawn(1 + len(self.targets))
        self.time_s = 0.0
        self.wind.reset(np.random.default_rng(wind_seq))
        self._reset_flicker(episode.spawn(1)[0])
        placed: list[tuple[np.ndarray, np.ndarray]] = []
        for target, seq in zip(self.targets, target_seqs, strict=True):
            rng = np.random.default_rng(seq)
            for _ in range(20):
                target.reset(rng)
                lo, hi = target.aabb()
                if not any(np.all(lo < h + 2.0) and np.all(hi > low - 2.0) for low, h in placed):
                    break
            self._check_spawn(target)
            placed.append(target.aabb())
        self._place_drone()

    def _reset_flicker(self, seq: np.random.SeedSequence) -> None:
        """New flicker processes for the episode (a child of the episode seed).

        The mains phase is drawn once per episode; lamp ``i`` is on supply phase
        ``i mod 3`` (0, 120, 240 degrees), so its light ripple (twice the supply
        frequency) is shifted by twice that.
        """
        if not self._flickering:
            return
        lamps = self.config.layout.lamps
        assert lamps is not None
        mains_phase = float(np.random.default_rng(seq).uniform(0.0, 2.0 * math.pi))
        self._flicker = tuple(
            LampFlicker(lamps, mains_phase + 4.0 * math.pi * (i % 3) / 3.0,
                        np.random.default_rng(child), -FLICKER_PRE_ROLL_S)
            for i, child in zip(self._flickering, seq.spawn(len(self._flickering)), strict=True)
        )

    def _check_spawn(self, target: Target) -> None:
        obstacle = self._obstacles.first_overlap(*target.aabb())
        if obstacle is not None:
            raise ValueError(
                f"target {target.name!r} ({target.kind}) spawned inside {obstacle.name} at "
                f"position {_fmt(target.position)} m; {obstacle.name} spans "
                f"{_fmt(obstacle.lower)} to {_fmt(obstacle.upper)} m"
            )

    def _place_drone(self) -> None:
        start = self.config.drone_start
        if start.position is not None:
            position = np.asarray(start.position)
            yaw_ned = start.yaw_ned
        else:
            target = self.targets[0]
            heading = np.array([math.cos(target.yaw), math.sin(target.yaw), 0.0])
            ref = target.state.position
            position = ref - start.distance_m * heading + np.array([0.0, 0.0, start.height_m])
            yaw_ned = math.pi / 2 - target.yaw
        half = np.asarray(self.config.quadrotor.half_extents_m)
        obstacle = self._obstacles.first_overlap(position - half, position + half)
        if obstacle is not None:
            raise ValueError(
                f"drone start at position {_fmt(position)} m is inside {obstacle.name} (spans "
                f"{_fmt(obstacle.lower)} to {_fmt(obstacle.upper)} m); change "
                f"WorldConfig.drone_start"
            )
        if position[2] - half[2] <= 0.0:
            raise ValueError(f"drone start at height {position[2]:.2f} m is below ground; "
                             f"change WorldConfig.drone_start")
        self.drone.reset(position, yaw_ned)

    def step(self) -> None:
        """Advance one physics step: targets, wind, rotors and controller, then PyBullet."""
        chaser, _ = p.getBasePositionAndOrientation(self.drone.body_id, physicsClientId=self.client)
        chaser = np.asarray(chaser)
        for target in self.targets:
            target.step(self.dt, chaser)
        self.drone.apply_forces(self.wind.step())
        p.stepSimulation(physicsClientId=self.client)
        self.time_s += self.dt

    # -- queries

    def lights(self, exposure_s: float = 0.0) -> list[PointLight | SpotLight]:
        """All local light sources now: street lamps, target lights, the drone spotlight.

        Parameters
        ----------
        exposure_s : float
            Length of the camera exposure ending now, seconds, in
            ``[0, FLICKER_PRE_ROLL_S]``. Flickering lamps (:attr:`LampConfig.flicker`)
            get their mean intensity over ``[time_s - exposure_s, time_s]`` (what a
            sensor integrating over the exposure sees; computed analytically); 0
            samples them at ``time_s``. Steady lights do not depend on it.

        Returns
        -------
        list of PointLight or SpotLight
            Street lamps in :attr:`Layout.lamps` order (when lit), then every
            target's lights, then the drone spotlight (world frame).
        """
        check.number("World.lights", "exposure_s", exposure_s, low=0.0,
                     high=FLICKER_PRE_ROLL_S)
        out: list[PointLight | SpotLight] = list(self._lamp_lights)
        for i, flicker in zip(self._flickering, self._flicker, strict=True):
            lamp = out[i]
            out[i] = replace(lamp, intensity_cd=lamp.intensity_cd * flicker.factor(
                self.time_s - exposure_s, self.time_s))
        for target in self.targets:
            out.extend(target.lights())
        spot = self.config.drone_spotlight
        if spot is not None:
            pos, quat = p.getBasePositionAndOrientation(self.drone.body_id,
                                                        physicsClientId=self.client)
            rot = rotation_from_quaternion(quat)
            out.append(spot.moved(tuple(np.asarray(pos) + rot @ np.asarray(spot.position)),
                                  tuple(rot @ np.asarray(spot.direction))))
        return out

    def body_ids_of_target(self, index: int) -> tuple[int, ...]:
        """PyBullet body ids whose segmentation pixels belong to target ``index``."""
        if not 0 <= index < len(self.targets):
            raise IndexError(f"target index must be in [0, {len(self.targets)}), got {index!r}")
        return (self.targets[index].body_id,)

    def static_aabbs(self) -> list[Obstacle]:
        """Named bounds of every static solid (buildings, bridge, trees, lamp poles)."""
        return list(self._obstacles.obstacles)

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fmt(v: object) -> str:
    x, y, z = v  # type: ignore[misc]
    return f"({x:.2f}, {y:.2f}, {z:.2f})"
