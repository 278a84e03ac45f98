"""Tracking datasets: sequences, annotation readers and folder discovery.

A :class:`Sequence` holds frame paths and ground truth in **0-based** pixel coordinates,
``(x, y, w, h)`` float64 with NaN rows where the target is absent. Files on disk follow
the OTB/MATLAB convention (the top-left pixel is ``(1, 1)``); the conversion happens in
:func:`read_annotation` and nowhere else.

Layouts understood by :func:`discover` (searched recursively under the root):

OTB
    ``SEQ/img/*`` frames and ``SEQ/groundtruth_rect.txt`` (also DTB70 and the shared
    test sequences).
Plain folder per sequence
    ``SEQ/*.jpg`` (or ``SEQ/img/*``) with one annotation file inside the folder
    (``groundtruth_rect.txt``, ``groundtruth.txt``, ``SEQ.txt`` or ``SEQ_gt.txt``) or
    beside it (``SEQ.txt`` / ``SEQ_gt.txt`` next to the folder).
UAV123 style
    a folder holding ``data_seq/`` and ``anno/``: ``anno/[GROUP/]NAME.txt`` annotates the
    frames in ``data_seq/[GROUP/]NAME/`` (UAV123, UAV123@10fps, UAVDark70, UAVDark135,
    NAT2021, UAVDT's ``NAME_gt.txt``). Sub-sequences that share a frame folder
    (UAV123's ``bird1_1``, ``bird1_2``...) take their frame ranges from a configuration
    file, see :func:`read_sequence_config`.

Frames are sorted by file name in natural order (``img2`` before ``img10``). Attribute
files, where present, hold one row of 0/1 flags per sequence: ``att/NAME.txt`` in the
annotation folder (UAV123 style) or ``attributes.txt`` inside the sequence folder; the
column names come from a ``names.txt`` beside the flags, from the caller, or default to
the UAV123 list for 12 columns and ``A1..An`` otherwise.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path

import cv2
import numpy as np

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
#: Annotation file names looked for inside a sequence folder, in order of preference.
_INNER_ANNOTATIONS = ("groundtruth_rect.txt", "groundtruth.txt")
_ATTRIBUTE_DIRS = ("att", "attr", "attribute", "attributes")
_NAMES_FILES = ("names.txt", "attribute_names.txt", "attributes.txt")
_SEPARATORS = re.compile(r"[,\s;]+")
_Loader = Callable[[], "Sequence"]


class DatasetError(ValueError):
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
            raise ValueError(
                f"Sequence.name must be a non-empty string without '/'; got {self.name!r}"
            )
        frames = tuple(Path(p) for p in self.frames)
        gt = np.array(self.ground_truth, dtype=np.float64)
        if gt.ndim != 2 or gt.shape[1] != 4:
            raise ValueError(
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
            raise ValueError(f"frame limit must be a positive integer; got {n!r}")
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


# --------------------------------------------------------------------------- files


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


def _read_names(folder: Path) -> list[str] | None:
    for fname in _NAMES_FILES:
        p = folder / fname
        if p.is_file():
            tokens = _split_numbers(p.read_text(encoding="utf-8-sig"))
            if tokens and not all(t in ("0", "1") for t in tokens):
                return tokens
    return None


# --------------------------------------------------------------------------- sequences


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
    path = seq_dir / "attributes.txt"
    if not path.is_file():
        return {}
    return read_attribute_row(path, names or _read_names(seq_dir.parent))


# --------------------------------------------------------------------------- configs


@dataclass(frozen=True)
class SubSequence:
    """A named frame range of a frame folder (UAV123's sub-sequences).

    Attributes
    ----------
    name : str
        Sub-sequence name (matches its annotation file stem).
    folder : str
        Name of the frame folder (last component of the configured path).
    start, end : int
        1-based inclusive frame range within the sorted frames of ``folder``.
    """

    name: str
    folder: str
    start: int
    end: int

    def __post_init__(self) -> None:
        if not (isinstance(self.start, int) and isinstance(self.end, int)) or not (
            1 <= self.start <= self.end
        ):
            raise ValueError(
                f"sub-sequence {self.name}: need 1 <= start <= end; got start={self.start}, "
                f"end={self.end}"
            )


_MATLAB_STRUCT = re.compile(
    r"'name'\s*,\s*'(?P<name>[^']+)'\s*,\s*'path'\s*,\s*'(?P<path>[^']*)'\s*,"
    r"\s*'startFrame'\s*,\s*(?P<start>\d+)\s*,\s*'endFrame'\s*,\s*(?P<end>\d+)"
)


def read_sequence_config(path: os.PathLike | str) -> dict[str, SubSequence]:
    """Read sub-sequence frame ranges.

    Two formats are accepted:

    - the UAV123 toolkit's ``configSeqs.m``: lines of
      ``struct('name','bird1_1','path','...\\bird1\\','startFrame',1,'endFrame',253,...)``;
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
    for line, name, folder, start, end in entries:
        folder_name = [p for p in re.split(r"[\\/]", folder) if p]
        try:
            out[name] = SubSequence(name, folder_name[-1] if folder_name else name, start, end)
        except ValueError as exc:
            raise DatasetError(str(exc), path, line) from None
    return out


# --------------------------------------------------------------------------- discovery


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


def _frame_dir(seq_dir: Path) -> Path | None:
    img = seq_dir / "img"
    if img.is_dir() and list_frames(img):
        return img
    return seq_dir if list_frames(seq_dir) else None


def _anno_stem(path: Path) -> str:
    return path.stem[:-3] if path.stem.endswith("_gt") else path.stem


def _scan_uav_style(
    root: Path,
    config: Mapping[str, SubSequence] | None,
    attribute_names: list[str] | None,
    found: list[tuple[str, _Loader]],
) -> None:
    """Collect ``data_seq``/``anno`` sequences under ``root`` into ``found``.

    Each element appended is ``(where, loader)`` where ``loader()`` returns a Sequence.
    """
    anno_root, data_root = root / "anno", root / "data_seq"
    visited: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(anno_root, followlinks=True):
        if _seen_before(dirpath, visited):
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if d.lower() not in _ATTRIBUTE_DIRS)
        here = Path(dirpath)
        rel = here.relative_to(anno_root)
        for fname in sorted(filenames):
            anno = here / fname
            if anno.suffix.lower() != ".txt" or fname in _NAMES_FILES:
                continue
            name = _anno_stem(anno)
            found.append((name, _uav_loader(name, anno, data_root / rel, config, attribute_names)))


def _uav_loader(
    name: str,
    anno: Path,
    data_dir: Path,
    config: Mapping[str, SubSequence] | None,
    attribute_names: list[str] | None,
) -> _Loader:
    def load() -> Sequence:
        frames = _uav_frames(name, anno, data_dir, config)
        attributes = {}
        for att_dir in _ATTRIBUTE_DIRS:
            att = anno.parent / att_dir / f"{name}.txt"
            if att.is_file():
                attributes = read_attribute_row(att, attribute_names or _read_names(att.parent))
                break
        return load_sequence(name, frames, anno, attributes=attributes)

    return load


def _uav_frames(
    name: str, anno: Path, data_dir: Path, config: Mapping[str, SubSequence] | None
) -> tuple[Path, ...]:
    if config is not None and name in config:
        sub = config[name]
        folder = data_dir / sub.folder
        frame_dir = _frame_dir(folder) if folder.is_dir() else None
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
    frame_dir = _frame_dir(folder) if folder.is_dir() else None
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


def _scan_folders(
    root: Path,
    attribute_names: list[str] | None,
    found: list[tuple[str, _Loader]],
    uav_roots: set[Path],
) -> None:
    """Collect folder-per-sequence sequences into ``found`` and UAV123-style roots into
    ``uav_roots`` (whose subtrees are left to :func:`_scan_uav_style`)."""
    visited: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        if _seen_before(dirpath, visited):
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
        frame_dir = _frame_dir(here)
        if frame_dir is None:
            continue
        anno = _annotation_inside(here) or _annotation_beside(here)
        if anno is None:
            found.append((here.name, _missing(here)))
        else:
            found.append((here.name, _folder_loader(here, frame_dir, anno, attribute_names)))
        dirnames[:] = []


def _seen_before(dirpath: str, visited: set[str]) -> bool:
    """True when ``dirpath`` (symlinks resolved) was walked already: a link loop or a
    folder linked twice is walked once."""
    real = os.path.realpath(dirpath)
    if real in visited:
        return True
    visited.add(real)
    return False


def _dangling(link: Path) -> _Loader:
    def load() -> Sequence:
        raise DatasetError(
            f"symbolic link to a missing target ({os.readlink(link)}): not read as a sequence",
            link,
        )

    return load


def _missing(seq_dir: Path) -> _Loader:
    def load() -> Sequence:
        raise DatasetError(
            "frames but no annotation file (looked for groundtruth_rect.txt, groundtruth.txt, "
            f"{seq_dir.name}.txt, {seq_dir.name}_gt.txt inside and beside the folder)",
            seq_dir,
        )

    return load


def _folder_loader(
    seq_dir: Path, frame_dir: Path, anno: Path, attribute_names: list[str] | None
) -> _Loader:
    def load() -> Sequence:
        return load_sequence(
            seq_dir.name,
            list_frames(frame_dir),
            anno,
            attributes=_folder_attributes(seq_dir, attribute_names),
        )

    return load


def match_names(name: str, patterns: Iterable[str] | None) -> bool:
    """Return True when ``name`` matches any shell-style pattern (all names if None)."""
    if patterns is None:
        return True
    return any(fnmatchcase(name, p) for p in patterns)


def discover(
    root: os.PathLike | str,
    *,
    names: Iterable[str] | None = None,
    config: os.PathLike | str | Mapping[str, SubSequence] | None = None,
    attribute_names: Iterable[str] | None = None,
) -> DatasetScan:
    """Find and load every sequence under a dataset folder.

    Parameters
    ----------
    root : path-like
        Dataset folder (any of the layouts in the module docstring, nested at any depth).
    names : iterable of str, optional
        Keep only sequences whose name matches one of these shell patterns
        (``car*``, ``S1301``).
    config : path-like or mapping, optional
        Sub-sequence frame ranges (see :func:`read_sequence_config`); by default a
        ``configSeqs.m`` or ``sequences.json`` in a UAV123-style folder is used if present.
    attribute_names : iterable of str, optional
        Names of the attribute columns, overriding ``names.txt`` and the defaults.

    Returns
    -------
    DatasetScan
        Loadable sequences and, separately, the problems (one per sequence that failed,
        naming its file and line). A failing sequence never stops the others.

    Raises
    ------
    DatasetError
        If ``root`` is not a folder, two sequences share a name, no sequence at all was
        found (the message says which layouts were looked for), no name matches
        ``names``, or ``config`` is a missing or invalid file or is given for a folder
        without a UAV123-style dataset. Symbolic links to folders are followed (each
        folder walked once); a link to a missing target is listed as a problem.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError("dataset folder not found", root)
    patterns = None if names is None else list(names)
    att_names = None if attribute_names is None else list(attribute_names)
    if isinstance(config, (str, os.PathLike)):
        config = read_sequence_config(config)  # a missing or invalid file is an error
    found: list[tuple[str, _Loader]] = []
    uav_roots: set[Path] = set()
    _scan_folders(root, att_names, found, uav_roots)
    for uav_root in sorted(uav_roots):
        cfg = config
        if cfg is None:
            for candidate in ("configSeqs.m", "sequences.json"):
                if (uav_root / candidate).is_file():
                    cfg = uav_root / candidate
                    break
        cfg_map = read_sequence_config(cfg) if isinstance(cfg, (str, os.PathLike)) else cfg
        _scan_uav_style(uav_root, cfg_map, att_names, found)
    if config is not None and not uav_roots:
        raise DatasetError(
            "a sequence config (--seq-config) gives frame ranges of UAV123-layout datasets "
            "(data_seq/[GROUP/]NAME/ + anno/[GROUP/]NAME.txt), and there is none in this folder",
            root,
        )
    if not found:
        raise DatasetError(
            "no sequences found (looked for SEQ/img/* + groundtruth_rect.txt, folders of "
            "frames with an annotation file, and data_seq/ + anno/)",
            root,
        )
    scan = DatasetScan(root)
    seen: set[str] = set()
    for name, loader in found:
        if not match_names(name, patterns):
            continue
        if name in seen:
            raise DatasetError(
                f"two sequences are named {name!r}; point the tool at one sub-folder or filter "
                "by name",
                root,
            )
        seen.add(name)
        try:
            scan.sequences.append(loader())
        except DatasetError as exc:
            scan.problems.append(Problem(name, str(exc)))
    if patterns is not None and not seen:
        names_found = sorted({name for name, _ in found})
        listed = ", ".join(names_found[:10]) + (", ..." if len(names_found) > 10 else "")
        raise DatasetError(
            f"no sequence matches {','.join(patterns)!r} (the {len(names_found)} found: "
            f"{listed})",
            root,
        )
    scan.sequences.sort(key=lambda s: s.name)
    return scan
