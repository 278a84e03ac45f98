"""Tests of ``adtrack.fhog``: the official ADTrack dumps, hand-derived cases and symmetries."""

from __future__ import annotations

import numpy as np
import pytest

from adtrack.fhog import fhog, fhog_batch, fhog_num_channels

from conftest import shared_path

SENSITIVE, INSENSITIVE, TEXTURE = slice(0, 18), slice(18, 27), slice(27, 31)
DUMP_FRAMES = [("S1301", n) for n in (1, 2, 3)] + [("car16_1", n) for n in (1, 2, 3, 8, 9)]


def random_image(shape: tuple[int, ...], seed: int = 0, levels: int = 256) -> np.ndarray:
    """Uniform random uint8 image with values ``(255 // (levels - 1)) * {0..levels-1}``."""
    rng = np.random.default_rng(seed)
    return (rng.integers(0, levels, shape) * (255 // (levels - 1))).astype(np.uint8)


# ------------------------------------------------------------------ reference dumps


def ambiguous_cells(image: np.ndarray, n_cells: tuple[int, int], margin: float) -> np.ndarray:
    """Cells whose features depend on a pixel with an orientation near a bin boundary.

    Independent of the module: numpy gradients, first channel of largest squared
    magnitude, float64 angles against the 18 bin boundaries ``(k + 1/2) * 20 deg``.
    Pixels exactly on a boundary (``gx == 0``, 90 and 270 deg) are computed identically by
    both implementations and are not ambiguous. A pixel feeds 2 x 2 cells and, through
    the block normalisation, the features of the 4 x 4 cells around them.
    """
    img = image.astype(np.float64)
    gx, gy = np.gradient(img, axis=1), np.gradient(img, axis=0)
    channel = np.argmax(gx**2 + gy**2, axis=2)[..., np.newaxis]
    gx = np.take_along_axis(gx, channel, 2)[..., 0]
    gy = np.take_along_axis(gy, channel, 2)[..., 0]
    step = np.pi / 9
    pos = np.mod(np.arctan2(gy, gx), 2 * np.pi) / step - 0.5
    dist = np.abs(pos - np.round(pos)) * step
    ambiguous = (dist > 1e-9) & (dist < margin) & ((gx != 0) | (gy != 0))
    ys, xs = np.nonzero(ambiguous[: 4 * n_cells[0], : 4 * n_cells[1]])
    cy = np.floor((ys + 0.5) / 4 - 0.5).astype(int)
    cx = np.floor((xs + 0.5) / 4 - 0.5).astype(int)
    cells = np.zeros((n_cells[0] + 3, n_cells[1] + 3), bool)  # 1 cell of slack each side
    for dy in range(-1, 3):
        for dx in range(-1, 3):
            cells[cy + dy + 1, cx + dx + 1] = True
    return cells[1:-2, 1:-2]


@pytest.mark.parametrize(("sequence", "frame"), DUMP_FRAMES)
def test_matches_official_fhog_dump(sequence: str, frame: int) -> None:
    """fHOG of the dumped enhanced patch vs channels 2..32 of the dumped features ``x``.

    The reference's SSE rsqrt (up to 3.7e-4 relative on 1/|g|) moves the angle of a pixel
    by up to 3.7e-4 * cot(angle) rad, plus 1e-4 / sin(angle) from its acos table, i.e.
    below 3e-3 rad at every bin boundary (10 deg is the worst). Pixels that close to a
    boundary can vote for the neighbouring bin there, changing a few features by up to
    about 0.15 (e.g. gradient (13, 7.5), 0.02 deg from 30 deg). Away from such pixels only
    the magnitude approximation remains and largely cancels in the normalisation.
    Measured over the 8 frames: clean cells are 44-56 % of the grid, with max abs error
    <= 9e-5 and mean relative error <= 3.9e-5; over all cells the mean relative error per
    channel group is <= 1.0e-3 and <= 5.3 % of the cells have any channel off by > 1e-3.
    """
    dump = np.load(shared_path("reference", "dumps", sequence, f"frame{frame}.npz"))
    enhanced, reference = dump["enhanced"], dump["x"][:, :, 1:32]
    features = fhog(enhanced)
    assert features.shape == reference.shape == (40, 40, 31)
    assert features.dtype == np.float32
    error = np.abs(features - reference)

    clean = ~ambiguous_cells(enhanced, (40, 40), margin=3e-3)
    assert clean.mean() > 0.35
    assert error[clean].max() < 2e-4
    assert error[clean].sum() / np.abs(reference[clean]).sum() < 1e-4

    for group in (SENSITIVE, INSENSITIVE, TEXTURE):
        relative = error[..., group].sum() / np.abs(reference[..., group]).sum()
        assert relative < 2e-3, group
    assert (error.max(axis=2) > 1e-3).mean() < 0.08


# ------------------------------------------------------------- hand-derived cases


def test_shapes_dtype_and_channel_count() -> None:
    assert fhog_num_channels() == 31
    assert fhog_num_channels(6) == 22
    assert fhog(random_image((160, 160, 3))).shape == (40, 40, 31)
    assert fhog(random_image((24, 20))).shape == (6, 5, 31)
    assert fhog(random_image((22, 19, 3))).shape == (5, 4, 31)
    assert fhog(random_image((32, 48, 3)), cell_size=8, n_orients=6).shape == (4, 6, 22)
    assert fhog_batch(random_image((33, 24, 20, 3))).shape == (33, 6, 5, 31)
    assert fhog_batch(np.zeros((0, 16, 16), np.uint8)).shape == (0, 4, 4, 31)
    assert fhog(random_image((16, 16, 3))).dtype == np.float32


def test_constant_image_has_zero_features() -> None:
    assert not fhog(np.full((40, 36, 3), 137, np.uint8)).any()


def step_edge(height: float, polarity: int) -> np.ndarray:
    """32 x 32 float32 image, 0 left of column 16 and ``height`` from it (or reversed)."""
    image = np.zeros((32, 32), np.float32)
    image[:, 16:] = height
    return image if polarity > 0 else np.float32(height) - image


@pytest.mark.parametrize("height", [200.0, 0.002])
@pytest.mark.parametrize(("polarity", "sensitive_bin"), [(1, 0), (-1, 9)])
def test_vertical_step_edge_by_hand(height: float, polarity: int, sensitive_bin: int) -> None:
    """Only the horizontal-gradient bins of the 2 cell columns at the edge respond.

    Columns 15 and 16 have gradient (+-h/2, 0): angle 0 (bin 0) or pi (bin 9), insensitive
    bin 0. Their bilinear weights onto cell columns 3 and 4 are 0.625/0.375 and
    0.375/0.625, so with the rows' weights (4 per cell; 3.5 x 8/7 for border cells) every
    cell of columns 3, 4 has R = (h/2) * 4 / 16, energy E = R^2. Blocks over columns 3-4
    hold 4E, those over 2-3 or 4-5 hold 2E, hence the factors N4 = 1/sqrt(4E + eps) and
    N2 = 1/sqrt(2E + eps) with eps = 1e-4 / 4 / 4^4 (which matters for the faint edge).
    Unclipped (clip 1): orientation value (2 R N4 + 2 R N2) / 2, texture 0.2357 R N.
    """
    features = fhog(step_edge(height, polarity), clip=1.0)
    hist = height / 2 * 4 / 16
    eps = 1e-4 / 4 / 4**4
    t4, t2 = hist / np.sqrt(4 * hist**2 + eps), hist / np.sqrt(2 * hist**2 + eps)
    expected = np.zeros((8, 8, 31))
    for col, texture in ((3, [t4, t4, t2, t2]), (4, [t2, t2, t4, t4])):
        expected[:, col, sensitive_bin] = expected[:, col, 18] = t4 + t2
        expected[:, col, 27:] = 0.2357 * np.array(texture)
    np.testing.assert_allclose(features, expected, rtol=1e-5, atol=1e-7)
    if height > 1:  # with the default clip each R * N saturates at 0.2: 4 * 0.2 / 2
        edge = fhog(step_edge(height, polarity))[:, 3:5, sensitive_bin]
        np.testing.assert_allclose(edge, 0.4, rtol=1e-6)


def test_orientation_uses_the_toolbox_acos_table() -> None:
    """gradientMex takes the angle from acos(trunc(1e4 * gx / |g|) / 1e4).

    For a uniform gradient (45.5, 8) the exact angle, 9.97 deg, lies in bin 0 (below the
    10 deg boundary); trunc(1e4 * cos) = 9848 and acos(0.9848) = 10.006 deg put it in
    bin 1, as the toolbox does.
    """
    y, x = np.mgrid[0:16, 0:16].astype(np.float32)
    features = fhog(45.5 * x + 8 * y)
    sensitive = features[..., SENSITIVE]
    assert np.all(sensitive[..., 1] > 0.1)
    assert not np.delete(sensitive, 1, axis=-1).any()


def test_rotation_by_180_degrees_permutes_channels() -> None:
    """Negating the gradient adds pi: sensitive bin k -> k + 9, insensitive unchanged.

    The cell grid is mirrored (H, W multiples of 4 keep the bilinear weights symmetric)
    and the texture channels' blocks swap: lower-right <-> upper-left, upper-right <->
    lower-left.
    """
    image = random_image((48, 40, 3), seed=1)
    features = fhog(image)
    rotated = fhog(np.ascontiguousarray(image[::-1, ::-1]))
    expected = features[::-1, ::-1]
    expected = np.concatenate(
        [
            np.roll(expected[..., SENSITIVE], 9, axis=-1),
            expected[..., INSENSITIVE],
            expected[..., TEXTURE][..., ::-1],
        ],
        axis=-1,
    )
    np.testing.assert_allclose(rotated, expected, rtol=0, atol=1e-6)


def test_rotation_by_90_degrees_permutes_channels() -> None:
    """np.rot90 maps the gradient (gx, gy) to (gy, -gx), i.e. subtracts 90 degrees.

    With 4 orientations (45 deg bins, boundaries at 22.5 + 45 k deg) that is 2 bins, an
    exact permutation; the pixel values 0, 85, 170, 255 give gradients proportional to
    small integer pairs, at least 0.7 deg away from any boundary, so the reference's
    acos table cannot move a pixel across one. Sensitive bin k -> k - 2 (mod 8),
    insensitive k -> k - 2 (mod 4); a block to the lower-right of a cell becomes the
    upper-right one, upper-right -> upper-left, lower-left -> lower-right,
    upper-left -> lower-left.
    """
    image = random_image((40, 48, 3), seed=2, levels=4)
    features = fhog(image, n_orients=4)
    rotated = fhog(np.ascontiguousarray(np.rot90(image)), n_orients=4)
    old = np.rot90(features)
    expected = np.concatenate(
        [
            np.roll(old[..., 0:8], -2, axis=-1),
            np.roll(old[..., 8:12], -2, axis=-1),
            old[..., 12:16][..., [2, 0, 3, 1]],
        ],
        axis=-1,
    )
    np.testing.assert_allclose(rotated, expected, rtol=0, atol=1e-6)


def test_gray_equals_gray_replicated_to_three_channels() -> None:
    gray = random_image((36, 44), seed=3)
    np.testing.assert_array_equal(fhog(gray), fhog(np.repeat(gray[..., None], 3, axis=2)))


def test_first_channel_wins_magnitude_ties() -> None:
    """Channel 1 = 255 - channel 0 has the same magnitudes and opposite gradients."""
    base = random_image((32, 40), seed=4)
    tied = np.stack([base, 255 - base, np.zeros_like(base)], axis=2)
    assert not np.array_equal(fhog(base), fhog(255 - base))
    np.testing.assert_array_equal(fhog(tied), fhog(base))
    np.testing.assert_array_equal(
        fhog(np.ascontiguousarray(tied[..., [1, 0, 2]])), fhog(255 - base)
    )


def test_uint8_float32_and_memory_layout_give_identical_results() -> None:
    image = random_image((44, 52, 3), seed=5)
    expected = fhog(image)
    np.testing.assert_array_equal(fhog(image.astype(np.float32)), expected)
    padded = np.zeros((46, 55, 3), np.uint8)
    padded[1:-1, 2:-1] = image
    np.testing.assert_array_equal(fhog(padded[1:-1, 2:-1]), expected)  # non-contiguous view
    np.testing.assert_array_equal(fhog(np.asfortranarray(image)), expected)


def test_pixels_beyond_the_cell_grid_are_ignored() -> None:
    """22 x 19 px -> 5 x 4 cells use rows 0..19 and columns 0..15, whose gradients read
    one more row and column; anything further has no effect.
    """
    image = random_image((22, 19, 3), seed=6)
    features = fhog(image)
    changed = image.copy()
    changed[21:] = 255 - changed[21:]
    changed[:, 17:] = 255 - changed[:, 17:]
    np.testing.assert_array_equal(fhog(changed), features)
    changed[20] = 255 - changed[20]
    assert not np.array_equal(fhog(changed), features)


def test_batch_equals_per_image() -> None:
    images = random_image((33, 24, 20, 3), seed=7)
    expected = np.stack([fhog(image) for image in images])
    np.testing.assert_allclose(fhog_batch(images), expected, rtol=0, atol=1e-6)
    gray = images[..., 0].astype(np.float32)
    np.testing.assert_allclose(
        fhog_batch(gray), np.stack([fhog(image) for image in gray]), rtol=0, atol=1e-6
    )


def test_features_are_bounded() -> None:
    """Each orientation value is half a sum of 4 clipped terms; texture 0.2357 * 18 terms."""
    features = fhog(random_image((64, 64, 3), seed=8))
    assert features.min() >= 0
    assert features[..., :27].max() <= 0.4 + 1e-6
    assert features[..., 27:].max() <= 0.2357 * 18 * 0.2 + 1e-6


def naive_fhog(image: np.ndarray, cell: int, n_orients: int, clip: float) -> np.ndarray:
    """Pixel-by-pixel transcription of gradientMex's fhog (exact square roots), for small
    images: per-pixel gradient and channel choice, acos-table angle, scatter of each vote
    into its (up to) 4 cells, block normalisation with edge-replicated block factors.
    """
    img = np.atleast_3d(image).astype(np.float32)
    h, w, _ = img.shape
    hb, wb, n_bins = h // cell, w // cell, 2 * n_orients
    hist = np.zeros((hb, wb, n_bins))
    pi = np.float32(3.14159265)
    for y in range(hb * cell):
        for x in range(wb * cell):
            best = (-1.0, 0.0, 0.0)
            for c in range(img.shape[2]):
                xa, xb = img[y, max(x - 1, 0), c], img[y, min(x + 1, w - 1), c]
                ya, yb = img[max(y - 1, 0), x, c], img[min(y + 1, h - 1), x, c]
                gx = (xb - xa) * np.float32(0.5 if 0 < x < w - 1 else 1.0)
                gy = (yb - ya) * np.float32(0.5 if 0 < y < h - 1 else 1.0)
                if gx * gx + gy * gy > best[0]:
                    best = (gx * gx + gy * gy, gx, gy)
            m2, gx, gy = best
            if m2 == 0:
                continue
            key = int(np.float32(gx * np.float32(1e4)) / np.sqrt(m2)) * (-1 if gy < 0 else 1)
            angle = np.float32(np.arccos(np.float64(np.float32(key) / np.float32(1e4))))
            angle = min(angle, pi - np.float32(1e-6)) + (pi if gy < 0 else np.float32(0))
            o = int(np.float32(angle * (np.float32(n_bins) / (np.float32(2) * pi))) + 0.5)
            vy, vx = (y + 0.5) / cell - 0.5, (x + 0.5) / cell - 0.5
            for cy, wy in ((int(np.floor(vy)), 1 - vy % 1), (int(np.floor(vy)) + 1, vy % 1)):
                for cx, wx in ((int(np.floor(vx)), 1 - vx % 1), (int(np.floor(vx)) + 1, vx % 1)):
                    if 0 <= cy < hb and 0 <= cx < wb:
                        hist[cy, cx, o % n_bins] += wy * wx * np.sqrt(m2) / cell**2
    for axis in (0, 1):  # 8/7 on border cells, per side
        for edge in (0, -1):
            np.moveaxis(hist, axis, 0)[edge] *= 8 / 7
    hist = np.concatenate([hist, hist[..., :n_orients] + hist[..., n_orients:]], axis=2)
    energy = (hist[..., n_bins:] ** 2).sum(axis=2)
    norm = 1 / np.sqrt(
        energy[:-1, :-1] + energy[1:, :-1] + energy[:-1, 1:] + energy[1:, 1:] + 1e-4 / 4 / cell**4
    )
    out = np.zeros((hb, wb, 3 * n_orients + 4))
    for y in range(hb):
        for x in range(wb):
            corners = ((y, x), (y - 1, x), (y, x - 1), (y - 1, x - 1))
            for c, (by, bx) in enumerate(corners):
                t = np.minimum(
                    hist[y, x] * norm[min(max(by, 0), hb - 2), min(max(bx, 0), wb - 2)], clip
                )
                out[y, x, : 3 * n_orients] += 0.5 * t
                out[y, x, 3 * n_orients + c] = 0.2357 * t[:n_bins].sum()
    return out


@pytest.mark.parametrize(
    ("shape", "cell", "n_orients", "clip"),
    [
        ((24, 20, 3), 4, 9, 0.2),
        ((30, 25, 3), 3, 9, 0.2),
        ((42, 37, 3), 5, 6, 0.3),
        ((40, 24), 8, 4, 0.2),
        ((20, 18, 2), 2, 9, 1.0),
    ],
)
def test_matches_pixel_by_pixel_transcription(
    shape: tuple[int, ...], cell: int, n_orients: int, clip: float
) -> None:
    image = random_image(shape, seed=sum(shape))
    expected = naive_fhog(image, cell, n_orients, clip)
    np.testing.assert_allclose(fhog(image, cell, n_orients, clip), expected, rtol=0, atol=2e-6)


# --------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("image", "error", "match"),
    [
        ([[0] * 16] * 16, TypeError, "ndarray"),
        (np.zeros((16, 16), np.float64), TypeError, "float64"),
        (np.zeros((16, 16, 3), np.int16), TypeError, "int16"),
        (np.zeros(64, np.uint8), ValueError, "dimensions"),
        (np.zeros((1, 16, 16, 3), np.uint8), ValueError, "dimensions"),
        (np.zeros((16, 16, 0), np.uint8), ValueError, "channel"),
        (np.zeros((7, 64, 3), np.uint8), ValueError, "2 x 2 cells"),
        (np.zeros((64, 6), np.uint8), ValueError, "2 x 2 cells"),
        (np.full((16, 16), np.nan, np.float32), ValueError, "finite"),
        (np.full((16, 16, 3), np.inf, np.float32), ValueError, "finite"),
    ],
)
def test_bad_image_is_rejected(image: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        fhog(image)  # type: ignore[arg-type]


def test_bad_batch_and_parameters_are_rejected() -> None:
    image = np.zeros((16, 16, 3), np.uint8)
    with pytest.raises(ValueError, match="images must have 3 or 4 dimensions"):
        fhog_batch(image[0])
    with pytest.raises(ValueError, match="cell_size"):
        fhog(image, cell_size=0)
    with pytest.raises(TypeError, match="cell_size"):
        fhog(image, cell_size=4.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="n_orients"):
        fhog(image, n_orients=True)
    with pytest.raises(ValueError, match="clip"):
        fhog(image, clip=-0.1)
    with pytest.raises(ValueError, match="clip"):
        fhog(image, clip=float("nan"))
    with pytest.raises(TypeError, match="clip"):
        fhog(image, clip="0.2")  # type: ignore[arg-type]
