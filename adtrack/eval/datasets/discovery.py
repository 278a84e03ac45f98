"""Folder discovery: every sequence of any known layout under a root, and its problems."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from fnmatch import fnmatchcase
from pathlib import Path

from adtrack.eval.datasets.otb import scan_folders
from adtrack.eval.datasets.sequence import DatasetError, DatasetScan, Loader, Problem
from adtrack.eval.datasets.uav123 import SubSequence, read_sequence_config, scan_uav_style

__all__ = ["discover", "match_names"]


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
    found: list[tuple[str, Loader]] = []
    uav_roots: set[Path] = set()
    scan_folders(root, att_names, found, uav_roots)
    for uav_root in sorted(uav_roots):
        cfg: os.PathLike | str | Mapping[str, SubSequence] | None = config
        if cfg is None:
            for candidate in ("configSeqs.m", "sequences.json"):
                if (uav_root / candidate).is_file():
                    cfg = uav_root / candidate
                    break
        cfg_map = read_sequence_config(cfg) if isinstance(cfg, (str, os.PathLike)) else cfg
        scan_uav_style(uav_root, cfg_map, att_names, found)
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
            f"no sequence matches {','.join(patterns)!r} (the {len(names_found)} found: {listed})",
            root,
        )
    scan.sequences.sort(key=lambda s: s.name)
    return scan
