"""Field checks for the configuration dataclasses of the physics side of ``sim``.

Every check names the owning class and field and repeats the offending value, so
``WorldConfig(physics_hz=-5)`` fails with ``WorldConfig.physics_hz must be ... got -5``.
"""

from __future__ import annotations

import math

import numpy as np

from adtrack.errors import InvalidValue


def number(owner: str, name: str, value: object, *, low: float = -math.inf,
           high: float = math.inf, low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as a finite float inside the given interval.

    Parameters
    ----------
    owner, name : str
        Class and field name used in the error message.
    value : object
        The value to check; bools are rejected.
    low, high : float
        Interval bounds (inclusive unless ``low_open`` / ``high_open``).

    Raises
    ------
    ValueError
        When ``value`` is not a finite number inside the interval.
    """
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    span = f"in {lo}{low:g}, {high:g}{hi}"
    if isinstance(value, bool):
        raise InvalidValue(f"{owner}.{name} must be a finite number {span}, got {value!r}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidValue(f"{owner}.{name} must be a finite number {span}, "
                           f"got {value!r}") from None
    below = x <= low if low_open else x < low
    above = x >= high if high_open else x > high
    if not math.isfinite(x) or below or above:
        raise InvalidValue(f"{owner}.{name} must be a finite number {span}, got {value!r}")
    return x


def positive(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0 (see :func:`number`)."""
    return number(owner, name, value, low=0.0, low_open=True)


def integer(owner: str, name: str, value: object, *, low: int = 0) -> int:
    """Return ``value`` as an int >= ``low``; floats with a fraction and bools are rejected."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidValue(f"{owner}.{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def vector(owner: str, name: str, value: object, size: int, *, low: float = -math.inf,
           low_open: bool = False) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``size`` finite floats, each above ``low``.

    Raises
    ------
    ValueError
        When ``value`` has the wrong length or a non-finite / out-of-range element.
    """
    def message() -> str:  # formatted only on failure (a repr costs more than the checks)
        bound = "" if low == -math.inf else f" each {'>' if low_open else '>='} {low:g}"
        return f"{owner}.{name} must be {size} finite numbers{bound}, got {value!r}"

    if isinstance(value, (tuple, list)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        # The common case (tuples of Python or numpy floats), checked without numpy.
        items = tuple(float(v) for v in value)
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidValue(message()) from None
        if arr.shape != (size,):
            raise InvalidValue(message())
        items = tuple(float(v) for v in arr)
    if len(items) != size or not all(math.isfinite(v) for v in items):
        raise InvalidValue(message())
    if any(v <= low for v in items) if low_open else any(v < low for v in items):
        raise InvalidValue(message())
    return items


def choice(owner: str, name: str, value: object, allowed: tuple[str, ...]) -> str:
    """Return ``value`` when it is one of ``allowed`` strings, else raise listing them."""
    if value not in allowed:
        raise InvalidValue(f"{owner}.{name} must be one of {allowed}, got {value!r}")
    return str(value)
