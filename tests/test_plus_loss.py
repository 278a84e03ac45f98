"""adtrack_plus's loss decision (adtrack.plus.HysteresisRedetector), on hand-built sequences.

Each case feeds the redetector a hand-written PSR / confidence sequence and checks, frame
by frame, the verdict the rules of ``docs/adtrack_plus.md`` give for it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import adtrack
from adtrack.config import PlusConfig, TrackerConfig
from adtrack.plus import ADTrackPlus, HysteresisRedetector, illumination_changed
from adtrack.redetect import Candidate, Verdict

POS = np.array([50.0, 60.0])
SIZE = np.array([10.0, 12.0])  # target (rows, cols) px: "near" is within 12 px


def _redetector(after: int = 4, memory: int = 2, **plus) -> HysteresisRedetector:
    cfg = TrackerConfig(redetect=True, redetect_below=0.75, redetect_after=after,
                        redetect_accept=0.8, redetect_confirm=2, redetect_max_windows=4,
                        redetect_memory=memory)
    return HysteresisRedetector(cfg, POS, 1.0, PlusConfig(**plus))


def _feed(red: HysteresisRedetector, frames: list[tuple[float, float]]) -> list[Verdict]:
    """Judge ``(psr, confidence)`` frames as the tracker does; the verdicts in order."""
    verdicts = []
    for psr, confidence in frames:
        red.confidence = confidence
        verdict = red.judge(psr)
        if verdict is Verdict.RELIABLE:
            red.remember(POS, 1.0, psr)
        verdicts.append(verdict)
    return verdicts


def _warm(red: HysteresisRedetector) -> None:
    _feed(red, [(20.0, 1.0), (20.0, 1.0)])  # reference PSR 20: doubtful below 15
    assert red.reference_psr == 20.0


def test_a_loss_needs_a_count_of_doubtful_frames_not_a_run():
    red = _redetector(after=4)
    _warm(red)
    # Doubtful = PSR < 15 and confidence < 0.5.  Counts: 1, 2, 1 (reliable: PSR 15),
    # 2, 1 (reliable: confidence 0.5), 2, 3, 4 -> lost.
    frames = [(14.0, 0.4), (10.0, 0.1), (15.0, 0.1), (9.0, 0.3), (9.0, 0.5), (9.0, 0.3),
              (8.0, 0.2), (8.0, 0.2)]
    verdicts = _feed(red, frames)
    assert verdicts == [Verdict.RELIABLE] * 7 + [Verdict.LOST]
    assert red.searching


def test_a_dip_shorter_than_the_count_is_no_loss():
    red = _redetector(after=4)
    _warm(red)
    dip = [(8.0, 0.2)] * 3 + [(20.0, 1.0)] * 3 + [(8.0, 0.2)] * 3  # count 3, 0, 3
    assert Verdict.LOST not in _feed(red, dip)
    assert not red.searching


def test_doubtful_frames_do_not_move_the_reference_or_the_reliable_state():
    red = _redetector(after=10)
    _warm(red)
    _feed(red, [(2.0, 0.1)] * 5)
    assert red.reference_psr == 20.0 and red.reliable_frames == 2


def test_an_illumination_step_restarts_the_evidence():
    # The same sequence as the loss above, with the light changing after its third
    # doubtful frame: the count restarts and the next ``memory`` frames are a warm-up
    # whose PSRs (8, 8) become the new reference, against which 8 is no longer doubtful.
    red = _redetector(after=4)
    _warm(red)
    assert _feed(red, [(9.0, 0.3)] * 3) == [Verdict.RELIABLE] * 3
    red.restart_reference()
    assert red.reference_psr is None and red.reliable_frames == 0
    assert _feed(red, [(8.0, 0.2)] * 6) == [Verdict.RELIABLE] * 6
    assert red.reference_psr == pytest.approx(8.0)
    assert not red.searching


@pytest.mark.parametrize(
    ("before", "after", "changed"),
    [(0.078, 0.031, True),   # a street lamp switching off (lamp_flicker_glare, seed 0)
     (0.25, 0.375, True), (0.375, 0.25, True),  # exactly the factor 1.5, either way
     (0.25, 0.374, False), (0.25, 0.1667, False), (0.2, 0.2, False)],
)
def test_illumination_changed_is_a_factor_either_way(before, after, changed):
    assert illumination_changed(before, after, 1.5) is changed


def test_search_confirmation_has_hysteresis():
    # accept = 0.8 x 20 = 16 to start a confirmation, 0.75 x 20 = 15 to continue it.
    for hysteresis, confirmed in ((True, True), (False, False)):
        red = _redetector(after=1, search_hysteresis=hysteresis)
        _warm(red)
        _feed(red, [(1.0, 0.1)])
        red.start_search((120, 160), np.array([80.0, 80.0]))
        assert not red.observe(Candidate(np.array([30.0, 30.0]), 16.0), SIZE)
        assert red.observe(Candidate(np.array([32.0, 36.0]), 15.0), SIZE) is confirmed
        assert red.searching is not confirmed
    red = _redetector(after=1)
    _warm(red)
    _feed(red, [(1.0, 0.1)])
    red.start_search((120, 160), np.array([80.0, 80.0]))
    assert not red.observe(Candidate(np.array([30.0, 30.0]), 15.5), SIZE)  # below 16: no start
    assert not red.observe(Candidate(np.array([30.0, 31.0]), 15.5), SIZE)
    assert not red.observe(Candidate(np.array([30.0, 50.0]), 16.0), SIZE)  # 19 px away: restart
    assert not red.observe(Candidate(np.array([30.0, 51.0]), 14.9), SIZE)  # below 15: broken
    assert red.searching


def test_a_candidate_where_the_loss_was_declared_needs_less_than_a_jump():
    # accept (16) anywhere else, the reliable level (15) within one target side (12 px)
    # of the centre tracked at the loss.
    red = _redetector(after=1)
    _warm(red)
    _feed(red, [(1.0, 0.1)])
    red.tracked_at_loss = np.array([70.0, 90.0])
    red.start_search((120, 160), np.array([80.0, 80.0]))
    assert red.start_psr(np.array([78.0, 98.0]), SIZE) == 15.0  # 11.3 px away
    assert red.start_psr(np.array([80.0, 100.0]), SIZE) == 16.0  # 14.1 px away
    assert not red.observe(Candidate(np.array([30.0, 30.0]), 15.5), SIZE)  # a jump: no start
    assert not red.observe(Candidate(np.array([74.0, 94.0]), 15.5), SIZE)  # here: starts
    assert red.observe(Candidate(np.array([76.0, 96.0]), 15.0), SIZE)
    off = _redetector(after=1, search_hysteresis=False)
    _warm(off)
    _feed(off, [(1.0, 0.1)])
    off.tracked_at_loss = np.array([70.0, 90.0])
    assert off.start_psr(np.array([70.0, 90.0]), SIZE) == 16.0


def test_the_search_also_looks_where_the_tracker_was_at_the_loss():
    red = _redetector(after=1)
    _warm(red)
    _feed(red, [(1.0, 0.1)])
    red.tracked_at_loss = np.array([70.0, 90.0])
    red.start_search((120, 160), np.array([80.0, 80.0]))
    first = red.windows()
    assert len(first) == 4  # redetect_max_windows
    np.testing.assert_array_equal(first[0], POS)
    np.testing.assert_array_equal(first[1], [70.0, 90.0])
    np.testing.assert_array_equal(first[2], [20.0, 20.0])  # then the tiling


def test_the_tracker_restarts_the_evidence_when_the_light_steps():
    # A textured square on a dim background; from frame 30 the whole frame is at 40 %
    # of its light (log-average ratio ~2.5 > 1.5): one step, at frame 30, and no loss.
    rng = np.random.default_rng(5)
    background = rng.integers(20, 60, (120, 160, 3)).astype(np.float64)
    square = rng.integers(60, 250, (16, 16, 3)).astype(np.float64)
    frames = []
    for i in range(45):
        image = background + rng.normal(0, 2, background.shape)
        image[52:68, 72:88] = square
        image *= 0.4 if i >= 30 else 1.0
        frames.append(np.clip(np.round(image), 0, 255).astype(np.uint8))
    def run(**plus) -> tuple[ADTrackPlus, list[float]]:
        tracker = adtrack.create("adtrack_plus", plus=PlusConfig(**plus))
        tracker.init(frames[0], (72, 52, 16, 16))
        return tracker, [tracker.update(frame).confidence for frame in frames[1:]]

    tracker, confidence = run()
    assert tracker.illumination_steps == [30]
    assert tracker.loss_frames == []
    assert confidence[29] == 1.0  # frame 30: the APCE mean restarted (restart_confidence)
    assert run(restart_confidence=False)[1][29] != 1.0
    assert run(illumination_step=0.0)[0].illumination_steps == []


@pytest.mark.parametrize("step", [1.0, 0.5, -2.0, math.nan])
def test_bad_illumination_steps_are_rejected(step):
    with pytest.raises(ValueError, match=r"PlusConfig\.illumination_step"):
        PlusConfig(illumination_step=step)
    with pytest.raises(TypeError, match=r"PlusConfig\.illumination_step"):
        PlusConfig(illumination_step=True)  # a bool is not a number
    with pytest.raises(TypeError, match=r"PlusConfig\.search_hysteresis"):
        PlusConfig(search_hysteresis=1)
