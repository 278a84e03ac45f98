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
from dataclasses import dataclass, field, replace

from adtrack.errors import InvalidValue
from sim import validation as check

Vec3 = tuple[float, float, float]

#: Neutral white colour weights.
WHITE: Vec3 = (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)


def _vec3(owner: str, name: str, value: object) -> Vec3:
    """Return ``value`` as three finite floats or raise naming ``owner.name`` and the value."""
    return check.vector(owner, name, value, 3)  # type: ignore[return-value]


def _unit(owner: str, name: str, value: object) -> Vec3:
    """Return ``value`` normalised to unit length; raise when it is not a non-zero 3-vector."""
    x, y, z = _vec3(owner, name, value)
    norm = math.sqrt(x * x + y * y + z * z)
    if norm < 1e-12:
        raise InvalidValue(f"{owner}.{name} must be a non-zero 3-vector, got {value!r}")
    return (x / norm, y / norm, z / norm)


def _colour(owner: str, value: object) -> Vec3:
    """Return colour weights normalised to sum 1; raise on negative or all-zero weights."""
    r, g, b = _vec3(owner, "colour", value)
    if min(r, g, b) < 0.0 or r + g + b <= 0.0:
        raise InvalidValue(
            f"{owner}.colour must be non-negative weights with a positive sum, got {value!r}"
        )
    total = r + g + b
    return (r / total, g / total, b / total)


def _non_negative(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a finite float >= 0 or raise naming the field."""
    return check.number(owner, name, value, low=0.0)


@dataclass(frozen=True)
class PointLight:
    """An isotropic point source (street lamp bulb, navigation light, tail light).

    Parameters
    ----------
    position : (3,) float
        Source position in the world frame, metres.
    intensity_cd : float
        Luminous intensity in candela, >= 0, the same in every direction.
    colour : (3,) float
        Relative linear-RGB weights, normalised to sum 1 (default white).
    name : str
        Label for metadata and debugging.

    Raises
    ------
    ValueError
        When a field is missing, non-finite or out of range; the message names it.
    """

    position: Vec3
    intensity_cd: float
    colour: Vec3 = WHITE
    name: str = ""

    def __post_init__(self) -> None:
        owner = f"PointLight({self.name!r})"
        object.__setattr__(self, "position", _vec3(owner, "position", self.position))
        object.__setattr__(
            self, "intensity_cd", _non_negative(owner, "intensity_cd", self.intensity_cd)
        )
        object.__setattr__(self, "colour", _colour(owner, self.colour))

    def moved(self, position: object) -> PointLight:
        """Return a copy placed at ``position`` (world frame, metres)."""
        # any 3-vector: __post_init__ validates it and stores a tuple of floats
        return replace(self, position=position)  # type: ignore[arg-type]

    def range_m(self, min_lux: float) -> float:
        """Distance in metres beyond which the illuminance is below ``min_lux`` (> 0)."""
        if not min_lux > 0.0:
            raise InvalidValue(f"min_lux must be > 0, got {min_lux!r}")
        return math.sqrt(self.intensity_cd / min_lux)


@dataclass(frozen=True)
class SpotLight:
    """A cone-shaped source (street-lamp luminaire, headlight, drone spotlight).

    The intensity is ``intensity_cd`` inside ``inner_angle_rad`` of the axis, falls
    smoothly (smoothstep in the cosine of the off-axis angle) to zero at
    ``outer_angle_rad`` and is zero outside.

    Parameters
    ----------
    position : (3,) float
        Source position in the world frame, metres.
    direction : (3,) float
        Beam axis, any non-zero length; normalised on construction.
    intensity_cd : float
        On-axis luminous intensity in candela, >= 0.
    inner_angle_rad, outer_angle_rad : float
        Half-angles of the full-intensity core and of the cut-off, radians,
        ``0 <= inner <= outer < pi``, ``outer > 0``.
    colour : (3,) float
        Relative linear-RGB weights, normalised to sum 1 (default white).
    name : str
        Label for metadata and debugging.

    Raises
    ------
    ValueError
        When a field is missing, non-finite or out of range; the message names it.
    """

    position: Vec3
    direction: Vec3
    intensity_cd: float
    inner_angle_rad: float
    outer_angle_rad: float
    colour: Vec3 = WHITE
    name: str = ""

    def __post_init__(self) -> None:
        owner = f"SpotLight({self.name!r})"
        object.__setattr__(self, "position", _vec3(owner, "position", self.position))
        object.__setattr__(self, "direction", _unit(owner, "direction", self.direction))
        object.__setattr__(
            self, "intensity_cd", _non_negative(owner, "intensity_cd", self.intensity_cd)
        )
        inner = _non_negative(owner, "inner_angle_rad", self.inner_angle_rad)
        outer = _non_negative(owner, "outer_angle_rad", self.outer_angle_rad)
        if not 0.0 < outer < math.pi:
            raise InvalidValue(f"{owner}.outer_angle_rad must be in (0, pi), got {outer!r}")
        if inner > outer:
            raise InvalidValue(
                f"{owner}.inner_angle_rad must be <= outer_angle_rad ({outer!r}), got {inner!r}"
            )
        object.__setattr__(self, "inner_angle_rad", inner)
        object.__setattr__(self, "outer_angle_rad", outer)
        object.__setattr__(self, "colour", _colour(owner, self.colour))

    def moved(self, position: object, direction: object | None = None) -> SpotLight:
        """Return a copy at ``position`` pointing along ``direction`` (unchanged when None)."""
        # any 3-vectors: __post_init__ validates them and stores tuples of floats
        aim = self.direction if direction is None else direction
        return replace(self, position=position, direction=aim)  # type: ignore[arg-type]

    def range_m(self, min_lux: float) -> float:
        """Distance in metres beyond which the on-axis illuminance is below ``min_lux`` (> 0)."""
        if not min_lux > 0.0:
            raise InvalidValue(f"min_lux must be > 0, got {min_lux!r}")
        return math.sqrt(self.intensity_cd / min_lux)


@dataclass(frozen=True)
class AmbientLight:
    """Sky / moon ambient light: a uniform hemisphere above the horizon.

    A surface with unit normal ``n`` receives ``illuminance_lux * (1 + n_z) / 2``
    (horizontal ground gets the full value, a wall half, a downward face none).

    Parameters
    ----------
    illuminance_lux : float
        Illuminance on a horizontal surface, lux, >= 0 (full moon ~0.1-0.3 lux,
        moonless clear sky ~0.002 lux, civil dusk ~3-10 lux, overcast day ~1e3-1e4).
    colour : (3,) float
        Relative linear-RGB weights, normalised to sum 1 (default white).
    """

    illuminance_lux: float
    colour: Vec3 = WHITE

    def __post_init__(self) -> None:
        owner = "AmbientLight"
        object.__setattr__(
            self,
            "illuminance_lux",
            _non_negative(owner, "illuminance_lux", self.illuminance_lux),
        )
        object.__setattr__(self, "colour", _colour(owner, self.colour))


@dataclass(frozen=True)
class DirectionalLight:
    """A distant source (sun, moon): parallel rays, no falloff, no shadows.

    Parameters
    ----------
    direction : (3,) float
        Direction the light travels (from the source towards the scene), any
        non-zero length; normalised on construction. The sun overhead is ``(0, 0, -1)``.
    illuminance_lux : float
        Illuminance on a surface facing the source, lux, >= 0.
    colour : (3,) float
        Relative linear-RGB weights, normalised to sum 1 (default white).
    name : str
        Label for metadata and debugging.
    """

    direction: Vec3
    illuminance_lux: float
    colour: Vec3 = WHITE
    name: str = field(default="")

    def __post_init__(self) -> None:
        owner = f"DirectionalLight({self.name!r})"
        object.__setattr__(self, "direction", _unit(owner, "direction", self.direction))
        object.__setattr__(
            self,
            "illuminance_lux",
            _non_negative(owner, "illuminance_lux", self.illuminance_lux),
        )
        object.__setattr__(self, "colour", _colour(owner, self.colour))


#: A local light source with a position (what ``World.lights()`` returns).
LocalLight = PointLight | SpotLight
