"""The station's byte-stream links: a TCP client (`tcp://HOST:PORT`), a TCP server
(`tcpin://HOST:PORT`) and a serial port (`serial:/dev/ttyUSB0:57600`), for
gcs.mavlink.transport, which sends through them as through a UDP socket (`sendto(data,
address)`) and hears what they read as datagrams (its peer codecs, in stream mode, keep a
frame that a read cut off for the next read).

- A TCP client or a serial port is one peer at a fixed address: `(host, port)`, a serial port's
  `(device, baud)`. It (re)opens itself: when the peer is not up yet, refuses, or drops (an
  ArduPilot SITL restarted, a radio unplugged), it tries again after a bounded backoff
  (`RECONNECT_FIRST_WALL_S` doubling to `RECONNECT_MAX_WALL_S`), saying once per outage, in
  one line, which link is down and why, and once that it is up again. While it is down what
  the station sends it is dropped (counted in `dropped_writes`).
- A TCP server listens; every connected peer is its own address `(host, port)`, a route as a
  UDP peer's address is; a peer's connecting and leaving are said in one line each.

A link slower than the traffic (a 57600-baud radio) drops whole frames rather than queueing
without bound: at most `MAX_PENDING_BYTES` wait to be written per peer.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from gcs.mavlink.urls import Endpoint, EndpointMode
from linkwire.fdstream import MAX_PENDING_BYTES, FdStream, open_serial, os_reason

Address = tuple[str, int]
#: The first wait before reopening a link that is down, doubled per failure up to the most.
RECONNECT_FIRST_WALL_S = 0.25
RECONNECT_MAX_WALL_S = 5.0

#: Told every read: the peer's address and the bytes.
OnData = Callable[[Address, bytes], None]
#: Told when a peer's stream (re)starts: its codec forgets a partial frame.
OnOpened = Callable[[Address], None]


class _TcpProtocol(asyncio.Protocol):
    """One TCP connection: its reads to on_data, its end (with why) to on_lost."""

    def __init__(self, on_data: Callable[[bytes], None],
                 on_lost: Callable[[str], None]) -> None:
        self.on_data = on_data
        self.on_lost = on_lost
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport

    def data_received(self, data: bytes) -> None:
        self.on_data(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.transport = None
        reason = "the peer closed the connection"
        if isinstance(exc, OSError):
            reason = os_reason(exc)
        self.on_lost(reason)

    def write(self, data: bytes) -> bool:
        transport = self.transport
        if transport is None or transport.is_closing() or \
                transport.get_write_buffer_size() + len(data) > MAX_PENDING_BYTES:
            return False
        transport.write(data)
        return True


class StreamLink:
    """One stream endpoint of the station (see the module doc)."""

    def __init__(self, endpoint: Endpoint, on_data: OnData, on_opened: OnOpened,
                 say: Callable[[str], None]) -> None:
        self.endpoint = endpoint
        self.on_data = on_data
        self.on_opened = on_opened
        self.say = say
        #: Frames dropped whole: the link was down, or too far behind.
        self.dropped_writes = 0
        #: How often the link was (re)opened, and lost.
        self.opened = 0
        self.lost = 0
        self._tcp: dict[Address, _TcpProtocol] = {}
        self._serial: FdStream | None = None
        self._server: asyncio.Server | None = None
        self._task: asyncio.Task[None] | None = None
        self._down = asyncio.Event()
        self._lost_reason = ""
        self._closed = False

    @property
    def fixed_address(self) -> Address | None:
        """The one peer's address of a TCP client or serial link (None for a server)."""
        ep = self.endpoint
        return None if ep.mode is EndpointMode.TCP_SERVER else (ep.host, ep.port)

    async def open(self) -> None:
        """Listen (a server: OSError when it cannot bind), or start (re)opening the link."""
        ep = self.endpoint
        if ep.mode is EndpointMode.TCP_SERVER:
            loop = asyncio.get_running_loop()
            self._server = await loop.create_server(self._accepted, ep.host, ep.port,
                                                    family=ep.family)
        else:
            self._task = asyncio.create_task(self._keep_open())

    def local_port(self) -> int:
        """The port a TCP server listens on (the OS's choice for port 0)."""
        assert self._server is not None, "a tcpin link, open() first"
        return int(self._server.sockets[0].getsockname()[1])

    def connected(self) -> list[Address]:
        """The peers connected now."""
        if self._serial is not None and not self._serial.closed:
            return [(self.endpoint.host, self.endpoint.port)]
        return list(self._tcp)

    def sendto(self, data: bytes, address: Address) -> None:
        """Write data to one peer, or drop it (counted) when that peer is not connected."""
        if self._serial is not None and address == self.fixed_address:
            ok = self._serial.write(data)
        else:
            peer = self._tcp.get(address)
            ok = peer is not None and peer.write(data)
        if not ok:
            self.dropped_writes += 1

    # --- a TCP server ---------------------------------------------------------------------------
    def _accepted(self) -> _TcpProtocol:
        holder: list[Address] = []

        def on_data(data: bytes) -> None:
            self.on_data(holder[0], data)

        def on_lost(reason: str) -> None:
            if holder and self._tcp.pop(holder[0], None) is not None:
                self.lost += 1
                if not self._closed:
                    self.say(f"link {self.endpoint}: peer {_text(holder[0])} disconnected "
                             f"({reason})")

        protocol = _TcpProtocol(on_data, on_lost)
        original = protocol.connection_made

        def made(transport: asyncio.BaseTransport) -> None:
            original(transport)
            peer = transport.get_extra_info("peername")
            address = (str(peer[0]), int(peer[1]))
            holder.append(address)
            self._tcp[address] = protocol
            self.opened += 1
            self.on_opened(address)
            self.say(f"link {self.endpoint}: peer {_text(address)} connected")

        protocol.connection_made = made  # type: ignore[method-assign]
        return protocol

    # --- a TCP client or a serial port: reopened until closed ----------------------------------
    async def _keep_open(self) -> None:
        wait = RECONNECT_FIRST_WALL_S
        down_since_told = False
        while not self._closed:
            self._down.clear()
            try:
                await self._open_once()
            except OSError as exc:
                if not down_since_told:
                    self.say(f"link {self.endpoint} is down: {os_reason(exc)}; retrying "
                             f"every {RECONNECT_MAX_WALL_S:g} s at most")
                    down_since_told = True
                await asyncio.sleep(wait)
                wait = min(wait * 2, RECONNECT_MAX_WALL_S)
                continue
            self.opened += 1
            if down_since_told:
                self.say(f"link {self.endpoint} is up again")
                down_since_told = False
            wait = RECONNECT_FIRST_WALL_S
            await self._down.wait()
            if self._closed:
                return
            self.lost += 1
            self.say(f"link {self.endpoint} is down: {self._lost_reason}; reconnecting "
                     f"(every {RECONNECT_MAX_WALL_S:g} s at most)")
            down_since_told = True

    async def _open_once(self) -> None:
        ep = self.endpoint
        address = (ep.host, ep.port)
        if ep.mode is EndpointMode.SERIAL:
            fd = open_serial(ep.host, ep.port)
            self.on_opened(address)
            self._serial = FdStream(fd, lambda data: self.on_data(address, data),
                                    lambda reason: self._lost(address, reason))
            return
        loop = asyncio.get_running_loop()
        protocol = _TcpProtocol(lambda data: self.on_data(address, data),
                                lambda reason: self._lost(address, reason))
        self.on_opened(address)
        await loop.create_connection(lambda: protocol, ep.host, ep.port, family=ep.family)
        self._tcp[address] = protocol

    def _lost(self, address: Address, reason: str) -> None:
        self._tcp.pop(address, None)
        self._serial = None
        self._lost_reason = reason
        self._down.set()

    def close(self) -> None:
        self._closed = True
        self._down.set()
        if self._task is not None:
            self._task.cancel()
        if self._server is not None:
            self._server.close()
        for protocol in list(self._tcp.values()):
            if protocol.transport is not None:
                protocol.transport.close()
        self._tcp.clear()
        if self._serial is not None:
            self._serial.close()
            self._serial = None


def _text(address: Address) -> str:
    host, port = address
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
