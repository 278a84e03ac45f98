"""The scenario reader: a YAML document checked against the schema dataclasses.

The mechanism behind :mod:`scenarios.schema`, without the schema itself: the field
metadata that the section dataclasses carry (documentation, unit, range, choices), the
:class:`_Reader` that checks a parsed document against them and builds the dataclasses,
:class:`ScenarioError` and the wrapping of simulator errors into it (:class:`_Rewrap`),
the bounded excerpts of offending values in messages, and the bounded YAML loading
(:data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH`, :data:`MAX_NODES`, duplicate keys, UTF-8).
The public names are re-exported by :mod:`scenarios.schema`.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from collections.abc import Mapping
from dataclasses import field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from adtrack.errors import InvalidType, InvalidValue

#: Largest scenario file read, bytes (refused before parsing). The built-in files are
#: under 5 KiB; PyYAML's pure-Python parser reads about 100 KiB/s, so this bounds the
#: parse to a few seconds.
MAX_FILE_BYTES = 256 * 1024
#: Deepest nesting of mappings and lists, counting the document as level 1 (the
#: schema's deepest key, ``targets[i].motion.waypoints[j][k]``, is at level 6).
MAX_DEPTH = 32
#: Most values (mappings, lists and scalars) in a document with every alias expanded.
MAX_NODES = 100_000
#: Longest excerpt of an offending value in an error message, characters.
MAX_EXCERPT_CHARS = 120


class ScenarioError(InvalidValue):
    """A scenario file that does not match the schema.

    Attributes
    ----------
    source : str
        The file (or ``"<mapping>"`` for an in-memory mapping).
    path : str
        Key path of the offending value, e.g. ``targets[0].motion.cruise_speed_mps``
        (empty for the whole document).
    problem : str
        What is wrong.
    allowed : str
        The allowed values or keys.
    """

    def __init__(self, source: str, path: str, problem: str, allowed: str) -> None:
        self.source = source
        self.path = path
        self.problem = problem
        self.allowed = allowed
        where = f"{source}: {path}" if path else source
        super().__init__(f"{where}: {problem}; allowed: {allowed}")


class _Rewrap:
    """Context manager turning a simulator ValueError/TypeError into a ScenarioError."""

    def __init__(self, source: str, path: str,
                 allowed: str = "what the message before states") -> None:
        self.source, self.path, self.allowed = source, path, allowed

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type | None, exc: BaseException | None, tb: object) -> None:
        if isinstance(exc, (ValueError, TypeError)) and not isinstance(exc, ScenarioError):
            raise ScenarioError(self.source, self.path, f"rejected: {_clip(str(exc))}",
                                self.allowed) from exc



# ----------------------------------------------------------------------------- field metadata


def _meta_of(doc: str, *, unit: str = "", low: float | None = None, high: float | None = None,
             low_open: bool = False, high_open: bool = False,
             choices: tuple[str, ...] | None = None, min_items: int = 0) -> dict[str, Any]:
    """Field metadata: documentation and the allowed range or choices.

    ``low``/``high`` bound every number in the value (scalars and vector elements);
    ``choices`` lists the allowed strings; ``min_items`` is the least list length.
    """
    return {"doc": doc, "unit": unit, "low": low, "high": high, "low_open": low_open,
            "high_open": high_open, "choices": choices, "min_items": min_items}


def _key(default: Any, doc: str, **limits: Any) -> Any:
    """A schema field with a hashable default (scalar, tuple or None); see :func:`_meta_of`."""
    return field(default=default, metadata=_meta_of(doc, **limits))


def _required(doc: str, **limits: Any) -> Any:
    """A schema field without a default."""
    return field(metadata=_meta_of(doc, **limits))


def _no_overrides() -> Mapping[str, Any]:
    return MappingProxyType({})


_REQUIRED = dataclasses.MISSING


# ----------------------------------------------------------------------------- validation


def _values(section: object) -> dict[str, Any]:
    """Field values of a schema dataclass (no recursion)."""
    return {f.name: getattr(section, f.name) for f in fields(section)}  # type: ignore[arg-type]


def _strip_none(hint: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; other hints -> ``(hint, False)``."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = tuple(a for a in args if a is not type(None))
        return (rest[0] if len(rest) == 1 else typing.Union[rest]), True  # noqa: UP007
    return hint, False


def _range_text(meta: Mapping[str, Any]) -> str:
    low, high = meta.get("low"), meta.get("high")
    if low is None and high is None:
        return ""
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{'(' if meta.get('low_open') or low is None else '['}{lo}, {hi}" \
           f"{')' if meta.get('high_open') or high is None else ']'}"


def describe_type(hint: Any, meta: Mapping[str, Any]) -> str:
    """Human-readable allowed values of a field (used in errors and in the docs)."""
    inner, optional = _strip_none(hint)
    text = _describe(inner, meta)
    return f"{text} or null" if optional else text


def _describe(hint: Any, meta: Mapping[str, Any]) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    span = _range_text(meta)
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
        return "a mapping with 'type': " + ", ".join(repr(a.TAG) for a in args)
    if hint is Mapping or origin is Mapping:
        return "a mapping"
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        extra = getattr(hint, "EXTRA", None)
        more = f" or any {extra.__name__} field" if extra is not None else ""
        return "a mapping with keys " + ", ".join(_keys(hint)) + more
    return str(hint)


def _keys(cls: type) -> list[str]:
    return [f.name for f in fields(cls) if not f.metadata.get("internal")
            and f.name != "overrides"]


class _Reader:
    """Checks a YAML document against the schema dataclasses, naming file and key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str, allowed: str) -> typing.NoReturn:
        raise ScenarioError(self.source, path, problem, allowed)

    def section(self, cls: type, data: object, path: str) -> Any:
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {_show(data)}", _describe(cls, {}))
        hints = typing.get_type_hints(cls)
        known = _keys(cls)
        extra_cls = getattr(cls, "EXTRA", None)
        extra_names = [f.name for f in fields(extra_cls)] if extra_cls else []
        values: dict[str, Any] = {}
        overrides: dict[str, Any] = {}
        for key, value in data.items():
            sub = f"{path}.{_key_text(key)}" if path else _key_text(key)
            if key in known:
                values[key] = self.value(hints[key], _meta(cls, key), value, sub)
            elif key in extra_names:
                overrides[key] = _freeze(value)
            else:
                allowed = [*known, f"any {extra_cls.__name__} field ({', '.join(extra_names)})"
                           ] if extra_cls else known
                self.fail(sub, f"unknown key {_excerpt(key)}", ", ".join(allowed))
        for f in fields(cls):
            if f.default is _REQUIRED and f.default_factory is _REQUIRED and \
                    not f.metadata.get("internal") and f.name not in values:
                sub = f"{path}.{f.name}" if path else f.name
                self.fail(sub, "missing required key", describe_type(hints[f.name], f.metadata))
        if extra_cls:
            values["overrides"] = MappingProxyType(overrides)
        return cls(**values)

    def value(self, hint: Any, meta: Mapping[str, Any], data: object, path: str) -> Any:
        inner, optional = _strip_none(hint)
        if data is None:
            if optional:
                return None
            self.fail(path, "got null", describe_type(hint, meta))
        allowed = describe_type(hint, meta)
        origin, args = typing.get_origin(inner), typing.get_args(inner)
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            return self.section(inner, data, path)
        if origin in (typing.Union, types.UnionType):
            return self.tagged(args, data, path)
        if inner is Mapping or origin is Mapping:
            if not isinstance(data, Mapping):
                self.fail(path, f"expected a mapping, got {_show(data)}", allowed)
            return _freeze(data)
        if origin is tuple:
            return self.sequence(args, meta, data, path, allowed)
        return self.scalar(inner, meta, data, path, allowed)

    def tagged(self, options: tuple[Any, ...], data: object, path: str) -> Any:
        tags = {cls.TAG: cls for cls in options}
        allowed = ", ".join(repr(t) for t in tags)
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {_show(data)}", f"a mapping with 'type': "
                      f"{allowed}")
        if "type" not in data:
            self.fail(f"{path}.type", "missing required key", allowed)
        tag = data["type"]
        if not isinstance(tag, str) or tag not in tags:
            self.fail(f"{path}.type", f"got {_show(tag)}", allowed)
        return self.section(tags[tag], {k: v for k, v in data.items() if k != "type"}, path)

    def sequence(self, args: tuple[Any, ...], meta: Mapping[str, Any], data: object,
                 path: str, allowed: str) -> tuple[Any, ...]:
        if not isinstance(data, (list, tuple)):
            self.fail(path, f"expected a list, got {_show(data)}", allowed)
        if len(args) == 2 and args[1] is Ellipsis:
            least = meta.get("min_items") or 0
            if len(data) < least:
                self.fail(path, f"got {len(data)} items", allowed)
            return tuple(self.value(args[0], meta, item, f"{path}[{i}]")
                         for i, item in enumerate(data))
        if len(data) != len(args):
            self.fail(path, f"got {len(data)} items", allowed)
        return tuple(self.value(a, meta, item, f"{path}[{i}]")
                     for i, (a, item) in enumerate(zip(args, data, strict=True)))

    def scalar(self, hint: Any, meta: Mapping[str, Any], data: object, path: str,
               allowed: str) -> Any:
        if hint is bool:
            if not isinstance(data, bool):
                self.fail(path, f"got {_show(data)}", allowed)
            return data
        if hint is str:
            if not isinstance(data, str):
                self.fail(path, f"got {_show(data)}", allowed)
            choices = meta.get("choices")
            if choices and data not in choices:
                self.fail(path, f"got {_excerpt(data)}", allowed)
            return data
        if hint is int:
            if isinstance(data, bool) or not isinstance(data, int):
                self.fail(path, f"got {_show(data)}", allowed)
            number: float = data
        elif hint is float:
            if isinstance(data, bool) or not isinstance(data, (int, float)):
                self.fail(path, f"got {_show(data)}", allowed)
            try:
                number = float(data)
            except OverflowError:  # an integer beyond the float range
                self.fail(path, f"got {_excerpt(data)}", allowed)
        else:
            raise InvalidType(f"unsupported schema type {hint!r} at {path}")
        low, high = meta.get("low"), meta.get("high")
        bad = not math.isfinite(number)
        if low is not None:
            bad |= number <= low if meta.get("low_open") else number < low
        if high is not None:
            bad |= number >= high if meta.get("high_open") else number > high
        if bad:
            self.fail(path, f"got {_excerpt(data)}", allowed)
        return number


def _meta(cls: type, name: str) -> Mapping[str, Any]:
    return next(f.metadata for f in fields(cls) if f.name == name)


def _show(value: object) -> str:
    kind = "null" if value is None else type(value).__name__
    return f"{_excerpt(value)} ({kind})"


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


def _excerpt(value: object) -> str:
    """A bounded repr of ``value`` (at most :data:`MAX_EXCERPT_CHARS` characters)."""
    text = _EXCERPT.repr(value)
    if len(text) > MAX_EXCERPT_CHARS:
        text = text[:MAX_EXCERPT_CHARS - 3] + "..."
    return text


def _key_text(key: object) -> str:
    """A mapping key as written in a key path (an excerpt when long or not a string)."""
    if isinstance(key, str) and len(key) <= 60:
        return key
    return _excerpt(key)


def _clip(text: str) -> str:
    """``text`` cut to a few excerpts' length (a simulator message quoting a big value)."""
    limit = 4 * MAX_EXCERPT_CHARS
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _freeze(value: object) -> Any:
    """YAML lists -> tuples, mappings -> read-only mappings (recursively)."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def _dump(value: object) -> Any:
    """Schema objects -> plain YAML-ready data (inverse of the reader)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        tag = getattr(value, "TAG", None)
        if tag is not None:
            out["type"] = tag
        for f in fields(value):
            if f.metadata.get("internal"):
                continue
            item = getattr(value, f.name)
            if f.name == "overrides" and getattr(value, "EXTRA", None) is not None:
                out.update(_dump(item))
            else:
                out[f.name] = _dump(item)
        return out
    if isinstance(value, Mapping):
        return {k: _dump(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_dump(v) for v in value]
    return value


# ----------------------------------------------------------------------------- bounded loading


_BOUNDS_ALLOWED = (f"a scenario document of at most {MAX_FILE_BYTES // 1024} KiB, "
                   f"{MAX_DEPTH} levels of nesting and {MAX_NODES:,} values with every "
                   f"alias expanded (docs/bad_input.md)")


def _children(value: object) -> list[Any] | None:
    """The contained values of a mapping (its keys and values) or list; None for a scalar."""
    if isinstance(value, Mapping):
        return [*value.keys(), *value.values()]
    if isinstance(value, (list, tuple, set, frozenset)):
        return list(value)
    return None


def _bounds_problem(data: object) -> str | None:
    """Why ``data`` is past the bounds (:data:`MAX_DEPTH`, :data:`MAX_NODES`, a cycle), or None.

    YAML aliases make shared (or self-containing) Python objects; this counts the
    document as if every alias were expanded, in time proportional to the distinct
    objects, without expanding anything and without recursion.
    """
    sizes: dict[int, tuple[int, int]] = {}  # id -> (expanded values, depth)
    open_ids: set[int] = set()  # containers whose values are being measured
    stack: list[tuple[object, list[Any] | None, bool]] = [(data, _children(data), False)]
    while stack:
        value, children, measured = stack.pop()
        if children is None:
            continue
        key = id(value)
        if measured:
            open_ids.discard(key)
            count, depth = 1, 0
            for child in children:
                c, d = sizes.get(id(child), (1, 0)) if _children(child) is not None else (1, 0)
                count, depth = count + c, max(depth, d)
            depth += 1
            sizes[key] = (count, depth)
            if depth > MAX_DEPTH:
                return f"nested deeper than {MAX_DEPTH} levels (with aliases expanded)"
            if count > MAX_NODES:
                return f"more than {MAX_NODES:,} values with every alias expanded (an " \
                       f"alias bomb?)"
            continue
        if key in sizes:
            continue
        if key in open_ids:
            return "a value that contains itself (a recursive alias)"
        open_ids.add(key)
        stack.append((value, children, True))
        if len(open_ids) > MAX_DEPTH:
            return f"nested deeper than {MAX_DEPTH} levels"
        stack.extend((child, grand, False) for child in children
                     if (grand := _children(child)) is not None and id(child) not in sizes)
    return None


class _Refused(yaml.YAMLError):
    """A document the bounded loader will not read: ``problem`` and the ``allowed`` text."""

    def __init__(self, problem: str, allowed: str) -> None:
        super().__init__(problem)
        self.problem, self.allowed = problem, allowed


_MERGE_TAG = "tag:yaml.org,2002:merge"


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses nesting past :data:`MAX_DEPTH` and duplicate keys.

    The composer is recursive (one Python frame per level), so a deep ``[[[...``
    would end in a RecursionError; the depth is counted as it composes. Aliases are
    measured afterwards on the data (:func:`_bounds_problem`).
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise _Refused(f"refused: nested deeper than {MAX_DEPTH} levels (line {line})",
                               _BOUNDS_ALLOWED)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG or not isinstance(key_node, yaml.ScalarNode):
                    continue  # merged keys may be overridden; complex keys fail later
                key = self.construct_object(key_node)
                line = key_node.start_mark.line + 1
                if key in first:
                    raise _Refused(f"duplicate key {_excerpt(key)} on line {line} (first on "
                                   f"line {first[key]})", "each key once in a mapping")
                first[key] = line
        return super().construct_mapping(node, deep=deep)


def _read_yaml(path: Path) -> Any:
    """The YAML document of ``path``, read within the bounds (see the module docstring)."""
    source = str(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has {size:,} bytes, more than "
                            f"{MAX_FILE_BYTES:,}", _BOUNDS_ALLOWED)
    with path.open("rb") as stream:
        raw = stream.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has more than "
                            f"{MAX_FILE_BYTES:,} bytes", _BOUNDS_ALLOWED)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(source, "", f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at "
                            f"offset {exc.start} (line {line})",
                            "a UTF-8 YAML file") from None
    loader = _BoundedLoader(text)
    loader.name = source  # YAML error marks name the file
    try:
        return loader.get_single_data()
    except _Refused as exc:
        raise ScenarioError(source, "", exc.problem, exc.allowed) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "", f"not valid YAML: {_clip(str(exc))}",
                            "a YAML mapping") from exc
    except (ValueError, TypeError, OverflowError) as exc:  # a scalar the constructor rejects
        raise ScenarioError(source, "", f"not valid YAML: {_clip(str(exc))}",
                            "a YAML mapping") from exc
    finally:
        loader.dispose()
