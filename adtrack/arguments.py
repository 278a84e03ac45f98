"""``argparse`` types shared by the ``adtrack`` sub-commands, the benchmarks and the examples.

Each raises :class:`argparse.ArgumentTypeError` naming the offending text; argparse
prints it as ``argument --name: <message>`` and exits with status 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: Exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130


def image_size(text: str) -> tuple[int, int]:
    """Parse ``"WxH"`` (e.g. ``"320x240"``) into ``(width, height)`` pixels, both >= 1."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH in pixels, e.g. 320x240, "
                                         f"got {text!r}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"size must be at least 1x1 pixels, got {text!r}")
    return width, height


def integer_at_least(low: int) -> Callable[[str], int]:
    """An argparse type accepting integers ``>= low`` (e.g. 0 for seeds, 1 for counts)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, "
                                             f"got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value

    parse.__name__ = f"integer_at_least_{low}"
    return parse


def integer_between(low: int, high: int, unit: str = "") -> Callable[[str], int]:
    """An argparse type accepting integers in ``[low, high]`` (a count with a hard limit).

    ``unit`` names what is counted in the message (``"at most 10000 frames"``).
    """
    at_least = integer_at_least(low)

    def parse(text: str) -> int:
        value = at_least(text)
        if value > high:
            what = f" {unit}" if unit else ""
            raise argparse.ArgumentTypeError(f"at most {high}{what}, got {value}")
        return value

    parse.__name__ = f"integer_between_{low}_{high}"
    return parse


def image_size_within(low: int, high: int) -> Callable[[str], tuple[int, int]]:
    """An argparse type like :func:`image_size` with each side in ``[low, high]`` pixels."""
    def parse(text: str) -> tuple[int, int]:
        width, height = image_size(text)
        if not (low <= width <= high and low <= height <= high):
            raise argparse.ArgumentTypeError(f"each side must be {low} to {high} pixels, "
                                             f"got {text!r}")
        return width, height

    parse.__name__ = f"image_size_within_{low}_{high}"
    return parse
