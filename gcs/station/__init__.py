"""The ground station over MAVLink: per-vehicle state, commands, the common frame, the mission
runner (`link-gcs run`) and the one-command demo (`link-demo`)."""
