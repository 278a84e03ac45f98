"""Each paper-vs-code disagreement is an option; check what each one means."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import adtrack
from adtrack.admm import DualFilterTrainer
from adtrack.config import TrackerConfig
from adtrack.enhancer import log_average_luminance
from adtrack.geometry import make_geometry
from adtrack.mask import target_aware_mask


def test_wider_mask_band_is_a_superset():
    delta = np.random.default_rng(0).normal(0.1, 0.02, (160, 160))
    one = target_aware_mask(delta, (40, 30), sigmas=1.0)
    three = target_aware_mask(delta, (40, 30), sigmas=3.0)
    assert np.all(three >= one) and three.sum() > one.sum()
    # The box is rows round(60):round(100), cols round(65):round(95), 1-based inclusive.
    box = np.zeros_like(three, dtype=bool)
    box[59:100, 64:95] = True
    assert not three[~box].any()
    # Inside it, a normal sample lies within 3 sigma ~99.7% of the time, 1 sigma ~68%.
    assert three[box].mean() > 0.98
    assert 0.6 < one[box].mean() < 0.76


def test_log_average_delta_on_a_uniform_image():
    """For a uniform image of luminance L the log-average is exactly L + delta."""
    image = np.full((8, 8, 3), 51, np.uint8)  # L = 0.2
    for delta in (0.001, 0.01):
        assert log_average_luminance(image, delta) == pytest.approx(0.2 + delta, rel=1e-12)


def _spectra(seed: int, channels: int = 4) -> np.ndarray:
    import scipy.fft

    x = np.random.default_rng(seed).standard_normal((channels, 40, 40)).astype(np.float32)
    return scipy.fft.rfft2(x).astype(np.complex64)


@pytest.mark.parametrize("coupling", [0.0, 200.0])
def test_admm_schedules(coupling):
    """Without coupling the context filter ignores the other filter, whatever the order."""
    geo = make_geometry(np.array([32.0, 32.0]), np.array([32.0, 32.0]), TrackerConfig())
    xf, xf_m = _spectra(1), _spectra(2)
    results = {}
    for schedule in ("official", "alternate"):
        cfg = TrackerConfig(coupling=coupling, admm_schedule=schedule)
        trainer = DualFilterTrainer(geo.grid_hw, geo.support_hw, geo.label_f, cfg)
        results[schedule] = trainer.train(xf, xf_m)
    same = np.allclose(results["official"][0], results["alternate"][0], rtol=1e-5, atol=1e-8)
    assert same == (coupling == 0.0)


def test_scale_model_sample_options_differ_only_after_a_scale_change():
    from adtrack.synthetic import night_sequence

    seq = night_sequence(n_frames=30, size=(320, 240), seed=2)
    boxes = {}
    for option in ("shift", "resample"):
        tracker = adtrack.create("adtrack", scale_model_sample=option)
        tracker.init(seq.frames[0], seq.ground_truth[0])
        boxes[option] = np.array([tracker.update(f).box for f in seq.frames[1:]])
    sizes = boxes["shift"][:, 2:]
    first_change = int(np.argmax(np.any(sizes != sizes[0], axis=1)))
    assert first_change > 0
    np.testing.assert_array_equal(boxes["shift"][: first_change + 1],
                                  boxes["resample"][: first_change + 1])


def test_bad_option_values_are_named():
    with pytest.raises(ValueError, match="scale_model_sample"):
        TrackerConfig(scale_model_sample="fresh")
    with pytest.raises(ValueError, match="admm_schedule"):
        TrackerConfig(admm_schedule="paper")
    with pytest.raises(ValueError, match="bright_overrides"):
        TrackerConfig(enhance="auto", bright_overrides={"learning_rat": 0.1})
    with pytest.raises(ValueError, match="enhancer_delta"):
        TrackerConfig(enhancer_delta=0.0)


def test_config_fields_keep_their_limits_and_kinds():
    # the limits written next to the fields: a few hand-picked edges of each kind
    with pytest.raises(ValueError, match=r"TrackerConfig\.template_size must be a multiple of "
                                         r"cell_size \(4\), got 162"):
        TrackerConfig(template_size=162)
    with pytest.raises(ValueError, match=r"TrackerConfig\.redetect_max_windows must be an "
                                         r"integer in \[2, inf\), got 1"):
        TrackerConfig(redetect_max_windows=1)
    with pytest.raises(ValueError, match=r"TrackerConfig\.mask_centre_fraction\[1\]"):
        TrackerConfig(mask_centre_fraction=(0.4, 1.2))
    with pytest.raises(ValueError, match=r"mask_centre_fraction must be \(lo, hi\) with lo < hi"):
        TrackerConfig(mask_centre_fraction=(0.5, 0.5))
    with pytest.raises(TypeError, match=r"TrackerConfig\.num_scales must be an integer"):
        TrackerConfig(num_scales=33.0)
    with pytest.raises(TypeError, match=r"TrackerConfig\.use_hog must be true or false"):
        TrackerConfig(use_hog=1)
    # accepted and normalised: ints in float fields, lists for tuples, a path object
    config = TrackerConfig(coupling=0, mask_centre_fraction=[0.4, 0.6],
                           cn_table=Path("tables") / "CNnorm.npy")
    assert type(config.coupling) is float and config.mask_centre_fraction == (0.4, 0.6)
    assert config.cn_table == str(Path("tables") / "CNnorm.npy")
    assert config == TrackerConfig(coupling=0.0, mask_centre_fraction=(0.4, 0.6),
                                   cn_table=str(Path("tables") / "CNnorm.npy"))
