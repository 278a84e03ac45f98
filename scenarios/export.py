"""Synthetic sequences in the OTB layout, with UAV123 attribute flags from the simulator's truth.

Commands
--------
``adtrack export NAME --frames N --seed S --out DIR``
    NAME is a world preset (``urban_night``, ``dusk``, ``moonless_rural``, ``day``:
    the drone follows the moving target with the gimbal aimed at it) or a scenario
    (a built-in scenario name or a ``.yaml`` file, :mod:`scenarios.schema`).
``adtrack export-benchmark --out DIR --sequences 24 --frames 150 --seed 0``
    A whole benchmark: the four presets times six pilot/target variants
    (:data:`BENCHMARK_VARIANTS`), chosen to cover the attributes.

Layout written under ``DIR`` (what :func:`adtrack.eval.datasets.discover` reads)::

    DIR/names.txt                     attribute names, UAV123 column order
    DIR/SEQ/img/0001.jpg ...          frames (JPEG, quality 95)
    DIR/SEQ/groundtruth_rect.txt      x,y,w,h per frame, 1-based, NaN,NaN,NaN,NaN when unseen
    DIR/SEQ/attributes.txt            one row of 0/1 flags (UAV123 order)
    DIR/SEQ/attributes.json           the flags and the statistics behind them
    DIR/SEQ/metadata.json             every static parameter (world, camera, sensor, pilot, seeds)
    DIR/SEQ/frames.jsonl              per-frame metadata, one JSON object per line

The annotated box is the target's visible box (segmentation; see
:mod:`sim.groundtruth`); the full projected box is in ``frames.jsonl``.

Attributes (UAV123 definitions; where UAV123 leaves a threshold open, the value
used here is stated), computed over the frames where the target is seen:

=====  =========================================================================
SV     scale ``sqrt(w h)`` relative to the first seen frame outside [0.5, 2]
ARC    aspect ratio ``w / h`` relative to the first seen frame outside [0.5, 2]
LR     some box smaller than 400 pixels (``w h < 400``)
FM     the box centre moves more than 20 pixels between consecutive frames
FOC    fully occluded: in some frame the silhouette is >= 50% inside the image
       and at least 16 px^2, yet no target pixel is seen
POC    partially occluded: some frame with 20% to 100% of the in-frame silhouette
       hidden (``1 - visibility / in_frame_fraction``) while some pixel is seen
OV     out of view: some frame with less than 95% of the silhouette in the image
BC     background clutter: in at least half of the seen frames the mean colours
       (RGB vectors) of the box and of the ring around it (one box size wider)
       differ by less than 15% of the sum of their magnitudes
IV     illumination variation: the 95th / 5th percentile of the mean illuminance
       on the target's pixels (lux) exceeds 4
VC     viewpoint change: the viewing direction in the target's heading frame turns
       by more than 60 degrees from the first seen frame
CM     camera motion: the camera's rotation alone moves the image centre by more
       than 10 pixels between frames (``fx |omega| / camera_hz``)
SOB    similar object: a distractor of the same kind is seen with its box centre
       within two target-box diagonals of the target's
=====  =========================================================================
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from adtrack.arguments import image_size_within, integer_at_least, integer_between
from adtrack.errors import InvalidValue
from adtrack.eval.datasets import UAV123_ATTRIBUTES
from adtrack.fields import check_argument, check_fields, invalid, spec
from adtrack.files import current_umask

if TYPE_CHECKING:
    from sim.camera import CameraConfig
    from sim.session import CameraFrame, Session, SessionConfig
    from sim.world import World, WorldConfig

# The simulator (PyBullet) is imported where it is used, so that registering these
# commands in ``adtrack`` costs nothing for the other commands.

#: Frame rate of exported sequences unless a scenario says otherwise, Hz.
DEFAULT_CAMERA_HZ = 30.0

#: Bounds of the export commands, as a scenario bounds ``adtrack run``: each side of
#: ``--size`` (a scenario camera's width and height), ``--frames`` (an hour at 30 Hz, a
#: scenario's longest duration) and ``export-benchmark --sequences``.
EXPORT_SIDE_PX = (16, 4096)
EXPORT_MAX_FRAMES = 108_000
EXPORT_MAX_SEQUENCES = 1000


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PilotConfig:
    """The scripted follower: pursuit of the target and a gimbal aimed at it."""

    standoff_m: float = spec(15.0, "Horizontal distance behind the target.", unit="m",
                             low=0.0)
    height_m: float = spec(12.0, "Height above the target.", unit="m", low=0.0, low_open=True)
    final_height_m: float | None = spec(None, "Height reached linearly by the last frame "
                                              "(null: constant height_m).", unit="m", low=0.0,
                                        low_open=True)
    gimbal_rate_deg_s: float = spec(120.0, "Gimbal slew-rate limit.", unit="deg/s", low=0.0,
                                    low_open=True)
    aim_wobble_deg: float = spec(0.0, "Amplitude of a sinusoidal aiming error added to the "
                                      "pan (half of it to the tilt).", unit="deg", low=0.0)
    aim_wobble_period_s: float = spec(3.0, "Period of the aiming error.", unit="s", low=0.0,
                                      low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

    def height_at(self, progress: float) -> float:
        """Height above the target at ``progress`` in [0, 1] of the sequence, metres."""
        if self.final_height_m is None:
            return self.height_m
        return self.height_m + (self.final_height_m - self.height_m) * progress


@dataclass(frozen=True)
class SequenceSpec:
    """Everything that defines one exported sequence.

    Parameters
    ----------
    name : str
        Folder name.
    world : WorldConfig
    session : SessionConfig
    pilot : PilotConfig
    frames : int
        Number of frames, >= 2.
    seed : int
        World episode and sensor seed.
    origin : dict
        How the spec was made (preset or scenario, variant), copied to the metadata.
    """

    name: str
    world: WorldConfig
    session: SessionConfig
    pilot: PilotConfig
    frames: int
    seed: int
    origin: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Checked argument by argument: the world and session annotations name sim classes
        # imported for type checking only (sim loads when a sequence is exported), which
        # check_fields would have to resolve.
        check_argument(self.name, "SequenceSpec.name", str)
        if not self.name or any(c in self.name for c in "/\\"):
            invalid(self, "name", "a plain folder name")
        object.__setattr__(self, "frames", check_argument(self.frames, "SequenceSpec.frames",
                                                          int, low=2))
        object.__setattr__(self, "seed", check_argument(self.seed, "SequenceSpec.seed", int,
                                                        low=0))


def _camera_for(pilot: PilotConfig, width: int, height: int, hfov_deg: float) -> CameraConfig:
    from sim.camera import CameraConfig, GimbalConfig

    rate = math.radians(pilot.gimbal_rate_deg_s)
    # Start aimed at the target ahead (the world places the drone behind it, facing it).
    pitch = -math.atan2(pilot.height_m, max(pilot.standoff_m, 1e-3))
    gimbal = GimbalConfig(max_pitch_rate_rad_s=rate, max_yaw_rate_rad_s=rate,
                          initial_pitch_rad=pitch)
    return CameraConfig(width=width, height=height, hfov_rad=math.radians(hfov_deg),
                        gimbal=gimbal)


def preset_spec(preset: str, *, frames: int, seed: int, target: str | None = None,
                pilot: PilotConfig = PilotConfig(), width: int = 320, height: int = 240,
                hfov_deg: float = 70.0, camera_hz: float = DEFAULT_CAMERA_HZ,
                name: str | None = None, variant: str = "follow") -> SequenceSpec:
    """A sequence of world preset ``preset`` (same-named night-camera preset).

    Raises
    ------
    ValueError
        For an unknown preset or target kind, or invalid sizes.
    """
    from sim.nightcam import NightCameraConfig
    from sim.presets import world_config
    from sim.session import SessionConfig
    from sim.world import DroneStart

    world = world_config(preset, target)
    world = replace(world, drone_start=DroneStart(pilot.standoff_m, pilot.height_m))
    session = SessionConfig(camera=_camera_for(pilot, width, height, hfov_deg),
                            night=NightCameraConfig.preset(preset), camera_hz=camera_hz)
    kind = world.target.kind
    return SequenceSpec(
        name=name or f"{preset}_{variant}_{kind}_s{seed}", world=world, session=session,
        pilot=pilot, frames=frames, seed=seed,
        origin={"preset": preset, "target": kind, "variant": variant},
    )


def scenario_spec(name_or_path: str, *, frames: int | None, seed: int | None,
                  name: str | None = None) -> SequenceSpec:
    """A sequence of a scenario (built-in name or ``.yaml`` file), with the scripted pilot."""
    from scenarios.schema import load_scenario
    from sim.session import SessionConfig

    scenario = load_scenario(name_or_path)
    pilot = PilotConfig(standoff_m=scenario.drone.distance_m, height_m=scenario.drone.height_m,
                        gimbal_rate_deg_s=scenario.camera.gimbal.max_rate_deg_s)
    session = SessionConfig(camera=scenario.camera_config(),
                            night=scenario.night_camera_config(),
                            camera_hz=scenario.camera.fps)
    used_seed = scenario.seed if seed is None else seed
    return SequenceSpec(
        name=name or f"{scenario.name}_s{used_seed}", world=scenario.world_config(),
        session=session, pilot=pilot, frames=frames or scenario.frames, seed=used_seed,
        origin={"scenario": scenario.name, "source": str(scenario.source)},
    )


def aim_gimbal(session: Session, world: World, pilot: PilotConfig) -> None:
    """Command the gimbal at the target's box centre, plus the pilot's wobble."""
    state = world.drone.state()
    target = world.targets[0]
    camera = session.camera.pose_in(world)
    d = np.asarray(target.position) - camera.position
    pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
    heading = math.atan2(state.rotation[1, 0], state.rotation[0, 0])
    pan = _wrap(heading - math.atan2(d[1], d[0]))
    phase = 2.0 * math.pi * world.time_s / pilot.aim_wobble_period_s
    wobble = math.radians(pilot.aim_wobble_deg)
    session.camera.gimbal.set_angles(pitch + 0.5 * wobble * math.cos(phase),
                                     pan + wobble * math.sin(phase))


def fly(session: Session, world: World, pilot: PilotConfig, progress: float) -> None:
    """Set the drone's velocity setpoint: pursuit of the target at the pilot's standoff."""
    from sim.control import PursuitGains, pursuit_setpoint

    state = world.drone.state()
    target = world.targets[0]
    gains = PursuitGains(standoff_m=pilot.standoff_m, height_m=pilot.height_at(progress))
    world.drone.set_velocity_setpoint(pursuit_setpoint(state.position, state.rotation,
                                                       target.state.position, target.velocity,
                                                       gains))


def _otb_row(box: tuple[float, float, float, float]) -> str:
    if any(math.isnan(v) for v in box):
        return "NaN,NaN,NaN,NaN"
    x, y, w, h = box
    return f"{x + 1:.2f},{y + 1:.2f},{w:.2f},{h:.2f}"


def _ring_contrast(image: np.ndarray, box: tuple[float, float, float, float]) -> float:
    """Colour contrast of a box against the ring around it (the box grown by its size).

    ``|m_box - m_ring| / (|m_box| + |m_ring|)`` with ``m`` the mean RGB vectors;
    NaN when the box or ring is empty.
    """
    h, w = image.shape[:2]
    x, y, bw, bh = box
    x0, y0, x1, y1 = int(x), int(y), math.ceil(x + bw), math.ceil(y + bh)
    gx0, gy0 = max(0, x0 - int(bw)), max(0, y0 - int(bh))
    gx1, gy1 = min(w, x1 + int(bw)), min(h, y1 + int(bh))
    inner = image[y0:y1, x0:x1].reshape(-1, 3).astype(np.float64)
    outer = image[gy0:gy1, gx0:gx1].reshape(-1, 3).astype(np.float64)
    ring_n = len(outer) - len(inner)
    if len(inner) == 0 or ring_n <= 0:
        return math.nan
    m_in = inner.mean(axis=0)
    m_ring = (outer.sum(axis=0) - inner.sum(axis=0)) / ring_n
    return float(np.linalg.norm(m_in - m_ring) / (np.linalg.norm(m_in) + np.linalg.norm(m_ring)
                                                  + 1e-9))


@dataclass
class _Stats:
    """Per-frame quantities the attributes are computed from."""

    boxes: list[tuple[float, float, float, float]] = field(default_factory=list)
    fractions: list[float] = field(default_factory=list)
    visibility: list[float] = field(default_factory=list)
    pixels: list[int] = field(default_factory=list)
    projected_area: list[float] = field(default_factory=list)
    contrast: list[float] = field(default_factory=list)
    illuminance: list[float] = field(default_factory=list)
    view_dirs: list[np.ndarray] = field(default_factory=list)
    camera_shift_px: list[float] = field(default_factory=list)
    similar_near: list[bool] = field(default_factory=list)

    def add(self, frame: CameraFrame, fx: float, camera_hz: float) -> None:
        truth = frame.truth
        meta = frame.metadata
        self.boxes.append(truth.visible_box)
        self.fractions.append(truth.in_frame_fraction)
        self.visibility.append(truth.visibility)
        self.pixels.append(truth.visible_pixels)
        pb = truth.projected_box
        self.projected_area.append(0.0 if math.isnan(pb[2]) else pb[2] * pb[3])
        target = meta["targets"][0]  # type: ignore[index]
        seen = truth.visible_pixels > 0
        self.contrast.append(_ring_contrast(frame.image, truth.visible_box) if seen else math.nan)
        lux = target["illuminance_lux"]
        self.illuminance.append(math.nan if lux is None or truth.visible_pixels < 20 else lux)
        cam = np.asarray(meta["camera_pose"]["position_m"])  # type: ignore[index]
        d = np.asarray(target["position_m"]) - cam
        yaw = float(target["yaw_rad"])
        c, s = math.cos(-yaw), math.sin(-yaw)
        local = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
        self.view_dirs.append(local / max(np.linalg.norm(local), 1e-9) if seen
                              else np.full(3, np.nan))
        omega = np.asarray(meta["camera_angular_velocity_rad_s"])
        self.camera_shift_px.append(fx * float(np.linalg.norm(omega)) / camera_hz)
        near = False
        if seen:
            x, y, w, h = truth.visible_box
            infos = meta["targets"][1:]  # type: ignore[index]
            for other, info in zip(frame.others, infos, strict=True):
                if info["kind"] != target["kind"] or other.visible_pixels == 0:
                    continue
                ox, oy, ow, oh = other.visible_box
                gap = math.hypot(ox + 0.5 * ow - x - 0.5 * w, oy + 0.5 * oh - y - 0.5 * h)
                near = near or gap <= 2.0 * math.hypot(w, h)
        self.similar_near.append(near)


def compute_attributes(stats: _Stats) -> tuple[dict[str, bool], dict[str, object]]:
    """UAV123 flags and the statistics behind them (see the module docstring)."""
    boxes = np.array(stats.boxes, dtype=float)
    seen = ~np.isnan(boxes).any(axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    values: dict[str, object] = {"seen_frames": int(seen.sum()), "frames": len(boxes)}
    flags = dict.fromkeys(UAV123_ATTRIBUTES, False)
    fractions = np.array(stats.fractions)
    visibility = np.array(stats.visibility)
    pixels = np.array(stats.pixels)
    area = np.array(stats.projected_area)
    values["min_in_frame_fraction"] = float(fractions.min()) if len(fractions) else 0.0
    flags["OV"] = bool(np.any(fractions < 0.95))
    flags["FOC"] = bool(np.any((fractions >= 0.5) & (area >= 16.0) & (pixels == 0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        occlusion = np.where(fractions > 0, 1.0 - visibility / fractions, 0.0)
    values["max_partial_occlusion"] = float(np.max(np.where(pixels > 0, occlusion, 0.0)))
    flags["POC"] = bool(np.any((pixels > 0) & (occlusion >= 0.2)))
    shift = np.array(stats.camera_shift_px)
    max_shift = float(shift.max()) if len(shift) else 0.0
    values["max_camera_shift_px"] = max_shift
    flags["CM"] = max_shift > 10.0
    flags["SOB"] = bool(any(stats.similar_near))
    if seen.any():
        b = boxes[seen]
        scale = np.sqrt(b[:, 2] * b[:, 3])
        aspect = b[:, 2] / b[:, 3]
        scale_ratio = scale / scale[0]
        aspect_ratio = aspect / aspect[0]
        values["scale_ratio_range"] = [float(scale_ratio.min()), float(scale_ratio.max())]
        values["aspect_ratio_range"] = [float(aspect_ratio.min()), float(aspect_ratio.max())]
        min_area = float((b[:, 2] * b[:, 3]).min())
        values["min_area_px"] = min_area
        flags["SV"] = bool(np.any((scale_ratio < 0.5) | (scale_ratio > 2.0)))
        flags["ARC"] = bool(np.any((aspect_ratio < 0.5) | (aspect_ratio > 2.0)))
        flags["LR"] = min_area < 400.0
        centres = boxes[:, :2] + 0.5 * boxes[:, 2:]
        steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
        both = seen[1:] & seen[:-1]
        max_step = float(steps[both].max()) if both.any() else 0.0
        values["max_centre_step_px"] = max_step
        flags["FM"] = max_step > 20.0
        contrast = np.array(stats.contrast)[seen]
        contrast = contrast[~np.isnan(contrast)]
        values["median_ring_contrast"] = float(np.median(contrast)) if contrast.size else math.nan
        flags["BC"] = bool(contrast.size and np.mean(contrast < 0.15) >= 0.5)
        lux = np.array(stats.illuminance)
        lux = lux[~np.isnan(lux)]
        if lux.size >= 2:
            lo, hi = np.percentile(lux, [5, 95])
            ratio = float(hi / max(lo, 1e-9))
            values["illuminance_ratio"] = ratio
            flags["IV"] = ratio > 4.0
        dirs = np.array(stats.view_dirs)[seen]
        cos = np.clip(dirs @ dirs[0], -1.0, 1.0)
        view_change = float(np.degrees(np.arccos(cos)).max())
        values["max_view_change_deg"] = view_change
        flags["VC"] = view_change > 60.0
    return flags, values


def _jsonable(value: object) -> object:
    """Dataclass / tuple / numpy values to JSON-ready structures (NaN -> None)."""
    if is_dataclass(value) and not isinstance(value, type):
        return _jsonable(asdict(value))
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return None if math.isnan(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_names(root: Path) -> None:
    """Write ``root/names.txt`` with the attribute column names."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "names.txt").write_text(" ".join(UAV123_ATTRIBUTES) + "\n", encoding="utf-8")


def export_sequence(spec: SequenceSpec, root: Path, *, overwrite: bool = False) -> dict:
    """Simulate ``spec`` and write it under ``root / spec.name`` (see the module docstring).

    Returns
    -------
    dict
        Summary: name, attributes, statistics, seen frames.

    Raises
    ------
    FileExistsError
        When the sequence folder exists and ``overwrite`` is False.
    """
    from sim.camera import needs_egl_plugin
    from sim.session import Session
    from sim.world import World

    final = root / spec.name
    if (final.exists() or final.is_symlink()) and not overwrite:
        raise FileExistsError(f"{final} exists (use --overwrite to replace it)")
    write_names(root)
    cam = spec.session.camera
    world = World(spec.world, seed=spec.seed, egl=needs_egl_plugin(cam))
    # Written into a hidden staging folder renamed into place when complete, so a failed
    # or interrupted export leaves no half-written sequence (a killed one leaves only a
    # hidden .NAME.partial-* folder, which no reader takes for a sequence).
    folder = Path(tempfile.mkdtemp(prefix=f".{spec.name}.partial-", dir=root))
    folder.chmod(0o777 & ~current_umask())
    try:
        (folder / "img").mkdir()
        session = Session(world, spec.session, seed=spec.seed)
        stats = _Stats()
        rows: list[str] = []
        fx = session.camera.intrinsics.fx
        with open(folder / "frames.jsonl", "w", encoding="utf-8") as log:
            for index in range(spec.frames):
                if index == 0:
                    frame = session.reset(spec.seed)
                else:
                    progress = index / (spec.frames - 1)
                    fly(session, world, spec.pilot, progress)
                    aim_gimbal(session, world, spec.pilot)
                    frame = session.step()
                path = folder / "img" / f"{index + 1:04d}.jpg"
                if not cv2.imwrite(str(path), frame.image[:, :, ::-1],
                                   [cv2.IMWRITE_JPEG_QUALITY, 95]):
                    raise OSError(f"could not write {path}")
                rows.append(_otb_row(frame.truth.visible_box))
                stats.add(frame, fx, spec.session.camera_hz)
                log.write(json.dumps(_jsonable(frame.metadata)) + "\n")
        (folder / "groundtruth_rect.txt").write_text("\n".join(rows) + "\n", encoding="utf-8")
        flags, values = compute_attributes(stats)
        (folder / "attributes.txt").write_text(
            ",".join("1" if flags[name] else "0" for name in UAV123_ATTRIBUTES) + "\n",
            encoding="utf-8")
        summary = {"name": spec.name, "attributes": flags, "statistics": values,
                   "origin": spec.origin}
        (folder / "attributes.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n",
                                                encoding="utf-8")
        metadata = {
            "name": spec.name, "frames": spec.frames, "seed": spec.seed, "origin": spec.origin,
            "pilot": spec.pilot, "world": spec.world, "session": session.describe(),
            "box": "visible (segmentation) box, 1-based x,y,w,h; NaN when unseen",
        }
        (folder / "metadata.json").write_text(json.dumps(_jsonable(metadata), indent=1) + "\n",
                                              encoding="utf-8")
        if final.exists() or final.is_symlink():  # overwrite: the old one goes only now
            if final.is_dir() and not final.is_symlink():
                shutil.rmtree(final)
            else:
                final.unlink()
        os.rename(folder, final)
        return summary
    finally:
        world.close()
        shutil.rmtree(folder, ignore_errors=True)  # nothing left after the rename


#: Pilot/target variants of the benchmark, in order (name, target kind, pilot): a climb
#: from close to high (SV), a fast wobbling gimbal that swings the target out of view
#: (OV, FM, CM), a low far follow behind traffic and trees (POC, FOC, VC), a far and
#: high follow (LR), a pedestrian and an evasive drone.
BENCHMARK_VARIANTS: tuple[tuple[str, str, PilotConfig], ...] = (
    ("climb", "car", PilotConfig(standoff_m=10.0, height_m=7.0, final_height_m=30.0)),
    ("wobble", "car", PilotConfig(standoff_m=12.0, height_m=10.0, gimbal_rate_deg_s=200.0,
                                  aim_wobble_deg=40.0, aim_wobble_period_s=1.6)),
    ("low", "car", PilotConfig(standoff_m=25.0, height_m=3.0)),
    ("far", "car", PilotConfig(standoff_m=45.0, height_m=40.0)),
    ("pedestrian", "pedestrian", PilotConfig(standoff_m=10.0, height_m=8.0)),
    ("drone", "drone", PilotConfig(standoff_m=12.0, height_m=3.0, gimbal_rate_deg_s=90.0)),
)


def benchmark_specs(sequences: int, frames: int, seed: int, width: int = 320,
                    height: int = 240) -> list[SequenceSpec]:
    """The first ``sequences`` of the presets x variants grid (cycled with new seeds)."""
    if sequences < 1:
        raise InvalidValue(f"sequences must be >= 1, got {sequences!r}")
    from sim.presets import PRESET_NAMES

    grid = [(preset, variant) for variant in BENCHMARK_VARIANTS for preset in PRESET_NAMES]
    specs = []
    for i in range(sequences):
        preset, (variant, target, pilot) = grid[i % len(grid)]
        specs.append(preset_spec(preset, frames=frames, seed=seed + i, target=target,
                                 pilot=pilot, width=width, height=height, variant=variant,
                                 name=f"{i + 1:03d}_{preset}_{variant}"))
    return specs


def run_export(args: argparse.Namespace) -> int:
    """``adtrack export``."""
    from sim.presets import PRESET_NAMES

    root = Path(args.out)
    width, height = args.size
    if args.name in PRESET_NAMES:
        spec = preset_spec(args.name, frames=args.frames, seed=args.seed or 0,
                           target=args.target, width=width, height=height,
                           name=args.sequence_name)
    else:
        if args.target is not None:
            raise InvalidValue("--target applies to world presets only; a scenario names its "
                             "own target")
        spec = scenario_spec(args.name, frames=args.frames, seed=args.seed,
                             name=args.sequence_name)
    summary = export_sequence(spec, root, overwrite=args.overwrite)
    flags = " ".join(k for k, v in summary["attributes"].items() if v) or "none"
    print(f"wrote {root / spec.name} ({spec.frames} frames); attributes: {flags}")
    return 0


def run_benchmark(args: argparse.Namespace) -> int:
    """``adtrack export-benchmark``."""
    root = Path(args.out)
    width, height = args.size
    specs = benchmark_specs(args.sequences, args.frames, args.seed, width, height)
    counts = dict.fromkeys(UAV123_ATTRIBUTES, 0)
    summaries = []
    for sequence_spec in specs:
        summary = export_sequence(sequence_spec, root, overwrite=args.overwrite)
        summaries.append(summary)
        for name, flag in summary["attributes"].items():
            counts[name] += int(flag)
        flagged = " ".join(k for k, v in summary["attributes"].items() if v)
        print(f"{sequence_spec.name}: {flagged or '-'}", flush=True)
    (root / "benchmark.json").write_text(json.dumps(_jsonable(
        {"sequences": summaries, "attribute_counts": counts, "frames": args.frames,
         "seed": args.seed, "size": [width, height]}), indent=1) + "\n", encoding="utf-8")
    print("attribute counts: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``export`` and ``export-benchmark`` parsers."""
    export = subparsers.add_parser(
        "export", help="simulate one sequence and write it in the OTB layout",
        description="Simulate a drone following a moving target and write an OTB-layout "
        "sequence with ground truth, per-frame metadata and UAV123 attribute flags.")
    export.add_argument("name", metavar="NAME",
                        help="world preset (urban_night, dusk, moonless_rural, day; see "
                        "sim.presets) or scenario (built-in name or .yaml file)")
    export.add_argument("--frames", type=integer_between(2, EXPORT_MAX_FRAMES, "frames"),
                        default=150, help=f"frames, 2 to {EXPORT_MAX_FRAMES} (default 150; a "
                        "scenario's own duration when omitted for a scenario)")
    export.add_argument("--seed", type=integer_at_least(0), default=None,
                        help="episode and sensor seed "
                        "(default 0, or the scenario's)")
    export.add_argument("--out", required=True, metavar="DIR", help="dataset root folder")
    export.add_argument("--target", choices=("car", "pedestrian", "drone"), default=None,
                        help="target kind for a world preset (default: the preset's car)")
    export.add_argument("--size", type=image_size_within(*EXPORT_SIDE_PX), default=(320, 240),
                        metavar="WxH",
                        help="frame size, each side 16 to 4096 (default 320x240)")
    export.add_argument("--sequence-name", default=None, help="folder name of the sequence")
    export.add_argument("--overwrite", action="store_true", help="replace an existing folder")
    export.set_defaults(func=run_export)

    bench = subparsers.add_parser(
        "export-benchmark", help="write a synthetic night benchmark (OTB layout + attributes)",
        description="Simulate SEQUENCES sequences (presets x pilot/target variants) and write "
        "them under DIR with names.txt, so that the OPE toolkit scores them like any dataset.")
    bench.add_argument("--out", required=True, metavar="DIR", help="benchmark root folder")
    bench.add_argument("--sequences", type=integer_between(1, EXPORT_MAX_SEQUENCES, "sequences"),
                       default=24, help=f"number of sequences, 1 to {EXPORT_MAX_SEQUENCES} (24)")
    bench.add_argument("--frames", type=integer_between(2, EXPORT_MAX_FRAMES, "frames"),
                       default=150, help=f"frames per sequence, 2 to {EXPORT_MAX_FRAMES} (150)")
    bench.add_argument("--seed", type=integer_at_least(0), default=0,
                       help="first seed (sequence i uses seed+i)")
    bench.add_argument("--size", type=image_size_within(*EXPORT_SIDE_PX), default=(320, 240),
                       metavar="WxH",
                       help="frame size, each side 16 to 4096 (default 320x240)")
    bench.add_argument("--overwrite", action="store_true", help="replace existing sequences")
    bench.set_defaults(func=run_benchmark)
