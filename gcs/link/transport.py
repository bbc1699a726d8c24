"""One asyncio UDP transport for every network, routing by (network, sysid).

Each endpoint URL is a network (index 0, 1, ...). A `udpin` endpoint listens and learns each
vehicle's address from what it sends (PX4 SITL's GCS link sends to 14550); a `udpout`
endpoint sends to a fixed address (and its vehicle answers whoever sent to it). Each remote
address gets its own `PeerCodec`. A vehicle is keyed by (network, sysid); messages from other
ground stations (sysid 255 or a MAV_TYPE_GCS heartbeat) are ignored.
"""

from __future__ import annotations

import asyncio
import functools
import socket
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.codec import GCS_SYSID, CodecStats, PeerCodec
from gcs.link.tlog import TlogWriter
from gcs.link.urls import Endpoint, LinkMode

VehicleKey = tuple[int, int]  # (network index, sysid)
Address = tuple[str, int]


class LinkError(OSError):
    """An endpoint that cannot be opened; the message is one line."""


@dataclass
class _Peer:
    network: int
    address: Address
    codec: PeerCodec


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: MavlinkLinks, network: int) -> None:
        self.owner = owner
        self.network = network

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self.owner._on_datagram(self.network, data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:  # e.g. ICMP port unreachable
        self.owner.send_errors += 1


def _same(protocol: _Protocol) -> _Protocol:
    return protocol


#: A fleet's telemetry arrives in bursts (every vehicle streams in step); the default 208 KiB
#: receive buffer overflowed with 192+ vehicles at 1x, 4 MiB lost nothing at 250
#: (docs/performance.md). The kernel caps the request at net.core.rmem_max unless the
#: process may force it (CAP_NET_ADMIN).
RECEIVE_BUFFER_BYTES = 8 * 1024 * 1024


def _enlarge_receive_buffer(transport: asyncio.BaseTransport) -> int:
    """Ask for RECEIVE_BUFFER_BYTES; return what the kernel granted (it reports double)."""
    sock = transport.get_extra_info("socket")
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, RECEIVE_BUFFER_BYTES)
            break
        except OSError:
            continue
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


class MavlinkLinks:
    """The ground station's MAVLink links: open them, send by vehicle key, hear everything."""

    def __init__(
        self,
        endpoints: Sequence[Endpoint],
        on_message: Callable[[VehicleKey, Any], None],
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
    ) -> None:
        if not endpoints:
            raise ValueError("at least one connection URL is needed")
        self.endpoints = list(endpoints)
        self.on_message = on_message
        self.signing_key = signing_key
        self.tlog = tlog
        self._transports: list[asyncio.DatagramTransport] = []
        self._peers: dict[tuple[int, Address], _Peer] = {}
        self.routes: dict[VehicleKey, Address] = {}
        self.send_errors = 0
        self.ignored_gcs_messages = 0
        #: Each link's receive buffer as the kernel granted it (bytes).
        self.rcvbuf_bytes: list[int] = []

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        for network, ep in enumerate(self.endpoints):
            protocol = _Protocol(self, network)
            local = (ep.host, ep.port) if ep.mode is LinkMode.LISTEN else ("0.0.0.0", 0)
            try:
                transport, _ = await loop.create_datagram_endpoint(
                    functools.partial(_same, protocol), local_addr=local, family=socket.AF_INET
                )
                self.rcvbuf_bytes.append(_enlarge_receive_buffer(transport))
                if ep.mode is LinkMode.SEND:
                    self._peer(network, (ep.host, ep.port))
            except OSError as exc:
                self.close()
                raise LinkError(f"cannot open {ep}: {exc.strerror or exc}") from None
            self._transports.append(transport)

    def close(self) -> None:
        for transport in self._transports:
            transport.close()
        self._transports.clear()

    def local_port(self, network: int) -> int:
        sock = self._transports[network].get_extra_info("socket")
        return int(sock.getsockname()[1])

    @property
    def stats(self) -> CodecStats:
        total = CodecStats()
        for peer in self._peers.values():
            s = peer.codec.stats
            total.datagrams_in += s.datagrams_in
            total.messages_in += s.messages_in
            total.messages_out += s.messages_out
            for reason, count in s.dropped_by_reason.items():
                total.dropped += count
                total.dropped_by_reason[reason] = total.dropped_by_reason.get(reason, 0) + count
        return total

    def _peer(self, network: int, address: Address) -> _Peer:
        peer = self._peers.get((network, address))
        if peer is None:
            peer = _Peer(network, address, PeerCodec(self.signing_key))
            self._peers[(network, address)] = peer
        return peer

    def _on_datagram(self, network: int, data: bytes, address: Address) -> None:
        peer = self._peer(network, address)
        for msg in peer.codec.parse(data):
            if self.tlog is not None:
                self.tlog.write(bytes(msg.get_msgbuf()))
            sysid = int(msg.get_srcSystem())
            is_gcs = sysid == GCS_SYSID or (
                msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS
            )
            if is_gcs or sysid == 0:
                self.ignored_gcs_messages += 1
                continue
            key = (network, sysid)
            self.routes[key] = address
            self.on_message(key, msg)

    def send(self, key: VehicleKey, msg: Any) -> bool:
        """Send to one vehicle; False when no route to it is known yet."""
        network, _ = key
        address = self.routes.get(key)
        if address is None or network >= len(self._transports):
            return False
        self._send_to(network, address, msg)
        return True

    def broadcast(self, msg: Any) -> None:
        """Send to every known peer address (each with its own codec and sequence)."""
        for (network, address), _ in list(self._peers.items()):
            if network < len(self._transports):
                self._send_to(network, address, msg)

    def _send_to(self, network: int, address: Address, msg: Any) -> None:
        data = self._peer(network, address).codec.encode(msg)
        if self.tlog is not None:
            self.tlog.write(data)
        try:
            self._transports[network].sendto(data, address)
        except OSError:
            self.send_errors += 1
