"""Airframe, gains, motors, power/battery, parameters and clock of the SITL, part by part."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_sitl import motors
from firmware_sitl.airframe import AirframeError, load_airframe
from firmware_sitl.clock import Pacer
from firmware_sitl.gains import load_gains
from firmware_sitl.params import ParamError, ParameterStore
from firmware_sitl.power import Battery, PowerModel

pytestmark = pytest.mark.unit


def test_airframe_matches_thesis_table_4_1():
    af = load_airframe()
    assert af.frame.mass_kg == 1.54 and af.frame.arm_length_m == 0.225
    assert af.rotor.max_speed_rpm == 7200 and af.rotor.max_total_thrust_n == 30.8
    rc = motors.RotorConstants.of(af)
    assert 4 * rc.k_f * rc.omega_max_rad_s**2 == pytest.approx(30.8)
    assert af.battery.cells * 3.7 * af.battery.capacity_mah / 1000 == pytest.approx(33.3)


def test_airframe_file_is_validated(tmp_path: Path):
    text = (Path(__file__).parents[2] / "firmware_sitl/airframes/f450.toml").read_text()
    (tmp_path / "heavy.toml").write_text(text.replace("mass_kg = 1.54", "mass_kg = 4.0"))
    with pytest.raises(AirframeError, match="cannot fly"):
        load_airframe("heavy", tmp_path)
    short = "\n".join(ln for ln in text.splitlines() if not ln.startswith("arm_length_m"))
    (tmp_path / "short.toml").write_text(short)
    with pytest.raises(AirframeError, match="arm_length_m"):
        load_airframe("short", tmp_path)
    (tmp_path / "nan.toml").write_text(text.replace("mass_kg = 1.54", "mass_kg = nan"))
    with pytest.raises(AirframeError, match="finite"):
        load_airframe("nan", tmp_path)


def test_both_gain_sets_of_table_4_2():
    linie, spirala = load_gains("linie"), load_gains("spirala")
    assert (linie.kp_z, linie.kd_z, linie.kp_yaw, linie.kd_yaw) == (1.4, 0.75, 4.0, 0.1)
    assert (spirala.kp_z, spirala.kd_z, spirala.kp_yaw, spirala.kd_yaw) == (90, 11, 310, 15)
    for g in (linie, spirala):
        assert (g.kp_x, g.kd_x, g.kp_roll, g.kd_roll) == (17, 8, 200, 35)
    with pytest.raises(KeyError):
        load_gains("spiral")


def test_mixer_inverts_the_wrench_and_saturates():
    rc = motors.RotorConstants.of(load_airframe())
    torque = (0.2, -0.15, 0.02)
    thrusts = motors.mix(15.0, torque, rc)
    speeds = motors.speeds_for_thrusts(thrusts, rc)
    total, tau = motors.wrench(speeds, rc)
    assert total == pytest.approx(15.0) and tau == pytest.approx(torque)
    big = motors.mix(40.0, (5.0, 0.0, 1.0), rc)
    assert all(rc.thrust_min_n <= t <= rc.thrust_max_n + 1e-9 for t in big)


def test_power_model_hovers_at_190_w_and_battery_holds_33_wh():
    af = load_airframe()
    pm = PowerModel.of(af)
    hover = pm.electrical_power_w((af.hover_thrust_per_rotor_n,) * 4, armed=True)
    assert hover == pytest.approx(190.0, rel=0.10)
    # momentum theory: power grows with thrust^1.5
    assert pm.rotor_power_w(8.0) / pm.rotor_power_w(2.0) == pytest.approx(8.0)
    b = Battery(af)
    assert b.open_circuit_v(1.0) == pytest.approx(12.6)
    energy = 0.0
    while b.state_of_charge() > 0.0:
        s = b.draw(hover, 1.0)
        energy = s.energy_used_wh
        assert s.voltage_v < b.open_circuit_v(b.state_of_charge()) + 1e-9  # sag under load
    assert 28.0 < energy < 36.0  # ~33 Wh, less the internal-resistance loss


def test_parameters_validate_and_persist(tmp_path: Path):
    path = tmp_path / "sysid_1.json"
    p = ParameterStore(path=path)
    assert all(len(name) <= 16 for name in p.names())
    for name in ("FS_GCS_TIMEOUT", "GUID_TIMEOUT", "BATT_LOW_VOLT", "FENCE_ALT_MAX",
                 "ATT_RLL_KP", "POS_Z_KD", "ANGLE_MAX"):
        assert name in p
    with pytest.raises(ParamError, match="outside"):
        p.set("FENCE_ALT_MAX", -5)
    with pytest.raises(ParamError, match="finite"):
        p.set("FENCE_ALT_MAX", math.nan)
    with pytest.raises(ParamError, match="unknown"):
        p.set("NO_SUCH_PARAM", 1)
    p.set("FENCE_ALT_MAX", 80)
    p.set("FENCE_RADIUS", 500, persist=False)  # a start-up override is not written back
    p.set("ANGLE_MAX", 30)
    again = ParameterStore(path=path)
    assert again["FENCE_ALT_MAX"] == 80 and again["ANGLE_MAX"] == 30
    assert again["FENCE_RADIUS"] == 300
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves no temp file


def test_pacer_keeps_simulated_time_at_the_speedup():
    now = [100.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    pacer = Pacer(10.0, clock=lambda: now[0], sleep=sleep)
    pacer.start(0.0)
    assert pacer.wait_until(1.0) == 0.0 and slept == [pytest.approx(0.1)]
    now[0] += 1.0  # the simulation fell behind by 0.9 s of wall time
    assert pacer.wait_until(2.0) == pytest.approx(0.9)
    fast = Pacer(None, clock=lambda: now[0], sleep=sleep)
    assert fast.wait_until(1e6) == 0.0 and len(slept) == 1
    with pytest.raises(ValueError):
        Pacer(0.0)


def test_gps_receivers_of_the_airframe(tmp_path: Path):
    """The fitted NEO-M8 wanders by metres, the RTK ZED-F9P by centimetres and reports an RTK
    fixed solution; an unknown receiver, or a fitted one the file lacks, is named."""
    from firmware_sitl.sensors import Sensors
    from firmware_sitl.types import GeoPoint

    af = load_airframe()
    assert af.gps().fix_type == 3 and af.gps("zed_f9p_rtk").fix_type == 6
    home = GeoPoint(44.4, 26.1, 80.0)
    worst = {}
    for name in ("neo_m8", "zed_f9p_rtk"):
        errors = []
        for seed in range(5):
            s = Sensors(af, home, seed, noise=True, gps_receiver=name)
            for k in range(600):  # 60 s at 10 Hz, standing still at (10, -5, -20) m NED
                fix = s.gps(2.0 + 0.1 * k, (10.0, -5.0, -20.0), (0.0, 0.0, 0.0))
                if fix is not None:
                    e = fix.position_ned_m
                    errors.append(math.hypot(e[0] - 10.0, e[1] + 5.0))
                    assert fix.fix_type == af.gps(name).fix_type
        worst[name] = max(errors)
    assert worst["zed_f9p_rtk"] < 0.1 and worst["neo_m8"] > 0.5
    with pytest.raises(AirframeError, match="'zed_f9p'.*known"):
        Sensors(af, home, 0, noise=True, gps_receiver="zed_f9p")
    text = (Path(__file__).parents[2] / "firmware_sitl/airframes/f450.toml").read_text()
    (tmp_path / "nogps.toml").write_text(text.replace('fitted = "neo_m8"', 'fitted = "m9n"'))
    with pytest.raises(AirframeError, match="'m9n'"):
        load_airframe("nogps", tmp_path)
    (tmp_path / "badfix.toml").write_text(text.replace("fix_type = 6", "fix_type = 2"))
    with pytest.raises(AirframeError, match="fix_type = 2"):
        load_airframe("badfix", tmp_path)


@pytest.mark.parametrize("speed_m_s,decel0_m_s2", [(8.0, 0.0), (3.0, -2.0), (0.4, 1.0)])
def test_brake_goal_is_an_s_curve_stop_within_its_limits(speed_m_s, decel0_m_s2):
    """BrakeGoal (a stale GUIDED stream): along the velocity, |accel| ≤ a, |jerk| ≤ j, at rest
    after v²/(2a) + v·a/(2j) (from zero deceleration), then the same point for good."""
    from firmware_sitl.estimator import NavEstimate
    from firmware_sitl.navigation import BrakeGoal

    a, j, dt = 2.5, 5.0, 0.004
    u = (0.6, -0.8, 0.0)
    est = NavEstimate((1.0, 2.0, -10.0), tuple(c * speed_m_s for c in u), 0.0, 0.0, 0.0,
                      (0.0, 0.0, 0.0))
    g = BrakeGoal(est.position_ned_m, est.velocity_ned_m_s, 0.3, a, j, 0.0, decel0_m_s2)
    prev, t, targets = None, 0.0, []
    while not g.finished(t, est) and t < 30.0:
        t += dt
        tg = g.target(t, est)
        targets.append(tg)
        acc = math.hypot(*tg.acceleration_ned_m_s2)
        assert acc <= a + 1e-9 and tg.yaw_rad == 0.3
        if prev is not None:
            da = [x - y for x, y in zip(tg.acceleration_ned_m_s2, prev.acceleration_ned_m_s2,
                                        strict=True)]
            assert math.hypot(*da) / dt <= j * 1.02 or tg.velocity_ned_m_s == (0, 0, 0)
            dv = [x - y for x, y in zip(tg.velocity_ned_m_s, prev.velocity_ned_m_s,
                                        strict=True)]
            slowing = sum(a0 * c for a0, c in zip(prev.acceleration_ned_m_s2, u,
                                                  strict=True)) <= 0.0
            if slowing:  # speeds up only while the deceleration ramps in from below zero
                assert sum(x * c for x, c in zip(dv, u, strict=True)) <= 1e-9
        assert sum(x * c for x, c in zip(tg.velocity_ned_m_s, u, strict=True)) >= 0.0  # never back
        prev = tg
    end = targets[-1].position_ned_m
    off = [e - s for e, s in zip(end, est.position_ned_m, strict=True)]
    dist = math.hypot(*off)
    assert off[0] * u[1] - off[1] * u[0] == pytest.approx(0.0, abs=1e-9)  # on the velocity line
    if decel0_m_s2 == 0.0:
        assert dist == pytest.approx(speed_m_s ** 2 / (2 * a) + speed_m_s * a / (2 * j),
                                     rel=0.02)
    assert g.target(t + 5.0, est) is targets[-1]  # holds where it stopped
    assert targets[-1].velocity_ned_m_s == (0.0, 0.0, 0.0)
