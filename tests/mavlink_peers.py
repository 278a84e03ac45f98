"""Real MAVLink peers for the bridge's tests: MAVSDK (autopilot or ground station), MAVProxy.

Every peer listens on a free UDP port of 127.0.0.1, is bounded in time (each wait has a
timeout and names what it waited for) and is shut down when its ``with`` block ends,
also on a failure. MAVSDK comes from PyPI ``mavsdk`` (>= 4: the C++ library through
ctypes, no ``mavsdk_server``); MAVProxy from PyPI ``MAVProxy``, run as a subprocess
(``python -m MAVProxy.mavproxy``). Tests skip, naming the missing package, only when a
peer is not installed; CI installs both (``requirements-peers.txt``).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest

# Importing the bridge sets MAVLINK20=1 and switches pymavlink.mavutil to MAVLink 2, so every
# connection the tests open starts in MAVLink 2 (one that switches on its first MAVLink 2
# frame instead gets a new parser and loses its signing setup).
import envs.mavlink  # noqa: F401

#: Upper bound of every wait for a peer, seconds.
PEER_TIMEOUT_S = 15.0

T = TypeVar("T")


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(probe: Callable[[], T | None], what: str, timeout_s: float = PEER_TIMEOUT_S) -> T:
    """Poll ``probe`` every 20 ms until it returns something truthy; fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = probe()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.02)


def stop_process(process: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """Terminate ``process``; kill it if it has not exited after ``timeout_s``."""
    process.terminate()
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=timeout_s)


def require_mavsdk() -> Any:
    """The ``mavsdk`` module (>= 4), or skip naming the missing package."""
    mavsdk = pytest.importorskip(
        "mavsdk", reason="MAVSDK peer tests need PyPI 'mavsdk' (pip install -e '.[test]')")
    if not hasattr(mavsdk, "Mavsdk"):
        pytest.skip(f"mavsdk {getattr(mavsdk, '__version__', '?')} is the gRPC wrapper; "
                    "the peer tests need mavsdk >= 4 (the C++ library through ctypes)")
    return mavsdk


def require_mavproxy() -> None:
    """Skip unless MAVProxy is importable (installed with --no-deps, see the README)."""
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.skip("MAVProxy peer tests need PyPI 'MAVProxy' and 'pyserial' "
                    "(pip install --no-deps -r requirements-peers.txt)")


# ----------------------------------------------------------------------------- MAVSDK


@dataclass(frozen=True)
class Decoded:
    """One message as MAVSDK's own decoder (libmav) delivered it.

    ``fields`` is MAVSDK's JSON of the payload: names as in the MAVLink XML, NaN
    floats as None (JSON has no NaN).
    """

    name: str
    system_id: int
    component_id: int
    fields: dict[str, Any]

    def value(self, field: str) -> float:
        """A float field, with MAVSDK's null turned back into NaN."""
        raw = self.fields[field]
        return math.nan if raw is None else float(raw)


class MavsdkPeer:
    """A MAVSDK instance listening on ``udpin://127.0.0.1:port`` that records what it decodes.

    Parameters
    ----------
    configuration : callable
        Makes the ``mavsdk.Configuration`` (called inside ``__enter__``), e.g.
        ``lambda m: m.Configuration.create_manual(1, 1, True)`` for an autopilot with
        system id 1, component 1 that sends its own heartbeats.
    port : int
        UDP port to listen on.

    Every message reaching the instance is recorded (its MavlinkDirectServer
    plugin, subscribed to all message names) in arrival order.
    """

    def __init__(self, configuration: Callable[[Any], Any], port: int) -> None:
        self.mavsdk = require_mavsdk()
        self.port = port
        self._configuration = configuration
        self._lock = threading.Lock()
        self._received: list[Decoded] = []
        self.instance: Any = None

    def __enter__(self) -> MavsdkPeer:
        from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer

        self.instance = self.mavsdk.Mavsdk(self._configuration(self.mavsdk))
        try:
            result = self.instance.add_any_connection(f"udpin://127.0.0.1:{self.port}")
            assert result == self.mavsdk.ConnectionResult.SUCCESS, \
                f"MAVSDK could not listen on udp port {self.port}: {result!r}"
            self._direct = MavlinkDirectServer(self.instance.server_component())
            self._direct.subscribe_message("", self._record)
        except BaseException:
            self.instance.destroy()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.instance.destroy()

    def _record(self, message: Any, _user_data: Any) -> None:
        decoded = Decoded(message.message_name, message.system_id, message.component_id,
                          json.loads(message.fields_json))
        with self._lock:
            self._received.append(decoded)

    def messages(self, name: str | None = None) -> list[Decoded]:
        """The decoded messages so far (of one message name), in arrival order."""
        with self._lock:
            return [m for m in self._received if name is None or m.name == name]

    def wait_messages(self, name: str, count: int,
                      timeout_s: float = PEER_TIMEOUT_S) -> list[Decoded]:
        """Wait until ``count`` messages ``name`` arrived; return all of them."""
        return wait_for(lambda: (found := self.messages(name)) and len(found) >= count
                        and found, f"{count} {name} at MAVSDK", timeout_s)

    def camera_system(self, timeout_s: float = PEER_TIMEOUT_S) -> Any:
        """The first discovered system that has a camera component."""
        return wait_for(lambda: next((s for s in self.instance.get_systems()
                                      if s.has_camera()), None),
                        "a system with a camera component", timeout_s)


def mavsdk_autopilot(port: int) -> MavsdkPeer:
    """MAVSDK as the vehicle's autopilot: system 1, component 1, sending heartbeats."""
    return MavsdkPeer(lambda m: m.Configuration.create_manual(1, 1, True), port)


def mavsdk_ground_station(port: int) -> MavsdkPeer:
    """MAVSDK as a ground station (its own system and component ids)."""
    return MavsdkPeer(
        lambda m: m.Configuration.create_with_component_type(m.ComponentType.GROUND_STATION),
        port)


# ----------------------------------------------------------------------------- MAVProxy


class MavproxyRouter:
    """MAVProxy routing a master link to output links, logging the master's ``.tlog``.

    Parameters
    ----------
    master_port : int
        MAVProxy listens there (``--master=udpin:127.0.0.1:PORT``; the bridge sends there).
    output_ports : sequence of int
        MAVProxy forwards to each (``--out=udpout:127.0.0.1:PORT``), and what comes back
        from there goes to the master.
    tlog : Path
        Telemetry log MAVProxy writes (timestamped raw packets of the master link),
        flushed as it goes.
    commands : sequence of str
        MAVProxy commands run at start (``--cmd``), e.g. ``"signing key PASSPHRASE"``.
    ready : str or None
        Text MAVProxy prints once ``commands`` took effect (e.g. ``"Setup signing key"``);
        entering the ``with`` block waits for it.
    source : (int, int)
        MAVProxy's own system and component ids (its defaults 255, 230). Frames it signs
        on behalf of an output (``mavfwd_signing``) are re-packed with these ids, so the
        replies go to them.

    :attr:`output` is what MAVProxy printed so far.
    """

    def __init__(self, master_port: int, output_ports: Sequence[int], tlog: Path,
                 commands: Sequence[str] = (), ready: str | None = None,
                 source: tuple[int, int] = (255, 230)) -> None:
        require_mavproxy()
        self.tlog = Path(tlog)
        self.ready = ready
        self.argv = [sys.executable, "-m", "MAVProxy.mavproxy",
                     f"--master=udpin:127.0.0.1:{master_port}",
                     *(f"--out=udpout:127.0.0.1:{port}" for port in output_ports),
                     f"--logfile={self.tlog}", f"--state-basedir={self.tlog.parent}",
                     f"--source-system={source[0]}", f"--source-component={source[1]}",
                     "--non-interactive", "--nowait", "--mav20", "--default-modules=signing",
                     f"--cmd={'; '.join(['set flushlogs 1', *commands])}"]
        self._lines: list[str] = []
        self._process: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def _started(self, process: subprocess.Popen[str]) -> bool:
        # MAVProxy opens its telemetry log after binding the master port.
        output = self.output
        return process.poll() is not None or (
            "Telemetry log:" in output and (self.ready is None or self.ready in output))

    def __enter__(self) -> MavproxyRouter:
        # MAVProxy keeps state in ~; its prints are read as they come.
        env = {**os.environ, "HOME": str(self.tlog.parent), "PYTHONUNBUFFERED": "1"}
        process = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, cwd=self.tlog.parent,
                                   env=env)
        self._process = process
        assert process.stdout is not None
        self._reader = threading.Thread(target=self._lines.extend, args=(process.stdout,),
                                        daemon=True)
        self._reader.start()
        try:
            wait_for(lambda: self._started(process),
                     f"MAVProxy to listen, open its log and print {self.ready!r}")
            if process.poll() is not None:
                raise AssertionError(f"MAVProxy exited at start:\n{self.output}")
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        stop_process(process)
        if self._reader is not None:
            self._reader.join(timeout=5)


def read_tlog(path: Path, key: bytes | None = None) -> list[Any]:
    """Every message of a ``.tlog`` (pymavlink's log reader), in order.

    With a signing ``key`` only the frames whose signature verifies are returned.
    """
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    if key is not None:
        log.setup_signing(key, sign_outgoing=False)
    try:
        messages = []
        while (message := log.recv_match()) is not None:
            if message.get_type() != "BAD_DATA":
                messages.append(message)
        return messages
    finally:
        log.close()


# ----------------------------------------------------------------------------- runs


class RecordKeeper:
    """A run observer keeping every frame's record (``scenarios.records.FrameRecord``)."""

    name = "record_keeper"

    def __init__(self) -> None:
        self.records: list[Any] = []
        self.walls: list[float] = []  # time.monotonic() of each record

    def on_frame(self, loop: Any, step: Any, record: Any) -> None:
        self.records.append(record)
        self.walls.append(time.monotonic())

    def finish(self, run_dir: Path) -> None:
        return None


class BackgroundRun:
    """``scenarios.runner.run(options)`` in a thread, for a peer that talks to it meanwhile.

    The run's frame records grow in :attr:`keeper` as it goes; leaving the ``with``
    block waits for the run's end (at most ``timeout_s``) and re-raises its error.
    :attr:`result` is the ``RunResult`` afterwards.
    """

    def __init__(self, options: Any, timeout_s: float = 120.0) -> None:
        self.options = options
        self.timeout_s = timeout_s
        self.keeper = RecordKeeper()
        self.result: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="adtrack-run", daemon=True)

    def _run(self) -> None:
        from scenarios.runner import run

        try:
            self.result = run(self.options, observers=[self.keeper])
        except BaseException as error:  # handed to the test thread in __exit__
            self._error = error

    def frames(self) -> int:
        """Frames made so far."""
        return len(self.keeper.records)

    @property
    def running(self) -> bool:
        """Whether the run has not ended yet."""
        return self._thread.is_alive()

    def wait_frames(self, count: int, timeout_s: float = PEER_TIMEOUT_S) -> None:
        """Wait until ``count`` frames are made (failing early if the run ended)."""
        wait_for(lambda: self.frames() >= count or not self._thread.is_alive(),
                 f"frame {count} of the run", timeout_s)
        assert self.frames() >= count, f"the run ended after {self.frames()} frames " \
                                       f"(waiting for {count}); error: {self._error!r}"

    def __enter__(self) -> BackgroundRun:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._thread.join(self.timeout_s)
        if self._thread.is_alive():
            raise AssertionError(f"the run did not end within {self.timeout_s:.0f} s")
        if self._error is not None and exc[0] is None:
            raise self._error


# ----------------------------------------------------------------------------- ArduCopter SITL

#: ArduCopter's GUIDED and BRAKE custom modes (ArduCopter ``mode.h``).
COPTER_GUIDED, COPTER_BRAKE = 4, 17
#: Wall seconds between arming attempts (each one is answered, and logged, by the copter).
ARM_RETRY_S = 2.0
#: Wall seconds between re-sends of a mode change or a parameter while unconfirmed.
RESEND_S = 1.0
#: SYS_STATUS sensor bit MAV_SYS_STATUS_PREARM_CHECK: healthy once the pre-arm checks pass.
PREARM_CHECK = 0x10000000
#: EKF_STATUS_REPORT flags a GPS take-off needs: attitude, horizontal velocity, absolute
#: horizontal position (EKF_ATTITUDE | EKF_VELOCITY_HORIZ | EKF_POS_HORIZ_ABS).
EKF_READY = 1 | 2 | 16
#: Copter defaults relative to an ArduPilot checkout (``--defaults`` of sim_vehicle.py).
COPTER_DEFAULTS = Path("Tools/autotest/default_params/copter.parm")


def tcp_port_free(port: int) -> bool:
    """Whether TCP ``port`` of 127.0.0.1 can be bound now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def copter_defaults(binary: str) -> Path | None:
    """The copter parameter defaults for SITL ``binary``: ``$ARDUCOPTER_DEFAULTS`` if set,
    else ``Tools/autotest/default_params/copter.parm`` of the ArduPilot checkout the binary
    was built in (``build/sitl/bin/arducopter`` lies three levels below it); None if none.

    Without them SITL boots with ``FRAME_CLASS`` 0 and never arms ("PreArm: Motors: Check
    frame class and type").
    """
    given = os.environ.get("ARDUCOPTER_DEFAULTS")
    if given:
        path = Path(given)
        if not path.is_file():
            pytest.fail(f"ARDUCOPTER_DEFAULTS={given!r} is not a file")
        return path
    for parent in Path(binary).resolve().parents:
        if (parent / COPTER_DEFAULTS).is_file():
            return parent / COPTER_DEFAULTS
    return None


class ArducopterSitl:
    """An ArduCopter SITL process (``$ARDUCOPTER_BIN``), flown to a GUIDED hover over MAVLink.

    SITL serves MAVLink on TCP ``5760 + 10 I`` (SERIAL0, which it waits for before
    booting) and ``5762 + 10 I`` (SERIAL1) of 127.0.0.1 for instance ``I``; the first
    instance whose ports are free is used. ``defaults`` is the copter parameter file
    (:func:`copter_defaults`), given as ``--defaults``.

    Every message read on :attr:`control` goes through :meth:`poll`, which keeps what
    the take-off needs to know: the autopilot's last HEARTBEAT (mode, armed), the GPS
    fix, the EKF flags, whether the pre-arm checks pass, the STATUSTEXTs.

    Attributes
    ----------
    bridge_port : int
        SERIAL1 port, for the bridge (``tcp:127.0.0.1:PORT``).
    control : pymavlink connection
        On SERIAL0: arms, takes off, reads ATTITUDE and LOCAL_POSITION_NED.
    """

    def __init__(self, binary: str, workdir: Path, defaults: Path) -> None:
        self.binary = binary
        self.workdir = Path(workdir)
        instance = next(i for i in range(20)
                        if tcp_port_free(5760 + 10 * i) and tcp_port_free(5762 + 10 * i))
        self.bridge_port = 5762 + 10 * instance
        self.argv = [binary, "--model", "+", "--speedup", "1", "-I", str(instance), "-w",
                     "--home", "-35.363261,149.165230,584,0", "--defaults", str(defaults)]
        self.control: Any = None
        self._control_port = 5760 + 10 * instance
        self._process: subprocess.Popen[bytes] | None = None
        self.heartbeat: Any = None  # the autopilot's last HEARTBEAT
        self.gps_fix = 0
        self.ekf_flags = 0
        self.prearm_ok = False
        self.using_gps = False  # "EKF3 IMU0 is using GPS" seen
        self.texts: list[str] = []
        self.acks: dict[int, int] = {}  # command -> result of its last COMMAND_ACK
        self.params: dict[str, float] = {}  # from PARAM_VALUE

    def __enter__(self) -> ArducopterSitl:
        from pymavlink import mavutil

        log = (self.workdir / "sitl.log").open("wb")
        self._process = subprocess.Popen(self.argv, cwd=self.workdir, stdin=subprocess.DEVNULL,
                                         stdout=log, stderr=subprocess.STDOUT)
        log.close()
        try:
            self.control = mavutil.mavlink_connection(  # retried once a second while SITL starts
                f"tcp:127.0.0.1:{self._control_port}", source_system=255, source_component=190,
                retries=30)
            assert self.control.wait_heartbeat(timeout=30) is not None, "no SITL heartbeat"
            mav = mavutil.mavlink
            for message_id, interval_us in ((mav.MAVLINK_MSG_ID_ATTITUDE, 50_000),
                                            (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000),
                                            (mav.MAVLINK_MSG_ID_GPS_RAW_INT, 500_000),
                                            (mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 500_000),
                                            (mav.MAVLINK_MSG_ID_SYS_STATUS, 500_000)):
                self.control.mav.command_long_send(
                    1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, message_id, interval_us,
                    0, 0, 0, 0, 0)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self.control is not None:
            self.control.close()
            self.control = None
        process, self._process = self._process, None
        if process is not None:
            stop_process(process)

    # -- reading

    def poll(self, timeout_s: float = 0.5, types: Sequence[str] | None = None) -> Any | None:
        """The next message (of ``types``, if given; None after ``timeout_s``), noting on the
        way what every message says about the copter's state.
        """
        from pymavlink import mavutil

        mav = mavutil.mavlink
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            message = self.control.recv_match(blocking=True, timeout=left)
            if message is None:
                return None
            kind = message.get_type()
            if kind == "HEARTBEAT" and message.get_srcComponent() == 1 and \
                    message.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
                self.heartbeat = message
            elif kind == "GPS_RAW_INT":
                self.gps_fix = message.fix_type
            elif kind == "EKF_STATUS_REPORT":
                self.ekf_flags = message.flags
            elif kind == "SYS_STATUS":
                self.prearm_ok = bool(message.onboard_control_sensors_health & PREARM_CHECK)
            elif kind == "STATUSTEXT":
                self.texts.append(message.text)
                self.using_gps |= "is using GPS" in message.text
            elif kind == "COMMAND_ACK":
                self.acks[message.command] = message.result
            elif kind == "PARAM_VALUE":
                self.params[message.param_id] = message.param_value
            if types is None or kind in types:
                return message
        return None

    def wait(self, probe: Callable[[], bool], what: str, timeout_s: float,
             every_s: float | None = None, action: Callable[[], None] | None = None) -> None:
        """Poll messages until ``probe()``; ``action()`` first and every ``every_s`` s."""
        deadline = time.monotonic() + timeout_s
        next_action = time.monotonic()
        while not probe():
            now = time.monotonic()
            if now > deadline:
                pre_arm = [t for t in self.texts if "PreArm" in t or "EKF" in t][-5:]
                raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what} "
                                     f"(last pre-arm / EKF messages: {pre_arm})")
            if action is not None and now >= next_action:
                action()
                next_action = now + (every_s if every_s is not None else math.inf)
            self.poll(0.2)

    @property
    def mode(self) -> int | None:
        """The autopilot's custom mode in its last heartbeat."""
        return None if self.heartbeat is None else self.heartbeat.custom_mode

    @property
    def armed(self) -> bool:
        from pymavlink import mavutil

        return self.heartbeat is not None and bool(
            self.heartbeat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def ready(self) -> bool:
        """Boot finished: 3D GPS fix, EKF using it, pre-arm checks passing (or the EKF
        announcing GPS use).
        """
        return self.gps_fix >= 3 and self.ekf_flags & EKF_READY == EKF_READY and \
            (self.prearm_ok or self.using_gps)

    # -- commanding

    def send_command(self, command: int, *params: float) -> None:
        padded = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.acks.pop(command, None)
        self.control.mav.command_long_send(1, 1, command, 0, *padded)

    def command(self, command: int, *params: float, timeout_s: float = 3.0) -> bool:
        """Send COMMAND_LONG to the autopilot; whether it was ACKed as accepted."""
        from pymavlink import mavutil

        self.send_command(command, *params)
        deadline = time.monotonic() + timeout_s
        while command not in self.acks and time.monotonic() < deadline:
            self.poll(0.2)
        return self.acks.get(command) == mavutil.mavlink.MAV_RESULT_ACCEPTED

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> None:
        """PARAM_SET one parameter (re-sent every second) until the autopilot's PARAM_VALUE
        echoes it.
        """
        from pymavlink import mavutil

        self.params.pop(name, None)
        self.wait(lambda: name in self.params and abs(self.params[name] - value) < 1e-3,
                  f"SITL to set {name} = {value} (PARAM_VALUE)", timeout_s, RESEND_S,
                  lambda: self.control.mav.param_set_send(
                      1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32))

    def set_mode(self, custom_mode: int, timeout_s: float = 10.0) -> None:
        """MAV_CMD_DO_SET_MODE (re-sent every second) until a heartbeat shows the mode."""
        from pymavlink import mavutil

        mav = mavutil.mavlink
        self.heartbeat = None  # only a heartbeat after the request counts
        self.wait(lambda: self.mode == custom_mode, f"SITL heartbeat in mode {custom_mode}",
                  timeout_s, RESEND_S,
                  lambda: self.send_command(mav.MAV_CMD_DO_SET_MODE,
                                            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode))

    def take_off(self, altitude_m: float = 10.0, timeout_s: float = 120.0) -> None:
        """Wait for the boot (GPS, EKF, pre-arm), GUIDED (checked in the heartbeat), arm
        (one try every :data:`ARM_RETRY_S`, GUIDED re-checked before each), take off, wait
        for the height.
        """
        from pymavlink import mavutil

        mav = mavutil.mavlink
        self.wait(lambda: self.ready, "SITL to boot (3D GPS fix, EKF position, pre-arm "
                  "checks)", timeout_s)
        deadline = time.monotonic() + timeout_s
        while not self.armed:
            assert time.monotonic() < deadline, \
                f"SITL did not arm within {timeout_s:.0f} s: {self.texts[-5:]}"
            if self.mode != COPTER_GUIDED:  # the end of the boot may set the initial mode
                self.set_mode(COPTER_GUIDED)
            self.send_command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            tried = time.monotonic()
            while not self.armed and time.monotonic() - tried < ARM_RETRY_S:
                self.poll(0.2)
        assert self.mode == COPTER_GUIDED, f"armed in mode {self.mode}, not GUIDED"
        assert self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m), \
            f"SITL refused the take-off (mode {self.mode}): {self.texts[-5:]}"
        self.wait(lambda: (m := self.poll(1.0, ["LOCAL_POSITION_NED"])) is not None
                  and -m.z > 0.9 * altitude_m, f"SITL to climb to {altitude_m} m", timeout_s)
