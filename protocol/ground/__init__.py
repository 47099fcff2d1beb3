"""The ground side of MAVLink, without any user interface: the link a ground station keeps to
its vehicles (heartbeats, streams, commands and their ACKs, a .tlog), what it knows of each
vehicle (state, mode tables of ArduPilot/PX4/generic autopilots), and the parameter and mission
protocols run as non-blocking state machines from the link's loop. The terminal GCS (``gcs/``)
is a Textual UI over these (docs/architecture.md §1)."""
