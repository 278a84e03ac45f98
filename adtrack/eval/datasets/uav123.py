"""UAV123-style layout (UAV123, UAV123@10fps, UAVDark70, UAVDark135, NAT2021, UAVDT).

A folder holding ``data_seq/`` and ``anno/``: ``anno/[GROUP/]NAME.txt`` (or UAVDT's
``NAME_gt.txt``) annotates the frames in ``data_seq/[GROUP/]NAME/``. Sub-sequences that
share a frame folder (UAV123's ``bird1_1``, ``bird1_2``...) take their frame ranges from
a configuration file, see :func:`read_sequence_config`. Attribute flags are in
``att/NAME.txt`` in the annotation folder.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from adtrack.eval.datasets.files import (
    NAMES_FILES,
    find_frame_dir,
    list_frames,
    load_sequence,
    read_attribute_row,
    read_names,
    seen_before,
)
from adtrack.eval.datasets.sequence import DatasetError, Loader, Sequence
from adtrack.fields import check_fields, invalid, required

__all__ = ["SubSequence", "read_sequence_config", "scan_uav_style"]

_ATTRIBUTE_DIRS = ("att", "attr", "attribute", "attributes")


@dataclass(frozen=True)
class SubSequence:
    """A named frame range of a frame folder (UAV123's sub-sequences)."""

    name: str = required("Sub-sequence name (matches its annotation file stem).")
    folder: str = required("Name of the frame folder (last component of the configured "
                           "path).")
    start: int = required("First frame, 1-based, within the sorted frames of folder.", low=1)
    end: int = required("Last frame, 1-based and inclusive (>= start).", low=1)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.end < self.start:
            invalid(self, "end", f"at least start ({self.start}) in sub-sequence {self.name}")


_MATLAB_STRUCT = re.compile(
    r"'name'\s*,\s*'(?P<name>[^']+)'\s*,\s*'path'\s*,\s*'(?P<path>[^']*)'\s*,"
    r"\s*'startFrame'\s*,\s*(?P<start>\d+)\s*,\s*'endFrame'\s*,\s*(?P<end>\d+)"
)


def read_sequence_config(path: os.PathLike | str) -> dict[str, SubSequence]:
    r"""Read sub-sequence frame ranges.

    Two formats are accepted:

    - the UAV123 toolkit's ``configSeqs.m``: lines of
      ``struct('name','bird1_1','path','...\bird1\','startFrame',1,'endFrame',253,...)``;
    - JSON: a list of objects ``{"name": ..., "path": ..., "startFrame": ..., "endFrame":
      ...}`` (the same fields; ``path`` may be just the folder name).

    Returns
    -------
    dict of str to SubSequence
        Keyed by sub-sequence name.

    Raises
    ------
    DatasetError
        If the file is unreadable or holds no entry, naming the file (and line).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise DatasetError(f"cannot read sequence config ({exc})", path) from None
    entries: list[tuple[int, str, str, int, int]] = []
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DatasetError(f"invalid JSON ({exc.msg})", path, exc.lineno) from None
        if not isinstance(data, list):
            raise DatasetError("expected a JSON list of sequence entries", path)
        for i, item in enumerate(data):
            try:
                entries.append(
                    (
                        i + 1,
                        str(item["name"]),
                        str(item["path"]),
                        int(item["startFrame"]),
                        int(item["endFrame"]),
                    )
                )
            except (KeyError, TypeError, ValueError):
                raise DatasetError(
                    f"entry {i + 1} needs name, path, startFrame and endFrame; got {item!r}", path
                ) from None
    else:
        for i, line in enumerate(text.splitlines()):
            m = _MATLAB_STRUCT.search(line)
            if m:
                entries.append(
                    (
                        i + 1,
                        m["name"],
                        m["path"],
                        int(m["start"]),
                        int(m["end"]),
                    )
                )
    if not entries:
        raise DatasetError("no sequence entries (name, path, startFrame, endFrame)", path)
    out: dict[str, SubSequence] = {}
    for line_no, name, folder, start, end in entries:
        folder_name = [p for p in re.split(r"[\\/]", folder) if p]
        try:
            out[name] = SubSequence(name, folder_name[-1] if folder_name else name, start, end)
        except ValueError as exc:
            raise DatasetError(str(exc), path, line_no) from None
    return out


def _anno_stem(path: Path) -> str:
    return path.stem[:-3] if path.stem.endswith("_gt") else path.stem


def scan_uav_style(
    root: Path,
    config: Mapping[str, SubSequence] | None,
    attribute_names: list[str] | None,
    found: list[tuple[str, Loader]],
) -> None:
    """Collect ``data_seq``/``anno`` sequences under ``root`` into ``found``.

    Each element appended is ``(where, loader)`` where ``loader()`` returns a Sequence.
    """
    anno_root, data_root = root / "anno", root / "data_seq"
    visited: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(anno_root, followlinks=True):
        if seen_before(dirpath, visited):
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if d.lower() not in _ATTRIBUTE_DIRS)
        here = Path(dirpath)
        rel = here.relative_to(anno_root)
        for fname in sorted(filenames):
            anno = here / fname
            if anno.suffix.lower() != ".txt" or fname in NAMES_FILES:
                continue
            name = _anno_stem(anno)
            found.append((name, _uav_loader(name, anno, data_root / rel, config, attribute_names)))


def _uav_loader(
    name: str,
    anno: Path,
    data_dir: Path,
    config: Mapping[str, SubSequence] | None,
    attribute_names: list[str] | None,
) -> Loader:
    def load() -> Sequence:
        frames = _uav_frames(name, anno, data_dir, config)
        attributes = {}
        for att_dir in _ATTRIBUTE_DIRS:
            att = anno.parent / att_dir / f"{name}.txt"
            if att.is_file():
                attributes = read_attribute_row(att, attribute_names or read_names(att.parent))
                break
        return load_sequence(name, frames, anno, attributes=attributes)

    return load


def _uav_frames(
    name: str, anno: Path, data_dir: Path, config: Mapping[str, SubSequence] | None
) -> tuple[Path, ...]:
    if config is not None and name in config:
        sub = config[name]
        folder = data_dir / sub.folder
        frame_dir = find_frame_dir(folder) if folder.is_dir() else None
        if frame_dir is None:
            raise DatasetError(f"frame folder for sub-sequence {name} has no frames", folder)
        frames = list_frames(frame_dir)
        if sub.end > len(frames):
            raise DatasetError(
                f"sub-sequence {name} ends at frame {sub.end} but the folder has "
                f"{len(frames)} frames",
                frame_dir,
            )
        return frames[sub.start - 1 : sub.end]
    folder = data_dir / name
    frame_dir = find_frame_dir(folder) if folder.is_dir() else None
    if frame_dir is None:
        hint = ""
        m = re.fullmatch(r"(.+)_\d+", name)
        if m and (data_dir / m[1]).is_dir():
            hint = (
                f"; it looks like a sub-sequence of {m[1]}: give its frame range in a "
                "sequence config (configSeqs.m or JSON)"
            )
        raise DatasetError(f"no frames for annotation {anno.name} in {folder}{hint}", anno)
    return list_frames(frame_dir)
