"""An in-memory ground station for a World: MAVLink in and out without sockets or a clock.

For tests and tools that want the real message path (client encode -> vehicle parser ->
autopilot -> vehicle encoder -> client parser) but simulated time only: `run(seconds)` ticks
the world and decodes everything the vehicles sent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.channels import ALL_CHANNELS, Channel
from vehicle_sim.codec import ChannelCodec
from vehicle_sim.world import World


@dataclass
class Received:
    t_s: float
    channel: int
    sysid: int
    msg: Any


class LoopbackGcs:
    """A ground station wired straight to every autopilot of a world."""

    def __init__(self, world: World, sysid: int = 255, compid: int = 190) -> None:
        self.world = world
        self.client = mavlink.MAVLink(None, sysid, compid)
        self.client.robust_parsing = True
        self._parser = mavlink.MAVLink(None, sysid, compid)
        self._parser.robust_parsing = True
        n_channels = world.cfg.channel_count
        self.vehicle_codecs = [
            [ChannelCodec(ap.sysid, 1) for _ in range(n_channels)] for ap in world.autopilots
        ]
        self.received: list[Received] = []
        self.latest: dict[tuple[int, str], Any] = {}

    def autopilot(self, sysid: int) -> Any:
        row = self.world.row_of(sysid)
        if row is None:
            raise KeyError(sysid)
        return self.world.autopilots[row]

    # --- sending -------------------------------------------------------------------------------
    def send_bytes(self, sysid: int, data: bytes, channel: Channel = Channel.GCS) -> None:
        row = self.world.row_of(sysid)
        assert row is not None
        ap = self.world.autopilots[row]
        for m in self.vehicle_codecs[row][channel].parse_datagram(data):
            ap.handle(m, channel, self.world.time_s)
        self._collect()

    def send(self, sysid: int, msg: Any, channel: Channel = Channel.GCS) -> None:
        self.send_bytes(sysid, msg.pack(self.client), channel)

    def command(self, sysid: int, command: int, *params: float,
                channel: Channel = Channel.GCS) -> int:
        """COMMAND_LONG to a vehicle; returns the MAV_RESULT of its COMMAND_ACK."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        start = len(self.received)
        self.send(sysid, mavlink.MAVLink_command_long_message(sysid, 1, command, 0, *p),
                  channel)
        for r in self.received[start:]:
            if r.msg.get_type() == "COMMAND_ACK" and r.msg.command == command:
                return int(r.msg.result)
        raise AssertionError(f"no COMMAND_ACK for command {command}")

    def set_mode_px4(self, sysid: int, main: int, sub: int = 0) -> int:
        return self.command(
            sysid, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main,
            sub
        )

    def setpoint(
        self,
        sysid: int,
        type_mask: int,
        *,
        pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
        vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
        acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
        yaw: float = 0.0,
        frame: int = mavlink.MAV_FRAME_LOCAL_NED,
    ) -> None:
        self.send(
            sysid,
            mavlink.MAVLink_set_position_target_local_ned_message(
                int(self.world.time_s * 1000), sysid, 1, frame, type_mask, *pos, *vel, *acc, yaw,
                0.0,
            ),
        )

    # --- time ----------------------------------------------------------------------------------
    def run(self, seconds: float, each_tick: Any = None) -> None:
        """Advance simulated time; `each_tick()` (if given) runs before every tick."""
        ticks = max(1, math.ceil(seconds / self.world.tick_dt_s - 1e-9))
        for _ in range(ticks):
            if each_tick is not None:
                each_tick()
            self.world.tick()
            self._collect()

    def _collect(self) -> None:
        t = self.world.time_s
        for row, ap in enumerate(self.world.autopilots):
            if not ap.outbox:
                continue
            out, ap.outbox = ap.outbox, []
            for ch, om in out:
                chans = range(len(self.vehicle_codecs[row])) if ch == ALL_CHANNELS else [ch]
                for c in chans:
                    frame = self.vehicle_codecs[row][c].encode(om)
                    for m in self._parser.parse_buffer(frame) or []:
                        self.received.append(Received(t, c, ap.sysid, m))
                        self.latest[(ap.sysid, m.get_type())] = m

    # --- queries -------------------------------------------------------------------------------
    def statustexts(self, sysid: int | None = None) -> list[str]:
        return [
            _text(r.msg.text)
            for r in self.received
            if r.msg.get_type() == "STATUSTEXT" and (sysid is None or r.sysid == sysid)
        ]

    def of_type(self, kind: str, sysid: int | None = None,
                channel: int | None = None) -> list[Any]:
        return [
            r.msg
            for r in self.received
            if r.msg.get_type() == kind
            and (sysid is None or r.sysid == sysid)
            and (channel is None or r.channel == channel)
        ]


def _text(raw: Any) -> str:
    if isinstance(raw, bytes):
        return raw.decode("ascii", "replace").rstrip("\x00")
    return str(raw).rstrip("\x00")
