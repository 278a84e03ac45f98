"""The bench runner: result files, resume, bad input, low-light runs, workers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_eval_fixtures import make_dataset, moving_square, write_otb_sequence

from adtrack.eval import runner as rn
from adtrack.eval.darken import LOWLIGHT_PRESETS, cache_key
from adtrack.eval.datasets import read_annotation


class ExplodingTracker:
    """Fails on the third update (module-level so that a spec can name it)."""

    def init(self, frame, box):
        self.n = 0

    def update(self, frame):
        self.n += 1
        if self.n == 3:
            raise RuntimeError("boom")
        return type("R", (), {"box": (0.0, 0.0, 1.0, 1.0)})()


def config(tmp_path, **kw):
    base = {
        "dataset": tmp_path / "data",
        "out": tmp_path / "out",
        "trackers": ("static",),
        "workers": 0,
        "progress": False,
    }
    return rn.BenchConfig(**{**base, **kw})


def test_results_are_otb_format_one_based_with_timing(tmp_path):
    truth = make_dataset(tmp_path / "data")
    run = rn.run_bench(config(tmp_path))
    assert [s.name for s in run.sequences] == ["alpha", "beta"]
    assert run.problems == [] and run.skipped == 0 and len(run.outcomes) == 2
    boxes_path, time_path = rn.result_paths(tmp_path / "out" / "results", "static", "alpha")
    first = boxes_path.read_text().splitlines()[0].split(",")
    x, y, w, h = truth["alpha"][0]
    assert [float(v) for v in first] == [x + 1, y + 1, w, h]  # 1-based on disk
    boxes = read_annotation(boxes_path)  # back to 0-based
    assert np.allclose(boxes, np.repeat(truth["alpha"][:1], 12, axis=0))
    times = np.loadtxt(time_path)
    assert times.shape == (12,) and (times >= 0).all()
    assert json.loads((tmp_path / "out" / "run.json").read_text()) == {"darken": None}


def test_resume_skips_done_and_redoes_partial(tmp_path):
    make_dataset(tmp_path / "data")
    cfg = config(tmp_path)
    rn.run_bench(cfg)
    again = rn.run_bench(cfg)
    assert again.skipped == 2 and again.outcomes == []
    boxes = rn.result_paths(cfg.results_dir, "static", "beta")[0]
    boxes.write_text("".join(boxes.read_text().splitlines(keepends=True)[:5]))  # interrupted
    alpha_times = rn.result_paths(cfg.results_dir, "static", "alpha")[1]
    alpha_times.unlink()  # a results file without its timing is not done either
    third = rn.run_bench(cfg)
    assert third.skipped == 0
    assert sorted(o.sequence for o in third.outcomes) == ["alpha", "beta"]
    assert len(boxes.read_text().splitlines()) == 12 and alpha_times.is_file()


def test_frame_limit(tmp_path):
    make_dataset(tmp_path / "data", n=12)
    cfg = config(tmp_path, max_frames=5)
    run = rn.run_bench(cfg)
    assert all(len(s) == 5 for s in run.sequences)
    boxes = rn.result_paths(cfg.results_dir, "static", "alpha")[0]
    assert len(boxes.read_text().splitlines()) == 5


def test_bad_sequences_are_reported_and_others_still_run(tmp_path):
    root = tmp_path / "data"
    make_dataset(root, names=("good",))
    frames, gt = moving_square(6)
    write_otb_sequence(root, "counts", frames, gt, extra_lines=2)
    broken = write_otb_sequence(root, "broken", frames, gt)
    (broken / "img" / "0004.png").write_bytes(b"not a png")
    bad_line = write_otb_sequence(root, "badline", frames, gt)
    lines = (bad_line / "groundtruth_rect.txt").read_text().splitlines()
    lines[2] = "1,2,three,4"
    (bad_line / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    messages = []
    run = rn.run_bench(config(tmp_path), log=messages.append)
    problems = {p.where: p.message for p in run.problems}
    assert set(problems) == {"counts", "broken", "badline"}
    assert "6 frames but 8 annotation lines" in problems["counts"]
    assert "0004.png" in problems["broken"] and "cannot decode" in problems["broken"]
    assert "groundtruth_rect.txt:3:" in problems["badline"]
    assert len(messages) == 3
    good = next(s for s in run.sequences if s.name == "good")
    assert rn.is_done(tmp_path / "out" / "results", "static", good)
    assert not rn.result_paths(tmp_path / "out" / "results", "static", "broken")[0].exists()


def test_failing_tracker_does_not_stop_others(tmp_path):
    make_dataset(tmp_path / "data")
    spec = "test_eval_runner:ExplodingTracker"
    run = rn.run_bench(config(tmp_path, trackers=("static", spec)), log=lambda m: None)
    errors = [o for o in run.outcomes if o.error]
    assert len(errors) == 2 and all("RuntimeError: boom" in o.error for o in errors)
    assert all(o.error is None for o in run.outcomes if o.tracker == "static")


def test_unknown_tracker_and_empty_dataset_fail_early(tmp_path):
    (tmp_path / "data").mkdir()
    with pytest.raises(ValueError, match="unknown tracker"):
        rn.run_bench(config(tmp_path, trackers=("nope",)))
    with pytest.raises(ValueError, match="no sequences found"):
        rn.run_bench(config(tmp_path))


def test_night_run_uses_cache_and_refuses_mixed_conditions(tmp_path):
    make_dataset(tmp_path / "data", names=("alpha",), n=6)
    night = LOWLIGHT_PRESETS["night"]
    cfg = config(tmp_path, darken=night, darken_seed=4)
    run = rn.run_bench(cfg)
    assert run.problems == []
    cached = tmp_path / "out" / "cache" / cache_key(night, 4) / "alpha"
    assert len(list(cached.glob("*.png"))) == 6
    assert json.loads((tmp_path / "out" / "run.json").read_text())["darken"]["seed"] == 4
    with pytest.raises(ValueError, match="other conditions"):
        rn.run_bench(config(tmp_path))
    with pytest.raises(ValueError, match="other conditions"):
        rn.run_bench(config(tmp_path, darken=night, darken_seed=5))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"trackers": ()}, r"BenchConfig\.trackers must be a list of at least 1 .*got 0 items"),
        ({"trackers": ("a", "")}, r"BenchConfig\.trackers must be a list of non-empty names"),
        ({"trackers": ("a", "a")}, "repeat"),
        ({"workers": -1}, "workers"),
        ({"max_frames": 0}, "max_frames"),
        ({"darken_seed": -2}, "darken_seed"),
    ],
)
def test_config_validation(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        config(tmp_path, **kwargs)


def test_worker_processes_give_the_same_boxes(tmp_path):
    make_dataset(tmp_path / "data")
    serial = config(tmp_path, out=tmp_path / "serial")
    parallel = config(tmp_path, out=tmp_path / "parallel", workers=2)
    rn.run_bench(serial)
    run = rn.run_bench(parallel)
    assert run.problems == [] and len(run.outcomes) == 2
    for name in ("alpha", "beta"):
        a = rn.result_paths(serial.results_dir, "static", name)[0].read_text()
        b = rn.result_paths(parallel.results_dir, "static", name)[0].read_text()
        assert a == b
