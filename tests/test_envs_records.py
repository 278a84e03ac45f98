"""The per-frame record of a loop step: its IoU is the loop's, scored as the OPE metrics do."""

from __future__ import annotations

import math

import numpy as np
from test_envs_loop import straight_car_config

from adtrack.eval.metrics import iou as ope_iou
from envs.loop import PursuitLoop
from envs.records import pair_iou, record_of


def _ope_score(track_box: tuple[float, ...], truth_box: tuple[float, ...]) -> float:
    """IoU of one pair by the OPE toolkit: NaN for an absent target, 0 for no track box."""
    return float(ope_iou(np.array([track_box]), np.array([truth_box]))[0])


def test_record_iou_matches_the_ope_score_of_its_boxes_with_a_tracker():
    with PursuitLoop(straight_car_config(), tracker="adtrack", controller="ibvs") as loop:
        steps = [loop.reset(seed=0)] + [loop.step() for _ in range(20)]
    records = [record_of(step) for step in steps]
    assert records[0].iou == 1.0  # initialised on the visible box
    for step, record in zip(steps, records, strict=True):
        assert record.iou == step.iou  # the loop's value, not a second computation
        expected = _ope_score(record.track_box, record.truth_box)
        np.testing.assert_allclose(record.iou, expected, rtol=0, atol=1e-12)
    assert all(0.0 < r.iou <= 1.0 for r in records)


def test_a_frame_without_a_track_scores_zero_where_the_target_is_visible():
    with PursuitLoop(straight_car_config(), tracker=None, controller="oracle") as loop:
        steps = [loop.reset(seed=0)] + [loop.step() for _ in range(3)]
    for step in steps:
        assert step.track is None and math.isnan(step.iou)  # the loop has nothing to score
        record = record_of(step)
        assert all(math.isnan(v) for v in record.track_box)
        assert all(math.isfinite(v) for v in record.truth_box)  # the car is in view
        assert record.iou == 0.0 == _ope_score(record.track_box, record.truth_box)


def test_pair_iou_is_the_ope_iou_of_one_pair_bit_for_bit():
    # hand cases: half overlap (1/3), containment, touching edges (0), a NaN track (0), a
    # truth without area (NaN), a track with a negative width (its area counts as 0)
    assert pair_iou((0.0, 0.0, 2.0, 2.0), (1.0, 0.0, 2.0, 2.0)) == 2.0 / 6.0
    assert pair_iou((1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 4.0, 4.0)) == 1.0 / 16.0
    assert pair_iou((2.0, 0.0, 1.0, 1.0), (0.0, 0.0, 2.0, 1.0)) == 0.0
    assert pair_iou((math.nan, 0.0, 1.0, 1.0), (0.0, 0.0, 2.0, 1.0)) == 0.0
    assert math.isnan(pair_iou((0.0, 0.0, 1.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
    assert pair_iou((0.5, 0.0, -1.0, 1.0), (0.0, 0.0, 2.0, 1.0)) == 0.0
    # random pairs, with the special values mixed in: the same float, sign of zero included
    rng = np.random.default_rng(0)
    special = [0.0, -0.0, 1.0, 2.0, -1.0, 0.5, math.nan, math.inf]
    for _ in range(5000):
        track, truth = (rng.choice(special, 4) if rng.random() < 0.3 else
                        rng.uniform(-5.0, 5.0, 4).round(int(rng.integers(0, 3)))
                        for _ in range(2))
        expected = float(ope_iou(track[None], truth[None])[0])
        got = pair_iou(track, truth)
        assert (math.isnan(expected) and math.isnan(got)) or (
            got == expected and math.copysign(1.0, got) == math.copysign(1.0, expected))
