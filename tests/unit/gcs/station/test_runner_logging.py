"""Diagnostics go through `logging` (a logger per module, the vehicle in `extra`); while a part
of gcs runs, `gcs.report.console.lines_to` sends its records to the terminal callbacks as the
very lines they always were, per asyncio task."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.mission import LinkingController
from gcs.report.console import lines_to
from gcs.station.others import OtherStations
from gcs.station.runner import RunConfig
from gcs.station.supervisor import FleetSupervisor, TickInput


def test_records_go_to_say_and_warn_by_level_within_the_logger() -> None:
    said: list[str] = []
    warned: list[str] = []
    with lines_to("gcs.station", say=said.append, warn=warned.append):
        logging.getLogger("gcs.station.runner").info("flying the first %d vehicles", 4)
        logging.getLogger("gcs.station.supervisor").warning("warning: %s", "late",
                                                           extra={"vehicle": 3})
        logging.getLogger("gcs.mqtt.bridge").warning("not the station's")
    logging.getLogger("gcs.station.runner").warning("after: nobody's")
    assert said == ["flying the first 4 vehicles"] and warned == ["warning: late"]


def test_each_task_sees_its_own_lines() -> None:
    seen: dict[str, list[str]] = {"a": [], "b": []}

    async def mission(name: str) -> None:
        with lines_to("gcs.station", say=seen[name].append):
            await asyncio.sleep(0)
            # A task started here inherits the sink.
            await asyncio.create_task(_log(f"{name} from a child task"))
            logging.getLogger("gcs.station.runner").info("%s itself", name)

    async def both() -> None:
        await asyncio.gather(mission("a"), mission("b"))

    asyncio.run(both())
    assert seen == {"a": ["a from a child task", "a itself"],
                    "b": ["b from a child task", "b itself"]}


async def _log(text: str) -> None:
    logging.getLogger("gcs.station.supervisor").info("%s", text)


def test_the_fleet_silence_line_is_a_warning_record(tmp_path: Path,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    emitted: list[Any] = []
    cfg = RunConfig(count=1, endpoints=(Endpoint(EndpointMode.LISTEN, "h", 0),), out_dir=tmp_path)
    supervisor = FleetSupervisor(cfg, emitted.append, str, OtherStations(255, 190))
    supervisor.begin([], LinkingController([1], GuidanceParams(), 300.0), _NoLatches(),
                     lambda _t: 10.0, 0.0)
    empty = np.empty(0)
    said: list[str] = []
    with caplog.at_level(logging.INFO, logger="gcs"), lines_to("gcs.station",
                                                               say=said.append,
                                                               warn=said.append):
        supervisor.tick(TickInput(now_s=12.25, wall_s=100.0, reached=False,
                                  last_fleet_message_wall_s=95.0, longest_fleet_gap_wall_s=0.0,
                                  positions_ne_m=np.empty((0, 2)), fresh=empty.astype(bool),
                                  ages_s=empty))
    assert said == ["[   12.2 s] no vehicle heard for 5.0 s (wall): waiting for the fleet "
                    "(nobody is dropped for it)"]
    assert [e.to_json()["event"] for e in emitted] == ["fleet_silent"]
    [record] = [r for r in caplog.records if r.name == "gcs.station.supervisor"]
    assert record.levelno == logging.WARNING and record.getMessage() == said[0]


class _NoLatches:
    def confirm(self) -> None: ...
    def expire(self, now: float) -> None: ...
    def start(self, a: Any, b: Any, positions_ne_m: Any, action: Any) -> None: ...
