"""Setpoint and stick decoding: type_mask, frames, refusals before the vehicle."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import setpoints as sp
from firmware_sitl.types import FlightMode, GeoPoint, LandedState, Telemetry

pytestmark = pytest.mark.unit
M = mavlink2
HOME = GeoPoint(44.418163, 26.086555, 80.0)


def tel(yaw: float = 0.0, pos: tuple = (1.0, 2.0, -10.0)) -> Telemetry:
    z = 0.0
    return Telemetry(
        time_s=1.0, mode=FlightMode.GUIDED, armed=True, landed_state=LandedState.IN_AIR,
        roll_rad=z, pitch_rad=z, yaw_rad=yaw, rollspeed_rad_s=z, pitchspeed_rad_s=z,
        yawspeed_rad_s=z, position_ned_m=pos, velocity_ned_m_s=(z, z, z),
        global_position=HOME, relative_altitude_m=10.0, home=HOME, gps_fix_type=3,
        gps_satellites=10, gps_position=HOME, gps_eph_m=1.0, gps_epv_m=1.0,
        gps_ground_speed_m_s=z, gps_course_rad=z, battery_voltage_v=12.0,
        battery_current_a=1.0, battery_remaining_pct=90.0, battery_consumed_mah=10.0,
        battery_energy_used_wh=0.1, electrical_power_w=12.0, ground_speed_m_s=z,
        climb_rate_m_s=z, throttle_pct=50.0, motor_pwm_us=(1500,) * 4,
        rotor_speed_rad_s=(500.0,) * 4, prearm_ok=True, sensors_healthy=True,
        mission_current_seq=0, mission_count=0)


def local(mask: int, frame: int = 1, p=(5.0, 6.0, -7.0), v=(1.0, 2.0, 3.0),
          a=(0.1, 0.2, 0.3), yaw=0.5, rate=0.1):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *p, *v, *a,
                                                           yaw, rate)


def test_type_mask_selects_parts() -> None:
    full = sp.local_target(local(0), tel())
    assert full.position_ned_m == (5.0, 6.0, -7.0) and full.velocity_ned_m_s == (1.0, 2.0, 3.0)
    assert full.acceleration_ned_m_s2 == pytest.approx((0.1, 0.2, 0.3))
    assert full.yaw_rad == 0.5 and full.yaw_rate_rad_s == pytest.approx(0.1)
    pos_only = sp.local_target(local(0x0DF8), tel())
    assert pos_only.velocity_ned_m_s is None and pos_only.acceleration_ned_m_s2 is None
    assert pos_only.yaw_rad is None and pos_only.yaw_rate_rad_s is None  # 0x0C00 set too
    vel_only = sp.local_target(local(0x0DC7), tel())
    assert vel_only.position_ned_m is None and vel_only.velocity_ned_m_s == (1.0, 2.0, 3.0)
    with pytest.raises(sp.SetpointError, match="ignores"):
        sp.local_target(local(0x1FF), tel())
    with pytest.raises(sp.SetpointError, match="force"):
        sp.local_target(local(0x200), tel())


def test_offset_and_body_frames() -> None:
    here = tel(yaw=math.pi / 2, pos=(1.0, 2.0, -10.0))
    off = sp.local_target(local(0x0DF8, frame=7, p=(1.0, 0.0, 0.0)), here)
    assert off.position_ned_m == pytest.approx((2.0, 2.0, -10.0))
    body = sp.local_target(local(0x0DC7, frame=8, v=(1.0, 0.0, 0.0)), here)
    assert body.velocity_ned_m_s == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)  # forward = east
    with pytest.raises(sp.SetpointError, match="frame"):
        sp.local_target(local(0, frame=12), here)


@pytest.mark.parametrize("bad", [
    {"p": (math.nan, 0.0, 0.0)}, {"v": (0.0, math.inf, 0.0)}, {"a": (0.0, 0.0, -math.inf)},
    {"p": (1e6, 0.0, 0.0)}, {"v": (100.0, 0.0, 0.0)}, {"yaw": math.nan}, {"rate": 50.0}])
def test_non_finite_or_out_of_range_refused(bad: dict) -> None:
    with pytest.raises(sp.SetpointError):
        sp.local_target(local(0, **bad), tel())


def test_global_target_relative_and_amsl() -> None:
    lat = HOME.latitude_deg + 10 / 111_320
    msg = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, 0x0DF8, round(lat * 1e7), round(HOME.longitude_deg * 1e7), 15.0,
        0, 0, 0, 0, 0, 0, 0, 0)
    rel = sp.global_target(msg, tel())
    assert rel.position_ned_m == pytest.approx((10.0, 0.0, -15.0), abs=0.05)
    msg.coordinate_frame = 5
    msg.alt = 95.0
    amsl = sp.global_target(msg, tel())
    assert amsl.position_ned_m[2] == pytest.approx(-15.0)
    msg.lat_int = 10**9  # 100 degrees
    with pytest.raises(sp.SetpointError, match="out of range"):
        sp.global_target(msg, tel())


def test_sticks() -> None:
    rc = M.MAVLink_rc_channels_override_message(1, 1, 2000, 1000, 1500, 1250, *([0] * 14))
    s = sp.sticks_from_rc_override(rc)
    assert (s.roll, s.pitch, s.throttle, s.yaw) == (1.0, 1.0, 0.5, -0.5)  # ch2 low = forward
    released = M.MAVLink_rc_channels_override_message(1, 1, *([0] * 18))
    assert sp.sticks_from_rc_override(released) is None
    with pytest.raises(sp.SetpointError):
        sp.sticks_from_rc_override(
            M.MAVLink_rc_channels_override_message(1, 1, 3000, *([1500] * 17)))
    mc = M.MAVLink_manual_control_message(1, 500, -1000, 500, 0, 0)
    s = sp.sticks_from_manual_control(mc)
    assert (s.pitch, s.roll, s.throttle, s.yaw) == (0.5, -1.0, 0.5, 0.0)
    with pytest.raises(sp.SetpointError):
        sp.sticks_from_manual_control(M.MAVLink_manual_control_message(1, 32767, 0, 0, 0, 0))
