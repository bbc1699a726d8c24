"""gcs/report/tlogsplit.py: a tlog written by gcs/mavlink/tlog.py's writer, split per vehicle,
read back by pymavlink's own reader (mavutil.mavlink_connection, as mavlogdump.py and
mavflighttime.py read a tlog): each vehicle's frames and the station's frames addressed to it
or to everyone, in order and with their stamps."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs import cli
from gcs.cli_simulate import split_report
from gcs.mavlink.tlog import TlogWriter
from gcs.report.rundir import is_run_file
from gcs.report.tlogsplit import read_records, split_tlog

T0_US = 1_700_000_000_000_000


def _mav(sysid: int, compid: int = 1) -> Any:
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _position(sysid: int, t_ms: int) -> Any:
    return mavlink.MAVLink_global_position_int_message(t_ms, 473977420, 85455940, 498000,
                                                       10000, 100, 0, 0, 0)


def write_fleet_tlog(path: Path) -> list[tuple[int, str, int | None]]:
    """Two vehicles and a station talking; (source sysid, type, target) of each frame."""
    vehicles = {1: _mav(1), 2: _mav(2)}
    station, other_gcs = _mav(255, 190), _mav(250, 190)
    frames: list[tuple[Any, Any]] = []
    for k in range(3):
        for sysid, mav in vehicles.items():
            frames.append((mav, mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)))
            frames.append((mav, _position(sysid, 100 * k)))
        frames.append((station, mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)))
    frames.append((station, mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)))
    frames.append((station, mavlink.MAVLink_set_position_target_local_ned_message(
        0, 2, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, 1, 2, -10, 0, 0, 0, 0, 0, 0,
        0, 0)))
    frames.append((vehicles[1], mavlink.MAVLink_command_ack_message(
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 255, 190)))
    # a second ground station (its own sysid): its heartbeat marks it, its command is for 2
    frames.append((other_gcs, mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)))
    frames.append((other_gcs, mavlink.MAVLink_command_long_message(
        2, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0, 0, 0, 0, 0)))
    # the station broadcasts a request (target 0): every vehicle's file
    frames.append((station, mavlink.MAVLink_command_long_message(
        0, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 33, 0, 0, 0, 0, 0, 0)))
    now_us = [T0_US]
    writer = TlogWriter(path, clock_unix_s=lambda: now_us[0] / 1e6)
    seen = []
    for mav, msg in frames:
        writer.write(msg.pack(mav))
        now_us[0] += 50_000
        seen.append((mav.srcSystem, msg.get_type(), getattr(msg, "target_system", None)))
    writer.close()
    return seen


def read_with_pymavlink(path: Path) -> list[tuple[int, str, int | None, float]]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            continue
        out.append((msg.get_srcSystem(), msg.get_type(), getattr(msg, "target_system", None),
                    msg._timestamp))
    return out


def test_each_vehicle_gets_its_frames_and_those_addressed_to_it(tmp_path: Path) -> None:
    tlog = tmp_path / "telemetry.tlog"
    sent = write_fleet_tlog(tlog)
    split = split_tlog(tlog)
    assert split.records == len(sent) and split.unread_bytes == 0
    assert sorted(split.files) == [1, 2]
    whole = read_with_pymavlink(tlog)
    assert [(s, t, g) for s, t, g, _ in whole] == sent
    for sysid, (path, frames) in split.files.items():
        assert path == tmp_path / f"telemetry.sysid-{sysid}.tlog"
        got = read_with_pymavlink(path)
        assert len(got) == frames
        expected = [(s, t, g, stamp) for s, t, g, stamp in whole
                    if s == sysid or (s in (255, 250) and g in (None, 0, sysid))]
        assert got == expected  # same frames, same order, same stamps
        assert all(s == sysid for s, t, _, _ in got if t == "GLOBAL_POSITION_INT")
    one = read_with_pymavlink(split.files[1][0])
    assert ("COMMAND_LONG", 1) in [(t, g) for _, t, g, _ in one]
    assert ("COMMAND_ACK", 255) in [(t, g) for _, t, g, _ in one]  # its own, to the station
    assert "SET_POSITION_TARGET_LOCAL_NED" not in [t for _, t, _, _ in one]
    two = [(s, t, g) for s, t, g, _ in read_with_pymavlink(split.files[2][0])]
    assert (250, "COMMAND_LONG", 2) in two and (255, "SET_POSITION_TARGET_LOCAL_NED", 2) in two
    assert (255, "COMMAND_LONG", 0) in two and (255, "HEARTBEAT", None) in two
    assert (250, "HEARTBEAT", None) in two  # a ground station's heartbeat is everyone's


def test_a_cut_last_record_is_left_out_and_counted(tmp_path: Path) -> None:
    tlog = tmp_path / "telemetry.tlog"
    sent = write_fleet_tlog(tlog)
    data = tlog.read_bytes()
    tlog.write_bytes(data[:-5])
    records, unread = read_records(tlog.read_bytes())
    assert len(records) == len(sent) - 1
    assert unread == len(data) - 5 - records[-1].end
    assert split_tlog(tlog).unread_bytes == unread


def test_signed_frames_are_split_too(tmp_path: Path) -> None:
    key = bytes(range(32))
    mav = _mav(3)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 1
    writer = TlogWriter(tmp_path / "telemetry.tlog", clock_unix_s=lambda: T0_US / 1e6)
    for k in range(4):
        writer.write(_position(3, k).pack(mav))
    writer.close()
    split = split_tlog(tmp_path / "telemetry.tlog")
    assert list(split.files) == [3] and split.files[3][1] == 4


def test_report_split_tlog_prints_each_file(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    write_fleet_tlog(run / "telemetry.tlog")
    split_report(run)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{run / 'telemetry.tlog'}: 21 frames, 2 vehicles"
    assert out[1].startswith(f"{run / 'telemetry.sysid-1.tlog'} (")
    # --overwrite may remove the split files: they are a run's own files
    assert is_run_file("telemetry.sysid-12.tlog")


def test_report_without_a_tlog_is_one_line(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["report", str(tmp_path), "--split-tlog"]) == 2
    err = capsys.readouterr().err
    assert err == (f"link-gcs: error: {tmp_path} has no telemetry.tlog (only runs over "
                   "MAVLink record one)\n")


def test_report_names_the_vehicles_that_share_a_sysid(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    write_fleet_tlog(run / "telemetry.tlog")
    identities = {"1": {"network": 0, "sysid": 1}, "2": {"network": 0, "sysid": 2},
                  "1001": {"network": 1, "sysid": 1}}
    (run / "summary.json").write_text(json.dumps({"vehicle_identities": identities}))
    split_report(run)
    out = capsys.readouterr().out.splitlines()
    assert out[1].endswith("frames; vehicles 1, 1001 share it: the tlog records no network)")
    assert "share" not in out[2]
