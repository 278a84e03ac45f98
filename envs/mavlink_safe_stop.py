"""Safe end of the MAVLink bridge's setpoint stream: stop messages, stop mode, watchdog, signals.

The last setpoint must not stay in force: whenever the stream of setpoints ends the
bridge sends a *stop*, :attr:`BridgeConfig.stop_count` zero-velocity, zero-yaw-rate
``SET_POSITION_TARGET_LOCAL_NED`` spaced :attr:`BridgeConfig.stop_interval_s` wall
seconds (default 5 over 0.2 s, so that one lost datagram does not matter), then, if
:attr:`BridgeConfig.stop_mode` names one, asks for that ArduCopter flight mode
(``MAV_CMD_DO_SET_MODE``, custom mode of :data:`COPTER_MODES`) and waits up to
:attr:`BridgeConfig.stop_mode_timeout_s` for its ``COMMAND_ACK``. The stream ends

* at :meth:`envs.mavlink.MavlinkBridge.finish` (reason ``finish``), the normal end of a run;
* at :meth:`envs.mavlink.MavlinkBridge.close` / leaving the ``with`` block without ``finish``:
  on an exception (``exception``), Ctrl-C (``SIGINT``, a ``KeyboardInterrupt``),
  ``SIGTERM`` (the bridge turns it into ``SystemExit(143)`` while it is open, when
  created in the main thread, so that the run unwinds through it) or no exception
  (``close``); at interpreter exit for a bridge never closed (``exit``);
* when the loop stalls: no frame for :attr:`BridgeConfig.stall_timeout_s` wall
  seconds (a watchdog thread; reason ``stall``; the mode is not changed, the
  vehicle hovers in GUIDED and the setpoints resume with the next frame).

Nothing is sent when no setpoint ever went out. Each stop is logged and counted in
the ``safe_stop`` block of :meth:`envs.mavlink.MavlinkBridge.summary` (stop messages are not in
``sent``, which keeps counting the per-frame stream). If the process dies without
any of this (``SIGKILL``, power), the autopilot's own timeout applies (docs/mavlink.md).


:class:`SafeStop` is the part of :class:`envs.mavlink.MavlinkBridge` that does this (its
base class; the bridge holds the link, the encoder and the incoming side, the mode
``COMMAND_ACK`` included).
"""

from __future__ import annotations

import atexit
import logging
import signal
import threading
import time
from typing import TYPE_CHECKING, Any

from envs.mavlink_config import COPTER_MODES, BridgeConfig
from envs.mavlink_dialect import mavlink
from envs.mavlink_messages import boot_time_ms, velocity_setpoint

if TYPE_CHECKING:
    from envs.loop import LoopStep

#: The bridge's one logger (docs/mavlink.md names it), shared by its modules.
log = logging.getLogger("envs.mavlink")

#: Wall seconds between re-sends of the stop mode command while no ACK has come.
MODE_RETRY_S = 0.25


class SafeStop:
    """Safe-end state and actions of :class:`envs.mavlink.MavlinkBridge` (module docstring).

    The bridge calls :meth:`_init_safe_stop` from its constructor, records the wall time
    of each frame's setpoint in ``_setpoint_wall``, starts :meth:`_watch` in a thread and
    sets ``mode_ack`` when the autopilot acknowledges the mode command.
    """

    config: BridgeConfig
    mav: Any
    _last: LoopStep | None

    if TYPE_CHECKING:
        def serve(self, timeout_s: float = 0.0) -> None:
            """Read and handle what arrived (the bridge's)."""

        def close(self, reason: str = "close") -> None:
            """Stop and release the link (the bridge's)."""

    def _init_safe_stop(self) -> None:
        """Set up the state; install the ``SIGTERM`` handler (main thread) and exit hook."""
        # Safe end (module docstring): one lock around the link and the encoder, which
        # the watchdog thread shares with the run's thread.
        self._io = threading.RLock()
        self._closed = threading.Event()
        self._watchdog: threading.Thread | None = None
        self._setpoint_wall: float | None = None  # wall time of the last frame's setpoint
        self._stalled = False
        self._final_reason: str | None = None  # why the stream ended, once it has
        self._signalled: str | None = None  # the signal that is unwinding the run
        self.stops_sent = 0
        self.stalls = 0
        self.mode_requested: str | None = None
        self.mode_ack: str | None = None
        self._previous_sigterm: Any = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGTERM)
            if previous is not signal.SIG_IGN:
                self._previous_sigterm = previous
                signal.signal(signal.SIGTERM, self._on_sigterm)
        atexit.register(self._at_exit)

    def safe_stop(self, reason: str) -> None:
        """End the setpoint stream: the stop messages, then the configured mode.

        Once; later calls do nothing. Nothing is sent when no setpoint went out.
        """
        if self._final_reason is not None or self._closed.is_set():
            return
        self._final_reason = reason
        if self._setpoint_wall is None:
            log.info("MAVLink safe stop (%s): no setpoint was sent, nothing to stop", reason)
            return
        sent = self._send_stops()
        if self.config.stop_mode is not None:
            self._request_mode(self.config.stop_mode)
        log.warning("MAVLink safe stop (%s): %d zero-velocity setpoints sent%s", reason, sent,
                    "" if self.mode_requested is None else
                    f", mode {self.mode_requested} requested ({self.mode_ack})")

    def _stop_setpoint(self) -> Any:
        return velocity_setpoint(self.mav, self.config, boot_time_ms(self._last),
                                 0.0, 0.0, 0.0, 0.0)

    def _send_stops(self, interrupted_by_frame: bool = False) -> int:
        """Send the stop messages; the watchdog's give up when a frame came meanwhile."""
        since = self._setpoint_wall
        sent = 0
        for k in range(self.config.stop_count):
            if k:
                time.sleep(self.config.stop_interval_s)
            with self._io:
                if interrupted_by_frame and self._setpoint_wall != since:
                    break
                self.mav.send(self._stop_setpoint())
                self.stops_sent += 1
                sent += 1
        return sent

    def _request_mode(self, name: str) -> None:
        """MAV_CMD_DO_SET_MODE to ArduCopter mode ``name``; wait for its COMMAND_ACK."""
        self.mode_requested = name
        self.mode_ack = None
        deadline = time.monotonic() + self.config.stop_mode_timeout_s
        next_send = 0.0
        while self.mode_ack is None and (now := time.monotonic()) < deadline:
            if now >= next_send:
                with self._io:
                    self.mav.send(self.mav.command_long_encode(
                        self.config.target_system, self.config.target_component,
                        mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        COPTER_MODES[name], 0, 0, 0, 0, 0))
                next_send = now + MODE_RETRY_S
            self.serve(timeout_s=max(0.0, min(next_send, deadline) - time.monotonic()))
        if self.mode_ack is None:
            self.mode_ack = "NO_ACK"
            log.warning("MAVLink safe stop: no COMMAND_ACK for mode %s within %.1f s", name,
                        self.config.stop_mode_timeout_s)

    def _watch(self) -> None:
        """Watchdog thread: stop the vehicle when no frame came for ``stall_timeout_s``."""
        timeout = self.config.stall_timeout_s
        assert timeout is not None
        while not self._closed.wait(min(0.05, timeout / 4)):
            if self._final_reason is not None:
                return
            last = self._setpoint_wall
            if last is None or self._stalled or time.monotonic() - last < timeout:
                continue
            with self._io:
                if self._setpoint_wall != last or self._closed.is_set():
                    continue
                self._stalled = True
                self.stalls += 1
            sent = self._send_stops(interrupted_by_frame=True)
            log.warning("MAVLink safe stop (stall): no frame for %.2f s, %d zero-velocity "
                        "setpoints sent", timeout, sent)

    def _on_sigterm(self, signum: int, frame: Any) -> None:
        """SIGTERM while the bridge is open: unwind the run through :meth:`__exit__`."""
        self._signalled = "SIGTERM"
        previous = self._previous_sigterm
        if callable(previous):  # a handler installed before ours runs first
            previous(signum, frame)
        raise SystemExit(128 + signum)

    def _at_exit(self) -> None:
        self.close("exit")

    def _safe_stop_summary(self) -> dict[str, Any]:
        return {"reason": self._final_reason, "stops_sent": self.stops_sent,
                "mode_requested": self.mode_requested, "mode_ack": self.mode_ack,
                "stalls": self.stalls}
