"""What `link-gcs` (gcs/) and `link-sim` (vehicle_sim/) share, written once.

Both sides import this package; it imports neither (a vehicle does not depend on a ground
station, nor a ground station on a simulator).
- `latch`: the project's latch command, its actions and the LATCH report;
- `modes`: which autopilot a vehicle is, and the PX4 and ArduCopter mode tables;
- `codec`, `crc`: the MAVLink 2 codec (lean reader and writer, per-peer parser and drop
  counts) and its frame checksum;
- `signing`: the MAVLink 2 signing key file and timestamp;
- `positions`: what a fleet's start layout may be (finite, within 100 km, 0.5 m apart) and
  the seeded square with bounded redraws;
- `argtypes`: one-line argparse errors and the ranged number types shown in `--help`.
"""
