"""Readers shared by every layout: frames, annotation rows, attribute flags.

Files on disk follow the OTB/MATLAB convention (the top-left pixel is ``(1, 1)``); the
conversion to 0-based coordinates happens in :func:`read_annotation` and nowhere else.
Frames are sorted by file name in natural order (``img2`` before ``img10``).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np

from adtrack.eval.datasets.sequence import DatasetError, Sequence

__all__ = [
    "IMAGE_EXTENSIONS",
    "NAMES_FILES",
    "UAV123_ATTRIBUTES",
    "find_frame_dir",
    "list_frames",
    "load_sequence",
    "read_annotation",
    "read_attribute_row",
    "read_frame",
    "read_names",
    "seen_before",
]

#: File suffixes (lower case) recognised as frames.
IMAGE_EXTENSIONS: tuple[str, ...] = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
#: Attribute names of UAV123 (and UAV123@10fps), in the column order of its ``att`` files.
UAV123_ATTRIBUTES: tuple[str, ...] = (
    "SV",
    "ARC",
    "LR",
    "FM",
    "FOC",
    "POC",
    "OV",
    "BC",
    "IV",
    "VC",
    "CM",
    "SOB",
)
#: Files whose tokens name the attribute columns, in order of preference.
NAMES_FILES = ("names.txt", "attribute_names.txt", "attributes.txt")
_SEPARATORS = re.compile(r"[,\s;]+")


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def list_frames(folder: os.PathLike | str) -> tuple[Path, ...]:
    """List the image files of a folder in natural name order.

    Parameters
    ----------
    folder : path-like
        Folder holding frames (non-image files are ignored).

    Returns
    -------
    tuple of Path
        Possibly empty.
    """
    folder = Path(folder)
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS]
    return tuple(sorted(files, key=_natural_key))


def read_frame(path: os.PathLike | str) -> np.ndarray:
    """Read one frame as RGB.

    Parameters
    ----------
    path : path-like
        Image file.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        RGB channel order (OpenCV decodes BGR; this converts). Grey images are
        replicated to three channels.

    Raises
    ------
    DatasetError
        If the file is missing or cannot be decoded.
    """
    data = np.fromfile(str(path), dtype=np.uint8) if Path(path).is_file() else None
    if data is None:
        raise DatasetError("frame file not found", path)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise DatasetError("cannot decode frame (unreadable or not an image)", path)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _split_numbers(line: str) -> list[str]:
    return [t for t in _SEPARATORS.split(line.strip()) if t]


def read_annotation(path: os.PathLike | str, *, one_based: bool = True) -> np.ndarray:
    """Read a tracking annotation file.

    One ``x, y, w, h`` row per frame, separated by commas, tabs, spaces (or
    semicolons); a row with any NaN (``NaN``, ``nan``) means the target is absent and is
    returned as all-NaN. Trailing blank lines are ignored; a blank line between rows is
    an error (it would shift every later frame).

    Parameters
    ----------
    path : path-like
        The file.
    one_based : bool
        True (OTB/MATLAB convention, the default) when the file's top-left pixel is
        ``(1, 1)``; 1 is then subtracted from ``x`` and ``y``.

    Returns
    -------
    ndarray, shape (N, 4), float64
        0-based ``(x, y, w, h)``.

    Raises
    ------
    DatasetError
        Naming the file and line for a missing file, a row without exactly four numbers,
        a non-numeric token, or an empty file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DatasetError("annotation file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"cannot read annotation file ({exc})", path) from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    rows = np.empty((len(lines), 4), dtype=np.float64)
    for i, line in enumerate(lines):
        tokens = _split_numbers(line)
        if len(tokens) != 4:
            raise DatasetError(
                f"expected 4 numbers x,y,w,h separated by commas, tabs or spaces; "
                f"got {len(tokens)} in {line.strip()!r}",
                path,
                i + 1,
            )
        try:
            values = [float(t) for t in tokens]
        except ValueError:
            raise DatasetError(f"not a number in {line.strip()!r}", path, i + 1) from None
        if any(math.isinf(v) for v in values):
            raise DatasetError(f"infinite value in {line.strip()!r}", path, i + 1)
        rows[i] = np.nan if any(math.isnan(v) for v in values) else values
    if rows.shape[0] == 0:
        raise DatasetError("annotation file is empty", path)
    if one_based:
        rows[:, :2] -= 1.0
    return rows


def read_attribute_row(
    path: os.PathLike | str, names: Iterable[str] | None = None
) -> dict[str, bool]:
    """Read one row of 0/1 attribute flags.

    Parameters
    ----------
    path : path-like
        File whose first non-blank line holds the flags (comma/whitespace separated).
    names : iterable of str, optional
        Column names; by default the UAV123 names for 12 columns, else ``A1..An``.

    Returns
    -------
    dict of str to bool

    Raises
    ------
    DatasetError
        If a flag is not 0 or 1, or the count differs from the number of names.
    """
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8-sig").splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"cannot read attribute file ({exc})", path) from None
    if not lines:
        raise DatasetError("attribute file is empty", path)
    tokens = _split_numbers(lines[0])
    if any(t not in ("0", "1", "0.0", "1.0") for t in tokens):
        raise DatasetError(f"attribute flags must be 0 or 1; got {lines[0].strip()!r}", path, 1)
    flags = [t.startswith("1") for t in tokens]
    if names is None:
        names = (
            UAV123_ATTRIBUTES
            if len(flags) == len(UAV123_ATTRIBUTES)
            else [f"A{i + 1}" for i in range(len(flags))]
        )
    names = list(names)
    if len(names) != len(flags):
        raise DatasetError(
            f"{len(flags)} attribute flags but {len(names)} names ({', '.join(names)})", path, 1
        )
    return dict(zip(names, flags, strict=True))


def read_names(folder: Path) -> list[str] | None:
    """Attribute column names from a names file in ``folder`` (None if there is none).

    The first of :data:`NAMES_FILES` that holds tokens other than 0/1 gives them.
    """
    for fname in NAMES_FILES:
        p = folder / fname
        if p.is_file():
            tokens = _split_numbers(p.read_text(encoding="utf-8-sig"))
            if tokens and not all(t in ("0", "1") for t in tokens):
                return tokens
    return None


def load_sequence(
    name: str,
    frames: Iterable[os.PathLike | str],
    annotation: os.PathLike | str,
    *,
    attributes: Mapping[str, bool] | None = None,
    one_based: bool = True,
) -> Sequence:
    """Build a sequence from explicit frame paths and an annotation file.

    Raises
    ------
    DatasetError
        If the annotation cannot be read or its line count differs from the frame count.
    """
    gt = read_annotation(annotation, one_based=one_based)
    return Sequence(name, tuple(Path(f) for f in frames), gt, attributes or {}, Path(annotation))


def find_frame_dir(seq_dir: Path) -> Path | None:
    """``seq_dir/img`` if it holds frames, else ``seq_dir`` if it does, else None."""
    img = seq_dir / "img"
    if img.is_dir() and list_frames(img):
        return img
    return seq_dir if list_frames(seq_dir) else None


def seen_before(dirpath: str, visited: set[str]) -> bool:
    """Whether ``dirpath`` (symlinks resolved) was walked already.

    A link loop or a folder linked twice is walked once.
    """
    real = os.path.realpath(dirpath)
    if real in visited:
        return True
    visited.add(real)
    return False
