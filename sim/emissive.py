"""Surfaces that emit light: lit windows, shop signs and LED strips.

:class:`EmissiveConfig` sets how many of them glow and how brightly (cd/m^2); the colour
palettes are here, and :func:`sign_meshes` builds the signs and strips on the road-facing
faces of a :class:`sim.layout.Layout`'s buildings. Lit windows are drawn into the facade
textures (:func:`sim.assets.facade_textures`). Units: metres, radians, cd/m^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from adtrack.fields import check_fields, spec
from sim import assets
from sim.assets import Mesh

if TYPE_CHECKING:
    from sim.layout import Box, Layout

#: Extra seed word that separates the emissive details (shop signs, LED strips, facade
#: offsets) from the rest of the scenery.
EMISSIVE_KEY = 0x656D69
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

    Notes
    -----
    An interior at 300-500 lux (EN 12464-1 offices: 500 lux on the desk) on surfaces of
    reflectance ~0.5 has a luminance of ``rho E / pi`` = 50-80 cd/m^2, seen through
    glazing of transmittance ~0.7: 35-55 cd/m^2; homes are dimmer (100-200 lux: 10-25
    cd/m^2); the default window, 30 cd/m^2, is between. The UK Institution of Lighting
    Professionals' PLG05 limits illuminated signs in town centres to 600-1000 cd/m^2,
    depending on their area; 400 cd/m^2 is a typical internally lit sign. LEDs behind a
    diffuser are of the order of 10^3 cd/m^2.
    """

    window_lit_fraction: float = spec(0.3, "Probability that a window is lit (windows drawn "
                                      "independently with the layout seed, so the same ones "
                                      "are lit in every episode).", low=0.0, high=1.0)
    window_luminance_cd_m2: float = spec(30.0, "Mean luminance of a lit window (a lognormal "
                                         "spread of 0.5 round it).", unit="cd/m^2", low=0.0,
                                         high=1e6)
    sign_fraction: float = spec(0.35, "Probability that a road-facing building face has an "
                                "illuminated shop sign above its ground floor (urban).",
                                low=0.0, high=1.0)
    sign_luminance_cd_m2: float = spec(400.0, "Luminance of a sign face.", unit="cd/m^2",
                                       low=0.0, high=1e6)
    strip_fraction: float = spec(0.15, "Probability that a road-facing building face has an "
                                 "LED strip along its roof line (urban).", low=0.0, high=1.0)
    strip_luminance_cd_m2: float = spec(1500.0, "Luminance of an LED strip.", unit="cd/m^2",
                                        low=0.0, high=1e6)

    def __post_init__(self) -> None:
        check_fields(self)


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


def sign_meshes(layout: Layout, palette: assets.Palette, config: EmissiveConfig,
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
