"""Street-lamp settings and the flicker of failing or mains-driven lamps.

:class:`LampConfig` sets how the street lamps along the roads are spaced, mounted and lit
(placed by :func:`sim.layout.build_layout`); :class:`LampFlicker` is the relative intensity
of one flickering lamp over time, which :meth:`sim.world.World.lights` applies per exposure.
Units: metres, seconds, candela, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidValue
from sim import validation as check
from sim.lights import SpotLight

#: Lamp flicker modes (:attr:`LampConfig.flicker`) and supply frequencies, Hz.
FLICKER_MODES = ("none", "mains", "failing")
MAINS_HZ = (50, 60)
#: The failing-lamp processes start this long before each reset, seconds, so that
#: exposure windows reaching back before the reset are defined; also the longest
#: exposure :meth:`World.lights` accepts.
FLICKER_PRE_ROLL_S = 10.0
#: Extra seed word that separates the choice of flickering lamps from the scenery.
_FLICKER_SELECTION_KEY = 0x666C6B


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
            raise InvalidValue(f"{owner}.mains_hz must be one of {MAINS_HZ}, got {self.mains_hz!r}")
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
                raise InvalidValue(f"{owner}.flicker_lamps must be a sequence of lamp indices "
                                 f"or None, got {self.flicker_lamps!r}") from None
            if not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0
                       for i in indices):
                raise InvalidValue(f"{owner}.flicker_lamps must hold integers >= 0, "
                                 f"got {self.flicker_lamps!r}")
            if len(set(indices)) != len(indices):
                raise InvalidValue(f"{owner}.flicker_lamps must not repeat a lamp, "
                                 f"got {self.flicker_lamps!r}")
            if self.flicker_fraction != 1.0:
                raise InvalidValue(f"{owner}.flicker_fraction must stay 1 when flicker_lamps "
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
                raise InvalidValue(f"LampConfig.flicker_lamps must index the {count} lamps of "
                                 f"the layout (0..{count - 1}), got {self.flicker_lamps!r}")
            return tuple(sorted(self.flicker_lamps))
        chosen = round(self.flicker_fraction * count)
        rng = np.random.default_rng([int(layout_seed), _FLICKER_SELECTION_KEY])
        return tuple(sorted(int(i) for i in rng.choice(count, chosen, replace=False)))

    def light_at(self, position: object, name: str) -> SpotLight:
        """The downward luminaire light at ``position`` (3,), metres."""
        x, y, z = check.vector("LampConfig.light_at", "position", position, 3)
        return SpotLight((x, y, z), (0.0, 0.0, -1.0), self.intensity_cd, self.inner_angle_rad,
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
            raise InvalidValue("LampFlicker needs LampConfig.flicker 'mains' or 'failing', "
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
            raise InvalidValue(f"LampFlicker.factor needs {self.start_s} <= start_s <= end_s, "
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
