"""OTB-layout export: files the OPE reader understands, NaN rows, attributes, determinism."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from adtrack.eval.datasets import UAV123_ATTRIBUTES, discover, load_otb_sequence
from scenarios.cli import main
from scenarios.export import (
    PilotConfig,
    SequenceSpec,
    _Stats,
    benchmark_specs,
    compute_attributes,
    export_sequence,
    preset_spec,
)
from sim.groundtruth import NAN_BOX

SMALL = {"width": 160, "height": 120}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    # A wobble wider than the field of view swings the target out of the image.
    pilot = PilotConfig(standoff_m=12.0, height_m=9.0, gimbal_rate_deg_s=300.0,
                        aim_wobble_deg=70.0, aim_wobble_period_s=0.8)
    spec = preset_spec("urban_night", frames=14, seed=3, pilot=pilot, name="wobble", **SMALL)
    summary = export_sequence(spec, root)
    return root, spec, summary


def test_export_is_read_by_the_ope_reader(exported):
    root, spec, summary = exported
    seq = load_otb_sequence(root / spec.name)
    assert len(seq) == spec.frames
    assert seq.frames[0].name == "0001.jpg"
    assert seq.attributes == summary["attributes"]
    assert list(seq.attributes) == list(UAV123_ATTRIBUTES)
    scan = discover(root)
    assert [s.name for s in scan.sequences] == [spec.name] and not scan.problems
    assert scan.attribute_names() == list(UAV123_ATTRIBUTES)
    frames = [json.loads(line) for line in (root / spec.name / "frames.jsonl").open()]
    assert len(frames) == spec.frames
    for row, meta in zip(seq.ground_truth, frames, strict=True):
        box = meta["targets"][0]["truth"]["visible_box"]
        if box[0] is None:
            assert np.all(np.isnan(row))
        else:
            np.testing.assert_allclose(row, box, atol=0.01)  # reader's 0-based == ours


def test_target_leaving_the_view_gives_nan_rows(exported):
    root, spec, summary = exported
    seq = load_otb_sequence(root / spec.name)
    missing = np.isnan(seq.ground_truth).any(axis=1)
    assert missing.any() and not missing.all()
    assert summary["attributes"]["OV"]
    lines = (root / spec.name / "groundtruth_rect.txt").read_text().splitlines()
    assert {lines[i] for i in np.flatnonzero(missing)} == {"NaN,NaN,NaN,NaN"}


def test_metadata_records_every_parameter(exported):
    root, spec, _ = exported
    meta = json.loads((root / spec.name / "metadata.json").read_text())
    sensor = meta["session"]["sensor"]
    for field in ("exposure_max_s", "qe", "full_well_e", "read_noise_e", "row_noise_e",
                  "dark_current_e_per_s", "prnu", "dsnu", "adc_bits", "black_level_dn", "gamma",
                  "vignetting_exponent", "poisson_exact_below_e"):
        assert field in sensor
    assert meta["session"]["intrinsics"]["width"] == SMALL["width"]
    assert meta["pilot"]["aim_wobble_deg"] == 70.0
    assert meta["world"]["physics_hz"] == 240
    frame = json.loads((root / spec.name / "frames.jsonl").open().readline())
    for key in ("exposure_s", "gain", "camera_pose", "gimbal", "drone", "targets", "renderer"):
        assert key in frame


def test_export_is_deterministic(tmp_path, exported):
    root, spec, _ = exported
    again = export_sequence(spec, tmp_path)
    a, b = root / spec.name, tmp_path / spec.name
    assert (a / "groundtruth_rect.txt").read_text() == (b / "groundtruth_rect.txt").read_text()
    assert (a / "img" / "0007.jpg").read_bytes() == (b / "img" / "0007.jpg").read_bytes()
    assert again["attributes"] == json.loads((a / "attributes.json").read_text())["attributes"]


def _stats(boxes, fractions=None, visibility=None, pixels=None):
    n = len(boxes)
    stats = _Stats()
    stats.boxes = [tuple(b) for b in boxes]
    stats.fractions = fractions or [1.0] * n
    stats.visibility = visibility or [1.0] * n
    stats.pixels = pixels or [0 if math.isnan(b[0]) else int(b[2] * b[3]) for b in boxes]
    stats.projected_area = [400.0] * n
    stats.contrast = [0.5] * n
    stats.illuminance = [10.0] * n
    stats.view_dirs = [np.array([1.0, 0.0, 0.0])] * n
    stats.camera_shift_px = [1.0] * n
    stats.similar_near = [False] * n
    return stats


def test_attribute_thresholds_by_hand():
    steady = [(10.0, 10.0, 40.0, 30.0)] * 4
    flags, _ = compute_attributes(_stats(steady))
    assert not any(flags.values())
    grown = [*steady, (10.0, 10.0, 90.0, 65.0)]  # sqrt(area) ratio 2.2 > 2
    assert compute_attributes(_stats(grown))[0]["SV"]
    wide = [*steady, (10.0, 10.0, 90.0, 30.0)]  # aspect ratio x2.25
    flags, values = compute_attributes(_stats(wide))
    assert flags["ARC"] and values["aspect_ratio_range"][1] == pytest.approx(2.25)
    small = [(10.0, 10.0, 19.0, 20.0)] * 3  # 380 px < 400
    assert compute_attributes(_stats(small))[0]["LR"]
    jump = [*steady, (31.0, 10.0, 40.0, 30.0)]  # centre moves 21 px
    assert compute_attributes(_stats(jump))[0]["FM"]
    slow = [*steady, (29.0, 10.0, 40.0, 30.0)]  # 19 px
    assert not compute_attributes(_stats(slow))[0]["FM"]
    out = compute_attributes(_stats(steady, fractions=[1.0, 0.9, 1.0, 1.0]))[0]
    assert out["OV"]
    hidden = compute_attributes(_stats(steady, visibility=[1.0, 0.5, 1.0, 1.0]))[0]
    assert hidden["POC"] and not hidden["FOC"]
    gone = compute_attributes(_stats([*steady, NAN_BOX], pixels=[1200, 1200, 1200, 1200, 0]))[0]
    assert gone["FOC"]


def test_benchmark_covers_presets_and_variants():
    specs = benchmark_specs(24, frames=10, seed=5, **SMALL)
    assert len(specs) == 24 and len({s.name for s in specs}) == 24
    assert {s.origin["preset"] for s in specs} == {"urban_night", "dusk", "moonless_rural", "day"}
    assert {s.origin["target"] for s in specs} == {"car", "pedestrian", "drone"}
    assert [s.seed for s in specs] == list(range(5, 29))


def test_bad_input_is_named(tmp_path):
    with pytest.raises(ValueError, match="unknown world preset 'noon'"):
        preset_spec("noon", frames=10, seed=0)
    with pytest.raises(ValueError, match="frames"):
        SequenceSpec("x", None, None, PilotConfig(), frames=1, seed=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="standoff_m"):
        PilotConfig(standoff_m=-1.0)
    assert main(["export", "noon", "--frames", "3", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["export", "urban_night", "--size", "100000x100000"],
         "argument --size: each side must be 16 to 4096 pixels"),
        (["export", "urban_night", "--frames", "1000000000"],
         "argument --frames: at most 108000 frames"),
        (["export", "urban_night", "--seed", "-1"], "argument --seed: expected an integer >= 0"),
        (["export-benchmark", "--sequences", "100000"],
         "argument --sequences: at most 1000 sequences"),
        (["export-benchmark", "--frames", "1"], "argument --frames: expected an integer >= 2"),
    ],
)
def test_export_bounds_are_usage_errors(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(tmp_path / "x")])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("error", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_failed_export_leaves_nothing_and_the_next_one_runs(error, tmp_path, monkeypatch):
    spec = preset_spec("urban_night", frames=3, seed=0, name="seq", **SMALL)

    def broken(stats):
        raise error

    monkeypatch.setattr("scenarios.export.compute_attributes", broken)
    with pytest.raises(type(error)):
        export_sequence(spec, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["names.txt"]  # no (hidden) sequence
    monkeypatch.undo()
    export_sequence(spec, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["names.txt", "seq"]
    assert len(load_otb_sequence(tmp_path / "seq")) == 3
    with pytest.raises(FileExistsError, match="exists"):
        export_sequence(spec, tmp_path)
    export_sequence(spec, tmp_path, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["names.txt", "seq"]
