"""Flight modes, RTH (thesis 5.3.2), arming checks and failsafes of the SITL vehicle."""

from __future__ import annotations

import math

import pytest

from firmware_sitl.track import hover_vehicle
from firmware_sitl.types import (
    Fence,
    FenceCircle,
    FlightMode,
    GuidedTarget,
    LandedState,
    MissionItem,
    StatusText,
    StickInput,
)
from firmware_sitl.vehicle import Vehicle, VehicleConfig

pytestmark = pytest.mark.unit


def texts(v: Vehicle) -> list[str]:
    return [e.text for e in v.drain_events() if isinstance(e, StatusText)]


def fly_until(v: Vehicle, predicate, timeout_s: float, every_s: float = 0.1) -> bool:
    n = int(every_s / v.STEP_S)
    for _ in range(int(timeout_s / every_s)):
        v.step(n)
        if predicate():
            return True
    return False


def horizontal_m(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_rth_climbs_20_m_flies_home_lands_and_disarms_with_noise():
    v = hover_vehicle(VehicleConfig(noise=True, seed=11), altitude_m=5.0, settle_s=2.0)
    home = v.home_ned()
    assert v.commands.set_guided_target(GuidedTarget(position_ned_m=(30.0, -20.0, home[2] - 5.0)))
    assert fly_until(v, lambda: horizontal_m(v.est.position_ned_m, (30, -20)) < 1.0, 40)
    v.drain_events()
    assert v.commands.return_to_launch().accepted
    peak_up = 0.0
    for _ in range(1200):  # up to 120 s
        v.step(25)
        peak_up = max(peak_up, home[2] - v.true_position_ned_m[2])
        if not v.armed:
            break
    said = " | ".join(texts(v))
    assert not v.armed and v.landed, said
    assert peak_up == pytest.approx(20.0, abs=1.5)  # take-off altitude + 20 m
    assert "flying home" in said and "over home, landing" in said and "Landed: disarming" in said
    # within 2 m of home: truly (of the take-off point, the NED origin), and as reported (of
    # the home the vehicle recorded from GPS at arming)
    assert horizontal_m(v.true_position_ned_m, (0.0, 0.0)) < 2.0
    assert horizontal_m(v.est.position_ned_m, home) < 2.0


def test_arming_checks_say_why():
    v = Vehicle(VehicleConfig(noise=False))
    v.params.set("SIM_GPS_DISABLE", 1)
    v.step(750)
    v.commands.set_mode(FlightMode.STABILIZE)
    r = v.commands.arm()
    assert not r.accepted and "GPS" in r.reason
    v.params.set("SIM_GPS_DISABLE", 0)
    v.params.set("BATT_ARM_VOLT", 13.0)
    v.step(250)
    r = v.commands.arm()
    assert not r.accepted and "battery" in r.reason
    v.params.set("BATT_ARM_VOLT", 11.0)
    assert v.commands.set_mode(FlightMode.RTL).accepted
    r = v.commands.arm()
    assert not r.accepted and "not armable" in r.reason
    assert v.commands.set_mode(FlightMode.GUIDED).accepted and v.commands.arm().accepted
    assert v.commands.takeoff(5).accepted
    v.step(2000)
    assert not v.commands.disarm().accepted  # flying
    assert v.commands.disarm(force=True).accepted
    v.step(10)
    r = v.commands.arm()
    assert not r.accepted and "not landed" in r.reason


def test_gcs_heartbeat_loss_triggers_rtl_only_after_a_gcs_was_seen():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=5.0, settle_s=1.0)
    v.step(int(10 / v.STEP_S))  # no GCS ever: no failsafe
    assert v.modes.mode == FlightMode.GUIDED
    v.commands.gcs_heartbeat()
    v.drain_events()
    v.step(int(4.9 / v.STEP_S))
    assert v.modes.mode == FlightMode.GUIDED
    v.step(int(0.3 / v.STEP_S))
    assert v.modes.mode == FlightMode.RTL
    assert any("GCS heartbeat lost" in t and "RTL" in t for t in texts(v))


def test_stale_guided_stream_falls_back_to_loiter():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=5.0, settle_s=1.0)
    assert v.commands.set_guided_target(GuidedTarget(velocity_ned_m_s=(1.0, 0.0, 0.0))).accepted
    v.drain_events()
    v.step(int(2.9 / v.STEP_S))
    assert v.modes.mode == FlightMode.GUIDED
    v.step(int(0.3 / v.STEP_S))
    assert v.modes.mode == FlightMode.LOITER
    assert any("stale" in t and "LOITER" in t for t in texts(v))
    # a position target alone does not go stale
    v.commands.set_mode(FlightMode.GUIDED)
    v.commands.set_guided_target(GuidedTarget(position_ned_m=(0.0, 0.0, -5.0)))
    v.step(int(5 / v.STEP_S))
    assert v.modes.mode == FlightMode.GUIDED


def _stream_north(v: Vehicle, speed_m_s: float, cruise_s: float, rate_hz: float = 25.0,
                  accel_m_s2: float = 2.0) -> tuple[float, float, float]:
    """Stream a straight trajectory north (rest, ramp at ``accel_m_s2``, cruise): position +
    velocity + acceleration setpoints at ``rate_hz``, as the companion does; returns the last
    setpoint's position."""
    p0, t_ramp, t = v.est.position_ned_m, speed_m_s / accel_m_s2, 0.0
    n_steps = round(1.0 / rate_hz / v.STEP_S)
    while t < t_ramp + cruise_s:
        tr = min(t, t_ramp)
        s = 0.5 * accel_m_s2 * tr * tr + speed_m_s * (t - tr)
        sd, sdd = (accel_m_s2 * t, accel_m_s2) if t < t_ramp else (speed_m_s, 0.0)
        point = (p0[0] + s, p0[1], p0[2])
        assert v.commands.set_guided_target(GuidedTarget(point, (sd, 0.0, 0.0),
                                                         (sdd, 0.0, 0.0), 0.0)).accepted
        v.step(n_steps)
        t += n_steps * v.STEP_S
    return point


def test_stale_trajectory_stream_brakes_along_its_velocity_and_holds_where_it_stopped():
    """A companion that dies at 8 m/s: GUID_CARRY_ON s flown on, then a stop along the
    velocity within WPNAV_ACCEL and PSC_JERK_XY, no fly-back; LOITER at GUID_TIMEOUT holds the
    stop point."""
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=10.0, settle_s=1.0)
    carry, accel, jerk = (v.params[n] for n in ("GUID_CARRY_ON", "WPNAV_ACCEL", "PSC_JERK_XY"))
    assert (carry, accel, jerk) == pytest.approx((0.3, 2.5, 5.0))
    _stream_north(v, 8.0, 4.0)
    north0, speed0 = v.true_position_ned_m[0], v.true_velocity_ned_m_s[0]
    alt0 = v.true_position_ned_m[2]
    v.drain_events()
    norths, speeds, modes = [], [], []
    for _ in range(int(12.0 / 0.02)):
        v.step(5)
        norths.append(v.true_position_ned_m[0])
        speeds.append(v.true_velocity_ned_m_s[0])
        modes.append(v.modes.mode)
    i_peak = max(range(len(norths)), key=norths.__getitem__)
    stop_m = norths[i_peak] - north0
    bound_m = speed0 ** 2 / (2 * accel) + speed0 * accel / (2 * jerk) + carry * speed0
    assert bound_m - 1.0 < stop_m < bound_m + 0.5, (stop_m, bound_m)  # braked, not stopped hard
    # no fly-back: afterwards within a few cm of the stop point, and still there in LOITER
    assert norths[i_peak] - min(norths[i_peak:]) < 0.2
    assert max(norths[-250:]) - min(norths[-250:]) < 0.1
    assert abs(v.true_position_ned_m[2] - alt0) < 0.5
    # carried on at speed first, then decelerated within WPNAV_ACCEL (+ the loop's own lag)
    k = int(carry / 0.02)
    assert min(speeds[:k]) > speed0 - 0.3
    decel = max((speeds[i - 5] - speeds[i]) / 0.1 for i in range(k + 5, i_peak))
    assert accel * 0.8 < decel < accel * 1.2, decel
    assert modes[int(2.5 / 0.02)] == FlightMode.GUIDED and modes[-1] == FlightMode.LOITER
    assert any("stale" in t and "LOITER" in t for t in texts(v))


def test_a_stall_shorter_than_the_carry_on_keeps_the_speed_and_a_resumed_stream_is_flown():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=10.0, settle_s=1.0)
    _stream_north(v, 6.0, 2.0)
    v.step(int(0.2 / v.STEP_S))  # a 0.2 s stall: flown on along the last setpoint
    assert v.true_velocity_ned_m_s[0] == pytest.approx(6.0, abs=0.2)
    v.step(int(1.0 / v.STEP_S))  # stale: braking
    slowed = v.true_velocity_ned_m_s[0]
    assert slowed < 4.5
    point = _stream_north(v, 3.0, 3.0)  # the stream comes back: followed again, GUIDED
    assert v.modes.mode == FlightMode.GUIDED
    assert abs(v.true_position_ned_m[0] - point[0]) < 0.5
    assert v.true_velocity_ned_m_s[0] == pytest.approx(3.0, abs=0.3)


def test_battery_low_rtl_then_critical_land():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=5.0, settle_s=1.0)
    used = v.battery.state.consumed_mah
    v.params.set("BATT_LOW_MAH", int(3000 - used - 20))
    v.params.set("BATT_CRT_MAH", int(3000 - used - 60))
    v.drain_events()
    assert fly_until(v, lambda: v.modes.mode == FlightMode.RTL, 20)
    assert fly_until(v, lambda: v.modes.mode == FlightMode.LAND, 30)
    said = texts(v)
    assert any("battery low" in t and "RTL" in t for t in said)
    assert any("battery critical" in t and "LAND" in t for t in said)
    assert fly_until(v, lambda: not v.armed, 60)


@pytest.mark.parametrize("breach", ["ceiling", "radius", "exclusion"])
def test_geofence_breach_triggers_rtl(breach):
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=5.0, settle_s=1.0)
    target = (0.0, 0.0, -5.0)
    if breach == "ceiling":
        v.params.set("FENCE_ALT_MAX", 12.0)
        target = (0.0, 0.0, -16.0)
    elif breach == "radius":
        v.params.set("FENCE_RADIUS", 40.0)
        target = (50.0, 0.0, -5.0)
    else:
        o = v.ned_to_geodetic((20.0, 0.0, 0.0))
        v.commands.set_fence(Fence(exclusion_circles=(FenceCircle(o.latitude_deg, o.longitude_deg,
                                                         5.0),)))
        target = (40.0, 0.0, -5.0)
    v.drain_events()
    v.commands.set_guided_target(GuidedTarget(position_ned_m=target))
    assert fly_until(v, lambda: v.modes.mode == FlightMode.RTL, 40), texts(v)
    assert any("Fence breach" in t for t in texts(v))
    top = 0.0
    for _ in range(1200):
        v.step(25)
        top = max(top, -v.true_position_ned_m[2])
        if not v.armed:
            break
    assert not v.armed and v.landed
    if breach == "ceiling":
        assert top < 16.5  # RTL did not climb through the 12 m ceiling (it was at 16 m)


def test_bad_setpoints_and_commands_are_refused_and_never_reach_the_motors():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=5.0, settle_s=1.0)
    before = v.est.position_ned_m
    v.drain_events()
    bad = [
        GuidedTarget(position_ned_m=(math.nan, 0.0, -5.0)),
        GuidedTarget(velocity_ned_m_s=(math.inf, 0.0, 0.0)),
        GuidedTarget(position_ned_m=(0.0, 0.0, -5.0), yaw_rad=math.nan),
        GuidedTarget(velocity_ned_m_s=(500.0, 0.0, 0.0)),
        GuidedTarget(position_ned_m=(1e9, 0.0, 0.0)),
        GuidedTarget(position_ned_m=(0.0, 0.0, -5.0), velocity_ned_m_s=(0, 0, 0),
                     acceleration_ned_m_s2=(0.0, math.nan, 0.0)),
        GuidedTarget(velocity_ned_m_s=(1.0, 0.0, 0.0), yaw_rate_rad_s=1e6),
    ]
    for t in bad:
        r = v.commands.set_guided_target(t)
        assert not r.accepted and r.reason
    assert not v.commands.takeoff(math.nan).accepted
    assert not v.commands.reposition(math.nan, 26.0, 10.0).accepted
    assert not v.commands.reposition(95.0, 26.0, 10.0).accepted
    assert not v.commands.change_speed(-1.0).accepted
    assert not v.commands.set_mode(99).accepted
    assert not v.commands.set_mission([MissionItem(0, 16), MissionItem(1, 16, 3, (0, 0, 0, 0),
                                                              math.nan, 26.0, 10.0)]).accepted
    v.commands.set_sticks(StickInput(roll=math.nan))
    assert v.sticks is None
    v.step(int(3 / v.STEP_S))
    assert all(math.isfinite(w) and w > 0 for w in v.rotor_speeds)
    assert horizontal_m(v.est.position_ned_m, before) < 0.05
    said = texts(v)
    assert len(said) >= 8 and all(t for t in said)


def test_stabilize_alt_hold_loiter_from_sticks():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=10.0, settle_s=1.0)
    assert v.commands.set_mode(FlightMode.ALT_HOLD).accepted
    d0 = v.est.position_ned_m[2]
    v.commands.set_sticks(StickInput(roll=0.3, throttle=0.5))
    v.step(int(3 / v.STEP_S))
    assert abs(v.est.position_ned_m[2] - d0) < 0.5  # altitude held while rolling
    assert v.est.velocity_ned_m_s[1] > 1.0  # rolling right flies east
    assert v.commands.set_mode(FlightMode.LOITER).accepted
    v.commands.set_sticks(StickInput(throttle=0.5))
    v.step(int(6 / v.STEP_S))
    p = v.est.position_ned_m
    v.step(int(5 / v.STEP_S))
    assert horizontal_m(v.est.position_ned_m, p) < 0.3  # GPS fixed-point flight
    v.commands.set_sticks(StickInput(pitch=1.0, throttle=0.5))
    v.step(int(4 / v.STEP_S))
    assert v.est.velocity_ned_m_s[0] > 3.0  # full forward stick flies north at ~LOIT_SPEED
    assert v.commands.set_mode(FlightMode.STABILIZE).accepted
    v.commands.set_sticks(StickInput(throttle=0.5))
    v.step(int(1 / v.STEP_S))
    assert abs(v.true_euler_rad[0]) < 0.05 and not v.landed


def test_auto_mission_takeoff_waypoints_hold_and_land():
    v = Vehicle(VehicleConfig(noise=False))
    v.step(500)
    home = v.home
    wp = [v.ned_to_geodetic((20.0, 0.0, 0.0)), v.ned_to_geodetic((20.0, 20.0, 0.0))]
    items = [MissionItem(0, 16, 0, (0, 0, 0, 0), home.latitude_deg, home.longitude_deg,
                         home.altitude_amsl_m),
             MissionItem(1, 22, 3, (0, 0, 0, 0), 0.0, 0.0, 8.0),
             MissionItem(2, 16, 3, (2.0, 0, 0, 0), wp[0].latitude_deg, wp[0].longitude_deg, 8.0),
             MissionItem(3, 178, 3, (1.0, 3.0, -1, 0)),
             MissionItem(4, 16, 3, (0, 0, 0, 0), wp[1].latitude_deg, wp[1].longitude_deg, 0.0),
             MissionItem(5, 21, 3)]
    assert v.commands.set_mission(items).accepted
    assert v.commands.set_mode(FlightMode.LOITER).accepted and v.commands.arm().accepted
    assert v.commands.mission_start().accepted
    reached: list[int] = []
    for _ in range(1500):
        v.step(25)
        reached += [e.seq for e in v.drain_events() if not isinstance(e, StatusText)]
        if not v.armed:
            break
    assert not v.armed
    assert reached == [1, 2, 4, 5]
    assert horizontal_m(v.true_position_ned_m, (20.0, 20.0)) < 0.5
    assert v.landed_state == LandedState.ON_GROUND


def test_position_free_items_in_mission_frame_and_home_altitude_before_arming():
    v = Vehicle(VehicleConfig(noise=True, seed=0))
    v.step(750)
    # QGC writes RTL (and LAND here) in MAV_FRAME_MISSION (2)
    assert v.commands.set_mission([MissionItem(0, 16), MissionItem(1, 22, 3, altitude_m=10.0),
                          MissionItem(2, 21, 2), MissionItem(3, 20, 2)]).accepted
    assert not v.commands.set_mission([MissionItem(0, 16), MissionItem(1, 16, 2, (0, 0, 0, 0),
                                                              44.4, 26.0, 10.0)]).accepted
    # home comes from the estimate (baro altitude), so the vehicle reads ~0 m on the ground
    assert abs(v.telemetry().relative_altitude_m) < 0.5
