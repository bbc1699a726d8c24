"""COMMAND_LONG with COMMAND_ACK futures: retries, a timeout, and refusals that name the
vehicle, the command and the reason (its latest STATUSTEXT when it sent one).

A retry repeats the command with `confirmation` incremented, as the MAVLink command protocol
asks, after a timeout that grows by `backoff` per try up to `max_attempt_timeout_wall_s`. This
client waits in wall seconds (asyncio.wait_for); the station (gcs.station.station) gives it
timeouts scaled to the fleet's simulated time: 1 s, 1.5 s, 2 s, 2 s ... of simulated time
divided by --speed, never under 0.1 s of wall time, so that a fast fleet's autopilot timers
and the retries keep step. 15 tries ride out 30 % loss each way (a try gets through with
p = 0.49; 15 all fail with p = 4e-5); a command that never gets its ACK raises CommandError
(its message counts the wall seconds waited), which the mission turns into a one-line
failure naming the vehicle.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey

_RESULT_NAMES: dict[int, str] = {
    value: entry.name.removeprefix("MAV_RESULT_")
    for value, entry in mavlink.enums["MAV_RESULT"].items()
    if not entry.name.endswith("ENUM_END")
}


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None:
        return f"command {command}"
    name: str = entry.name
    return str(name.removeprefix("MAV_CMD_"))


def result_name(result: int) -> str:
    return _RESULT_NAMES.get(result, f"result {result}")


class CommandError(Exception):
    """A command that failed; the message names the vehicle, the command and the reason."""


class CommandClient:
    """Sends commands and resolves them with the matching COMMAND_ACK."""

    def __init__(
        self,
        send: Callable[[VehicleKey, Any], bool],
        vehicle_name: Callable[[VehicleKey], str],
        last_statustext: Callable[[VehicleKey], str | None],
        *,
        attempts: int = 15,
        attempt_timeout_wall_s: float = 1.0,
        backoff: float = 1.5,
        max_attempt_timeout_wall_s: float = 2.0,
    ) -> None:
        self._send = send
        self._name = vehicle_name
        self._statustext = last_statustext
        self.attempts = attempts
        self.attempt_timeout_wall_s = attempt_timeout_wall_s
        self.backoff = backoff
        self.max_attempt_timeout_wall_s = max(max_attempt_timeout_wall_s, attempt_timeout_wall_s)
        self._pending: dict[tuple[VehicleKey, int], asyncio.Future[int]] = {}
        #: Every answer but ACCEPTED (even one the caller takes): vehicle, command, result.
        self.refused: list[tuple[VehicleKey, int, int]] = []

    def on_ack(self, key: VehicleKey, msg: Any) -> None:
        fut = self._pending.get((key, int(msg.command)))
        if fut is None or fut.done():
            return
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            return  # keep waiting for the final answer
        fut.set_result(int(msg.result))

    async def send(
        self,
        key: VehicleKey,
        command: int,
        *params: float,
        accept: tuple[int, ...] = (mavlink.MAV_RESULT_ACCEPTED,),
        attempts: int | None = None,
    ) -> int:
        """Send until acknowledged (at most `attempts` tries, default the client's); return
        the result if it is in `accept`, else raise."""
        tries = self.attempts if attempts is None else attempts
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[int] = loop.create_future()
        slot = (key, command)
        previous = self._pending.get(slot)
        if previous is not None and not previous.done():
            previous.cancel()
        self._pending[slot] = fut
        timeout_wall_s, waited_wall_s = self.attempt_timeout_wall_s, 0.0
        try:
            for confirmation in range(tries):
                msg = mavlink.MAVLink_command_long_message(
                    key.sysid, 1, command, confirmation, *p
                )
                if not self._send(key, msg):
                    raise CommandError(
                        f"{self._name(key)}: no route to send {command_name(command)}"
                    )
                try:
                    result = await asyncio.wait_for(asyncio.shield(fut), timeout_wall_s)
                    break
                except TimeoutError:
                    waited_wall_s += timeout_wall_s
                    timeout_wall_s = min(timeout_wall_s * self.backoff,
                                         self.max_attempt_timeout_wall_s)
                    continue
            else:
                raise CommandError(
                    f"{self._name(key)} did not acknowledge {command_name(command)} "
                    f"({tries} tries, {waited_wall_s:.1f} s wall)"
                )
        finally:
            if self._pending.get(slot) is fut:
                del self._pending[slot]
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self.refused.append((key, command, result))
        if result not in accept:
            why = self._statustext(key)
            reason = f": {why}" if why else ""
            raise CommandError(
                f"{self._name(key)} refused {command_name(command)} ({result_name(result)}){reason}"
            )
        return result
