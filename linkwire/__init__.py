"""What `link-gcs` (gcs/) and `link-sim` (vehicle_sim/) share, written once.

Both sides import this package; it imports neither (a vehicle does not depend on a ground
station, nor a ground station on a simulator). Today it holds the command-line number types;
the wire contract proper (the latch command, mode tables, signing) is to move here next
(issue 10).
"""
