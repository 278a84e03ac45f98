"""The low-light camera model: transfer functions, noise statistics, determinism, cache."""

from __future__ import annotations

import numpy as np
import pytest
from test_eval_fixtures import moving_square, write_otb_sequence

from adtrack.eval import darken as dk
from adtrack.eval.datasets import load_otb_sequence, read_frame


def test_srgb_transfer_functions():
    v = np.arange(256) / 255.0
    assert np.allclose(dk.linear_to_srgb(dk.srgb_to_linear(v)), v, atol=1e-12)
    assert dk.srgb_to_linear(0.5) == pytest.approx(((0.5 + 0.055) / 1.055) ** 2.4)
    assert dk.srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92)
    assert dk.linear_to_srgb(1.0) == pytest.approx(1.0)


def test_sensor_response_mean_and_variance_follow_the_model():
    p = dk.LowLightParams(exposure=0.1, gain=3.0, full_well=1000.0, read_noise=2.0, adc_bits=16)
    rng = np.random.default_rng(0)
    out = dk.sensor_response(np.full(400_000, 0.5), p, rng)
    lam = 0.5 * 0.1 * 1000.0  # 50 electrons
    k = p.gain / p.full_well
    assert out.mean() == pytest.approx(k * lam, rel=0.003)
    assert out.var() == pytest.approx(k**2 * (lam + 2.0**2), rel=0.02)


def test_shot_noise_alone_is_poisson():
    p = dk.LowLightParams(exposure=0.01, gain=1.0, full_well=500.0, read_noise=0.0, adc_bits=16)
    out = dk.sensor_response(np.full(200_000, 1.0), p, np.random.default_rng(1))
    electrons = out * p.full_well / p.gain  # lambda = 5 electrons
    assert np.allclose(electrons, np.round(electrons), atol=0.01)  # whole electrons
    assert electrons.mean() == pytest.approx(5.0, rel=0.01)
    assert electrons.var() == pytest.approx(5.0, rel=0.03)
    assert np.mean(electrons == 0) == pytest.approx(np.exp(-5.0), rel=0.1)


def test_noise_free_limit_matches_the_formula():
    # With a huge well and no read noise the output is the deterministic chain.
    p = dk.LowLightParams(exposure=1 / 16, gain=2.0, full_well=1e12, read_noise=0.0, adc_bits=10)
    values = np.arange(256, dtype=np.uint8).reshape(16, 16)
    out = dk.darken_frame(values, p, seed=0, frame_index=0)
    for v in (0, 40, 128, 200, 255):
        c = v / 255
        lin = c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
        code = round(min(lin / 16 * 2.0, 1.0) * 1023) / 1023
        enc = 12.92 * code if code <= 0.0031308 else 1.055 * code ** (1 / 2.4) - 0.055
        assert out.reshape(-1)[v] == round(enc * 255)


def test_darken_frame_is_deterministic_per_seed_sequence_and_frame():
    frames, _ = moving_square(1)
    rgb = frames[0]
    p = dk.LOWLIGHT_PRESETS["dark"]
    a = dk.darken_frame(rgb, p, 3, 5, sequence="s")
    assert a.dtype == np.uint8 and a.shape == rgb.shape
    assert np.array_equal(a, dk.darken_frame(rgb, p, 3, 5, sequence="s"))
    for other in (
        dk.darken_frame(rgb, p, 4, 5, sequence="s"),
        dk.darken_frame(rgb, p, 3, 6, sequence="s"),
        dk.darken_frame(rgb, p, 3, 5, sequence="t"),
    ):
        assert not np.array_equal(a, other)
    grey = dk.darken_frame(rgb[..., 0], p, 3, 5)
    assert grey.shape == rgb.shape[:2]


def test_presets_get_darker_in_order():
    ramp = np.tile(np.arange(256, dtype=np.uint8), (64, 3)).reshape(64, 256, 3)
    means = [dk.darken_frame(ramp, p, 0, 0).mean() for p in dk.LOWLIGHT_PRESETS.values()]
    assert list(dk.LOWLIGHT_PRESETS) == ["night", "dark", "very_dark"]
    assert ramp.mean() > means[0] > means[1] > means[2] > 0


@pytest.mark.parametrize(
    ("kwargs", "error", "field"),
    [
        ({"exposure": 0.0}, ValueError, "exposure"),
        ({"exposure": 1.5}, ValueError, "exposure"),
        ({"gain": -1.0}, ValueError, "gain"),
        ({"full_well": float("nan")}, ValueError, "full_well"),
        ({"read_noise": -0.1}, ValueError, "read_noise"),
        ({"adc_bits": 17}, ValueError, "adc_bits"),
        ({"adc_bits": 8.0}, TypeError, "adc_bits"),
        ({"gain": "2"}, TypeError, "gain"),
    ],
)
def test_params_are_validated(kwargs, error, field):
    with pytest.raises(error, match=field):
        dk.LowLightParams(**kwargs)


def test_darken_frame_rejects_bad_input():
    p = dk.LowLightParams()
    with pytest.raises(TypeError, match="uint8"):
        dk.darken_frame(np.zeros((4, 4, 3), np.float32), p, 0, 0)
    with pytest.raises(ValueError, match="shape"):
        dk.darken_frame(np.zeros((4, 4, 4), np.uint8), p, 0, 0)
    with pytest.raises(ValueError, match="seed"):
        dk.darken_frame(np.zeros((4, 4), np.uint8), p, -1, 0)
    with pytest.raises(TypeError, match="LowLightParams"):
        dk.darken_frame(np.zeros((4, 4), np.uint8), {"exposure": 0.1}, 0, 0)


def test_parse_darken():
    night, dark = dk.LOWLIGHT_PRESETS["night"], dk.LOWLIGHT_PRESETS["dark"]
    assert dk.parse_darken("7") == (night, 7)
    assert dk.parse_darken("dark") == (dark, 0)
    assert dk.parse_darken("dark:12") == (dark, 12)
    with pytest.raises(ValueError, match="unknown low-light preset"):
        dk.parse_darken("dusk")
    with pytest.raises(ValueError, match="seed"):
        dk.parse_darken("dark:-3")


def test_cache_key_changes_with_params_and_seed():
    p = dk.LOWLIGHT_PRESETS["night"]
    assert dk.cache_key(p, 1).startswith("night-seed1-")
    assert dk.cache_key(p, 1) != dk.cache_key(p, 2)
    custom = dk.LowLightParams(exposure=0.3)
    assert dk.cache_key(custom, 1).startswith("custom-seed1-")


def test_cache_keys_of_the_presets_are_the_published_folders():
    # The darkened datasets on disk and the DP published from them are keyed by these
    # names (model version 1); a change of the parameters' form must not rename them.
    keys = [dk.cache_key(dk.LOWLIGHT_PRESETS[name], seed) for name in ("night", "dark",
                                                                       "very_dark")
            for seed in (0, 3)]
    assert keys == ["night-seed0-2da367f36f", "night-seed3-6d7a80502a",
                    "dark-seed0-a13d722c62", "dark-seed3-3148c329a9",
                    "very_dark-seed0-739e6ba7c6", "very_dark-seed3-160fc2f4fd"]
    # An int given for a float field is stored as a float: the same key either way.
    assert dk.cache_key(dk.LowLightParams(gain=2, full_well=4000), 0) == keys[0]


def test_darken_sequence_caches_reproducible_frames(tmp_path, monkeypatch):
    frames, gt = moving_square(5)
    seq = load_otb_sequence(write_otb_sequence(tmp_path / "data", "sq", frames, gt))
    p = dk.LOWLIGHT_PRESETS["very_dark"]
    night = dk.darken_sequence(seq, p, 9, tmp_path / "cache")
    assert len(night) == 5 and np.array_equal(night.ground_truth, seq.ground_truth)
    assert all(f.is_file() and f.parent.parent.name == dk.cache_key(p, 9) for f in night.frames)
    # any frame alone equals its cached version
    assert np.array_equal(
        read_frame(night.frames[3]), dk.darken_frame(frames[3], p, 9, 3, sequence="sq")
    )

    def fail(*args, **kwargs):
        raise AssertionError("cached frames must not be recomputed")

    monkeypatch.setattr(dk, "darken_frame", fail)
    again = dk.darken_sequence(seq, p, 9, tmp_path / "cache")
    assert again.frames == night.frames
    monkeypatch.undo()
    # a changed source invalidates the cache
    frames2, gt2 = moving_square(5, seed=42)
    seq2 = load_otb_sequence(write_otb_sequence(tmp_path / "data2", "sq", frames2, gt2))
    (seq2.frames[0]).write_bytes(seq2.frames[0].read_bytes() + b"\0" * 7)  # size differs
    third = dk.darken_sequence(seq2, p, 9, tmp_path / "cache")
    assert np.array_equal(
        read_frame(third.frames[1]), dk.darken_frame(frames2[1], p, 9, 1, sequence="sq")
    )
