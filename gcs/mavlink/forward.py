"""Forwarding the fleet to a second ground station (`link-gcs run --forward URL`), as QGC
users chain MAVProxy's `--out` or mavlink-router.

Every frame a mission vehicle sends (admitted by the transport: its own route, never a duplicate
sysid or a stranger) is sent on, byte for byte, to each forward endpoint, so that QGroundControl
shows the fleet on its map while the station flies it. A `udpout://HOST:PORT` endpoint sends to
that address (QGC listens on 14550 by default; use another port when the station has it); a
`udpin://HOST:PORT` endpoint listens and sends to whoever spoke to it last. Over TCP, a
`tcpin://HOST:PORT` endpoint listens (MAVProxy's `--out tcpin:0.0.0.0:5762`: QGroundControl
connects as a TCP client) and sends to every connected peer; a `tcp://HOST:PORT` endpoint
connects to a ground station's TCP server and reconnects when it drops (gcs.mavlink.stream_links). A
serial forward is refused (`parse_forward_url`): bridge it with MAVProxy or mavlink-router.

What the second ground station sends back is dropped and counted unless `--forward-commands`:
the mission is the one flying. With it, a message with a target_system goes to that vehicle
on every network that has it, a message without one (or with target 0) to every mission
vehicle. Forwarded frames go as they came: with signing on, the vehicles drop them unless the
second ground station signs with the same key.
"""

from __future__ import annotations

import asyncio
import functools
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from gcs.mavlink.codec import PeerCodec
from gcs.mavlink.stream_links import StreamLink
from gcs.mavlink.transport import EndpointError
from gcs.mavlink.urls import Endpoint, EndpointMode, UrlError, parse_url
from linkwire.fdstream import os_reason


def parse_forward_url(text: str) -> Endpoint:
    """A --forward URL: UDP or TCP (UrlError, one line, for anything else)."""
    endpoint = parse_url(text)
    if endpoint.mode is EndpointMode.SERIAL:
        raise UrlError(f"connection URL {text!r}: a serial port cannot be a forward (forward "
                       "over udpout://, udpin://, tcpin:// or tcp://, and bridge that to the "
                       "serial port with MAVProxy or mavlink-router)")
    return endpoint

Address = tuple[str, int]
VehicleKey = tuple[int, int]


@dataclass
class ForwardStats:
    """What forwarding did, for summary.json's `mavlink.forward`."""

    frames_out: int = 0  # vehicle frames sent on to the forward endpoints
    frames_in: int = 0  # messages heard from the second ground station
    commands_forwarded: int = 0  # of those, sent on to vehicles (--forward-commands)
    dropped_commands_off: int = 0  # of those, dropped: --forward-commands is off
    dropped_no_vehicle: int = 0  # of those, dropped: no mission vehicle has that sysid
    send_errors: int = 0
    undecodable: int = 0  # datagrams from the second ground station with nothing valid in

    def as_dict(self) -> dict[str, int]:
        return dict(vars(self))


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: Forwarder, index: int) -> None:
        self.owner = owner
        self.index = index

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self.owner.receive_datagram(self.index, data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:  # nobody listening there (yet)
        self.owner.stats.send_errors += 1


def _same(protocol: _Protocol) -> _Protocol:
    return protocol


@dataclass
class _Target:
    endpoint: Endpoint
    transport: asyncio.DatagramTransport | None = None
    #: Where frames go: the udpout address, or the last address heard on a udpin endpoint.
    peer: Address | None = None
    codec: PeerCodec = field(default_factory=PeerCodec)
    #: A TCP endpoint's link, and a stream codec per connected peer.
    link: StreamLink | None = None
    stream_codecs: dict[Address, PeerCodec] = field(default_factory=dict)


class Forwarder:
    """The forward endpoints: vehicle frames out, the second ground station's messages in."""

    def __init__(
        self,
        endpoints: Iterable[Endpoint],
        *,
        forward_commands: bool,
        send_to_vehicles: Callable[[int, bytes], int],
        on_refused: Callable[[str], None] | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        """`send_to_vehicles(target_sysid, frame)` sends a frame on to the mission vehicles
        with that sysid (0: all) and returns how many it reached; `on_refused` is told once,
        in one line, that the second ground station's commands are being dropped; `say` that
        a TCP forward is down, up again, or a peer connected or left."""
        self.say = say or (lambda _line: None)
        self.targets = [_Target(ep, peer=(ep.host, ep.port) if ep.mode is EndpointMode.SEND
                                else None) for ep in endpoints]
        self.forward_commands = forward_commands
        self.send_to_vehicles = send_to_vehicles
        self.on_refused = on_refused
        self.stats = ForwardStats()
        self._told = False

    async def open(self) -> None:
        """Bind every forward endpoint (EndpointError naming the endpoint, one line)."""
        loop = asyncio.get_running_loop()
        for index, target in enumerate(self.targets):
            ep = target.endpoint
            if ep.mode.is_stream:
                await self._open_stream(index, target)
                continue
            local = (ep.host, ep.port) if ep.mode is EndpointMode.LISTEN else (ep.any_host, 0)
            try:
                transport, _ = await loop.create_datagram_endpoint(
                    functools.partial(_same, _Protocol(self, index)), local_addr=local,
                    family=ep.family)
            except OSError as exc:
                self.close()
                raise EndpointError(f"cannot open --forward {ep}: {exc.strerror or exc}") from None
            target.transport = transport

    async def _open_stream(self, index: int, target: _Target) -> None:
        def on_data(address: Address, data: bytes) -> None:
            self.receive_datagram(index, data, address)

        def on_opened(address: Address) -> None:
            target.stream_codecs[address] = PeerCodec(stream=True)

        link = StreamLink(target.endpoint, on_data, on_opened, self.say)
        try:
            await link.open()
        except OSError as exc:
            self.close()
            raise EndpointError(f"cannot open --forward {target.endpoint}: "
                                f"{os_reason(exc)}") from None
        target.link = link

    def close(self) -> None:
        for target in self.targets:
            if target.transport is not None:
                target.transport.close()
                target.transport = None
            if target.link is not None:
                target.link.close()
                target.link = None

    def local_port(self, index: int) -> int:
        target = self.targets[index]
        if target.link is not None:
            return target.link.local_port()
        transport = target.transport
        assert transport is not None, "open() first"
        return int(transport.get_extra_info("socket").getsockname()[1])

    def vehicle_frame(self, frame: bytes) -> None:
        """A frame a mission vehicle sent: on to every forward endpoint with a peer."""
        for target in self.targets:
            link = target.link
            if link is not None:
                for address in link.connected():
                    link.sendto(frame, address)
                    self.stats.frames_out += 1
                continue
            if target.transport is None or target.peer is None:
                continue
            try:
                target.transport.sendto(frame, target.peer)
                self.stats.frames_out += 1
            except OSError:
                self.stats.send_errors += 1

    def receive_datagram(self, index: int, data: bytes, address: Address) -> None:
        target = self.targets[index]
        if target.endpoint.mode is EndpointMode.LISTEN:
            target.peer = address  # a udpin endpoint answers whoever spoke last
        codec = target.stream_codecs.get(address) if target.link is not None else None
        messages = (codec or target.codec).parse(data)
        if not messages:
            self.stats.undecodable += 1
        for msg in messages:
            self.stats.frames_in += 1
            if not self.forward_commands:
                self.stats.dropped_commands_off += 1
                if msg.get_type() != "HEARTBEAT" and not self._told and self.on_refused:
                    self._told = True
                    host, port = address
                    where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
                    self.on_refused(f"forward: dropped {msg.get_type()} from {where} "
                                    "(commands are forwarded only with --forward-commands)")
                continue
            target_sysid = int(getattr(msg, "target_system", 0) or 0)
            if self.send_to_vehicles(target_sysid, bytes(msg.get_msgbuf())):
                self.stats.commands_forwarded += 1
            else:
                self.stats.dropped_no_vehicle += 1
