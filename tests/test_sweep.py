"""adtrack sweep: seeds, plan, resume after a kill or Ctrl-C, failures, aggregate, plots, Ray.

The closed-loop sweeps are tiny (96x72 camera, 1.2 s) and share one reference
sweep on the process pool; the interrupted sweeps and the Ray sweep must end with
exactly its results (apart from timing fields).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from adtrack.files import atomic_write
from scenarios.cli import main
from scenarios.sweep import SceneProbe, SweepError, SweepSpec, parse_seeds, plan, run_sweep
from scenarios.sweep_report import binned, estimate, summary_rows, write_report
from scenarios.sweep_store import SweepStore, SweepStoreError

#: t quantiles (0.975) from a Student-t table: 3 and 2 degrees of freedom.
T975_DF3, T975_DF2 = 3.182446, 4.302653
#: Passes the schema but fails when the world is built: only 48 lamps in the layout.
BAD_SCENARIO = """\
description: a lamp index beyond the layout (fails when the run builds its world)
lighting:
  lamps:
    flicker: mains
    flicker_lamps: [9999]
"""
#: Fields that measure time, not behaviour (they differ between equal runs).
TIMING_METRICS = ("camera_fps", "realtime_factor", "stage_ms")


# ----------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(("text", "seeds"), [
    ("0-99", tuple(range(100))), ("0,3,7", (0, 3, 7)), ("0-4,10", (0, 1, 2, 3, 4, 10)),
    ("7", (7,)), (" 2 - 3 , 9", (2, 3, 9)), ("5-5", (5,)),
])
def test_parse_seeds(text: str, seeds: tuple[int, ...]) -> None:
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(("text", "named"), [
    ("5-2", "'5-2'"), ("a", "'a'"), ("-1", "'-1'"), ("1,,2", "''"), ("0-3,2", "repeats seed 2"),
    ("1-x", "'1-x'"), ("0-200000", "more than 100000"),
])
def test_parse_seeds_errors_name_the_value(text: str, named: str) -> None:
    with pytest.raises(ValueError, match="seeds") as info:
        parse_seeds(text)
    assert named in str(info.value)


def test_command_line_errors_name_the_value(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "out")
    with pytest.raises(SystemExit) as info:
        main(["sweep", "urban_night_car", "--seeds", "9-3", "--out", out])
    assert info.value.code == 2
    assert "'9-3' runs backwards" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "urban_night_car", "--seeds", "0", "--trackers", "adtrack,kcf",
              "--out", out])
    assert "unknown tracker 'kcf'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "urban_night_car", "--seeds", "0", "--duration", "-1", "--out", out])
    assert "'-1'" in capsys.readouterr().err
    assert main(["sweep", "urban_night_car", "--out", out]) == 2
    assert "--seeds is required" in capsys.readouterr().err
    assert main(["sweep", "no_such_scenario", "--seeds", "0", "--out", out]) == 2
    assert "'no_such_scenario'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_spec_validation() -> None:
    with pytest.raises(ValueError, match=r"SweepSpec\.seeds must be a list that does not repeat "
                                         r"a value, got \(1, 1\)"):
        SweepSpec(scenarios=("urban_night_car",), seeds=(1, 1))
    with pytest.raises(ValueError, match="unknown tracker 'kcf'"):
        SweepSpec(scenarios=("urban_night_car",), seeds=(0,), trackers=("kcf",))
    with pytest.raises(ValueError, match="resolution"):
        SweepSpec(scenarios=("urban_night_car",), seeds=(0,), resolution=(0, 72))


def test_plan_is_seed_major_and_names_are_unique(tmp_path: Path) -> None:
    spec = SweepSpec(scenarios=("urban_night_car", "bridge_occlusion"), seeds=(4, 2),
                     trackers=("adtrack", "bacf"))
    tasks, settings = plan(spec)
    assert [(t.seed, t.scenario, t.tracker) for t in tasks[:4]] == [
        (4, "urban_night_car", "adtrack"), (4, "urban_night_car", "bacf"),
        (4, "bridge_occlusion", "adtrack"), (4, "bridge_occlusion", "bacf")]
    assert len(tasks) == 8 and {t.seed for t in tasks[4:]} == {2}
    assert set(settings["scenarios"]) == {"urban_night_car", "bridge_occlusion"}
    copy = tmp_path / "urban_night_car.yaml"
    copy.write_text("description: a file with a built-in scenario's name\n", encoding="utf-8")
    with pytest.raises(ValueError, match="two scenarios are named 'urban_night_car'"):
        plan(SweepSpec(scenarios=("urban_night_car", str(copy)), seeds=(0,)))


def test_fingerprint_ignores_description_and_regression(tmp_path: Path) -> None:
    """Editing a scenario's text or its regression expectations keeps its sweeps valid."""
    source = Path("scenarios/urban_night_car.yaml").read_text(encoding="utf-8")
    assert "\nregression:" in source and "\ndescription:" in source

    def fingerprints(text: str) -> tuple[str, str]:
        path = tmp_path / "urban_night_car.yaml"
        path.write_text(text, encoding="utf-8")
        settings = plan(SweepSpec(scenarios=(str(path),), seeds=(0,)))[1]
        return settings["scenarios"]["urban_night_car"], \
            settings["legacy_scenarios"]["urban_night_car"]

    base, legacy = fingerprints(source)
    edited = source.replace("\ndescription:", "\ndescription: edited,", 1) \
        .replace("  duration_s: 6\n  seeds: [0]", "  duration_s: 5\n  seeds: [0]", 1)
    assert edited.count("duration_s: 5") == 1
    same, other_legacy = fingerprints(edited)
    assert same == base and other_legacy != legacy
    changed, _ = fingerprints(source.replace("\nduration_s: 20", "\nduration_s: 19", 1))
    assert "\nduration_s: 20" in source and changed != base


def test_store_accepts_a_legacy_fingerprint_and_updates_it(tmp_path: Path) -> None:
    settings = {"controller": "ibvs", "resolution": [96, 72], "duration_s": 1.0,
                "scenarios": {"a": "old"}}
    with SweepStore(tmp_path) as store:
        store.prepare(settings)  # a directory swept with whole-file fingerprints
    with SweepStore(tmp_path) as store:
        store.prepare({**settings, "scenarios": {"a": "new"}, "legacy_scenarios": {"a": "old"}})
        assert json.loads((tmp_path / "sweep.json").read_text())["scenarios"] == {"a": "new"}
        store.prepare({**settings, "scenarios": {"a": "new"}, "legacy_scenarios": {"a": "x"}})
        with pytest.raises(SweepStoreError, match="scenario 'a' differs"):
            store.prepare({**settings, "scenarios": {"a": "newer"},
                           "legacy_scenarios": {"a": "old"}})
    assert "legacy_scenarios" not in json.loads((tmp_path / "sweep.json").read_text())


# ----------------------------------------------------------------------------- store


def test_store_refuses_other_settings_and_a_second_writer(tmp_path: Path) -> None:
    settings = {"controller": "ibvs", "resolution": [96, 72], "duration_s": 1.0,
                "scenarios": {"a": "f1"}}
    with SweepStore(tmp_path) as store:
        store.prepare(settings)
        with pytest.raises(SweepStoreError, match="another sweep"), SweepStore(tmp_path):
            pass
    with SweepStore(tmp_path) as store:
        store.prepare({**settings, "scenarios": {"b": "f2"}})  # a new scenario joins
        with pytest.raises(SweepStoreError, match=r"resolution = \[96, 72\].*\[160, 120\]"):
            store.prepare({**settings, "resolution": [160, 120]})
        with pytest.raises(SweepStoreError, match="scenario 'a' differs"):
            store.prepare({**settings, "scenarios": {"a": "changed"}})
    recorded = json.loads((tmp_path / "sweep.json").read_text())
    assert recorded["scenarios"] == {"a": "f1", "b": "f2"}


# ----------------------------------------------------------------------------- probe


def test_scene_probe_hand_computed() -> None:
    """Frame 1: black with a red 16x10 box (luma 0.299); frame 2: grey 0.2, target hidden."""
    probe = SceneProbe()
    red = np.zeros((72, 96, 3), np.uint8)
    red[10:20, 20:36, 0] = 255
    grey = np.full((72, 96, 3), 51, np.uint8)
    probe.on_frame(None, SimpleNamespace(image=red),
                   SimpleNamespace(truth_box=(20.0, 10.0, 16.0, 10.0)))
    probe.on_frame(None, SimpleNamespace(image=grey), SimpleNamespace(truth_box=(math.nan,) * 4))
    block = probe.finish(Path("."))
    first = 0.299 * 160 / (72 * 96)
    assert block["light_level"] == pytest.approx((first + 0.2) / 2)
    assert block["target_luminance"] == pytest.approx(0.299)
    assert block["target_size_px"] == pytest.approx(math.sqrt(160))
    assert block["visible_frames"] == 1


# ----------------------------------------------------------------------------- aggregate


def fake_record(seed: int, lock: float | None, dp: float | None = 1.0,
                first_loss: float | None = None, tracker: str = "adtrack",
                light: float = 0.1, size: float = 10.0) -> dict:
    if lock is None:
        return {"scenario": "a", "tracker": tracker, "seed": seed, "status": "failed",
                "error": "ValueError: broken | badly", "metrics": None}
    metrics = {"lock_fraction": lock, "dp": dp, "auc": lock / 2, "mean_iou": lock / 2,
               "first_loss_s": first_loss,
               "scene": {"light_level": light, "target_size_px": size}}
    return {"scenario": "a", "tracker": tracker, "seed": seed, "status": "ok", "error": None,
            "metrics": metrics}


def test_estimate_hand_computed() -> None:
    est = estimate([0.2, 0.4, 0.6, 0.8])
    half = T975_DF3 * math.sqrt(0.2 / 3) / 2  # s = sqrt(0.2 / 3), s / sqrt(4)
    assert est.mean == pytest.approx(0.5)
    assert (est.low, est.high) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-6)
    clipped = estimate([1.0, 1.0, 0.5, None])
    assert clipped.n == 3 and clipped.mean == pytest.approx(5 / 6)
    assert clipped.low == pytest.approx(5 / 6 - T975_DF2 * math.sqrt(1 / 12) / math.sqrt(3),
                                        abs=1e-6)
    assert clipped.high == 1.0
    assert estimate([0.7]) == type(est)(0.7, None, None, 1)
    assert estimate([0.4, 0.4]).low == 0.4


def test_summary_rows_hand_computed() -> None:
    records = [fake_record(0, 0.2), fake_record(1, 0.4, first_loss=2.0),
               fake_record(2, 0.6, dp=0.5), fake_record(3, 0.8, dp=None, first_loss=4.0),
               fake_record(4, None), fake_record(0, 1.0, tracker="bacf", size=20.0)]
    rows = summary_rows(records)
    assert [(r["scenario"], r["tracker"]) for r in rows] == [("a", "adtrack"), ("a", "bacf")]
    row = rows[0]
    assert (row["runs"], row["failed"], row["lost_runs"]) == (5, 1, 2)
    assert row["first_loss_s"] == pytest.approx(3.0)
    assert row["lock_fraction"]["mean"] == pytest.approx(0.5)
    assert row["lock_fraction"]["low"] == pytest.approx(0.5 - T975_DF3 * math.sqrt(0.2 / 3) / 2,
                                                        abs=1e-6)
    assert row["dp"]["n"] == 3 and row["dp"]["mean"] == pytest.approx(5 / 6)
    assert row["auc"]["mean"] == pytest.approx(0.25)
    assert rows[1]["target_size_px"] == 20.0 and rows[1]["lock_fraction"]["low"] is None


def test_binned_equal_count_bins() -> None:
    """Light levels 0..14 (one run each) in 5 bins of 3 runs; lock fraction 0.5 + light / 100."""
    records = [fake_record(k, 0.5 + k / 100, light=float(k)) for k in range(15)]
    records.append(fake_record(15, None))
    curve = binned(records, "light_level", "lock_fraction")
    assert curve["edges"] == pytest.approx([0.0, 2.8, 5.6, 8.4, 11.2, 14.0])
    points = curve["trackers"]["adtrack"]
    assert [p["x"] for p in points] == pytest.approx([1, 4, 7, 10, 13])
    assert [p["mean"] for p in points] == pytest.approx([0.51, 0.54, 0.57, 0.60, 0.63])
    assert all(p["n"] == 3 for p in points)
    half = T975_DF2 * 0.01 / math.sqrt(3)  # three values 0.01 apart: s = 0.01
    assert (points[2]["low"], points[2]["high"]) == pytest.approx((0.57 - half, 0.57 + half))


def test_report_files(tmp_path: Path) -> None:
    records = [fake_record(k, 0.2 * (k % 5), light=0.05 * (k + 1), size=5.0 + k,
                           tracker="adtrack" if k < 5 else "bacf") for k in range(10)]
    records.append(fake_record(11, None))
    for record in records:
        atomic_write(tmp_path / "results" / f"{record['tracker']}{record['seed']}.json",
                     json.dumps(record))
    (tmp_path / "results" / "notes.json").write_text("[1, 2]")  # not a record: ignored
    path = write_report(tmp_path)
    text = path.read_text()
    # Lock fractions 0, 0.2, .., 0.8: s^2 = 0.1, t(0.975, 4) = 2.776445.
    half = 2.776445 * math.sqrt(0.1 / 5)
    assert f"| a | adtrack | 6 | 1 | 0.400 [{0.4 - half:.3f}, {0.4 + half:.3f}] |" in text
    assert "ValueError: broken \\| badly" in text
    rows = (tmp_path / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("scenario,tracker,runs,failed,lock_fraction_mean,")
    assert len(rows) == 3
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["bins"]["light_level"]["dp"] == binned(records, "light_level", "dp")
    for name in ("vs_light_level.png", "vs_target_size.png"):
        image = cv2.imread(str(tmp_path / "plots" / name))
        assert image is not None and image.shape == (396, 990, 3)
        assert image.std() > 10


# ----------------------------------------------------------------------------- sweeps


def comparable(out: Path) -> dict[str, dict]:
    """The result records of ``out`` without timing fields and worker identity."""
    records = {}
    for path in sorted((out / "results").glob("*.json")):
        record = json.loads(path.read_text())
        for key in ("wall_s", "worker", "traceback"):
            record.pop(key)
        if record["metrics"] is not None:
            for key in TIMING_METRICS:
                record["metrics"].pop(key)
        records[path.name] = record
    return records


@pytest.fixture(scope="module")
def sweep_spec(tmp_path_factory) -> SweepSpec:
    bad = tmp_path_factory.mktemp("scenarios") / "lamp_index_error.yaml"
    bad.write_text(BAD_SCENARIO, encoding="utf-8")
    return SweepSpec(scenarios=("urban_night_car", str(bad)), seeds=(0, 1),
                     trackers=("adtrack", "bacf"), resolution=(96, 72), duration_s=1.2)


@pytest.fixture(scope="module")
def reference(sweep_spec: SweepSpec, tmp_path_factory) -> Path:
    """The sweep, uninterrupted, on a pool of two spawned worker processes."""
    out = tmp_path_factory.mktemp("reference")
    summary = run_sweep(sweep_spec, out, workers=2, progress=False)
    assert (summary.planned, summary.ran, summary.failed) == (8, 8, 4)
    return out


def test_reference_sweep(reference: Path) -> None:
    records = comparable(reference)
    assert len(records) == 8
    ok = [r for r in records.values() if r["status"] == "ok"]
    failed = [r for r in records.values() if r["status"] == "failed"]
    assert {r["scenario"] for r in ok} == {"urban_night_car"}
    assert {r["scenario"] for r in failed} == {"lamp_index_error"}
    for record in failed:
        assert "flicker_lamps must index the 48 lamps" in record["error"]
        assert record["run_dir"] is None
    for record in ok:
        run_dir = reference / record["run_dir"]
        assert json.loads((run_dir / "metrics.json").read_text())["lock_fraction"] == \
            record["metrics"]["lock_fraction"]
        assert (run_dir / "frames.csv").is_file()
        scene = record["metrics"]["scene"]
        assert 0 < scene["light_level"] < 1 and scene["target_size_px"] > 1
    workers = {json.loads(p.read_text())["worker"] for p in (reference / "results").glob("*")}
    assert not any(w.endswith(f":{os.getpid()}") for w in workers)  # ran in worker processes
    text = (reference / "results.md").read_text()
    assert "| urban_night_car | bacf | 2 | 0 |" in text
    assert "| lamp_index_error | adtrack | 0 | InvalidValue: LampConfig.flicker_lamps" in text
    assert sorted(p.name for p in reference.iterdir()) == [
        ".lock", "plots", "results", "results.md", "runs", "summary.csv", "summary.json",
        "sweep.json"]


def sweep_command(spec: SweepSpec, out: Path, *extra: str) -> list[str]:
    seeds = ",".join(map(str, spec.seeds))
    width, height = spec.resolution
    return [sys.executable, "-m", "scenarios.cli", "sweep", *spec.scenarios, "--seeds", seeds,
            "--trackers", ",".join(spec.trackers), "--resolution", f"{width}x{height}",
            "--duration", str(spec.duration_s), "--out", str(out), "--quiet", *extra]


def default_sigint() -> None:
    """In the child before exec: SIGINT back to its default disposition.

    A process started from a background shell (``nohup ... &``) inherits SIGINT as
    ignored, and an ignored signal stays ignored across exec (``restore_signals`` resets
    only SIGPIPE, SIGXFZ and SIGXFSZ); Python installs its KeyboardInterrupt handler
    only when SIGINT is at its default. A child the test interrupts gets it back here,
    however pytest was started.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_and_stop(command: list[str], out: Path, stop: int) -> subprocess.Popen:
    """Start a sweep process, send ``stop`` once its first result is saved, wait for it."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    deadline = time.monotonic() + 120
    while not list((out / "results").glob("*.json")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no result within 120 s"
        time.sleep(0.02)
    process.send_signal(stop)
    process.communicate(timeout=60)
    return process


def results_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (out / "results").glob("*.json")}


def test_killed_sweep_resumes_without_loss_or_duplicates(sweep_spec: SweepSpec,
                                                         reference: Path,
                                                         tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    start_and_stop(sweep_command(sweep_spec, out, "--workers", "1"), out, signal.SIGKILL)
    before = results_bytes(out)
    assert 0 < len(before) < 8
    summary = run_sweep(sweep_spec, out, workers=1, progress=False)
    assert (summary.earlier, summary.ran) == (len(before), 8 - len(before))
    assert all(results_bytes(out)[name] == data for name, data in before.items())
    assert comparable(out) == comparable(reference)
    run_dirs = sorted(str(p.relative_to(out)) for p in out.glob("runs/*/*/*"))
    assert run_dirs == sorted(r["run_dir"] for r in comparable(out).values() if r["run_dir"])
    assert [p.name for p in out.rglob(".*")] == [".lock"]  # no partial file or directory
    again = run_sweep(sweep_spec, out, workers=2, progress=False)
    assert (again.earlier, again.ran) == (8, 0)


def test_ctrl_c_stops_the_pool_keeping_finished_runs(sweep_spec: SweepSpec, reference: Path,
                                                     tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    process = start_and_stop(sweep_command(sweep_spec, out, "--workers", "2"), out,
                             signal.SIGINT)
    assert process.returncode == 130
    finished = comparable(out)
    assert 0 < len(finished) < 8
    assert finished == {name: comparable(reference)[name] for name in finished}
    assert (out / "results.md").is_file()
    assert not (out / ".scratch").exists()


def test_retry_failed_repeats_only_failed_runs(sweep_spec: SweepSpec, reference: Path,
                                               tmp_path: Path, capsys) -> None:
    out = tmp_path / "sweep"
    shutil.copytree(reference, out)
    ok = {n: d for n, d in results_bytes(out).items() if b'"status": "ok"' in d}
    summary = run_sweep(sweep_spec, out, workers=1, progress=False, retry_failed=True)
    assert (summary.earlier, summary.ran, summary.failed) == (4, 4, 4)
    assert all(results_bytes(out)[name] == data for name, data in ok.items())
    (out / "results.md").unlink()
    assert main(["sweep", "--report-only", "--out", str(out)]) == 0
    assert "| urban_night_car | adtrack | 2 | 0 |" in (out / "results.md").read_text()
    assert main(["sweep", *sweep_spec.scenarios, "--seeds", "0,1", "--resolution", "160x120",
                 "--duration", "1.2", "--out", str(out), "--quiet"]) == 2
    assert "resolution = [96, 72]" in capsys.readouterr().err


def test_ray_missing_is_a_clear_error(sweep_spec: SweepSpec, tmp_path: Path,
                                      monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SweepError, match=r"pip install 'adtrack-testbed\[ray\]'"):
        run_sweep(sweep_spec, tmp_path, use_ray=True, ray_address="local")
    assert not list(tmp_path.iterdir())


def test_ray_sweep_equals_process_pool(sweep_spec: SweepSpec, reference: Path,
                                       tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is the optional extra: pip install -e '.[ray]'")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=100 * 2**20)
    try:
        summary = run_sweep(sweep_spec, tmp_path, use_ray=True, progress=False)
    finally:
        ray.shutdown()
    assert (summary.ran, summary.failed) == (8, 4)
    assert comparable(tmp_path) == comparable(reference)
    workers = {json.loads(p.read_text())["worker"] for p in (tmp_path / "results").glob("*")}
    assert not any(w.endswith(f":{os.getpid()}") for w in workers)
