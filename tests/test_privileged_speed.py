"""The privileged mode's scalar fast paths give what the general code they replaced gives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.loss import TrackStatus
from envs.night_pursuit import _mean_square_change
from envs.servo import ServoInput


@pytest.mark.parametrize("size", [4, 6])
def test_mean_square_change_is_numpys_mean_bit_for_bit(size):
    rng = np.random.default_rng(size)
    for _ in range(20000):
        scale = rng.choice([1e-3, 1.0, 1e3], size)
        a, b = rng.uniform(-1.0, 1.0, size) * scale, rng.uniform(-1.0, 1.0, size) * scale
        assert _mean_square_change(a, b) == float(np.mean((a - b) ** 2))
    assert _mean_square_change(np.ones(4), np.zeros(4)) == 1.0


def test_servo_input_keeps_floats_and_checks_the_rest():
    box = np.array([10.0, 20.0, 5.0, 4.0])
    m = ServoInput(box, TrackStatus.TRACKING, -0.5, 0.25, 12.0, 1.0)
    assert (m.gimbal_pitch_rad, m.gimbal_yaw_rad, m.height_m, m.heading_rad) == \
        (-0.5, 0.25, 12.0, 1.0)
    # ints and numpy scalars are made floats, as the field check does
    m = ServoInput(box, TrackStatus.TRACKING, np.float32(-0.5), 0, np.float64(12.0))
    assert all(type(v) is float for v in (m.gimbal_pitch_rad, m.gimbal_yaw_rad, m.height_m))
    assert m.gimbal_pitch_rad == -0.5 and m.height_m == 12.0
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match=r"ServoInput\.height_m"):
            ServoInput(box, TrackStatus.TRACKING, -0.5, 0.0, bad)
        with pytest.raises(ValueError, match=r"ServoInput\.box"):
            ServoInput(np.array([10.0, bad, 5.0, 4.0]), TrackStatus.TRACKING, -0.5, 0.0, 1.0)
    with pytest.raises(TypeError, match=r"ServoInput\.heading_rad"):
        ServoInput(box, TrackStatus.TRACKING, -0.5, 0.0, 1.0, "north")
