"""`link-sim`: simulated multirotors (the paper's vehicle model, `dynamics/`) flown by
PX4-SITL-style or ArduCopter-style autopilots (`autopilot/`), a fleet of them in one world
(`world.py`) served over MAVLink 2 on UDP (`udp.py`)."""
