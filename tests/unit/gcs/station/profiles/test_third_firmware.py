"""A third firmware is one profile and one registry entry: the station reads a vehicle's
firmware only through its profile. A minimal profile defined here takes PX4's place in the
registry (a real third firmware would also add its AutopilotKind member in linkwire), and the
mode checks, the setpoints, the stream fallback and the take-over check follow it; and no
station module outside gcs/station/profiles/ names a firmware."""

from __future__ import annotations

import asyncio
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import gcs
from gcs.mavlink.transport import VehicleKey
from gcs.station.profiles import PROFILES, ModeRequest, Profile, VelocitySetpoint
from gcs.station.setpoints import Setpoints
from gcs.station.streams import StreamRequests
from gcs.station.takeover import flown_text, taken_fleet_text
from gcs.station.vehicles import LocalFix, VehicleTrack
from linkwire.modes import AutopilotKind

FOLLOW, STAY = 41, 42
MASK = 0x0FFF


class ThirdProfile:
    """A made-up firmware: modes FOLLOW and STAY, one mask for everything."""

    kind = AutopilotKind.PX4  # the registry slot it takes in this test
    takes_off_in_offboard = True
    legacy_stream_fallback = True
    offboard_means_streaming = True

    def mode_name(self, custom_mode: int) -> str:
        return {FOLLOW: "FOLLOW", STAY: "STAY"}.get(custom_mode, "OTHER")

    def offboard_mode(self) -> ModeRequest:
        return ModeRequest(FOLLOW)

    def hold_mode(self) -> ModeRequest:
        return ModeRequest(STAY)

    def is_offboard(self, custom_mode: int) -> bool:
        return custom_mode == FOLLOW

    def is_hold(self, custom_mode: int) -> bool:
        return custom_mode == STAY

    def takeoff_altitude_m(self, altitude_amsl_m: float, rel_alt_m: float) -> float:
        return rel_alt_m

    def velocity_setpoint(self, vel_ne_m_s: tuple[float, float], local_down_target_m: float,
                          local_down_now_m: float | None) -> VelocitySetpoint:
        return VelocitySetpoint(MASK, vel_ne_m_s, local_down_target_m, 0.25)


@pytest.fixture
def third(monkeypatch: pytest.MonkeyPatch) -> Profile:
    profile = ThirdProfile()
    monkeypatch.setitem(PROFILES, AutopilotKind.PX4, profile)
    return profile


def track(custom_mode: int = 0) -> VehicleTrack:
    t = VehicleTrack(VehicleKey(0, 1), 1, autopilot=AutopilotKind.PX4, custom_mode=custom_mode)
    t.local_fix = LocalFix(0.0, 0.0, -9.0, 0.0, 0.0, 0.0, received_s=0.0)
    return t


def test_every_firmware_has_its_profile() -> None:
    assert set(PROFILES) == set(AutopilotKind)
    assert all(profile.kind is kind for kind, profile in PROFILES.items())


def test_a_vehicle_is_read_and_named_by_its_profile(third: Profile) -> None:
    assert track().profile is third
    assert track(FOLLOW).mode == "FOLLOW" and track(FOLLOW).in_offboard
    assert track(STAY).mode == "STAY" and track(STAY).in_hold and not track(STAY).in_offboard


def test_a_vehicle_of_unknown_firmware_has_no_profile() -> None:
    t = VehicleTrack(VehicleKey(0, 1), 1)
    assert t.mode == "unknown" and not t.in_offboard and not t.in_hold
    with pytest.raises(LookupError, match="sysid 1"):
        _ = t.profile


def test_the_setpoint_sent_is_the_one_its_profile_builds(third: Profile) -> None:
    sent: list[VelocitySetpoint] = []
    station: Any = SimpleNamespace(send_velocity=lambda t, sp: sent.append(sp))
    frame: Any = SimpleNamespace(local_down_for=lambda vehicle_id, down_m: down_m - 1.0)
    Setpoints(station, frame, altitude_m=10.0).velocity(track(), (1.0, 2.0))
    assert sent == [VelocitySetpoint(MASK, (1.0, 2.0), -11.0, 0.25)]


def test_the_legacy_stream_request_follows_the_profile(third: Profile) -> None:
    legacy: list[int] = []

    async def refuse(*_: object, **__: object) -> int:
        return int(mavlink.MAV_RESULT_UNSUPPORTED)

    station: Any = SimpleNamespace(
        clock=SimpleNamespace(now_s=lambda: 0.0), set_message_interval=refuse,
        request_message=refuse, request_data_stream=lambda key, group, hz: legacy.append(group))
    asyncio.run(StreamRequests(station, 25.0).ask(track()))
    assert mavlink.MAV_DATA_STREAM_POSITION in legacy  # PX4's own profile never asks so


def test_its_offboard_mode_says_another_station_streams_setpoints(third: Profile) -> None:
    assert flown_text(track(FOLLOW)) == "in FOLLOW"
    assert flown_text(track(STAY)) is None
    station: Any = SimpleNamespace(
        transport=SimpleNamespace(routes={}),
        others=SimpleNamespace(reattribute=lambda routes: None, commanding=lambda keys: [],
                               stations={}))
    text = taken_fleet_text(station, [track(FOLLOW)], "discovery")
    assert text is not None and "streams their setpoints" in text


def test_no_station_code_outside_the_profiles_names_a_firmware() -> None:
    root = Path(gcs.__file__).parent
    profiles = root / "station" / "profiles"
    member = re.compile(r"AutopilotKind\.[A-Z][A-Z0-9_]*\b")
    named = [f"{path.relative_to(root)}: {line.strip()}"
             for path in root.rglob("*.py") if profiles not in path.parents
             for line in path.read_text().splitlines() if member.search(line)]
    assert named == []
