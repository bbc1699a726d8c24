"""`CommandClient` without sockets: a fake vehicle behind the send function answers (or not)
each COMMAND_LONG with a COMMAND_ACK. Every test runs on linktest's virtual clock: the attempt
timeouts are exact, an ACK due before a timeout always wins (no race with a loaded machine's
wall clock), and nothing sleeps on the wall clock."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import linktest
from gcs.mavlink.transport import VehicleKey
from gcs.station.commands import CommandClient, CommandError, command_name, result_name

T = TypeVar("T")
KEY = VehicleKey(0, 3)
OTHER = VehicleKey(0, 4)
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS

#: answer(confirmation) -> the ACKs the vehicle sends back for that try: (delay s, result).
Answer = Callable[[int], list[tuple[float, int]]]


def silent(_confirmation: int) -> list[tuple[float, int]]:
    return []


class Vehicle:
    """The send function: records every COMMAND_LONG with the loop time it went out, and
    answers it as `answer` says, on the loop (as the receive path would call `on_ack`)."""

    def __init__(self, answer: Answer = silent, *, routed: bool = True) -> None:
        self.answer = answer
        self.routed = routed
        self.sent: list[tuple[VehicleKey, Any, float]] = []
        self.statustext: dict[VehicleKey, str] = {}
        self.client = CommandClient(self.send, lambda k: f"vehicle sysid {k.sysid}",
                                    self.statustext.get, attempts=4,
                                    attempt_timeout_wall_s=1.0)

    def send(self, key: VehicleKey, msg: Any) -> bool:
        loop = asyncio.get_running_loop()
        self.sent.append((key, msg, loop.time()))
        if not self.routed:
            return False
        for delay_s, result in self.answer(int(msg.confirmation)):
            ack = mavlink.MAVLink_command_ack_message(msg.command, result)
            loop.call_later(delay_s, self.client.on_ack, key, ack)
        return True

    @property
    def confirmations(self) -> list[int]:
        return [int(m.confirmation) for _, m, _ in self.sent]

    @property
    def send_times_s(self) -> list[float]:
        return [round(t, 6) for _, _, t in self.sent]


def on_virtual_clock(main: Coroutine[Any, Any, T]) -> T:
    return linktest.run(main)


def test_an_accepted_command_is_one_command_long_to_that_vehicle() -> None:
    v = Vehicle(lambda _c: [(0.0, ACCEPTED)])
    assert on_virtual_clock(v.client.send(KEY, TAKEOFF, 1.0, 2.0)) == ACCEPTED
    [(key, msg, _)] = v.sent
    assert key == KEY and msg.get_type() == "COMMAND_LONG"
    assert (msg.target_system, msg.target_component, msg.command) == (3, 1, TAKEOFF)
    assert msg.confirmation == 0
    assert [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
            msg.param7] == [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # padded to seven params
    assert v.client.refused == []


def test_lost_acks_are_retried_with_confirmation_counting_up() -> None:
    v = Vehicle(lambda c: [(0.0, ACCEPTED)] if c == 2 else [])
    assert on_virtual_clock(v.client.send(KEY, ARM, 1.0)) == ACCEPTED
    assert v.confirmations == [0, 1, 2]
    assert {float(m.param1) for _, m, _ in v.sent} == {1.0}  # the same command each try


def test_a_command_never_acknowledged_fails_after_its_tries_naming_vehicle_and_command() -> None:
    v = Vehicle()
    with pytest.raises(CommandError) as exc:
        on_virtual_clock(v.client.send(KEY, ARM, 1.0))
    # waits of 1, 1.5, 2, 2 s (the default backoff x1.5, cap 2 s)
    assert str(exc.value) == ("vehicle sysid 3 did not acknowledge COMPONENT_ARM_DISARM "
                              "(4 tries, 6.5 s wall)")
    assert v.confirmations == [0, 1, 2, 3]
    assert v.send_times_s == [0.0, 1.0, 2.5, 4.5]


def test_attempts_per_call_override_the_clients() -> None:
    v = Vehicle()
    with pytest.raises(CommandError, match=r"\(2 tries, "):
        on_virtual_clock(v.client.send(KEY, ARM, 1.0, attempts=2))
    assert len(v.sent) == 2


def test_the_attempt_timeout_grows_by_the_backoff_up_to_its_cap() -> None:
    sent: list[float] = []

    def send(_key: VehicleKey, _msg: Any) -> bool:
        sent.append(asyncio.get_running_loop().time())
        return True

    client = CommandClient(send, lambda k: f"vehicle sysid {k.sysid}", lambda _k: None,
                           attempts=5, attempt_timeout_wall_s=1.0, backoff=1.5,
                           max_attempt_timeout_wall_s=2.0)

    async def main() -> str:
        with pytest.raises(CommandError) as exc:
            await client.send(KEY, ARM, 1.0)
        return str(exc.value)

    said = on_virtual_clock(main())
    # waits of 1, 1.5, then 2 s capped (2.25 uncapped), 2, 2
    assert [round(t, 6) for t in sent] == [0.0, 1.0, 2.5, 4.5, 6.5]
    assert said.endswith("(5 tries, 8.5 s wall)")


def test_a_cap_below_the_first_timeout_is_raised_to_it() -> None:
    client = CommandClient(lambda _k, _m: True, str, lambda _k: None,
                           attempt_timeout_wall_s=3.0, max_attempt_timeout_wall_s=2.0)
    assert client.max_attempt_timeout_wall_s == 3.0


def test_a_refusal_names_the_vehicle_the_command_the_result_and_its_statustext() -> None:
    v = Vehicle(lambda _c: [(0.0, DENIED)])
    v.statustext[KEY] = "Arming denied: throttle not zero"
    with pytest.raises(CommandError) as exc:
        on_virtual_clock(v.client.send(KEY, ARM, 1.0))
    assert str(exc.value) == ("vehicle sysid 3 refused COMPONENT_ARM_DISARM (DENIED): "
                              "Arming denied: throttle not zero")
    assert len(v.sent) == 1  # an answer, even a refusal, is not retried
    assert v.client.refused == [(KEY, ARM, DENIED)]


def test_a_refusal_without_a_statustext_ends_at_the_result() -> None:
    v = Vehicle(lambda _c: [(0.0, DENIED)])
    with pytest.raises(CommandError) as exc:
        on_virtual_clock(v.client.send(KEY, TAKEOFF))
    assert str(exc.value) == "vehicle sysid 3 refused NAV_TAKEOFF (DENIED)"


def test_an_answer_the_caller_accepts_is_returned_and_still_counted_as_refused() -> None:
    v = Vehicle(lambda _c: [(0.0, UNSUPPORTED)])
    result = on_virtual_clock(v.client.send(KEY, TAKEOFF, accept=(ACCEPTED, UNSUPPORTED)))
    assert result == UNSUPPORTED
    assert v.client.refused == [(KEY, TAKEOFF, UNSUPPORTED)]


def test_in_progress_keeps_waiting_for_the_final_answer() -> None:
    v = Vehicle(lambda _c: [(0.2, IN_PROGRESS), (0.7, ACCEPTED)])
    assert on_virtual_clock(v.client.send(KEY, TAKEOFF)) == ACCEPTED
    assert len(v.sent) == 1


def test_in_progress_alone_is_no_answer() -> None:
    v = Vehicle(lambda _c: [(0.0, IN_PROGRESS)])
    with pytest.raises(CommandError, match="did not acknowledge NAV_TAKEOFF"):
        on_virtual_clock(v.client.send(KEY, TAKEOFF))
    assert len(v.sent) == 4


def test_an_ack_of_another_vehicle_or_command_does_not_resolve_the_wait() -> None:
    sent: list[Any] = []

    def send(key: VehicleKey, msg: Any) -> bool:
        sent.append(msg)
        loop = asyncio.get_running_loop()
        loop.call_soon(client.on_ack, OTHER, mavlink.MAVLink_command_ack_message(ARM, ACCEPTED))
        loop.call_soon(client.on_ack, key, mavlink.MAVLink_command_ack_message(TAKEOFF, ACCEPTED))
        return True

    client = CommandClient(send, lambda k: f"vehicle sysid {k.sysid}", lambda _k: None,
                           attempts=2)
    with pytest.raises(CommandError, match="did not acknowledge COMPONENT_ARM_DISARM"):
        on_virtual_clock(client.send(KEY, ARM, 1.0))
    assert len(sent) == 2


def test_no_route_fails_at_once_naming_the_vehicle_and_command() -> None:
    v = Vehicle(routed=False)
    with pytest.raises(CommandError) as exc:
        on_virtual_clock(v.client.send(KEY, TAKEOFF))
    assert str(exc.value) == "vehicle sysid 3: no route to send NAV_TAKEOFF"
    assert len(v.sent) == 1


def test_the_same_command_again_cancels_the_pending_one_and_gets_the_ack() -> None:
    v = Vehicle()

    async def main() -> tuple[bool, int, int]:
        first = asyncio.create_task(v.client.send(KEY, ARM, 1.0))
        other_vehicle = asyncio.create_task(v.client.send(OTHER, ARM, 1.0))
        await asyncio.sleep(0)  # both sent, waiting
        second = asyncio.create_task(v.client.send(KEY, ARM, 1.0))
        await asyncio.sleep(0)
        v.client.on_ack(KEY, mavlink.MAVLink_command_ack_message(ARM, ACCEPTED))
        v.client.on_ack(OTHER, mavlink.MAVLink_command_ack_message(ARM, DENIED))
        result = await second
        with pytest.raises(asyncio.CancelledError):
            await first
        with pytest.raises(CommandError, match="refused"):
            await other_vehicle  # the same command to another vehicle was not cancelled
        return first.cancelled(), result, len(v.sent)

    cancelled, result, sends = on_virtual_clock(main())
    assert cancelled and result == ACCEPTED and sends == 3


def test_names_of_commands_and_results_and_their_unknown_numbers() -> None:
    assert command_name(ARM) == "COMPONENT_ARM_DISARM"
    assert command_name(65000) == "command 65000"
    assert result_name(mavlink.MAV_RESULT_TEMPORARILY_REJECTED) == "TEMPORARILY_REJECTED"
    assert result_name(200) == "result 200"
