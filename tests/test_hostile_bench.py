"""``adtrack bench`` under Ctrl-C and kill -9: it stops promptly and leaves no worker behind.

Each test runs the bench in a child process of its own session (so a signal to the
process group reaches the bench and its workers, as a terminal's Ctrl-C does), with the
default SIGINT disposition set in the child (pytest may run with SIGINT ignored, e.g.
under ``nohup``), on a small synthetic dataset and a deliberately slow tracker.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_eval_fixtures import moving_square, write_otb_sequence

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

TESTS = Path(__file__).resolve().parent
SEQUENCES = tuple(f"s{i}" for i in range(8))


class SlowTracker:
    """Repeats the first box, 0.15 s per frame (a job of 6 frames takes about 1 s)."""

    def init(self, frame, box):
        self.box = tuple(box)
        time.sleep(0.15)

    def update(self, frame):
        time.sleep(0.15)
        return self


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_bench(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    for k, name in enumerate(SEQUENCES):
        frames, gt = moving_square(6, seed=k)
        write_otb_sequence(tmp_path / "data", name, frames, gt)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "scenarios.cli", "bench", str(tmp_path / "data"), "--trackers",
         "test_hostile_bench:SlowTracker", "--workers", "2", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True, preexec_fn=_default_sigint,
    )  # fmt: skip
    return proc, out / "results" / "test_hostile_bench_SlowTracker"


def _results(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.txt") if not p.stem.endswith("_time"))


def _wait_for_first_result(proc: subprocess.Popen, folder: Path, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not _results(folder):
        if proc.poll() is not None:
            pytest.fail(f"bench ended early ({proc.returncode}): {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("no result file appeared")
        time.sleep(0.02)


def _children(pid: int) -> set[int]:
    """Live processes whose parent is ``pid`` (from /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_gone(pids: set[int], timeout: float) -> set[int]:
    deadline = time.monotonic() + timeout
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return {p for p in pids if _alive(p)}


def test_ctrl_c_stops_the_bench_keeping_finished_results(tmp_path):
    proc, folder = _start_bench(tmp_path)
    try:
        _wait_for_first_result(proc, folder)
        workers = _children(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        start = time.monotonic()
        _, err = proc.communicate(timeout=10)
        elapsed = time.monotonic() - start
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert elapsed < 3.0
    assert "Traceback" not in err
    assert "interrupted" in err and "results kept in" in err
    kept = _results(folder)
    assert 1 <= len(kept) < len(SEQUENCES)
    for path in kept:  # finished results are complete
        assert len(path.read_text().splitlines()) == 6
        assert f"done: test_hostile_bench:SlowTracker on {path.stem}" in err
    assert not _wait_gone(workers, 3.0)
    time.sleep(1.0)
    assert _results(folder) == kept  # nothing was started after Ctrl-C


def test_kill_9_of_the_bench_leaves_no_worker(tmp_path):
    proc, folder = _start_bench(tmp_path)
    workers: set[int] = set()
    try:
        _wait_for_first_result(proc, folder)
        workers = _children(proc.pid)
        assert workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)
        left = _wait_gone(workers, 3.0)
        counted = len(_results(folder))
        time.sleep(1.5)
        assert not left, f"workers {left} outlived the bench"
        assert len(_results(folder)) == counted
    finally:
        for pid in workers:  # without the fix they compute on (and hold the pipes open)
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
