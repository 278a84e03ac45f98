"""Scoring result folders and the report files, on hand-made results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adtrack.eval import report as rp
from adtrack.eval.datasets import DatasetError, Problem, Sequence

PNG = b"\x89PNG\r\n\x1a\n"


def seq(name, n, attributes):
    gt = np.array([[10.0 + i, 20.0, 20.0, 20.0] for i in range(n)])
    return Sequence(name, tuple(Path(f"{i}.png") for i in range(n)), gt, attributes)


@pytest.fixture
def sequences():
    return [seq("one", 4, {"IV": True, "OCC": False}), seq("two", 6, {"IV": False, "OCC": True})]


def write(folder: Path, name: str, boxes0: np.ndarray, *, one_based=True, times=None):
    folder.mkdir(parents=True, exist_ok=True)
    shift = np.array([1.0, 1.0, 0, 0]) if one_based else 0.0
    rows = ["\t".join(f"{v:g}" for v in row) for row in boxes0 + shift]
    (folder / f"{name}.txt").write_text("\n".join(rows) + "\n")
    if times is not None:
        (folder / f"{name}_time.txt").write_text("".join(f"{t}\n" for t in times))


@pytest.fixture
def results(tmp_path, sequences):
    root = tmp_path / "results"
    one, two = sequences
    write(root / "A", "one", one.ground_truth, times=[0.01] * 4)
    write(root / "A", "two", two.ground_truth, times=[0.01] * 6)
    write(root / "B", "one", one.ground_truth + np.array([30.0, 0, 0, 0]))  # disjoint, 30 px off
    write(root / "B", "two", two.ground_truth)
    write(root / "C", "two", two.ground_truth)
    write(root / "D", "one", one.ground_truth[:3])
    write(root / "D", "two", two.ground_truth, one_based=False)
    return root


def test_scores_missing_and_fps(results, sequences):
    by_name = {r.name: r for r in rp.evaluate(results, sequences)}
    assert list(by_name) == ["A", "B", "C", "D"]
    a, b, c, d = (by_name[k] for k in "ABCD")
    assert a.overall().dp == 1.0 and a.overall().auc == pytest.approx(20 / 21)
    assert a.fps == pytest.approx(100.0) and a.sequences["one"].fps == pytest.approx(100.0)
    assert b.overall().dp == 0.5 and b.overall().auc == pytest.approx(10 / 21)
    assert b.fps is None
    assert list(c.sequences) == ["two"] and "no result file" in c.missing["one"]
    assert "has 3 boxes but sequence one has 4 frames" in d.missing["one"]
    # D's "two" was written 0-based: read as 1-based it is off by one pixel in x and y
    assert d.sequences["two"].scores.auc < 20 / 21
    zero = rp.evaluate(results, sequences, trackers=["D"], one_based=False)[0]
    assert zero.sequences["two"].scores.auc == pytest.approx(20 / 21)


def test_truncate_accepts_longer_results(results, sequences):
    short = [s.head(2) for s in sequences]
    strict = rp.evaluate(results, short, trackers=["A"])[0]
    assert set(strict.missing) == {"one", "two"}
    loose = rp.evaluate(results, short, trackers=["A"], truncate=True)[0]
    assert loose.overall().dp == 1.0 and loose.sequences["one"].frames == 2
    assert loose.fps == pytest.approx(100.0)


def test_summary_content(results, sequences):
    data = rp.summary(rp.evaluate(results, sequences), sequences)["trackers"]
    b = data["B"]
    assert b["dp"] == 0.5 and b["auc"] == pytest.approx(10 / 21, abs=1e-6) and b["fps"] is None
    assert b["sequences"]["one"] == {
        "dp": 0.0,
        "auc": 0.0,
        "norm_precision": 0.0,
        "fps": None,
        "frames": 4,
    }
    assert b["attributes"]["IV"] == {"dp": 0.0, "auc": 0.0, "sequences": 1}
    assert b["attributes"]["OCC"]["dp"] == 1.0
    assert len(b["curves"]["precision"]) == 51 and len(b["curves"]["success"]) == 21
    assert b["curves"]["precision"][29] == 0.5 and b["curves"]["precision"][30] == 1.0
    assert data["A"]["fps"] == pytest.approx(100.0)
    assert "one" in data["C"]["missing"]


def test_markdown_sorted_by_auc_with_attributes(results, sequences):
    skipped = [Problem("three", "frames but no annotation file")]
    text = rp.markdown_table(rp.evaluate(results, sequences), sequences, "Toy", skipped)
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "Tracker" not in ln]
    order = [r.split("|")[1].strip() for r in rows[:4]]
    assert order[0] == "A" and order.index("B") > order.index("C")  # C: perfect on "two" only
    assert "**1.000**" in rows[0] and "100.0" in rows[0]
    assert "IV (1)" in text and "OCC (1)" in text
    assert "D on one:" in text
    per_seq = next(ln for ln in text.splitlines() if ln.startswith("| one | 4 |"))
    assert per_seq.split("|")[3:7] == [" 1.000 / 0.952 ", " — ", " — ", " 0.000 / 0.000 "]
    assert "- three: frames but no annotation file" in text


def test_write_report_files(tmp_path, results, sequences):
    written = rp.write_report(rp.evaluate(results, sequences), sequences, tmp_path / "rep", "Toy")
    for key in ("summary", "table", "precision", "success", "precision_IV", "success_OCC"):
        assert written[key].is_file()
    assert written["precision"].read_bytes()[:8] == PNG
    assert written["success_OCC"].name == "success_OCC.png"
    assert set(json.loads(written["summary"].read_text())["trackers"]) == {"A", "B", "C", "D"}


def test_read_summary_takes_the_current_and_the_flat_form(tmp_path, results, sequences):
    entries = rp.summary(rp.evaluate(results, sequences), sequences)["trackers"]
    new = tmp_path / "new.json"
    new.write_text(json.dumps({"dataset": "/data/toy", "darken": None, "trackers": entries}))
    flat = tmp_path / "flat.json"
    flat.write_text(json.dumps(entries))
    assert rp.read_summary(new) == rp.read_summary(flat) == entries
    (tmp_path / "bad.json").write_text('{"A": 1}')
    with pytest.raises(rp.DatasetError, match="not an OPE summary"):
        rp.read_summary(tmp_path / "bad.json")


def test_folder_layouts(tmp_path, results, sequences):
    single = rp.evaluate(results / "A", sequences)
    assert [r.name for r in single] == ["A"]
    out = tmp_path / "benchout"
    (out / "results").mkdir(parents=True)
    (results / "B").rename(out / "results" / "B")
    assert [r.name for r in rp.evaluate(out, sequences)] == ["B"]
    with pytest.raises(DatasetError, match="no results for Z"):
        rp.evaluate(results, sequences, trackers=["Z"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no tracker result folders"):
        rp.evaluate(tmp_path / "empty", sequences)
