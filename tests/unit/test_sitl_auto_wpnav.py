"""AUTO as ArduCopter 4.5 flies it: S-curve legs, corners cut within WPNAV_RADIUS, and the
navigation items QGC and MAVProxy users put in missions (spline, loiter turns, unlimited,
delay). Vehicles fly in-process in lockstep without noise (the reference is what is checked,
the tracking only within the PD cascade's tolerance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sitl.mission import validate_items
from firmware_sitl.types import FlightMode, MissionItem, StatusText
from firmware_sitl.vehicle import Vehicle, VehicleConfig
from firmware_sitl.wpnav import Leg, NavLimits, StraightPath, blend_overlap, make_leg, scurve

pytestmark = pytest.mark.unit
ALT_M = 20.0
SQUARE = [(100.0, 0.0), (100.0, 100.0), (0.0, 100.0), (0.0, 0.0)]


def fly_mission(extra: list[tuple[int, tuple[float, float] | None, tuple]], params=None,
                t_max_s: float = 200.0, until=None):
    """Take off to ALT_M above the origin, then fly ``extra`` items (command, (north, east) or
    None for a position-free item, params). Returns the vehicle, per-step samples (t, true
    position, true velocity, reference position, velocity, acceleration, jerk, current seq)
    and the MISSION_ITEM_REACHED (seq, t) events."""
    v = Vehicle(VehicleConfig(noise=False))
    for name, value in (params or {}).items():
        v.params.set(name, value, persist=False)
    v.step(500)
    home = v.home
    items = [MissionItem(0, 16, 0, (0, 0, 0, 0), home.latitude_deg, home.longitude_deg,
                         home.altitude_amsl_m),
             MissionItem(1, 22, 3, (0, 0, 0, 0), 0.0, 0.0, ALT_M)]
    for i, (cmd, ne, prm) in enumerate(extra):
        if ne is None:
            items.append(MissionItem(2 + i, cmd, 2, prm))
        else:
            g = v.ned_to_geodetic((ne[0], ne[1], 0.0))
            items.append(MissionItem(2 + i, cmd, 3, prm, g.latitude_deg, g.longitude_deg, ALT_M))
    result = v.commands.set_mission(items)
    assert result.accepted, result.reason
    assert v.commands.set_mode(FlightMode.LOITER).accepted and v.commands.arm().accepted
    assert v.commands.mission_start().accepted
    rows, reached = [], []
    for _ in range(int(t_max_s / v.STEP_S)):
        v.step()
        reached += [(e.seq, v.time_s) for e in v.drain_events() if not isinstance(e, StatusText)]
        tgt = v.modes.mission.goal.target(v.time_s, v.est)
        rows.append((v.time_s, *v.true_position_ned_m, *v.true_velocity_ned_m_s,
                     *tgt.position_ned_m, *tgt.velocity_ned_m_s, *tgt.acceleration_ned_m_s2,
                     *tgt.jerk_ned_m_s3, v.modes.mission.current_seq))
        if v.modes.mission.finished or (until is not None and until(v, reached)):
            break
    return v, np.array(rows), reached


def at(reached, seq: int) -> float:
    return next(t for s, t in reached if s == seq)


def test_scurve_is_jerk_limited_and_continuous():
    for length in (0.5, 8.0, 40.0, 100.0, 400.0):
        p = scurve(length, 10.0, 2.5, 1.0)
        t = np.arange(0.0, p.duration_s + 0.2, 0.004)
        s, v, a, j = np.array([p.at(x) for x in t]).T
        assert s[-1] == pytest.approx(length, abs=1e-9) and v[-1] == 0 and a[-1] == 0
        assert v.max() <= 10.0 + 1e-9 and np.abs(a).max() <= 2.5 + 1e-9
        assert np.abs(j).max() <= 1.0 + 1e-9
        assert np.abs(np.diff(v)).max() < 0.011 and np.abs(np.diff(a)).max() < 0.0041
        assert np.abs(np.diff(j)).max() < 0.025  # raised-cosine jerk: bounded snap
    assert scurve(400.0, 10.0, 2.5, 1.0).cruise_m_s == 10.0


@pytest.mark.parametrize("turn_deg", [20, 60, 90, 135, 170])
def test_corner_blend_stays_within_radius_and_cornering_accel(turn_deg):
    lim = NavLimits(10.0, 2.5, 1.5, 2.5, 3.0, 1.0, 2.0)  # WPNAV_ACCEL_C 3 < 2 x ACCEL
    a = make_leg(StraightPath((0, 0, -10), (80, 0, -10)), lim, 0.0)
    th = math.radians(turn_deg)
    path = StraightPath((80, 0, -10), (80 + 80 * math.cos(th), 80 * math.sin(th), -10))
    b0 = make_leg(path, lim, 0.0)
    overlap = blend_overlap(a, path, b0.profile, lim)
    assert overlap > 0.5
    b = Leg(path, b0.profile, a.end_s - overlap)
    pos, vel, acc = [], [], []
    for t in np.arange(a.end_s - overlap, a.end_s + 1e-9, 0.004):
        d1, v1, a1, _ = a.remaining(t)
        d2, v2, a2, _ = b.state(t)
        pos.append(np.add(d1, d2))
        vel.append(np.add(v1, v2))
        acc.append(np.add(a1, a2))
    assert np.linalg.norm(pos, axis=1).min() <= 2.0 + 1e-3
    assert np.linalg.norm(acc, axis=1).max() <= 3.0 + 1e-6
    assert np.linalg.norm(vel, axis=1).max() <= 10.0 * 1.002  # speed cap checked on samples
    if turn_deg <= 135:  # flown through; a near reversal (170) slows almost to rest
        assert np.linalg.norm(vel, axis=1).min() > 0.3


def test_square_is_flown_like_arducopter_without_stopping():
    v, r, reached = fly_mission([(16, ne, (0, 0, 0, 0)) for ne in SQUARE])
    t, p, vel = r[:, 0], r[:, 1:4], r[:, 4:7]
    ref_p, ref_v, ref_a, ref_j = r[:, 7:10], r[:, 10:13], r[:, 13:16], r[:, 16:19]
    assert [s for s, _ in reached] == [1, 2, 3, 4, 5]
    t_first, t_last = at(reached, 2), at(reached, 5)
    # 300 m of legs at 10 m/s with 90 degree corners: ~54 s from the take-off's end
    assert 45.0 < t_last - at(reached, 1) < 60.0
    speed = np.hypot(vel[:, 0], vel[:, 1])
    middle = (t > t_first - 10.0) & (t < t_last - 12.0)
    assert speed[middle].min() > 2.5  # never stops at the corners (~2.9 m/s through them)
    legs = middle & np.all([np.hypot(p[:, 0] - n, p[:, 1] - e) > 35 for n, e in SQUARE], axis=0)
    assert np.abs(speed[legs] - 10.0).max() < 0.1  # cruises at WPNAV_SPEED on the long legs
    radius = v.params["WPNAV_RADIUS"]
    for n, e in SQUARE[:3]:  # corners cut, within the radius (+5 cm of tracking)
        closest = np.hypot(p[:, 0] - n, p[:, 1] - e).min()
        assert 1.0 < closest <= radius + 0.05
    end = SQUARE[-1]
    assert math.hypot(p[-1, 0] - end[0], p[-1, 1] - end[1]) < radius
    assert np.hypot(*ref_v[-1, :2]) < 0.01  # the last waypoint is reached at rest
    # away from the corners the vehicle is on the polyline
    flying = t > at(reached, 1)
    far = flying & np.all([np.hypot(p[:, 0] - n, p[:, 1] - e) > 10 for n, e in SQUARE], axis=0)
    lateral = np.minimum.reduce([np.abs(p[:, 1]), np.abs(p[:, 0] - 100), np.abs(p[:, 1] - 100),
                                 np.abs(p[:, 0])])
    assert lateral[far].max() < 0.1
    assert np.abs(p[flying, 2] + ALT_M).max() < 0.05
    # limits of the reference: accel within WPNAV_ACCEL on legs, ACCEL_C (2 x) in corners;
    # jerk within WPNAV_JERK per leg, so at most twice that where two legs overlap
    acc = np.linalg.norm(ref_a, axis=1)
    assert acc[far].max() <= v.params["WPNAV_ACCEL"] + 1e-6
    assert acc.max() <= 2 * v.params["WPNAV_ACCEL"] + 1e-6
    assert np.linalg.norm(ref_j, axis=1).max() <= 2 * v.params["WPNAV_JERK"] + 1e-6
    # continuous feed-forward (no jumps between 4 ms steps, across every leg switch)
    step = np.abs(np.diff(np.hstack([ref_v, ref_a, ref_j]), axis=0)).max(axis=0)
    assert step[:3].max() < 0.02 and step[3:6].max() < 0.01 and step[6:].max() < 0.03
    assert np.linalg.norm(p - ref_p, axis=1)[flying].max() < 0.1


def test_wp_stop_rests_at_each_waypoint():
    v, r, reached = fly_mission([(16, ne, (0, 0, 0, 0)) for ne in SQUARE], {"WP_STOP": 1})
    assert [s for s, _ in reached] == [1, 2, 3, 4, 5]
    p, speed = r[:, 1:4], np.hypot(r[:, 4], r[:, 5])
    for n, e in SQUARE:
        k = np.argmin(np.hypot(p[:, 0] - n, p[:, 1] - e))
        assert np.hypot(p[k, 0] - n, p[k, 1] - e) < 0.1 and speed[k] < 0.2


def test_spline_waypoint_flies_a_curve_through_the_point():
    v, r, reached = fly_mission([(16, (0, 0), (0, 0, 0, 0)), (82, (50, 30), (0, 0, 0, 0)),
                                 (16, (100, 0), (0, 0, 0, 0))])
    assert [s for s, _ in reached] == [1, 2, 3, 4]
    p, speed = r[:, 1:4], np.hypot(r[:, 4], r[:, 5])
    assert np.hypot(p[:, 0] - 50, p[:, 1] - 30).min() <= v.params["WPNAV_RADIUS"] + 0.05
    k = np.argmin(np.hypot(p[:, 0] - 50, p[:, 1] - 30))
    assert speed[k] > 3.0  # flown through, not stopped
    on_spline = r[:, 19] == 3
    # a curve, not the straight chord: the path leaves the chord east = 0.6 north by metres
    chord_gap = np.abs(p[on_spline, 1] - 0.6 * p[on_spline, 0])
    assert chord_gap.max() > 2.0
    assert np.linalg.norm(r[:, 13:16], axis=1).max() <= 2 * v.params["WPNAV_ACCEL"] + 1e-6


def test_loiter_turns_flies_n_circles_of_the_radius():
    centre, radius = (40.0, 0.0), 15.0
    v, r, reached = fly_mission([(16, (0, 0), (0, 0, 0, 0)),
                                 (18, centre, (2, 0, -radius, 0)),  # 2 turns, counter-clockwise
                                 (16, (0, 0), (0, 0, 0, 0))])
    assert [s for s, _ in reached] == [1, 2, 3, 4]
    t, p = r[:, 0], r[:, 1:4]
    # the circle: from the first arrival on it to the item's end
    d = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1])
    on = (r[:, 19] == 3) & (t >= t[np.argmax((r[:, 19] == 3) & (d < radius + 0.05))])
    assert np.abs(d[on] - radius).max() < 0.1
    angle = np.unwrap(np.arctan2(p[on, 1] - centre[1], p[on, 0] - centre[0]))
    assert (angle[-1] - angle[0]) / math.tau == pytest.approx(-2.0, abs=0.02)  # CCW from above
    rate = math.radians(v.params["CIRCLE_RATE"]) * radius
    assert np.hypot(r[on, 4], r[on, 5]).max() <= rate + 0.05


def test_loiter_unlimited_holds_and_delay_waits_before_the_next_item():
    v, r, reached = fly_mission([(16, (20, 0), (0, 0, 0, 0)), (93, None, (5, -1, -1, -1)),
                                 (16, (40, 0), (0, 0, 0, 0)), (17, (60, 0), (0, 0, 0, 0)),
                                 (16, (80, 0), (0, 0, 0, 0))], t_max_s=90.0)
    assert [s for s, _ in reached] == [1, 2, 3, 4]  # LOITER_UNLIM (5) is never "reached"
    assert at(reached, 3) - at(reached, 2) == pytest.approx(5.0, abs=0.01)
    t, p = r[:, 0], r[:, 1:4]
    waiting = (t > at(reached, 2)) & (t < at(reached, 3))
    assert np.hypot(p[waiting, 0] - 20, p[waiting, 1]).max() < 0.1
    assert v.modes.mission.current_seq == 5 and not v.modes.mission.finished
    late = t > t[-1] - 20.0
    assert np.hypot(p[late, 0] - 60, p[late, 1]).max() < 0.1  # held at the loiter point
    assert v.commands.set_mission_current(6).accepted  # the GCS moves the mission on
    v.step(int(20 / v.STEP_S))
    assert math.hypot(v.true_position_ned_m[0] - 80, v.true_position_ned_m[1]) < 1.0


def test_new_items_validate_and_bad_ones_are_refused_as_unsupported():
    home = MissionItem(0, 16, 0, (0, 0, 0, 0), 44.4, 26.0, 80.0)
    ok = [home, MissionItem(1, 22, 3, altitude_m=10.0),
          MissionItem(2, 82, 3, (0, 0, 0, 0), 44.4001, 26.0, 10.0),
          MissionItem(3, 18, 3, (3, 0, math.nan, 0), 44.4002, 26.0, 10.0),
          MissionItem(4, 93, 2, (4, -1, -1, -1)),
          MissionItem(5, 17, 3, (0, 0, 0, 0), 44.4, 26.0, 10.0)]
    assert validate_items(ok) is None
    why = validate_items([home, MissionItem(1, 93, 2, (-1, 12, 30, 0))])
    assert why and "not supported" in why
    assert validate_items([home, MissionItem(1, 18, 3, (-2, 0, 5, 0), 44.4, 26.0, 10.0)])
    assert validate_items([home, MissionItem(1, 83, 3, (0, 0, 0, 0), 44.4, 26.0, 10.0)])
