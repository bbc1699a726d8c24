"""Example: 30 % packet loss on every link, each direction, for the whole flight.

The station's commands are retried and its setpoints stream at 20 Hz, so losing almost a
third of everything slows the take-off a little but the mission still links, with nobody
dropped. A clean run of the same fleet is flown first, for comparison: it shows the loss
really happened (the station heard far fewer messages per second) and what it cost.

Run it: `.venv/bin/pytest examples/test_packet_loss.py` or
`.venv/bin/python examples/test_packet_loss.py [RUN_DIR]` (prints both outcomes).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import linktest
from linktest import Mission, Outcome, SimFleet

LOSS_PCT = 30.0


async def scenario(out_dir: Path, loss_pct: float) -> Outcome:
    """Fly 4 PX4 vehicles to the end with `loss_pct` % of datagrams lost on every link."""
    async with SimFleet(count=4, seed=1, loss_pct=loss_pct) as fleet, \
            Mission(fleet, out_dir=out_dir) as mission:
        return await mission.run_to_end(timeout_sim_s=900)


def received_per_s(outcome: Outcome) -> float:
    """MAVLink messages the station received per simulated second of the whole run."""
    heard = float(outcome.summary["mavlink"]["messages_in"])
    return heard / float(outcome.summary["link_sim"]["time_s"])


def check(lossy: Outcome, clean: Outcome) -> None:
    """What must hold: the lossy run links like the clean one, safely and not much slower,
    and the loss was real."""
    assert clean.verdict == "linked", clean.reasons
    assert lossy.error is None, lossy.error
    assert lossy.verdict == "linked", lossy.reasons
    assert lossy.lost_vehicles == []  # nobody went silent for the lost timeout (3 s)
    assert lossy.summary["final_ensemble"] == [1, 2, 3, 4]
    assert lossy.collisions == 0
    assert lossy.true_collisions == 0
    assert lossy.min_nonmate_separation_m is not None
    assert lossy.min_nonmate_separation_m > 1.0
    # The loss was real: about a third fewer messages heard per second than on a clean link.
    ratio = received_per_s(lossy) / received_per_s(clean)
    assert 0.55 < ratio < 0.8, f"heard {ratio:.2f} of the clean run's messages per second"
    # ... and linking (the phases) takes about as long: setpoints are streamed, not acked.
    assert lossy.total_time_s < 1.2 * clean.total_time_s


def test_packet_loss(tmp_path: Path) -> None:
    clean = linktest.run(scenario(tmp_path / "clean", 0.0))
    lossy = linktest.run(scenario(tmp_path / "lossy", LOSS_PCT))
    check(lossy, clean)


if __name__ == "__main__":
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    runs = {pct: linktest.run(scenario(run_dir / f"loss{pct:g}", pct)) for pct in (0, LOSS_PCT)}
    for pct, o in runs.items():
        print(f"{pct:g} % loss: verdict {o.verdict}, {o.total_time_s:.1f} simulated s of "
              f"phases, {received_per_s(o):.0f} messages/s heard, lost {o.lost_vehicles}, "
              f"min separation {o.min_nonmate_separation_m} m, run directory {o.run_dir}")
    check(runs[LOSS_PCT], runs[0])
    print("ok")
