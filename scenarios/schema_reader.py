"""The scenario reader: a YAML document checked against the schema dataclasses.

The mechanism behind :mod:`scenarios.schema`, without the schema itself: the field
metadata that the section dataclasses carry (documentation, unit, range, choices), the
:class:`Reader` that checks a parsed document against them and builds the dataclasses,
:class:`ScenarioError` and the wrapping of simulator errors into it (:class:`Rewrap`),
the bounded excerpts of offending values in messages, and the bounded YAML loading
(:data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH`, :data:`MAX_NODES`, duplicate keys, UTF-8).
The public names are re-exported by :mod:`scenarios.schema`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from adtrack.errors import InvalidValue
from adtrack.fields import (
    MAX_EXCERPT_CHARS,
    InvalidField,
    InvalidFieldType,
    check_value,
    describe_type,
    excerpt,
    public_keys,
    shown,
)

#: Largest scenario file read, bytes (refused before parsing). The built-in files are
#: under 5 KiB; PyYAML's pure-Python parser reads about 100 KiB/s, so this bounds the
#: parse to a few seconds.
MAX_FILE_BYTES = 256 * 1024
#: Deepest nesting of mappings and lists, counting the document as level 1 (the
#: schema's deepest key, ``targets[i].motion.waypoints[j][k]``, is at level 6).
MAX_DEPTH = 32
#: Most values (mappings, lists and scalars) in a document with every alias expanded.
MAX_NODES = 100_000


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


class Rewrap:
    """Context manager turning a simulator ValueError/TypeError into a ScenarioError."""

    def __init__(self, source: str, path: str,
                 allowed: str = "what the message before states") -> None:
        self.source, self.path, self.allowed = source, path, allowed

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type | None, exc: BaseException | None, tb: object) -> None:
        if isinstance(exc, (ValueError, TypeError)) and not isinstance(exc, ScenarioError):
            raise ScenarioError(self.source, self.path, f"rejected: {clip(str(exc))}",
                                self.allowed) from exc



# ----------------------------------------------------------------------------- field metadata


def no_overrides() -> Mapping[str, Any]:
    """An empty read-only mapping (the default of a section's ``overrides``)."""
    return MappingProxyType({})


REQUIRED = dataclasses.MISSING


# ----------------------------------------------------------------------------- validation


def section_values(section: object) -> dict[str, Any]:
    """Field values of a schema dataclass (no recursion)."""
    return {f.name: getattr(section, f.name) for f in fields(section)}  # type: ignore[arg-type]


class Reader:
    """Checks a YAML document against the schema dataclasses, naming file and key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str, allowed: str) -> typing.NoReturn:
        """Raise :class:`ScenarioError` for the value at key ``path``."""
        raise ScenarioError(self.source, path, problem, allowed)

    def section(self, cls: type, data: object, path: str) -> Any:
        """The section dataclass ``cls`` built from the mapping ``data`` at key ``path``."""
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {shown(data)}", describe_type(cls, {}))
        hints = typing.get_type_hints(cls)
        known = public_keys(cls)
        extra_cls = getattr(cls, "EXTRA", None)
        extra_names = [f.name for f in fields(extra_cls)] if extra_cls else []
        values: dict[str, Any] = {}
        overrides: dict[str, Any] = {}
        for key, value in data.items():
            sub = f"{path}.{key_text(key)}" if path else key_text(key)
            if key in known:
                values[key] = self.value(hints[key], field_meta(cls, key), value, sub)
            elif extra_cls is not None and key in extra_names:
                overrides[key] = self.override(extra_cls, key, value, sub)
            else:
                allowed = [*known, f"any {extra_cls.__name__} field ({', '.join(extra_names)})"
                           ] if extra_cls else known
                self.fail(sub, f"unknown key {excerpt(key)}", ", ".join(allowed))
        for f in fields(cls):
            if f.default is REQUIRED and f.default_factory is REQUIRED and \
                    not f.metadata.get("internal") and f.name not in values:
                sub = f"{path}.{f.name}" if path else f.name
                self.fail(sub, "missing required key", describe_type(hints[f.name], f.metadata))
        if extra_cls:
            values["overrides"] = MappingProxyType(overrides)
        try:
            return cls(**values)
        except (InvalidField, InvalidFieldType) as exc:  # a limit between its fields
            field_name = exc.where.removeprefix(f"{cls.__name__}.")
            if field_name == exc.where:
                raise
            self.fail(f"{path}.{field_name}" if path else field_name, exc.problem, exc.allowed)

    def value(self, hint: Any, meta: Mapping[str, Any], data: object, path: str) -> Any:
        """``data`` checked against a field (:func:`adtrack.fields.check_value`), sections built.

        A mapping field whose metadata names ``keys_of`` (a config class) takes that
        class's fields as its keys (:meth:`config_keys`).
        """
        keys_of = meta.get("keys_of")
        if keys_of is not None:
            return self.config_keys(keys_of, data, path)
        try:
            return check_value(hint, meta, data, path, nested=self.nested)
        except (InvalidField, InvalidFieldType) as exc:
            self.fail(exc.where, exc.problem, exc.allowed)

    def override(self, config: type, name: str, data: object, path: str) -> Any:
        """``data`` for field ``name`` of ``config`` (a section's ``EXTRA`` class) at ``path``.

        Checked against the field's spec when it has one, so a bad value is reported at
        its key; cross-field limits are the config's own, checked when it is built. The
        value is kept as written (frozen YAML data: ``2`` stays ``2``, so a scenario's
        dump and its sweep digest do not depend on the check), except that a field
        holding a config (``TrackerConfig.plus``) takes a mapping of that config's fields
        and holds the config built from it.
        """
        meta = field_meta(config, name)
        if "doc" not in meta:
            return freeze(data)
        checked = self.value(typing.get_type_hints(config)[name], meta, freeze(data), path)
        return checked if dataclasses.is_dataclass(checked) else freeze(data)

    def config_keys(self, config: type, data: object, path: str) -> Mapping[str, Any]:
        """A read-only mapping of fields of ``config`` (a scenario's ``controller``, ``mavlink``).

        Each key must be a field of ``config`` and each value satisfy its spec
        (:meth:`override`), reported at ``path.key``; limits between keys are the
        config's own, checked when it is built.
        """
        names = [f.name for f in fields(config)]
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {shown(data)}",
                      f"a mapping of {config.__name__} fields")
        values = {}
        for key, value in data.items():
            sub = f"{path}.{key_text(key)}"
            if key not in names:
                self.fail(sub, f"unknown key {excerpt(key)}", ", ".join(names))
            values[key] = self.override(config, key, value, sub)
        return MappingProxyType(values)

    def nested(self, hint: Any, data: object, path: str) -> Any:
        """A section, a tagged union of sections, or a frozen mapping from YAML data."""
        if hint is Mapping or typing.get_origin(hint) is Mapping:
            if not isinstance(data, Mapping):
                self.fail(path, f"expected a mapping, got {shown(data)}", "a mapping")
            return freeze(data)
        if typing.get_origin(hint) in (typing.Union, types.UnionType):
            return self.tagged(typing.get_args(hint), data, path)
        return self.section(hint, data, path)

    def tagged(self, options: tuple[Any, ...], data: object, path: str) -> Any:
        """The one of ``options`` whose ``TAG`` is ``data['type']``, built from ``data``."""
        tags = {cls.TAG: cls for cls in options}
        allowed = ", ".join(repr(t) for t in tags)
        if not isinstance(data, Mapping):
            self.fail(path, f"expected a mapping, got {shown(data)}", f"a mapping with 'type': "
                      f"{allowed}")
        if "type" not in data:
            self.fail(f"{path}.type", "missing required key", allowed)
        tag = data["type"]
        if not isinstance(tag, str) or tag not in tags:
            self.fail(f"{path}.type", f"got {shown(tag)}", allowed)
        return self.section(tags[tag], {k: v for k, v in data.items() if k != "type"}, path)


def field_meta(cls: type, name: str) -> Mapping[str, Any]:
    """The metadata of field ``name`` of dataclass ``cls``."""
    return next(f.metadata for f in fields(cls) if f.name == name)


def key_text(key: object) -> str:
    """A mapping key as written in a key path (an excerpt when long or not a string)."""
    if isinstance(key, str) and len(key) <= 60:
        return key
    return excerpt(key)


def clip(text: str) -> str:
    """``text`` cut to a few excerpts' length (a simulator message quoting a big value)."""
    limit = 4 * MAX_EXCERPT_CHARS
    return text if len(text) <= limit else text[:limit - 3] + "..."


def freeze(value: object) -> Any:
    """YAML lists -> tuples, mappings -> read-only mappings (recursively)."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(freeze(v) for v in value)
    return value


def dump(value: object) -> Any:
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
                out.update(dump(item))
            else:
                out[f.name] = dump(item)
        return out
    if isinstance(value, Mapping):
        return {k: dump(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [dump(v) for v in value]
    return value


# ----------------------------------------------------------------------------- bounded loading


BOUNDS_ALLOWED = (f"a scenario document of at most {MAX_FILE_BYTES // 1024} KiB, "
                   f"{MAX_DEPTH} levels of nesting and {MAX_NODES:,} values with every "
                   f"alias expanded (docs/bad_input.md)")


def _children(value: object) -> list[Any] | None:
    """The contained values of a mapping (its keys and values) or list; None for a scalar."""
    if isinstance(value, Mapping):
        return [*value.keys(), *value.values()]
    if isinstance(value, (list, tuple, set, frozenset)):
        return list(value)
    return None


def bounds_problem(data: object) -> str | None:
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
    measured afterwards on the data (:func:`bounds_problem`).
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
                               BOUNDS_ALLOWED)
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
                    raise _Refused(f"duplicate key {excerpt(key)} on line {line} (first on "
                                   f"line {first[key]})", "each key once in a mapping")
                first[key] = line
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: Path) -> Any:
    """The YAML document of ``path``, read within the bounds (see the module docstring)."""
    source = str(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has {size:,} bytes, more than "
                            f"{MAX_FILE_BYTES:,}", BOUNDS_ALLOWED)
    with path.open("rb") as stream:
        raw = stream.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"refused: the file has more than "
                            f"{MAX_FILE_BYTES:,} bytes", BOUNDS_ALLOWED)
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
        raise ScenarioError(source, "", f"not valid YAML: {clip(str(exc))}",
                            "a YAML mapping") from exc
    except (ValueError, TypeError, OverflowError) as exc:  # a scalar the constructor rejects
        raise ScenarioError(source, "", f"not valid YAML: {clip(str(exc))}",
                            "a YAML mapping") from exc
    finally:
        loader.dispose()
