"""``adtrack bench`` and ``adtrack score`` through the project's command line."""

from __future__ import annotations

import json
import re

import pytest
from test_eval_fixtures import make_dataset

from scenarios.cli import main


def test_bench_then_score_agree(tmp_path, capsys):
    make_dataset(tmp_path / "data")
    out = tmp_path / "out"
    code = main([
        "bench", str(tmp_path / "data"), "--trackers", "static", "--out", str(out),
        "--workers", "0", "--no-progress", "--title", "Toy",
    ])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert printed.startswith("# Toy") and "| static |" in printed
    bench = json.loads((out / "summary.json").read_text())["trackers"]
    for name in ("precision.png", "success.png", "results.md"):
        assert (out / name).is_file()
    code = main(
        ["score", str(out), "--dataset", str(tmp_path / "data"), "--out", str(tmp_path / "s")]
    )
    assert code == 0
    scored = json.loads((tmp_path / "s" / "summary.json").read_text())["trackers"]
    assert scored["static"]["dp"] == bench["static"]["dp"]
    assert scored["static"]["auc"] == bench["static"]["auc"]
    assert scored["static"]["sequences"].keys() == {"alpha", "beta"}


def test_bench_filters_and_frame_limit(tmp_path):
    make_dataset(tmp_path / "data", names=("car1", "car2", "boat"))
    out = tmp_path / "out"
    args = ["bench", str(tmp_path / "data"), "--trackers", "static", "--out", str(out)]
    assert (
        main([*args, "--workers", "0", "--no-progress", "--sequences", "car*", "--max-frames", "4"])
        == 0
    )
    data = json.loads((out / "summary.json").read_text())["trackers"]["static"]
    assert set(data["sequences"]) == {"car1", "car2"}
    assert all(s["frames"] == 4 for s in data["sequences"].values())


def test_errors_are_reported_with_exit_code(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code = main(
        ["bench", str(tmp_path / "empty"), "--trackers", "static", "--out", str(tmp_path / "o")]
    )
    assert code == 2
    assert "no sequences found" in capsys.readouterr().err
    make_dataset(tmp_path / "data")
    code = main(
        ["bench", str(tmp_path / "data"), "--trackers", "nope", "--out", str(tmp_path / "o")]
    )
    assert code == 2
    assert "unknown tracker 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", str(tmp_path / "data"), "--max-frames", "0"])


def test_list_trackers(capsys):
    assert main(["bench", "--list-trackers"]) == 0
    names = capsys.readouterr().out.split()
    assert "static" in names


def test_bench_accepts_a_factory_spec(tmp_path):
    make_dataset(tmp_path / "data", names=("alpha",), n=5)
    out = tmp_path / "out"
    spec = "adtrack.eval.trackers:StaticTracker"
    args = ["bench", str(tmp_path / "data"), "--trackers", spec, "--out", str(out)]
    assert main([*args, "--workers", "0", "--no-progress"]) == 0
    data = json.loads((out / "summary.json").read_text())["trackers"]
    assert list(data) == [spec]
    assert (out / "results" / "adtrack.eval.trackers_StaticTracker" / "alpha.txt").is_file()


def test_bench_reports_a_tracker_that_failed_everywhere(tmp_path, capsys):
    make_dataset(tmp_path / "data", n=5)
    out = tmp_path / "out"
    spec = "test_eval_runner:ExplodingTracker"
    args = ["bench", str(tmp_path / "data"), "--trackers", f"static,{spec}", "--out", str(out)]
    assert main([*args, "--workers", "0", "--no-progress"]) == 1
    data = json.loads((out / "summary.json").read_text())["trackers"]
    assert data[spec]["dp"] is None and set(data[spec]["missing"]) == {"alpha", "beta"}
    assert data["static"]["dp"] is not None
    assert "RuntimeError: boom" in (out / "results.md").read_text()


def test_bench_summary_has_trackers_and_metadata_and_score_reads_both_forms(tmp_path):
    make_dataset(tmp_path / "data", names=("alpha",), n=5)
    out = tmp_path / "out"
    spec = "adtrack.eval.trackers:StaticTracker"
    args = ["bench", str(tmp_path / "data"), "--trackers", spec, "--out", str(out)]
    assert main([*args, "--workers", "0", "--no-progress", "--darken", "dark:3"]) == 0
    data = json.loads((out / "summary.json").read_text())
    assert list(data["trackers"]) == [spec]
    assert data["dataset"] == str((tmp_path / "data").resolve())
    assert data["darken"]["seed"] == 3 and data["darken"]["gain"] == 4.0
    assert data["version"] and data["date"][:2] == "20"
    score = ["score", str(out), "--dataset", str(tmp_path / "data")]
    # the summary names the module:factory tracker whose folder lost its colon
    assert main([*score, "--out", str(tmp_path / "s1")]) == 0
    assert list(json.loads((tmp_path / "s1" / "summary.json").read_text())["trackers"]) == [spec]
    (out / "summary.json").write_text(json.dumps(data["trackers"]))  # the earlier flat form
    assert main([*score, "--out", str(tmp_path / "s2")]) == 0
    assert list(json.loads((tmp_path / "s2" / "summary.json").read_text())["trackers"]) == [spec]


def test_score_of_only_garbage_fails_and_prints_the_reasons(tmp_path, capsys):
    make_dataset(tmp_path / "data", names=("alpha", "beta"), n=5)
    results = tmp_path / "res" / "mine"
    results.mkdir(parents=True)
    (results / "alpha.txt").write_text("not,a,box,here\n" * 5)
    (results / "beta.txt").write_text("1,2,3,4\n")
    code = main(["score", str(tmp_path / "res"), "--dataset", str(tmp_path / "data")])
    err = capsys.readouterr().err
    assert code == 1
    assert "no result file could be scored" in err
    assert "mine on alpha:" in err and "not a number" in err
    assert "mine on beta:" in err and "has 1 boxes but sequence beta has 5 frames" in err


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda d: None, "cannot read sequence config"),
        (lambda d: (d / "cfg.json").write_text("[{oops"), "invalid JSON"),
        (
            lambda d: (d / "cfg.json").write_text(
                '[{"name": "alpha", "path": "alpha", "startFrame": 1, "endFrame": 3}]'
            ),
            "gives frame ranges of UAV123-layout datasets",
        ),
    ],
    ids=["missing", "invalid-json", "not-uav123-layout"],
)
def test_bench_seq_config_problems_are_errors(tmp_path, capsys, setup, message):
    make_dataset(tmp_path / "data", n=5)
    setup(tmp_path)
    code = main([
        "bench", str(tmp_path / "data"), "--trackers", "static", "--out", str(tmp_path / "o"),
        "--workers", "0", "--no-progress", "--seq-config", str(tmp_path / "cfg.json"),
    ])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert re.search(message, err) and str(tmp_path) in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_bench_sequences_matching_nothing_names_the_pattern(tmp_path, capsys):
    make_dataset(tmp_path / "data", n=5)
    code = main([
        "bench", str(tmp_path / "data"), "--trackers", "static", "--out", str(tmp_path / "o"),
        "--workers", "0", "--no-progress", "--sequences", "car*,boat",
    ])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert "no sequence matches 'car*,boat'" in err and "alpha, beta" in err
