"""Scenario files: a mission test in TOML (docs/scenario-files.md), loaded, checked, flown.

A scenario file (`NAME.scenario.toml`) says which fleet to fly (`[fleet]`), how the station
flies it (`[mission]`, `[guidance]`), what breaks and when (`[[fault]]`), and what the outcome
must be (`[expect]`). `load_scenario` reads and checks the whole file before anything flies:
an unknown key, a wrong type, a value out of its range, a fault for a vehicle the fleet does
not have or at a negative time is a `ScenarioError`, whose str() is one line naming the file
and the key (`bad.scenario.toml: fault[2].vehicle: no vehicle 9 in a fleet of 4`).

`linktest.scenario_run`'s `fly_scenario` (a coroutine) and `run_scenario` (on a loop of its
own, the virtual clock by default) fly it on a `SimFleet`, or on real vehicles through
connection URLs, inject the faults from a background task at their times (simulated seconds
after the start of their phase, on the station's clock), and return a `ScenarioResult`: the
`Outcome` and the failed expectations, each one line (`expect.max_total_time_s: 131.2 s >
120 s`). What a checked scenario holds is `linktest.scenario_spec`.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from gcs.guidance import GuidanceParams
from gcs.guidance.params import LINK_ON
from gcs.option_ranges import (
    ALTITUDE_M,
    APPROACH_FLOOR_M_S,
    DELTA_M,
    K_GAIN,
    MAX_SPEED_M_S,
    PERCENT,
    POSITION_SIGMA_M,
    PROXIMITY_SIGMAS,
    SEED,
    SWEEP_M_S,
    TIMEOUT_S,
)
from gcs.station.policy import FailsafePolicy
from linktest.faults import CLEARABLE, PX4_ONLY, Fault
from linktest.scenario_spec import (
    AT_S,
    CAPTURE_DISTANCE_M,
    COUNT_RANGE,
    DEFAULT_SPEED_LIMIT_M_S,
    LATENCY_MS,
    OFF,
    SEPARATION_M,
    SUFFIX,
    TALLY,
    VERDICTS,
    WEIGHT,
    Expect,
    FaultSpec,
    FleetSpec,
    MissionSpec,
    Scenario,
    ScenarioError,
    toml_bool,
)
from linkwire.argtypes import RangedFloat, RangedInt
from linkwire.positions import PositionsError
from vehicle_sim.autopilot.failures import MOTOR_SLOTS
from vehicle_sim.autopilot.registry import PERSONALITIES
from vehicle_sim.estimator import PRESETS
from vehicle_sim.positions import load_positions

# --- reading and checking ------------------------------------------------------------------
_TOP_KEYS = ("description", "fleet", "mission", "guidance", "fault", "expect")
_FAULT_KEYS = ("at_s", "phase", "vehicle", "kind", "value", "clear_at_s", "from_deg")
_GUIDANCE_RANGES: dict[str, RangedFloat] = {
    "Wa": WEIGHT, "Wr": WEIGHT, "Wf": WEIGHT, "K": K_GAIN, "delta": DELTA_M,
    "speed_limit_m_s": MAX_SPEED_M_S, "approach_floor_m_s": APPROACH_FLOOR_M_S,
    "position_sigma_m": POSITION_SIGMA_M, "proximity_sigmas": PROXIMITY_SIGMAS,
    "sweep_m_s": SWEEP_M_S,
}
_GUIDANCE_OPTIONAL = ("speed_limit_m_s", "approach_floor_m_s", "position_sigma_m", "sweep_m_s")


class _Reader:
    """Typed reads of one file's tables, each failure a ScenarioError naming the key."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.file, key, message)

    def table(self, data: dict[str, Any], key: str, known: Sequence[str]) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a table ([{key}]), got {_kind(value)}")
        self.known(value, key, known)
        return value

    def known(self, table: dict[str, Any], where: str, known: Sequence[str]) -> None:
        for name in table:
            if name not in known:
                raise self.fail(f"{where}.{name}" if where else name,
                                f"unknown key (known: {', '.join(known)})")

    def boolean(self, key: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"must be true or false, got {_kind(value)}")
        return value

    def integer(self, key: str, value: Any, allowed: RangedInt) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be a whole number, got {_kind(value)}")
        try:
            return int(allowed(str(value)))
        except argparse.ArgumentTypeError as exc:
            raise self.fail(key, str(exc)) from None

    def number(self, key: str, value: Any, allowed: RangedFloat) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number, got {_kind(value)}")
        try:
            return float(allowed(str(value)))
        except argparse.ArgumentTypeError as exc:
            raise self.fail(key, str(exc)) from None

    def choice(self, key: str, value: Any, choices: Sequence[str]) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {_kind(value)}")
        if value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def text(self, key: str, value: Any) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {_kind(value)}")
        return value


def _kind(value: Any) -> str:
    """A TOML value's type and value, for messages."""
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string",
             list: "an array", dict: "a table"}
    name = names.get(type(value), f"a {type(value).__name__}")
    if isinstance(value, dict):
        return name
    shown = repr(value) if not isinstance(value, bool) else toml_bool(value)
    return f"{name} ({shown[:40]})"


def load_scenario(path: Path, display: str | None = None) -> Scenario:
    """Read and check a scenario file (ScenarioError, one line, on anything wrong);
    `display` is how messages name the file (default: its name)."""
    path = Path(path)
    file = display or path.name
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(file, "", f"cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(file, "", "is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "", f"not valid TOML: {exc}") from None
    return parse_scenario(data, path, file)


def parse_scenario(data: dict[str, Any], path: Path, file: str | None = None) -> Scenario:
    """Check a scenario's parsed TOML (`path` places relative positions files)."""
    r = _Reader(file or path.name)
    r.known(data, "", _TOP_KEYS)
    description = r.text("description", data.get("description", ""))
    fleet = _fleet(r, r.table(data, "fleet", [f.name for f in fields(FleetSpec)]), path)
    mission = _mission(r, r.table(data, "mission", [f.name for f in fields(MissionSpec)]))
    guidance = _guidance(r, r.table(data, "guidance", [*_GUIDANCE_RANGES, "link_on"]))
    faults = _faults(r, data.get("fault", []), fleet, mission)
    expect = _expect(r, data.get("expect"), fleet)
    name = path.name[:-len(SUFFIX)] if path.name.endswith(SUFFIX) else path.stem
    return Scenario(path=path, name=name, description=description, fleet=fleet,
                    mission=mission, guidance=guidance, faults=faults, expect=expect,
                    display=r.file)


def _fleet(r: _Reader, t: dict[str, Any], path: Path) -> FleetSpec:
    d = FleetSpec()
    positions: Path | None = None
    rows: int | None = None
    if "positions" in t:
        positions = (path.parent / r.text("fleet.positions", t["positions"])).resolve()
        try:
            rows = len(load_positions(positions, 0, 1))
        except (PositionsError, ValueError, OSError) as exc:
            raise r.fail("fleet.positions", str(exc)) from None
    count = r.integer("fleet.count", t["count"], COUNT_RANGE) if "count" in t else (
        min(rows, COUNT_RANGE.hi) if rows is not None else d.count)
    if rows is not None and count > rows:
        raise r.fail("fleet.count", f"{count} vehicles, but the positions file has {rows} "
                     "start positions")
    if positions is None and count > 300:
        raise r.fail("fleet.count", f"at most 300 vehicles in the seeded square, got {count} "
                     "(give fleet.positions)")
    return FleetSpec(
        count=count,
        autopilot=r.choice("fleet.autopilot", t.get("autopilot", d.autopilot),
                           list(PERSONALITIES)),
        seed=r.integer("fleet.seed", t.get("seed", d.seed), SEED),
        positions=positions,
        latches=r.boolean("fleet.latches", t.get("latches", d.latches)),
        capture_distance_m=r.number("fleet.capture_distance_m",
                                    t.get("capture_distance_m", d.capture_distance_m),
                                    CAPTURE_DISTANCE_M),
        estimator_noise=r.choice("fleet.estimator_noise",
                                 t.get("estimator_noise", d.estimator_noise), list(PRESETS)),
        loss_pct=r.number("fleet.loss_pct", t.get("loss_pct", d.loss_pct), PERCENT),
        latency_ms=r.number("fleet.latency_ms", t.get("latency_ms", d.latency_ms), LATENCY_MS),
    )


def _mission(r: _Reader, t: dict[str, Any]) -> MissionSpec:
    d = MissionSpec()
    times = {name: r.number(f"mission.{name}", t.get(name, getattr(d, name)), TIMEOUT_S)
             for name in ("phase_timeout_s", "preflight_timeout_s", "lost_timeout_s",
                          "timeout_s")}
    return MissionSpec(
        altitude_m=r.number("mission.altitude_m", t.get("altitude_m", d.altitude_m),
                            ALTITUDE_M),
        on_failsafe=r.choice("mission.on_failsafe", t.get("on_failsafe", d.on_failsafe),
                             [p.value for p in FailsafePolicy]),
        rejoin=r.boolean("mission.rejoin", t.get("rejoin", d.rejoin)),
        land=r.boolean("mission.land", t.get("land", d.land)),
        **times,
    )


def _guidance(r: _Reader, t: dict[str, Any]) -> GuidanceParams:
    d = GuidanceParams(speed_limit_m_s=DEFAULT_SPEED_LIMIT_M_S)
    values: dict[str, Any] = {}
    for name, allowed in _GUIDANCE_RANGES.items():
        if name not in t:
            continue
        value = t[name]
        if name in _GUIDANCE_OPTIONAL and value == OFF:
            values[name] = None
        elif name in _GUIDANCE_OPTIONAL and isinstance(value, str):
            raise r.fail(f"guidance.{name}", f"must be a number or {OFF!r}, got {_kind(value)}")
        else:
            values[name] = r.number(f"guidance.{name}", value, allowed)
    if "link_on" in t:
        values["link_on"] = r.choice("guidance.link_on", t["link_on"], LINK_ON)
    try:
        return GuidanceParams(**{f.name: values.get(f.name, getattr(d, f.name))
                                 for f in fields(GuidanceParams)})
    except ValueError as exc:
        raise r.fail("guidance", str(exc)) from None


def _phases(count: int) -> int:
    """The phases of a fleet of `count` (each merges the ensembles in pairs)."""
    return math.ceil(math.log2(count)) if count > 1 else 0


def _faults(r: _Reader, raw: Any, fleet: FleetSpec, mission: MissionSpec
            ) -> tuple[FaultSpec, ...]:
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise r.fail("fault", f"must be an array of tables ([[fault]]), got {_kind(raw)}")
    out: list[FaultSpec] = []
    kinds = [f.value for f in Fault]
    phases = _phases(fleet.count)
    for index, t in enumerate(raw, start=1):
        key = f"fault[{index}]"
        r.known(t, key, _FAULT_KEYS)
        for required in ("kind", "vehicle", "at_s"):
            if required not in t:
                raise r.fail(f"{key}.{required}", "missing (every [[fault]] needs kind, "
                             "vehicle and at_s)")
        kind = Fault(r.choice(f"{key}.kind", t["kind"], kinds))
        if kind in PX4_ONLY and fleet.autopilot != "px4":
            raise r.fail(f"{key}.kind", f"{kind.value}: link-sim's ArduCopter has no EKF or "
                         "battery failsafe to answer it")
        vehicle: int | None
        if t["vehicle"] == "all":
            vehicle = None
        elif isinstance(t["vehicle"], int) and not isinstance(t["vehicle"], bool):
            vehicle = t["vehicle"]
            if not 1 <= vehicle <= fleet.count:
                raise r.fail(f"{key}.vehicle", f"no vehicle {vehicle} in a fleet of "
                             f"{fleet.count} (sysids 1-{fleet.count})")
        else:
            raise r.fail(f"{key}.vehicle", f"must be a sysid or \"all\", got "
                         f"{_kind(t['vehicle'])}")
        phase = r.integer(f"{key}.phase", t.get("phase", 1), RangedInt(1, 1_000))
        if phase > phases:
            raise r.fail(f"{key}.phase", f"a fleet of {fleet.count} flies "
                         f"{phases} phase{'s' if phases != 1 else ''}, got phase {phase}")
        at_s = _time(r, f"{key}.at_s", t["at_s"], mission)
        clear_at_s: float | None = None
        if "clear_at_s" in t:
            if kind not in CLEARABLE:
                raise r.fail(f"{key}.clear_at_s", f"{kind.value} cannot be undone")
            clear_at_s = _time(r, f"{key}.clear_at_s", t["clear_at_s"], mission)
            if clear_at_s <= at_s:
                raise r.fail(f"{key}.clear_at_s", f"must be after at_s ({at_s:g} s), got "
                             f"{clear_at_s:g}")
        from_deg = 0.0
        if "from_deg" in t:
            if kind is not Fault.WIND:
                raise r.fail(f"{key}.from_deg", f"only a wind has a direction, not {kind.value}")
            from_deg = r.number(f"{key}.from_deg", t["from_deg"], DIRECTION_DEG)
        out.append(FaultSpec(index=index, kind=kind, vehicle=vehicle, at_s=at_s, phase=phase,
                             value=_fault_value(r, key, kind, t.get("value")),
                             clear_at_s=clear_at_s, from_deg=from_deg))
    return tuple(out)


def _time(r: _Reader, key: str, value: Any, mission: MissionSpec) -> float:
    at = r.number(key, value, AT_S)
    if at >= mission.timeout_s:
        raise r.fail(key, f"{at:g} s is past the run's deadline (mission.timeout_s "
                     f"{mission.timeout_s:g} s)")
    return at


#: Where a wind blows from, degrees clockwise from north.
DIRECTION_DEG = RangedFloat(0.0, 360.0, "deg")
_VALUE_RANGES: dict[Fault, RangedFloat] = {
    Fault.PACKET_LOSS: PERCENT, Fault.LATENCY: LATENCY_MS,
    Fault.MOTOR_FAILURE: RangedFloat(1, MOTOR_SLOTS, name="motor"),
    Fault.REBOOT: RangedFloat(0.0, 600.0, "s"),
    Fault.WIND: RangedFloat(0.0, 40.0, "m/s"),
}
#: Faults whose value may be left out (motor 1; a reboot's 3 s of silence).
_VALUE_OPTIONAL = frozenset({Fault.MOTOR_FAILURE, Fault.REBOOT})


def _fault_value(r: _Reader, key: str, kind: Fault, value: Any) -> float | None:
    allowed = _VALUE_RANGES.get(kind)
    if allowed is None:
        if value is not None:
            raise r.fail(f"{key}.value", f"{kind.value} takes no value")
        return None
    if value is None:
        if kind in _VALUE_OPTIONAL:
            return None  # link-sim's default
        raise r.fail(f"{key}.value", f"missing: {kind.value} needs a value ({allowed})")
    if kind is Fault.MOTOR_FAILURE:
        return float(r.integer(f"{key}.value", value, RangedInt(1, MOTOR_SLOTS)))
    return r.number(f"{key}.value", value, allowed)


def _expect(r: _Reader, raw: Any, fleet: FleetSpec) -> Expect:
    if raw is None:
        raise r.fail("expect", "missing: a scenario checks at least one expectation "
                     "([expect] verdict = \"linked\", ...)")
    t = r.table({"expect": raw}, "expect", [f.name for f in fields(Expect)])
    if not t:
        raise r.fail("expect", "empty: a scenario checks at least one expectation")
    values: dict[str, Any] = {}
    if "linked" in t:
        values["linked"] = r.boolean("expect.linked", t["linked"])
    if "verdict" in t:
        values["verdict"] = r.choice("expect.verdict", t["verdict"], VERDICTS)
    if "max_total_time_s" in t:
        values["max_total_time_s"] = r.number("expect.max_total_time_s",
                                              t["max_total_time_s"], AT_S)
    if "min_separation_m" in t:
        values["min_separation_m"] = r.number("expect.min_separation_m",
                                              t["min_separation_m"], SEPARATION_M)
    for name in ("max_collisions", "max_true_collisions", "max_failsafes",
                 "max_commands_refused"):
        if name in t:
            values[name] = r.integer(f"expect.{name}", t[name], TALLY)
    if "phases" in t:
        values["phases"] = r.integer("expect.phases", t["phases"],
                                     RangedInt(0, _phases(fleet.count)))
    if "lost_vehicles" in t:
        lost = t["lost_vehicles"]
        if not isinstance(lost, list):
            raise r.fail("expect.lost_vehicles", f"must be an array of sysids, got "
                         f"{_kind(lost)}")
        for k, v in enumerate(lost):
            sysid = r.integer(f"expect.lost_vehicles[{k + 1}]", v, RangedInt(1, fleet.count))
            if lost.count(sysid) > 1:
                raise r.fail(f"expect.lost_vehicles[{k + 1}]", f"vehicle {sysid} twice")
        values["lost_vehicles"] = tuple(int(v) for v in lost)
    verdict = values.get("verdict")
    if values.get("linked") is True and verdict not in (None, "linked"):
        raise r.fail("expect.verdict", f"{verdict!r} contradicts expect.linked = true (a "
                     "linked mission's verdict is \"linked\")")
    if values.get("linked") is False and verdict == "linked":
        raise r.fail("expect.verdict", "\"linked\" contradicts expect.linked = false")
    return Expect(**values)


