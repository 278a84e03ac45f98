"""Dataset readers: annotation parsing, layouts, discovery and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from adtrack.eval import datasets as ds


def write_frames(folder: Path, n: int, *, names=None, size=(12, 16)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        img = np.full((*size, 3), (10 * i) % 256, np.uint8)
        p = folder / (names[i] if names else f"{i + 1:04d}.png")
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths


def write_otb(root: Path, name: str, rows: list[str], n_frames: int | None = None) -> Path:
    seq = root / name
    write_frames(seq / "img", len(rows) if n_frames is None else n_frames)
    (seq / "groundtruth_rect.txt").write_text("\n".join(rows) + "\n")
    return seq


def test_read_annotation_separators_nan_and_origin(tmp_path):
    p = tmp_path / "gt.txt"
    p.write_text("1,2,3,4\n5\t6\t7\t8\n9 10  11 12\nNaN,NaN,NaN,NaN\n13, 14,15 ,16\n\n\n")
    gt = ds.read_annotation(p)
    assert gt.shape == (5, 4)
    assert gt[0].tolist() == [0, 1, 3, 4]  # 1-based file -> 0-based x, y; sizes unchanged
    assert gt[1].tolist() == [4, 5, 7, 8]
    assert gt[2].tolist() == [8, 9, 11, 12]
    assert np.isnan(gt[3]).all()
    assert gt[4].tolist() == [12, 13, 15, 16]
    assert ds.read_annotation(p, one_based=False)[0].tolist() == [1, 2, 3, 4]


def test_partial_nan_row_is_absent(tmp_path):
    p = tmp_path / "gt.txt"
    p.write_text("1,2,3,4\n5,nan,7,8\n")
    assert np.isnan(ds.read_annotation(p)[1]).all()


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("1,2,3,4\n1,2,3\n", 2, "expected 4 numbers"),
        ("1,2,3,4\n1,2,3,4\n\n1,2,3,4\n", 3, "expected 4 numbers"),  # blank line mid-file
        ("1,2,3,4\n1,2,x,4\n", 2, "not a number"),
        ("1,2,3,4,5\n", 1, "got 5"),
    ],
)
def test_malformed_annotation_names_file_and_line(tmp_path, text, line, what):
    p = tmp_path / "anno.txt"
    p.write_text(text)
    with pytest.raises(ds.DatasetError, match=what) as info:
        ds.read_annotation(p)
    assert f"{p}:{line}:" in str(info.value)
    assert info.value.line == line and info.value.path == p


def test_empty_and_missing_annotation(tmp_path):
    (tmp_path / "e.txt").write_text("\n\n")
    with pytest.raises(ds.DatasetError, match="empty"):
        ds.read_annotation(tmp_path / "e.txt")
    with pytest.raises(ds.DatasetError, match="not found"):
        ds.read_annotation(tmp_path / "missing.txt")


def test_read_frame_returns_rgb(tmp_path):
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 0] = 200  # blue in OpenCV's order
    cv2.imwrite(str(tmp_path / "f.png"), bgr)
    rgb = ds.read_frame(tmp_path / "f.png")
    assert rgb.shape == (4, 5, 3) and rgb.dtype == np.uint8
    assert rgb[0, 0].tolist() == [0, 0, 200]
    grey = np.full((3, 3), 77, np.uint8)
    cv2.imwrite(str(tmp_path / "g.png"), grey)
    assert ds.read_frame(tmp_path / "g.png").shape == (3, 3, 3)


def test_unreadable_frame_names_the_file(tmp_path):
    bad = tmp_path / "0001.jpg"
    bad.write_bytes(b"this is not a jpeg")
    with pytest.raises(ds.DatasetError, match="cannot decode") as info:
        ds.read_frame(bad)
    assert str(bad) in str(info.value)
    with pytest.raises(ds.DatasetError, match="not found"):
        ds.read_frame(tmp_path / "nope.jpg")


def test_frames_sorted_in_natural_order(tmp_path):
    write_frames(tmp_path, 3, names=["img10.png", "img2.png", "img1.png"])
    (tmp_path / "notes.txt").write_text("x")
    assert [p.name for p in ds.list_frames(tmp_path)] == ["img1.png", "img2.png", "img10.png"]


def test_otb_sequence(tmp_path):
    seq_dir = write_otb(tmp_path, "Car", ["11,21,5,6", "12,22,5,6", "NaN,NaN,NaN,NaN"])
    seq = ds.load_otb_sequence(seq_dir)
    assert seq.name == "Car" and len(seq) == 3
    assert seq.ground_truth[0].tolist() == [10, 20, 5, 6]
    assert not seq.ground_truth.flags.writeable
    assert seq.head(2).ground_truth.shape == (2, 4) and len(seq.head(2).frames) == 2


def test_count_mismatch_names_sequence_counts_and_file(tmp_path):
    seq_dir = write_otb(tmp_path, "Short", ["1,1,2,2"] * 3, n_frames=4)
    with pytest.raises(ds.DatasetError, match="Short has 4 frames but 3 annotation lines"):
        ds.load_otb_sequence(seq_dir)


def test_discover_collects_problems_and_keeps_good_sequences(tmp_path):
    write_otb(tmp_path, "good", ["1,1,4,4"] * 2)
    write_otb(tmp_path, "mismatch", ["1,1,4,4"] * 2, n_frames=3)
    write_otb(tmp_path, "malformed", ["1,1,4,4", "1;1;4"])
    (tmp_path / "noanno" / "img").mkdir(parents=True)
    write_frames(tmp_path / "noanno" / "img", 2)
    scan = ds.discover(tmp_path)
    assert [s.name for s in scan.sequences] == ["good"]
    problems = {p.where: p.message for p in scan.problems}
    assert set(problems) == {"mismatch", "malformed", "noanno"}
    assert "3 frames but 2 annotation lines" in problems["mismatch"]
    assert "groundtruth_rect.txt:2:" in problems["malformed"]
    assert "no annotation file" in problems["noanno"]


def test_discover_empty_folder_is_an_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ds.DatasetError, match="no sequences found") as info:
        ds.discover(tmp_path / "empty")
    assert "empty" in str(info.value)
    with pytest.raises(ds.DatasetError, match="not found"):
        ds.discover(tmp_path / "absent")


def test_plain_folders_with_annotation_inside_or_beside(tmp_path):
    write_frames(tmp_path / "night1", 2)
    (tmp_path / "night1" / "night1.txt").write_text("1\t1\t3\t3\n2\t2\t3\t3\n")
    write_frames(tmp_path / "night2", 3)
    (tmp_path / "night2_gt.txt").write_text("1 1 3 3\n1 1 3 3\nnan nan nan nan\n")
    scan = ds.discover(tmp_path)
    assert [(s.name, len(s)) for s in scan.sequences] == [("night1", 2), ("night2", 3)]
    assert scan.problems == []


def test_name_filters(tmp_path):
    for name in ("car1", "car2", "boat"):
        write_otb(tmp_path, name, ["1,1,2,2"])
    assert [s.name for s in ds.discover(tmp_path, names=["car*"]).sequences] == ["car1", "car2"]
    assert [s.name for s in ds.discover(tmp_path, names=["boat"]).sequences] == ["boat"]


def test_duplicate_names_are_refused(tmp_path):
    write_otb(tmp_path / "a", "same", ["1,1,2,2"])
    write_otb(tmp_path / "b", "same", ["1,1,2,2"])
    with pytest.raises(ds.DatasetError, match="two sequences are named 'same'"):
        ds.discover(tmp_path)


def make_uav123(root: Path) -> None:
    write_frames(root / "data_seq" / "UAV123_10fps" / "bird1", 10)
    write_frames(root / "data_seq" / "UAV123_10fps" / "car2", 3)
    anno = root / "anno" / "UAV123_10fps"
    anno.mkdir(parents=True)
    (anno / "bird1_1.txt").write_text("".join(f"{i},1,2,2\n" for i in range(1, 5)))
    (anno / "bird1_2.txt").write_text("".join(f"{i},1,2,2\n" for i in range(6, 11)))
    (anno / "car2.txt").write_text("1,1,2,2\n2,1,2,2\nNaN,NaN,NaN,NaN\n")
    (anno / "att").mkdir()
    (anno / "att" / "car2.txt").write_text("1,0,0,0,0,0,0,0,1,0,0,0\n")


def test_uav123_subsequence_needs_config(tmp_path):
    make_uav123(tmp_path)
    scan = ds.discover(tmp_path)
    assert [s.name for s in scan.sequences] == ["car2"]
    car = scan.sequences[0]
    assert car.attributes["SV"] and car.attributes["IV"] and not car.attributes["OV"]
    assert {p.where for p in scan.problems} == {"bird1_1", "bird1_2"}
    assert all("sub-sequence of bird1" in p.message for p in scan.problems)


def test_uav123_config_matlab_and_json(tmp_path):
    make_uav123(tmp_path)
    (tmp_path / "configSeqs.m").write_text(
        "seqUAV123_10fps={struct('name','bird1_1','path','D:\\UAV123_10fps\\data_seq\\bird1\\',"
        "'startFrame',1,'endFrame',4,'nz',6,'ext','jpg','init_rect',[0,0,0,0]),...\n"
        "struct('name','bird1_2','path','D:\\UAV123_10fps\\data_seq\\bird1\\',"
        "'startFrame',6,'endFrame',10,'nz',6,'ext','jpg','init_rect',[0,0,0,0])};\n"
    )
    scan = ds.discover(tmp_path)
    assert scan.problems == []
    seqs = {s.name: s for s in scan.sequences}
    assert [p.name for p in seqs["bird1_1"].frames] == [f"{i:04d}.png" for i in range(1, 5)]
    assert [p.name for p in seqs["bird1_2"].frames] == [f"{i:04d}.png" for i in range(6, 11)]
    cfg = tmp_path / "ranges.json"
    cfg.write_text(json.dumps([
        {"name": "bird1_1", "path": "bird1", "startFrame": 2, "endFrame": 5},
    ]))
    seqs = {s.name: s for s in ds.discover(tmp_path, config=cfg, names=["bird1_1"]).sequences}
    assert seqs["bird1_1"].frames[0].name == "0002.png"


def test_bad_config_names_file_and_line(tmp_path):
    cfg = tmp_path / "configSeqs.m"
    cfg.write_text("% header\nstruct('name','a','path','x','startFrame',5,'endFrame',2)\n")
    with pytest.raises(ds.DatasetError, match=r"configSeqs.m:2: SubSequence\.end must be at "
                                              r"least start \(5\) in sub-sequence a, got 2"):
        ds.read_sequence_config(cfg)
    (tmp_path / "c.json").write_text('[{"name": "a"}]')
    with pytest.raises(ds.DatasetError, match="needs name, path"):
        ds.read_sequence_config(tmp_path / "c.json")


def test_attribute_names_file_and_bad_flags(tmp_path):
    att = tmp_path / "att"
    att.mkdir()
    (att / "names.txt").write_text("IV OCC LR FM VC\n")
    (att / "s.txt").write_text("1 0 0 1 0\n")
    assert ds.read_attribute_row(att / "s.txt", ["IV", "OCC", "LR", "FM", "VC"]) == {
        "IV": True, "OCC": False, "LR": False, "FM": True, "VC": False,
    }
    (att / "bad.txt").write_text("1 2 0\n")
    with pytest.raises(ds.DatasetError, match="must be 0 or 1"):
        ds.read_attribute_row(att / "bad.txt")
    with pytest.raises(ds.DatasetError, match="2 names"):
        ds.read_attribute_row(att / "s.txt", ["A", "B"])


def test_shared_sequences_match_their_readme(shared):
    root = shared("sequences")
    scan = ds.discover(root)
    counts = {s.name: len(s) for s in scan.sequences}
    assert counts == {
        "S1301": 537, "car16_1": 139, "wakeboard10": 157, "truck2": 129, "boat5": 169,
        "building5": 161, "Surfing06": 106, "MountainBike6": 81, "Biker": 470,
    }
    assert scan.problems == []
    s1301 = next(s for s in scan.sequences if s.name == "S1301")
    first = (root / "UAVDT" / "S1301" / "groundtruth_rect.txt").read_text().splitlines()[0]
    x, y, w, h = (float(v) for v in first.split(","))
    assert s1301.ground_truth[0].tolist() == [x - 1, y - 1, w, h]
    frame = ds.read_frame(s1301.frames[0])
    assert frame.shape == (540, 960, 3)


def test_symlinked_sequence_folders_are_found_once_and_dangling_links_named(tmp_path):
    real = write_otb(tmp_path / "elsewhere", "alpha", ["1,1,4,4"] * 3)
    data = tmp_path / "data"
    data.mkdir()
    (data / "alpha").symlink_to(real, target_is_directory=True)
    (data / "loop").symlink_to(data, target_is_directory=True)  # must not be walked forever
    (data / "gone").symlink_to(tmp_path / "nowhere")
    scan = ds.discover(data)
    assert [s.name for s in scan.sequences] == ["alpha"]
    assert [(p.where, "missing target" in p.message) for p in scan.problems] == [("gone", True)]
