"""The vehicle's command surface: every command is checked and answers why it refuses.

Bad input (NaN, inf, out of range) is refused here, before anything reaches the modes, the
controller or the motors. Mixed into ``Vehicle``; uses its state directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from firmware_sitl.control import PositionTarget
from firmware_sitl.fence import FenceGeometry, validate_fence
from firmware_sitl.mission import NAV_TAKEOFF, validate_items
from firmware_sitl.types import (
    CommandResult,
    Fence,
    FlightMode,
    GeoPoint,
    GuidedTarget,
    MissionItem,
    Severity,
    StickInput,
    Telemetry,
)

ARMABLE = {FlightMode.STABILIZE, FlightMode.ALT_HOLD, FlightMode.GUIDED, FlightMode.LOITER,
           FlightMode.POSHOLD}
NEEDS_POSITION = {FlightMode.GUIDED, FlightMode.LOITER, FlightMode.POSHOLD, FlightMode.AUTO,
                  FlightMode.RTL, FlightMode.BRAKE}
MAX_LOCAL_M = 20_000.0
MAX_SPEED_M_S = 30.0
MAX_ACCEL_M_S2 = 20.0
MAX_YAW_RATE_RAD_S = 10.0


def _finite(*values: float) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _refuse(v, text: str) -> CommandResult:
    v.emit(Severity.WARNING, text)
    return CommandResult.refused(text)


class CommandsMixin:
    # -- arming ----
    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm now, or None (ArduCopter-style pre-arm checks)."""
        fix = self.last_gps
        if fix is None or fix.fix_type < 3 or not self.estimator.have_position:
            return "PreArm: GPS: no 3D fix"
        if self.home is None:
            return "PreArm: home position not set"
        v_rest = self.battery.resting_voltage_v()
        if v_rest < self.params["BATT_ARM_VOLT"]:
            return f"PreArm: battery {v_rest:.2f} V below BATT_ARM_VOLT " \
                   f"{self.params['BATT_ARM_VOLT']:g} V"
        if self.latch.battery_low or self.latch.battery_critical:
            return "PreArm: battery failsafe active"
        if not self.landed:
            return "PreArm: vehicle is not landed"
        return None

    def arm(self, force: bool = False) -> CommandResult:
        if self.armed:
            return CommandResult.ok("already armed")
        if not force:
            if self.modes.mode not in ARMABLE:
                return _refuse(self, f"Arm: mode {self.modes.mode.name} is not armable")
            why = self.prearm_failure() if self.params["ARMING_CHECK"] else None
            if why:
                return _refuse(self, why)
        self.armed = True
        self._disarm_at = None
        if self.last_gps is not None and self.last_gps.fix_type >= 3:
            self._set_home_point(self.ned_to_geodetic(self.est.position_ned_m))
        self.modes.enter(self.modes.mode, self.est, self.time_s)
        self.emit(Severity.INFO, "Arming motors" + (" (forced)" if force else ""))
        return CommandResult.ok()

    def disarm(self, force: bool = False) -> CommandResult:
        if not self.armed:
            return CommandResult.ok("already disarmed")
        if not self.landed and not force:
            return _refuse(self, "Disarm refused: vehicle is flying (force to override)")
        self._do_disarm("Disarming motors" + (" (forced)" if force else ""))
        return CommandResult.ok()

    def _do_disarm(self, reason: str) -> None:
        self.armed = False
        self.takeoff_in_progress = False
        self.emit(Severity.INFO, reason)

    # -- modes ----
    def set_mode(self, mode: FlightMode | int) -> CommandResult:
        try:
            mode = FlightMode(int(mode))
        except (ValueError, TypeError):
            return _refuse(self, f"Mode change refused: unknown mode {mode!r}")
        if mode in NEEDS_POSITION and not self.estimator.have_position:
            return _refuse(self, f"Mode change to {mode.name} refused: no GPS position")
        if mode == FlightMode.AUTO:
            items = self.mission()
            if len(items) < 2:
                return _refuse(self, "Mode change to AUTO refused: no mission loaded")
            seq = self.modes.mission.current_seq
            first = items[seq] if 1 <= seq < len(items) else items[1]
            if self.landed and self.armed and first.command != NAV_TAKEOFF:
                return _refuse(self, "Mode change to AUTO refused: landed and the current "
                               "item is not a takeoff")
        if mode != self.modes.mode:
            self.emit(Severity.INFO, f"Mode {mode.name}")
        self.modes.enter(mode, self.est, self.time_s)
        self.takeoff_in_progress = False
        return CommandResult.ok()

    def land(self) -> CommandResult:
        return self.set_mode(FlightMode.LAND)

    def return_to_launch(self) -> CommandResult:
        return self.set_mode(FlightMode.RTL)

    # -- guided ----
    def takeoff(self, altitude_rel_m: float) -> CommandResult:
        if not _finite(altitude_rel_m) or not 0.5 <= altitude_rel_m <= self.params[
                "TKOFF_ALT_MAX"]:
            return _refuse(self, f"Takeoff refused: altitude {altitude_rel_m!r} m outside "
                           f"[0.5, {self.params['TKOFF_ALT_MAX']:g}] m")
        if self.modes.mode != FlightMode.GUIDED:
            return _refuse(self, f"Takeoff refused: mode is {self.modes.mode.name}, needs GUIDED")
        if not self.armed:
            return _refuse(self, "Takeoff refused: not armed")
        if not self.landed:
            return _refuse(self, "Takeoff refused: already flying")
        p = self.est.position_ned_m
        self.modes.fly_to((p[0], p[1], self.home_ned()[2] - altitude_rel_m), self.est,
                          self.time_s)
        self.takeoff_in_progress = True
        self.emit(Severity.INFO, f"Takeoff to {altitude_rel_m:.1f} m")
        return CommandResult.ok()

    def set_guided_target(self, t: GuidedTarget) -> CommandResult:
        if self.modes.mode != FlightMode.GUIDED:
            return CommandResult.refused(f"setpoint ignored: mode is {self.modes.mode.name}")
        parts = [("position", t.position_ned_m, MAX_LOCAL_M),
                 ("velocity", t.velocity_ned_m_s, MAX_SPEED_M_S),
                 ("acceleration", t.acceleration_ned_m_s2, MAX_ACCEL_M_S2)]
        for name, vec, bound in parts:
            if vec is not None and (len(vec) != 3 or not _finite(*vec)
                                    or max(abs(c) for c in vec) > bound):
                return _refuse(self, f"Setpoint refused: {name} {vec!r} not finite or beyond "
                               f"{bound:g}")
        if t.yaw_rad is not None and not _finite(t.yaw_rad):
            return _refuse(self, f"Setpoint refused: yaw {t.yaw_rad!r} not finite")
        if t.yaw_rate_rad_s is not None and (not _finite(t.yaw_rate_rad_s)
                                             or abs(t.yaw_rate_rad_s) > MAX_YAW_RATE_RAD_S):
            return _refuse(self, f"Setpoint refused: yaw rate {t.yaw_rate_rad_s!r}")
        if t.position_ned_m is None and t.velocity_ned_m_s is None:
            return _refuse(self, "Setpoint refused: neither position nor velocity given")
        est, now = self.est, self.time_s
        if self.landed and not self.armed:
            return _refuse(self, "Setpoint refused: not armed")
        yaw = t.yaw_rad if t.yaw_rad is not None else self.modes.goal_yaw(est)
        if t.position_ned_m is not None and t.velocity_ned_m_s is None:
            self.modes.fly_to(tuple(t.position_ned_m), est, now, yaw)
        else:
            target = PositionTarget(
                tuple(t.position_ned_m) if t.position_ned_m else est.position_ned_m,
                tuple(t.velocity_ned_m_s), tuple(t.acceleration_ned_m_s2 or (0.0, 0.0, 0.0)),
                yaw, t.yaw_rate_rad_s or 0.0)
            self.modes.stream(target, t.position_ned_m is None, est, now)
        return CommandResult.ok()

    def reposition(self, latitude_deg: float, longitude_deg: float, altitude_rel_m: float,
                   speed_m_s: float | None = None) -> CommandResult:
        if not _finite(latitude_deg, longitude_deg, altitude_rel_m) or abs(latitude_deg) > 90 \
                or abs(longitude_deg) > 180 or not -100 <= altitude_rel_m <= 10000:
            return _refuse(self, "Reposition refused: latitude/longitude/altitude out of range")
        if speed_m_s is not None and (not _finite(speed_m_s) or not 0 < speed_m_s <= 20):
            return _refuse(self, f"Reposition refused: speed {speed_m_s!r} m/s")
        if not self.armed or self.landed:
            return _refuse(self, "Reposition refused: not flying")
        n, e, _ = self.geodetic_to_ned(latitude_deg, longitude_deg, 0.0)
        if math.hypot(n, e) > MAX_LOCAL_M:
            return _refuse(self, "Reposition refused: target more than 20 km away")
        if self.modes.mode != FlightMode.GUIDED:
            result = self.set_mode(FlightMode.GUIDED)
            if not result.accepted:
                return result
        if speed_m_s:
            self.speed_override_m_s = speed_m_s
        self.modes.fly_to((n, e, self.home_ned()[2] - altitude_rel_m), self.est, self.time_s)
        return CommandResult.ok()

    def set_home(self, point: GeoPoint | None) -> CommandResult:
        if point is None:
            if not self.estimator.have_position:
                return _refuse(self, "Set home refused: no GPS position")
            point = self.ned_to_geodetic(self.est.position_ned_m)
        elif not _finite(point.latitude_deg, point.longitude_deg, point.altitude_amsl_m) or abs(
                point.latitude_deg) > 90 or abs(point.longitude_deg) > 180:
            return _refuse(self, "Set home refused: latitude/longitude/altitude out of range")
        self._set_home_point(point)
        self.emit(Severity.INFO, f"Home set to {point.latitude_deg:.7f}, "
                  f"{point.longitude_deg:.7f}, {point.altitude_amsl_m:.1f} m")
        return CommandResult.ok()

    def change_speed(self, speed_m_s: float) -> CommandResult:
        if not _finite(speed_m_s) or not 0 < speed_m_s <= 20:
            return _refuse(self, f"Change speed refused: {speed_m_s!r} m/s outside (0, 20]")
        self.speed_override_m_s = speed_m_s
        self.modes.mission.speed_m_s = speed_m_s
        return CommandResult.ok()

    # -- missions and fences ----
    def set_mission(self, items: Sequence[MissionItem]) -> CommandResult:
        items = list(items)
        why = validate_items(items)
        if why:
            return _refuse(self, f"Mission refused: {why}")
        self._mission = tuple(items)
        if self.modes.mission.current_seq >= len(items):
            self.modes.mission.current_seq = 0
        return CommandResult.ok()

    def set_mission_current(self, seq: int) -> CommandResult:
        if not 0 <= seq < max(1, len(self._mission)):
            return _refuse(self, f"Set current refused: seq {seq} outside the mission")
        if self.modes.mode == FlightMode.AUTO:
            self.modes.mission.start(self.est, self.time_s, seq)
        else:
            self.modes.mission.current_seq = seq
        return CommandResult.ok()

    def mission_start(self, first_seq: int | None = None) -> CommandResult:
        if first_seq is not None:
            result = self.set_mission_current(first_seq)
            if not result.accepted:
                return result
        return self.set_mode(FlightMode.AUTO)

    def set_fence(self, fence: Fence) -> CommandResult:
        why = validate_fence(fence)
        if why:
            return _refuse(self, f"Fence refused: {why}")
        self._fence = fence
        self.fence_geometry = FenceGeometry(fence, self.origin)
        return CommandResult.ok()

    # -- pilot and GCS ----
    def set_sticks(self, sticks: StickInput | None) -> None:
        if sticks is not None and not (_finite(sticks.roll, sticks.pitch, sticks.yaw,
                                               sticks.throttle)):
            self.emit(Severity.WARNING, "Stick input refused: not finite")
            return
        if sticks is not None:
            sticks = StickInput(max(-1.0, min(1.0, sticks.roll)),
                                max(-1.0, min(1.0, sticks.pitch)),
                                max(0.0, min(1.0, sticks.throttle)),
                                max(-1.0, min(1.0, sticks.yaw)))
        self.sticks = sticks

    def gcs_heartbeat(self) -> None:
        self.last_gcs_heartbeat_s = self.time_s

    # -- telemetry ----
    def telemetry(self) -> Telemetry:
        from firmware_sitl.telemetry import snapshot

        return snapshot(self)
