"""Configuration fields with their constraints written next to them.

One mechanism for the configuration dataclasses of every package (tracker, world,
camera, servo, loss detector, MAVLink, scenario sections). A field says what it holds
where it is declared::

    @dataclass(frozen=True)
    class LensConfig:
        f_number: float = spec(1.6, "Aperture (focal length over pupil diameter).",
                               low=0.5, high=64.0)
        mode: str = spec("auto", "Exposure mode.", choices=("auto", "manual"))

        def __post_init__(self) -> None:
            check_fields(self)

:func:`check_fields` checks every field declared with :func:`spec` or :func:`required`
against its annotation and its limits, and raises the project's own errors
(:mod:`adtrack.errors`): :class:`InvalidFieldType` (a ``TypeError``) for a value of the
wrong kind, :class:`InvalidField` (a ``ValueError``) for a value outside its range or
choices. Messages name the class, the field and the value::

    LensConfig.f_number must be a number in [0.5, 64], got 100

It also normalises what it accepts: an ``int`` in a ``float`` field is stored as a
``float``, a list in a ``tuple`` field as a tuple (frozen configs stay hashable).
Constraints between fields (``gain_min <= gain <= gain_max``) stay in ``__post_init__``
after :func:`check_fields`, raised with :func:`invalid` so they read the same.

The same metadata documents the field (:func:`describe_type`, :func:`field_rows`) and
drives the scenario reader (``scenarios.schema_reader``), which reads YAML into the
section dataclasses and reports the file and key path instead of the class.

Supported annotations: ``bool``, ``int``, ``float``, ``str``, ``X | None``, fixed
``tuple[float, float, float]`` and variadic ``tuple[X, ...]`` of these, ``Mapping``,
and dataclasses (an instance is required). Fields of other types may carry a spec for
their documentation; they are not checked.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import reprlib
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from adtrack.errors import InvalidType, InvalidValue

T = TypeVar("T")

#: Longest excerpt of an offending value in an error message, characters.
MAX_EXCERPT_CHARS = 120



# ----------------------------------------------------------------------------- declaring


def meta_of(doc: str, *, unit: str = "", low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False,
            choices: tuple[str, ...] | None = None, min_items: int = 0) -> dict[str, Any]:
    """Field metadata: its documentation, unit and allowed range or choices.

    Parameters
    ----------
    doc : str
        One sentence saying what the field holds.
    unit : str
        Unit of every number in the value (``"m"``, ``"px"``, ``"s"``; empty: none).
    low, high : float or None
        Bounds of every number in the value (scalars and elements of tuples); ``None``
        leaves that side open.
    low_open, high_open : bool
        Exclude the bound itself.
    choices : tuple of str or None
        Allowed strings of a ``str`` field.
    min_items : int
        Least length of a variadic ``tuple[X, ...]`` field.
    """
    return {"doc": doc, "unit": unit, "low": low, "high": high, "low_open": low_open,
            "high_open": high_open, "choices": None if choices is None else tuple(choices),
            "min_items": min_items}


def spec(default: Any, doc: str, **limits: Any) -> Any:
    """A dataclass field with a hashable default (scalar, tuple or ``None``) and its limits.

    ``limits`` are the keyword arguments of :func:`meta_of`.
    """
    return dataclasses.field(default=default, metadata=meta_of(doc, **limits))


def spec_factory(factory: Callable[[], Any], doc: str, **limits: Any) -> Any:
    """A dataclass field whose default is made by ``factory`` (a nested config, a mapping)."""
    return dataclasses.field(default_factory=factory, metadata=meta_of(doc, **limits))


def required(doc: str, **limits: Any) -> Any:
    """A dataclass field without a default (see :func:`spec`)."""
    return dataclasses.field(metadata=meta_of(doc, **limits))


def like(source: type, name: str, *, optional: bool = False, doc: str | None = None) -> Any:
    """A field that repeats field ``name`` of the dataclass ``source``: its spec and default.

    For a dataclass that exposes another's fields (a scenario section over a simulator
    config) without writing their documentation, unit and range a second time.

    Parameters
    ----------
    source : type
        The dataclass that owns the field (declared with :func:`spec`).
    name : str
        The field.
    optional : bool
        Default ``None`` ("keep the preset's") instead of ``source``'s default; annotate
        the new field ``X | None``.
    doc : str, optional
        Documentation to use instead of ``source``'s (the limits stay ``source``'s).
    """
    original = next((f for f in dataclasses.fields(source) if f.name == name), None)
    if original is None or "doc" not in original.metadata:
        raise InvalidValue(f"{source.__name__} has no specified field {name!r}")
    meta = dict(original.metadata)
    if doc is not None:
        meta["doc"] = doc
    if optional:
        return dataclasses.field(default=None, metadata=meta)
    if original.default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=original.default_factory, metadata=meta)
    if original.default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=original.default, metadata=meta)


# ----------------------------------------------------------------------------- errors


class InvalidField(InvalidValue):
    """A field value outside its range or choices (a ``ValueError``).

    Attributes
    ----------
    where : str
        ``Class.field`` (or a key path), with ``[i]`` for an element of a tuple.
    problem : str
        What was found, e.g. ``"got 100"``.
    allowed : str
        What is allowed, e.g. ``"a number in [0.5, 64]"``.
    """

    def __init__(self, where: str, problem: str, allowed: str) -> None:
        self.where, self.problem, self.allowed = where, problem, allowed
        super().__init__(f"{where} must be {allowed}, {problem}")


class InvalidFieldType(InvalidType):
    """A field value of the wrong kind (a ``TypeError``); attributes as :class:`InvalidField`."""

    def __init__(self, where: str, problem: str, allowed: str) -> None:
        self.where, self.problem, self.allowed = where, problem, allowed
        super().__init__(f"{where} must be {allowed}, {problem}")


def invalid(config: object, name: str, allowed: str) -> typing.NoReturn:
    """Raise :class:`InvalidField` for field ``name`` of ``config`` (a cross-field check).

    ``allowed`` completes "``Class.name`` must be ...", e.g. ``"at least gain_min (2)"``.
    """
    value = getattr(config, name)
    raise InvalidField(f"{type(config).__name__}.{name}", f"got {excerpt(value)}", allowed)


# ----------------------------------------------------------------------------- describing


def strip_none(hint: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; any other hint -> ``(hint, False)``."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = tuple(a for a in args if a is not type(None))
        return (rest[0] if len(rest) == 1 else typing.Union[rest]), True  # noqa: UP007
    return hint, False


def range_text(meta: Mapping[str, Any]) -> str:
    """The interval of ``meta``'s bounds, e.g. ``"(0, 1]"`` (empty without bounds)."""
    low, high = meta.get("low"), meta.get("high")
    if low is None and high is None:
        return ""
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    opening = "(" if meta.get("low_open") or low is None else "["
    closing = ")" if meta.get("high_open") or high is None else "]"
    return f"{opening}{lo}, {hi}{closing}"


def describe_type(hint: Any, meta: Mapping[str, Any]) -> str:
    """The allowed values of a field in words (used in errors and in the docs)."""
    inner, optional = strip_none(hint)
    text = _describe(inner, meta)
    return f"{text} or null" if optional else text


def _describe(hint: Any, meta: Mapping[str, Any]) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    span = range_text(meta)
    if hint is bool:
        return "true or false"
    if hint is int:
        return f"an integer in {span}" if span else "an integer"
    if hint is float:
        return f"a number in {span}" if span else "a number"
    if hint is str:
        choices = meta.get("choices")
        return "one of " + ", ".join(repr(c) for c in choices) if choices else "a string"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            least = meta.get("min_items") or 0
            count = f"a list of at least {least}" if least else "a list"
            return f"{count} of ({_describe(args[0], meta)})"
        return f"a list of {len(args)} numbers" + (f" each in {span}" if span else "")
    if origin in (typing.Union, types.UnionType):
        if not all(hasattr(a, "TAG") for a in args):  # a union of config classes
            return "a " + " or ".join(getattr(a, "__name__", str(a)) for a in args)
        return "a mapping with 'type': " + ", ".join(repr(a.TAG) for a in args)
    if hint is Mapping or origin is Mapping:
        return "a mapping"
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        extra = getattr(hint, "EXTRA", None)
        more = f" or any {extra.__name__} field" if extra is not None else ""
        return "a mapping with keys " + ", ".join(public_keys(hint)) + more
    return getattr(hint, "__name__", str(hint))


def public_keys(cls: type) -> list[str]:
    """Field names of a dataclass a user may set (not ``internal``, not ``overrides``)."""
    return [f.name for f in dataclasses.fields(cls)
            if not f.metadata.get("internal") and f.name != "overrides"]


def field_rows(cls: type) -> list[dict[str, str]]:
    """One row per specified field of ``cls``: name, allowed values, default, unit, doc.

    For reference tables in the docs and ``adtrack scenarios --schema``.
    """
    hints = _hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if "doc" not in f.metadata or f.metadata.get("internal"):
            continue
        if f.default is not dataclasses.MISSING:
            default = "null" if f.default is None else repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = "(see below)"
        else:
            default = "(required)"
        rows.append({"name": f.name, "allowed": describe_type(hints[f.name], f.metadata),
                     "default": default, "unit": f.metadata.get("unit", ""),
                     "doc": f.metadata["doc"]})
    return rows


class _ExcerptRepr(reprlib.Repr):
    """``reprlib`` with small limits: never builds the repr of a whole large value."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 4
        self.maxset = self.maxfrozenset = 6
        self.maxstring, self.maxlong, self.maxother = 60, 40, 60

    def repr_mappingproxy(self, value: Mapping[Any, Any], level: int) -> str:
        return self.repr_dict(dict(value), level)

    def repr_int(self, value: int, level: int) -> str:
        try:
            return super().repr_int(value, level)
        except ValueError:  # more digits than int -> str converts
            return f"<an integer of {value.bit_length()} bits>"


_EXCERPT = _ExcerptRepr()


def excerpt(value: object) -> str:
    """A bounded repr of ``value`` (at most :data:`MAX_EXCERPT_CHARS` characters)."""
    text = _EXCERPT.repr(value)
    if len(text) > MAX_EXCERPT_CHARS:
        text = text[:MAX_EXCERPT_CHARS - 3] + "..."
    return text


def shown(value: object) -> str:
    """An excerpt of ``value`` with its kind, e.g. ``"'abc' (str)"`` or ``"None (null)"``."""
    kind = "null" if value is None else type(value).__name__
    return f"{excerpt(value)} ({kind})"


# ----------------------------------------------------------------------------- checking

#: Builds a nested value (a section dataclass, a tagged union) from raw data at a path;
#: the scenario reader passes one, :func:`check_fields` does not.
Nested = Callable[[Any, object, str], Any]


def check_value(hint: Any, meta: Mapping[str, Any], value: object, where: str,
                nested: Nested | None = None) -> Any:
    """``value`` checked against a field's annotation and limits, normalised.

    Parameters
    ----------
    hint : type hint
        The field's annotation (resolved, not a string).
    meta : mapping
        Its :func:`meta_of` metadata.
    value : object
        The value to check.
    where : str
        ``Class.field`` or a key path, for the message.
    nested : callable, optional
        ``nested(hint, value, where)`` builds dataclass, union and mapping values from raw
        data (the scenario reader); without it a dataclass field needs an instance.

    Returns
    -------
    object
        ``value``, with ints in float fields as floats and lists in tuple fields as tuples.

    Raises
    ------
    InvalidFieldType
        A value of the wrong kind (a string for a number, a scalar for a list).
    InvalidField
        A value outside the range or choices, a tuple of the wrong length, a non-finite
        number.
    """
    inner, optional, origin, args, kind = _shape(hint)
    if value is None:
        if optional:
            return None
        # A config field wants an instance; only the scenario reader builds one from YAML.
        wanted = f"a {inner.__name__}" if kind == "dataclass" and nested is None else \
            describe_type(hint, meta)
        raise InvalidFieldType(where, "got null", wanted)
    is_union, is_mapping = kind == "union", kind == "mapping"
    if nested is not None and kind in ("union", "mapping", "dataclass"):
        return nested(inner, value, where)
    if kind == "dataclass":
        if not isinstance(value, inner):
            raise InvalidFieldType(where, f"got {shown(value)}", f"a {inner.__name__}")
        return value
    if is_union:
        if not isinstance(value, args):
            raise InvalidFieldType(where, f"got {shown(value)}", describe_type(hint, meta))
        return value
    if is_mapping:
        if not isinstance(value, Mapping):
            raise InvalidFieldType(where, f"expected a mapping, got {shown(value)}",
                                   describe_type(hint, meta))
        return value
    if origin is tuple:
        return _check_sequence(args, meta, value, where, hint, nested)
    if inner in (bool, int, float, str):
        return _check_scalar(inner, meta, value, where, hint)
    return value  # an annotation this module does not check (a path, an array, a callable)


@functools.cache
def _shape(hint: Any) -> tuple[Any, bool, Any, tuple[Any, ...], str]:
    """``hint`` taken apart once: inner type, optional, origin, args and its kind."""
    inner, optional = strip_none(hint)
    origin, args = typing.get_origin(inner), typing.get_args(inner)
    if origin in (typing.Union, types.UnionType):
        kind = "union"
    elif inner is Mapping or origin is Mapping:
        kind = "mapping"
    elif isinstance(inner, type) and dataclasses.is_dataclass(inner):
        kind = "dataclass"
    else:
        kind = "other"
    return inner, optional, origin, args, kind


def _check_sequence(args: tuple[Any, ...], meta: Mapping[str, Any], value: object, where: str,
                    hint: Any, nested: Nested | None) -> tuple[Any, ...]:
    """A list or tuple value of the field annotated ``hint`` (a ``tuple[...]``), checked."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        items = value.tolist()
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise InvalidFieldType(where, f"expected a list, got {shown(value)}",
                               describe_type(hint, meta))
    if len(args) == 2 and args[1] is Ellipsis:
        if len(items) < (meta.get("min_items") or 0):
            raise InvalidField(where, f"got {len(items)} items", describe_type(hint, meta))
        element = args[0]
        return tuple(check_value(element, meta, item, f"{where}[{i}]", nested)
                     for i, item in enumerate(items))
    if len(items) != len(args):
        raise InvalidField(where, f"got {len(items)} items", describe_type(hint, meta))
    return tuple(check_value(a, meta, item, f"{where}[{i}]", nested)
                 for i, (a, item) in enumerate(zip(args, items, strict=True)))


def _check_scalar(kind: type, meta: Mapping[str, Any], value: object, where: str,
                  hint: Any) -> Any:
    """A bool, int, float or str (``kind``) value of the field annotated ``hint``, checked.

    The allowed values are put in words only for an error (it costs more than the check).
    """
    allowed = functools.partial(describe_type, hint, meta)
    if kind is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidFieldType(where, f"got {shown(value)}", allowed())
        return bool(value)
    if kind is str:
        if not isinstance(value, str):
            raise InvalidFieldType(where, f"got {shown(value)}", allowed())
        choices = meta.get("choices")
        if choices and value not in choices:
            raise InvalidField(where, f"got {excerpt(value)}", allowed())
        return value
    if type(value) is not float and (isinstance(value, bool)
                                     or not isinstance(value, numbers.Real)):
        raise InvalidFieldType(where, f"got {shown(value)}", allowed())
    if kind is int:
        if not isinstance(value, numbers.Integral):
            raise InvalidFieldType(where, f"got {shown(value)}", allowed())
        number: float = int(value)
        result: Any = int(value)
    else:
        try:
            number = result = float(value)
        except OverflowError:  # an integer beyond the float range
            raise InvalidField(where, f"got {excerpt(value)}", allowed()) from None
    low, high = meta.get("low"), meta.get("high")
    bad = not math.isfinite(number)
    if low is not None:
        bad |= number <= low if meta.get("low_open") else number < low
    if high is not None:
        bad |= number >= high if meta.get("high_open") else number > high
    if bad:
        raise InvalidField(where, f"got {excerpt(value)}", allowed())
    return result


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


#: A test of a field value: true when :func:`check_value` would return it unchanged.
Ready = Callable[[Any], bool]


def _never(value: Any) -> bool:
    """The :data:`Ready` test of a field without a fast path (always :func:`check_value`)."""
    return False


def _scalar_ready(kind: Any, meta: Mapping[str, Any]) -> Ready | None:
    """The :data:`Ready` test of a bool, int, float or str field (None for other kinds)."""
    choices = meta.get("choices")
    low = -math.inf if meta.get("low") is None else float(meta["low"])
    high = math.inf if meta.get("high") is None else float(meta["high"])
    low_open, high_open = bool(meta.get("low_open")), bool(meta.get("high_open"))

    def number(value: Any) -> bool:
        if type(value) is not kind or not low <= value <= high:  # NaN fails here
            return False
        return math.isfinite(value) and not ((low_open and value == low)
                                             or (high_open and value == high))

    def text(value: Any) -> bool:
        return type(value) is str and (not choices or value in choices)

    def flag(value: Any) -> bool:
        return type(value) is bool

    return {int: number, float: number, str: text, bool: flag}.get(kind)


def _ready(hint: Any, meta: Mapping[str, Any]) -> Ready:
    """A cheap test that a value is already what :func:`check_value` would return.

    Values of the exact type (``float`` for a float field, a ``tuple`` of them for a
    tuple field, an instance for a config field) inside the limits pass without a call
    to :func:`check_value`; everything else (ints in float fields, lists, numpy
    scalars, bad values) goes through it, which normalises or raises.
    """
    inner, optional, origin, args, kind = _shape(hint)
    scalar = _scalar_ready(inner, meta)
    variadic = origin is tuple and len(args) == 2 and args[1] is Ellipsis
    parts = [_scalar_ready(a, meta) for a in (args[:1] if variadic else args)]
    checks = [part for part in parts if part is not None]
    least = meta.get("min_items") or 0

    def instance(value: Any) -> bool:
        return isinstance(value, inner)

    def items(value: Any) -> bool:
        return (type(value) is tuple and len(value) >= least
                and all(map(checks[0], value)))

    def fixed(value: Any) -> bool:
        return (type(value) is tuple and len(value) == len(checks)
                and all(c(v) for c, v in zip(checks, value, strict=True)))

    test: Ready = _never
    if scalar is not None:
        test = scalar
    elif kind == "dataclass":
        test = instance
    elif origin is tuple and args and len(checks) == len(parts):
        test = items if variadic else fixed
    if not optional or test is _never:
        return test

    def or_none(value: Any) -> bool:
        return value is None or test(value)
    return or_none


@functools.cache
def _specified(cls: type) -> tuple[tuple[str, Any, Mapping[str, Any], Ready], ...]:
    hints = _hints(cls)
    return tuple((f.name, hints[f.name], f.metadata, _ready(hints[f.name], f.metadata))
                 for f in dataclasses.fields(cls)
                 if "doc" in f.metadata)


def check_fields(config: object) -> None:
    """Check and normalise every specified field of a dataclass instance, in place.

    Call it first in ``__post_init__``; works on frozen dataclasses. Fields declared
    without :func:`spec` / :func:`required` are left alone.

    Raises
    ------
    InvalidFieldType, InvalidField
        For the first field that does not satisfy its spec (see :func:`check_value`).
    """
    cls: type = type(config)
    for name, hint, meta, ready in _specified(cls):
        value = getattr(config, name)
        if ready(value):
            continue
        checked = check_value(hint, meta, value, f"{cls.__name__}.{name}")
        if checked is not value:
            object.__setattr__(config, name, checked)


def check_argument(value: object, where: str, hint: Any = float, **limits: Any) -> Any:
    """A function argument (not a config field) checked and normalised like a field.

    For the few arguments of methods that carry a limit (a time step, a position), so
    they fail with the same errors and wording as fields, e.g.
    ``check_argument(dt, "WindModel.dt", low=0.0, low_open=True)``.

    Parameters
    ----------
    value : object
        The argument.
    where : str
        ``Class.method.argument`` (or ``Class.argument``), for the message.
    hint : type hint
        The argument's type, as a field annotation (default ``float``).
    **limits
        Keyword arguments of :func:`meta_of` (``unit``, ``low``, ``high``, ...).

    Returns
    -------
    object
        ``value`` normalised as :func:`check_value` does.
    """
    return check_value(hint, meta_of("", **limits), value, where)


def from_mapping(cls: type[T], values: object) -> T:
    """``cls(**values)`` for a dataclass, rejecting non-mappings and unknown keys by name.

    Raises
    ------
    InvalidType
        When ``values`` is not a mapping.
    InvalidValue
        For keys that are not fields of ``cls`` (the message lists the allowed keys),
        and for whatever ``cls`` itself rejects.
    """
    if not isinstance(values, Mapping):
        raise InvalidType(f"{cls.__name__} expects a mapping of its fields, got "
                          f"{type(values).__name__}")
    known = tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(known), key=str)
    if unknown:
        raise InvalidValue(f"unknown {cls.__name__} key(s) {unknown}; allowed keys: "
                           f"{', '.join(known)}")
    kwargs: dict[str, Any] = dict(values)
    return cls(**kwargs)
