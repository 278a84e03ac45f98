"""The pictures of the README and docs, made by the project's own commands.

``python -m scenarios.doc_images [--out docs/img] [--quick] [--only PIECE ...]``
writes, from simulated data only (no third-party frames):

``pursuit_frame.png``
    One frame of the default night pursuit video (``adtrack run``: scenario
    ``urban_night_car``, tracker ``adtrack``, ``ibvs`` controller, seed 0), its last
    frame, composed with its HUD by :func:`envs.hud.compose` from the values
    the video gets (:func:`envs.hud.overlay_of`).
``ope_precision.png``, ``ope_success.png``
    The OPE plots of ``adtrack bench`` (trackers ``adtrack`` and ``bacf``) on a
    small synthetic benchmark written by ``adtrack export-benchmark`` (its night and
    dusk sequences; the day ones are left out).
``sweep_lock_vs_light.png``
    ``plots/vs_light_level.png`` of a small ``adtrack sweep`` (2 scenarios x 2 seeds x
    2 trackers, 160x120, 4 s): lock fraction and DP against the light level.

Every seed is fixed, so the pictures change only when the project's code does (and
in the HUD's frames-per-second figure, which is measured). Each PNG is written with
compression level 9 and kept under :data:`MAX_BYTES` (:func:`write_png`).
``--quick`` makes each piece smaller (seconds instead of minutes, for tests);
``--only`` makes only some pieces. The work folders (runs, benchmark, results)
go to a temporary folder that is removed at the end.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from adtrack.errors import InvalidValue
from scenarios import DEFAULT_SCENARIO

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop
    from scenarios.records import FrameRecord

#: Default output folder (relative to the working directory: run from the checkout).
OUT_DIR = Path("docs/img")
#: Largest PNG written, bytes.
MAX_BYTES = 150_000
#: The pictures each piece writes.
PIECES: dict[str, tuple[str, ...]] = {
    "pursuit": ("pursuit_frame.png",),
    "ope": ("ope_precision.png", "ope_success.png"),
    "sweep": ("sweep_lock_vs_light.png",),
}


@dataclass(frozen=True)
class Settings:
    """Sizes of the three pieces.

    Attributes
    ----------
    pursuit_resolution : (int, int) or None
        Camera ``(width, height)`` of the pursuit run, pixels (None: the scenario's).
    pursuit_duration_s : float
        Simulated seconds of the pursuit run; its last frame is the picture.
    bench_sequences, bench_frames : int
        Sequences and frames per sequence of ``adtrack export-benchmark``.
    bench_size : (int, int)
        Their frame ``(width, height)``, pixels.
    bench_workers : int
        ``adtrack bench --workers`` (0: in the bench process).
    sweep_seeds : str
        ``adtrack sweep --seeds``.
    sweep_resolution : (int, int)
        ``adtrack sweep --resolution``.
    sweep_duration_s : float
        ``adtrack sweep --duration``.
    sweep_workers : int
        ``adtrack sweep --workers`` (1: in the sweep process).
    """

    pursuit_resolution: tuple[int, int] | None
    pursuit_duration_s: float
    bench_sequences: int
    bench_frames: int
    bench_size: tuple[int, int]
    bench_workers: int
    sweep_seeds: str
    sweep_resolution: tuple[int, int]
    sweep_duration_s: float
    sweep_workers: int


#: What the committed pictures are made with (about 2-3 minutes on 2 cores).
FULL = Settings(pursuit_resolution=None, pursuit_duration_s=4.0, bench_sequences=8,
                bench_frames=50, bench_size=(320, 240), bench_workers=2, sweep_seeds="0-1",
                sweep_resolution=(160, 120), sweep_duration_s=4.0, sweep_workers=2)
#: ``--quick``: the same pictures from much smaller runs.
QUICK = Settings(pursuit_resolution=(160, 120), pursuit_duration_s=0.6, bench_sequences=4,
                 bench_frames=10, bench_size=(96, 72), bench_workers=0, sweep_seeds="0",
                 sweep_resolution=(96, 72), sweep_duration_s=0.6, sweep_workers=1)
#: Trackers of the OPE plots and of the sweep.
TRACKERS = ("adtrack", "bacf")
#: Benchmark sequences benched (``adtrack bench --sequences``): all but the day ones.
NIGHT_SEQUENCES = "*_urban_night_*,*_dusk_*,*_moonless_rural_*"
#: Seed of the benchmark's first sequence.
BENCH_SEED = 0
#: Scenarios of the sweep: the default chase, and the same street from far away and high
#: up (darker frames, a box of a few pixels at 160x120: the trackers lose it at times).
SWEEP_SCENARIOS = ("urban_night_car", "far_low_res")
#: Bits per channel tried, in order, before :func:`write_png` downscales.
PNG_BITS = (8, 7, 6)


def write_png(path: Path, image_bgr: np.ndarray, max_bytes: int = MAX_BYTES) -> int:
    """Write ``image_bgr`` (``(H, W, 3)`` uint8 BGR) as a PNG of at most ``max_bytes``.

    PNG compression level 9. A file that would be larger keeps fewer bits per channel
    (:data:`PNG_BITS`: the low bits of a night frame are mostly sensor noise, which
    PNG cannot compress; 6 bits look the same), each value moved to the middle of its
    step; if 6 bits are still too large, the image is downscaled (area
    interpolation) by the square root of the excess, and a tenth more, until it fits.
    Returns the file's size in bytes.
    """
    image = np.asarray(image_bgr)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InvalidValue(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    while True:
        for bits in PNG_BITS:
            drop = 8 - bits
            coarse = image if drop == 0 else (image >> drop << drop) + (1 << (drop - 1))
            ok, data = cv2.imencode(".png", coarse, [cv2.IMWRITE_PNG_COMPRESSION, 9])
            if not ok:
                raise OSError(f"cannot encode {path} as PNG")
            if data.size <= max_bytes:
                break
        if data.size <= max_bytes or min(image.shape[:2]) < 64:
            break
        factor = 0.9 * (max_bytes / data.size) ** 0.5
        image = cv2.resize(image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.tobytes())
    return int(data.size)


def _copy_png(source: Path, destination: Path) -> int:
    """Re-encode the PNG ``source`` into ``destination`` with :func:`write_png`."""
    image = cv2.imread(str(source), cv2.IMREAD_COLOR)
    if image is None:
        raise OSError(f"{source} is not a readable image")
    return write_png(destination, image)


def _adtrack(*args: str) -> None:
    """Run ``adtrack ARGS`` (this interpreter's) and fail on a non-zero exit."""
    command = [sys.executable, "-m", "scenarios.cli", *args]
    print("$ adtrack " + " ".join(args), flush=True)
    done = subprocess.run(command, stdout=subprocess.DEVNULL, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"adtrack {' '.join(args)} exited with {done.returncode}")


def _size(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


class FrameKeeper:
    """A run observer (:class:`scenarios.runner.RunObserver`) that composes one frame.

    Parameters
    ----------
    frame : int
        Index of the frame to keep (0-based).
    title : str
        The video's top-left HUD text.

    Attributes
    ----------
    image : (H, W, 3) uint8 BGR or None
        The composed frame, exactly as :class:`scenarios.video.RunVideo` composes it,
        once the frame has been seen.
    """

    name = "doc_frame"

    def __init__(self, frame: int, title: str) -> None:
        self.frame = frame
        self.title = title
        self.image: np.ndarray | None = None
        self._seen = 0
        self._start: float | None = None

    def on_frame(self, loop: PursuitLoop, step: LoopStep, record: FrameRecord) -> None:
        """Keep the composed HUD picture of the chosen frame."""
        from envs.hud import compose, overlay_of

        # frames per wall second after the first frame (world building and the
        # tracker's initialisation not counted), as the video's HUD counts loop time only
        now = time.perf_counter()
        if self._start is None:
            self._start = now
        self._seen += 1
        if record.frame != self.frame:
            return
        fps = (self._seen - 1) / (now - self._start) if self._seen > 1 else float("nan")
        response = None if step.track is None else getattr(step.track, "response", None)
        self.image = compose(step.image, overlay_of(record, fps), response, self.title)

    def finish(self, run_dir: Path) -> dict[str, Any] | None:
        """Nothing goes into the run's metrics."""
        return None


def pursuit_frame(out: Path, work: Path, settings: Settings) -> list[Path]:
    """Run the default pursuit (no video file) and write its last composed frame."""
    from scenarios.runner import RunOptions, configured_scenario, run

    options = RunOptions(scenario=DEFAULT_SCENARIO, seed=0, out=work / "run", video=False,
                         resolution=settings.pursuit_resolution,
                         duration_s=settings.pursuit_duration_s, progress=False)
    scenario = configured_scenario(options)
    # the title RunVideo gets from scenarios.runner.run
    title = f"{scenario.name}  {scenario.tracker.preset}  {options.controller}  " \
            f"seed {scenario.seed}"
    keeper = FrameKeeper(scenario.frames - 1, title)
    print(f"$ adtrack run {DEFAULT_SCENARIO} --seed 0 --duration {settings.pursuit_duration_s:g}"
          + ("" if settings.pursuit_resolution is None
             else f" --resolution {_size(settings.pursuit_resolution)}"), flush=True)
    run(options, observers=[keeper])
    if keeper.image is None:
        raise RuntimeError(f"the run ended before frame {keeper.frame}")
    path = out / PIECES["pursuit"][0]
    write_png(path, keeper.image)
    return [path]


def ope_plots(out: Path, work: Path, settings: Settings) -> list[Path]:
    """Export a small synthetic benchmark, bench two trackers on it, copy the two plots."""
    dataset, results = work / "benchmark", work / "bench"
    _adtrack("export-benchmark", "--out", str(dataset),
             "--sequences", str(settings.bench_sequences),
             "--frames", str(settings.bench_frames), "--seed", str(BENCH_SEED),
             "--size", _size(settings.bench_size))
    _adtrack("bench", str(dataset), "--trackers", ",".join(TRACKERS),
             "--sequences", NIGHT_SEQUENCES, "--workers", str(settings.bench_workers),
             "--title", "synthetic night", "--no-progress", "--out", str(results))
    paths = []
    for plot, name in zip(("precision.png", "success.png"), PIECES["ope"], strict=True):
        _copy_png(results / plot, out / name)
        paths.append(out / name)
    return paths


def sweep_plot(out: Path, work: Path, settings: Settings) -> list[Path]:
    """Run a small sweep and copy its plot against the light level."""
    results = work / "sweep"
    _adtrack("sweep", *SWEEP_SCENARIOS, "--trackers", ",".join(TRACKERS),
             "--seeds", settings.sweep_seeds, "--resolution", _size(settings.sweep_resolution),
             "--duration", f"{settings.sweep_duration_s:g}",
             "--workers", str(settings.sweep_workers), "--quiet", "--out", str(results))
    path = out / PIECES["sweep"][0]
    _copy_png(results / "plots" / "vs_light_level.png", path)
    return [path]


#: The function of each piece.
MAKERS = {"pursuit": pursuit_frame, "ope": ope_plots, "sweep": sweep_plot}


def make(out: Path, settings: Settings, pieces: Sequence[str] = tuple(PIECES)) -> list[Path]:
    """Make ``pieces`` (keys of :data:`PIECES`) into ``out``; return the PNGs written."""
    unknown = sorted(set(pieces) - set(PIECES))
    if unknown:
        raise InvalidValue(f"unknown pieces {unknown}; choose from {list(PIECES)}")
    written: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="adtrack-doc-images-") as tmp:
        for piece in pieces:
            written += MAKERS[piece](Path(out), Path(tmp) / piece, settings)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Make the pictures (``python -m scenarios.doc_images``); return the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m scenarios.doc_images",
        description="Make the README's and docs' pictures (docs/img/*.png) with the "
        "project's own commands, from simulated data.")
    parser.add_argument("--out", type=Path, default=OUT_DIR,
                        help=f"output folder (default {OUT_DIR})")
    parser.add_argument("--quick", action="store_true",
                        help="much smaller runs (seconds; for tests, not for the docs)")
    parser.add_argument("--only", nargs="+", choices=tuple(PIECES), default=tuple(PIECES),
                        metavar="PIECE", help=f"make only these: {', '.join(PIECES)}")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    written = make(args.out, QUICK if args.quick else FULL, args.only)
    for path in written:
        print(f"{path}  {path.stat().st_size / 1000:.0f} kB")
    print(f"{len(written)} pictures in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
