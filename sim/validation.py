"""Field checks for the configuration dataclasses of the physics side of ``sim``.

Every check names the owning class and field and repeats the offending value, so
``WorldConfig(physics_hz=-5)`` fails with ``WorldConfig.physics_hz must be ... got -5``.
"""

from __future__ import annotations

import math

import numpy as np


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
        raise ValueError(f"{owner}.{name} must be a finite number {span}, got {value!r}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a finite number {span}, got {value!r}") from None
    below = x <= low if low_open else x < low
    above = x >= high if high_open else x > high
    if not math.isfinite(x) or below or above:
        raise ValueError(f"{owner}.{name} must be a finite number {span}, got {value!r}")
    return x


def positive(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0 (see :func:`number`)."""
    return number(owner, name, value, low=0.0, low_open=True)


def integer(owner: str, name: str, value: object, *, low: int = 0) -> int:
    """Return ``value`` as an int >= ``low``; floats with a fraction and bools are rejected."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{owner}.{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def vector(owner: str, name: str, value: object, size: int, *, low: float = -math.inf,
           low_open: bool = False) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``size`` finite floats, each above ``low``.

    Raises
    ------
    ValueError
        When ``value`` has the wrong length or a non-finite / out-of-range element.
    """
    bound = "" if low == -math.inf else f" each {'>' if low_open else '>='} {low:g}"
    message = f"{owner}.{name} must be {size} finite numbers{bound}, got {value!r}"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(message) from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(message)
    if np.any(arr <= low) if low_open else np.any(arr < low):
        raise ValueError(message)
    return tuple(float(v) for v in arr)


def choice(owner: str, name: str, value: object, allowed: tuple[str, ...]) -> str:
    """Return ``value`` when it is one of ``allowed`` strings, else raise listing them."""
    if value not in allowed:
        raise ValueError(f"{owner}.{name} must be one of {allowed}, got {value!r}")
    return str(value)
