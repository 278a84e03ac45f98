r"""ADTrack against two C++ peers in one run: dlib's correlation tracker and OpenCV's CSRT.

Prints, per tracker, the frames per second of the tracking loop (``init`` +
``update`` calls only, frames decoded beforehand) as thread CPU time on one
thread, over the first ``--frames`` frames of each shared sequence, and the
ratios of ADTrack's FPS to each peer's.  Run from the project venv::

    python benchmarks/bench_tracker_peers.py [--preset adtrack] [--frames 150]

The peers run in a **side venv used only by this benchmark** (never add them to
the project's dependencies), in a subprocess of this script on the same
sequences and frames: it decodes the same JPEG files with OpenCV (the
subprocess checks that its RGB frames hash to the same values as the
project's).  Create the side venv once (the script does this itself when
``--peers-venv`` does not exist)::

    python3 -m venv /tmp/peers-venv
    /tmp/peers-venv/bin/pip install dlib-bin==20.0.1.post1 \
        opencv-contrib-python-headless==5.1.0.95 numpy

``dlib-bin`` is the prebuilt wheel of dlib (``dlib.correlation_tracker``);
``opencv-contrib-python-headless`` provides ``cv2.TrackerCSRT``.  Both run
with one thread (``OMP_NUM_THREADS=1`` etc., ``cv2.setNumThreads(1)``).  Each
tracker first tracks a few frames untimed (numba's compiled kernels are
loaded from their cache then), so no one-off cost enters the timed loop.  On a
shared machine compare the ratios within one run, not FPS across runs.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

SEQUENCES = Path(__file__).resolve().parents[2] / "shared" / "data" / "sequences"
PEERS_VENV = Path("/tmp/peers-venv")
PEER_REQUIREMENTS = ("dlib-bin==20.0.1.post1", "opencv-contrib-python-headless==5.1.0.95", "numpy")
PEERS = ("dlib", "csrt")
WARMUP_FRAMES = 10


def load_sequences(root: Path, frames: int) -> list[tuple[str, list[np.ndarray], np.ndarray]]:
    """``(name, RGB (H, W, 3) uint8 frames, first box (x, y, w, h) 0-based)`` per sequence.

    Decodes with OpenCV as ``adtrack.eval.datasets.read_frame`` does (BGR to RGB);
    the ground truth is OTB's 1-based ``x,y,w,h`` made 0-based.  Needs only numpy
    and cv2, so that it runs in the side venv too.
    """
    data = []
    for seq_dir in sorted(p.parent for p in root.glob("*/*/groundtruth_rect.txt")):
        paths = sorted((seq_dir / "img").glob("*.jpg"))[:frames]
        images = [cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                  for p in paths]
        first = (seq_dir / "groundtruth_rect.txt").read_text().splitlines()[0]
        box = np.array([float(v) for v in first.replace(",", " ").split()[:4]])
        box[:2] -= 1.0
        data.append((seq_dir.name, images, box))
    return data


def frames_digest(images: list[np.ndarray]) -> str:
    """SHA-1 of the frames' bytes (to check both processes track the same pixels)."""
    digest = hashlib.sha1()
    for image in images:
        digest.update(np.ascontiguousarray(image).data)
    return digest.hexdigest()


def make_peer(name: str):
    """``(init(frame, box), update(frame))`` callables of a peer; frames are RGB uint8."""
    if name == "dlib":
        import dlib

        tracker = dlib.correlation_tracker()

        def init(frame: np.ndarray, box: np.ndarray) -> None:
            x, y, w, h = box
            tracker.start_track(frame, dlib.drectangle(x, y, x + w, y + h))

        return init, tracker.update
    tracker = cv2.TrackerCSRT.create()

    def init_csrt(frame: np.ndarray, box: np.ndarray) -> None:
        tracker.init(frame[:, :, ::-1].copy(), tuple(int(np.rint(v)) for v in box))

    def update_csrt(frame: np.ndarray) -> None:
        tracker.update(frame[:, :, ::-1].copy())

    return init_csrt, update_csrt


def time_loop(make, data) -> tuple[int, float]:
    """Frames and thread CPU seconds of tracking every sequence with a fresh ``make()``.

    ``make()`` returns ``(init, update)``; a warm-up run over the first frames of the
    first sequence is not timed.  The BGR copies CSRT needs are inside the timed loop.
    """
    init, update = make()
    _, images, box = data[0]
    init(images[0], box)
    for frame in images[1:WARMUP_FRAMES]:
        update(frame)
    frames, seconds = 0, 0.0
    for _, images, box in data:
        init, update = make()
        start = time.thread_time()
        init(images[0], box)
        for frame in images[1:]:
            update(frame)
        seconds += time.thread_time() - start
        frames += len(images)
    return frames, seconds


def peer_main(args: argparse.Namespace) -> None:
    """Side-venv mode: time the peers and print one JSON line per tracker."""
    cv2.setNumThreads(1)
    data = load_sequences(args.sequences, args.frames)
    digests = {name: frames_digest(images) for name, images, _ in data}
    for peer in PEERS:
        frames, seconds = time_loop(lambda peer=peer: make_peer(peer), data)
        print(json.dumps({"tracker": peer, "frames": frames, "seconds": seconds,
                          "digests": digests}), flush=True)


def ensure_peers_venv(venv: Path) -> Path:
    """The side venv's python, creating the venv with the peers when it is missing."""
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"creating the peers' side venv at {venv} ...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *PEER_REQUIREMENTS],
                       check=True)
    return python


def run_peers(python: Path, args: argparse.Namespace) -> list[dict]:
    """Run this script in peer mode with the side venv's python; its JSON results."""
    command = [str(python), str(Path(__file__).resolve()), "--peer-mode",
               "--frames", str(args.frames), "--sequences", str(args.sequences)]
    result = subprocess.run(command, check=True, capture_output=True, text=True)
    return [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]


def adtrack_loop(preset: str, data) -> tuple[int, float]:
    """Frames and thread CPU seconds of the ADTrack ``preset`` over ``data``."""
    import adtrack

    def make():
        tracker = adtrack.create(preset)
        return tracker.init, tracker.update

    return time_loop(make, data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="adtrack")
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence")
    parser.add_argument("--sequences", type=Path, default=SEQUENCES)
    parser.add_argument("--peers-venv", type=Path, default=PEERS_VENV,
                        help="side venv with dlib-bin and opencv-contrib (created if missing)")
    parser.add_argument("--peer-mode", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if not args.sequences.is_dir():
        raise SystemExit(f"no sequences at {args.sequences} (the shared test data)")
    if args.peer_mode:
        peer_main(args)
        return
    cv2.setNumThreads(1)
    python = ensure_peers_venv(args.peers_venv)
    data = load_sequences(args.sequences, args.frames)
    digests = {name: frames_digest(images) for name, images, _ in data}
    results = {}
    frames, seconds = adtrack_loop(args.preset, data)
    results[args.preset] = frames / seconds
    for peer in run_peers(python, args):
        if peer["digests"] != digests:
            raise SystemExit(f"{peer['tracker']} decoded different frames than the project")
        results[peer["tracker"]] = peer["frames"] / peer["seconds"]
    print(f"{len(data)} sequences, up to {args.frames} frames each, thread CPU time, one thread")
    print(f"{'tracker':16s} {'FPS':>8s} {'ms/frame':>9s}")
    for name, fps in results.items():
        print(f"{name:16s} {fps:8.1f} {1e3 / fps:9.2f}")
    ours = results[args.preset]
    print(f"{args.preset} / dlib: {ours / results['dlib']:.2f}x (goal >= 0.9x)")
    print(f"{args.preset} / CSRT: {ours / results['csrt']:.2f}x (goal >= 4x)")


if __name__ == "__main__":
    main()
