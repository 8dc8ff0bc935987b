"""The vehicle's MAVLink 2 endpoint, ArduCopter to the outside.

Modules (each reads in one sitting):

- ``endpoint``: :class:`VehicleEndpoint`, one vehicle over its ports; dispatches messages,
  emits telemetry at each channel's rates, forwards vehicle events (STATUSTEXT,
  MISSION_ITEM_REACHED).
- ``server``: :class:`SitlServer`, steps the vehicles in 20 ms ticks, services links, paces
  against the wall clock (or runs flat out).
- ``channel``: one peer: parser, signer, sequence numbers, rates, batched writes.
- ``telemetry``: Telemetry snapshot -> packed MAVLink payloads (HEARTBEAT, SYS_STATUS, ...).
- ``framing``: a packed payload -> the MAVLink 2 frame pymavlink would send (CRC, signing).
- ``rates``: default rates, SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM groups.
- ``commands``: COMMAND_LONG / COMMAND_INT / SET_MODE -> vehicle calls and COMMAND_ACK.
- ``missions`` and ``fence``: the mission protocol for missions, fences and rally points.
- ``param_service``: PARAM_* and the MAVFTP NAK.
- ``setpoints``: SET_POSITION_TARGET_*, RC_CHANNELS_OVERRIDE, MANUAL_CONTROL, validated.
- ``signing``: MAVLink 2 signing keys, verification and replay protection.
- ``bench``: real-time factor with telemetry streaming to a TCP client.

The endpoint never routes: nothing received on one link is forwarded to another (so neither is
SETUP_SIGNING).
"""
