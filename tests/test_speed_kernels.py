"""The tracker's fast paths give what the plain formulas they replaced give.

Each compiled or OpenCV-backed step is checked against an independent statement of
what it computes: border replication as clamped indices, the log-average luminance
formula, the standard deviation of the sampled grid, and the peak of an analytic
Fourier series.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from adtrack.admm import (
    DualFilterTrainer,
    _combine_parts,
    _planar,
    blend_spectra,
    real_dft_matrices,
)
from adtrack.config import TrackerConfig
from adtrack.detection import fused_response_spectrum, newton_peak
from adtrack.enhancer import log_average_luminance
from adtrack.features import windowed_spectra
from adtrack.frames import crop, resize_auto
from adtrack.geometry import fft_frequencies
from adtrack.scale import ScaleFilter, make_scale_space
from adtrack.tracker import search_contrast


def clamped_crop(image: np.ndarray, centre: tuple[float, float], size: tuple[int, int]):
    """Replicated borders stated directly: pixel index clamped to the image."""
    rows = np.clip(int(np.floor(centre[0])) + 1 - size[0] // 2 + np.arange(size[0]), 0,
                   image.shape[0] - 1)
    cols = np.clip(int(np.floor(centre[1])) + 1 - size[1] // 2 + np.arange(size[1]), 0,
                   image.shape[1] - 1)
    return image[rows[:, None], cols[None, :]]


@pytest.mark.parametrize(
    ("centre", "size"),
    [
        ((1.0, 1.0), (2, 2)),  # inside: a view
        ((0.0, 0.0), (5, 3)),  # over the top-left corner
        ((3.7, 4.2), (9, 11)),  # larger than the image on both axes
        ((-20.0, 2.0), (3, 3)),  # wholly above the image: its first row repeated
        ((2.0, 30.0), (2, 4)),  # wholly right of it: its last column repeated
    ],
)
def test_crop_replicates_borders(centre, size):
    image = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    for picture in (image, image[:, :, 1]):
        got = crop(picture, centre, size)
        np.testing.assert_array_equal(got, clamped_crop(picture, centre, size))


def test_crop_of_an_empty_window_outside_is_empty():
    image = np.zeros((4, 5, 3), np.uint8)
    expected = clamped_crop(image, (-20.0, 2.0), (0, 3))
    assert crop(image, (-20.0, 2.0), (0, 3)).shape == expected.shape == (0, 3, 3)


def test_crop_wholly_outside_repeats_the_nearest_pixels():
    image = np.arange(4 * 5, dtype=np.uint8).reshape(4, 5)
    # Columns floor(2) + 1 - 3 // 2 + (0, 1, 2) = 2, 3, 4 of the first row, three times.
    np.testing.assert_array_equal(crop(image, (-20.0, 2.0), (3, 3)), np.tile([2, 3, 4], (3, 1)))


def test_log_average_luminance_is_the_formula_on_strided_frames():
    rng = np.random.default_rng(5)
    frame = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    view = frame[::3, ::2]  # not contiguous: read in place
    unit = view.astype(np.float64) / 255.0
    lw = unit[..., 0] * 0.299 + unit[..., 1] * 0.587 + unit[..., 2] * 0.114
    assert log_average_luminance(view) == float(np.exp(np.mean(np.log(0.001 + lw))))
    gray = frame[:, :, 2]
    expected = float(np.exp(np.mean(np.log(0.01 + gray / 255.0))))
    assert log_average_luminance(gray, 0.01) == expected


def test_search_contrast_is_the_standard_deviation_of_the_grid():
    rng = np.random.default_rng(6)
    frame = rng.integers(0, 256, (50, 70, 3), dtype=np.uint8)
    # A 20 x 30 window at (25, 35) has fewer points than the grid: all its pixels count.
    window = frame[25 + 1 - 10 : 25 + 1 + 10, 35 + 1 - 15 : 35 + 1 + 15]
    got = search_contrast(frame, np.array([25.0, 35.0]), np.array([20, 30]))
    assert got == pytest.approx(float(window.astype(np.float64).std()), rel=1e-12)
    flat = np.full((50, 70, 3), 77, np.uint8)
    assert search_contrast(flat, np.array([25.0, 35.0]), np.array([200, 300])) == 0.0


def test_newton_peak_finds_the_peak_of_a_fourier_series():
    n = 40
    k = fft_frequencies(n)
    true_row, true_col = 2.3, -4.6  # cells, off the grid
    rows, cols = np.meshgrid(k, k, indexing="ij")  # unshifted displacements
    response = (np.cos(2 * np.pi * (rows - true_row) / n)
                + np.cos(2 * np.pi * (cols - true_col) / n)).astype(np.float32)
    peak = newton_peak(response, k, k, 5)
    assert peak.row == pytest.approx(true_row, abs=1e-5)
    assert peak.col == pytest.approx(true_col, abs=1e-5)
    assert peak.value == pytest.approx(2.0, abs=1e-6)


def _complex64(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)


def test_blend_spectra_is_the_formula():
    # By hand: 0.5 (1 + 2i) + 0.5 (3 + 4i) i = 0.5 + 1i + 0.5 (-4 + 3i) = -1.5 + 2.5i.
    one = np.ones((1, 1, 1), np.complex64)
    got = blend_spectra(one * (1 + 2j), one * (3 + 4j), np.full((1, 1), 1j, np.complex64), 0.5)
    assert got.dtype == np.complex64 and got[0, 0, 0] == -1.5 + 2.5j
    rng = np.random.default_rng(7)
    model, sample, phase = _complex64(rng, 5, 6, 4), _complex64(rng, 5, 6, 4), _complex64(rng, 6, 4)
    rate = np.float32(0.024)
    expected = (np.float32(1) - rate) * model + rate * (sample * phase)
    np.testing.assert_allclose(blend_spectra(model, sample, phase, 0.024), expected, rtol=2e-6)
    # Views that are not contiguous give what their copies give.
    wide = _complex64(rng, 5, 6, 8)
    np.testing.assert_array_equal(
        blend_spectra(wide[:, :, ::2], sample, phase, 0.024),
        blend_spectra(np.ascontiguousarray(wide[:, :, ::2]), sample, phase, 0.024),
    )


def test_fused_response_spectrum_is_the_formula():
    # By hand, one channel: conj(1 + 1i) (2 + 0i) + 0.5 conj(0 + 1i) (0 + 1i) = 2 - 2i + 0.5.
    g, z = np.full((1, 1, 1), 1 + 1j, np.complex64), np.full((1, 1, 1), 2, np.complex64)
    g_m = z_m = np.full((1, 1, 1), 1j, np.complex64)
    assert fused_response_spectrum(g, z, g_m, z_m, 0.5)[0, 0] == 2.5 - 2j
    rng = np.random.default_rng(8)
    g, z, g_m, z_m = (_complex64(rng, 7, 5, 3) for _ in range(4))
    expected = (np.conj(g) * z).sum(axis=0) + np.float32(0.02) * (np.conj(g_m) * z_m).sum(axis=0)
    got = fused_response_spectrum(g, z, g_m, z_m, 0.02)
    assert got.shape == (5, 3) and got.dtype == np.complex64
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("n", [40, 41, 7])
def testreal_dft_matrices_are_irfft_and_rfft_on_the_support(n):
    rng = np.random.default_rng(9)
    support = slice(n // 2 - 2, n // 2 + 2)
    inverse, forward = real_dft_matrices(n, support)
    half = _complex64(rng, 6, n // 2 + 1)
    got = half.real @ inverse[0] + half.imag @ inverse[1]
    np.testing.assert_allclose(got, scipy.fft.irfft(half, n)[:, support], atol=1e-6)
    samples = rng.standard_normal((6, 4)).astype(np.float32)
    signal = np.zeros((6, n), np.float32)
    signal[:, support] = samples
    spectrum = samples @ forward[0] + 1j * (samples @ forward[1])
    np.testing.assert_allclose(spectrum, scipy.fft.rfft(signal), atol=1e-5)


def test_complex_products_from_real_parts():
    # By hand: (1 + 2i)(3 + 4i) = -5 + 10i; the planar form multiplies stacked planes.
    a, x = np.array([[1 + 2j]]), np.array([[3 + 4j]], np.complex64)
    parts = np.vstack([a.real, a.imag]).astype(np.float32) @ x.view(np.float32)
    np.testing.assert_array_equal(_combine_parts(parts), [[[-5]], [[10]]])
    rng = np.random.default_rng(14)
    a, x = _complex64(rng, 3, 5), _complex64(rng, 5, 7)
    parts = np.vstack([a.real, a.imag]) @ x.view(np.float32)
    planes = _combine_parts(parts)
    np.testing.assert_allclose(planes[0] + 1j * planes[1], a @ x, rtol=1e-5, atol=1e-5)
    stacked = _planar(a) @ np.vstack([x.real, x.imag])
    np.testing.assert_allclose(stacked[:3] + 1j * stacked[3:], a @ x, rtol=1e-5, atol=1e-5)


def test_support_projection_is_the_fft_formula():
    # rfft2(P(factor * irfft2(S))) by FFTs in float64, P keeping the centred 5 x 3 support.
    grid, support = (12, 10), (5, 3)
    trainer = DualFilterTrainer(grid, support, np.zeros((12, 6), np.complex64), TrackerConfig())
    rng = np.random.default_rng(10)
    real = rng.standard_normal((4, *grid))
    spectrum = np.ascontiguousarray(scipy.fft.rfft2(real).transpose(1, 0, 2)).astype(np.complex64)
    out = np.empty((4, 12, 6), np.complex64)  # channels first, from a grid-row-first input
    trainer._project(spectrum, 0.5, out)
    kept = np.zeros_like(real)
    rows, cols = slice(6 - 2, 6 - 2 + 5), slice(5 - 1, 5 - 1 + 3)
    kept[:, rows, cols] = 0.5 * scipy.fft.irfft2(spectrum.transpose(1, 0, 2), s=grid)[:, rows, cols]
    expected = scipy.fft.rfft2(kept)
    np.testing.assert_allclose(out, expected, atol=2e-5 * np.abs(expected).max())


def test_scale_filter_on_the_half_spectrum_is_the_full_spectrum_formula():
    # The reference DSST filter on full spectra: num = conj(fft(x)) fft(label), den = sum |.|^2,
    # blended at the learning rate; response = real(ifft(sum(num fft(z)) / (den + lambda))).
    config = TrackerConfig()
    space = make_scale_space(np.array([30.0, 20.0]), np.array([30.0, 20.0]), (160, 160),
                             (480, 640), config)
    rng = np.random.default_rng(11)
    samples = [rng.standard_normal((24, 33)).astype(np.float32) for _ in range(4)]
    scale_filter = ScaleFilter(space, config)
    num = den = None
    rate = config.scale_learning_rate
    for sample in samples[:3]:
        scale_filter.update(sample)
        sample_f = np.fft.fft(sample.astype(np.float64), axis=1)
        new_num = space.label_f[None, :] * np.conj(sample_f)
        new_den = (np.abs(sample_f) ** 2).sum(axis=0)
        num = new_num if num is None else (1 - rate) * num + rate * new_num
        den = new_den if den is None else (1 - rate) * den + rate * new_den
    np.testing.assert_allclose(scale_filter.num, num[:, :17], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(scale_filter.den, den[:17], rtol=1e-5)
    z_f = np.fft.fft(samples[3].astype(np.float64), axis=1)
    response = np.real(np.fft.ifft((num * z_f).sum(axis=0) / (den + config.scale_lambda)))
    assert scale_filter.best_scale(samples[3]) == int(np.argmax(response))
    # A full spectrum set from outside is read through its non-negative frequencies.
    scale_filter.num, scale_filter.den = num.astype(np.complex64), den.astype(np.float32)
    assert scale_filter.best_scale(samples[3]) == int(np.argmax(response))


def test_windowed_spectra_are_the_formula():
    # By hand: a 2 x 2 grid of ones has the spectrum [[4, 0], [0, 0]]; half of it masked, 2.
    ones = np.ones((2, 2), np.float32)
    mask = np.array([[1, 0], [1, 0]], np.float32)
    xf, xf_m = windowed_spectra(np.ones((2, 2, 3), np.float32), ones, mask)
    np.testing.assert_array_equal(xf, np.tile([[4, 0], [0, 0]], (3, 1, 1)))
    np.testing.assert_array_equal(xf_m, np.tile([[2, 2], [0, 0]], (3, 1, 1)))
    rng = np.random.default_rng(12)
    features = rng.standard_normal((10, 8, 5)).astype(np.float32)
    window, mask = (rng.random((10, 8)).astype(np.float32) for _ in range(2))
    windowed = np.moveaxis(features, 2, 0) * window
    xf, xf_m = windowed_spectra(features, window, mask)
    np.testing.assert_allclose(xf, scipy.fft.rfft2(windowed), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(xf_m, scipy.fft.rfft2(windowed * mask), rtol=1e-6, atol=1e-6)
    assert xf.shape == (5, 10, 5) and windowed_spectra(features, window)[1] is None


@pytest.mark.parametrize("channels", [(), (3,)])
def test_resize_into_a_batch_is_the_plain_resize(channels):
    rng = np.random.default_rng(13)
    batch = np.empty((4, 9, 11, *channels), np.uint8)
    # Upsampled (bilinear), downsampled (area), and already of the size asked for.
    for size, slot in zip([(5, 6), (30, 40), (9, 11), (12, 8)], batch, strict=True):
        patch = rng.integers(0, 256, (*size, *channels), dtype=np.uint8)
        assert resize_auto(patch, (9, 11), out=slot) is slot
        np.testing.assert_array_equal(slot, resize_auto(patch, (9, 11)))
