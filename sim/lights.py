"""Light sources of the night world, as frozen dataclasses in SI / photometric units.

Conventions
-----------
* World frame: PyBullet axes, x east, y north, z up, metres.
* ``intensity_cd`` is luminous intensity in candela (lm/sr). A surface at distance
  ``d`` metres whose normal makes angle ``theta`` with the direction to a point
  source receives illuminance ``E = I cos(theta) / d**2`` lux (inverse-square law).
* ``illuminance_lux`` of an :class:`AmbientLight` is the illuminance on a horizontal
  surface (normal +z) from the whole sky; of a :class:`DirectionalLight` it is the
  illuminance on a surface facing the light.
* ``colour`` holds relative linear-RGB weights; they are normalised on construction
  to sum to 1. The lighting model gives channel ``c`` the illuminance
  ``3 * colour[c] * E``, so a white light ``(1/3, 1/3, 1/3)`` delivers ``E`` lux in
  each channel and a coloured light keeps its total.

A light attached to a moving body (headlights, navigation lights, a drone
spotlight) is re-created each frame from the body pose with :meth:`PointLight.moved`
or :meth:`SpotLight.moved`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from adtrack.fields import check_argument, check_fields, invalid, required, spec

Vec3 = tuple[float, float, float]

#: Neutral white colour weights.
WHITE: Vec3 = (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)


def _to_unit(light: object, name: str) -> None:
    """Scale the 3-vector field ``name`` of ``light`` to unit length, in place (zero fails)."""
    x, y, z = getattr(light, name)
    norm = math.sqrt(x * x + y * y + z * z)
    if norm < 1e-12:
        invalid(light, name, "a non-zero 3-vector")
    object.__setattr__(light, name, (x / norm, y / norm, z / norm))


def _to_weights(light: PointLight | SpotLight | AmbientLight | DirectionalLight) -> None:
    """Scale the ``colour`` of ``light`` to sum 1, in place (all zero fails)."""
    r, g, b = light.colour
    total = r + g + b
    if total <= 0.0:
        invalid(light, "colour", "non-negative weights with a positive sum")
    object.__setattr__(light, "colour", (r / total, g / total, b / total))


@dataclass(frozen=True)
class PointLight:
    """An isotropic point source (street lamp bulb, navigation light, tail light)."""

    position: Vec3 = required("Source position in the world frame.", unit="m")
    intensity_cd: float = required("Luminous intensity, the same in every direction.",
                                   unit="cd", low=0.0)
    colour: Vec3 = spec(WHITE, "Relative linear-RGB weights, normalised to sum 1.", low=0.0)
    name: str = spec("", "Label for metadata and debugging.")

    def __post_init__(self) -> None:
        check_fields(self)
        _to_weights(self)

    def moved(self, position: object) -> PointLight:
        """Return a copy placed at ``position`` (world frame, metres)."""
        # any 3-vector: __post_init__ validates it and stores a tuple of floats
        return replace(self, position=position)  # type: ignore[arg-type]

    def range_m(self, min_lux: float) -> float:
        """Distance in metres beyond which the illuminance is below ``min_lux`` (> 0)."""
        min_lux = check_argument(min_lux, "PointLight.range_m.min_lux", unit="lx", low=0.0,
                                 low_open=True)
        return math.sqrt(self.intensity_cd / min_lux)


@dataclass(frozen=True)
class SpotLight:
    """A cone-shaped source (street-lamp luminaire, headlight, drone spotlight).

    The intensity is ``intensity_cd`` inside ``inner_angle_rad`` of the axis, falls
    smoothly (smoothstep in the cosine of the off-axis angle) to zero at
    ``outer_angle_rad`` and is zero outside; ``inner_angle_rad <= outer_angle_rad``.
    """

    position: Vec3 = required("Source position in the world frame.", unit="m")
    direction: Vec3 = required("Beam axis, any non-zero length; normalised on construction.")
    intensity_cd: float = required("On-axis luminous intensity.", unit="cd", low=0.0)
    inner_angle_rad: float = required("Half-angle of the full-intensity core.", unit="rad",
                                      low=0.0)
    outer_angle_rad: float = required("Half-angle of the cut-off.", unit="rad", low=0.0,
                                      high=math.pi, low_open=True, high_open=True)
    colour: Vec3 = spec(WHITE, "Relative linear-RGB weights, normalised to sum 1.", low=0.0)
    name: str = spec("", "Label for metadata and debugging.")

    def __post_init__(self) -> None:
        check_fields(self)
        _to_unit(self, "direction")
        if self.inner_angle_rad > self.outer_angle_rad:
            invalid(self, "inner_angle_rad", f"at most outer_angle_rad "
                                             f"({self.outer_angle_rad:g})")
        _to_weights(self)

    def moved(self, position: object, direction: object | None = None) -> SpotLight:
        """Return a copy at ``position`` pointing along ``direction`` (unchanged when None)."""
        # any 3-vectors: __post_init__ validates them and stores tuples of floats
        aim = self.direction if direction is None else direction
        return replace(self, position=position, direction=aim)  # type: ignore[arg-type]

    def range_m(self, min_lux: float) -> float:
        """Distance in metres beyond which the on-axis illuminance is below ``min_lux`` (> 0)."""
        min_lux = check_argument(min_lux, "SpotLight.range_m.min_lux", unit="lx", low=0.0,
                                 low_open=True)
        return math.sqrt(self.intensity_cd / min_lux)


@dataclass(frozen=True)
class AmbientLight:
    """Sky / moon ambient light: a uniform hemisphere above the horizon.

    A surface with unit normal ``n`` receives ``illuminance_lux * (1 + n_z) / 2``
    (horizontal ground gets the full value, a wall half, a downward face none). Full
    moon gives ~0.1-0.3 lux, a moonless clear sky ~0.002 lux, civil dusk ~3-10 lux, an
    overcast day ~1e3-1e4 lux.
    """

    illuminance_lux: float = required("Illuminance on a horizontal surface.", unit="lx",
                                      low=0.0)
    colour: Vec3 = spec(WHITE, "Relative linear-RGB weights, normalised to sum 1.", low=0.0)

    def __post_init__(self) -> None:
        check_fields(self)
        _to_weights(self)


@dataclass(frozen=True)
class DirectionalLight:
    """A distant source (sun, moon): parallel rays, no falloff, no shadows."""

    direction: Vec3 = required("Direction the light travels (from the source towards the "
                               "scene), any non-zero length; normalised on construction. The "
                               "sun overhead is (0, 0, -1).")
    illuminance_lux: float = required("Illuminance on a surface facing the source.", unit="lx",
                                      low=0.0)
    colour: Vec3 = spec(WHITE, "Relative linear-RGB weights, normalised to sum 1.", low=0.0)
    name: str = spec("", "Label for metadata and debugging.")

    def __post_init__(self) -> None:
        check_fields(self)
        _to_unit(self, "direction")
        _to_weights(self)


#: A local light source with a position (what ``World.lights()`` returns).
LocalLight = PointLight | SpotLight


def light_row(light: LocalLight) -> tuple[float, ...]:
    """``light`` as the 9 floats of a :data:`sim.groundtruth.LIGHT_COLUMNS` row.

    Position (m), (on-axis) intensity (cd), then for a spotlight its unit axis and the
    cosines of its outer and inner half-angles; for a point light a zero axis and NaN
    cosines.
    """
    if isinstance(light, SpotLight):
        return (*light.position, light.intensity_cd, *light.direction,
                math.cos(light.outer_angle_rad), math.cos(light.inner_angle_rad))
    if isinstance(light, PointLight):
        return (*light.position, light.intensity_cd, 0.0, 0.0, 0.0, math.nan, math.nan)
    raise TypeError(f"light must be a PointLight or SpotLight, got {type(light).__name__}")
