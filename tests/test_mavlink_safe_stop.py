"""The bridge's safe end: a stop on every way a run can end (pymavlink listeners on loopback).

A stop is ``stop_count`` SET_POSITION_TARGET_LOCAL_NED with zero velocity and yaw rate
(BODY_NED, type mask 1479), optionally followed by MAV_CMD_DO_SET_MODE to an ArduCopter
mode (docs/mavlink.md, "Safe end"). Each exit path is checked on the wire: finish, an
exception in the run, SIGINT and SIGTERM to a child process running ``adtrack run``'s
code, and a stalled loop (the watchdog).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from envs.loop import PursuitLoop
from envs.mavlink import COPTER_MODES, BridgeConfig, MavlinkBridge
from scenarios.runner import RunOptions, run
from scenarios.schema import load_scenario

ROOT = Path(__file__).resolve().parents[1]
STOPS = 5  # BridgeConfig.stop_count's default


class Listener:
    """A pymavlink decoder on a UDP socket of 127.0.0.1 (the bridge's ``udpout`` peer);
    it can answer MAV_CMD_DO_SET_MODE as an autopilot (system 1, component 1) would.
    """

    def __init__(self, ack: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.url = f"udpout:127.0.0.1:{self.port}"
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.ack = ack
        self.messages: list = []  # (arrival wall time, message)
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        self.sock.settimeout(0.05)
        while not self._done.is_set():
            try:
                data, address = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            for message in self.mav.parse_buffer(data) or ():
                with self._lock:
                    self.messages.append((time.monotonic(), message))
                if self.ack is not None and message.get_type() == "COMMAND_LONG" and \
                        message.command == mavlink2.MAV_CMD_DO_SET_MODE:
                    reply = self.mav.command_ack_encode(message.command, self.ack, 0, 0,
                                                        message.get_srcSystem(),
                                                        message.get_srcComponent())
                    self.sock.sendto(reply.pack(self.mav), address)

    def of_type(self, kind: str) -> list:
        with self._lock:
            return [m for _, m in self.messages if m.get_type() == kind]

    def setpoints(self) -> list[tuple[float, float, float, float]]:
        return [(m.vx, m.vy, m.vz, m.yaw_rate)
                for m in self.of_type("SET_POSITION_TARGET_LOCAL_NED")]

    def wait(self, probe, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not probe():
            assert time.monotonic() < deadline, "the listener waited in vain"
            time.sleep(0.02)

    def close(self) -> None:
        self._done.set()
        self._thread.join(1.0)
        self.sock.close()


@pytest.fixture
def listener():
    peer = Listener()
    yield peer
    peer.close()


@pytest.fixture(scope="module")
def loop():
    with PursuitLoop(load_scenario("urban_night_car"), resolution=(160, 120)) as pursuit:
        yield pursuit


@pytest.fixture
def fresh(loop):
    loop.reset(seed=0)
    return loop


def moving(setpoint) -> bool:
    return any(abs(v) > 1e-6 for v in setpoint)


def trailing_stops(setpoints) -> int:
    """How many zero setpoints end the stream (after at least one moving one)."""
    for count, setpoint in enumerate(reversed(setpoints)):
        if moving(setpoint):
            return count
    return 0


def drive(bridge: MavlinkBridge, loop: PursuitLoop, frames: int) -> None:
    for _ in range(frames):
        bridge.on_frame(loop, loop.step())


# --------------------------------------------------------------------------- in process


def test_finish_sends_the_stop_spaced_and_counts_it(fresh, listener):
    with MavlinkBridge(BridgeConfig(url=listener.url)) as bridge:
        drive(bridge, fresh, 4)
        summary = bridge.finish()
        bridge.finish()  # a second end sends nothing more
    assert summary["safe_stop"] == {"reason": "finish", "stops_sent": STOPS,
                                    "mode_requested": None, "mode_ack": None, "stalls": 0}
    assert summary["sent"]["SET_POSITION_TARGET_LOCAL_NED"]["count"] == 4  # frames only
    listener.wait(lambda: len(listener.setpoints()) == 4 + STOPS)
    setpoints = listener.setpoints()
    assert any(moving(s) for s in setpoints[:4]) and trailing_stops(setpoints) == STOPS
    stops = listener.of_type("SET_POSITION_TARGET_LOCAL_NED")[4:]
    assert {(m.coordinate_frame, m.type_mask, m.target_system, m.target_component)
            for m in stops} == {(mavlink2.MAV_FRAME_BODY_NED, 1479, 1, 1)}
    times = [t for t, m in listener.messages if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert times[-1] - times[4] == pytest.approx((STOPS - 1) * 0.05, abs=0.08)


def test_closing_without_a_setpoint_sends_nothing(listener):
    bridge = MavlinkBridge(BridgeConfig(url=listener.url))
    bridge.close()
    time.sleep(0.1)
    assert listener.setpoints() == []
    assert bridge.summary()["safe_stop"]["reason"] == "close"
    assert bridge.summary()["safe_stop"]["stops_sent"] == 0


def test_leaving_the_block_on_an_exception_or_ctrl_c_stops(fresh):
    for error, reason in ((RuntimeError("tracker crashed"), "exception"),
                          (KeyboardInterrupt(), "SIGINT")):
        peer = Listener()
        try:
            with pytest.raises(type(error)), MavlinkBridge(BridgeConfig(url=peer.url)) as bridge:
                drive(bridge, fresh, 2)
                raise error
            peer.wait(lambda p=peer: len(p.setpoints()) == 2 + STOPS)
            assert trailing_stops(peer.setpoints()) == STOPS
            assert bridge.summary()["safe_stop"]["reason"] == reason
        finally:
            peer.close()


def test_stop_mode_is_requested_and_its_ack_recorded(fresh):
    peer = Listener(ack=mavlink2.MAV_RESULT_ACCEPTED)
    try:
        with MavlinkBridge(BridgeConfig(url=peer.url, stop_mode="BRAKE")) as bridge:
            drive(bridge, fresh, 2)
            summary = bridge.finish()
    finally:
        peer.close()
    assert summary["safe_stop"]["mode_requested"] == "BRAKE"
    assert summary["safe_stop"]["mode_ack"] == "MAV_RESULT_ACCEPTED"
    commands = peer.of_type("COMMAND_LONG")
    assert len(commands) == 1  # acknowledged at once: not repeated
    command = commands[0]
    assert (command.target_system, command.target_component) == (1, 1)
    assert command.command == mavlink2.MAV_CMD_DO_SET_MODE == 176
    assert (command.param1, command.param2) == (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                COPTER_MODES["BRAKE"]) == (1, 17)
    # The mode comes after the stop messages.
    kinds = [m.get_type() for _, m in peer.messages]
    assert kinds.index("COMMAND_LONG") > max(
        i for i, k in enumerate(kinds) if k == "SET_POSITION_TARGET_LOCAL_NED")


def test_stop_mode_without_an_ack_times_out_and_says_so(fresh, listener):
    with MavlinkBridge(BridgeConfig(url=listener.url, stop_mode="LOITER",
                                    stop_mode_timeout_s=0.6)) as bridge:
        drive(bridge, fresh, 1)
        t0 = time.monotonic()
        summary = bridge.finish()
        waited = time.monotonic() - t0
    assert summary["safe_stop"]["mode_ack"] == "NO_ACK"
    assert 0.6 <= waited < 1.5
    listener.wait(lambda: len(listener.of_type("COMMAND_LONG")) >= 3)  # re-sent every 0.25 s
    assert {m.param2 for m in listener.of_type("COMMAND_LONG")} == {COPTER_MODES["LOITER"]}


def test_a_stalled_loop_is_stopped_by_the_watchdog_and_resumes(fresh, listener):
    with MavlinkBridge(BridgeConfig(url=listener.url, stall_timeout_s=0.3)) as bridge:
        drive(bridge, fresh, 3)
        listener.wait(lambda: len(listener.setpoints()) == 3 + STOPS, timeout_s=2.0)
        assert trailing_stops(listener.setpoints()) == STOPS
        assert bridge.summary()["safe_stop"] == {"reason": None, "stops_sent": STOPS,
                                                 "mode_requested": None, "mode_ack": None,
                                                 "stalls": 1}
        time.sleep(0.5)  # one stall, one stop: the watchdog does not repeat itself
        assert len(listener.setpoints()) == 3 + STOPS
        drive(bridge, fresh, 2)  # the loop comes back: setpoints flow again
        listener.wait(lambda: len(listener.setpoints()) == 5 + STOPS)
        assert moving(listener.setpoints()[-1])
        summary = bridge.finish()
    assert summary["safe_stop"]["reason"] == "finish"
    assert summary["safe_stop"]["stops_sent"] == 2 * STOPS
    assert summary["safe_stop"]["stalls"] == 1


def test_no_watchdog_when_stall_timeout_is_none(fresh, listener):
    with MavlinkBridge(BridgeConfig(url=listener.url, stall_timeout_s=None)) as bridge:
        drive(bridge, fresh, 1)
        time.sleep(0.4)
        assert bridge.summary()["safe_stop"]["stalls"] == 0
        assert len(listener.setpoints()) == 1


@pytest.mark.parametrize("values, match", [
    ({"stop_count": 0}, "stop_count"),
    ({"stop_count": 51}, "stop_count"),
    ({"stop_interval_s": -0.1}, "stop_interval_s"),
    ({"stop_mode": "GUIDED"}, "stop_mode"),
    ({"stop_mode": "brake"}, "stop_mode"),
    ({"stop_mode_timeout_s": 0}, "stop_mode_timeout_s"),
    ({"stall_timeout_s": 0}, "stall_timeout_s"),
])
def test_bad_stop_settings_are_named(values, match):
    with pytest.raises(ValueError, match=match):
        BridgeConfig(url="udpout:127.0.0.1:14550", **values)


def test_a_stop_setting_of_the_wrong_type_is_a_type_error():
    with pytest.raises(TypeError, match=r"BridgeConfig\.stall_timeout_s must be a number in "
                                        r"\(0, inf\) or null, got 'soon' \(str\)"):
        BridgeConfig(url="udpout:127.0.0.1:14550", stall_timeout_s="soon")


class Crash:
    """A run observer that raises at a given frame (a bug anywhere in the run)."""

    name = "crash"

    def __init__(self, frame: int) -> None:
        self.frame = frame
        self.seen = 0

    def on_frame(self, loop, step, record) -> None:
        self.seen += 1
        if self.seen == self.frame:
            raise RuntimeError("crash in the run")

    def finish(self, run_dir):
        return None


def test_a_run_that_raises_stops_the_vehicle(tmp_path, listener):
    options = RunOptions(scenario="urban_night_car", duration_s=1.0, resolution=(160, 120),
                         video=False, progress=False, out=tmp_path / "run",
                         mavlink=listener.url)
    with pytest.raises(RuntimeError, match="crash in the run"):
        run(options, observers=[Crash(frame=4)])
    # The crash observer runs before the bridge: 3 frames reached it, then the stop.
    listener.wait(lambda: len(listener.setpoints()) == 3 + STOPS)
    assert trailing_stops(listener.setpoints()) == STOPS


# --------------------------------------------------------------------------- signals

CHILD = """
import signal, sys
# The suite may run with SIGINT ignored (inherited); a child that is to be interrupted
# needs Python's own SIGINT handler back.
signal.signal(signal.SIGINT, signal.default_int_handler)
from scenarios.runner import RunOptions, run
run(RunOptions(scenario="urban_night_car", duration_s=60.0, resolution=(160, 120),
               video=False, progress=False, out=sys.argv[2],
               mavlink="udpout:127.0.0.1:" + sys.argv[1], realtime=True))
"""


@pytest.mark.parametrize("signum, reason, returncode", [
    (signal.SIGINT, "SIGINT", -signal.SIGINT),  # KeyboardInterrupt: Python re-kills itself
    (signal.SIGTERM, "SIGTERM", 128 + signal.SIGTERM),  # SystemExit(143) from the bridge
])
def test_a_signalled_run_stops_the_vehicle(tmp_path, listener, signum, reason, returncode):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(listener.port),
                              str(tmp_path / "run")], cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        listener.wait(lambda: len(listener.setpoints()) >= 5, timeout_s=60.0)
        child.send_signal(signum)
        _, stderr = child.communicate(timeout=10.0)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == returncode, stderr.decode()[-2000:]
    assert f"MAVLink safe stop ({reason}): {STOPS} zero-velocity setpoints sent" in \
        stderr.decode()
    listener.wait(lambda: trailing_stops(listener.setpoints()) == STOPS)
    assert not (tmp_path / "run").exists(), "an interrupted run leaves no run directory"
