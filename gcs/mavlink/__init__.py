"""The ground station's MAVLink side: endpoint URLs (`urls`), a sans-I/O codec per peer
(`codec`), one asyncio UDP transport routing by (network, sysid) (`transport`), forwarding to
a second ground station (`forward`) and the telemetry log (`tlog`). The COMMAND_LONG/
COMMAND_ACK futures are not here: they live in gcs.station.commands."""
