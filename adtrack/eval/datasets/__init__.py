"""Tracking datasets: sequences, annotation readers and folder discovery.

One module per concern: :mod:`~adtrack.eval.datasets.sequence` (the types),
:mod:`~adtrack.eval.datasets.files` (frame, annotation and attribute readers shared by
every layout), :mod:`~adtrack.eval.datasets.otb` (OTB and folder-per-sequence layouts),
:mod:`~adtrack.eval.datasets.uav123` (UAV123-style layouts and their sub-sequence
configs) and :mod:`~adtrack.eval.datasets.discovery` (:func:`discover`). Every public
name is importable from this package.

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

from adtrack.eval.datasets.discovery import discover, match_names
from adtrack.eval.datasets.files import (
    IMAGE_EXTENSIONS,
    UAV123_ATTRIBUTES,
    list_frames,
    load_sequence,
    read_annotation,
    read_attribute_row,
    read_frame,
)
from adtrack.eval.datasets.otb import load_otb_sequence
from adtrack.eval.datasets.sequence import DatasetError, DatasetScan, Problem, Sequence
from adtrack.eval.datasets.uav123 import SubSequence, read_sequence_config

__all__ = [
    "IMAGE_EXTENSIONS",
    "UAV123_ATTRIBUTES",
    "DatasetError",
    "DatasetScan",
    "Problem",
    "Sequence",
    "SubSequence",
    "discover",
    "list_frames",
    "load_otb_sequence",
    "load_sequence",
    "match_names",
    "read_annotation",
    "read_attribute_row",
    "read_frame",
    "read_sequence_config",
]
