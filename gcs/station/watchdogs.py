"""The mission's watchdogs over MAVLink (docs/ground-station.md, "What the station promises").

`StationWatch` watches the station and the fleet as a whole:
- a guidance tick far later than its period on the wall clock is a stall of the station's own
  loop: silence before it is the station's, not the vehicles' (STATION_STALLED);
- no mission vehicle heard at all is a stall of the network or of the fleet, not every vehicle
  lost (FLEET_SILENT, FLEET_HEARD); longer than `fleet_silence_abort_wall_s` ends the mission.

`VehicleWatch` watches each vehicle of the mission:
- silent for `lost_timeout_s` in the fleet's time: it leaves the mission (its mate pairs
  again at the next phase);
- heard again, healthy and airborne at the mission's altitude: it rejoins at the next phase
  (re-engaged in OFFBOARD/GUIDED first if need be), else the station says once why not;
- out of OFFBOARD/GUIDED, disarmed or rebooted: the `FailsafePolicy` decides (re-engage,
  drop, abort);
- telemetry older than `stale_s`: held (a hold setpoint) until it is fresh again.

The runner calls them at every guidance tick, in this order: `StationWatch.check_stall`, then
`check_silence`, then `VehicleWatch.check_silent_vehicles` and `check_failsafes`.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import math
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.loopclock import wall_s
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.events import (
    Failsafe,
    FailsafeRecovered,
    FleetHeard,
    FleetSilent,
    StationStalled,
    VehicleBack,
    VehicleHeld,
    VehicleRejoined,
)
from gcs.station.commands import CommandError
from gcs.station.setpoints import Setpoints
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack

if TYPE_CHECKING:
    from gcs.station.runner import RunConfig

log = logging.getLogger(__name__)

#: A guidance tick later than this (wall s, or 5 periods if longer) means the station's own
#: loop stalled (a paused process, a swapped machine): silence before it is not the vehicles'.
STATION_STALL_WALL_S = 0.25
#: How long (simulated s) a re-engage try waits for the heartbeat to show OFFBOARD/GUIDED.
REENGAGE_WAIT_S = 2.0
#: A lost vehicle heard again gets this long (simulated s) to look healthy before the
#: station says why it does not rejoin.
REJOIN_SETTLE_S = 2.0
#: How long (simulated s) a vehicle in offboard stays too low before it counts as fallen.
FALL_CONFIRM_S = 1.0
#: A vehicle climbing faster than this (m/s) is on its way back up, not fallen.
CLIMBING_M_S = 0.3


def fall_threshold_m(altitude_m: float) -> float:
    """How far below the mission altitude a vehicle in offboard has fallen: 30 % of the
    altitude, at least 2 m (PX4 and link-sim hold it within ~0.5 m)."""
    return max(2.0, 0.3 * altitude_m)


class FailsafePolicy(enum.Enum):
    """What the station does when a vehicle leaves offboard control mid-mission."""

    REENGAGE = "reengage"  # stream setpoints, switch back; drop it after `failsafe_tries`
    DROP = "drop"  # take it out of the mission at once (its mate pairs again)
    ABORT = "abort"  # end the mission: HOLD for everyone, a failed verdict


class Mission(Protocol):
    """What a watchdog tells the mission: events, and that it must end."""

    def record(self, event: MissionEvent) -> None: ...
    def request_abort(self, reason: str) -> None: ...


class StationWatch:
    """Stalls of the station's own loop and silences of the whole fleet: nobody's loss."""

    def __init__(self, cfg: RunConfig, station: Station, mission: Mission) -> None:
        self.cfg = cfg
        self.station = station
        self.mission = mission
        #: A tick later than this (wall s) is a stall of the station's loop.
        self.stall_wall_s = max(STATION_STALL_WALL_S, 5 * (1.0 / cfg.rate_hz) / cfg.speed)
        #: Silence before this (simulated s, a stall's end) does not count against a vehicle.
        self.grace_from_s = -math.inf
        self.fleet_silent = False  # no mission vehicle heard (see `check_silence`)
        self.stalls: list[dict[str, float]] = []
        self._last_tick_wall: float | None = None
        self._stall_resumed_wall = -math.inf

    def _now(self) -> float:
        return self.station.clock.now_s()

    def check_stall(self, now: float) -> None:
        """A tick far later than its period on the wall clock: the station's loop stalled.
        Silence before now is then the station's, not the vehicles'."""
        wall = wall_s()
        last, self._last_tick_wall = self._last_tick_wall, wall
        if last is None or wall - last <= self.stall_wall_s:
            return
        self.grace_from_s = now
        self._stall_resumed_wall = wall
        stall = {"wall_s": round(wall - last, 3), "t_s": round(now, 3)}
        self.stalls.append(stall)
        self.mission.record(StationStalled(
            self._now(), wall_s=stall["wall_s"],
            note="silence during the stall does not count against the vehicles"))

    def check_silence(self, now: float) -> str | None:
        """No mission vehicle heard at all is a stall of the network or of the fleet, not every
        vehicle lost; why the mission must abort when it lasted too long, else None."""
        cfg = self.cfg
        wall = wall_s()
        # A stall of the station's own loop is no silence of the fleet.
        silent_wall = wall - max(self.station.last_fleet_message_wall, self._stall_resumed_wall)
        threshold = max(0.3, min(1.0, cfg.lost_timeout_s / 2) / cfg.speed)
        if silent_wall > threshold:
            if not self.fleet_silent:
                self.fleet_silent = True
                # The gap that ends this silence is measured when its first message arrives.
                self.station.longest_fleet_gap_wall_s = 0.0
                self.mission.record(FleetSilent(self._now(),
                                                silent_wall_s=round(silent_wall, 3)))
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
            gap_wall = max(self.station.longest_fleet_gap_wall_s, silent_wall)
            self.mission.record(FleetHeard(self._now(), silent_wall_s=round(gap_wall, 3)))
        return None


class VehicleWatch:
    """Each mission vehicle's silence, control mode and telemetry age; who left the mission and
    why, who comes back. `begin` at the first linking tick, `cancel` at the end."""

    def __init__(self, cfg: RunConfig, station: Station, station_watch: StationWatch,
                 mission: Mission) -> None:
        self.cfg = cfg
        self.station = station
        self.station_watch = station_watch
        self.mission = mission
        #: Vehicles out of the mission, and why (lost, failsafe, rebooted ...).
        self.left_mission: dict[int, str] = {}
        self.failsafes = 0
        #: Vehicles held for stale telemetry (a hold setpoint instead of the guidance's).
        self.held: set[int] = set()
        self.fleet: list[VehicleTrack] = []
        self._controller: LinkingController | None = None
        self._setpoints: Setpoints | None = None
        self._t0_s = 0.0
        self._reboots_at_start: dict[int, int] = {}
        self._reengaging: dict[int, asyncio.Task[None]] = {}
        self._failsafes_of: dict[int, int] = {}  # failsafe episodes per vehicle
        self._low_since: dict[int, float] = {}  # below the mission altitude since
        self._rejoin_pending: set[int] = set()
        self._back_since: dict[int, float] = {}
        self._back_reported: set[int] = set()

    def _now(self) -> float:
        return self.station.clock.now_s()

    def begin(self, fleet: list[VehicleTrack], controller: LinkingController,
              setpoints: Setpoints, t0_s: float) -> None:
        """The linking starts at t0_s: a heartbeat before it shows no failsafe, a reboot
        counts from the reboots seen so far."""
        self.fleet = fleet
        self._controller = controller
        self._setpoints = setpoints
        self._t0_s = t0_s
        self._reboots_at_start = {t.vehicle_id: t.reboots for t in fleet}

    def cancel(self) -> None:
        """The linking is over: no re-engage goes on."""
        for task in self._reengaging.values():
            task.cancel()

    def reengaging(self, t: VehicleTrack) -> bool:
        """Whether the station is switching this vehicle back to OFFBOARD/GUIDED now."""
        return t.vehicle_id in self._reengaging

    def take_rejoined(self) -> list[int]:
        """The vehicles back in the mission since the last call, to put back in the plan."""
        rejoined, self._rejoin_pending = sorted(self._rejoin_pending), set()
        return rejoined

    def steer(self, vel_cmd_ne_m_s: NDArray[np.float64], fresh: NDArray[np.bool_]) -> None:
        """The guidance's velocity (m/s, a row a vehicle) to each vehicle steered by fresh
        telemetry; a hold to the others (stale: said once until fresh again) and to a lost
        one coming back (re-engaging)."""
        setpoints = self._setpoints
        assert setpoints is not None
        for k, t in enumerate(self.fleet):
            if t.lost:
                if self.reengaging(t):  # coming back: hold it there
                    setpoints.hold(t)
                continue
            if not fresh[k]:
                if t.vehicle_id not in self.held:
                    self.held.add(t.vehicle_id)
                    self.mission.record(VehicleHeld(
                        self._now(), vehicle=t.vehicle_id,
                        reason=f"telemetry older than {self.cfg.stale_s:g} s"))
                setpoints.hold(t)
                continue
            self.held.discard(t.vehicle_id)
            v = vel_cmd_ne_m_s[k]
            setpoints.velocity(t, (float(v[0]), float(v[1])))

    # --- lost and found ---------------------------------------------------------------------
    def leave(self, t: VehicleTrack, now: float, reason: str) -> None:
        """Take a vehicle out of the mission (its mate pairs again at the next phase)."""
        assert self._controller is not None
        if t.lost:
            return
        t.lost = True
        self.left_mission[t.vehicle_id] = reason
        self._back_since.pop(t.vehicle_id, None)
        self.held.discard(t.vehicle_id)
        self.mission.record(self._controller.drop_vehicle(now, t.vehicle_id, reason))

    def check_silent_vehicles(self, now: float) -> None:
        """Silent too long: out of the mission; heard again: maybe back in it."""
        if self.station_watch.fleet_silent:
            return  # everyone silent: a stall, see StationWatch.check_silence
        grace_from_s = self.station_watch.grace_from_s
        for t in self.fleet:
            silent = now - max(t.last_message_s, grace_from_s)
            if not t.lost and silent > self.cfg.lost_timeout_s:
                self.leave(t, now, f"silent for {now - t.last_message_s:.1f} s")
            elif t.lost and now - t.last_message_s < 1.0:
                self._maybe_rejoin(t, now)

    def check_altitude(self, now: float) -> None:
        """A vehicle flying the mission's setpoints (offboard) that stays more than
        `fall_threshold_m` below the mission altitude for FALL_CONFIRM_S, and is not climbing
        back, cannot hold it (a motor gone, a crash): it leaves the mission, and its mate
        pairs again."""
        assert self._setpoints is not None
        drop_m = fall_threshold_m(self.cfg.altitude_m)
        for t in self.fleet:
            vid = t.vehicle_id
            fix = t.local_fix
            if (t.lost or vid in self._reengaging or not t.in_offboard or fix is None
                    or now - fix.received_s > self.cfg.stale_s):
                self._low_since.pop(vid, None)
                continue
            altitude = self._setpoints.altitude_of(t)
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
        assert self._setpoints is not None
        cfg = self.cfg
        return (
            why.startswith("silent") and cfg.rejoin and t.armed
            and t.reboots == self._reboots_at_start.get(t.vehicle_id, 0)
            and t.local_fix is not None and now - t.local_fix.received_s <= cfg.stale_s
            and abs(self._setpoints.altitude_of(t) - cfg.altitude_m) < 1.0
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
                self.mission.record(VehicleBack(self._now(), vehicle=vid, note=note))
            return
        if vid in self._reengaging or vid in self._rejoin_pending:
            return
        if t.in_offboard:
            self._rejoin(t)
        else:
            self._start_reengage(t, rejoin=True)

    def _rejoin(self, t: VehicleTrack) -> None:
        t.lost = False
        reason = self.left_mission.pop(t.vehicle_id, "")
        self._back_reported.discard(t.vehicle_id)
        self._back_since.pop(t.vehicle_id, None)
        self._rejoin_pending.add(t.vehicle_id)
        self.mission.record(VehicleRejoined(self._now(), vehicle=t.vehicle_id, was=reason,
                                            note="back in the mission from the next phase"))

    # --- the failsafe policy ------------------------------------------------------------------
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

    def check_failsafes(self, now: float) -> None:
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
            note, taken = self.station.others.failsafe_note(t.key, now, episodes,
                                                           self.station.name)
            why += note
            # A vehicle that keeps falling back after being re-engaged is not fit to fly on.
            recurring = episodes > self.cfg.failsafe_tries or taken
            recoverable = t.armed and not rebooted and not recurring
            action = policy.value if recoverable or policy is FailsafePolicy.ABORT else "drop"
            if recurring and not taken:
                why += f"; failsafe {episodes} times in this mission"
            self.mission.record(Failsafe(self._now(), vehicle=vid, mode=t.mode, reason=why,
                                         action=action, statustext=t.last_statustext))
            if policy is FailsafePolicy.ABORT:
                self.mission.request_abort(f"{t.name} {why} (--on-failsafe abort)")
                return
            if action == "drop":
                self.leave(t, now, f"failsafe: {why}")
                continue
            self._start_reengage(t, rejoin=False)

    def _start_reengage(self, t: VehicleTrack, *, rejoin: bool) -> None:
        task = asyncio.create_task(self._reengage(t, rejoin=rejoin))
        self._reengaging[t.vehicle_id] = task
        vid = t.vehicle_id

        def done(_task: asyncio.Task[None]) -> None:
            if self._reengaging.get(vid) is _task:
                del self._reengaging[vid]

        task.add_done_callback(done)

    async def _reengage(self, t: VehicleTrack, *, rejoin: bool) -> None:
        """Switch a vehicle back to OFFBOARD (PX4) or GUIDED (ArduPilot) while its setpoints
        stream, `failsafe_tries` times at most; it leaves the mission if that fails."""
        clock, vid = self.station.clock, t.vehicle_id
        assert t.autopilot is not None and self._setpoints is not None
        for attempt in range(1, self.cfg.failsafe_tries + 1):
            if rejoin:  # a returning vehicle streams hold setpoints before the switch
                for _ in range(5):
                    self._setpoints.hold(t)
                    await clock.sleep(1.0 / self.cfg.rate_hz)
            with contextlib.suppress(CommandError):
                await self.station.set_mode(t.key, t.profile.offboard_mode())
            deadline = clock.now_s() + REENGAGE_WAIT_S
            while clock.now_s() < deadline and not (t.in_offboard and t.armed):
                await clock.sleep(0.1)
            if t.in_offboard and t.armed:
                self.mission.record(FailsafeRecovered(self._now(), vehicle=vid,
                                                      attempt=attempt))
                if rejoin:
                    self._rejoin(t)
                return
        if not rejoin:
            self.leave(t, clock.now_s(), f"failsafe: not re-engaged after "
                       f"{self.cfg.failsafe_tries} tries (mode {t.mode})")
