"""`LatchCoordinator` over a fake station (its clock and its latch command) and a fake
controller (what the coordinator tells it): which members a latch goes to, the answers, the
LATCH reports that confirm, and the engage timeout."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import cast

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.events import LatchEngaged, LatchNotEngaged, VirtualLink
from gcs.station.commands import CommandError
from gcs.station.latches import LATCH_ENGAGE_TIMEOUT_S, LatchCoordinator
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack
from linkwire.latch import LatchAction

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
A, B = (1, 2), (3, 4)


class Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def now_s(self) -> float:
        return self.t_s


class FakeStation:
    """`clock` and `latch`: each latch command recorded, answered by `answer(key)` (a result,
    or a CommandError for a command never acknowledged)."""

    def __init__(self, answer: Callable[[VehicleKey], int | Exception]) -> None:
        self.clock = Clock()
        self.answer = answer
        self.latched: list[tuple[int, int, LatchAction]] = []

    async def latch(self, key: VehicleKey, mate_sysid: int,
                    action: LatchAction = LatchAction.ARM) -> int:
        self.latched.append((key.sysid, mate_sysid, action))
        result = self.answer(key)
        if isinstance(result, Exception):
            raise result
        return result


class FakeController:
    def __init__(self, link_on: str = "distance") -> None:
        self.link_on = link_on
        #: Whether an estimated distance confirms a link (the pair's reported accuracy).
        self.confirms = True
        self.settled: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
        self.engaged: list[tuple[tuple[int, ...], tuple[int, ...]]] = []

    def latch_settled(self, a: tuple[int, ...], b: tuple[int, ...]) -> None:
        self.settled.append((a, b))

    def latch_engaged(self, a: tuple[int, ...], b: tuple[int, ...]) -> None:
        self.engaged.append((a, b))

    def distance_confirms(self, a: tuple[int, ...], b: tuple[int, ...]) -> bool:
        return self.confirms


class Run:
    """Four vehicles on a line, 1 m apart (vehicle k at north k), ensembles (1, 2) and (3, 4):
    the closest members are 2 and 3."""

    def __init__(self, answer: Callable[[VehicleKey], int | Exception] = lambda _k: ACCEPTED,
                 *, link_on: str = "distance",
                 networks: tuple[int, int, int, int] = (0, 0, 0, 0)) -> None:
        self.station = FakeStation(answer)
        self.controller = FakeController(link_on)
        self.events: list[MissionEvent] = []
        self.counts = {"physical": 0, "virtual": 0, "refused": 0, "unengaged": 0}
        self.fleet = [VehicleTrack(VehicleKey(n, s), VehicleKey(n, s).vehicle_id)
                      for n, s in zip(networks, (1, 2, 3, 4), strict=True)]
        self.pos = np.array([[float(k), 0.0] for k in range(4)])
        self.latches = LatchCoordinator(cast(Station, self.station), self.fleet,
                                        cast(LinkingController, self.controller),
                                        self.events.append, self.counts)

    def start(self, action: LatchAction, a: tuple[int, ...] = A,
              b: tuple[int, ...] = B) -> None:
        """`start` inside a loop, and the latch commands it sent answered."""
        async def main() -> None:
            self.latches.start(a, b, self.pos, action)
            await self.latches.drain(1.0)
            assert not self.latches.tasks
        asyncio.run(main())


def test_the_latch_goes_to_the_closest_members_each_towards_the_other() -> None:
    run = Run()
    run.start(LatchAction.APPROACH)
    assert sorted(run.station.latched) == [(2, 3, LatchAction.APPROACH),
                                           (3, 2, LatchAction.APPROACH)]
    assert run.latches.docking == {frozenset((2, 3))}  # their meeting is no collision
    # An accepted APPROACH settles nothing: the pair is not linked yet.
    assert run.controller.settled == [] and run.events == []
    assert run.latches.armed == {}


def test_a_lost_member_is_passed_over_and_a_lost_ensemble_settles_at_once() -> None:
    run = Run()
    run.fleet[1].lost = True  # vehicle 2
    run.start(LatchAction.APPROACH)
    assert sorted(run.station.latched)[0][:2] == (1, 3)
    run.station.latched.clear()
    run.fleet[0].lost = True
    run.start(LatchAction.ARM)
    assert run.station.latched == []
    assert run.controller.settled == [(A, B)]


def test_an_armed_pair_is_engaged_once_a_latch_report_puts_both_in_one_group() -> None:
    run = Run()
    run.start(LatchAction.ARM)
    assert set(run.station.latched) == {(2, 3, LatchAction.ARM), (3, 2, LatchAction.ARM)}
    assert run.controller.settled == []  # accepted: the LATCH reports decide
    run.fleet[1].latch_group_sysid = 2
    run.latches.confirm()  # vehicle 3 not reported yet
    assert run.counts["physical"] == 0
    run.fleet[2].latch_group_sysid = 2
    run.station.clock.t_s = 4.0
    run.latches.confirm()
    run.latches.confirm()  # counted once
    assert run.counts["physical"] == 1
    assert run.events == [LatchEngaged(4.0, pair=[[1, 2], [3, 4]], vehicles=[2, 3])]
    assert run.controller.engaged == [(A, B)] and run.controller.settled == [(A, B)]
    run.latches.finish()
    assert run.counts["unengaged"] == 0


def test_unsupported_is_a_virtual_link_never_asked_again() -> None:
    run = Run(lambda k: UNSUPPORTED if k.sysid == 3 else ACCEPTED)
    run.start(LatchAction.APPROACH)
    assert run.counts["virtual"] == 1 and run.controller.settled == [(A, B)]
    [event] = run.events
    assert isinstance(event, VirtualLink) and event.pair == [[1, 2], [3, 4]]
    assert event.reason == "no physical latch (UNSUPPORTED): the pair flies one command"
    run.station.latched.clear()
    run.start(LatchAction.ARM)
    assert run.station.latched == []  # flown as one, not asked again
    assert run.controller.settled == [(A, B), (A, B)] and run.counts["virtual"] == 1


def test_a_refused_arm_is_counted_and_settles_the_pair() -> None:
    run = Run(lambda k: DENIED if k.sysid == 3 else ACCEPTED)
    run.start(LatchAction.ARM)
    assert run.counts["refused"] == 1 and run.controller.settled == [(A, B)]
    [event] = run.events
    assert isinstance(event, VirtualLink)
    assert event.reason in ("latch answered ACCEPTED/DENIED", "latch answered DENIED/ACCEPTED")


def test_a_refused_approach_waits_for_the_arm_to_say_so() -> None:
    run = Run(lambda _k: DENIED)
    run.start(LatchAction.APPROACH)
    assert run.counts["refused"] == 0 and run.events == [] and run.controller.settled == []


def test_no_acknowledgement_is_no_refusal_and_the_engage_timeout_gives_up() -> None:
    run = Run(lambda k: CommandError(f"vehicle sysid {k.sysid} did not acknowledge"))
    run.station.clock.t_s = 10.0
    run.start(LatchAction.ARM)
    assert run.counts["refused"] == 0 and run.controller.settled == [] and run.events == []
    run.latches.expire(10.0 + LATCH_ENGAGE_TIMEOUT_S)  # not past the timeout yet
    assert run.controller.settled == []
    run.station.clock.t_s = 25.5
    run.latches.expire(25.5)
    run.latches.expire(26.0)  # given up once
    assert run.events == [LatchNotEngaged(
        25.5, pair=[[1, 2], [3, 4]], vehicles=[2, 3],
        reason="armed 15 s ago, no LATCH report puts them in one group")]
    assert run.controller.settled == [(A, B)]
    run.latches.finish()
    assert run.counts["unengaged"] == 1 and run.counts["physical"] == 0


def test_the_engage_timeout_counts_from_the_first_arm() -> None:
    run = Run()
    run.start(LatchAction.ARM)
    run.station.clock.t_s = 10.0
    run.start(LatchAction.ARM)  # re-armed (an ensemble's closest members change)
    run.latches.expire(LATCH_ENGAGE_TIMEOUT_S + 1.0)
    assert [type(e) for e in run.events] == [LatchNotEngaged]


def test_with_link_on_latch_nobody_gives_up() -> None:
    run = Run(link_on="latch")
    run.start(LatchAction.ARM)
    run.latches.expire(1000.0)
    assert run.events == [] and run.controller.settled == []


def test_nobody_gives_up_on_a_pair_whose_distance_cannot_confirm_its_link() -> None:
    """Its capture is the only confirmation the pair has (docs/estimators.md)."""
    run = Run()
    run.controller.confirms = False
    run.start(LatchAction.ARM)
    run.latches.expire(1000.0)
    assert run.events == [] and run.controller.settled == []


def test_members_on_two_networks_get_no_latch_command_and_arm_as_a_virtual_link() -> None:
    run = Run(networks=(0, 0, 1, 1))
    run.start(LatchAction.APPROACH, a=A, b=(1003, 1004))
    assert run.station.latched == [] and run.controller.settled == []
    assert run.latches.docking == {frozenset((2, 1003))}
    run.start(LatchAction.ARM, a=A, b=(1003, 1004))
    assert run.station.latched == [] and run.counts["virtual"] == 1
    [event] = run.events
    assert isinstance(event, VirtualLink)
    assert event.reason == ("vehicle sysid 2 and vehicle network 1 sysid 3 are on different "
                            "networks: no physical latch, the pair flies one command")
    assert run.controller.settled == [(A, (1003, 1004))]


def test_an_engaged_pair_started_again_is_settled_without_a_command() -> None:
    run = Run()
    run.start(LatchAction.ARM)
    run.fleet[1].latch_group_sysid = run.fleet[2].latch_group_sysid = 2
    run.latches.confirm()
    run.station.latched.clear()
    run.start(LatchAction.ARM)
    assert run.station.latched == []
    assert run.controller.settled == [(A, B), (A, B)] and run.counts["physical"] == 1


def test_an_arm_answered_unsupported_is_virtual_only() -> None:
    # The APPROACH went unacknowledged (a lossy link), so the ARM is the first answer.
    answers = iter([CommandError("no ack"), CommandError("no ack"), UNSUPPORTED, UNSUPPORTED])
    run = Run(lambda _k: next(answers))
    run.start(LatchAction.APPROACH)
    run.start(LatchAction.ARM)
    assert run.counts["virtual"] == 1
    run.latches.expire(LATCH_ENGAGE_TIMEOUT_S + 1.0)
    run.latches.finish()
    assert run.counts["unengaged"] == 0
    assert [type(e) for e in run.events] == [VirtualLink]


def test_a_refused_arm_is_counted_once() -> None:
    run = Run(lambda k: DENIED if k.sysid == 3 else ACCEPTED)
    run.start(LatchAction.ARM)
    run.latches.expire(LATCH_ENGAGE_TIMEOUT_S + 1.0)
    run.latches.finish()
    assert (run.counts["refused"], run.counts["unengaged"]) == (1, 0)
    assert [type(e) for e in run.events] == [VirtualLink]
