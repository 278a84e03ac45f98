"""Loss detection from a calibrated confidence level (envs.loss, calibrated_scale 'mad').

Hand-computed cases at 25 Hz: LOST after 0.3 s = 8 frames below the lost threshold,
recovery after 0.2 s = 5 frames at or above the recovery threshold.
"""

from __future__ import annotations

import pytest

from adtrack.errors import InvalidType, InvalidValue
from envs.loss import MAD_TO_SIGMA, LossConfig, LossDetector, TrackStatus

T, U, L = TrackStatus.TRACKING, TrackStatus.UNCERTAIN, TrackStatus.LOST
PERIOD = 0.04
# calibration frames: median 10, |deviations| 0, 2, 2, 0, 1 -> MAD 1, sigma 1.4826
FIRST = [10.0, 12.0, 8.0, 10.0, 11.0]
SIGMA = MAD_TO_SIGMA * 1.0
LOST_AT = 10.0 - 0.6 * 6.0 * SIGMA       # lost_below 0.4, mad_scale 6: 4.66264
UNCERTAIN_AT = 10.0 - 0.45 * 6.0 * SIGMA  # uncertain_below / recover_above 0.55: 5.99698


def _calibrated(**fields: object) -> LossDetector:
    detector = LossDetector(LossConfig(calibration_frames=5, **fields), PERIOD)  # type: ignore[arg-type]
    detector.reset(level=None)
    return detector


def _statuses(detector: LossDetector, values: list[float]) -> list[TrackStatus]:
    return [detector.update(v) for v in values]


def test_thresholds_lie_robust_sigmas_below_the_level() -> None:
    assert round(LOST_AT, 5) == 4.66264 and round(UNCERTAIN_AT, 5) == 5.99698
    detector = _calibrated()
    # while calibrating, thresholds are fractions of the running median (8 / 10 >= 0.55)
    assert _statuses(detector, FIRST) == [T] * 5
    calibration = detector.calibration()
    assert calibration["level"] == 10.0 and calibration["frames"] == 5
    assert calibration["spread"] == pytest.approx(0.1)
    assert calibration["sigma"] == pytest.approx(SIGMA / 10.0)
    # a PSR-like loss: the confidence drops to a noise floor of 4.5, not towards 0
    assert _statuses(detector, [4.5] * 8) == [U] * 7 + [L]
    assert _statuses(detector, [4.7] * 3) == [L] * 3  # below the recovery threshold
    assert _statuses(detector, [6.0] * 5) == [L] * 4 + [T]
    # just above the lost threshold for longer than 0.3 s: uncertain, never lost
    assert _statuses(detector, [4.67] * 20) == [U] * 20
    assert _statuses(detector, [5.99, 6.0]) == [U, T]


def test_calibration_frames_use_fractions_of_the_running_median() -> None:
    # frame 4: running median 10 (MAD 0): 8.5 / 10 = 0.85 is tracking; after the five
    # calibration frames (median 10, MAD 0 -> sigma 0.5) 8.5 reads 1 - 1.5 / 3 = 0.5
    detector = _calibrated()
    assert _statuses(detector, [10.0, 10.0, 10.0, 8.5, 10.0]) == [T] * 5
    assert detector.update(8.5) == U


def test_the_same_series_as_fractions_of_the_level_declares_no_loss() -> None:
    # 4.5 / 10 = 0.45 >= lost_below 0.4: the old unit never sees this loss
    detector = _calibrated(calibrated_scale="level")
    assert _statuses(detector, FIRST + [4.5] * 20) == [T] * 5 + [U] * 20
    assert detector.calibration()["sigma"] is None


def test_least_sigma_when_the_calibration_frames_do_not_scatter() -> None:
    # MAD 0 -> sigma = min_sigma 0.05 x level 10 = 0.5: lost below 10 - 3.6 x 0.5 = 8.2
    detector = _calibrated()
    assert _statuses(detector, [10.0] * 5) == [T] * 5
    assert detector.calibration()["sigma"] == pytest.approx(0.05)
    assert _statuses(detector, [8.3] * 10) == [U] * 10  # 8.3 < 10 - 2.7 x 0.5 = 8.65
    assert _statuses(detector, [8.1] * 8) == [U] * 7 + [L]


def test_a_wide_calibration_scatter_falls_back_to_fractions_of_the_level() -> None:
    # |deviations| 0, 4, 4, 2, 2 -> MAD 2, 1.4826 x 2 = 2.9652 > level / mad_scale = 10 / 6:
    # sigma is clipped there, so the thresholds are the fractions: lost below 0.4 x 10 = 4
    detector = _calibrated()
    _statuses(detector, [10.0, 14.0, 6.0, 12.0, 8.0])
    assert detector.calibration()["sigma"] == pytest.approx(1.0 / 6.0)
    assert _statuses(detector, [4.1] * 10) == [U] * 10
    assert _statuses(detector, [3.9] * 8) == [U] * 7 + [L]
    assert _statuses(detector, [5.4] * 3 + [5.5] * 5) == [L] * 7 + [T]  # recover at 5.5


def test_declared_levels_ignore_the_calibrated_scale() -> None:
    # declared level 2: thresholds are fractions of it whatever the calibrated_scale
    values = [2.0] * 5 + [0.7] * 8 + [1.0] * 3 + [1.2] * 5  # 0.35, 0.5, 0.6 of the level
    expected = [T] * 5 + [U] * 7 + [L] + [L] * 3 + [L] * 4 + [T]
    for config in (LossConfig(), LossConfig(calibrated_scale="level", mad_scale=1.0,
                                            min_sigma=1.0)):
        detector = LossDetector(config, PERIOD)
        detector.reset(2.0)
        assert _statuses(detector, values) == expected
        assert detector.calibration()["sigma"] is None


@pytest.mark.parametrize(("fields", "error", "name"), [
    ({"calibrated_scale": "std"}, InvalidValue, "calibrated_scale"),
    ({"mad_scale": 0.0}, InvalidValue, "mad_scale"),
    ({"min_sigma": -0.1}, InvalidValue, "min_sigma"),
    ({"mad_scale": "6"}, InvalidType, "mad_scale"),
    ({"min_sigma": 0.2}, InvalidValue, "min_sigma"),  # 0.2 x mad_scale 6 > 1
])
def test_bad_fields_name_themselves(fields: dict[str, object], error: type[Exception],
                                    name: str) -> None:
    with pytest.raises(error, match=name):
        LossConfig(**fields)  # type: ignore[arg-type]
