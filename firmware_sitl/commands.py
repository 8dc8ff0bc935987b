"""The vehicle's command surface: every command is checked and answers why it refuses.

Bad input (NaN, inf, out of range) is refused here, before anything reaches the modes, the
controller or the motors. ``VehicleCommands`` is composed by the ``Vehicle``
(``vehicle.commands``) and given it as a ``CommandTarget``: the state the commands check and the
few changes they make (arm and disarm the motors, store a mission or fence, set home, the
GUIDED speed and the pilot's sticks). This module does not import the vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import Estimator, NavEstimate
from firmware_sitl.failsafe import FailsafeLatch
from firmware_sitl.fence import validate_fence
from firmware_sitl.mission import NAV_TAKEOFF, validate_items
from firmware_sitl.modes import FlightModes
from firmware_sitl.params import ParameterStore
from firmware_sitl.power import Battery
from firmware_sitl.sensors import GpsFix
from firmware_sitl.types import (
    CommandResult,
    Fence,
    FlightMode,
    GeoPoint,
    GuidedTarget,
    MissionItem,
    Severity,
    StickInput,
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


@runtime_checkable
class CommandTarget(Protocol):
    """What the commands read and change of the vehicle (``Vehicle`` satisfies it)."""

    time_s: float
    est: NavEstimate
    estimator: Estimator  # have_position: a GPS position has been fused
    last_gps: GpsFix | None
    origin: GeoPoint
    home: GeoPoint | None
    battery: Battery
    params: ParameterStore
    latch: FailsafeLatch
    modes: FlightModes
    armed: bool  # read only here: arm_motors / disarm_motors change it
    landed: bool
    # set by the commands
    takeoff_in_progress: bool
    speed_override_m_s: float | None
    sticks: StickInput | None
    last_gcs_heartbeat_s: float | None

    def arm_motors(self) -> None: ...

    def disarm_motors(self, reason: str) -> None: ...

    def set_home_point(self, point: GeoPoint) -> None: ...

    def store_mission(self, items: tuple[MissionItem, ...]) -> None: ...

    def store_fence(self, fence: Fence) -> None: ...

    def mission(self) -> tuple[MissionItem, ...]: ...

    def home_ned(self) -> tuple[float, float, float]: ...

    def geodetic_to_ned(self, lat: float, lon: float, alt_amsl: float) -> tuple[float, ...]: ...

    def ned_to_geodetic(self, ned: tuple[float, float, float]) -> GeoPoint: ...

    def emit(self, severity: Severity, text: str) -> None: ...


class VehicleCommands:
    """Arming, modes, GUIDED targets, missions, fences, sticks: checked, then applied to ``v``."""

    def __init__(self, v: CommandTarget) -> None:
        self.v = v

    def _refuse(self, text: str) -> CommandResult:
        self.v.emit(Severity.WARNING, text)
        return CommandResult.refused(text)

    # -- arming ----
    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm now, or None (ArduCopter-style pre-arm checks)."""
        v = self.v
        fix = v.last_gps
        if fix is None or fix.fix_type < 3 or not v.estimator.have_position:
            return "PreArm: GPS: no 3D fix"
        if v.home is None:
            return "PreArm: home position not set"
        v_rest = v.battery.resting_voltage_v()
        if v_rest < v.params["BATT_ARM_VOLT"]:
            return f"PreArm: battery {v_rest:.2f} V below BATT_ARM_VOLT " \
                   f"{v.params['BATT_ARM_VOLT']:g} V"
        if v.latch.battery_low or v.latch.battery_critical:
            return "PreArm: battery failsafe active"
        if not v.landed:
            return "PreArm: vehicle is not landed"
        return None

    def arm(self, force: bool = False) -> CommandResult:
        v, modes = self.v, self.v.modes
        if v.armed:
            return CommandResult.ok("already armed")
        if not force:
            if modes.mode not in ARMABLE:
                return self._refuse(f"Arm: mode {modes.mode.name} is not armable")
            why = self.prearm_failure() if v.params["ARMING_CHECK"] else None
            if why:
                return self._refuse(why)
        v.arm_motors()
        if v.last_gps is not None and v.last_gps.fix_type >= 3:
            v.set_home_point(v.ned_to_geodetic(v.est.position_ned_m))
        modes.enter(modes.mode, v.est, v.time_s)
        v.emit(Severity.INFO, "Arming motors" + (" (forced)" if force else ""))
        return CommandResult.ok()

    def disarm(self, force: bool = False) -> CommandResult:
        v = self.v
        if not v.armed:
            return CommandResult.ok("already disarmed")
        if not v.landed and not force:
            return self._refuse("Disarm refused: vehicle is flying (force to override)")
        v.disarm_motors("Disarming motors" + (" (forced)" if force else ""))
        return CommandResult.ok()

    # -- modes ----
    def set_mode(self, mode: FlightMode | int) -> CommandResult:
        v, modes = self.v, self.v.modes
        try:
            mode = FlightMode(int(mode))
        except (ValueError, TypeError):
            return self._refuse(f"Mode change refused: unknown mode {mode!r}")
        if mode in NEEDS_POSITION and not v.estimator.have_position:
            return self._refuse(f"Mode change to {mode.name} refused: no GPS position")
        if mode == FlightMode.AUTO:
            items = v.mission()
            if len(items) < 2:
                return self._refuse("Mode change to AUTO refused: no mission loaded")
            seq = modes.mission.current_seq
            first = items[seq] if 1 <= seq < len(items) else items[1]
            if v.landed and v.armed and first.command != NAV_TAKEOFF:
                return self._refuse("Mode change to AUTO refused: landed and the current "
                                    "item is not a takeoff")
        if mode != modes.mode:
            v.emit(Severity.INFO, f"Mode {mode.name}")
        modes.enter(mode, v.est, v.time_s)
        v.takeoff_in_progress = False
        return CommandResult.ok()

    def land(self) -> CommandResult:
        return self.set_mode(FlightMode.LAND)

    def return_to_launch(self) -> CommandResult:
        return self.set_mode(FlightMode.RTL)

    # -- guided ----
    def takeoff(self, altitude_rel_m: float) -> CommandResult:
        v, modes = self.v, self.v.modes
        if not _finite(altitude_rel_m) or not 0.5 <= altitude_rel_m <= v.params[
                "TKOFF_ALT_MAX"]:
            return self._refuse(f"Takeoff refused: altitude {altitude_rel_m!r} m outside "
                                f"[0.5, {v.params['TKOFF_ALT_MAX']:g}] m")
        if modes.mode != FlightMode.GUIDED:
            return self._refuse(f"Takeoff refused: mode is {modes.mode.name}, needs GUIDED")
        if not v.armed:
            return self._refuse("Takeoff refused: not armed")
        if not v.landed:
            return self._refuse("Takeoff refused: already flying")
        p = v.est.position_ned_m
        modes.fly_to((p[0], p[1], v.home_ned()[2] - altitude_rel_m), v.est, v.time_s)
        v.takeoff_in_progress = True
        v.emit(Severity.INFO, f"Takeoff to {altitude_rel_m:.1f} m")
        return CommandResult.ok()

    def set_guided_target(self, t: GuidedTarget) -> CommandResult:
        v, modes = self.v, self.v.modes
        if modes.mode != FlightMode.GUIDED:
            return CommandResult.refused(f"setpoint ignored: mode is {modes.mode.name}")
        parts = [("position", t.position_ned_m, MAX_LOCAL_M),
                 ("velocity", t.velocity_ned_m_s, MAX_SPEED_M_S),
                 ("acceleration", t.acceleration_ned_m_s2, MAX_ACCEL_M_S2)]
        for name, vec, bound in parts:
            if vec is not None and (len(vec) != 3 or not _finite(*vec)
                                    or max(abs(c) for c in vec) > bound):
                return self._refuse(f"Setpoint refused: {name} {vec!r} not finite or beyond "
                                    f"{bound:g}")
        if t.yaw_rad is not None and not _finite(t.yaw_rad):
            return self._refuse(f"Setpoint refused: yaw {t.yaw_rad!r} not finite")
        if t.yaw_rate_rad_s is not None and (not _finite(t.yaw_rate_rad_s)
                                             or abs(t.yaw_rate_rad_s) > MAX_YAW_RATE_RAD_S):
            return self._refuse(f"Setpoint refused: yaw rate {t.yaw_rate_rad_s!r}")
        if t.position_ned_m is None and t.velocity_ned_m_s is None:
            return self._refuse("Setpoint refused: neither position nor velocity given")
        est, now = v.est, v.time_s
        if v.landed and not v.armed:
            return self._refuse("Setpoint refused: not armed")
        yaw = t.yaw_rad if t.yaw_rad is not None else modes.goal_yaw(est)
        if t.position_ned_m is not None and t.velocity_ned_m_s is None:
            modes.fly_to(tuple(t.position_ned_m), est, now, yaw)
        else:
            target = PositionTarget(
                tuple(t.position_ned_m) if t.position_ned_m else est.position_ned_m,
                tuple(t.velocity_ned_m_s), tuple(t.acceleration_ned_m_s2 or (0.0, 0.0, 0.0)),
                yaw, t.yaw_rate_rad_s or 0.0)
            modes.stream(target, t.position_ned_m is None, est, now)
        return CommandResult.ok()

    def reposition(self, latitude_deg: float, longitude_deg: float, altitude_rel_m: float,
                   speed_m_s: float | None = None) -> CommandResult:
        v = self.v
        if not _finite(latitude_deg, longitude_deg, altitude_rel_m) or abs(latitude_deg) > 90 \
                or abs(longitude_deg) > 180 or not -100 <= altitude_rel_m <= 10000:
            return self._refuse("Reposition refused: latitude/longitude/altitude out of range")
        if speed_m_s is not None and (not _finite(speed_m_s) or not 0 < speed_m_s <= 20):
            return self._refuse(f"Reposition refused: speed {speed_m_s!r} m/s")
        if not v.armed or v.landed:
            return self._refuse("Reposition refused: not flying")
        n, e, _ = v.geodetic_to_ned(latitude_deg, longitude_deg, 0.0)
        if math.hypot(n, e) > MAX_LOCAL_M:
            return self._refuse("Reposition refused: target more than 20 km away")
        if v.modes.mode != FlightMode.GUIDED:
            result = self.set_mode(FlightMode.GUIDED)
            if not result.accepted:
                return result
        if speed_m_s:
            v.speed_override_m_s = speed_m_s
        v.modes.fly_to((n, e, v.home_ned()[2] - altitude_rel_m), v.est, v.time_s)
        return CommandResult.ok()

    def set_home(self, point: GeoPoint | None) -> CommandResult:
        v = self.v
        if point is None:
            if not v.estimator.have_position:
                return self._refuse("Set home refused: no GPS position")
            point = v.ned_to_geodetic(v.est.position_ned_m)
        elif not _finite(point.latitude_deg, point.longitude_deg, point.altitude_amsl_m) or abs(
                point.latitude_deg) > 90 or abs(point.longitude_deg) > 180:
            return self._refuse("Set home refused: latitude/longitude/altitude out of range")
        v.set_home_point(point)
        v.emit(Severity.INFO, f"Home set to {point.latitude_deg:.7f}, "
               f"{point.longitude_deg:.7f}, {point.altitude_amsl_m:.1f} m")
        return CommandResult.ok()

    def change_speed(self, speed_m_s: float) -> CommandResult:
        if not _finite(speed_m_s) or not 0 < speed_m_s <= 20:
            return self._refuse(f"Change speed refused: {speed_m_s!r} m/s outside (0, 20]")
        self.v.speed_override_m_s = speed_m_s
        self.v.modes.mission.speed_m_s = speed_m_s
        return CommandResult.ok()

    # -- missions and fences ----
    def set_mission(self, items: Sequence[MissionItem]) -> CommandResult:
        items = list(items)
        why = validate_items(items)
        if why:
            return self._refuse(f"Mission refused: {why}")
        self.v.store_mission(tuple(items))
        runner = self.v.modes.mission
        if runner.current_seq >= len(items):
            runner.current_seq = 0
        return CommandResult.ok()

    def set_mission_current(self, seq: int) -> CommandResult:
        v = self.v
        if not 0 <= seq < max(1, len(v.mission())):
            return self._refuse(f"Set current refused: seq {seq} outside the mission")
        if v.modes.mode == FlightMode.AUTO:
            v.modes.mission.start(v.est, v.time_s, seq)
        else:
            v.modes.mission.current_seq = seq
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
            return self._refuse(f"Fence refused: {why}")
        self.v.store_fence(fence)
        return CommandResult.ok()

    # -- pilot and GCS ----
    def set_sticks(self, sticks: StickInput | None) -> None:
        if sticks is not None and not (_finite(sticks.roll, sticks.pitch, sticks.yaw,
                                               sticks.throttle)):
            self.v.emit(Severity.WARNING, "Stick input refused: not finite")
            return
        if sticks is not None:
            sticks = StickInput(max(-1.0, min(1.0, sticks.roll)),
                                max(-1.0, min(1.0, sticks.pitch)),
                                max(0.0, min(1.0, sticks.throttle)),
                                max(-1.0, min(1.0, sticks.yaw)))
        self.v.sticks = sticks

    def gcs_heartbeat(self) -> None:
        self.v.last_gcs_heartbeat_s = self.v.time_s
