"""Latest state of one vehicle, folded from the MAVLink messages it sends.

Units: degrees, metres (altitude AMSL and relative to home), m/s, volts, amperes, watt-hours.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm_common.sensor_report import SensorReports

ACM_MODES: dict[int, str] = dict(mavutil.mode_mapping_acm)  # number -> name
SYSTEM_STATUS = {M.MAV_STATE_UNINIT: "UNINIT", M.MAV_STATE_BOOT: "BOOT",
                 M.MAV_STATE_CALIBRATING: "CALIBRATING", M.MAV_STATE_STANDBY: "STANDBY",
                 M.MAV_STATE_ACTIVE: "ACTIVE", M.MAV_STATE_CRITICAL: "CRITICAL",
                 M.MAV_STATE_EMERGENCY: "EMERGENCY", M.MAV_STATE_POWEROFF: "POWEROFF",
                 M.MAV_STATE_FLIGHT_TERMINATION: "TERMINATION"}
LINK_TIMEOUT_S = 3.0


@dataclass
class VehicleState:
    sysid: int
    link: str
    last_seen: float = 0.0  # time.monotonic() of the last message
    mode: str = "UNKNOWN"
    armed: bool = False
    system_status: str = "UNINIT"
    lat: float | None = None
    lon: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    heading_deg: float | None = None
    ground_speed_m_s: float | None = None
    climb_m_s: float | None = None
    battery_v: float | None = None
    battery_a: float | None = None
    battery_pct: float | None = None
    energy_used_wh: float = 0.0
    energy_from_battery_status: bool = False
    gps_fix: int = 0
    gps_satellites: int | None = None
    mission_seq: int | None = None
    mission_count: int | None = None
    landed_state: int | None = None
    time_boot_ms: int | None = None
    home: dict | None = None
    messages: deque = field(default_factory=lambda: deque(maxlen=8))
    alert_id: int = 0  # increments on each STATUSTEXT of severity WARNING or worse
    alert: str | None = None
    _last_power_t: float | None = None
    # farm sensors' collected volume, as the vehicle reports it (ecoswarm_common.sensor_report)
    sensors: SensorReports = field(default_factory=SensorReports)
    # sysid -> {"enabled", "fingerprint", "rejected": {reason: count}} (the hub's signing view)
    signing_view: Callable[[int], dict] | None = field(default=None, repr=False)

    @property
    def power_w(self) -> float | None:
        if self.battery_v is None or self.battery_a is None:
            return None
        return self.battery_v * self.battery_a

    def connected(self, now: float | None = None) -> bool:
        return self.last_seen > 0 and (now or time.monotonic()) - self.last_seen < LINK_TIMEOUT_S

    def apply(self, msg: M.MAVLink_message, now: float) -> bool:
        """Fold one message in; True when the change is worth publishing at once."""
        self.last_seen = now
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is None:
            return False
        return handler(self, msg, now)

    def snapshot(self, now: float | None = None) -> dict:
        now = now or time.monotonic()
        return {
            "sysid": self.sysid, "link": self.link, "connected": self.connected(now),
            "last_seen_s": round(now - self.last_seen, 3) if self.last_seen else None,
            "mode": self.mode, "armed": self.armed, "system_status": self.system_status,
            "lat": self.lat, "lon": self.lon, "alt_amsl_m": self.alt_amsl_m,
            "relative_alt_m": self.relative_alt_m, "heading_deg": self.heading_deg,
            "ground_speed_m_s": self.ground_speed_m_s, "climb_m_s": self.climb_m_s,
            "battery_v": self.battery_v, "battery_a": self.battery_a,
            "battery_pct": self.battery_pct, "energy_used_wh": round(self.energy_used_wh, 4),
            "power_w": self.power_w, "gps_fix": self.gps_fix,
            "gps_satellites": self.gps_satellites, "mission_seq": self.mission_seq,
            "mission_count": self.mission_count, "landed_state": self.landed_state,
            "time_boot_ms": self.time_boot_ms, "home": self.home,
            "messages": list(self.messages), "alert_id": self.alert_id, "alert": self.alert,
            "sensors": self.sensors.rows(),
            "signing": self.signing_view(self.sysid) if self.signing_view else
            {"enabled": False, "fingerprint": None, "rejected": {}},
        }


def _heartbeat(s: VehicleState, m, now: float) -> bool:
    s.mode = ACM_MODES.get(m.custom_mode, f"MODE({m.custom_mode})") \
        if m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else "UNKNOWN"
    s.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    s.system_status = SYSTEM_STATUS.get(m.system_status, str(m.system_status))
    return True


def _global_position(s: VehicleState, m, now: float) -> bool:
    s.lat, s.lon = m.lat / 1e7, m.lon / 1e7
    s.alt_amsl_m, s.relative_alt_m = m.alt / 1000.0, m.relative_alt / 1000.0
    if m.hdg != 65535:
        s.heading_deg = m.hdg / 100.0
    s.ground_speed_m_s = math.hypot(m.vx, m.vy) / 100.0
    s.climb_m_s = -m.vz / 100.0
    s.time_boot_ms = m.time_boot_ms
    return True


def _vfr_hud(s: VehicleState, m, now: float) -> bool:
    if not (math.isfinite(m.groundspeed) and math.isfinite(m.climb)):
        return False  # NaN would reach the WebSocket JSON (which browsers refuse)
    s.ground_speed_m_s, s.climb_m_s = float(m.groundspeed), float(m.climb)
    s.heading_deg = float(m.heading)
    return False


def _attitude(s: VehicleState, m, now: float) -> bool:
    if s.heading_deg is None and math.isfinite(m.yaw):
        s.heading_deg = math.degrees(m.yaw) % 360.0
    return False


def _sys_status(s: VehicleState, m, now: float) -> bool:
    if m.voltage_battery != 65535:
        s.battery_v = m.voltage_battery / 1000.0
    s.battery_a = m.current_battery / 100.0 if m.current_battery >= 0 else None
    s.battery_pct = float(m.battery_remaining) if m.battery_remaining >= 0 else None
    p = s.power_w
    if not s.energy_from_battery_status and p is not None and s._last_power_t is not None:
        s.energy_used_wh += p * min(now - s._last_power_t, 2.0) / 3600.0
    s._last_power_t = now
    return False


def _battery_status(s: VehicleState, m, now: float) -> bool:
    if m.energy_consumed >= 0:
        s.energy_used_wh = m.energy_consumed * 100.0 / 3600.0  # hJ -> Wh
        s.energy_from_battery_status = True
    if m.battery_remaining >= 0:
        s.battery_pct = float(m.battery_remaining)
    return False


def _gps_raw(s: VehicleState, m, now: float) -> bool:
    s.gps_fix = int(m.fix_type)
    s.gps_satellites = None if m.satellites_visible == 255 else int(m.satellites_visible)
    return False


def _mission_current(s: VehicleState, m, now: float) -> bool:
    changed = s.mission_seq != m.seq
    s.mission_seq = int(m.seq)
    total = getattr(m, "total", 0)
    if total and total != 65535:
        s.mission_count = int(total)
    return changed


def _item_reached(s: VehicleState, m, now: float) -> bool:
    s.messages.append(f"reached item {m.seq}")
    return True


def _ext_state(s: VehicleState, m, now: float) -> bool:
    changed = s.landed_state != m.landed_state
    s.landed_state = int(m.landed_state)
    return changed


def _home(s: VehicleState, m, now: float) -> bool:
    s.home = {"lat": m.latitude / 1e7, "lon": m.longitude / 1e7, "alt_amsl_m": m.altitude / 1e3}
    return False


def _statustext(s: VehicleState, m, now: float) -> bool:
    text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
    text = text.rstrip("\x00")
    s.messages.append(text)
    if m.severity <= M.MAV_SEVERITY_WARNING:
        s.alert_id += 1
        s.alert = text
    return True


def _named_value_float(s: VehicleState, m, now: float) -> bool:
    s.sensors.fold(m.name, float(m.value))
    return False  # the next snapshot carries it (reports come at 1-2 Hz)


_HANDLERS = {
    "HEARTBEAT": _heartbeat, "GLOBAL_POSITION_INT": _global_position, "VFR_HUD": _vfr_hud,
    "ATTITUDE": _attitude, "SYS_STATUS": _sys_status, "BATTERY_STATUS": _battery_status,
    "GPS_RAW_INT": _gps_raw, "MISSION_CURRENT": _mission_current,
    "MISSION_ITEM_REACHED": _item_reached, "EXTENDED_SYS_STATE": _ext_state,
    "HOME_POSITION": _home, "STATUSTEXT": _statustext, "NAMED_VALUE_FLOAT": _named_value_float,
}
