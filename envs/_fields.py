"""Building the configuration dataclasses of :mod:`envs` from plain mappings (scenario files)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

from adtrack.errors import InvalidType, InvalidValue

T = TypeVar("T")


def from_mapping(cls: type[T], values: object) -> T:
    """``cls(**values)`` for a dataclass, rejecting non-mappings and unknown keys by name.

    Raises
    ------
    TypeError
        When ``values`` is not a mapping.
    ValueError
        For keys that are not fields of ``cls`` (the message lists the allowed keys),
        and for whatever ``cls`` itself rejects.
    """
    if not isinstance(values, Mapping):
        raise InvalidType(f"{cls.__name__} expects a mapping of its fields, got "
                        f"{type(values).__name__}")
    known = tuple(f.name for f in fields(cls))  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise InvalidValue(f"unknown {cls.__name__} key(s) {unknown}; allowed keys: "
                         f"{', '.join(known)}")
    kwargs: dict[str, Any] = dict(values)
    return cls(**kwargs)
