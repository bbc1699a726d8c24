"""The MAVLink mission protocol of one vehicle, sans I/O: mission, fence and rally items.

https://mavlink.io/en/services/mission.html, as PX4's mission manager
(src/modules/mavlink/mavlink_mission.cpp) speaks it:
- upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) ... MISSION_ITEM_INT(seq) ... ->
  MISSION_ACK. The vehicle requests each item again every `retry_s` (250 ms) until it comes
  and gives up `timeout_s` (5 s) after the last message it received ("Operation timeout");
  a count of 0 clears that list;
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT(seq) ->
  MISSION_ITEM_INT(seq) ... and the ground station's MISSION_ACK. The ground station drives
  it; a request for the item before the expected one is answered again, any other one aborts
  with MAV_MISSION_ERROR;
- MISSION_CLEAR_ALL (one type or MAV_MISSION_TYPE_ALL), MISSION_SET_CURRENT;
- MISSION_CURRENT at 1 Hz on every channel and at once when it changes; MISSION_ITEM_REACHED
  when an item is reached, then again with the next ten MISSION_CURRENTs (as PX4).

Each channel has its own transfer (state, partner, sequence, int or float messages); one
upload at a time per vehicle (another channel's MISSION_COUNT meanwhile: MAV_MISSION_ERROR).
Legacy float messages: a MISSION_REQUEST or MISSION_ITEM switches that channel to
MISSION_REQUEST / MISSION_ITEM (latitude and longitude as float degrees), a _INT message
switches it back; a ground station that answers MISSION_REQUEST with MAV_MISSION_UNSUPPORTED
gets MISSION_REQUEST_INT (PX4 main since 2025 starts with _INT; v1.15 started with float).

The personality decides which items it takes (`MissionRules.check`, e.g. PX4's frames and
commands), how many, and what a bad upload sequence answers; what the items do is
mission_flight.py's. Times are simulated seconds, passed in by the autopilot.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission_items import (
    INT_FRAMES,
    Item,
    MissionType,
    item_message,
    item_of,
)
from vehicle_sim.channels import ALL_CHANNELS
from vehicle_sim.codec import OutMsg

M = mavlink
ACCEPTED = M.MAV_MISSION_ACCEPTED
ERROR = M.MAV_MISSION_ERROR
TYPE_ALL = M.MAV_MISSION_TYPE_ALL
UINT16_MAX = 0xFFFF
#: Components a mission message may address (PX4: its own, the mission planner, all).
COMPONENTS = frozenset({0, M.MAV_COMP_ID_AUTOPILOT1, M.MAV_COMP_ID_MISSIONPLANNER})
#: MISSION_ITEM_REACHED is sent again with this many MISSION_CURRENTs (PX4).
REACHED_REPEATS = 10


class TransferState(Enum):
    IDLE = "idle"
    SENDLIST = "sending"  # a download: the vehicle sends its items
    GETLIST = "receiving"  # an upload: the vehicle requests items


@dataclass(frozen=True)
class MissionRules:
    """What a firmware accepts (the personality's `mission_rules`)."""

    max_count: Mapping[MissionType, int]
    #: The MAV_MISSION_RESULT of one uploaded item (ACCEPTED, or why not).
    check: Callable[[MissionType, Item], int]
    #: An upload item out of sequence: ignored (PX4: the request is repeated) or answered
    #: MAV_MISSION_INVALID_SEQUENCE with the transfer going on (ArduPilot).
    nack_bad_sequence: bool = False
    retry_s: float = 0.25  # PX4's MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
    timeout_s: float = 5.0  # PX4's MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
    #: Items before the first one flown (ArduPilot's home at seq 0), left out of
    #: MISSION_CURRENT.total.
    hidden_items: int = 0
    #: MISSION_CURRENT at 1 Hz on every channel (PX4); False: only on a change, its rate
    #: being a telemetry stream's (ArduPilot's SRn_EXT_STAT).
    periodic_current: bool = True


@dataclass
class Transfer:
    """The mission transfer of one channel."""

    state: TransferState = TransferState.IDLE
    mission_type: int = MissionType.MISSION
    partner: tuple[int, int] = (0, 0)
    seq: int = 0
    count: int = 0
    int_mode: bool = True
    last_recv_s: float = 0.0
    last_sent_s: float = 0.0
    items: list[Item] = field(default_factory=list)
    current_seq: int = -1


@dataclass
class Progress:
    """Where the mission stands: MISSION_CURRENT's seq and state, the last item reached."""

    current_seq: int = 0
    reached_seq: int = -1
    finished: bool = False


#: What the owner of the protocol provides.
Send = Callable[[int, OutMsg], None]
Text = Callable[[int, str], None]


class MissionProtocol:
    """The mission manager of one vehicle: its three lists, one transfer per channel."""

    def __init__(self, sysid: int, channels: int, rules: MissionRules, send: Send,
                 statustext: Text) -> None:
        self.sysid = sysid
        self.rules = rules
        self._send = send
        self._text = statustext
        self.lists: dict[MissionType, list[Item]] = {t: [] for t in MissionType}
        self.transfers = [Transfer() for _ in range(channels)]
        self.progress = Progress()
        self._uploading: int | None = None  # the channel of the upload in progress
        self._next_current_s = 0.0
        self._reached_repeats = 0
        #: Called after a list was replaced or cleared (the autopilot: fence, mission).
        self.on_change: Callable[[MissionType], None] = lambda _t: None
        #: Called for MISSION_SET_CURRENT with a valid seq (the mission runner jumps there).
        self.on_set_current: Callable[[int], None] = lambda _s: None
        #: The items a download returns (ArduPilot: home in place of item 0).
        self.download_view: Callable[[MissionType, list[Item]], list[Item]] = (
            lambda _t, items: items)
        #: MISSION_CURRENT.mission_state of a started, unfinished mission (ACTIVE in a
        #: mission mode, PAUSED in Hold, else UNKNOWN).
        self.running_state: Callable[[], int] = lambda: M.MISSION_STATE_UNKNOWN
        self.handlers: Mapping[str, Callable[[Any, int, float], None]] = {
            "MISSION_COUNT": self._count,
            "MISSION_ITEM_INT": lambda m, c, t: self._item(m, c, t, True),
            "MISSION_ITEM": lambda m, c, t: self._item(m, c, t, False),
            "MISSION_REQUEST_LIST": self._request_list,
            "MISSION_REQUEST_INT": lambda m, c, t: self._request(m, c, t, True),
            "MISSION_REQUEST": lambda m, c, t: self._request(m, c, t, False),
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._clear_all,
            "MISSION_SET_CURRENT": self._set_current,
        }

    # --- inputs ------------------------------------------------------------------------------
    def handle(self, msg: Any, channel: int, t_s: float) -> bool:
        """Handle a mission message; False if it is none."""
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return False
        if 0 <= channel < len(self.transfers):
            handler(msg, channel, t_s)
        return True

    def for_me(self, msg: Any) -> bool:
        return bool(msg.target_system == self.sysid and msg.target_component in COMPONENTS)

    def tick(self, t_s: float) -> None:
        """Retries and timeouts of each channel's transfer; MISSION_CURRENT at 1 Hz."""
        for channel, tr in enumerate(self.transfers):
            if (tr.state is TransferState.GETLIST
                    and t_s - tr.last_sent_s > self.rules.retry_s + 1e-9):
                self._send_request(channel, t_s)
            elif (tr.state is not TransferState.IDLE
                  and t_s - tr.last_recv_s > self.rules.timeout_s + 1e-9):
                self._text(M.MAV_SEVERITY_CRITICAL, "Operation timeout")
                self._idle(channel)
        if self.rules.periodic_current and t_s + 1e-9 >= self._next_current_s:
            self._next_current_s = (math.floor(t_s + 1e-9) + 1.0)
            self.send_current()
            if self._reached_repeats > 0 and self.progress.reached_seq >= 0:
                self._reached_repeats -= 1
                self._send(ALL_CHANNELS, OutMsg(M.MAVLink_mission_item_reached_message,
                                                self.progress.reached_seq))

    # --- progress (set by the mission runner) ------------------------------------------------
    def set_current(self, seq: int) -> None:
        if seq != self.progress.current_seq:
            self.progress.current_seq = seq
            self.send_current()

    def reached(self, seq: int) -> None:
        self.progress.reached_seq = seq
        self._reached_repeats = REACHED_REPEATS
        self._send(ALL_CHANNELS, OutMsg(M.MAVLink_mission_item_reached_message, seq))

    def finish(self, finished: bool = True) -> None:
        if finished != self.progress.finished:
            self.progress.finished = finished
            self.send_current()

    def send_current(self) -> None:
        self._send(ALL_CHANNELS, self.current_message())

    def current_message(self) -> OutMsg:
        count = len(self.lists[MissionType.MISSION]) - self.rules.hidden_items
        p = self.progress
        total = count if count > 0 else UINT16_MAX
        state = M.MISSION_STATE_UNKNOWN
        if count > 0:
            if p.finished:
                state = M.MISSION_STATE_COMPLETE
            elif p.reached_seq < 0:
                state = M.MISSION_STATE_NOT_STARTED
            else:
                state = self.running_state()
        return OutMsg(M.MAVLink_mission_current_message, max(p.current_seq, 0), total, state, 0)

    # --- upload ------------------------------------------------------------------------------
    def _count(self, msg: Any, channel: int, t_s: float) -> None:  # noqa: PLR0911 - PX4's cases
        if not self.for_me(msg):
            return
        tr = self.transfers[channel]
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if tr.state is TransferState.IDLE:
            tr.last_recv_s = t_s
            if self._uploading is not None and self._uploading != channel:
                self._send_ack(sender, channel, ERROR, msg.mission_type)
                return
            kind = MissionType.of(msg.mission_type)
            if kind is None:
                self._send_ack(sender, channel, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
                return
            tr.partner, tr.mission_type = sender, kind
            if msg.count > self.rules.max_count[kind]:
                self._send_ack(sender, channel, M.MAV_MISSION_NO_SPACE, kind)
                return
            if msg.count == 0:
                self._store(kind, [], -1)
                self._send_ack(sender, channel, ACCEPTED, kind)
                return
            self._uploading = channel
            tr.state = TransferState.GETLIST
            tr.seq, tr.count, tr.items, tr.current_seq = 0, int(msg.count), [], -1
        elif tr.state is TransferState.GETLIST:
            tr.last_recv_s = t_s
            if sender != tr.partner:
                self._send_ack(sender, channel, ERROR, msg.mission_type)
                return
            if tr.seq != 0:  # a new count in the middle of an upload
                self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                self._send_ack(sender, channel, ERROR, tr.mission_type)
                return
            # seq 0 still: our first MISSION_REQUEST was lost, ask again
        else:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            self._send_ack(sender, channel, ERROR, msg.mission_type)
            return
        self._send_request(channel, t_s)

    def _item(self, msg: Any, channel: int, t_s: float,  # noqa: PLR0911 - PX4's cases
              int_message: bool) -> None:
        tr = self.transfers[channel]
        tr.int_mode = int_message
        if not self.for_me(msg):
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if sender != tr.partner:
            self._text(M.MAV_SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch")
            return
        if msg.mission_type != tr.mission_type:
            self._send_ack(sender, channel, ERROR, tr.mission_type)
            return
        if tr.state is TransferState.GETLIST:
            tr.last_recv_s = t_s
            if msg.seq != tr.seq:
                if self.rules.nack_bad_sequence:
                    self._send_ack(sender, channel, M.MAV_MISSION_INVALID_SEQUENCE, tr.mission_type)
                return  # PX4: ignored; the request is repeated
        elif tr.state is TransferState.IDLE:
            if tr.seq == msg.seq + 1:  # the last item again: our MISSION_ACK was lost
                self._send_ack(sender, channel, ACCEPTED, tr.mission_type)
            else:
                self._text(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
                self._send_ack(sender, channel, ERROR, tr.mission_type)
            return
        else:
            self._text(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Busy")
            self._send_ack(sender, channel, ERROR, tr.mission_type)
            return
        kind = MissionType(tr.mission_type)
        item = item_of(msg, int_message)
        result = self._check(kind, item, int_message)
        if result != ACCEPTED:
            self._text(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            self._send_ack(sender, channel, result, kind)
            self._idle(channel)
            return
        tr.items.append(item)
        if item.current:
            tr.current_seq = tr.seq
        tr.seq += 1
        if tr.seq < tr.count:
            self._send_request(channel, t_s)
            return
        self._idle(channel)
        self._store(kind, tr.items, tr.current_seq)
        self._send_ack(sender, channel, ACCEPTED, kind)

    def _check(self, kind: MissionType, item: Item, int_message: bool) -> int:
        if item.frame in INT_FRAMES and not int_message:
            return int(M.MAV_MISSION_UNSUPPORTED_FRAME)
        return self.rules.check(kind, item)

    def _send_request(self, channel: int, t_s: float) -> None:
        tr = self.transfers[channel]
        tr.last_sent_s = t_s
        cls = (M.MAVLink_mission_request_int_message if tr.int_mode
               else M.MAVLink_mission_request_message)
        self._send(channel, OutMsg(cls, tr.partner[0], tr.partner[1], tr.seq,
                                   tr.mission_type))

    def _store(self, kind: MissionType, items: list[Item], current_seq: int) -> None:
        if items == self.lists[kind] and items:
            return  # the same list again: nothing changes (PX4 compares its CRC)
        self.lists[kind] = list(items)
        if kind is MissionType.MISSION:
            self.progress = Progress(max(current_seq, self.rules.hidden_items if items else 0))
            self._reached_repeats = 0
        self.on_change(kind)
        if kind is MissionType.MISSION:
            self.send_current()

    # --- download ----------------------------------------------------------------------------
    def _request_list(self, msg: Any, channel: int, t_s: float) -> None:
        if not self.for_me(msg):
            return
        tr = self.transfers[channel]
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if tr.state is TransferState.SENDLIST and tr.seq == tr.count:
            self._idle(channel)  # all sent, the MISSION_ACK never came: start over
        same = (tr.state is TransferState.SENDLIST and tr.mission_type == msg.mission_type
                and tr.partner == sender)
        if tr.state is not TransferState.IDLE and not same:
            self._text(M.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
            return
        kind = MissionType.of(msg.mission_type)
        if kind is None:
            self._send_ack(sender, channel, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        tr.state, tr.mission_type, tr.partner = TransferState.SENDLIST, kind, sender
        tr.items = self.download_view(kind, self.lists[kind])
        tr.seq, tr.count, tr.last_recv_s = 0, len(tr.items), t_s
        self._send(channel, OutMsg(M.MAVLink_mission_count_message, sender[0], sender[1],
                                   tr.count, kind))

    def _request(self, msg: Any, channel: int, t_s: float, int_message: bool) -> None:
        tr = self.transfers[channel]
        tr.int_mode = int_message
        if not self.for_me(msg):
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if sender != tr.partner:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: partner id mismatch")
            return
        if tr.state is TransferState.IDLE:
            return  # silently, as PX4 (some OSDs request without a transfer)
        if tr.state is TransferState.GETLIST:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
            return
        if msg.mission_type != tr.mission_type:
            return
        tr.last_recv_s = t_s
        if msg.seq == tr.seq and tr.seq < tr.count:
            tr.seq += 1
        elif msg.seq != tr.seq - 1:  # neither the expected item nor the last one again
            self._idle(channel)
            self._send_ack(sender, channel, ERROR, tr.mission_type)
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        current = (tr.mission_type == MissionType.MISSION
                   and msg.seq == self.progress.current_seq)
        self._send(channel, item_message(tr.items[msg.seq], msg.seq, tr.mission_type, sender,
                                         int_mode=tr.int_mode, current=current))

    def _send_ack(self, target: tuple[int, int], channel: int, result: int,
                  mission_type: int) -> None:
        self._send(channel, OutMsg(M.MAVLink_mission_ack_message, target[0], target[1],
                                   int(result), int(mission_type)))

    def _on_ack(self, msg: Any, channel: int, t_s: float) -> None:
        if not self.for_me(msg):
            return
        tr = self.transfers[channel]
        if (msg.get_srcSystem(), msg.get_srcComponent()) != tr.partner:
            self._text(M.MAV_SEVERITY_CRITICAL, "REJ. WP CMD: partner id mismatch")
            return
        if tr.state is TransferState.SENDLIST and msg.mission_type == tr.mission_type:
            tr.last_recv_s = t_s
            self._idle(channel)  # done (or the ground station gave up)
        elif tr.state is TransferState.GETLIST:
            tr.last_recv_s = t_s
            if msg.type == M.MAV_MISSION_UNSUPPORTED:  # the other message kind, then
                tr.int_mode = not tr.int_mode
                self._send_request(channel, t_s)
            elif msg.type == M.MAV_MISSION_OPERATION_CANCELLED:
                self._idle(channel)

    def _idle(self, channel: int) -> None:
        self.transfers[channel].state = TransferState.IDLE
        if self._uploading == channel:
            self._uploading = None

    # --- clear, set current ------------------------------------------------------------------
    def _clear_all(self, msg: Any, channel: int, t_s: float) -> None:
        if not self.for_me(msg):
            return
        tr = self.transfers[channel]
        if tr.state is not TransferState.IDLE:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        tr.last_recv_s = t_s
        if msg.mission_type == TYPE_ALL:
            kinds = list(MissionType)
        else:
            kind = MissionType.of(msg.mission_type)
            if kind is None:
                self._send_ack(sender, channel, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
                return
            kinds = [kind]
        for kind in kinds:
            if self.lists[kind]:
                self._store(kind, [], -1)
        self._send_ack(sender, channel, ACCEPTED, msg.mission_type)

    def _set_current(self, msg: Any, channel: int, t_s: float) -> None:
        if not self.for_me(msg):
            return
        if self.transfers[channel].state is not TransferState.IDLE:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: IGN WP CURR CMD: Busy")
            return
        if not self.set_current_checked(int(msg.seq)):
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")

    def set_current_checked(self, seq: int) -> bool:
        """MISSION_SET_CURRENT or MAV_CMD_DO_SET_MISSION_CURRENT: jump to an item."""
        if not 0 <= seq < len(self.lists[MissionType.MISSION]):
            return False
        self.progress.finished = False
        self.progress.current_seq = seq
        self.on_set_current(seq)
        self.send_current()
        return True

