"""What the ground station knows of each vehicle, updated from its MAVLink messages.

A dispatch table maps message types to small update methods. Times are the station clock's
simulated seconds at reception (`received_s`); positions are kept in the vehicle's own frames
(LOCAL_POSITION_NED, GLOBAL_POSITION_INT) and put into the fleet's common frame by
`gcs.station.frame`.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey
from gcs.station.profiles import Profile, profile_for
from linkwire.latch import LATCH_REPORT_NAME
from linkwire.modes import AutopilotKind

PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK
GPS_3D_FIX = mavlink.GPS_FIX_TYPE_3D_FIX
#: STATUSTEXT.text holds 50 characters; a longer text is sent in chunks with one id.
STATUSTEXT_CHUNK_CHARS = 50
#: A text of more chunks than this is shown as it stands; more pending ids than this: the
#: oldest is forgotten (a vehicle that never sends a last chunk cannot grow the table).
MAX_STATUSTEXT_CHUNKS = 20
MAX_PENDING_STATUSTEXTS = 4
#: A vehicle's time_boot_ms going back by more than this (s) means it rebooted.
REBOOT_BACKSTEP_S = 1.0
#: GPS_RAW_INT's "unknown" of its uint16 fields (eph).
GPS_UNKNOWN_U16 = 0xFFFF


class AccuracySource(enum.Enum):
    """Where a vehicle's horizontal position accuracy was read (summary.json, the preflight)."""

    H_ACC = "GPS_RAW_INT h_acc"  # the receiver's 1-sigma, mm (MAVLink 2 extension)
    EPH = "GPS_RAW_INT eph"  # HDOP x 100, read as centimetres: a rough figure
    NONE = "not reported"


@dataclass(frozen=True)
class PositionAccuracy:
    """A vehicle's reported horizontal position accuracy: sigma_m, 1-sigma per horizontal
    axis (m; 0 when the vehicle reports none, or reports 0), from its last GPS_RAW_INT."""

    sigma_m: float
    source: AccuracySource
    fix_type: int
    received_s: float

    def age_s(self, now_s: float) -> float:
        return now_s - self.received_s

    def as_dict(self) -> dict[str, object]:
        """summary.json's account of it (docs/run-directory.md, `position_accuracy`)."""
        return {"sigma_m": round(self.sigma_m, 4), "source": self.source.value,
                "fix_type": self.fix_type}


def accuracy_from_gps_raw(msg: Any, now_s: float) -> PositionAccuracy:
    """The horizontal accuracy a GPS_RAW_INT reports.

    h_acc (mm) is the receiver's one-sigma horizontal uncertainty: PX4 fills it from its GPS
    driver's eph (metres), ArduPilot from its receiver's horizontal accuracy (0 when the
    receiver gives none), and ArduPilot's EKF takes it as each horizontal axis' variance's
    root; so do we (read as per axis, a radial figure only over-states it). 0 in a message
    whose other accuracy extensions are filled (v_acc, vel_acc) is a reported zero (link-sim
    without estimator noise: the estimate is the truth). With no accuracy extension at all
    (MAVLink 1, or a receiver that gives none), eph: both autopilots send HDOP x 100 there,
    which the field's older definition called centimetres; it is read so, eph / 100 m, a
    rough figure (UINT16_MAX: unknown). Neither: sigma 0, `NONE`.
    """
    fix = int(msg.fix_type)
    h_acc_mm = int(getattr(msg, "h_acc", 0) or 0)
    other_acc = int(getattr(msg, "v_acc", 0) or 0) or int(getattr(msg, "vel_acc", 0) or 0)
    if h_acc_mm > 0 or other_acc > 0:
        return PositionAccuracy(h_acc_mm / 1000.0, AccuracySource.H_ACC, fix, now_s)
    eph_cm = int(msg.eph)
    if 0 < eph_cm < GPS_UNKNOWN_U16:
        return PositionAccuracy(eph_cm / 100.0, AccuracySource.EPH, fix, now_s)
    return PositionAccuracy(0.0, AccuracySource.NONE, fix, now_s)


@dataclass
class GlobalFix:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
    received_s: float


@dataclass
class LocalFix:
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    received_s: float


@dataclass
class VehicleTrack:
    key: VehicleKey
    vehicle_id: int
    autopilot: AutopilotKind | None = None
    base_mode: int = 0
    custom_mode: int = 0
    heartbeat_s: float = -math.inf
    last_message_s: float = -math.inf
    gps_fix_type: int = 0
    #: The horizontal accuracy of its last GPS_RAW_INT (None before one came).
    accuracy: PositionAccuracy | None = None
    home: GlobalFix | None = None
    global_fix: GlobalFix | None = None
    local_fix: LocalFix | None = None
    prearm_ok: bool = False
    latch_group_sysid: int | None = None
    landed_state: int = mavlink.MAV_LANDED_STATE_UNDEFINED
    statustexts: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    lost: bool = False
    #: The autopilot's latest time_boot_ms (s), and how often it went back (a reboot).
    boot_time_s: float | None = None
    reboots: int = 0
    #: When each message type the table reads was last heard (station s): what never came.
    heard_s: dict[str, float] = field(default_factory=dict)
    #: Chunks of long STATUSTEXTs still coming, by their id, then chunk_seq.
    statustext_chunks: dict[int, dict[int, str]] = field(default_factory=dict)

    @property
    def sysid(self) -> int:
        return self.key.sysid

    @property
    def name(self) -> str:
        net = f"network {self.key.network} " if self.key.network else ""
        return f"vehicle {net}sysid {self.sysid}"

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def profile(self) -> Profile:
        """What the station does for its firmware (gcs.station.profiles). Known from its
        first autopilot heartbeat on, so for every vehicle of a fleet; LookupError before."""
        if self.autopilot is None:
            raise LookupError(f"{self.name}: its autopilot is not known yet")
        return profile_for(self.autopilot)

    @property
    def mode(self) -> str:
        return self.profile.mode_name(self.custom_mode) if self.autopilot else "unknown"

    @property
    def in_offboard(self) -> bool:
        return self.autopilot is not None and self.profile.is_offboard(self.custom_mode)

    @property
    def in_hold(self) -> bool:
        return self.autopilot is not None and self.profile.is_hold(self.custom_mode)

    @property
    def last_statustext(self) -> str | None:
        return self.statustexts[-1] if self.statustexts else None


class VehicleTable:
    """Every vehicle heard, keyed by (network, sysid), and the message dispatch."""

    def __init__(self, now_s: Callable[[], float]) -> None:
        self.now_s = now_s
        self.vehicles: dict[VehicleKey, VehicleTrack] = {}
        self.on_statustext: Callable[[VehicleTrack, str], None] | None = None
        self._dispatch: dict[str, Callable[[VehicleTrack, Any, float], None]] = {
            "HEARTBEAT": self._heartbeat,
            "SYS_STATUS": self._sys_status,
            "GPS_RAW_INT": self._gps_raw,
            "GLOBAL_POSITION_INT": self._global_position,
            "LOCAL_POSITION_NED": self._local_position,
            "HOME_POSITION": self._home,
            "NAMED_VALUE_INT": self._named_int,
            "EXTENDED_SYS_STATE": self._extended_state,
            "STATUSTEXT": self._statustext,
        }

    def handle(self, key: VehicleKey, msg: Any) -> VehicleTrack | None:
        """Update the table from one message; returns the vehicle, or None if ignored."""
        now = self.now_s()
        kind, autopilot = msg.get_type(), msg.get_srcComponent() == 1
        track = self.vehicles.get(key)
        if track is None:
            if kind != "HEARTBEAT" or not autopilot:
                return None  # a vehicle is discovered by its autopilot's heartbeat
            track = VehicleTrack(VehicleKey(*key), VehicleKey(*key).vehicle_id)
            self.vehicles[key] = track
        track.last_message_s = now
        stamp = getattr(msg, "time_boot_ms", None)
        if stamp is not None and autopilot:
            self._boot_time(track, int(stamp) / 1000.0)
        update = self._dispatch.get(kind)
        if update is not None:
            track.heard_s[kind] = now
            update(track, msg, now)
        return track

    @staticmethod
    def _boot_time(t: VehicleTrack, boot_s: float) -> None:
        """Boot time going back by more than REBOOT_BACKSTEP_S is a reboot."""
        if t.boot_time_s is not None and boot_s < t.boot_time_s - REBOOT_BACKSTEP_S:
            t.reboots += 1
        t.boot_time_s = boot_s

    def _heartbeat(self, t: VehicleTrack, msg: Any, now: float) -> None:
        if msg.get_srcComponent() != 1:
            return
        t.autopilot = AutopilotKind.from_heartbeat(msg.autopilot) or t.autopilot
        t.base_mode = int(msg.base_mode)
        t.custom_mode = int(msg.custom_mode)
        t.heartbeat_s = now

    def _sys_status(self, t: VehicleTrack, msg: Any, now: float) -> None:
        t.prearm_ok = bool(msg.onboard_control_sensors_health & PREARM_BIT)

    def _gps_raw(self, t: VehicleTrack, msg: Any, now: float) -> None:
        t.gps_fix_type = int(msg.fix_type)
        t.accuracy = accuracy_from_gps_raw(msg, now)

    def _global_position(self, t: VehicleTrack, msg: Any, now: float) -> None:
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        if abs(lat) <= 90 and abs(lon) <= 180 and abs(alt) < 100_000:
            t.global_fix = GlobalFix(lat, lon, alt, now)

    def _local_position(self, t: VehicleTrack, msg: Any, now: float) -> None:
        n, e, d = float(msg.x), float(msg.y), float(msg.z)
        vn, ve, vd = float(msg.vx), float(msg.vy), float(msg.vz)
        # abs(NaN) < 1e6 is False, and so is abs(inf) < 1e6: finite and sane in one test
        if (abs(n) < 1e6 and abs(e) < 1e6 and abs(d) < 1e6 and abs(vn) < 1e6
                and abs(ve) < 1e6 and abs(vd) < 1e6):
            t.local_fix = LocalFix(n, e, d, vn, ve, vd, now)

    def _home(self, t: VehicleTrack, msg: Any, now: float) -> None:
        t.home = GlobalFix(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3, now)

    def _named_int(self, t: VehicleTrack, msg: Any, now: float) -> None:
        name = msg.name.decode() if isinstance(msg.name, bytes) else str(msg.name)
        if name.rstrip("\x00") == LATCH_REPORT_NAME:
            t.latch_group_sysid = int(msg.value)

    def _extended_state(self, t: VehicleTrack, msg: Any, now: float) -> None:
        t.landed_state = int(msg.landed_state)

    def _statustext(self, t: VehicleTrack, msg: Any, now: float) -> None:
        """One line per text: a long one comes in chunks of 50 characters that share an id
        (MAVLink 2's `id`, `chunk_seq`; the last chunk is shorter), joined here in order."""
        text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else msg.text
        text = str(text).rstrip("\x00")
        text_id = int(getattr(msg, "id", 0) or 0)
        if text_id:
            chunks = t.statustext_chunks.setdefault(text_id, {})
            chunks[int(getattr(msg, "chunk_seq", 0) or 0)] = text
            if len(text) >= STATUSTEXT_CHUNK_CHARS and len(chunks) < MAX_STATUSTEXT_CHUNKS:
                while len(t.statustext_chunks) > MAX_PENDING_STATUSTEXTS:
                    t.statustext_chunks.pop(next(iter(t.statustext_chunks)))
                return  # more to come
            del t.statustext_chunks[text_id]
            text = "".join(chunks[k] for k in sorted(chunks))
        t.statustexts.append(text)
        if self.on_statustext is not None:
            self.on_statustext(t, text)
