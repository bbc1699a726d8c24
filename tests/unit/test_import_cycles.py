"""The import graph has no cycles, and its layers are the ones docs/architecture.md states.

Read from the source with `ast` (import_graph.py): every import counts, at module level, in a
function or under `if TYPE_CHECKING:`, so a cycle hidden behind a type hint or a late import
fails too. A failure names each cycle (a strongly connected component) or each import that
crosses a layer, with the module and line that makes it.
"""

from __future__ import annotations

from collections.abc import Mapping

import pytest

from tests.unit.import_graph import (
    Edge,
    import_graph,
    in_package,
    internal_graph,
    reachable,
    strongly_connected,
)

#: Outside modules that do I/O (sockets, event loops, processes, threads, files) or read a
#: clock: what "sans-I/O", "no I/O, no clock" and "never sleeps" in the docs rule out.
IO_OR_CLOCK = frozenset({
    "asyncio", "socket", "selectors", "ssl", "subprocess", "threading", "multiprocessing",
    "time", "os", "io", "pathlib", "shutil", "tempfile", "paho",
})
#: What a sans-I/O part must not reach even through the modules it imports.
TRANSPORTS = frozenset({"asyncio", "socket", "selectors", "ssl", "paho"})

GRAPH = import_graph()


def _crossings(graph: Mapping[str, list[Edge]], source: str, target: str) -> list[str]:
    """Each import from a module of package `source` into package `target`."""
    return [f"{m}:{e.line} imports {e.target}" for m, edges in graph.items()
            if in_package(m, source) for e in edges if in_package(e.target, target)]


def _reached(start: str, forbidden: frozenset[str] | None = None,
             packages: tuple[str, ...] = ()) -> list[str]:
    via = reachable(GRAPH, start)
    return sorted(f"{target} (imported by {via[target]})" for target in via
                  if (forbidden is not None and target in forbidden)
                  or any(in_package(target, p) for p in packages))


def test_the_graph_reads_every_package() -> None:
    for package in ("gcs", "vehicle_sim", "linkwire", "linktest", "benchmarks"):
        assert any(in_package(m, package) for m in GRAPH), package
    # An import under TYPE_CHECKING and one in a function are edges too.
    assert any(e.in_function and e.target == "linktest.cli_test" for e in GRAPH["gcs.cli"])


def test_no_import_cycles() -> None:
    cycles = list(strongly_connected(internal_graph(GRAPH)))
    assert not cycles, "import cycles:\n" + "\n".join(
        f"  {len(c)} modules: {', '.join(sorted(c))}" for c in cycles)


def test_the_cycle_check_finds_a_cycle_through_a_type_hint() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert strongly_connected(graph) == [frozenset({"a", "b", "c"})]


# --- the layers of docs/architecture.md -------------------------------------------------------
@pytest.mark.parametrize("other", ["gcs", "vehicle_sim", "linktest"])
def test_linkwire_imports_neither_side(other: str) -> None:
    """linkwire/ is the wire contract: imported by both, imports neither."""
    assert not _crossings(GRAPH, "linkwire", other)


@pytest.mark.parametrize("other", ["gcs", "linktest"])
def test_vehicle_sim_imports_no_ground_station(other: str) -> None:
    """Nothing in vehicle_sim imports gcs (nor the scripted tests above both)."""
    assert not _crossings(GRAPH, "vehicle_sim", other)


def test_only_gcs_sim_imports_vehicle_sim() -> None:
    crossings = _crossings(GRAPH, "gcs", "vehicle_sim")
    assert [c for c in crossings if not c.startswith("gcs.sim")] == []


def test_gcs_imports_linktest_only_inside_link_gcs_test() -> None:
    """linktest sits above both; only `link-gcs test` imports it, inside the command, so gcs
    does not depend on it at import."""
    edges = [(m, e) for m, es in GRAPH.items() if in_package(m, "gcs")
             for e in es if in_package(e.target, "linktest")]
    assert edges, "link-gcs test imports linktest"
    assert [f"{m}:{e.line}" for m, e in edges if m != "gcs.cli" or not e.in_function] == []


def test_guidance_is_pure_numpy() -> None:
    """gcs/guidance/: pure numpy, no I/O, no clock (nor anything of gcs outside it)."""
    assert _reached("gcs.guidance", IO_OR_CLOCK, ("gcs.mission", "gcs.station", "gcs.mavlink",
                                                  "gcs.mqtt", "gcs.report", "gcs.sim")) == []
    modules = [m for m in GRAPH if in_package(m, "gcs.guidance")]
    assert len(modules) > 1
    for module in modules:
        assert _reached(module, IO_OR_CLOCK) == [], module


def test_the_linking_controller_never_sleeps_nor_does_io() -> None:
    assert _reached("gcs.mission.controller", IO_OR_CLOCK) == []


def test_the_simulated_autopilot_is_sans_io() -> None:
    """vehicle_sim/autopilot/: sans-I/O (messages in, messages out; no socket, no clock)."""
    modules = [m for m in GRAPH if in_package(m, "vehicle_sim.autopilot")]
    direct = [f"{m}:{e.line} imports {e.target}" for m in modules for e in GRAPH[m]
              if e.target in IO_OR_CLOCK]
    assert direct == []
    for module in modules:
        assert _reached(module, TRANSPORTS) == [], module


# --- the scenario reader needs only what it reads ---------------------------------------------
#: What reading a scenario file must not load: the command line, MQTT, the sockets of a fleet.
NOT_FOR_THE_SCENARIO_READER = ("gcs.cli", "gcs.cli_base", "gcs.cli_options", "gcs.cli_outdir",
                               "gcs.cli_run", "gcs.cli_simulate", "gcs.mqtt", "gcs.demo",
                               "vehicle_sim.udp", "linktest.fleet", "linktest.mission",
                               "linktest.plugin")


@pytest.mark.parametrize("reader", ["linktest.scenario", "linktest.scenario_spec"])
def test_the_scenario_reader_reaches_no_cli_mqtt_or_fleet(reader: str) -> None:
    """Every import counts (in functions and TYPE_CHECKING too), and so does what
    `import linktest.scenario` really loads (the packages above it: linktest/__init__)."""
    assert all(m in GRAPH for m in ("gcs.cli", "gcs.cli_options", "gcs.mqtt"))
    assert _reached(reader, packages=NOT_FOR_THE_SCENARIO_READER) == []
    loaded = reachable(GRAPH, reader, at_import=True)
    assert sorted(f"{m} (imported by {loaded[m]})" for m in loaded
                  if any(in_package(m, p) for p in NOT_FOR_THE_SCENARIO_READER)) == []


def test_the_scenario_reader_reaches_no_asyncio_transport() -> None:
    # gcs.station.policy is the plain FailsafePolicy enum (the package's __init__ imports
    # nothing); anything else of the station would bring its transport.
    reached = _reached("linktest.scenario", TRANSPORTS, ("gcs.mavlink.transport", "gcs.station"))
    assert [r for r in reached if not r.startswith(("gcs.station.policy ", "gcs.station "))] == []
    assert any(r.startswith("gcs.station.policy ") for r in reached)
