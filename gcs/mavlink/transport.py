"""One asyncio transport for every network, routing by (network, sysid).

Each endpoint URL is a network (index 0, 1, ...). A `udpin` endpoint listens and learns each
vehicle's address from what it sends (PX4 SITL's GCS link sends to 14550); a `udpout`
endpoint sends to a fixed address (and its vehicle answers whoever sent to it). UDP sockets
are IPv4 or IPv6 as the URL's host is. The byte-stream links (gcs.mavlink.stream_links) fit the
same model: a `tcp` client or a serial port is one fixed address (as `udpout`), reopened when
it drops; a `tcpin` server's connected peers are addresses learnt (as `udpin`'s). Each remote
address gets its own `PeerCodec` (in stream mode on a stream link: a frame a read cut off is
completed by the next read; it is forgotten when the stream reopens).

A vehicle is keyed by (network, sysid); messages from other ground stations (sysid 255 or a
MAV_TYPE_GCS heartbeat) are routed to no vehicle: they go to `on_ground_station`, with the
vehicle whose address they came from, if any (an autopilot forwards a ground station's HEARTBEAT
between its links: gcs.station.others).

One sysid, one vehicle: a key's route (its address) is learnt from its autopilot's first
HEARTBEAT and then kept. A second address claiming the same key (two vehicles with one sysid,
or a spoofer) is dropped, counted (`duplicate_sysid`) and reported once per address through
`on_conflict`; only when the kept address has been silent for `takeover_after_wall_s` does the
new one take the route over (a vehicle restarted on another port), reported through
`on_route_change`. Without signing this is the only defence against a spoofer.

Strangers get nothing: the GCS heartbeat goes to the routes of known vehicles and to the
`udpout` addresses only, and the codecs of addresses that are no route are bounded
(`MAX_PEERS`, least recently heard evicted first).

Reading: each socket is read by `_SocketReader`, not by asyncio's datagram transport (which
sends, and hides ancillary data): every readiness empties the socket's queue at once, so a
station that fell behind catches up to the newest reading before its next guidance tick
instead of acting on a queue of old ones, and every datagram comes with the kernel's receive
timestamp (SO_TIMESTAMPNS). While a datagram is handed on, `received_wall_s` is when the
kernel received it (on the loop's clock) and `received_age_wall_s` how long it waited in the
station's queue: how old what the station reads is (docs/ground-station.md, "Late telemetry").
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import functools
import os
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.loopclock import follows_wall_clock, wall_s
from gcs.mavlink.codec import GCS_SYSID, PeerCodec
from gcs.mavlink.stream_links import StreamLink
from gcs.mavlink.tlog import TlogWriter
from gcs.mavlink.urls import Endpoint, EndpointMode
from linkwire.codec import CodecStats
from linkwire.fdstream import os_reason

#: A vehicle's mission id is its sysid plus this much per network index (docs/ground-station.md).
VEHICLE_ID_NETWORK_STRIDE = 1000


class VehicleKey(NamedTuple):
    """Who a vehicle is on the station's transport: its network (the index of its --connect URL)
    and its MAVLink sysid. Two vehicles may share a sysid on different networks."""

    network: int
    sysid: int

    @property
    def vehicle_id(self) -> int:
        """The vehicle's id in the mission, its events and files: the sysid on network 0 (a
        PX4 SITL fleet's ids are its sysids), 1000 * network + sysid on the others."""
        return self.network * VEHICLE_ID_NETWORK_STRIDE + self.sysid

    @classmethod
    def of_vehicle_id(cls, vehicle_id: int) -> VehicleKey:
        """The key a mission id stands for (the inverse of `vehicle_id`)."""
        network, sysid = divmod(vehicle_id, VEHICLE_ID_NETWORK_STRIDE)
        return cls(network, sysid)


Address = tuple[str, int]
#: At most this many remote addresses keep a codec; beyond it the least recently heard address
#: that is no vehicle's route is forgotten (a flood from many source ports stays bounded).
MAX_PEERS = 1024
#: A vehicle's route moves to a new address only after the old one was silent this long.
DEFAULT_TAKEOVER_AFTER_WALL_S = 3.0


class EndpointError(OSError):
    """An endpoint that cannot be opened; the message is one line."""


@dataclass
class _Peer:
    network: int
    address: Address
    codec: PeerCodec


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: MavlinkTransport, network: int) -> None:
        self.owner = owner
        self.network = network

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self.owner.receive_datagram(self.network, data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:  # e.g. ICMP port unreachable
        self.owner.send_errors += 1


def _same(protocol: _Protocol) -> _Protocol:
    return protocol


#: A fleet's telemetry arrives in bursts (every vehicle streams in step); the kernel's default
#: receive buffer (net.core.rmem_default, 208 KiB here) overflowed with 192+ vehicles at 1x,
#: a 4 MiB one lost nothing at 250 (docs/performance.md). What the station asks for by
#: default; the kernel caps a request at net.core.rmem_max (CPython's socket module has no
#: SO_RCVBUFFORCE to go past it) and Linux reports double what it granted.
RECEIVE_BUFFER_BYTES = 8 * 1024 * 1024


def _set_receive_buffer(transport: asyncio.BaseTransport, size: int | None) -> int:
    """Ask for a receive buffer of `size` bytes (None: leave the kernel's default); return
    what the kernel reports it granted (getsockopt SO_RCVBUF, on Linux double the grant)."""
    sock = transport.get_extra_info("socket")
    if size is not None:
        with contextlib.suppress(OSError):  # refused: the kernel's default stays
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


#: Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; CPython's socket module does not name it): each
#: datagram's kernel receive time as a struct timespec in its ancillary data.
SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@qq")  # struct timespec on 64-bit Linux: tv_sec, tv_nsec
_TIMESPEC_BYTES = _TIMESPEC.size
#: The largest datagram read (a UDP payload's maximum).
MAX_DATAGRAM_BYTES = 65535
#: One readiness reads at most this long (wall s) before the loop runs its other work; the
#: rest of the queue is read at the next turn (a flood cannot starve the loop).
READ_BUDGET_WALL_S = 0.05


class _SocketReader:
    """Reads one endpoint's socket (a duplicate of the asyncio transport's descriptor, whose
    own reading is paused): the whole queue at every readiness, each datagram with its kernel
    receive time, handed to the transport's protocol (so a loop that counts datagrams through
    its protocols, linktest's virtual loop, still sees every one)."""

    def __init__(self, owner: MavlinkTransport, transport: asyncio.DatagramTransport) -> None:
        self.owner = owner
        self.transport = transport
        self.loop = asyncio.get_running_loop()
        fd = transport.get_extra_info("socket").fileno()
        self.sock = socket.socket(fileno=os.dup(fd))
        self.sock.setblocking(False)
        #: Whether datagrams carry their kernel receive time: on Linux, under a loop whose
        #: clock follows the wall (on a virtual clock a wall age means nothing: it is 0).
        self.timestamps = follows_wall_clock(self.loop)
        if self.timestamps:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            except OSError:  # not Linux: the receive time is when the station read it
                self.timestamps = False
        self.ancillary_bytes = socket.CMSG_SPACE(_TIMESPEC_BYTES) if self.timestamps else 0
        getattr(transport, "pause_reading")()  # noqa: B009 - not in DatagramTransport's type
        self.loop.add_reader(self.sock.fileno(), self.read_ready)

    def read_ready(self) -> None:
        protocol = self.transport.get_protocol()
        owner = self.owner
        loop_now, unix_now = self.loop.time(), time.time()
        budget_end = time.perf_counter() + READ_BUDGET_WALL_S
        batch = 0
        while True:
            try:
                data, ancillary, _flags, addr = self.sock.recvmsg(MAX_DATAGRAM_BYTES,
                                                                  self.ancillary_bytes)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # an ICMP error from an earlier send: the rest next turn
                protocol.error_received(exc)  # type: ignore[attr-defined]
                break
            age = 0.0
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and \
                        len(payload) >= _TIMESPEC_BYTES:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    age = max(0.0, unix_now - (sec + nsec * 1e-9))
            owner.received_age_wall_s = age
            owner.received_wall_s = loop_now - age
            owner.max_received_age_wall_s = max(owner.max_received_age_wall_s, age)
            protocol.datagram_received(data, addr)  # type: ignore[attr-defined]
            batch += 1
            if time.perf_counter() > budget_end:
                break
        owner.largest_read_batch = max(owner.largest_read_batch, batch)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.loop.remove_reader(self.sock.fileno())
        self.sock.close()


class MavlinkTransport:
    """The ground station's MAVLink endpoints: open them, send by vehicle key, hear everything."""

    def __init__(
        self,
        endpoints: Sequence[Endpoint],
        on_message: Callable[[VehicleKey, Any], None],
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        takeover_after_wall_s: float = DEFAULT_TAKEOVER_AFTER_WALL_S,
        *,
        say: Callable[[str], None] | None = None,
    ) -> None:
        """`say` is told, in one line each, that a stream link is down or up again, or that a
        TCP peer connected or left (gcs.mavlink.stream_links)."""
        if not endpoints:
            raise ValueError("at least one connection URL is needed")
        self.endpoints = list(endpoints)
        self.on_message = on_message
        self.signing_key = signing_key
        self.tlog = tlog
        self.takeover_after_wall_s = takeover_after_wall_s
        self.say = say or (lambda _line: None)
        #: Per network, what sends: a UDP socket's transport or a stream link.
        self._transports: list[asyncio.DatagramTransport | StreamLink] = []
        self._peers: OrderedDict[tuple[int, Address], _Peer] = OrderedDict()
        self._fixed: set[tuple[int, Address]] = set()  # udpout addresses, never forgotten
        self.routes: dict[VehicleKey, Address] = {}
        self._route_heard_wall: dict[VehicleKey, float] = {}
        #: Every address heard claiming a key other than its route's (first seen first).
        self.conflicts: dict[VehicleKey, list[Address]] = {}
        self.on_conflict: Callable[[VehicleKey, Address, Address], None] | None = None
        self.on_route_change: Callable[[VehicleKey, Address, Address], None] | None = None
        #: Told every message from another ground station: network, address, the vehicle
        #: whose route that address is (None: none), the message (gcs.station.others).
        self.on_ground_station: Callable[[int, Address, VehicleKey | None, Any], None] | None = None
        self._route_keys: dict[tuple[int, Address], VehicleKey] = {}
        #: Told every admitted vehicle frame, as received (the forwarder, gcs.mavlink.forward).
        self.on_vehicle_frame: Callable[[VehicleKey, bytes], None] | None = None
        self.send_errors = 0
        self.peers_forgotten = 0
        #: Drops decided here, above the codecs (duplicate_sysid, no_heartbeat_yet).
        self.route_drops: dict[str, int] = {}
        #: Each link's receive buffer as getsockopt reports it (bytes; Linux: double the grant).
        self.rcvbuf_bytes: list[int] = []
        self._readers: list[_SocketReader] = []
        #: The datagram being handed on: when the kernel received it (loop clock, wall s) and
        #: how long it had waited in the queue (wall s); see the module doc.
        self.received_wall_s = wall_s()
        self.received_age_wall_s = 0.0
        #: The oldest datagram read so far (wall s in the queue), the most read at once.
        self.max_received_age_wall_s = 0.0
        self.largest_read_batch = 0

    async def open(self, rcvbuf_bytes: int | None = RECEIVE_BUFFER_BYTES) -> None:
        """Bind or connect every endpoint (EndpointError, one line, if one cannot be opened), each
        socket asking for a receive buffer of rcvbuf_bytes (None: the kernel's default); what
        each got is in `rcvbuf_bytes`, as getsockopt reports it."""
        if rcvbuf_bytes is not None and not 0 < rcvbuf_bytes < 2**31:
            raise ValueError(f"rcvbuf_bytes must be 1 to 2^31 - 1, got {rcvbuf_bytes}")
        loop = asyncio.get_running_loop()
        for network, ep in enumerate(self.endpoints):
            if ep.mode.is_stream:
                await self._open_stream(network, ep)
                continue
            protocol = _Protocol(self, network)
            local = (ep.host, ep.port) if ep.mode is EndpointMode.LISTEN else (ep.any_host, 0)
            try:
                transport, _ = await loop.create_datagram_endpoint(
                    functools.partial(_same, protocol), local_addr=local, family=ep.family
                )
                self._transports.append(transport)
                self.rcvbuf_bytes.append(_set_receive_buffer(transport, rcvbuf_bytes))
                self._readers.append(_SocketReader(self, transport))
                if ep.mode is EndpointMode.SEND:
                    self._fixed.add((network, (ep.host, ep.port)))
                    self._peer(network, (ep.host, ep.port))
            except OSError as exc:
                self.close()
                hint = ""
                if exc.errno == errno.EADDRINUSE and ep.mode is EndpointMode.LISTEN:
                    hint = (f" (udpin:// and udp:// listen on that port; to send to a ground "
                            f"station listening there, use udpout://{ep.host}:{ep.port})")
                raise EndpointError(f"cannot open {ep}: {exc.strerror or exc}{hint}") from None

    async def _open_stream(self, network: int, ep: Endpoint) -> None:
        """Open a TCP or serial link (a server binds now, EndpointError when it cannot; a
        client or serial port (re)opens itself in the background)."""
        loop = asyncio.get_running_loop()

        def on_data(address: Address, data: bytes) -> None:
            self.received_wall_s = loop.time()
            self.received_age_wall_s = 0.0
            self.receive_datagram(network, data, address)

        def on_opened(address: Address) -> None:
            self._peer(network, address).codec.reset()

        link = StreamLink(ep, on_data, on_opened, self.say)
        try:
            await link.open()
        except OSError as exc:
            self.close()
            raise EndpointError(f"cannot open {ep}: {os_reason(exc)}") from None
        self._transports.append(link)
        self.rcvbuf_bytes.append(0)
        fixed = link.fixed_address
        if fixed is not None:
            self._fixed.add((network, fixed))
            self._peer(network, fixed)

    def close(self) -> None:
        for reader in self._readers:
            reader.close()
        self._readers.clear()
        for transport in self._transports:
            transport.close()
        self._transports.clear()

    def local_port(self, network: int) -> int:
        link = self._transports[network]
        if isinstance(link, StreamLink):
            return link.local_port()
        sock = link.get_extra_info("socket")
        return int(sock.getsockname()[1])

    def stream_links(self) -> list[StreamLink]:
        """The open TCP and serial links."""
        return [link for link in self._transports if isinstance(link, StreamLink)]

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
        for reason, count in self.route_drops.items():
            total.dropped += count
            total.dropped_by_reason[reason] = total.dropped_by_reason.get(reason, 0) + count
        return total

    @property
    def peer_count(self) -> int:
        return len(self._peers)

    def _peer(self, network: int, address: Address) -> _Peer:
        slot = (network, address)
        peer = self._peers.get(slot)
        if peer is not None:
            self._peers.move_to_end(slot)
            return peer
        if len(self._peers) >= MAX_PEERS:
            self._forget_a_stranger()
        stream = network < len(self.endpoints) and self.endpoints[network].mode.is_stream
        peer = _Peer(network, address, PeerCodec(self.signing_key, stream=stream))
        self._peers[slot] = peer
        return peer

    def _forget_a_stranger(self) -> None:
        """Drop the codec of the least recently heard address that is no route (its drop
        counts are kept in `route_drops`)."""
        in_use = {(net, addr) for (net, _), addr in self.routes.items()} | self._fixed
        for slot in self._peers:
            if slot not in in_use:
                gone = self._peers.pop(slot)
                self.peers_forgotten += 1
                for reason, count in gone.codec.stats.dropped_by_reason.items():
                    self.route_drops[reason] = self.route_drops.get(reason, 0) + count
                return

    def _route_drop(self, reason: str) -> None:
        self.route_drops[reason] = self.route_drops.get(reason, 0) + 1

    def receive_datagram(self, network: int, data: bytes, address: Address) -> None:
        """One datagram (or stream read) of a network from a peer address: decoded, routed by
        (network, sysid), recorded and handed on; sans I/O, so the routing rules are tested
        by calling it (the sockets call it too)."""
        peer = self._peer(network, address)
        tlog = self.tlog
        received_us = tlog.stamp_us() if tlog is not None else 0
        for msg in peer.codec.parse(data):
            if tlog is not None:
                tlog.write(bytes(msg.get_msgbuf()), received_us)
            sysid = int(msg.get_srcSystem())
            is_gcs = sysid == GCS_SYSID or (
                msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS
            )
            if is_gcs or sysid == 0:
                if is_gcs and self.on_ground_station is not None:
                    self.on_ground_station(network, address,
                                           self._route_keys.get((network, address)), msg)
                continue
            key = VehicleKey(network, sysid)
            if not self._admit(key, address, msg):
                continue
            if self.on_vehicle_frame is not None:
                self.on_vehicle_frame(key, bytes(msg.get_msgbuf()))
            self.on_message(key, msg)

    def _admit(self, key: VehicleKey, address: Address, msg: Any) -> bool:
        """Whether a message from this address speaks for this key (see the module doc)."""
        now = wall_s()
        route = self.routes.get(key)
        if route is None:
            if msg.get_type() != "HEARTBEAT" or msg.get_srcComponent() != 1:
                self._route_drop("no_heartbeat_yet")
                return False  # a vehicle's route starts with its autopilot's heartbeat
            self._set_route(key, address)
        elif route != address:
            silent = now - self._route_heard_wall.get(key, now)
            if silent <= self.takeover_after_wall_s or msg.get_type() != "HEARTBEAT":
                self._route_drop("duplicate_sysid")
                seen = self.conflicts.setdefault(key, [])
                if address not in seen:
                    seen.append(address)
                    if self.on_conflict is not None:
                        self.on_conflict(key, route, address)
                return False
            self._set_route(key, address)
            if self.on_route_change is not None:
                self.on_route_change(key, route, address)
        self._route_heard_wall[key] = now
        return True

    def _set_route(self, key: VehicleKey, address: Address) -> None:
        old = self.routes.get(key)
        if old is not None and self._route_keys.get((key.network, old)) == key:
            del self._route_keys[(key.network, old)]
        self.routes[key] = address
        self._route_keys[(key.network, address)] = key

    def send(self, key: VehicleKey, msg: Any) -> bool:
        """Send to one vehicle; False when no route to it is known yet."""
        network, _ = key
        address = self.routes.get(key)
        if address is None or network >= len(self._transports):
            return False
        self._send_to(network, address, msg)
        return True

    def send_frame(self, key: VehicleKey, frame: bytes) -> bool:
        """Send an already encoded frame (one a second ground station sent, forwarded) to
        one vehicle's route; False when no route to it is known."""
        network, _ = key
        address = self.routes.get(key)
        if address is None or network >= len(self._transports):
            return False
        if self.tlog is not None:
            self.tlog.write(frame)
        try:
            self._transports[network].sendto(frame, address)
        except OSError:
            self.send_errors += 1
        return True

    def broadcast(self, msg: Any) -> None:
        """Send to every known vehicle's address and to the udpout addresses, never to a
        stranger (each address with its own codec and sequence)."""
        targets = {(net, addr) for (net, _), addr in self.routes.items()} | self._fixed
        for network, address in sorted(targets):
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
