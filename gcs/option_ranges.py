"""The ranges of `link-gcs`'s numbers, whichever way a run is given them: the command line's
argparse types (gcs/cli_options.py), a scenario file's checks (linktest/scenario.py) and
`link-demo`'s options. A guidance number takes GuidanceParams' own range (gcs/guidance/params.py,
`RANGES`). Each is a ranged type of linkwire/argtypes.py: str() is the range shown in --help, a
value outside it is refused in one line. Nothing here builds a parser or imports the station,
the MAVLink transport or MQTT, so a reader of numbers needs no more than this.
"""

from __future__ import annotations

from gcs.guidance.params import RANGES
from gcs.sim.positions import MAX_FILE_VEHICLES
from linkwire.argtypes import RangedFloat, RangedInt

#: MAVLink system ids 1-254 tell the vehicles of one network (one --connect URL) apart.
MAX_SYSIDS_PER_NETWORK = 254


#: The number options' ranges (docs/ground-station.md, "Bad input").
SIM_COUNT = RangedInt(1, MAX_FILE_VEHICLES)
RUN_COUNT = RangedInt(1, MAX_FILE_VEHICLES)  # and at most 254 per network: check_run_options
SEED = RangedInt(0, 2**32 - 1)
SPEED = RangedFloat(0.1, 100.0)
RATE_HZ = RangedFloat(1.0, 200.0, "Hz")
ALTITUDE_M = RangedFloat(1.0, 500.0, "m")
TIMEOUT_S = RangedFloat(0.1, 86_400.0, "s")
MQTT_RATE_HZ = RangedFloat(0.1, 50.0, "Hz")  # gcs.mqtt.config caps it at 50
PERCENT = RangedFloat(0.0, 100.0, "%")
#: The guidance options take GuidanceParams' own ranges (gcs/guidance/params.py).
K_GAIN = RangedFloat.of(RANGES["K"], name="K")
DELTA_M = RangedFloat.of(RANGES["delta"], name="delta")
MAX_SPEED_M_S = RangedFloat.of(RANGES["speed_limit_m_s"])
APPROACH_FLOOR_M_S = RangedFloat.of(RANGES["approach_floor_m_s"])
POSITION_SIGMA_M = RangedFloat.of(RANGES["position_sigma_m"])
PROXIMITY_SIGMAS = RangedFloat.of(RANGES["proximity_sigmas"])
SWEEP_M_S = RangedFloat.of(RANGES["sweep_m_s"])
#: The weights' ranges, each named by its symbol in a refusal (Wa must not be negative...).
WEIGHTS = {name: RangedFloat.of(RANGES[name], name=name) for name in ("Wa", "Wr", "Wf")}
