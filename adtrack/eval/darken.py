"""A low-light camera model that turns day frames into night frames.

Model (one pixel, one colour channel, all channels independent)
----------------------------------------------------------------
1. **Linear light.** The 8-bit sRGB value ``v`` is decoded with the sRGB transfer
   function (IEC 61966-2-1): ``L = v/12.92`` for ``v <= 0.04045`` else
   ``((v + 0.055) / 1.055) ** 2.4`` (``v`` scaled to ``[0, 1]``). ``L`` is taken as the
   scene irradiance relative to the day frame's white.
2. **Exposure.** Less light reaches the sensor at night: the expected photo-electron
   count is ``lambda = L * exposure * full_well``, where ``full_well`` (electrons) is the
   charge of a pixel that the day frame shows as white, and ``exposure`` in ``(0, 1]``
   scales the light (shorter exposure, darker scene, smaller aperture).
3. **Shot noise.** The collected charge is Poisson: ``e ~ Poisson(lambda)``.
4. **Read noise.** The readout adds ``N(0, read_noise**2)`` electrons.
5. **Analog gain.** The amplifier multiplies the signal: ``d = gain * e / full_well``; with
   ``gain = 1`` a full well maps to the converter's maximum. The mean brightness is
   therefore ``L * exposure * gain``: exposure sets the signal-to-noise ratio, gain the
   brightness (and amplifies the noise with the signal).
6. **Quantisation.** ``d`` is clipped to ``[0, 1]`` and quantised by an ``adc_bits``-bit
   converter (10 bits by default, typical of small sensors; at 8 bits the shadows of a dark
   frame collapse into a few levels).
7. **Back to sRGB, 8 bits.** The code is encoded with the inverse sRGB function and
   rounded to uint8, the output of the camera.

Clipping at 0 after the read noise keeps only its positive half in black regions, so
the darkest areas of a frame sit on a small noise floor, as with a real camera whose
black level is subtracted after readout.

Noise is drawn from a NumPy ``Generator`` seeded by ``(seed, sequence, frame_index)``, so
any single frame can be reproduced without generating the ones before it. Colour
filter arrays, demosaicking, dark current and fixed-pattern noise are left out.

Darkened sequences are cached as lossless PNG files under a folder keyed by the model
parameters and the seed (:func:`darken_sequence`); each file is written to a temporary
name and renamed into place, so an interrupted run never leaves a truncated frame.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.eval.datasets import Sequence, read_frame
from adtrack.fields import check_fields, spec
from adtrack.files import atomic_write

#: Version of the model; part of the cache key so a changed model never reuses old frames.
MODEL_VERSION = 1


@dataclass(frozen=True)
class LowLightParams:
    """Parameters of the low-light camera model (see the module docstring).

    Mean brightness is ``exposure * gain`` of the day frame's linear value.
    """

    exposure: float = spec(1 / 16, "Fraction of the day frame's light collected.", low=0.0,
                           high=1.0, low_open=True)
    gain: float = spec(2.0, "Analog gain.", low=0.0, low_open=True)
    full_well: float = spec(4000.0, "Electrons of a pixel shown as white in the day frame.",
                            unit="e-", low=0.0, low_open=True)
    read_noise: float = spec(4.0, "Read-noise standard deviation.", unit="e- RMS", low=0.0)
    adc_bits: int = spec(10, "Resolution of the converter.", unit="bits", low=1, high=16)

    def __post_init__(self) -> None:
        check_fields(self)


#: Named settings, from a lit street at night to a scene barely above the noise floor
#: (4000 e- full well, 4 e- read noise, 10-bit converter):
#: ``night``: 1/16 of the light, gain 2: 1/8 of the day's linear brightness, 250 e- at white.
#: ``dark``: 1/64 of the light, gain 4: 1/16 of the brightness, 62 e- at white.
#: ``very_dark``: 1/256 of the light, gain 8: 1/32 of the brightness, 16 e- at white.
LOWLIGHT_PRESETS: dict[str, LowLightParams] = {
    "night": LowLightParams(exposure=1 / 16, gain=2.0),
    "dark": LowLightParams(exposure=1 / 64, gain=4.0),
    "very_dark": LowLightParams(exposure=1 / 256, gain=8.0),
}


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in ``[0, 1]`` to linear light in ``[0, 1]`` (IEC 61966-2-1)."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Linear light in ``[0, 1]`` to sRGB-encoded values in ``[0, 1]`` (IEC 61966-2-1)."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


_DECODE_LUT = srgb_to_linear(np.arange(256) / 255.0)
_DECODE_LUT.setflags(write=False)


@functools.cache
def _encode_lut(bits: int) -> np.ndarray:
    levels = (1 << bits) - 1
    return np.round(linear_to_srgb(np.arange(levels + 1) / levels) * 255.0).astype(np.uint8)


def frame_rng(seed: int, frame_index: int, sequence: str = "") -> np.random.Generator:
    """The noise generator of one frame.

    Parameters
    ----------
    seed : int
        Non-negative run seed.
    frame_index : int
        0-based frame index.
    sequence : str
        Sequence name (its CRC-32 enters the seed), so sequences get independent noise.
    """
    for name, value in (("seed", seed), ("frame_index", frame_index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InvalidValue(f"{name} must be a non-negative integer; got {value!r}")
    key = zlib.crc32(sequence.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence([int(seed), key, int(frame_index)]))


def _adc_codes(linear: np.ndarray, params: LowLightParams, rng: np.random.Generator) -> np.ndarray:
    """Steps 2-6 as integer converter codes in ``0 .. 2**adc_bits - 1`` (intp)."""
    electrons = rng.poisson(
        np.asarray(linear, dtype=np.float64) * (params.exposure * params.full_well)
    )
    signal = electrons.astype(np.float32)  # whole electrons are exact in float32
    if params.read_noise > 0:
        noise = rng.standard_normal(signal.shape, dtype=np.float32)
        noise *= params.read_noise
        signal += noise
    levels = (1 << params.adc_bits) - 1
    signal *= params.gain / params.full_well * levels
    np.clip(signal, 0.0, levels, out=signal)
    np.rint(signal, out=signal)
    return signal.astype(np.intp)


def sensor_response(
    linear: np.ndarray, params: LowLightParams, rng: np.random.Generator
) -> np.ndarray:
    """Steps 2-6 of the model: exposure, shot and read noise, gain, quantisation.

    Parameters
    ----------
    linear : ndarray, float
        Linear scene light relative to the day white, any shape.
    params : LowLightParams
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of float64, same shape
        Quantised converter output in ``[0, 1]`` (linear).
    """
    return _adc_codes(linear, params, rng) / float((1 << params.adc_bits) - 1)


def darken_frame(
    rgb: np.ndarray,
    params: LowLightParams,
    seed: int,
    frame_index: int,
    *,
    sequence: str = "",
) -> np.ndarray:
    """Make the night version of one frame.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3) or (H, W), uint8
        Day frame, sRGB encoded.
    params : LowLightParams
        Camera model; see :data:`LOWLIGHT_PRESETS`.
    seed : int
        Non-negative run seed.
    frame_index : int
        0-based index of the frame in its sequence.
    sequence : str
        Sequence name, mixed into the seed.

    Returns
    -------
    ndarray, same shape, uint8
        The night frame, sRGB encoded; a function of ``(rgb, params, seed, frame_index,
        sequence)`` alone.

    Raises
    ------
    TypeError
        If ``rgb`` is not uint8 or ``params`` is not a LowLightParams.
    ValueError
        If ``rgb`` has the wrong shape or the seed/index is negative.
    """
    if not isinstance(params, LowLightParams):
        raise InvalidType(f"params must be LowLightParams; got {type(params).__name__}")
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8:
        raise InvalidType(f"rgb must be uint8; got {rgb.dtype}")
    if not (rgb.ndim == 2 or (rgb.ndim == 3 and rgb.shape[2] == 3)):
        raise InvalidValue(f"rgb must have shape (H, W, 3) or (H, W); got {rgb.shape}")
    rng = frame_rng(seed, frame_index, sequence)
    return _encode_lut(params.adc_bits)[_adc_codes(_DECODE_LUT[rgb], params, rng)]


def preset_label(params: LowLightParams) -> str:
    """The preset name of ``params``, or ``"custom"``."""
    return next((k for k, v in LOWLIGHT_PRESETS.items() if v == params), "custom")


def cache_key(params: LowLightParams, seed: int) -> str:
    """Folder name identifying a darkened dataset: ``<preset>-seed<seed>-<hash>``."""
    blob = json.dumps(
        {"model": MODEL_VERSION, "params": asdict(params), "seed": int(seed)}, sort_keys=True
    )
    digest = hashlib.sha256(blob.encode()).hexdigest()[:10]
    return f"{preset_label(params)}-seed{int(seed)}-{digest}"


def darken_sequence(
    sequence: Sequence, params: LowLightParams, seed: int, cache_dir: os.PathLike | str
) -> Sequence:
    """Return the night version of a sequence, computing only frames not yet cached.

    Frames go to ``cache_dir / cache_key(params, seed) / <sequence name> / NNNNNN.png``
    (lossless). A ``source.json`` beside them records the source frame names and sizes;
    when the source changes, the stale frames are discarded.

    Parameters
    ----------
    sequence : Sequence
        Day sequence.
    params : LowLightParams
    seed : int
        Non-negative run seed.
    cache_dir : path-like
        Root of the cache.

    Returns
    -------
    Sequence
        Same name, ground truth and attributes; frames are the cached night frames.

    Raises
    ------
    DatasetError
        If a source frame cannot be read.
    """
    folder = Path(cache_dir) / cache_key(params, seed) / sequence.name
    folder.mkdir(parents=True, exist_ok=True)
    source = [[p.name, p.stat().st_size if p.is_file() else -1] for p in sequence.frames]
    record = folder / "source.json"
    known = json.loads(record.read_text())["frames"] if record.is_file() else None
    if known is not None and known[: len(source)] != source[: len(known)]:
        for stale in folder.glob("*.png"):
            stale.unlink()
        known = None
    if known is None or len(known) < len(source):
        atomic_write(record, json.dumps({"frames": source}), fsync=False)
    targets = tuple(folder / f"{i + 1:06d}.png" for i in range(len(sequence)))
    for i, (src, dst) in enumerate(zip(sequence.frames, targets, strict=True)):
        if dst.is_file():
            continue
        night = darken_frame(read_frame(src), params, seed, i, sequence=sequence.name)
        ok, buf = cv2.imencode(
            ".png", cv2.cvtColor(night, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1]
        )
        if not ok:
            raise OSError(f"could not encode night frame {dst}")
        atomic_write(dst, buf.tobytes(), fsync=False)
    return Sequence(
        sequence.name,
        targets,
        sequence.ground_truth,
        sequence.attributes,
        sequence.annotation_path,
    )


def parse_darken(spec: str) -> tuple[LowLightParams, int]:
    """Parse a ``--darken`` value: ``SEED``, ``PRESET`` or ``PRESET:SEED``.

    A bare seed uses the ``night`` preset; a bare preset uses seed 0.

    Raises
    ------
    ValueError
        If the preset is unknown or the seed is not a non-negative integer.
    """
    name, _, seed_text = spec.partition(":")
    if not seed_text and name.isdigit():
        name, seed_text = "night", name
    if name not in LOWLIGHT_PRESETS:
        raise InvalidValue(
            f"unknown low-light preset {name!r}; choose from {', '.join(LOWLIGHT_PRESETS)}"
        )
    seed_text = seed_text or "0"
    if not seed_text.isdigit():
        raise InvalidValue(f"darken seed must be a non-negative integer; got {seed_text!r}")
    return LOWLIGHT_PRESETS[name], int(seed_text)
