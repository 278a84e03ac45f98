"""Dataset types: :class:`Sequence`, :class:`DatasetScan`, :class:`Problem`, :class:`DatasetError`.

A :class:`Sequence` holds frame paths and ground truth in **0-based** pixel coordinates,
``(x, y, w, h)`` float64 with NaN rows where the target is absent.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adtrack.errors import InvalidValue

__all__ = ["DatasetError", "DatasetScan", "Loader", "Problem", "Sequence"]


class DatasetError(InvalidValue):
    """A dataset file that cannot be used; the message names the file and line.

    Parameters
    ----------
    message : str
        What is wrong.
    path : path-like, optional
        The offending file or folder.
    line : int, optional
        1-based line number in ``path``.
    """

    def __init__(
        self, message: str, path: os.PathLike | str | None = None, line: int | None = None
    ):
        self.path = None if path is None else Path(path)
        self.line = line
        where = "" if path is None else f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(where + message)


@dataclass(frozen=True, eq=False)
class Sequence:
    """One annotated video.

    Attributes
    ----------
    name : str
        Sequence name, used for result files (``<name>.txt``).
    frames : tuple of Path
        Frame files in temporal order.
    ground_truth : ndarray, shape (N, 4), float64, read-only
        ``(x, y, w, h)`` per frame, 0-based pixels; NaN rows where the target is absent.
    attributes : mapping of str to bool
        Challenge attributes (e.g. ``{"IV": True, "OCC": False}``); empty when unknown.
    annotation_path : Path or None
        Where the ground truth was read from (for messages).

    Raises
    ------
    ValueError
        If the name is empty, the ground truth is not ``(N, 4)``, or the frame and
        annotation counts differ (the message names both counts and the file).
    """

    name: str
    frames: tuple[Path, ...]
    ground_truth: np.ndarray
    attributes: Mapping[str, bool] = field(default_factory=dict)
    annotation_path: Path | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise InvalidValue(
                f"Sequence.name must be a non-empty string without '/'; got {self.name!r}"
            )
        frames = tuple(Path(p) for p in self.frames)
        gt = np.array(self.ground_truth, dtype=np.float64)
        if gt.ndim != 2 or gt.shape[1] != 4:
            raise InvalidValue(
                f"sequence {self.name}: ground_truth must have shape (N, 4); got {gt.shape}"
            )
        if len(frames) != gt.shape[0]:
            source = f" in {self.annotation_path}" if self.annotation_path else ""
            raise DatasetError(
                f"sequence {self.name} has {len(frames)} frames but {gt.shape[0]} "
                f"annotation lines{source}"
            )
        if not frames:
            raise DatasetError(f"sequence {self.name} has no frames", self.annotation_path)
        gt.setflags(write=False)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "ground_truth", gt)
        object.__setattr__(self, "attributes", dict(self.attributes))

    def __len__(self) -> int:
        return len(self.frames)

    def head(self, n: int | None) -> Sequence:
        """Return the first ``n`` frames as a sequence (all of them when ``n`` is None).

        Raises
        ------
        ValueError
            If ``n`` is not a positive integer.
        """
        if n is None or n >= len(self):
            return self
        if not isinstance(n, int) or n < 1:
            raise InvalidValue(f"frame limit must be a positive integer; got {n!r}")
        return Sequence(
            self.name, self.frames[:n], self.ground_truth[:n], self.attributes, self.annotation_path
        )


@dataclass(frozen=True)
class Problem:
    """A sequence (or file) that discovery could not load, and why."""

    where: str
    message: str


@dataclass
class DatasetScan:
    """What :func:`discover` found under a root folder.

    Attributes
    ----------
    root : Path
        The folder searched.
    sequences : list of Sequence
        Loadable sequences, sorted by name.
    problems : list of Problem
        Sequences that could not be loaded, each with a message naming the file/line.
    """

    root: Path
    sequences: list[Sequence] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)

    def attribute_names(self) -> list[str]:
        """Attribute names present in any sequence, in first-seen order."""
        names: dict[str, None] = {}
        for seq in self.sequences:
            names.update(dict.fromkeys(seq.attributes))
        return list(names)


#: A deferred sequence load: discovery lists loaders first and calls each one once.
Loader = Callable[[], Sequence]
