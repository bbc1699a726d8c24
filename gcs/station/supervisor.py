"""The station's decisions, sans I/O: one object that is given the time and what the station
heard, and says what to send (docs/ground-station.md, "What the station promises").

`FleetSupervisor` has no sockets and no clock of its own, in the style of our own
`gcs.mission.LinkingController` (which it drives). The runner (gcs.station.runner) is its
adapter: it sleeps until the next guidance tick, reads the telemetry into a `TickInput`, calls
`tick`, and carries out the `TickActions` (setpoints, mode switches). Events go to the `record`
sink, latch requests to the `LatchPort` (gcs.station.latches), both given at construction.

One guidance tick, top to bottom (`tick`):
1. the station's own loop: a tick far later than its period on the wall clock is a stall of
   the station (STATION_STALLED), and silence before it is nobody's;
2. an abort asked for (the operator, a signal, the failsafe policy), or the whole fleet silent
   (FLEET_SILENT, FLEET_HEARD; longer than `fleet_silence_abort_wall_s` ends the mission);
3. each vehicle: silent for `lost_timeout_s` in the fleet's time it leaves the mission (its mate
   pairs again at the next phase); heard again healthy and airborne it rejoins at the next
   phase; out of OFFBOARD/GUIDED, disarmed or rebooted, the `FailsafePolicy` decides
   (re-engage, drop, abort); fallen below the mission altitude it leaves; another ground
   station that commands it is acted on by the same policy;
4. paused: every vehicle holds, no guidance;
5. the guidance: the inputs' age (gcs.station.lateness: a speed bound, or the fleet held when
   the station is late), the latches, the vehicles' reported accuracy (what a distance can
   confirm), the controller's tick, the formation of linked agents,
   and a velocity (or a hold, for stale telemetry) to every vehicle it flies.

The operator's commands are `command` (the table of gcs.station.operator); who has left the
mission and why, the failsafe count, stalls and lateness are the supervisor's to report.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.transport import VehicleKey
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickOutput, TickSample
from gcs.mission.events import (
    Failsafe,
    FailsafeRecovered,
    FleetHeard,
    FleetSilent,
    MissionPaused,
    MissionResumed,
    OtherGroundStation,
    PairLinked,
    PhaseStarted,
    StationLate,
    StationStalled,
    VehicleBack,
    VehicleHeld,
    VehicleRejoined,
)
from gcs.report.console import progress_line
from gcs.station.config import RunConfig
from gcs.station.formation import FormationKeeper, kept_together
from gcs.station.lateness import (
    LATE_REPEAT_WALL_S,
    Assessment,
    LateAction,
    LatenessGuard,
    bound_speeds,
)
from gcs.station.operator import OperatorCommand, StationState, decide
from gcs.station.others import OtherStation, OtherStations
from gcs.station.policy import FailsafePolicy
from gcs.station.vehicles import VehicleTrack
from linkwire.latch import LatchAction

log = logging.getLogger("gcs.station.supervisor")

#: A guidance tick later than this (wall s, or 5 periods if longer) means the station's own
#: loop stalled (a paused process, a swapped machine): silence before it is not the vehicles'.
STATION_STALL_WALL_S = 0.25
#: How long (simulated s) a re-engage try waits for the heartbeat to show OFFBOARD/GUIDED.
REENGAGE_WAIT_S = 2.0
#: Hold setpoints a returning vehicle streams (one a tick) before it is switched back.
REJOIN_HOLD_TICKS = 5
#: A lost vehicle heard again gets this long (simulated s) to look healthy before the
#: station says why it does not rejoin.
REJOIN_SETTLE_S = 2.0
#: How long (simulated s) a vehicle in offboard stays too low before it counts as fallen.
FALL_CONFIRM_S = 1.0
#: A vehicle climbing faster than this (m/s) is on its way back up, not fallen.
CLIMBING_M_S = 0.3
#: Missed guidance ticks after which the station says it falls behind (once).
BEHIND_WARN_TICKS = 20

Agent = tuple[int, ...]
#: A velocity setpoint north/east (m/s), or None: hold where it is.
Setpoint = tuple[VehicleTrack, tuple[float, float] | None]


def fall_threshold_m(altitude_m: float) -> float:
    """How far below the mission altitude a vehicle in offboard has fallen: 30 % of the
    altitude, at least 2 m (PX4 and link-sim hold it within ~0.5 m)."""
    return max(2.0, 0.3 * altitude_m)


class LatchPort(Protocol):
    """The latches' side of the station (gcs.station.latches.LatchCoordinator)."""

    def confirm(self) -> None: ...
    def expire(self, now: float) -> None: ...
    def start(self, a: Agent, b: Agent, positions_ne_m: NDArray[np.float64],
              action: LatchAction) -> None: ...


@dataclass(frozen=True)
class TickInput:
    """What the station heard, read by the adapter before a tick."""

    now_s: float  #: the station's clock (simulated s)
    wall_s: float  #: gcs.loopclock.wall_s
    #: Whether the fleet's clock reached the tick (False: it stands still, nothing is flown).
    reached: bool
    last_fleet_message_wall_s: float
    longest_fleet_gap_wall_s: float
    #: The mission's positions in the common frame (north, east m), a row a vehicle, and
    #: whether each was built from telemetry younger than `stale_s`.
    positions_ne_m: NDArray[np.float64]
    fresh: NDArray[np.bool_]
    #: Each position's age by its kernel receipt (simulated s; inf: none).
    ages_s: NDArray[np.float64]
    #: Other ground stations heard for the first time, or newly commanding.
    other_news: Sequence[OtherStation] = ()


@dataclass
class TickActions:
    """What the adapter carries out after a tick."""

    setpoints: list[Setpoint] = field(default_factory=list)
    #: Vehicles to switch back to their offboard mode (OFFBOARD, GUIDED); the adapter calls
    #: `mode_switch_done` once each switch was answered (or failed).
    mode_switches: list[VehicleTrack] = field(default_factory=list)
    sample: TickSample | None = None
    progress: str | None = None  #: the progress line, every `progress_every_s`
    #: A fleet silence began: the gap that ends it is measured from now.
    reset_fleet_gap: bool = False


class ReengageStage(enum.Enum):
    HOLDING = "holding"  # a returning vehicle streams hold setpoints before the switch
    SWITCHING = "switching"  # the mode switch is on its way
    WAITING = "waiting"  # answered: waiting for the heartbeat to show offboard


@dataclass
class Reengage:
    """One vehicle being switched back to OFFBOARD/GUIDED, `failsafe_tries` times at most."""

    rejoin: bool
    stage: ReengageStage
    attempt: int = 1
    holds_left: int = 0
    deadline_s: float = math.inf


class FleetSupervisor:
    """The station's per-tick decisions: see the module docstring. `begin` at the first
    linking tick, `end` when the linking is over."""

    def __init__(self, cfg: RunConfig, record: Callable[[MissionEvent], None],
                 name: Callable[[VehicleKey], str], others: OtherStations) -> None:
        self.cfg = cfg
        self.record = record
        self.name = name
        self.others = others
        # --- the operator's commands (gcs.station.operator) ----------------------------------
        self.state = StationState.CONNECTING
        self.started = not cfg.wait_for_start  # told to start (or to stop waiting for it)
        self.abort_requested: str | None = None
        self.land_requested = False
        self.end_decided = False  # past the point where a land request is still honoured
        # --- the station's loop and the fleet's silence ---------------------------------------
        period_s = 1.0 / cfg.rate_hz
        #: A tick later than this (wall s) is a stall of the station's loop.
        self.stall_wall_s = max(STATION_STALL_WALL_S, 5 * period_s / cfg.speed)
        #: Silence before this (simulated s, a stall's end) does not count against a vehicle.
        self.grace_from_s = -math.inf
        self.fleet_silent = False
        self.stalls: list[dict[str, float]] = []
        self._last_tick_wall: float | None = None
        self._stall_resumed_wall = -math.inf
        self.missed_ticks = 0
        self.next_tick_s = 0.0
        self._warned_behind = False
        #: How old the guidance's inputs are, its speed bound, and the station's lateness.
        self.lateness = LatenessGuard(cfg.stale_s, period_s, cfg.speed)
        self._late_said_wall: float | None = None
        # --- each vehicle ---------------------------------------------------------------------
        self.fleet: list[VehicleTrack] = []
        self.controller: LinkingController | None = None
        self.formation: FormationKeeper | None = None
        #: Vehicles out of the mission, and why (lost, failsafe, rebooted ...).
        self.left_mission: dict[int, str] = {}
        self.failsafes = 0
        #: Vehicles held for stale telemetry (a hold setpoint instead of the guidance's).
        self.held: set[int] = set()
        self.positions_ne_m: NDArray[np.float64] = np.empty((0, 2))
        self._latches: LatchPort | None = None
        self._altitude_of: Callable[[VehicleTrack], float] = lambda _t: math.nan
        self._t0_s = 0.0
        self._next_progress_s = 0.0
        self._reboots_at_start: dict[int, int] = {}
        self._reengaging: dict[int, Reengage] = {}
        self._failsafes_of: dict[int, int] = {}  # failsafe episodes per vehicle
        self._low_since: dict[int, float] = {}  # below the mission altitude since
        self._rejoin_pending: set[int] = set()
        self._back_since: dict[int, float] = {}
        self._back_reported: set[int] = set()

    # --- the operator ---------------------------------------------------------------------
    def request_abort(self, reason: str) -> None:
        if self.abort_requested is None:
            self.abort_requested = reason
        self.started = True  # a station waiting for start stops waiting

    def command(self, command: OperatorCommand, now_s: float,
                reason: str | None = None) -> str | None:
        """An operator's command, by the table of gcs.station.operator: None when accepted,
        else why not (one line). `reason` is an abort's."""
        outcome = decide(self.state, command, started=self.started,
                         end_decided=self.end_decided)
        if isinstance(outcome, str):
            return outcome
        self.state = outcome
        match command:
            case OperatorCommand.START:
                self.started = True
            case OperatorCommand.PAUSE:
                self._linking().pause(now_s)
                self.record(MissionPaused(now_s))
            case OperatorCommand.RESUME:
                paused_for = self._linking().resume(now_s)
                self.record(MissionResumed(now_s, paused_s=paused_for))
            case OperatorCommand.ABORT:
                self.request_abort(reason or "abort from the operator")
            case OperatorCommand.LAND:
                self.land_requested = True
                if outcome in (StationState.LINKING, StationState.PAUSED,
                               StationState.TAKING_OFF):
                    self.request_abort("land from the operator")
        return None

    def _linking(self) -> LinkingController:
        """The controller (the linking phases have begun: LINKING or PAUSED)."""
        assert self.controller is not None
        return self.controller

    # --- the linking ----------------------------------------------------------------------
    def begin(self, fleet: list[VehicleTrack], controller: LinkingController,
              latches: LatchPort, altitude_of: Callable[[VehicleTrack], float],
              t0_s: float) -> None:
        """The linking starts at t0_s: a heartbeat before it shows no failsafe, a reboot
        counts from the reboots seen so far."""
        self.fleet = fleet
        self.controller = controller
        self.formation = FormationKeeper([t.vehicle_id for t in fleet])
        self._latches = latches
        self._altitude_of = altitude_of
        self._t0_s = t0_s
        self.next_tick_s = self._next_progress_s = t0_s
        self.positions_ne_m = np.full((len(fleet), 2), np.nan)
        self._reboots_at_start = {t.vehicle_id: t.reboots for t in fleet}

    def end(self) -> None:
        """The linking is over: no re-engage goes on."""
        self._reengaging.clear()

    @property
    def finished(self) -> bool:
        return self.controller is not None and self.controller.finished

    def reengaging(self, t: VehicleTrack) -> bool:
        """Whether the station is switching this vehicle back to OFFBOARD/GUIDED now."""
        return t.vehicle_id in self._reengaging

    def commanded(self) -> list[VehicleTrack]:
        """The vehicles the station flies now."""
        return [t for t in self.fleet if not t.lost]

    def tick(self, seen: TickInput) -> TickActions:
        """One guidance tick (see the module docstring)."""
        now, out = seen.now_s, TickActions()
        self._check_stall(now, seen.wall_s)
        if (self._ends(now, self.abort_requested)
                or self._ends(now, self._check_silence(now, seen, out)) or not seen.reached):
            return out
        self._keep_pace(now)
        self._check_silent_vehicles(now)
        self._check_failsafes(now)
        self._check_altitude(now)
        self._check_other_stations(now, seen.other_news)
        self._step_reengages(now, out)
        if self._ends(now, self.abort_requested):
            return out
        if self.state is StationState.PAUSED:  # hover where they are, no guidance
            out.setpoints += [(t, None) for t in self.commanded()]
            return out
        self._guide(now, seen, out)
        return out

    def _ends(self, now: float, reason: str | None) -> bool:
        """With a reason, the linking is aborted now (True)."""
        if reason is None:
            return False
        self.record(self._linking().abort(now, reason))
        return True

    def _keep_pace(self, now: float) -> None:
        """The next tick one period on; fallen behind, skip the missed ticks, never burst."""
        period = 1.0 / self.cfg.rate_hz
        if now - self.next_tick_s > period:
            self.missed_ticks += int((now - self.next_tick_s) / period)
            self.next_tick_s = now
            if self.missed_ticks >= BEHIND_WARN_TICKS and not self._warned_behind:
                self._warned_behind = True
                log.warning("warning: the station is falling behind (%d guidance ticks "
                            "missed); a lower --speed keeps it in step", self.missed_ticks)
        self.next_tick_s += period

    # --- 1, 2: the station's loop and the fleet's silence -----------------------------------
    def _check_stall(self, now: float, wall: float) -> None:
        """A tick far later than its period on the wall clock: the station's loop stalled.
        Silence before now is then the station's, not the vehicles'."""
        last, self._last_tick_wall = self._last_tick_wall, wall
        if last is None or wall - last <= self.stall_wall_s:
            return
        self.grace_from_s = now
        self._stall_resumed_wall = wall
        stall = {"wall_s": round(wall - last, 3), "t_s": round(now, 3)}
        self.stalls.append(stall)
        self.record(StationStalled(
            now, wall_s=stall["wall_s"],
            note="silence during the stall does not count against the vehicles"))

    def _check_silence(self, now: float, seen: TickInput, out: TickActions) -> str | None:
        """No mission vehicle heard at all is a stall of the network or of the fleet, not every
        vehicle lost; why the mission must abort when it lasted too long, else None."""
        cfg = self.cfg
        # A stall of the station's own loop is no silence of the fleet.
        silent_wall = seen.wall_s - max(seen.last_fleet_message_wall_s,
                                        self._stall_resumed_wall)
        threshold = max(0.3, min(1.0, cfg.lost_timeout_s / 2) / cfg.speed)
        if silent_wall > threshold:
            if not self.fleet_silent:
                self.fleet_silent = True
                out.reset_fleet_gap = True  # the gap that ends it: measured at its first message
                self.record(FleetSilent(now, silent_wall_s=round(silent_wall, 3)))
                log.warning("[%7.1f s] no vehicle heard for %.1f s (wall): waiting for the "
                            "fleet (nobody is dropped for it)", now, silent_wall)
            if silent_wall > cfg.fleet_silence_abort_wall_s:
                return (f"no vehicle heard for {silent_wall:.0f} s (wall): the connection to the "
                        "fleet is down")
        elif self.fleet_silent:
            self.fleet_silent = False
            self.grace_from_s = now
            # The silence that ended: the gap before the first message heard again (measured
            # at its receipt), not the moment since the last one.
            gap_wall = max(seen.longest_fleet_gap_wall_s, silent_wall)
            self.record(FleetHeard(now, silent_wall_s=round(gap_wall, 3)))
        return None

    # --- 3: each vehicle --------------------------------------------------------------------
    def leave(self, t: VehicleTrack, now: float, reason: str) -> None:
        """Take a vehicle out of the mission (its mate pairs again at the next phase)."""
        if t.lost:
            return
        t.lost = True
        self.left_mission[t.vehicle_id] = reason
        self._back_since.pop(t.vehicle_id, None)
        self.held.discard(t.vehicle_id)
        self.record(self._linking().drop_vehicle(now, t.vehicle_id, reason))

    def _check_silent_vehicles(self, now: float) -> None:
        """Silent too long: out of the mission; heard again: maybe back in it."""
        if self.fleet_silent:
            return  # everyone silent: a stall, see _check_silence
        for t in self.fleet:
            silent = now - max(t.last_message_s, self.grace_from_s)
            if not t.lost and silent > self.cfg.lost_timeout_s:
                self.leave(t, now, f"silent for {now - t.last_message_s:.1f} s")
            elif t.lost and now - t.last_message_s < 1.0:
                self._maybe_rejoin(t, now)

    def _check_altitude(self, now: float) -> None:
        """A vehicle flying the mission's setpoints (offboard) that stays more than
        `fall_threshold_m` below the mission altitude for FALL_CONFIRM_S, and is not climbing
        back, cannot hold it (a motor gone, a crash): it leaves the mission, and its mate
        pairs again."""
        drop_m = fall_threshold_m(self.cfg.altitude_m)
        for t in self.fleet:
            vid = t.vehicle_id
            fix = t.local_fix
            if (t.lost or vid in self._reengaging or not t.in_offboard or fix is None
                    or now - fix.received_s > self.cfg.stale_s):
                self._low_since.pop(vid, None)
                continue
            altitude = self._altitude_of(t)
            climbing = fix.vd_m_s < -CLIMBING_M_S  # NED: up is negative (back from a failsafe)
            if altitude >= self.cfg.altitude_m - drop_m or climbing:
                self._low_since.pop(vid, None)
                continue
            since = self._low_since.setdefault(vid, now)
            if now - since >= FALL_CONFIRM_S:
                shown_m = round(altitude, 1) + 0.0  # never "-0.0"
                self.leave(t, now, f"fell: at {shown_m:.1f} m for {now - since:.1f} s, "
                           f"{self.cfg.altitude_m:g} m asked")

    def _healthy(self, t: VehicleTrack, now: float, why: str) -> bool:
        """Lost for silence only, and now armed, not rebooted, fresh, at the altitude."""
        cfg = self.cfg
        return (
            why.startswith("silent") and cfg.rejoin and t.armed
            and t.reboots == self._reboots_at_start.get(t.vehicle_id, 0)
            and t.local_fix is not None and now - t.local_fix.received_s <= cfg.stale_s
            and abs(self._altitude_of(t) - cfg.altitude_m) < 1.0
        )

    def _not_rejoined(self, t: VehicleTrack, now: float, why: str) -> str | None:
        """Why a vehicle heard again does not rejoin (None: it gets a moment to settle)."""
        vid = t.vehicle_id
        since = self._back_since.setdefault(vid, now)
        if why.startswith("silent") and not self.cfg.rejoin:
            return "not rejoined: --no-rejoin"
        if t.reboots > self._reboots_at_start.get(vid, 0):
            return "not rejoined: it rebooted"
        if not why.startswith("silent"):
            return f"not rejoined: it left the mission for good ({why})"
        if now - since > REJOIN_SETTLE_S:  # a moment to settle, then say why not
            return "not rejoined yet: not armed and airborne at the mission altitude"
        return None

    def _maybe_rejoin(self, t: VehicleTrack, now: float) -> None:
        """A vehicle lost for silence that is heard again: back at the next phase if it is
        airborne at the mission's altitude, armed and has not rebooted; else reported once."""
        vid = t.vehicle_id
        why = self.left_mission.get(vid, "")
        if not self._healthy(t, now, why):
            note = self._not_rejoined(t, now, why)
            if note is not None and vid not in self._back_reported:
                self._back_reported.add(vid)
                self.record(VehicleBack(now, vehicle=vid, note=note))
            return
        if vid in self._reengaging or vid in self._rejoin_pending:
            return
        if t.in_offboard:
            self._rejoin(t, now)
        else:
            self._start_reengage(t, rejoin=True)

    def _rejoin(self, t: VehicleTrack, now: float) -> None:
        t.lost = False
        reason = self.left_mission.pop(t.vehicle_id, "")
        self._back_reported.discard(t.vehicle_id)
        self._back_since.pop(t.vehicle_id, None)
        self._rejoin_pending.add(t.vehicle_id)
        self.record(VehicleRejoined(now, vehicle=t.vehicle_id, was=reason,
                                    note="back in the mission from the next phase"))

    def _failsafe_reason(self, t: VehicleTrack) -> str | None:
        """Why this vehicle no longer flies the mission's setpoints (None: it does)."""
        rebooted = t.reboots > self._reboots_at_start.get(t.vehicle_id, 0)
        if t.in_offboard and t.armed and not rebooted:
            return None
        if rebooted:
            why = "rebooted (its boot time went back)"
        elif not t.armed:
            why = f"disarmed (mode {t.mode})"
        else:
            why = f"left offboard control (mode {t.mode})"
        if t.last_statustext:
            why += f"; last STATUSTEXT: {t.last_statustext}"
        return why

    def _check_failsafes(self, now: float) -> None:
        """A vehicle that left offboard control mid-mission, disarmed or rebooted: the
        on_failsafe policy decides, at the first heartbeat that shows it."""
        for t in self.fleet:
            vid = t.vehicle_id
            if t.lost or t.heartbeat_s <= self._t0_s or vid in self._reengaging:
                continue
            why = self._failsafe_reason(t)
            if why is None:
                continue
            self.failsafes += 1
            self._failsafes_of[vid] = episodes = self._failsafes_of.get(vid, 0) + 1
            policy = self.cfg.on_failsafe
            rebooted = t.reboots > self._reboots_at_start.get(vid, 0)
            # Another station about may have taken it: named, and never fought over.
            note, taken = self.others.failsafe_note(t.key, now, episodes, self.name)
            why += note
            # A vehicle that keeps falling back after being re-engaged is not fit to fly on.
            recurring = episodes > self.cfg.failsafe_tries or taken
            recoverable = t.armed and not rebooted and not recurring
            action = policy.value if recoverable or policy is FailsafePolicy.ABORT else "drop"
            if recurring and not taken:
                why += f"; failsafe {episodes} times in this mission"
            self.record(Failsafe(now, vehicle=vid, mode=t.mode, reason=why, action=action,
                                 statustext=t.last_statustext))
            if policy is FailsafePolicy.ABORT:
                self.request_abort(f"{t.name} {why} (--on-failsafe abort)")
                return
            if action == "drop":
                self.leave(t, now, f"failsafe: {why}")
                continue
            self._start_reengage(t, rejoin=False)

    def _check_other_stations(self, now: float, news: Sequence[OtherStation]) -> None:
        """Another ground station heard, or newly commanding the mission's vehicles: reported,
        and acted on by the failsafe policy when it commands them."""
        keys = {t.key for t in self.fleet if not t.lost}
        for other in news:
            text = other.describe(self.name)
            ours = other.commanded & keys or (not other.commanded
                                              and any(k.network == other.network for k in keys))
            action = "reported"
            if other.commanding and ours:
                action = self._act_on_other(other, text, now)
            self.record(OtherGroundStation(
                now, station=text, network=other.network, sysid=other.sysid,
                compid=other.compid, addresses=[list(a) for a in other.addresses],
                via=sorted(k.vehicle_id for k in other.via),
                commanded=sorted(k.vehicle_id for k in other.commanded),
                commanding=other.commanding, action=action))
            what = ("is commanding the vehicles" if other.commanding and ours
                    else "is on the links")
            log.warning("[%7.1f s] another %s %s (%s)", now, text, what,
                        _OTHER_ACTION_TEXT[action])

    def _act_on_other(self, other: OtherStation, text: str, now: float) -> str:
        policy = self.cfg.on_failsafe
        if policy is FailsafePolicy.ABORT:
            self.request_abort(f"another {text} is commanding the vehicles "
                               "(--on-failsafe abort)")
            return "abort"
        if policy is FailsafePolicy.DROP:
            for t in self.fleet:
                if t.key in other.commanded:
                    self.leave(t, now, f"taken by another {text}")
            return "drop"
        return "reengage"

    # --- re-engaging: hold setpoints, the switch, the heartbeat that shows it ------------------
    def _start_reengage(self, t: VehicleTrack, *, rejoin: bool) -> None:
        self._reengaging[t.vehicle_id] = Reengage(
            rejoin, ReengageStage.HOLDING, holds_left=REJOIN_HOLD_TICKS if rejoin else 0)

    def mode_switch_done(self, vehicle_id: int, now_s: float) -> None:
        """The switch a tick asked for was answered (or failed): wait for the heartbeat."""
        r = self._reengaging.get(vehicle_id)
        if r is not None and r.stage is ReengageStage.SWITCHING:
            r.stage, r.deadline_s = ReengageStage.WAITING, now_s + REENGAGE_WAIT_S

    def _step_reengages(self, now: float, out: TickActions) -> None:
        """Each vehicle being switched back to OFFBOARD (PX4) or GUIDED (ArduPilot) while its
        setpoints stream, `failsafe_tries` times at most; it leaves the mission if that
        fails (a returning vehicle stays out)."""
        by_id = {t.vehicle_id: t for t in self.fleet}
        for vid, r in list(self._reengaging.items()):
            t = by_id[vid]
            if r.stage is ReengageStage.WAITING:
                if t.in_offboard and t.armed:
                    del self._reengaging[vid]
                    self.record(FailsafeRecovered(now, vehicle=vid, attempt=r.attempt))
                    if r.rejoin:
                        self._rejoin(t, now)
                    continue
                if now < r.deadline_s:
                    continue
                r.attempt += 1
                if r.attempt > self.cfg.failsafe_tries:
                    del self._reengaging[vid]
                    if not r.rejoin:
                        self.leave(t, now, f"failsafe: not re-engaged after "
                                   f"{self.cfg.failsafe_tries} tries (mode {t.mode})")
                    continue
                r.stage = ReengageStage.HOLDING
                r.holds_left = REJOIN_HOLD_TICKS if r.rejoin else 0
            if r.stage is ReengageStage.HOLDING:
                if r.holds_left > 0:
                    r.holds_left -= 1
                    out.setpoints.append((t, None))
                    continue
                r.stage = ReengageStage.SWITCHING
                out.mode_switches.append(t)

    def take_rejoined(self) -> list[int]:
        """The vehicles back in the mission since the last call, to put back in the plan."""
        rejoined, self._rejoin_pending = sorted(self._rejoin_pending), set()
        return rejoined

    # --- 5: the guidance ------------------------------------------------------------------
    def _guide(self, now: float, seen: TickInput, out: TickActions) -> None:
        """Positions in, the controller's tick, latches and velocity commands out."""
        ctrl, latches, formation = self.controller, self._latches, self.formation
        assert ctrl is not None and latches is not None and formation is not None
        self.positions_ne_m = seen.positions_ne_m
        # How old each position is by its kernel receipt, not by the station's clock (which
        # follows the same telemetry, so it lags with it).
        fresh = seen.fresh & (seen.ages_s <= self.cfg.stale_s)
        late = self.lateness.assess(seen.wall_s, seen.ages_s, fresh)
        if late.action is LateAction.ABORT:
            self._ends(now, self._too_late(late))
            return
        latches.confirm()
        latches.expire(now)
        for vid in self.take_rejoined():
            ctrl.plan.rejoin_vehicle(vid)
        ctrl.position_sigmas_m = {t.vehicle_id: t.accuracy.sigma_m for t in self.fleet
                                  if t.accuracy is not None}
        tick = ctrl.tick(now, self.positions_ne_m)
        self._take(tick, latches, out)
        if ctrl.finished:
            return
        together = kept_together(ctrl.plan.agents, ctrl.plan.linked)
        vel = formation.correct(together, self.positions_ne_m, tick.vel_cmd_ne_m_s)
        if self._holds_for_lateness(now, seen.wall_s, late):
            out.setpoints += [(t, None) for t in self.commanded()]
        else:
            bounded = bound_speeds(vel, late.v_max_m_s)
            if not np.array_equal(bounded, vel):
                self.lateness.bounded_ticks += 1
            self._steer(now, bounded, fresh, out)
        if now >= self._next_progress_s:
            self._next_progress_s = now + self.cfg.progress_every_s
            out.progress = self._progress_line(now, tick.sample)

    def _take(self, tick: TickOutput, latches: LatchPort, out: TickActions) -> None:
        """The tick's events and sample; APPROACH to the pairs a phase announced (their
        meeting is no collision), ARM to those linked within delta."""
        for event in tick.events:
            self.record(event)
        out.sample = tick.sample
        for event in tick.events:
            if isinstance(event, PairLinked) and event.separation_m is not None:
                assert self.formation is not None
                self.formation.hold_apart(event.pair[0], event.pair[1], event.separation_m)
            if isinstance(event, PhaseStarted):
                for mate_a, mate_b in event.pairs:
                    latches.start(tuple(mate_a), tuple(mate_b), self.positions_ne_m,
                                  LatchAction.APPROACH)
        for a, b in tick.latch_requests:
            latches.start(a, b, self.positions_ne_m, LatchAction.ARM)

    def _steer(self, now: float, vel_cmd_ne_m_s: NDArray[np.float64],
               fresh: NDArray[np.bool_], out: TickActions) -> None:
        """The guidance's velocity (m/s, a row a vehicle) to each vehicle steered by fresh
        telemetry; a hold to the others (stale: said once until fresh again) and to a lost
        one coming back (re-engaging)."""
        for k, t in enumerate(self.fleet):
            if t.lost:
                if self.reengaging(t):  # coming back: hold it there
                    out.setpoints.append((t, None))
                continue
            if not fresh[k]:
                if t.vehicle_id not in self.held:
                    self.held.add(t.vehicle_id)
                    self.record(VehicleHeld(now, vehicle=t.vehicle_id,
                                            reason=f"telemetry older than {self.cfg.stale_s:g} s"))
                out.setpoints.append((t, None))
                continue
            self.held.discard(t.vehicle_id)
            v = vel_cmd_ne_m_s[k]
            out.setpoints.append((t, (float(v[0]), float(v[1]))))

    def _holds_for_lateness(self, now: float, wall: float, late: Assessment) -> bool:
        """Whether the station is too late to steer (the fleet then holds). An episode is said
        with its numbers, at most once per LATE_REPEAT_WALL_S (the rest are counted in
        summary.json's `lateness`)."""
        if late.episode_started and (self._late_said_wall is None
                                     or wall - self._late_said_wall > LATE_REPEAT_WALL_S):
            self._late_said_wall = wall
            self.record(StationLate(
                now, age_s=round(late.freshest_age_s, 3),
                setpoint_life_s=round(late.setpoint_life_s, 3),
                wall_s=round((late.freshest_age_s + late.setpoint_life_s) / self.cfg.speed, 3),
                note=f"over the {self.cfg.stale_s:g} s it steers by: holding the fleet "
                     "until it has caught up"))
        return late.action is LateAction.HOLD

    def _too_late(self, late: Assessment) -> str:
        """Why the mission ends when the station stayed late too long (one line)."""
        return (f"the station cannot keep up: its freshest telemetry was "
                f"{late.freshest_age_s:.1f} s old (simulated) for {late.late_for_wall_s:.0f} s "
                f"(wall) at --speed {self.cfg.speed:g}; a lower --speed keeps it in step")

    def _progress_line(self, now: float, sample: TickSample | None) -> str:
        lost = sum(t.lost for t in self.fleet)
        return progress_line(now, self._linking().plan, sample,
                             connected=len(self.fleet) - lost, lost=lost,
                             not_offboard=sum(1 for t in self.fleet
                                              if not t.lost and not t.in_offboard))


_OTHER_ACTION_TEXT = {
    "reported": "watching only: it is reported again if it commands them",
    "abort": "--on-failsafe abort: the mission ends",
    "drop": "--on-failsafe drop: the vehicles it commanded leave the mission",
    "reengage": "--on-failsafe reengage: a vehicle it takes out of offboard is taken back "
                "once, then left to it",
}
