"""Shared argparse types (adtrack.arguments) and the commands that use them."""

from __future__ import annotations

import argparse

import pytest

from adtrack.arguments import image_size, image_size_within, integer_at_least, integer_between
from scenarios.cli import main


def test_image_size() -> None:
    assert image_size("320x240") == (320, 240)
    assert image_size("64X48") == (64, 48)
    for bad, message in (("320", "WxH"), ("axb", "WxH"), ("0x240", "at least 1x1"),
                         ("320x-1", "at least 1x1")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            image_size(bad)


def test_integer_at_least() -> None:
    seed, count = integer_at_least(0), integer_at_least(1)
    assert (seed("0"), count("3")) == (0, 3)
    with pytest.raises(argparse.ArgumentTypeError, match=r">= 1, got 0"):
        count("0")
    with pytest.raises(argparse.ArgumentTypeError, match=r">= 0, got '1.5'"):
        seed("1.5")


@pytest.mark.parametrize("argv, message", [
    (["demo", "--size", "640"], "argument --size: size must be WxH"),
    (["bench", "--workers", "-1"], "argument --workers: expected an integer >= 0, got -1"),
    (["run", "--seed", "x"], "argument --seed: expected an integer >= 0, got 'x'"),
    (["sweep", "urban_night_car", "--workers", "0", "--out", "o"],
     "argument --workers: expected an integer >= 1, got 0"),
])
def test_commands_name_the_bad_argument(argv: list[str], message: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_bounded_integers_and_sizes_name_the_limit():
    frames = integer_between(2, 10, "frames")
    assert frames("2") == 2 and frames("10") == 10
    with pytest.raises(argparse.ArgumentTypeError, match="at most 10 frames, got 11"):
        frames("11")
    with pytest.raises(argparse.ArgumentTypeError, match=">= 2"):
        frames("1")
    size = image_size_within(16, 64)
    assert size("16x64") == (16, 64)
    for bad in ("15x20", "20x65"):
        with pytest.raises(argparse.ArgumentTypeError, match="each side must be 16 to 64"):
            size(bad)
