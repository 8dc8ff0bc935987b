"""The vehicle's telemetry snapshot (built at telemetry rates, never per step).

``snapshot`` reads a ``TelemetrySource`` (the ``Vehicle`` is one), so this module does not
import the vehicle: ``vehicle`` -> ``telemetry`` -> ``modes``, one way.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from firmware_sitl import motors
from firmware_sitl.airframe import Airframe
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.modes import FlightModes
from firmware_sitl.motors import RotorConstants
from firmware_sitl.power import Battery
from firmware_sitl.sensors import GpsFix
from firmware_sitl.types import GeoPoint, LandedState, MissionItem, Telemetry

NO_FIX = GeoPoint(0.0, 0.0, 0.0)


@runtime_checkable
class TelemetrySource(Protocol):
    """What a snapshot reads of the vehicle (``Vehicle`` satisfies it)."""

    time_s: float
    est: NavEstimate
    home: GeoPoint | None
    last_gps: GpsFix | None
    battery: Battery
    airframe: Airframe
    rotors: RotorConstants
    modes: FlightModes
    armed: bool
    landed_state: LandedState
    thrust_cmd_n: float
    rotor_speeds: tuple[float, float, float, float]

    def ned_to_geodetic(self, ned: tuple[float, float, float]) -> GeoPoint: ...

    def home_ned(self) -> tuple[float, float, float]: ...

    def mission(self) -> tuple[MissionItem, ...]: ...


def snapshot(v: TelemetrySource, prearm_ok: bool) -> Telemetry:
    """The telemetry of ``v`` now; ``prearm_ok``: the pre-arm checks pass
    (``VehicleCommands.prearm_failure`` is None)."""
    est = v.est
    pos, vel = est.position_ned_m, est.velocity_ned_m_s
    glob = v.ned_to_geodetic(pos)
    home = v.home
    fix = v.last_gps
    bat = v.battery.state
    hover = v.airframe.weight_n
    rc, pwm = v.rotors, motors.pwm_us
    gs = math.hypot(vel[0], vel[1])
    return Telemetry(
        time_s=v.time_s,
        mode=v.modes.mode,
        armed=v.armed,
        landed_state=v.landed_state,
        roll_rad=est.roll_rad,
        pitch_rad=est.pitch_rad,
        yaw_rad=est.yaw_rad,
        rollspeed_rad_s=est.rates_frd_rad_s[0],
        pitchspeed_rad_s=est.rates_frd_rad_s[1],
        yawspeed_rad_s=est.rates_frd_rad_s[2],
        position_ned_m=pos,
        velocity_ned_m_s=vel,
        global_position=glob,
        relative_altitude_m=v.home_ned()[2] - pos[2],
        home=home,
        gps_fix_type=fix.fix_type if fix else 0,
        gps_satellites=fix.satellites if fix else 0,
        gps_position=v.ned_to_geodetic(fix.position_ned_m) if fix and fix.fix_type >= 3
        else NO_FIX,
        gps_eph_m=fix.eph_m if fix else 99.99,
        gps_epv_m=fix.epv_m if fix else 99.99,
        gps_ground_speed_m_s=math.hypot(*fix.velocity_ned_m_s[:2]) if fix else 0.0,
        gps_course_rad=math.atan2(fix.velocity_ned_m_s[1], fix.velocity_ned_m_s[0]) % math.tau
        if fix else 0.0,
        battery_voltage_v=bat.voltage_v,
        battery_current_a=bat.current_a,
        battery_remaining_pct=bat.remaining_pct(v.battery.capacity_mah),
        battery_consumed_mah=bat.consumed_mah,
        battery_energy_used_wh=bat.energy_used_wh,
        electrical_power_w=bat.voltage_v * bat.current_a,
        ground_speed_m_s=gs,
        climb_rate_m_s=-vel[2],
        throttle_pct=min(100.0, 100.0 * v.thrust_cmd_n / (2.0 * hover)) if v.armed else 0.0,
        motor_pwm_us=tuple([pwm(w, rc) for w in v.rotor_speeds] if v.armed
                           else [1000] * len(v.rotor_speeds)),
        rotor_speed_rad_s=v.rotor_speeds,
        prearm_ok=prearm_ok,
        sensors_healthy=fix is not None and fix.fix_type >= 3,
        mission_current_seq=v.modes.mission.current_seq,
        mission_count=len(v.mission()),
    )
