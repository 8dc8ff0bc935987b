"""Telemetry: one reader task per MAVLink link, a latest-state cache, WebSocket fan-out."""
