"""A vehicle's GCS channel over a byte stream instead of UDP: an ArduPilot-SITL-style TCP
server (`--tcp-base-port 5760`: instance i listens on 5760 + 10 x i, as `sim_vehicle.py -I i`
and ArduPilot's `--serial0 tcp:0` do) or a serial line (`--serial pty`: a pseudo-terminal per
vehicle, whose path link-sim prints, or `--serial DEVICE,...`: real ports, one per vehicle).

Each link is a sink for the channel's bytes (`write`, whole datagrams of frames, dropped and
counted while nobody is connected or the line is too far behind) and hands what it reads to
the channel (`VehicleChannel.datagram_received`, whose codec is in stream mode: a frame split
between reads is joined). A TCP server talks to one ground station at a time, as ArduPilot's
serial-over-TCP does: a new connection replaces the old one, and the channel's codec forgets
any partial frame the old one left.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Callable
from typing import Protocol

from linkwire.fdstream import MAX_PENDING_BYTES, FdStream, open_pty, open_serial

#: ArduPilot SITL's port step between instances (5760, 5770, ...).
TCP_INSTANCE_STRIDE = 10
#: The address a stream link's reads are handed on with (it has one peer).
STREAM_PEER = ("stream", 0)


class StreamReceiver(Protocol):
    """What a stream link hands its reads to (a vehicle's channel)."""

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None: ...

    def stream_restarted(self) -> None: ...


class StreamSink(Protocol):
    """A stream link as its channel sees it."""

    @property
    def dropped_writes(self) -> int:
        """Writes dropped: nobody connected, or the line too far behind."""

    def write(self, data: bytes) -> bool: ...

    def describe(self) -> str: ...

    def close(self) -> None: ...


class _Connection(asyncio.Protocol):
    def __init__(self, server: TcpServerLink) -> None:
        self.server = server
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.server._connected(self)

    def data_received(self, data: bytes) -> None:
        if self.server.current is self:
            self.server.receiver.datagram_received(data, STREAM_PEER)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.server.current is self:
            self.server.current = None


class TcpServerLink:
    """A TCP server carrying one vehicle's GCS channel, one client at a time."""

    def __init__(self, receiver: StreamReceiver) -> None:
        self.receiver = receiver
        self.server: asyncio.Server | None = None
        self.current: _Connection | None = None
        self.dropped_writes = 0
        self.connections = 0

    async def open(self, host: str, port: int) -> None:
        loop = asyncio.get_running_loop()
        self.server = await loop.create_server(lambda: _Connection(self), host, port)

    @property
    def port(self) -> int:
        assert self.server is not None
        return int(self.server.sockets[0].getsockname()[1])

    def describe(self) -> str:
        assert self.server is not None
        host, port = self.server.sockets[0].getsockname()[:2]
        return f"tcp server {host}:{port} (connect tcp://{host}:{port})"

    def _connected(self, connection: _Connection) -> None:
        old = self.current
        self.current = connection
        self.connections += 1
        if old is not None and old.transport is not None:
            old.transport.close()
        self.receiver.stream_restarted()

    def write(self, data: bytes) -> bool:
        current = self.current
        transport = current.transport if current is not None else None
        if transport is None or transport.is_closing() or \
                transport.get_write_buffer_size() + len(data) > MAX_PENDING_BYTES:
            self.dropped_writes += 1
            return False
        transport.write(data)
        return True

    def close(self) -> None:
        if self.current is not None and self.current.transport is not None:
            self.current.transport.close()
        if self.server is not None:
            self.server.close()


class SerialLink:
    """A serial line (a device, or a pty link-sim made) carrying one vehicle's GCS channel."""

    def __init__(self, receiver: StreamReceiver, log: Callable[[str], None]) -> None:
        self.receiver = receiver
        self.log = log
        self.stream: FdStream | None = None
        self.path = ""
        self.baud = 0
        self._hold: int | None = None  # a pty's other end, held open (see open_pty)

    @property
    def dropped_writes(self) -> int:
        return 0 if self.stream is None else self.stream.dropped_writes

    def open_pty(self) -> str:
        controller, self._hold, self.path = open_pty()
        self._start(controller)
        return self.path

    def open_device(self, device: str, baud: int) -> None:
        self.path, self.baud = device, baud
        self._start(open_serial(device, baud))

    def _start(self, fd: int) -> None:
        self.stream = FdStream(
            fd, lambda data: self.receiver.datagram_received(data, STREAM_PEER),
            lambda reason: self.log(f"serial link {self.path} closed: {reason}"))

    def describe(self) -> str:
        if self._hold is not None:
            return f"serial pty {self.path} (connect serial:{self.path}:57600)"
        return f"serial {self.path} at {self.baud} baud"

    def write(self, data: bytes) -> bool:
        return self.stream is not None and self.stream.write(data)

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
        if self._hold is not None:
            os.close(self._hold)
            self._hold = None
