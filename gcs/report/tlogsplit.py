"""One tlog per vehicle from a run directory's telemetry.tlog (`link-gcs report DIR
--split-tlog`): pymavlink's tools (mavflighttime.py, mavtogpx.py, mavlogdump.py) then read one
vehicle's flight at a time.

The tlog holds every frame the station received and sent, each record a big-endian uint64 of
microseconds since the Unix epoch and one MAVLink 1 or 2 frame (gcs/mavlink/tlog.py). A
vehicle's file, telemetry.sysid-N.tlog, keeps the records in their order and their stamps:
the frames the vehicle sent (its sysid in the header), and the frames a ground station (sysid
255, or any sysid that sent a MAV_TYPE_GCS heartbeat) addressed to it (`target_system` N) or
to every vehicle (no target_system, or 0). The tlog does not record the network a frame came
on: with several --connect networks, vehicles that share a sysid share a file.

A record cut short (a killed station's last one) ends the reading, as does one that is no
MAVLink frame; what was left unread is counted (`TlogSplit.unread_bytes`).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.codec import GCS_SYSID
from gcs.mavlink.tlog import os_reason

#: A vehicle's tlog in the run directory.
SPLIT_TLOG_NAME = "telemetry.sysid-{sysid}.tlog"
_STAMP = struct.Struct(">Q")
_V1_MAGIC, _V2_MAGIC = 0xFE, 0xFD
_V1_HEADER, _V2_HEADER, _CRC, _SIGNATURE = 6, 10, 2, 13
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_BROADCAST = 0


class TlogSplitError(ValueError):
    """A tlog that cannot be read or a split file that cannot be written; one line."""


@dataclass(frozen=True)
class Record:
    """One tlog record: where it lies in the file, who sent it, whom it is for."""

    start: int
    end: int
    source_sysid: int
    #: The frame's target_system; None when the message has none.
    target_sysid: int | None
    is_gcs_heartbeat: bool


@dataclass
class TlogSplit:
    """What a split wrote: sysid -> (its file, its frame count), and what was left unread."""

    files: dict[int, tuple[Path, int]] = field(default_factory=dict)
    records: int = 0
    unread_bytes: int = 0


def _frame_length(data: bytes, at: int) -> int | None:
    """The length of the MAVLink frame at `at`, None when none starts there."""
    magic = data[at]
    if magic == _V2_MAGIC and at + 3 <= len(data):
        signature = _SIGNATURE if data[at + 2] & _SIGNED else 0
        return _V2_HEADER + data[at + 1] + _CRC + signature
    if magic == _V1_MAGIC and at + 2 <= len(data):
        return _V1_HEADER + data[at + 1] + _CRC
    return None


def _decoded(mav: Any, frame: bytes) -> Any:
    """The frame's message (pymavlink's; the signature is not checked), None if it does not
    parse (a bad CRC, an id the dialect lacks)."""
    try:
        messages = mav.parse_buffer(frame) or []
    except mavlink.MAVError:
        return None
    good = [m for m in messages if not isinstance(m, mavlink.MAVLink_bad_data)]
    return good[0] if good else None


def read_records(data: bytes) -> tuple[list[Record], int]:
    """The records of a tlog's bytes, and how many bytes at the end could not be read."""
    records: list[Record] = []
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    at = 0
    while at + _STAMP.size < len(data):
        frame_at = at + _STAMP.size
        length = _frame_length(data, frame_at)
        if length is None or frame_at + length > len(data):
            break
        end = frame_at + length
        frame = data[frame_at:end]
        source = frame[5] if frame[0] == _V2_MAGIC else frame[3]
        msg = _decoded(mav, frame) if _may_matter(frame) else None
        target = getattr(msg, "target_system", None) if msg is not None else None
        gcs_heartbeat = (msg is not None and msg.get_type() == "HEARTBEAT"
                         and msg.type == mavlink.MAV_TYPE_GCS)
        records.append(Record(at, end, source, target, gcs_heartbeat))
        at = end
    return records, len(data) - at


def _may_matter(frame: bytes) -> bool:
    """Whether the frame is a HEARTBEAT (a ground station's?) or a message with a
    target_system: the frames decoded to see."""
    msgid = (int.from_bytes(frame[7:10], "little") if frame[0] == _V2_MAGIC else frame[5])
    if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        return True
    cls = mavlink.mavlink_map.get(msgid)
    return cls is not None and "target_system" in cls.fieldnames


def owners(records: list[Record]) -> Iterator[tuple[Record, list[int]]]:
    """Each record with the vehicles whose file it goes to."""
    stations = {GCS_SYSID, _BROADCAST} | {r.source_sysid for r in records if r.is_gcs_heartbeat}
    vehicles = sorted({r.source_sysid for r in records if r.source_sysid not in stations}
                      | {r.target_sysid for r in records if r.source_sysid in stations
                         and r.target_sysid not in (None, _BROADCAST)
                         and r.target_sysid not in stations})
    for r in records:
        if r.source_sysid not in stations:
            yield r, [r.source_sysid]
        elif r.target_sysid in (None, _BROADCAST):
            yield r, vehicles
        elif r.target_sysid in vehicles:
            yield r, [r.target_sysid]
        else:
            yield r, []  # between ground stations


def split_tlog(tlog: Path, out_dir: Path | None = None) -> TlogSplit:
    """Write one tlog per vehicle beside `tlog` (or into out_dir); TlogSplitError (one line)
    when it cannot be read or a file cannot be written."""
    try:
        data = tlog.read_bytes()
    except OSError as exc:
        raise TlogSplitError(f"cannot read {tlog}: {os_reason(exc)}") from None
    records, unread = read_records(data)
    parts: dict[int, list[bytes]] = {}
    for record, sysids in owners(records):
        chunk = data[record.start:record.end]
        for sysid in sysids:
            parts.setdefault(sysid, []).append(chunk)
    result = TlogSplit(records=len(records), unread_bytes=unread)
    where = tlog.parent if out_dir is None else out_dir
    for sysid in sorted(parts):
        path = where / SPLIT_TLOG_NAME.format(sysid=sysid)
        try:
            path.write_bytes(b"".join(parts[sysid]))
        except OSError as exc:
            raise TlogSplitError(f"cannot write {path}: {os_reason(exc)}") from None
        result.files[sysid] = (path, len(parts[sysid]))
    return result
