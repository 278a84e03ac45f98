"""OTB and plain folder-per-sequence layouts.

OTB
    ``SEQ/img/*`` frames and ``SEQ/groundtruth_rect.txt`` (also DTB70 and the shared
    test sequences).
Plain folder per sequence
    ``SEQ/*.jpg`` (or ``SEQ/img/*``) with one annotation file inside the folder
    (``groundtruth_rect.txt``, ``groundtruth.txt``, ``SEQ.txt`` or ``SEQ_gt.txt``) or
    beside it (``SEQ.txt`` / ``SEQ_gt.txt`` next to the folder).

Attribute flags, where present, are in ``attributes.txt`` inside the sequence folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from adtrack.eval.datasets.files import (
    find_frame_dir,
    list_frames,
    load_sequence,
    read_attribute_row,
    read_names,
    seen_before,
)
from adtrack.eval.datasets.sequence import DatasetError, Loader, Sequence

__all__ = ["load_otb_sequence", "scan_folders"]

#: Annotation file names looked for inside a sequence folder, in order of preference.
_INNER_ANNOTATIONS = ("groundtruth_rect.txt", "groundtruth.txt")


def load_otb_sequence(
    seq_dir: os.PathLike | str, *, name: str | None = None, one_based: bool = True
) -> Sequence:
    """Load an OTB-layout sequence: ``seq_dir/img/*`` and ``seq_dir/groundtruth_rect.txt``.

    Parameters
    ----------
    seq_dir : path-like
        The sequence folder.
    name : str, optional
        Defaults to the folder name.
    one_based : bool
        Coordinate origin of the annotation file (OTB: 1-based).

    Raises
    ------
    DatasetError
        If the image folder has no frames, the annotation is missing or malformed, or the
        counts differ.
    """
    seq_dir = Path(seq_dir)
    img_dir = seq_dir / "img"
    if not img_dir.is_dir():
        raise DatasetError("no img/ folder (OTB layout expects SEQ/img/*)", seq_dir)
    frames = list_frames(img_dir)
    if not frames:
        raise DatasetError("no image files", img_dir)
    return load_sequence(
        name or seq_dir.name,
        frames,
        seq_dir / "groundtruth_rect.txt",
        attributes=_folder_attributes(seq_dir, None),
        one_based=one_based,
    )


def _folder_attributes(seq_dir: Path, names: list[str] | None) -> dict[str, bool]:
    """Flags of ``seq_dir/attributes.txt`` (empty without one), names as :func:`read_names`."""
    path = seq_dir / "attributes.txt"
    if not path.is_file():
        return {}
    return read_attribute_row(path, names or read_names(seq_dir.parent))


def _annotation_inside(seq_dir: Path) -> Path | None:
    for fname in (*_INNER_ANNOTATIONS, f"{seq_dir.name}.txt", f"{seq_dir.name}_gt.txt"):
        if (seq_dir / fname).is_file():
            return seq_dir / fname
    return None


def _annotation_beside(seq_dir: Path) -> Path | None:
    for fname in (f"{seq_dir.name}.txt", f"{seq_dir.name}_gt.txt"):
        if (seq_dir.parent / fname).is_file():
            return seq_dir.parent / fname
    return None


def scan_folders(
    root: Path,
    attribute_names: list[str] | None,
    found: list[tuple[str, Loader]],
    uav_roots: set[Path],
) -> None:
    """Collect folder-per-sequence sequences into ``found``.

    UAV123-style roots go into ``uav_roots``; their subtrees are left to :func:`scan_uav_style`.
    """
    visited: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        if seen_before(dirpath, visited):
            dirnames[:] = []
            continue
        here = Path(dirpath)
        for fname in sorted(filenames):
            if (here / fname).is_symlink() and not (here / fname).exists():
                found.append((fname, _dangling(here / fname)))
        if (here / "data_seq").is_dir() and (here / "anno").is_dir():
            uav_roots.add(here)
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if d != "img")
        frame_dir = find_frame_dir(here)
        if frame_dir is None:
            continue
        anno = _annotation_inside(here) or _annotation_beside(here)
        if anno is None:
            found.append((here.name, _missing(here)))
        else:
            found.append((here.name, _folder_loader(here, frame_dir, anno, attribute_names)))
        dirnames[:] = []


def _dangling(link: Path) -> Loader:
    def load() -> Sequence:
        raise DatasetError(
            f"symbolic link to a missing target ({os.readlink(link)}): not read as a sequence",
            link,
        )

    return load


def _missing(seq_dir: Path) -> Loader:
    def load() -> Sequence:
        raise DatasetError(
            "frames but no annotation file (looked for groundtruth_rect.txt, groundtruth.txt, "
            f"{seq_dir.name}.txt, {seq_dir.name}_gt.txt inside and beside the folder)",
            seq_dir,
        )

    return load


def _folder_loader(
    seq_dir: Path, frame_dir: Path, anno: Path, attribute_names: list[str] | None
) -> Loader:
    def load() -> Sequence:
        return load_sequence(
            seq_dir.name,
            list_frames(frame_dir),
            anno,
            attributes=_folder_attributes(seq_dir, attribute_names),
        )

    return load
