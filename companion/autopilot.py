"""One autopilot as the companion sees it: latest telemetry, commands with ACK, setpoints.

The proxy speaks as component MAV_COMP_ID_ONBOARD_COMPUTER (191) of the vehicle's own system
id (the ArduPilot convention for a companion computer). Telemetry arrives from the link's
reader thread (``on_message``); commands are sent from the caller's thread and wait for their
COMMAND_ACK, resending with an incremented ``confirmation`` as GCSs do. Times are on the
companion clock (vehicle seconds, see companion.clock). With a signing key for the vehicle's
sysid, everything the proxy sends is signed with it (link id 0).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.clock import Clock
from companion.router import COMPANION_COMPID, Router
from ecoswarm_common.sensor_report import SensorReports
from ecoswarm_common.signing import configure_outgoing, refresh_timestamp

M = mavlink2
# ignore YAW_RATE (2048) only: position, velocity, acceleration (FORCE bit clear) and yaw used
TYPE_MASK_POS_VEL_ACC_YAW = 0x0800
TYPE_MASK_POSITION_YAW = 0x0DF8 & ~0x0400  # position + yaw, hold there (never goes stale)
MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
         "LAND": 9, "POSHOLD": 16, "BRAKE": 17}
MODE_NAMES = {v: k for k, v in MODES.items()}
RESEND_WALL_S = 0.4
RESENDS = 5


class AutopilotError(RuntimeError):
    """A command the autopilot refused or did not answer; carries the vehicle's reason."""

    def __init__(self, sysid: int, message: str) -> None:
        super().__init__(f"sysid {sysid}: {message}")
        self.sysid = sysid


@dataclass(frozen=True, slots=True)
class PositionSample:
    """LOCAL_POSITION_NED as received: vehicle time and companion time of arrival."""

    boot_s: float
    received_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]


class Autopilot:
    def __init__(self, link_name: str, router: Router, clock: Clock,
                 link_timeout_s: float = 3.0,
                 signing_keys: dict[int, bytes] | None = None) -> None:
        self.link_name = link_name
        self._signing_keys = signing_keys or {}
        self.router = router
        self.clock = clock
        self.link_timeout_s = link_timeout_s
        self.sysid: int | None = None
        self._mav: M.MAVLink | None = None
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self.latest: dict[str, object] = {}
        self.latest_at_s: dict[str, float] = {}
        self.last_heartbeat_s: float | None = None
        self.last_rx_s: float | None = None  # any message from the autopilot (companion time)
        self.texts: deque[tuple[float, int, str]] = deque(maxlen=50)
        self._acks: dict[int, tuple[int, float]] = {}
        # PARAM_VALUE answers to read_param calls in progress, by name; values of names no
        # call is waiting for are not kept (a peer sending many names cannot grow this)
        self._params: dict[str, float] = {}
        self._params_wanted: dict[str, int] = {}  # name -> read_param calls waiting for it
        self.position_listeners: list[Callable[[PositionSample], None]] = []
        self.energy_wh: float | None = None  # BATTERY_STATUS energy_consumed
        self.power_w: float | None = None
        self.energy_integrated_wh = 0.0  # ∫ V·I dt over BATTERY_STATUS (vehicle time)
        self._last_battery_boot_s: float | None = None
        self._gpi_by_ms: dict[int, object] = {}
        self.frame_pair: tuple[object, object] | None = None  # (GLOBAL_POSITION_INT, LOCAL_...)
        self._boot_s: float | None = None  # newest time_boot_ms seen (vehicle time, s)
        self._boot_recv_s = 0.0  # companion time it arrived
        self._vt_last = -math.inf
        self.sensors = SensorReports()  # farm sensors' collected volume (NAMED_VALUE_FLOAT)

    # -- identity and state -----------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """Heard from the autopilot within link_timeout_s: any message, not only HEARTBEAT
        (on a lossy radio three lost 1 Hz heartbeats are common while 25 Hz telemetry flows)."""
        t = self.last_rx_s if self.last_rx_s is not None else self.last_heartbeat_s
        return t is not None and self.clock.now_s() - t < self.link_timeout_s

    @property
    def mode(self) -> str | None:
        hb = self.latest.get("HEARTBEAT")
        return None if hb is None else MODE_NAMES.get(hb.custom_mode, str(hb.custom_mode))

    @property
    def armed(self) -> bool:
        hb = self.latest.get("HEARTBEAT")
        return bool(hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def landed(self) -> bool | None:
        ess = self.latest.get("EXTENDED_SYS_STATE")
        return None if ess is None else ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND

    def position_ned(self) -> tuple[float, float, float] | None:
        lp = self.latest.get("LOCAL_POSITION_NED")
        return None if lp is None else (lp.x, lp.y, lp.z)

    def summary(self) -> dict:
        """Latest telemetry as plain numbers (the API's vehicle view)."""
        gp, lp = self.latest.get("GLOBAL_POSITION_INT"), self.latest.get("LOCAL_POSITION_NED")
        bs, gps = self.latest.get("SYS_STATUS"), self.latest.get("GPS_RAW_INT")
        return {
            "sysid": self.sysid, "link": self.link_name, "connected": self.connected,
            "mode": self.mode, "armed": self.armed, "landed": self.landed,
            "lat": gp.lat * 1e-7 if gp else None, "lon": gp.lon * 1e-7 if gp else None,
            "alt_rel_m": gp.relative_alt * 1e-3 if gp else None,
            "alt_amsl_m": gp.alt * 1e-3 if gp else None,
            "heading_deg": gp.hdg * 0.01 if gp else None,
            "ned_m": [lp.x, lp.y, lp.z] if lp else None,
            "velocity_ned_m_s": [lp.vx, lp.vy, lp.vz] if lp else None,
            "battery_v": bs.voltage_battery * 1e-3 if bs else None,
            "battery_a": bs.current_battery * 1e-2 if bs and bs.current_battery >= 0 else None,
            "battery_pct": bs.battery_remaining if bs else None,
            "energy_wh": self.energy_wh,
            "gps_fix": gps.fix_type if gps else None,
            "last_text": self.texts[-1][2] if self.texts else None,
            "sensors": self.sensors.rows(),
        }

    # -- receive (reader thread) -------------------------------------------------------------
    def vehicle_time_s(self, cap_s: float = 0.1) -> float | None:
        """The vehicle's clock now: its newest time_boot_ms plus our clock since it arrived,
        at most ``cap_s`` more (a vehicle that sends nothing is taken to stand still). Never
        goes backwards."""
        if self._boot_s is None:
            return None
        vt = self._boot_s + min(self.clock.now_s() - self._boot_recv_s, cap_s)
        self._vt_last = max(self._vt_last, vt)
        return self._vt_last

    def on_message(self, msg: object) -> None:
        kind = msg.get_type()  # type: ignore[attr-defined]
        now = self.clock.now_s()
        if self.sysid is not None and msg.get_srcComponent() == 1:  # type: ignore[attr-defined]
            self.last_rx_s = now
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None and kind in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                                            "ATTITUDE"):
            b = boot_ms * 1e-3
            if self._boot_s is None or b > self._boot_s or b < self._boot_s - 10.0:
                if self._boot_s is not None and b < self._boot_s - 10.0:
                    self._vt_last = -math.inf  # the vehicle rebooted
                self._boot_s, self._boot_recv_s = b, now
        if kind == "LOCAL_POSITION_NED" and not all(map(math.isfinite, (
                msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))):
            return  # not a position: NaN would reach the executor and the API's JSON
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.autopilot == M.MAV_AUTOPILOT_INVALID \
                    or msg.get_srcSystem() == 0:  # 0 is broadcast, never a vehicle's id
                return
            if self.sysid is None:
                self.sysid = msg.get_srcSystem()
                mav = M.MAVLink(None, srcSystem=self.sysid, srcComponent=COMPANION_COMPID)
                key = self._signing_keys.get(self.sysid)
                if key is not None:
                    configure_outgoing(mav, key, 0)
                self._mav = mav
            self.last_heartbeat_s = now
        elif kind == "COMMAND_ACK":
            if msg.target_component not in (0, COMPANION_COMPID) or \
                    msg.target_system not in (0, self.sysid):
                return
            with self._cond:
                self._acks[msg.command] = (msg.result, now)
                self._cond.notify_all()
        elif kind == "STATUSTEXT":
            self.texts.append((now, msg.severity, msg.text))
        elif kind == "PARAM_VALUE":
            with self._cond:
                if msg.param_id in self._params_wanted:
                    self._params[msg.param_id] = msg.param_value
                    self._cond.notify_all()
        elif kind == "BATTERY_STATUS":
            self._on_battery(msg)
        elif kind == "NAMED_VALUE_FLOAT":
            if msg.get_srcComponent() == 1 and msg.get_srcSystem() == self.sysid:
                self.sensors.fold(msg.name, float(msg.value))
        elif kind == "GLOBAL_POSITION_INT":
            self._gpi_by_ms = {msg.time_boot_ms: msg}
        elif kind == "LOCAL_POSITION_NED":
            gpi = self._gpi_by_ms.get(msg.time_boot_ms)
            if gpi is not None:
                self.frame_pair = (gpi, msg)
            sample = PositionSample(msg.time_boot_ms * 1e-3, now, (msg.x, msg.y, msg.z),
                                    (msg.vx, msg.vy, msg.vz))
            for listener in list(self.position_listeners):
                listener(sample)
        self.latest[kind] = msg
        self.latest_at_s[kind] = now

    def _on_battery(self, msg: object) -> None:
        if msg.energy_consumed >= 0:  # type: ignore[attr-defined]
            self.energy_wh = msg.energy_consumed * 100.0 / 3600.0  # hJ -> Wh  # type: ignore
        volts = msg.voltages[0]  # type: ignore[attr-defined]
        amps = msg.current_battery  # type: ignore[attr-defined]
        boot_s = self.latest_boot_s()
        if volts != 65535 and amps >= 0 and boot_s is not None:
            power = volts * 1e-3 * amps * 1e-2
            last = self._last_battery_boot_s
            if last is not None and 0 < boot_s - last < 5.0:
                self.energy_integrated_wh += power * (boot_s - last) / 3600.0
            self._last_battery_boot_s = boot_s
            self.power_w = power

    def latest_boot_s(self) -> float | None:
        for kind in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE"):
            m = self.latest.get(kind)
            if m is not None:
                return m.time_boot_ms * 1e-3  # type: ignore[attr-defined]
        return None

    # -- send ---------------------------------------------------------------------------------
    def _require(self) -> tuple[int, M.MAVLink]:
        if self.sysid is None or self._mav is None:
            raise AutopilotError(0, f"{self.link_name}: no heartbeat from an autopilot yet")
        return self.sysid, self._mav

    def send(self, msg: object) -> bool:
        sysid, _ = self._require()
        return self.router.send_to_system(sysid, self._pack(msg))

    def _pack(self, msg: object) -> bytes:
        """Encode with our next sequence number (pymavlink's pack() leaves ``seq`` alone;
        only its send() advances it)."""
        mav = self._mav
        assert mav is not None
        with self._send_lock:
            refresh_timestamp(mav)
            raw = msg.pack(mav)  # type: ignore[attr-defined]
            mav.seq = (mav.seq + 1) % 256
        return raw

    def heartbeat(self) -> None:
        """Our HEARTBEAT (onboard controller, no autopilot) to the vehicle and the GCS."""
        if self.sysid is None or self._mav is None:
            return
        msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER,
                                          M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
        raw = self._pack(msg)
        self.router.send_to_system(self.sysid, raw)
        self.router.send_to_gcs(raw)

    def command(self, command: int, *params: float, timeout_s: float | None = None) -> int:
        """COMMAND_LONG, resent until its ACK; returns MAV_RESULT or raises AutopilotError."""
        sysid, _ = self._require()
        p = list(params) + [0.0] * (7 - len(params))
        waited = RESEND_WALL_S * self.clock.speedup  # resend interval in vehicle seconds
        tries = RESENDS if timeout_s is None else max(1, int(timeout_s / waited))
        sent_at = self.clock.now_s()
        for confirmation in range(tries):
            self.send(M.MAVLink_command_long_message(sysid, 1, command, confirmation, *p))
            with self._cond:
                deadline = self.clock.now_s() + waited
                while True:
                    ack = self._acks.get(command)
                    if ack is not None and ack[1] >= sent_at:
                        if ack[0] == M.MAV_RESULT_IN_PROGRESS:
                            deadline = self.clock.now_s() + waited
                        else:
                            return ack[0]
                    left = deadline - self.clock.now_s()
                    if left <= 0:
                        break
                    self._cond.wait(self.clock.wall_s(left))
        raise AutopilotError(sysid, f"no COMMAND_ACK for command {command} after {tries} tries")

    def command_ok(self, command: int, *params: float, what: str) -> None:
        result = self.command(command, *params)
        if result != M.MAV_RESULT_ACCEPTED:
            reason = self.recent_text(2.0) or f"MAV_RESULT {result}"
            raise AutopilotError(self.sysid or 0, f"{what} refused: {reason}")

    def recent_text(self, within_s: float) -> str | None:
        now = self.clock.now_s()
        for t, _sev, text in reversed(self.texts):
            if now - t <= within_s:
                return text
        return None

    def set_mode(self, name: str, confirm_s: float = 3.0) -> None:
        """DO_SET_MODE, then wait until a HEARTBEAT reports the mode (≤ ``confirm_s``)."""
        self.command_ok(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES[name],
                        what=f"mode {name}")
        deadline = self.clock.now_s() + confirm_s
        while self.mode != name:
            if self.clock.now_s() > deadline:
                raise AutopilotError(self.sysid or 0, f"mode {name} accepted but the heartbeat "
                                     f"still says {self.mode}")
            self.clock.sleep(0.05)

    def arm(self) -> None:
        self.command_ok(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")

    def takeoff(self, altitude_rel_m: float, left_ground_s: float = 2.0) -> None:
        """NAV_TAKEOFF from the ground. When its ACK is lost, our resend meets the climb the
        first copy started and is refused ("already in progress"); a vehicle that leaves the
        ground within ``left_ground_s`` (vehicle seconds) took the command."""
        try:
            self.command_ok(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                            altitude_rel_m, what="takeoff")
        except AutopilotError:
            deadline = self.clock.now_s() + left_ground_s
            while not (self.armed and self.landed is False):
                if self.clock.now_s() > deadline:
                    raise
                self.clock.sleep(0.05)

    def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)

    def request_message(self, msg_id: int) -> None:
        self.command(M.MAV_CMD_REQUEST_MESSAGE, msg_id)

    def read_param(self, name: str, timeout_s: float = 2.0) -> float | None:
        """The autopilot's value of parameter ``name`` (PARAM_REQUEST_READ, three tries within
        ``timeout_s``), or None when it does not answer."""
        sysid, _ = self._require()
        with self._cond:
            self._params.pop(name, None)
            self._params_wanted[name] = self._params_wanted.get(name, 0) + 1
        try:
            for _ in range(3):
                self.send(M.MAVLink_param_request_read_message(sysid, 1, name.encode(), -1))
                with self._cond:
                    deadline = self.clock.now_s() + timeout_s / 3
                    while name not in self._params:
                        left = deadline - self.clock.now_s()
                        if left <= 0:
                            break
                        self._cond.wait(self.clock.wall_s(left))
                    if name in self._params:
                        return self._params[name]
            return None
        finally:
            with self._cond:
                left_waiting = self._params_wanted.pop(name) - 1
                if left_waiting:
                    self._params_wanted[name] = left_waiting
                else:
                    self._params.pop(name, None)

    def setpoint(self, time_boot_ms: int, p_ned: tuple[float, float, float],
                 v_ned: tuple[float, float, float], a_ned: tuple[float, float, float],
                 yaw_rad: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, position + velocity + acceleration + yaw."""
        sysid, _ = self._require()
        self.send(M.MAVLink_set_position_target_local_ned_message(
            time_boot_ms & 0xFFFFFFFF, sysid, 1, M.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_POS_VEL_ACC_YAW, *p_ned, *v_ned, *a_ned, yaw_rad, 0.0))

    def hold_position(self, time_boot_ms: int, p_ned: tuple[float, float, float],
                      yaw_rad: float) -> None:
        """A position-only GUIDED target: the vehicle holds it without a stream."""
        sysid, _ = self._require()
        self.send(M.MAVLink_set_position_target_local_ned_message(
            time_boot_ms & 0xFFFFFFFF, sysid, 1, M.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_POSITION_YAW, *p_ned, 0, 0, 0, 0, 0, 0, yaw_rad, 0.0))
