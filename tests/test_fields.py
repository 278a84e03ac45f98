"""The one field mechanism (adtrack.fields): constraints next to each field, one error policy."""

from __future__ import annotations

import dataclasses
import re
import typing
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pytest

from adtrack.errors import InputError
from adtrack.fields import (
    InvalidField,
    InvalidFieldType,
    check_argument,
    check_fields,
    check_value,
    describe_type,
    field_rows,
    from_mapping,
    invalid,
    like,
    required,
    spec,
    spec_factory,
)


@dataclass(frozen=True)
class Lens:
    """A small config written the way every config of the project is."""

    f_number: float = spec(1.6, "Aperture.", low=0.5, high=64.0)
    focal_mm: float = spec(4.0, "Focal length.", unit="mm", low=0.0, low_open=True)
    blades: int = spec(6, "Aperture blades.", low=3, high=16)
    mode: str = spec("auto", "Exposure mode.", choices=("auto", "manual"))
    coated: bool = spec(True, "Anti-reflection coating.")
    tint: tuple[float, float, float] = spec((1.0, 1.0, 1.0), "Colour weights.", low=0.0)
    stops: tuple[float, ...] = spec((2.0,), "Marked f-stops.", low=0.5, min_items=1)
    note: str | None = spec(None, "Free text.")
    unchecked: object = None

    def __post_init__(self) -> None:
        check_fields(self)
        if self.f_number > 8 * self.focal_mm:
            invalid(self, "f_number", f"at most 8 x focal_mm ({8 * self.focal_mm:g})")


def test_defaults_pass_and_the_message_names_class_field_and_value() -> None:
    Lens()
    with pytest.raises(InvalidField, match=r"^Lens\.f_number must be a number in \[0\.5, 64\], "
                                           r"got 100$"):
        Lens(f_number=100)


@pytest.mark.parametrize(("kwargs", "error", "where"), [
    ({"f_number": "wide"}, InvalidFieldType, "Lens.f_number"),
    ({"f_number": True}, InvalidFieldType, "Lens.f_number"),  # a bool is not a number
    ({"f_number": float("nan")}, InvalidField, "Lens.f_number"),
    ({"focal_mm": 0.0}, InvalidField, "Lens.focal_mm"),  # open bound
    ({"blades": 6.5}, InvalidFieldType, "Lens.blades"),
    ({"blades": 17}, InvalidField, "Lens.blades"),
    ({"mode": "sport"}, InvalidField, "Lens.mode"),
    ({"mode": 3}, InvalidFieldType, "Lens.mode"),
    ({"coated": 1}, InvalidFieldType, "Lens.coated"),
    ({"tint": (1.0, 1.0)}, InvalidField, "Lens.tint"),
    ({"tint": (1.0, -0.1, 1.0)}, InvalidField, "Lens.tint[1]"),
    ({"tint": "red"}, InvalidFieldType, "Lens.tint"),
    ({"stops": ()}, InvalidField, "Lens.stops"),
    ({"note": 5}, InvalidFieldType, "Lens.note"),
])
def test_bad_values_and_types_raise_the_projects_errors(kwargs: dict, error: type,
                                                        where: str) -> None:
    with pytest.raises(error) as caught:
        Lens(**kwargs)
    assert caught.value.where == where
    assert isinstance(caught.value, InputError)
    assert issubclass(error, ValueError if error is InvalidField else TypeError)


def test_cross_field_check_reads_like_a_field_check() -> None:
    with pytest.raises(InvalidField, match=r"Lens\.f_number must be at most 8 x focal_mm "
                                           r"\(8\), got 9"):
        Lens(f_number=9.0, focal_mm=1.0)


def test_values_are_normalised_so_frozen_configs_stay_hashable() -> None:
    lens = Lens(f_number=2, blades=np.int64(7), tint=[0.5, 1, np.float32(0.25)],
                stops=np.array([1.4, 2.8]), coated=np.bool_(False))
    assert type(lens.f_number) is float and lens.f_number == 2.0
    assert type(lens.blades) is int and lens.blades == 7
    assert lens.tint == (0.5, 1.0, 0.25) and all(type(v) is float for v in lens.tint)
    assert lens.stops == (1.4, 2.8)
    assert lens.coated is False
    hash(lens)
    assert Lens(f_number=2) == Lens(f_number=2.0)


def test_fields_without_a_spec_are_not_checked() -> None:
    assert Lens(unchecked=object()).unchecked is not None


def test_describe_and_rows_come_from_the_same_metadata() -> None:
    hints = {"f_number": float, "note": str | None, "stops": tuple[float, ...]}
    meta = {f.name: f.metadata for f in dataclasses.fields(Lens)}
    assert describe_type(hints["f_number"], meta["f_number"]) == "a number in [0.5, 64]"
    assert describe_type(hints["note"], meta["note"]) == "a string or null"
    assert describe_type(hints["stops"], meta["stops"]) == \
        "a list of at least 1 of (a number in [0.5, inf))"
    rows = {row["name"]: row for row in field_rows(Lens)}
    assert "unchecked" not in rows
    assert rows["focal_mm"] == {"name": "focal_mm", "allowed": "a number in (0, inf)",
                                "default": "4.0", "unit": "mm", "doc": "Focal length."}


@dataclass(frozen=True)
class Section:
    name: str = required("A name.")
    extra: Mapping[str, float] = dataclasses.field(default_factory=dict)


def test_from_mapping_names_unknown_keys_and_requires_a_mapping() -> None:
    assert from_mapping(Section, {"name": "a"}).name == "a"
    with pytest.raises(ValueError, match=r"unknown Section key\(s\) \['nmae'\]; allowed keys: "
                                         r"name, extra"):
        from_mapping(Section, {"nmae": "a"})
    with pytest.raises(TypeError, match="expects a mapping"):
        from_mapping(Section, ["name"])


@dataclass(frozen=True)
class LensSection:
    """A section exposing Lens fields (as scenario sections expose simulator configs)."""

    f_number: float | None = like(Lens, "f_number", optional=True)
    blades: int = like(Lens, "blades", doc="Blades of the iris.")


def test_like_repeats_the_source_spec_and_default() -> None:
    rows = {row["name"]: row for row in field_rows(LensSection)}
    assert rows["f_number"]["allowed"] == "a number in [0.5, 64] or null"
    assert rows["f_number"]["default"] == "null" and rows["f_number"]["doc"] == "Aperture."
    assert rows["blades"]["default"] == "6" and rows["blades"]["doc"] == "Blades of the iris."
    assert rows["blades"]["allowed"] == "an integer in [3, 16]"
    with pytest.raises(ValueError, match="Lens has no specified field 'unchecked'"):
        like(Lens, "unchecked")


def test_check_argument_checks_a_function_argument_like_a_field() -> None:
    assert check_argument(2, "Wind.dt", low=0.0, low_open=True) == 2.0
    assert check_argument(np.array([1, 2.5, 3]), "Quad.reset.position",
                          tuple[float, float, float]) == (1.0, 2.5, 3.0)
    with pytest.raises(InvalidField, match=r"^Wind\.dt must be a number in \(0, inf\), got 0$"):
        check_argument(0, "Wind.dt", low=0.0, low_open=True)
    with pytest.raises(InvalidField, match=r"Quad\.reset\.position must be a list of 3 numbers, "
                                           r"got 2 items"):
        check_argument((1.0, 2.0), "Quad.reset.position", tuple[float, float, float])
    with pytest.raises(InvalidFieldType, match=r"Wind\.dt must be a number, got '1' \(str\)"):
        check_argument("1", "Wind.dt")


@dataclass(frozen=True)
class Mount:
    """A config holding one of two config classes (as TargetSpec.motion holds a motion)."""

    lens: Lens | LensSection = required("The lens.")

    def __post_init__(self) -> None:
        check_fields(self)


def test_a_union_of_config_classes_names_the_classes() -> None:
    assert Mount(Lens()).lens == Lens()
    with pytest.raises(InvalidFieldType, match=r"^Mount\.lens must be a Lens or LensSection, "
                                               r"got 'f2' \(str\)$"):
        Mount("f2")  # type: ignore[arg-type]


@dataclass(frozen=True)
class Camera:
    """A config holding another config (as CameraConfig holds a GimbalConfig)."""

    lens: Lens = spec_factory(Lens, "The lens.")

    def __post_init__(self) -> None:
        check_fields(self)


def test_a_nested_config_field_asks_for_an_instance() -> None:
    assert Camera().lens == Lens()
    for value, shown_as in ((None, "null"), ({"f_number": 2.0}, "{'f_number': 2.0} (dict)")):
        with pytest.raises(InvalidFieldType) as caught:
            Camera(lens=value)  # type: ignore[arg-type]
        assert str(caught.value) == f"Camera.lens must be a Lens, got {shown_as}"


FAST_CASES = [0.0, 0.5, 64.0, 0.49, 64.5, 1.6, 2, float("nan"), float("inf"), -float("inf"),
              True, None, np.float64(2.0), "2", (1.0, 1.0, 1.0), [1.0, 1.0, 1.0],
              (1.0, -0.1, 1.0), (1.0, 1.0), (2.0,), (), 6, 3, 17, "auto", "sport"]


@pytest.mark.parametrize("name", ["f_number", "focal_mm", "blades", "mode", "coated", "tint",
                                  "stops", "note"])
def test_checking_a_config_gives_what_check_value_gives(name: str) -> None:
    # check_fields takes a shortcut for values already of the exact type and in range;
    # whatever the value, the outcome must be check_value's: the same value and type,
    # or the same error.
    field = next(f for f in dataclasses.fields(Lens) if f.name == name)
    hint = typing.get_type_hints(Lens)[name]
    others = {} if name == "focal_mm" else {"focal_mm": 100.0}  # no cross-field failure
    for value in FAST_CASES:
        try:
            expected = check_value(hint, field.metadata, value, f"Lens.{name}")
        except (InvalidField, InvalidFieldType) as error:
            with pytest.raises(type(error), match=f"^{re.escape(str(error))}$"):
                Lens(**others, **{name: value})
            continue
        got = getattr(Lens(**others, **{name: value}), name)
        assert got == expected and type(got) is type(expected), (name, value)
        if isinstance(got, tuple):
            assert [type(v) for v in got] == [type(v) for v in expected]
