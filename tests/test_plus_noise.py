"""The blur verdict of ``adtrack_plus`` on dark frames (:func:`adtrack.plus.judge_noisy`)."""

from __future__ import annotations

import pytest

from adtrack.plus import judge_noisy


@pytest.mark.parametrize(("seen", "was_noisy", "noisy"), [
    # No verdict to keep (the first dark frame): the plain threshold, 2 gray levels.
    (2.1, None, True), (1.9, None, False),
    # Kept inside the band 2 / 1.5 = 1.333 .. 2 x 1.5 = 3, either way.
    (2.9, False, False), (1.4, True, True), (2.5, True, True), (1.9, False, False),
    # Changed outside it.
    (3.1, False, True), (1.3, True, False),
])
def test_the_blur_verdict_changes_only_outside_the_band(seen, was_noisy, noisy):
    assert judge_noisy(seen, was_noisy, above=2.0, margin=1.5) is noisy


def test_a_margin_of_one_is_the_plain_threshold():
    # Where the window is not averaged (margin 1) each frame is judged alone.
    for was_noisy in (None, False, True):
        assert judge_noisy(2.01, was_noisy, 2.0, 1.0) is True
        assert judge_noisy(1.99, was_noisy, 2.0, 1.0) is False
