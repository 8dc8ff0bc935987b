"""Telemetry frames packed with struct are the frames pymavlink would send, fields in place."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import rates as R
from firmware_sitl.mavlink.framing import frame
from firmware_sitl.mavlink.telemetry import ENCODERS, VehicleFacts
from firmware_sitl.types import FlightMode, GeoPoint, LandedState, Telemetry

pytestmark = pytest.mark.unit
M = mavlink2
KEY = bytes(range(32))


def snapshot() -> Telemetry:
    return Telemetry(
        time_s=123.456, mode=FlightMode.GUIDED, armed=True, landed_state=LandedState.IN_AIR,
        roll_rad=0.01, pitch_rad=-0.02, yaw_rad=1.5, rollspeed_rad_s=0.1,
        pitchspeed_rad_s=-0.2, yawspeed_rad_s=0.3, position_ned_m=(1.0, 2.0, -10.0),
        velocity_ned_m_s=(0.5, -0.25, -1.0),
        global_position=GeoPoint(44.4181631, 26.0865552, 90.0), relative_altitude_m=10.0,
        home=GeoPoint(44.418163, 26.086555, 80.0), gps_fix_type=3, gps_satellites=14,
        gps_position=GeoPoint(44.41817, 26.08656, 90.5), gps_eph_m=0.9, gps_epv_m=1.35,
        gps_ground_speed_m_s=0.56, gps_course_rad=5.8, battery_voltage_v=15.9,
        battery_current_a=12.3, battery_remaining_pct=87.0, battery_consumed_mah=321.0,
        battery_energy_used_wh=4.5, electrical_power_w=195.0, ground_speed_m_s=0.56,
        climb_rate_m_s=1.0, throttle_pct=47.0, motor_pwm_us=(1401, 1402, 1403, 1404),
        rotor_speed_rad_s=(500.0, 501.0, 502.0, 503.0), prearm_ok=False, sensors_healthy=True,
        mission_current_seq=2, mission_count=5, rc_channels_us=(1100, 1200, 1300),
    )


def sender(signed: bool) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    if signed:
        mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
        mav.signing.link_id, mav.signing.timestamp = 3, 555_000_000
    mav.seq = 42
    return mav


@pytest.mark.parametrize("signed", [False, True])
@pytest.mark.parametrize("msg_id", sorted(ENCODERS))
def test_frame_is_what_pymavlink_packs(msg_id: int, signed: bool) -> None:
    packed = ENCODERS[msg_id](snapshot(), VehicleFacts(7, True, 2, 0xEC050007))
    ours = frame(sender(signed), packed.msg_id, packed.crc_extra, packed.payload)
    parser = mavlink2.MAVLink(None)
    if signed:
        parser.signing.secret_key = KEY
    msg = parser.parse_char(ours)
    assert msg is not None and msg.get_type() == packed.get_type()
    assert msg.get_seq() == 42 and msg.get_srcSystem() == 7
    assert bytes(msg.get_msgbuf()) == ours
    # pymavlink repacking the decoded message with the same sender state: the same bytes
    mav = sender(signed)
    assert msg.pack(mav) == ours
    if signed:
        assert parser.signing.sig_count == 1 and mav.signing.timestamp == 555_000_001


def decode(msg_id: int) -> mavlink2.MAVLink_message:
    packed = ENCODERS[msg_id](snapshot(), VehicleFacts(7, True, 2, 0xEC050007))
    return mavlink2.MAVLink(None).parse_char(
        frame(sender(False), packed.msg_id, packed.crc_extra, packed.payload))


def test_fields_land_where_the_constructors_put_them() -> None:
    hb = decode(R.HEARTBEAT)
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.mavlink_version) == (
        M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, int(FlightMode.GUIDED), 3)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE
    ss = decode(R.SYS_STATUS)
    assert (ss.load, ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (
        200, 15900, 1230, 87)
    gps = decode(R.GPS_RAW_INT)
    assert (gps.fix_type, gps.satellites_visible, gps.lat, gps.eph, gps.h_acc, gps.vel_acc) == (
        3, 14, 444181700, 90, 900, 200)
    hud = decode(R.VFR_HUD)
    assert (hud.heading, hud.throttle, hud.alt, hud.climb) == (86, 47, 90.0, 1.0)
    bat = decode(R.BATTERY_STATUS)
    assert bat.voltages[:2] == [15900, 65535] and bat.current_battery == 1230
    assert (bat.current_consumed, bat.energy_consumed, bat.battery_remaining, bat.temperature) == (
        321, 162, 87, 32767)
    assert bat.battery_function == M.MAV_BATTERY_FUNCTION_ALL
    assert bat.type == M.MAV_BATTERY_TYPE_LIPO
    rc = decode(R.RC_CHANNELS)
    assert (rc.chancount, rc.chan1_raw, rc.chan3_raw, rc.chan4_raw, rc.rssi) == (
        3, 1100, 1300, 65535, 255)
    servo = decode(R.SERVO_OUTPUT_RAW)
    assert (servo.port, servo.servo1_raw, servo.servo4_raw, servo.servo5_raw) == (0, 1401, 1404, 0)
    mc = decode(R.MISSION_CURRENT)
    assert (mc.seq, mc.total, mc.mission_state) == (2, 4, 2)
    home = decode(R.HOME_POSITION)
    assert (home.latitude, home.altitude, home.q, home.time_usec) == (
        444181630, 80000, [1.0, 0.0, 0.0, 0.0], 123456000)
    av = decode(R.AUTOPILOT_VERSION)
    assert (av.uid, av.vendor_id, av.product_id, bytes(av.flight_custom_version)) == (
        0xEC050007, 0x1209, 0x5740, b"ecoswarm")
    assert av.flight_sw_version >> 24 == 4
    gpi = decode(R.GLOBAL_POSITION_INT)
    assert (gpi.relative_alt, gpi.vx, gpi.vz, gpi.hdg) == (10000, 50, -100, 8594)
