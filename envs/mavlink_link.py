"""Non-blocking network links for the MAVLink bridge (UDP and TCP, client and server).

A link moves whole MAVLink frames (bytes) and never blocks its caller: sockets are
non-blocking, a frame that the kernel does not take at once is dropped (UDP) or
queued up to :data:`TCP_QUEUE_BYTES` and then dropped (TCP), and every socket error is
counted by its ``errno`` name and logged, never raised. The framing itself, CRCs and
signatures are pymavlink's (:mod:`envs.mavlink`).

Connection strings (pymavlink's spelling, ``scheme:host:port``):

``udpout:HOST:PORT``
    Send to ``HOST:PORT`` from an ephemeral port; the socket is connected, so the
    peer's replies arrive and a closed port shows up as ``ECONNREFUSED`` (counted).
``udpin:HOST:PORT`` (or ``udp:``)
    Bind ``HOST:PORT``; send to every address that has sent us a datagram (up to
    :data:`MAX_UDP_PEERS`, oldest forgotten first). Until a peer spoke, frames are
    counted as ``no_peer`` and dropped.
``tcp:HOST:PORT``
    Connect to a TCP server; while it is absent, retry every :data:`RECONNECT_S`
    wall seconds (frames meanwhile are counted as ``no_peer``).
``tcpin:HOST:PORT``
    Listen on ``HOST:PORT``; every accepted client gets every frame.

Binding (``udpin``, ``tcpin``) is to loopback addresses only unless ``allow_remote``
is true: a bridge that accepts commands must not listen on a network by accident.
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import select
import socket
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass

from adtrack.errors import InvalidValue

log = logging.getLogger(__name__)

#: Connection-string schemes (``udp:`` is pymavlink's old name of ``udpin:``).
SCHEMES = ("udpout:", "udpin:", "udp:", "tcp:", "tcpin:")
#: Remembered UDP peers of a ``udpin`` link.
MAX_UDP_PEERS = 8
#: Bytes queued per TCP connection before frames are dropped.
TCP_QUEUE_BYTES = 65536
#: Wall seconds between connection attempts of a ``tcp`` client.
RECONNECT_S = 1.0
#: Largest datagram / read, bytes.
READ_BYTES = 65536


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string.

    Attributes
    ----------
    scheme : {"udpout", "udpin", "tcp", "tcpin"}
    host : str
        As written (a name or an address).
    port : int
        1..65535.
    """

    scheme: str
    host: str
    port: int

    @property
    def binds(self) -> bool:
        """Whether the link listens on a local address (``udpin``, ``tcpin``)."""
        return self.scheme in ("udpin", "tcpin")


def parse_url(url: object) -> Endpoint:
    """Parse ``scheme:host:port`` (see the module docstring).

    Raises
    ------
    ValueError
        For anything else, naming the URL and the accepted schemes.
    """
    if not isinstance(url, str) or not url.startswith(SCHEMES):
        raise InvalidValue(f"MAVLink url must start with one of {SCHEMES}, got {url!r}")
    scheme, _, rest = url.partition(":")
    host, sep, port_text = rest.rpartition(":")
    if scheme == "udp":
        scheme = "udpin"
    if not sep or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise InvalidValue(f"MAVLink url must be {scheme}:HOST:PORT with a port in 1..65535, "
                         f"got {url!r}")
    if not host:
        host = "0.0.0.0" if scheme in ("udpin", "tcpin") else "127.0.0.1"
    return Endpoint(scheme, host, int(port_text))


def is_loopback(host: str) -> bool:
    """Whether every address ``host`` resolves to (IPv4) is a loopback address."""
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET)
    except socket.gaierror:
        return False
    return bool(infos) and all(ipaddress.ip_address(info[4][0]).is_loopback for info in infos)


def check_binding(endpoint: Endpoint, allow_remote: bool) -> None:
    """Refuse to listen on a non-loopback address unless ``allow_remote``.

    Raises
    ------
    ValueError
        Naming the address and the setting that allows it.
    """
    if endpoint.binds and not allow_remote and not is_loopback(endpoint.host):
        raise InvalidValue(
            f"MAVLink {endpoint.scheme}:{endpoint.host}:{endpoint.port} would listen on a "
            f"non-loopback address; the bridge accepts commands, so it binds to loopback "
            f"(127.0.0.1) only unless allow_remote is true (scenario mavlink.allow_remote, "
            f"or adtrack run --mavlink-option allow_remote=true)")


def _errno_name(error: OSError) -> str:
    return errno.errorcode.get(error.errno or 0, type(error).__name__)


class Link:
    """A non-blocking MAVLink byte link over one of the endpoints of :func:`parse_url`.

    Parameters
    ----------
    endpoint : Endpoint
    allow_remote : bool
        Allow binding a non-loopback address (see :func:`check_binding`).

    Attributes
    ----------
    errors : collections.Counter
        Socket errors by ``errno`` name (``ECONNREFUSED``, ``EAGAIN``, ...).
    dropped : collections.Counter
        Frames not sent, by cause: ``"no_peer"`` (nobody to send to yet),
        ``"full"`` (the kernel or TCP queue was full), ``"error"`` (a socket error).

    Raises
    ------
    OSError
        When the local socket cannot be created or bound (e.g. the port is taken),
        with the endpoint in the message.
    """

    def __init__(self, endpoint: Endpoint, allow_remote: bool = False) -> None:
        check_binding(endpoint, allow_remote)
        self.endpoint = endpoint
        self.errors: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        self._udp: socket.socket | None = None
        self._listener: socket.socket | None = None
        self._streams: dict[socket.socket, bytearray] = {}
        self._peers: OrderedDict[tuple[str, int], None] = OrderedDict()
        self._next_connect = 0.0
        self._connecting: socket.socket | None = None
        address = (endpoint.host, endpoint.port)
        try:
            if endpoint.scheme in ("udpout", "udpin"):
                self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._udp.setblocking(False)
                if endpoint.scheme == "udpin":
                    self._udp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    self._udp.bind(address)
                else:
                    self._udp.connect(address)
            elif endpoint.scheme == "tcpin":
                self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._listener.setblocking(False)
                self._listener.bind(address)
                self._listener.listen(4)
        except OSError as error:
            self.close()
            raise OSError(error.errno, f"MAVLink {endpoint.scheme}:{endpoint.host}:"
                                       f"{endpoint.port}: {error.strerror}") from None
        if endpoint.scheme == "tcp":
            self._connect()

    @property
    def datagrams(self) -> bool:
        """Whether :meth:`read` returns whole datagrams (UDP) rather than stream chunks."""
        return self.endpoint.scheme in ("udpout", "udpin")

    # -- sockets to watch

    def _sockets(self) -> list[socket.socket]:
        out = [s for s in (self._udp, self._listener, self._connecting) if s is not None]
        return out + list(self._streams)

    # -- sending

    def write(self, frame: bytes) -> None:
        """Send one frame to every peer without blocking (pymavlink calls this)."""
        if self._udp is not None:
            self._write_udp(bytes(frame))
        else:
            self._write_tcp(bytes(frame))

    def _drop(self, cause: str) -> None:
        if not self.dropped[cause]:
            why = {"no_peer": "no peer to send to yet", "full": "send buffer full",
                   "error": "socket error"}[cause]
            level = logging.INFO if cause == "no_peer" else logging.WARNING
            log.log(level, "MAVLink %s:%s:%s: frame dropped (%s; further drops counted, not "
                    "logged)", self.endpoint.scheme, self.endpoint.host, self.endpoint.port, why)
        self.dropped[cause] += 1

    def _count_error(self, error: OSError, action: str) -> None:
        name = _errno_name(error)
        if not self.errors[name]:
            log.warning("MAVLink %s on %s:%s:%s: %s (further ones counted, not logged)",
                        action, self.endpoint.scheme, self.endpoint.host, self.endpoint.port,
                        error)
        self.errors[name] += 1

    def _write_udp(self, frame: bytes) -> None:
        assert self._udp is not None
        targets: list[tuple[str, int] | None] = [None] if self.endpoint.scheme == "udpout" \
            else list(self._peers)
        if not targets:
            self._drop("no_peer")
            return
        for target in targets:
            try:
                if target is None:
                    self._udp.send(frame)
                else:
                    self._udp.sendto(frame, target)
            except BlockingIOError:
                self._drop("full")
            except OSError as error:
                self._count_error(error, "send")
                self._drop("error")

    def _write_tcp(self, frame: bytes) -> None:
        if self.endpoint.scheme == "tcp" and not self._streams:
            self._connect()
        if not self._streams:
            self._drop("no_peer")
            return
        for stream, queue in list(self._streams.items()):
            if len(queue) + len(frame) > TCP_QUEUE_BYTES:
                self._drop("full")
                continue
            queue += frame
            self._flush(stream)

    def _flush(self, stream: socket.socket) -> None:
        queue = self._streams.get(stream)
        if not queue:
            return
        try:
            sent = stream.send(queue)
        except BlockingIOError:
            return
        except OSError as error:
            self._count_error(error, "send")
            self._drop("error")
            self._drop_stream(stream)
            return
        del queue[:sent]

    # -- receiving

    def read(self, timeout_s: float = 0.0) -> list[bytes]:
        """Data that arrived (datagrams or stream chunks), waiting at most ``timeout_s``."""
        if self.endpoint.scheme == "tcp" and not self._streams:
            self._connect()
        sockets = self._sockets()
        if not sockets:
            if timeout_s > 0:
                time.sleep(timeout_s)
            return []
        try:
            ready, writable, _ = select.select(sockets, [s for s in self._streams if
                                                         self._streams[s]] +
                                               ([self._connecting] if self._connecting
                                                else []), [], max(0.0, timeout_s))
        except (OSError, ValueError) as error:  # a socket closed under us
            log.warning("MAVLink select failed: %s", error)
            return []
        for stream in writable:
            if stream is self._connecting:
                self._finish_connect()
            else:
                self._flush(stream)
        chunks: list[bytes] = []
        for sock in ready:
            if sock is self._listener:
                self._accept()
            elif sock is self._udp:
                chunks.extend(self._read_udp())
            elif sock in self._streams:
                chunks.extend(self._read_stream(sock))
        return chunks

    def _read_udp(self) -> list[bytes]:
        assert self._udp is not None
        chunks: list[bytes] = []
        while True:
            try:
                data, address = self._udp.recvfrom(READ_BYTES)
            except BlockingIOError:
                return chunks
            except OSError as error:  # e.g. ECONNREFUSED from an earlier send
                self._count_error(error, "receive")
                return chunks
            if self.endpoint.scheme == "udpin":
                self._peers[address] = None
                self._peers.move_to_end(address)
                while len(self._peers) > MAX_UDP_PEERS:
                    self._peers.popitem(last=False)
            chunks.append(data)

    def _read_stream(self, stream: socket.socket) -> list[bytes]:
        try:
            data = stream.recv(READ_BYTES)
        except BlockingIOError:
            return []
        except OSError as error:
            self._count_error(error, "receive")
            self._drop_stream(stream)
            return []
        if not data:
            log.info("MAVLink TCP peer closed the connection")
            self._drop_stream(stream)
            return []
        return [data]

    # -- TCP connection management

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            stream, address = self._listener.accept()
        except OSError as error:
            self._count_error(error, "accept")
            return
        stream.setblocking(False)
        self._streams[stream] = bytearray()
        log.info("MAVLink TCP client %s:%s connected", *address)

    def _connect(self) -> None:
        now = time.monotonic()
        if self._connecting is not None or now < self._next_connect:
            return
        self._next_connect = now + RECONNECT_S
        stream = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        stream.setblocking(False)
        code = stream.connect_ex((self.endpoint.host, self.endpoint.port))
        if code in (0, errno.EINPROGRESS):
            self._connecting = stream
            if code == 0:
                self._finish_connect()
        else:
            self._count_error(OSError(code, errno.errorcode.get(code, "")), "connect")
            stream.close()

    def _finish_connect(self) -> None:
        stream = self._connecting
        assert stream is not None
        self._connecting = None
        code = stream.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if code:
            self._count_error(OSError(code, errno.errorcode.get(code, "")), "connect")
            stream.close()
            return
        self._streams[stream] = bytearray()
        log.info("MAVLink TCP connected to %s:%s", self.endpoint.host, self.endpoint.port)

    def _drop_stream(self, stream: socket.socket) -> None:
        self._streams.pop(stream, None)
        stream.close()

    def close(self) -> None:
        """Close every socket (idempotent)."""
        for sock in self._sockets():
            sock.close()
        self._udp = self._listener = self._connecting = None
        self._streams.clear()
