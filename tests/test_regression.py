"""The tracking-loss regression suite: its cases (marker ``regression``) and its machinery.

The cases come from the ``regression`` sections of the built-in scenario files
(docs/regression.md); each is a closed-loop run checked against its expectation.
The other tests check the checks, the threshold proposals, the frame keeper and
the failure path on hand-made inputs and on one short real run.
"""

from __future__ import annotations

import csv
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

from envs.hud import TRUTH_COLOUR
from scenarios import regression
from scenarios.artifacts import FrameKeeper
from scenarios.records import STAGES, FrameRecord, pair_iou
from scenarios.regression import Case, check, failure_report, propose, run_case, save_artifacts
from scenarios.schema import (
    ExpectationSection,
    OcclusionSection,
    ScenarioError,
    builtin_dir,
    load_scenario,
    scenario_from_mapping,
    scenario_names,
)

CASES = regression.cases()


@pytest.fixture(scope="session")
def artifacts_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``$ADTRACK_REGRESSION_ARTIFACTS``, else ``regression-artifacts`` in pytest's temp root."""
    return regression.artifacts_root(tmp_path_factory.getbasetemp() / "regression-artifacts")


@pytest.mark.regression
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_regression_case(case: Case, tmp_path: Path, artifacts_dir: Path) -> None:
    case_run = run_case(case, tmp_path / case.id)
    if case_run.failures:
        where, pngs = save_artifacts(case_run, artifacts_dir)
        pytest.fail(failure_report(case_run, where, pngs), pytrace=False)


# ----------------------------------------------------------------------------- the cases


def test_every_builtin_scenario_has_cases() -> None:
    assert {c.scenario for c in CASES} == set(scenario_names())
    assert len({c.id for c in CASES}) == len(CASES)


def test_the_suite_tells_trackers_apart() -> None:
    """Some scenario expects one tracker to hold and another to fail."""
    split = []
    for name in scenario_names():
        outcomes = {e.tracker: e.outcome for e in load_scenario(name).regression.expect}
        if "holds" in outcomes.values() and "fails" in outcomes.values():
            split.append(name)
    assert split


def test_bridge_expects_the_occlusion_flagged_and_recovered() -> None:
    scenario = load_scenario("bridge_occlusion")
    held = [e for e in scenario.regression.expect if e.outcome == "holds"]
    assert held and all(e.occlusion is not None and e.occlusion.flagged for e in held)


# ----------------------------------------------------------------------------- schema


def with_regression(section: object) -> dict[str, object]:
    return {"description": "test", "regression": section}


@pytest.mark.parametrize(("section", "path", "problem"), [
    ({"expect": [{"tracker": "adtrack"}]}, "regression.expect[0]", "no bound given"),
    ({"expect": [{"tracker": "bacf", "outcome": "fails", "min_lock_fraction": 0.2}]},
     "regression.expect[0].min_lock_fraction", "not a bound of outcome 'fails'"),
    ({"expect": [{"tracker": "bacf", "max_longest_loss_s": 1.0},
                 {"tracker": "bacf", "max_longest_loss_s": 2.0}]},
     "regression.expect[1].tracker", "a second expectation for 'bacf'"),
    ({"expect": [{"tracker": "kcf", "min_lock_fraction": 0.2}]},
     "regression.expect[0].tracker", "got 'kcf'"),
    ({"expect": [{"tracker": "adtrack", "outcome": "passes", "min_lock_fraction": 0.2}]},
     "regression.expect[0].outcome", "got 'passes'"),
    ({"expect": [{"tracker": "adtrack", "min_lock_fraction": 1.5}]},
     "regression.expect[0].min_lock_fraction", "got 1.5"),
    ({"expect": [{"tracker": "adtrack", "occlusion": {"flagged": "yes"}}]},
     "regression.expect[0].occlusion.flagged", "got 'yes'"),
    ({"seeds": []}, "regression.seeds", "got 0 items"),
    ({"resolution": [160]}, "regression.resolution", "got 1 items"),
    ({"duration": 3}, "regression.duration", "unknown key 'duration'"),
])
def test_regression_section_errors_name_file_and_key(section: object, path: str,
                                                     problem: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(with_regression(section), source="case.yaml")
    assert info.value.source == "case.yaml"
    assert info.value.path == path
    assert problem in info.value.problem


def test_regression_section_round_trips() -> None:
    data = with_regression({"resolution": [200, 150], "duration_s": 4, "seeds": [3, 1],
                            "expect": [{"tracker": "bacf", "outcome": "fails",
                                        "max_lock_fraction": 0.4},
                                       {"tracker": "adtrack", "min_lock_fraction": 0.5,
                                        "occlusion": {"max_recovery_s": 1.5}}]})
    scenario = scenario_from_mapping(data)
    section = scenario.regression
    assert section.resolution == (200, 150) and section.seeds == (3, 1)
    assert section.expect[1].occlusion == OcclusionSection(min_hidden_s=0.5, flagged=True,
                                                           max_recovery_s=1.5)
    assert scenario_from_mapping(scenario.to_dict()) == scenario


# ----------------------------------------------------------------------------- checks


def episode(start_frame: int, duration_s: float, hidden_s: float = 0.0,
            flagged_at_s: float | None = None, recovery_s: float | None = None
            ) -> dict[str, object]:
    start = start_frame * 0.04
    visible = start + duration_s if hidden_s else start
    return {"start_frame": start_frame, "start_s": start, "duration_s": duration_s,
            "hidden_s": hidden_s, "flagged_at_s": flagged_at_s,
            "flagged": flagged_at_s is not None, "visible_at_s": visible,
            "recovered_at_s": None if recovery_s is None else visible + recovery_s,
            "recovery_s": recovery_s}


def metrics(lock: float, *episodes: dict[str, object]) -> dict[str, object]:
    return {"lock_fraction": lock, "loss_episodes": list(episodes),
            "longest_loss_s": max((e["duration_s"] for e in episodes), default=0.0)}


def verdicts(expectation: ExpectationSection, m: dict[str, object]) -> dict[str, bool]:
    return {c.name: c.passed for c in check(expectation, m)}


def test_check_holds_bounds() -> None:
    expectation = ExpectationSection(tracker="adtrack", min_lock_fraction=0.8,
                                     max_longest_loss_s=1.0)
    assert verdicts(expectation, metrics(0.8, episode(10, 1.0))) == {
        "min_lock_fraction": True, "max_longest_loss_s": True}
    assert verdicts(expectation, metrics(0.79, episode(10, 0.6), episode(90, 1.04))) == {
        "min_lock_fraction": False, "max_longest_loss_s": False}
    failed = check(expectation, metrics(0.79, episode(10, 0.6), episode(90, 1.04)))
    # Both name the longest loss (frame 90), with measured and required values.
    assert [c.loss["start_frame"] for c in failed] == [90, 90]
    assert (failed[0].measured, failed[0].required) == ("0.790", ">= 0.80")
    assert (failed[1].measured, failed[1].required) == ("1.04 s", "<= 1.00 s")


def test_check_fails_bounds() -> None:
    expectation = ExpectationSection(tracker="bacf", outcome="fails", max_lock_fraction=0.4,
                                     min_longest_loss_s=2.0)
    assert all(verdicts(expectation, metrics(0.4, episode(5, 2.0))).values())
    assert verdicts(expectation, metrics(0.41, episode(5, 1.96))) == {
        "max_lock_fraction": False, "min_longest_loss_s": False}
    # Never lost: the longest loss is 0 s, and the check names no loss.
    (_, loss) = check(expectation, metrics(0.9))
    assert not loss.passed and loss.measured == "0.00 s" and loss.loss is None


def test_check_occlusion() -> None:
    expectation = ExpectationSection(tracker="adtrack", occlusion=OcclusionSection(
        min_hidden_s=0.5, flagged=True, max_recovery_s=1.0))
    good = episode(160, 1.2, hidden_s=0.52, flagged_at_s=6.5, recovery_s=1.0)
    short = episode(20, 0.6, hidden_s=0.2)  # not an occlusion: hidden 0.2 s < 0.5 s
    assert all(verdicts(expectation, metrics(0.7, short, good)).values())
    assert len(check(expectation, metrics(0.7, short, good))) == 3
    assert verdicts(expectation, metrics(0.7, short)) == {"occlusion": False}
    unflagged = episode(160, 1.2, hidden_s=0.6, recovery_s=0.2)
    assert verdicts(expectation, metrics(0.7, unflagged)) == {
        "occlusion": True, "occlusion.flagged": False, "occlusion.max_recovery_s": True}
    never = episode(160, 5.0, hidden_s=4.0, flagged_at_s=6.6)
    failed = [c for c in check(expectation, metrics(0.5, never)) if not c.passed]
    assert [(c.name, c.measured) for c in failed] == [("occlusion.max_recovery_s", "never")]
    assert failed[0].loss["start_frame"] == 160


def test_propose_applies_the_margins() -> None:
    holds = ExpectationSection(tracker="adtrack", min_lock_fraction=0.1,
                               max_longest_loss_s=0.1,
                               occlusion=OcclusionSection(max_recovery_s=9.0))
    occluded = episode(160, 1.2, hidden_s=0.6, flagged_at_s=6.5, recovery_s=0.44)
    runs = [metrics(0.812, episode(3, 1.84), occluded), metrics(0.9, occluded)]
    proposal = propose(holds, runs)
    # Lowest lock 0.812 - 0.05 = 0.762 -> 0.76; longest loss 1.84 + 0.5 = 2.34 -> 2.4 s;
    # recovery 0.44 + 0.5 = 0.94 -> 1.0 s.
    assert proposal.min_lock_fraction == 0.76 and proposal.max_longest_loss_s == 2.4
    assert proposal.occlusion == OcclusionSection(min_hidden_s=0.5, flagged=True,
                                                  max_recovery_s=1.0)
    assert proposal.max_lock_fraction is None and proposal.min_longest_loss_s is None
    fails = ExpectationSection(tracker="bacf", outcome="fails", max_lock_fraction=0.9,
                               min_longest_loss_s=9.0)
    proposal = propose(fails, [metrics(0.3, episode(1, 5.56)), metrics(0.28, episode(1, 6.0))])
    # Highest lock 0.30 + 0.05 -> 0.35; shortest longest loss 5.56 - 0.5 = 5.06 -> 5.0 s.
    assert proposal.max_lock_fraction == 0.35 and proposal.min_longest_loss_s == 5.0
    # An occlusion no longer flagged shows in the proposal.
    unflagged = propose(holds, [metrics(0.9, episode(1, 1.0, hidden_s=0.8, recovery_s=0.1))])
    assert unflagged.occlusion.flagged is False


def test_artifacts_root_from_the_environment(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path) -> None:
    monkeypatch.delenv(regression.ARTIFACTS_ENV, raising=False)
    assert regression.artifacts_root(tmp_path / "d") == tmp_path / "d"
    monkeypatch.setenv(regression.ARTIFACTS_ENV, str(tmp_path / "ci"))
    assert regression.artifacts_root(tmp_path / "d") == tmp_path / "ci"


# ----------------------------------------------------------------------------- frame keeper

TRUTH = (10.0, 10.0, 20.0, 10.0)
FAR = (40.0, 30.0, 8.0, 8.0)


def frame_record(frame: int, lost: bool) -> FrameRecord:
    track = FAR if lost else TRUTH
    return FrameRecord(frame=frame, time_s=frame * 0.1, truth_box=TRUTH, track_box=track,
                       visibility=1.0, confidence=0.2 if lost else 0.9,
                       status="lost" if lost else "tracking", iou=pair_iou(track, TRUTH),
                       position=(0.0, 0.0, 10.0), euler=(0.0, 0.0, 0.0),
                       velocity=(0.0, 0.0, 0.0), gimbal=(-0.5, 0.0),
                       setpoint=(0.0, 0.0, 0.0, 0.0), servo_mode="track", crashed=False,
                       stage_ms={name: 0.0 for name in STAGES})


def test_frame_keeper_keeps_the_first_and_longest_losses(tmp_path: Path) -> None:
    """10 Hz: a loss is confirmed after 5 frames; clips start 3 frames (0.3 s) earlier.

    Losses: frames 10-16 (7), 20-34 (15), 36-41 (6), 43-47 (5, to the end).
    """
    lost = set(range(10, 17)) | set(range(20, 35)) | set(range(36, 42)) | set(range(43, 48))
    keeper = FrameKeeper(0.1, before_s=0.3, clips=2)
    for k in range(48):
        image = np.full((48, 64, 3), k, np.uint8)
        step = SimpleNamespace(image=image, track=SimpleNamespace(response=np.eye(8)))
        keeper.on_frame(None, step, frame_record(k, k in lost))  # type: ignore[arg-type]
        image[:] = 255  # the keeper holds its own copy
        assert len(keeper._ring) <= 8 and len(keeper.clips) <= 3
    block = keeper.finish(tmp_path)
    assert block == {"clips": [{"start_frame": 10, "frames": 7},
                               {"start_frame": 20, "frames": 15}]}
    first, longest = keeper.clips
    # Confirmed on frames 14 and 24: the ring then holds the 8 frames up to them.
    assert [f.record.frame for f in first.frames] == list(range(7, 15))
    assert [int(f.image[0, 0, 0]) for f in longest.frames] == list(range(17, 25))
    paths = keeper.save(tmp_path / "png", "title")
    assert [p.name for p in paths] == [
        "loss00010_frame00007_t0.70s.png", "loss00010_frame00010_t1.00s.png",
        "loss00010_frame00013_t1.30s.png", "loss00020_frame00017_t1.70s.png",
        "loss00020_frame00020_t2.00s.png", "loss00020_frame00023_t2.30s.png"]
    png = cv2.imread(str(paths[1]))
    # 64 px wide -> scaled by 10 (scenarios.video); the truth box's left edge at x = 100.
    assert png.shape == (480, 640, 3)
    assert tuple(int(v) for v in png[150, 100]) == TRUTH_COLOUR


def test_frame_keeper_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="frame_period_s"):
        FrameKeeper(0.0)
    with pytest.raises(ValueError, match="clips"):
        FrameKeeper(0.04, clips=0)


# ----------------------------------------------------------------------------- failure path


def first_loss_frame(rows: list[dict[str, str]], need: int) -> int:
    """First frame of the first run of >= ``need`` frames with IoU < 0.1 (empty IoU = 0)."""
    run = 0
    for row in rows:
        iou = float(row["iou"]) if row["iou"] else 0.0
        run = run + 1 if iou < 0.1 else 0
        if run == need:
            return int(row["frame"]) - need + 1
    raise AssertionError("no loss in the run")


def test_failing_expectation_reports_and_saves_artifacts(tmp_path: Path) -> None:
    """bridge_occlusion for 8 s: the car is hidden under the deck for more than 0.5 s
    (from about 6.5 s), so whatever the tracker does the run has a loss longer than
    0.2 s and an expectation of at most 0.2 s must fail.
    """
    data = yaml.safe_load((builtin_dir() / "bridge_occlusion.yaml").read_text())
    data["regression"] = {"resolution": [160, 120], "duration_s": 8, "seeds": [0],
                          "expect": [{"tracker": "adtrack", "max_longest_loss_s": 0.2}]}
    path = tmp_path / "bridge_short.yaml"
    path.write_text(yaml.safe_dump(data))
    (case,) = regression.cases([str(path)])
    assert case.id == "bridge_short-adtrack-seed0"
    case_run = run_case(case, tmp_path / "run")
    assert [c.name for c in case_run.failures] == ["max_longest_loss_s"]
    where, pngs = save_artifacts(case_run, tmp_path / "artifacts")
    report = failure_report(case_run, where, pngs)

    with (where / "frames.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 * 25
    assert any(not row["gt_x"] for row in rows), "the target is never hidden"
    start = first_loss_frame(rows, 13)  # 0.5 s at 25 Hz
    start_s = float(next(r["time_s"] for r in rows if int(r["frame"]) == start))
    longest = max(case_run.metrics["loss_episodes"], key=lambda e: e["duration_s"])
    for text in ("scenario bridge_short", "tracker adtrack", "seed 0",
                 "FAILED max_longest_loss_s", "required <= 0.20 s",
                 f"measured {case_run.metrics['longest_loss_s']:.2f} s",
                 f"loss from frame {longest['start_frame']} (t = {longest['start_s']:.2f} s)",
                 f"first loss from frame {start} (t = {start_s:.2f} s)", str(where)):
        assert text in report, (text, report)
    assert sorted(p.name for p in where.iterdir() if p.suffix != ".png") == [
        "frames.csv", "metrics.json", "scenario.yaml"]
    # Frames around the first loss: its first frame, and 3 and 6 frames before and after.
    names = {p.name for p in pngs}
    for offset in (-6, -3, 0, 3, 6):
        frame = start + offset
        t = float(next(r["time_s"] for r in rows if int(r["frame"]) == frame))
        assert f"loss{start:05d}_frame{frame:05d}_t{t:.2f}s.png" in names
    image = cv2.imread(str(pngs[0]))
    assert image.shape == (480, 640, 3)  # 160 px wide, scaled by 4 (scenarios.video)


def test_command_lists_the_cases(capsys: pytest.CaptureFixture[str]) -> None:
    assert regression.main([]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == [c.id for c in CASES]
    bridge = next(line for line in lines if line.startswith("bridge_occlusion-adtrack-seed0"))
    section = load_scenario("bridge_occlusion").regression
    width, height = section.resolution
    assert f"{width}x{height} {section.duration_s:g} s" in bridge
    assert "occlusion (hidden >= 0.5 s) flagged" in bridge
    for bad in (["nope"], ["/nonexistent/x.yaml"]):
        with pytest.raises(SystemExit):
            regression.main(bad)
    assert "unknown scenario(s) nope" in capsys.readouterr().err
