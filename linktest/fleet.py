"""`SimFleet`: link-sim's real autopilots in the test's own event loop, on real UDP sockets.

The fleet is link-sim's `World` and `FleetServer` (the code behind `link-sim fleet`), built in
process: no subprocess, no port chosen twice. Every vehicle's GCS channel binds port 0 on
loopback (the OS chooses, the port is read back) and sends to the ground station it is given
(`attach`, which `Mission` calls once the station has bound its own port 0). The offboard-API
channels (PX4 SITL's 14540 + i) are off unless asked for (`api_channels=True`), each then on a
port of its own the OS chose (`SimVehicle.api_port`, for MAVSDK's `udpout://`).

Faults at run time (`SimVehicle.inject`, `SimFleet.inject` for all) act where link-sim acts on
them: the network faults in the vehicle's channels (seeded, as `link-sim --loss`), the others
in the autopilot (the same state MAV_CMD_INJECT_FAILURE sets). docs/scripted-tests.md lists
them.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import math
from collections.abc import Coroutine
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from linktest.errors import NotEnteredError
from linktest.faults import CLEARABLE, PX4_ONLY, Fault, as_fault
from linkwire.modes import AutopilotKind
from vehicle_sim.autopilot.core import Autopilot
from vehicle_sim.autopilot.failures import MOTOR_SLOTS
from vehicle_sim.autopilot.registry import PERSONALITIES
from vehicle_sim.codec import ChannelCodec
from vehicle_sim.estimator import PRESETS
from vehicle_sim.faults import ChannelFaults, FaultConfig
from vehicle_sim.positions import fleet_positions
from vehicle_sim.udp import ChannelPlan, FleetServer, VehicleChannel
from vehicle_sim.world import World, WorldConfig

#: The plan's placeholder remote: the channels are made quiet (remote None) once bound.
_NOWHERE = ("127.0.0.1", 9)


class FleetState(enum.Enum):
    """Where a `SimFleet` is in its `async with`."""

    CREATED = "created"  # made, its sockets not yet bound
    OPEN = "open"  # inside `async with`: bound, flying once a station is attached
    CLOSED = "closed"  # its `async with` ended: the sockets are closed


#: How long a rebooting autopilot is silent by default (s; PX4 SITL boots in ~2-5 s).
REBOOT_DOWN_S = 3.0


@dataclass
class _NetFaults:
    loss_pct: float = 0.0
    latency_ms: float = 0.0


class SimVehicle:
    """One vehicle of a `SimFleet`: its autopilot, its channels, its faults."""

    def __init__(self, fleet: SimFleet, row: int) -> None:
        self.fleet = fleet
        self.row = row
        self.killed = False
        self.rebooting = False
        self.reboots = 0
        self._net = _NetFaults()
        self.faults: set[Fault] = set()

    @property
    def autopilot(self) -> Autopilot:
        return self.fleet.world.autopilots[self.row]

    @property
    def sysid(self) -> int:
        return self.autopilot.sysid

    @property
    def channels(self) -> list[VehicleChannel]:
        """Its channels (NotEnteredError outside the fleet's `async with`)."""
        self.fleet.require_open(f"sysid {self.sysid}")
        return self.fleet.server.channels[self.row]

    @property
    def gcs_port(self) -> int:
        """The local port of its GCS channel (the OS chose it)."""
        return _local_port(self.channels[0])

    @property
    def api_port(self) -> int | None:
        """The local port of its offboard-API channel (None without one)."""
        return _local_port(self.channels[1]) if len(self.channels) > 1 else None

    @property
    def position_ned_m(self) -> NDArray[np.float64]:
        """Its true position (north, east, down; metres from the fleet's origin)."""
        return np.asarray(self.fleet.world.fleet.pos_ned_m[self.row], dtype=np.float64).copy()

    @property
    def messages(self) -> dict[str, int]:
        """Its GCS channel's MAVLink messages: `sent` by its autopilot (before the network
        faults drop any), `received` by it (valid, after them); since the fleet opened."""
        channels = self.fleet.server.channels
        if self.row >= len(channels):  # not opened yet
            return {"sent": 0, "received": 0}
        gcs = channels[self.row][0]
        return {"sent": gcs.messages_sent, "received": gcs.messages_received}

    def set_param(self, name: str, value: float) -> None:
        """Set one of its autopilot's parameters now, as PARAM_SET would (ValueError when the
        autopilot refuses it: unknown, read-only, out of range)."""
        refused = self.autopilot.params.set(name, value)
        if refused is not None:
            raise ValueError(f"sysid {self.sysid}: {refused}")

    def param(self, name: str) -> float:
        """One of its autopilot's parameters (KeyError: no such parameter)."""
        return self.autopilot.params.get(name)

    def inject(self, fault: Fault | str, value: float | None = None, *,
               from_deg: float = 0.0) -> None:
        """Break something in this vehicle now: a `Fault` or its name (`"kill"`); ValueError
        for an absurd value, NotEnteredError outside the fleet's `async with`. `from_deg` is
        where a WIND blows from (degrees clockwise from north)."""
        fault = as_fault(fault)
        _check_number(fault, "value", value)
        _check_number(fault, "from_deg", from_deg)
        self.fleet.require_open(f"sysid {self.sysid}: inject({fault.value!r})")
        if self.killed:
            raise ValueError(f"sysid {self.sysid} was killed: nothing more to break")
        if self.rebooting:
            raise ValueError(f"sysid {self.sysid} is rebooting: break it once it is back")
        if fault in PX4_ONLY and self.autopilot.personality.kind is not AutopilotKind.PX4:
            raise ValueError(f"{fault.value}: link-sim's ArduCopter has no EKF or battery "
                             "failsafe to answer it (docs/scripted-tests.md, Limits)")
        ap = self.autopilot
        f = ap.failures
        match fault:
            case Fault.LINK_DOWN:
                f.link_off = True
            case Fault.PACKET_LOSS:
                self._net.loss_pct = _in_range(fault, value, 0.0, 100.0)
                self._apply_net()
            case Fault.LATENCY:
                self._net.latency_ms = _in_range(fault, value, 0.0, 60_000.0)
                self._apply_net()
            case Fault.GPS_LOSS:
                if f.gps_off_since_s is None:
                    f.gps_off_since_s = ap.t_s
            case Fault.MOTOR_FAILURE:
                motor = 1 if value is None else _in_range(fault, value, 1, MOTOR_SLOTS)
                if motor != int(motor):
                    raise ValueError(f"{fault.value}: the motor is a whole number 1-8")
                f.motor_stop_mask |= 1 << (int(motor) - 1)
                if ap.params.spec("CA_FAILURE_MODE") is not None:
                    ap.params.set("CA_FAILURE_MODE", 1)  # PX4 applies the stop only then
            case Fault.LOW_BATTERY:
                f.battery_empty = True
            case Fault.WIND:
                speed = _in_range(fault, value, 0.0, 40.0)
                if not math.isfinite(from_deg):
                    raise ValueError(f"{fault.value}: from_deg must be a number of degrees")
                towards = math.radians(from_deg + 180.0)  # it blows from there, towards here
                self.fleet.world.set_wind(self.row, (speed * math.cos(towards),
                                                     speed * math.sin(towards)))
            case Fault.REFUSE_LATCH:
                f.latch_refused = True
            case Fault.REBOOT:
                down_s = REBOOT_DOWN_S if value is None else _in_range(fault, value, 0.0, 600.0)
                self._reboot(down_s)
            case Fault.KILL:
                self.killed = True
                for channel in self.channels:
                    if channel.transport is not None:
                        channel.transport.close()
        self.faults.add(fault)
        self.fleet.log(f"t={self.fleet.time_s:.2f} s: sysid {self.sysid}: injected "
                       f"{fault.value}" + ("" if value is None else f" {value:g}"))

    def _reboot(self, down_s: float) -> None:
        """The autopilot goes down now (silent, motors off: in the air it falls) and a new one
        boots down_s later (simulated), disarmed, its clock from zero, where the airframe is."""
        ap = self.autopilot
        ap.failures.link_off = True  # first: nothing more leaves it, not even a last word
        ap.cut_motors("Rebooting")
        self.rebooting = True

        async def boot() -> None:
            await asyncio.sleep(down_s / self.fleet.speed)
            if self.killed:
                return
            new = self.fleet.world.reboot(self.row)
            for channel in self.channels:
                channel.autopilot = new
                channel.codec = ChannelCodec(new.sysid, 1, channel.codec.signing)
            self.rebooting = False
            self.reboots += 1
            self.fleet.log(f"t={self.fleet.time_s:.2f} s: sysid {self.sysid}: booted again")

        self.fleet.spawn(boot())

    def clear(self, fault: Fault | str) -> None:
        """Undo an injected fault (not KILL, not REBOOT): a `Fault` or its name."""
        fault = as_fault(fault)
        self.fleet.require_open(f"sysid {self.sysid}: clear({fault.value!r})")
        if fault not in CLEARABLE:
            raise ValueError(f"{fault.value} cannot be undone")
        f = self.autopilot.failures
        match fault:
            case Fault.LINK_DOWN:
                f.link_off = f.link_cut_pending = False
            case Fault.PACKET_LOSS:
                self._net.loss_pct = 0.0
                self._apply_net()
            case Fault.LATENCY:
                self._net.latency_ms = 0.0
                self._apply_net()
            case Fault.GPS_LOSS:
                f.gps_off_since_s = None
            case Fault.MOTOR_FAILURE:
                f.motor_stop_mask = 0
            case Fault.LOW_BATTERY:
                f.battery_empty = False
            case Fault.WIND:
                self.fleet.world.set_wind(self.row, (0.0, 0.0))
            case Fault.REFUSE_LATCH:
                f.latch_refused = False
        self.faults.discard(fault)
        self.fleet.log(f"t={self.fleet.time_s:.2f} s: sysid {self.sysid}: cleared "
                       f"{fault.value}")

    def _apply_net(self) -> None:
        cfg = FaultConfig(loss_pct=self._net.loss_pct, latency_ms=self._net.latency_ms,
                          seed=self.fleet.seed)
        for channel in self.channels:
            channel.faults = ChannelFaults(cfg, self.sysid, int(channel.channel)) \
                if cfg.active else None


def _in_range(fault: Fault, value: float | None, lo: float, hi: float) -> float:
    if value is None or not math.isfinite(value) or not lo <= value <= hi:
        raise ValueError(f"{fault.value} needs a value in [{lo:g}, {hi:g}], got {value}")
    return float(value)


def _check_number(fault: Fault, name: str, value: object) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise TypeError(f"{fault.value}: {name} is a number, got {type(value).__name__} "
                        f"{value!r}")


def _local_port(channel: VehicleChannel) -> int:
    transport = channel.transport
    if transport is None:
        raise NotEnteredError(f"sysid {channel.autopilot.sysid}: the SimFleet is not open")
    return int(transport.get_extra_info("sockname")[1])


class SimFleet:
    """A simulated fleet in this event loop (an async context manager).

    `speed` is the fleet's pace against the loop's clock: 1 on the virtual clock (simulated
    time is the loop's time) and for real-time runs; X for an X-times-real-time run on the
    wall clock.
    """

    def __init__(self, count: int = 4, *, autopilot: str = "px4", seed: int = 1,
                 positions: Path | NDArray[np.float64] | None = None, speed: float = 1.0,
                 latches: bool = True, capture_distance_m: float = 0.10,
                 estimator_noise: str = "off", loss_pct: float = 0.0,
                 latency_ms: float = 0.0, api_channels: bool = False) -> None:
        if autopilot not in PERSONALITIES:
            raise ValueError(f"autopilot must be one of {', '.join(PERSONALITIES)}, "
                             f"got {autopilot!r}")
        if estimator_noise not in PRESETS:
            raise ValueError(f"estimator_noise must be one of {', '.join(PRESETS)}, "
                             f"got {estimator_noise!r}")
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a positive number, got {speed}")
        self.count = count
        self.seed = seed
        self.speed = speed
        self.autopilot_kind: AutopilotKind = PERSONALITIES[autopilot].kind
        if isinstance(positions, Path):
            start = fleet_positions(count, 0, seed, positions)
        elif positions is not None:
            start = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
            if start.shape[0] != count:
                raise ValueError(f"{start.shape[0]} start positions for {count} vehicles")
        else:
            start = fleet_positions(count, 0, seed, None)
        preset = PRESETS[estimator_noise]
        estimator = None if preset is None else replace(preset, seed=seed)
        self.lines: list[str] = []  # link-sim's log (latches, collisions, injected faults)
        self.world = World(start, WorldConfig(
            personality=PERSONALITIES[autopilot], latches=latches,
            capture_distance_m=capture_distance_m, estimator=estimator,
            unix_epoch_at_start_s=1.7e9), log=self.lines.append)
        plan = ChannelPlan(gcs_host=_NOWHERE[0], gcs_port=_NOWHERE[1], gcs_local_base_port=0,
                           api_local_base_port=0, api_host="127.0.0.1",
                           api_base_port=_NOWHERE[1] + 1, api_channels=api_channels)
        self.server = FleetServer(self.world, plan, speed=speed, faults=FaultConfig(
            loss_pct=loss_pct, latency_ms=latency_ms, seed=seed))
        self.vehicles = [SimVehicle(self, row) for row in range(count)]
        self._stop = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._work: set[asyncio.Task[None]] = set()
        self.attached_to: tuple[str, int] | None = None
        self.state = FleetState.CREATED
        #: The Mission flying it now (its out_dir), set and cleared by `Mission`.
        self.flown_by: Path | None = None

    # --- the context ---------------------------------------------------------------------
    async def __aenter__(self) -> SimFleet:
        if self.state is not FleetState.CREATED:
            raise NotEnteredError(f"this SimFleet is {self.state.value}: a SimFleet opens "
                                  "once, make a new one for another `async with`")
        await self.server.open()
        self.state = FleetState.OPEN
        for vehicle in self.vehicles:
            for channel in vehicle.channels:
                channel.remote = None  # quiet until attached (GCS) or talked to (API)
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.close()

    async def close(self) -> None:
        if self.state is FleetState.OPEN:
            self.state = FleetState.CLOSED
        self._stop.set()
        for task in list(self._work):
            task.cancel()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self.server.close()

    def attach(self, gcs_address: tuple[str, int] | None) -> None:
        """Send every GCS channel to this ground station and start the world's clock (None:
        no ground station, the GCS channels answer whoever talks to them first)."""
        self.attached_to = gcs_address
        for vehicle in self.vehicles:
            vehicle.channels[0].remote = gcs_address
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(
                self.server.run(self._stop), name="link-sim world")

    def require_open(self, what: str) -> None:
        """NotEnteredError naming `what` unless the fleet is inside its `async with`."""
        if self.state is FleetState.CREATED:
            raise NotEnteredError(
                f"{what}: the SimFleet is not started: enter it first (`async with "
                "SimFleet(...) as fleet:`; the plugin enters its sim_fleet fixture around an "
                "async test)")
        if self.state is FleetState.CLOSED:
            raise NotEnteredError(f"{what}: the SimFleet is closed (its `async with` ended)")

    # --- looking in ----------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """The world's simulated time (s)."""
        return self.world.time_s

    @property
    def collisions(self) -> int:
        """True contacts between vehicles of different groups (link-sim's count)."""
        return self.world.collisions

    def vehicle(self, sysid: int) -> SimVehicle:
        """The vehicle with this sysid (instance + 1)."""
        for v in self.vehicles:
            if v.sysid == sysid:
                return v
        raise ValueError(f"no vehicle with sysid {sysid}: this fleet has sysids "
                         f"1-{self.count}")

    def inject(self, fault: Fault | str, value: float | None = None, *,
               from_deg: float = 0.0) -> None:
        """Break the same thing in every vehicle that is still alive (a WIND: the same wind
        over the whole fleet); a `Fault` or its name."""
        fault = as_fault(fault)
        self.require_open(f"inject({fault.value!r})")
        for v in self.vehicles:
            if not v.killed:
                v.inject(fault, value, from_deg=from_deg)

    def log(self, line: str) -> None:
        self.lines.append(line)

    def spawn(self, work: Coroutine[Any, Any, None]) -> None:
        """Run work beside the world until the fleet closes (then it is cancelled)."""
        task = asyncio.get_running_loop().create_task(work)
        self._work.add(task)
        task.add_done_callback(self._work.discard)
