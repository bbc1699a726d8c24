"""The asyncio adapter: UDP endpoints of every vehicle, and the loop that paces the world.

(A vehicle's GCS channel may instead be a TCP server or a serial line, as an ArduPilot SITL's
or a telemetry radio's: `ChannelPlan.tcp_base_port`, `ChannelPlan.serial`,
vehicle_sim.stream_links.)

Each vehicle has two MAVLink channels, as PX4 SITL: the GCS channel (sends to the GCS port,
14550 by default) and the offboard-API channel (sends to api_base_port + instance, 14540 + i by
default). A channel answers whoever last sent it a valid MAVLink message. Another system's
HEARTBEAT heard on one channel is forwarded, byte for byte, on the vehicle's other channels, as
PX4 SITL's MAVLink instances do (`-f`, MAV_HB_FORW_EN = 1): a ground station on the API link is
seen on the GCS link, and the other way round. Datagrams are parsed
by the channel's `ChannelCodec`; the autopilot's replies and telemetry are encoded per channel
and sent as few datagrams as fit. (The command line and its messages still say "link" for a
channel, `--no-api-links`, "GCS link -> host:port": that is what its users type and read.)

Pacing: `run()` keeps simulated time at speed x wall time. When the world falls behind it
steps as fast as it can, yielding to the event loop between ticks so that input is never
starved; the lag is measured and reported.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

from linkwire.codec import CodecStats, DropReason
from linkwire.fdstream import os_reason
from vehicle_sim.autopilot.core import Autopilot
from vehicle_sim.channels import ALL_CHANNELS, Channel
from vehicle_sim.codec import ChannelCodec, OutMsg, SigningConfig
from vehicle_sim.faults import ChannelFaults, FaultConfig
from vehicle_sim.stream_links import TCP_INSTANCE_STRIDE, SerialLink, StreamSink, TcpServerLink
from vehicle_sim.world import World

#: Ticks stepped back to back before yielding to the event loop when behind.
MAX_TICKS_PER_SLICE = 8
#: A process stopped this long (wall s) did not run its world meanwhile: it resumes where it
#: stood, as a paused simulator does, instead of racing through the backlog at full CPU.
STALL_WALL_S = 0.25


@dataclass(frozen=True)
class ChannelPlan:
    """Where the channels of a fleet bind and send."""

    bind_host: str = "127.0.0.1"
    gcs_host: str = "127.0.0.1"
    gcs_port: int = 14550
    gcs_local_base_port: int = 18570  # 0 = ephemeral
    api_host: str = "127.0.0.1"
    api_base_port: int = 14540
    api_local_base_port: int = 14580  # 0 = ephemeral
    api_channels: bool = True
    #: The GCS channels as TCP servers on tcp_base_port + 10 x instance (0: ephemeral), as
    #: ArduPilot SITL's; None: UDP to gcs_host:gcs_port.
    tcp_base_port: int | None = None
    #: The GCS channels over serial lines: "pty" (one made per vehicle) or one device per
    #: vehicle, at `baud`; None: not serial.
    serial: tuple[str, ...] | None = None
    baud: int = 57600

    def tcp_port(self, instance: int) -> int:
        """Where instance's GCS channel listens with `tcp_base_port` (0: the OS chooses)."""
        base = self.tcp_base_port or 0
        return 0 if base == 0 else base + TCP_INSTANCE_STRIDE * instance

    def gcs_local_port(self, instance: int) -> int:
        return 0 if self.gcs_local_base_port == 0 else self.gcs_local_base_port + instance

    def api_local_port(self, instance: int) -> int:
        return 0 if self.api_local_base_port == 0 else self.api_local_base_port + instance

    def api_remote_port(self, instance: int) -> int:
        return self.api_base_port + instance

    def api_channel_enabled(self, instance: int) -> bool:
        """False when instance's API port would be the GCS port (a second GCS feed)."""
        return self.api_channels and not (
            self.api_host == self.gcs_host and self.api_remote_port(instance) == self.gcs_port
        )

    def check(self, first_instance: int, count: int) -> list[str]:
        """Port problems of this plan (empty when fine), as one-line messages."""
        problems: list[str] = []
        instances = range(first_instance, first_instance + count)
        if self.tcp_base_port:
            last = first_instance + count - 1
            if self.tcp_port(last) > 65535:
                problems.append(f"instance {last}'s TCP port {self.tcp_port(last)} "
                                f"(--tcp-base-port + 10 x instance) is outside 1-65535")
        if self.serial is not None and self.serial != ("pty",) and len(self.serial) != count:
            problems.append(f"--serial names {len(self.serial)} device(s) for {count} "
                            "vehicle(s): one per vehicle, or pty")
        local: dict[int, str] = {}
        for i in instances:
            for port, what in (
                (self.gcs_local_port(i), f"instance {i}'s GCS link"),
                (self.api_local_port(i) if self.api_channel_enabled(i) else 0,
                 f"instance {i}'s API link"),
            ):
                if port == 0:
                    continue
                if not 0 < port < 65536:
                    problems.append(f"{what} would bind port {port}, outside 1-65535")
                elif port in local:
                    problems.append(f"{what} and {local[port]} would both bind port {port}")
                else:
                    local[port] = what
        targets = {self.gcs_port: "the GCS port"}
        for i in instances:
            if self.api_channel_enabled(i):
                targets.setdefault(self.api_remote_port(i), f"instance {i}'s API port")
        for port, what in targets.items():
            if not 0 < port < 65536:
                problems.append(f"{what} {port} is outside 1-65535")
            elif port in local:
                problems.append(
                    f"{what} {port} is also {local[port]}'s local port (use "
                    "--api-local-base-port 0 / --gcs-local-base-port 0 for ephemeral ports)"
                )
        return problems[:3]


@dataclass
class FleetStats:
    """The pacing and sending of a fleet (its exit summary line; rx is per channel codec)."""

    wall_start_s: float = 0.0
    sim_start_s: float = 0.0
    max_lag_s: float = 0.0
    stalls: int = 0  # the process was stopped (SIGSTOP, a swapped machine) and resumed
    datagrams_sent: int = 0
    messages_sent: int = 0
    send_errors: int = 0


class VehicleChannel(asyncio.DatagramProtocol):
    """One MAVLink channel (a UDP endpoint) of one vehicle."""

    def __init__(
        self,
        server: FleetServer,
        autopilot: Autopilot,
        *,
        channel: Channel,
        default_remote: tuple[str, int],
        signing: SigningConfig | None,
        faults: ChannelFaults | None,
        stream: bool = False,
    ) -> None:
        """`stream`: the channel is a byte stream (TCP, serial): `stream_link` sends it."""
        self.server = server
        self.autopilot = autopilot
        self.channel = channel
        #: Whom it sends to (None: nobody yet, quiet until someone talks to it).
        self.remote: tuple[str, int] | None = default_remote
        self.codec = ChannelCodec(autopilot.sysid, 1, signing, stream=stream)
        self.faults = faults
        self.transport: asyncio.DatagramTransport | None = None
        self.stream_link: StreamSink | None = None
        #: Valid MAVLink messages that reached the autopilot here (after the channel's faults),
        #: and messages it sent here (before them).
        self.messages_received = 0
        self.messages_sent = 0

    # asyncio callbacks -------------------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        faults = self.faults
        if faults is None:
            self._receive(data, addr)
            return
        copies = faults.copies()
        for _ in range(copies):
            if faults.latency_s > 0:
                self.server.later(faults.latency_s, self._receive, data, addr)
            else:
                self._receive(data, addr)

    def error_received(self, exc: Exception) -> None:
        self.server.stats.send_errors += 1

    def stream_restarted(self) -> None:
        """A new stream peer (a TCP reconnect): forget a partial frame the old one left."""
        self.codec.link.reset()

    # the channel -------------------------------------------------------------------------------
    def _receive(self, data: bytes, addr: Any) -> None:
        try:
            msgs = self.codec.parse_datagram(data)
        except Exception:  # never let hostile input reach the event loop
            self.codec.rx.drop(DropReason.UNPARSEABLE)
            msgs = []
        ap = self.autopilot
        ap.comm_errors = self.server.vehicle_rx_dropped(ap)
        if not msgs:
            return
        if isinstance(addr, tuple) and len(addr) >= 2:
            self.remote = (str(addr[0]), int(addr[1]))
        self.messages_received += len(msgs)
        t = self.server.world.time_s
        for m in msgs:
            try:
                ap.handle(m, self.channel, t)
            except Exception as exc:  # a bug must not take the fleet down; count and log once
                self.server.handler_error(ap, m, exc)
            if m.get_type() == "HEARTBEAT" and m.get_srcSystem() != ap.sysid:
                self.server.forward_heartbeat(ap, self.channel, bytes(m.get_msgbuf()))
        self.server.flush(ap)

    def send_msgs(self, msgs: list[OutMsg]) -> None:
        transport = self.transport
        if self.stream_link is None and (transport is None or transport.is_closing()):
            return
        stats = self.server.stats
        for dgram in self.codec.encode_datagrams(msgs):
            copies = 1 if self.faults is None else self.faults.copies()
            for _ in range(copies):
                if self.faults is not None and self.faults.latency_s > 0:
                    self.server.later(self.faults.latency_s, self._sendto, dgram)
                else:
                    self._sendto(dgram)
            stats.datagrams_sent += 1
        stats.messages_sent += len(msgs)
        self.messages_sent += len(msgs)

    def send_frame(self, frame: bytes) -> None:
        """Send a frame another system sent (a forwarded HEARTBEAT), as it came."""
        self._sendto(frame)
        self.server.stats.datagrams_sent += 1

    def _sendto(self, dgram: bytes) -> None:
        if self.stream_link is not None:
            self.stream_link.write(dgram)  # dropped (and counted) while nobody is connected
            return
        transport = self.transport
        if transport is None or transport.is_closing() or self.remote is None:
            return
        try:
            transport.sendto(dgram, self.remote)
        except OSError:
            self.server.stats.send_errors += 1


def _factory(endpoint: VehicleChannel) -> Callable[[], VehicleChannel]:
    return lambda: endpoint


class FleetServer:
    """All vehicle channels of one world, and the clock that paces it."""

    def __init__(
        self,
        world: World,
        plan: ChannelPlan,
        *,
        speed: float = 1.0,
        signing_key: bytes | None = None,
        faults: FaultConfig | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if not speed > 0:
            raise ValueError(f"--speed must be positive, got {speed:g}")
        self.world = world
        self.plan = plan
        self.speed = speed
        self.signing_key = signing_key
        self.faults = faults or FaultConfig()
        self.log = log or world.log
        self.channels: list[list[VehicleChannel]] = []
        self.stats = FleetStats()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._handler_errors = 0

    # --- setup ---------------------------------------------------------------------------------
    async def open(self) -> None:
        """Bind every channel (raises OSError with the port when one cannot bind)."""
        loop = asyncio.get_running_loop()
        self._loop = loop
        plan = self.plan
        first = self.world.cfg.first_instance
        for row, ap in enumerate(self.world.autopilots):
            instance = first + row
            vehicle_channels: list[VehicleChannel] = []
            endpoints: list[tuple[Channel, tuple[str, int], int]] = [
                (Channel.GCS, (plan.gcs_host, plan.gcs_port), plan.gcs_local_port(instance))
            ]
            if plan.api_channel_enabled(instance):
                endpoints.append(
                    (Channel.API, (plan.api_host, plan.api_remote_port(instance)),
                     plan.api_local_port(instance))
                )
            for channel, remote, local_port in endpoints:
                signing = (
                    SigningConfig(self.signing_key, link_id=int(channel))
                    if self.signing_key is not None
                    else None
                )
                faults = (
                    ChannelFaults(self.faults, ap.sysid, channel)
                    if self.faults.applies_to(ap.sysid)
                    else None
                )
                stream = channel is Channel.GCS and (plan.tcp_base_port is not None
                                                     or plan.serial is not None)
                endpoint = VehicleChannel(self, ap, channel=channel, default_remote=remote,
                                          signing=signing, faults=faults, stream=stream)
                if stream:
                    await self._open_stream(endpoint, row, instance)
                    vehicle_channels.append(endpoint)
                    continue
                try:
                    await loop.create_datagram_endpoint(
                        _factory(endpoint), local_addr=(plan.bind_host, local_port)
                    )
                except OSError as exc:
                    self.close()
                    raise OSError(
                        f"cannot bind {plan.bind_host}:{local_port} for sysid {ap.sysid}: "
                        f"{exc.strerror or exc}"
                    ) from None
                vehicle_channels.append(endpoint)
            self.channels.append(vehicle_channels)

    async def _open_stream(self, endpoint: VehicleChannel, row: int, instance: int) -> None:
        """Open a vehicle's GCS channel as a TCP server or a serial line (OSError naming it)."""
        plan = self.plan
        if plan.serial is None:
            tcp = TcpServerLink(endpoint)
            port = plan.tcp_port(instance)
            try:
                await tcp.open(plan.bind_host, port)
            except OSError as exc:
                self.close()
                raise OSError(f"cannot listen on TCP {plan.bind_host}:{port} for sysid "
                              f"{endpoint.autopilot.sysid}: {os_reason(exc)}") from None
            endpoint.stream_link = tcp
            return
        serial = SerialLink(endpoint, self.log)
        try:
            if plan.serial == ("pty",):
                serial.open_pty()
            else:
                serial.open_device(plan.serial[row], plan.baud)
        except OSError as exc:
            self.close()
            raise OSError(f"cannot open serial {serial.path or plan.serial[row]} for sysid "
                          f"{endpoint.autopilot.sysid}: {os_reason(exc)}") from None
        endpoint.stream_link = serial

    def link_lines(self) -> list[str]:
        """Where each stream GCS channel is (a TCP server's port, a pty's path), one line per
        vehicle, for whoever connects the ground station."""
        return [f"sysid {endpoint.autopilot.sysid} GCS link: {endpoint.stream_link.describe()}"
                for vehicle_channels in self.channels for endpoint in vehicle_channels
                if endpoint.stream_link is not None]

    def close(self) -> None:
        for vehicle_channels in self.channels:
            for endpoint in vehicle_channels:
                if endpoint.transport is not None:
                    endpoint.transport.close()
                if endpoint.stream_link is not None:
                    endpoint.stream_link.close()

    def later(self, delay_wall_s_sim: float, fn: Callable[..., None], *args: Any) -> None:
        """Run fn after a simulated delay (converted to wall time by the speed)."""
        loop = self._loop
        if loop is None:
            return
        delay = 0.0 if math.isinf(self.speed) else delay_wall_s_sim / self.speed
        loop.call_later(delay, fn, *args)

    # --- output --------------------------------------------------------------------------------
    def flush(self, ap: Autopilot) -> None:
        """Send what an autopilot queued, per channel."""
        out = ap.outbox
        if not out:
            return
        ap.outbox = []
        channels = self.channels[ap.row]
        if len(channels) == 1:
            channels[0].send_msgs([m for ch, m in out if ch in (ALL_CHANNELS, Channel.GCS)])
            return
        per_channel: list[list[OutMsg]] = [[] for _ in channels]
        for ch, m in out:
            if ch == ALL_CHANNELS:
                for lst in per_channel:
                    lst.append(m)
            elif 0 <= ch < len(per_channel):
                per_channel[ch].append(m)
        for endpoint, lst in zip(channels, per_channel, strict=True):
            if lst:
                endpoint.send_msgs(lst)

    def forward_heartbeat(self, ap: Autopilot, channel: Channel, frame: bytes) -> None:
        """Another system's HEARTBEAT heard on one channel, on to the vehicle's others."""
        for endpoint in self.channels[ap.row] if ap.row < len(self.channels) else ():
            if endpoint.channel != channel:
                endpoint.send_frame(frame)

    def flush_all(self) -> None:
        for ap in self.world.autopilots:
            if ap.outbox:
                self.flush(ap)

    # --- accounting ----------------------------------------------------------------------------
    def vehicle_rx_dropped(self, ap: Autopilot) -> int:
        return sum(endpoint.codec.rx.dropped for endpoint in self.channels[ap.row])

    def rx_totals(self) -> CodecStats:
        total = CodecStats()
        for vehicle_channels in self.channels:
            for endpoint in vehicle_channels:
                total.add(endpoint.codec.rx)
        return total

    def fault_totals(self) -> tuple[int, int]:
        """Datagrams the injected faults (--loss, --duplicate) dropped and duplicated."""
        faults = [e.faults for vc in self.channels for e in vc if e.faults is not None]
        return sum(f.dropped for f in faults), sum(f.duplicated for f in faults)

    def handler_error(self, ap: Autopilot, msg: Any, exc: Exception) -> None:
        self._handler_errors += 1
        if self._handler_errors <= 3:
            self.log(f"sysid {ap.sysid}: error handling {msg.get_type()}: "
                     f"{type(exc).__name__}: {exc}")

    # --- the clock -----------------------------------------------------------------------------
    async def run(self, stop: asyncio.Event, duration_sim_s: float | None = None) -> None:
        """Pace the world at `speed` until `stop` is set (or a simulated duration passed)."""
        loop = asyncio.get_running_loop()
        world = self.world
        tick = world.tick_dt_s
        stats = self.stats
        wall0 = loop.time()
        sim0 = world.time_s
        stats.wall_start_s = time.perf_counter()
        stats.sim_start_s = sim0
        speed = self.speed
        self.flush_all()
        last_wake = loop.time()
        while not stop.is_set():
            if duration_sim_s is not None and world.time_s - sim0 >= duration_sim_s - 1e-9:
                break
            now = loop.time()
            if now - last_wake > STALL_WALL_S and not math.isinf(speed):
                # Stopped: the world did not run meanwhile; no catch-up burst.
                stats.stalls += 1
                wall0 = now - (world.time_s - sim0) / speed
            last_wake = now
            target = math.inf if math.isinf(speed) else sim0 + (now - wall0) * speed
            n = 0
            while world.time_s + 0.5 * tick <= target and n < MAX_TICKS_PER_SLICE:
                world.tick()
                self.flush_all()
                n += 1
                if duration_sim_s is not None and world.time_s - sim0 >= duration_sim_s - 1e-9:
                    break
            if not math.isinf(speed):
                lag = target - world.time_s
                if world.time_s - sim0 > 1.0:
                    stats.max_lag_s = max(stats.max_lag_s, lag)
            if n == MAX_TICKS_PER_SLICE:
                await asyncio.sleep(0)  # behind (or as fast as possible): let I/O in
                continue
            if math.isinf(speed):
                await asyncio.sleep(0)
                continue
            wake = wall0 + (world.time_s + tick - sim0) / speed
            await asyncio.sleep(max(wake - loop.time(), 0.0))

    def realtime_factor(self) -> float:
        wall = time.perf_counter() - self.stats.wall_start_s
        sim = self.world.time_s - self.stats.sim_start_s
        return sim / wall if wall > 0 else 0.0
