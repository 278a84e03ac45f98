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
from adtrack.fields import check_argument, check_fields, invalid, spec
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
    """Street lamps along the roads (metres, seconds, candela, radians).

    Notes
    -----
    Lamps alternate sides (a staggered arrangement). Urban road lighting puts the poles
    3-4 mounting heights apart, about 25-40 m for 8-10 m poles (EN 13201 designs; CIE
    115); the default 35 m at 9 m is 3.9 heights (8-12 m poles on urban through roads,
    4-6 m on residential streets). A 10 klm LED road luminaire peaks at ~3-5 kcd. With
    the defaults a lamp gives ``I / h^2`` = 37 lux on the road below it and, between two
    lamps (17.5 m along the road each side, beyond the inner cone),
    ``I cos^3(theta) s / h^2`` = 1.1 lux each (``theta`` 63 deg off the axis, cone factor
    ``s`` 0.30): a pool of ~37 lux over a gap of ~2 lux, the minimum of the EN 13201-2
    pedestrian classes P3-P4 (1-1.5 lux) and a uniformity ``E_min / E_avg`` of about 0.2
    (poorer than the 0.4 of the motorised-traffic classes: pools with dark gaps, as seen
    from the air). The cone's defaults, 52 and 69 deg: a full cut-off luminaire sends no
    light above 90 deg and little above 80 deg; the 69 deg cut-off keeps the pools apart.

    Flicker applies to the selected lamps only (see :class:`LampFlicker`; the others stay
    steady): "mains" is an intensity ripple at ``2 * mains_hz``; "failing" a seeded random
    lit/dim switching (a two-state Markov chain in continuous time) with the mains ripple
    on top while lit. With flicker, ``intensity_cd`` is the intensity of a healthy lamp
    averaged over a ripple period. A ripple depth (percent flicker / 100) is about 0 for
    a well-driven LED, tens of percent for discharge lamps on magnetic ballasts. The
    long-run lit fraction of a failing lamp is ``mean_on_s / (mean_on_s + mean_off_s)``.
    """

    spacing_m: float = spec(35.0, "Distance between lamps along a road (alternating sides).",
                            unit="m", low=0.0, low_open=True)
    height_m: float = spec(9.0, "Height of the luminaire.", unit="m", low=0.0, low_open=True)
    intensity_cd: float = spec(3000.0, "Peak downward luminous intensity of a luminaire.",
                               unit="cd", low=0.0)
    inner_angle_rad: float = spec(0.9, "Half-angle of the full-intensity downward cone "
                                  "(at most outer_angle_rad).", unit="rad", low=0.0)
    outer_angle_rad: float = spec(1.2, "Cut-off half-angle of the downward cone.", unit="rad",
                                  low=0.0, high=math.pi, low_open=True, high_open=True)
    colour: tuple[float, float, float] = spec(
        (0.58, 0.34, 0.08), "Colour weights (linear RGB, normalised to sum 1; high-pressure "
        "sodium ~ (0.58, 0.34, 0.08), LED ~ white).", low=0.0)
    on: bool = spec(True, "Whether the lamps are lit (the poles are there either way).")
    flicker: str = spec("none", "Flicker of the selected lamps: none, mains (ripple at twice "
                        "mains_hz) or failing (seeded random lit/dim switching plus the "
                        "ripple while lit).", choices=FLICKER_MODES)
    mains_hz: int = spec(50, "Supply frequency, 50 or 60.", unit="Hz", low=50, high=60)
    modulation_depth: float = spec(0.3, "Ripple depth (I_max - I_min) / (I_max + I_min).",
                                   low=0.0, high=1.0)
    mean_on_s: float = spec(1.5, "Failing lamps: mean lit duration.", unit="s", low=0.0,
                            low_open=True)
    mean_off_s: float = spec(0.4, "Failing lamps: mean dim duration.", unit="s", low=0.0,
                             low_open=True)
    dim_level: float = spec(0.0, "Failing lamps: relative intensity when dim (0: dark).",
                            low=0.0, high=1.0, high_open=True)
    flicker_fraction: float = spec(1.0, "Fraction of the lamps that flicker, round(fraction "
                                   "x count) of them drawn with the layout seed.", low=0.0,
                                   high=1.0)
    flicker_lamps: tuple[int, ...] | None = spec(
        None, "Indices into Layout.lamps of the flickering lamps instead of a fraction (then "
        "flicker_fraction stays 1; checked against the lamp count when the world is built).",
        low=0)

    def __post_init__(self) -> None:
        check_fields(self)
        # The SpotLight prototype checks inner_angle_rad <= outer_angle_rad and the colour sum.
        self.light_at((0.0, 0.0, self.height_m), "LampConfig")
        if self.mains_hz not in MAINS_HZ:
            invalid(self, "mains_hz", " or ".join(str(hz) for hz in MAINS_HZ))
        if self.flicker_lamps is not None:
            if len(set(self.flicker_lamps)) != len(self.flicker_lamps):
                invalid(self, "flicker_lamps", "lamp indices without repeats")
            if self.flicker_fraction != 1.0:
                invalid(self, "flicker_fraction", "1 when flicker_lamps is given")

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
        x, y, z = check_argument(position, "LampConfig.light_at.position",
                                 tuple[float, float, float], unit="m")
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
