"""The compiled PD cascade and rotors (firmware_sitl/kernels.py) against the plain Python they
replaced, bit for bit: the reference functions below are the pre-numba control.py/motors.py."""

from __future__ import annotations

import math
import random

import pytest

from firmware_sitl import kernels, motors
from firmware_sitl.airframe import GRAVITY_M_S2
from firmware_sitl.control import (
    AttitudeTarget,
    PositionTarget,
    attitude_for_acceleration,
    attitude_loop,
    commanded_acceleration,
    position_loop,
)
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.types import FlightMode, StickInput
from firmware_sitl.vehicle import Vehicle, VehicleConfig

NAN = math.nan


def _same(a, b) -> bool:
    """Bit-identical floats (NaN equal to NaN, 0.0 different from -0.0)."""
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, AttitudeTarget):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.__slots__)
    return type(a) is type(b) is float and (a == b and math.copysign(1, a) == math.copysign(1, b)
                                            or math.isnan(a) and math.isnan(b))


def test_cpython_builtins_reproduced_exactly():
    rng = random.Random(7)
    specials = [0.0, -0.0, NAN, math.inf, -math.inf, 5e-320, 1e300, math.pi, -math.pi]
    def draw():
        if rng.random() < 0.05:
            return rng.choice(specials)
        return rng.uniform(-30, 30) * 10 ** rng.uniform(-9, 2)

    for _ in range(20000):
        a, b = draw(), draw()
        assert _same(kernels.py_hypot(a, b), math.hypot(a, b)), (a, b)
        assert _same(kernels.py_min(a, b), min(a, b)), (a, b)
        assert _same(kernels.py_max(a, b), max(a, b)), (a, b)
        if math.isfinite(a):
            assert _same(kernels.py_remainder(a, math.tau), math.remainder(a, math.tau)), a


# -- the plain-Python reference (control.py and motors.py before numba) ----

def _ref_accel(est, target, g, lim):
    from firmware_sitl.aero import drag_accel_ned_euler
    p, v = est.position_ned_m, est.velocity_ned_m_s
    pd, vd, ad = target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2
    jd, tau = target.jerk_ned_m_s3, lim.motor_lag_s
    kx, ky, kz = lim.drag_per_mass_1_m
    if (vd[0] != 0.0 or vd[1] != 0.0 or vd[2] != 0.0) and (kx > 0.0 or ky > 0.0 or kz > 0.0):
        dn, de, dd = drag_accel_ned_euler(vd[0], vd[1], vd[2], est.roll_rad, est.pitch_rad,
                                          est.yaw_rad, kx, ky, kz)
    else:
        dn = de = dd = 0.0
    return (ad[0] - dn + tau * jd[0] + g.kd_x * (vd[0] - v[0]) + g.kp_x * (pd[0] - p[0]),
            ad[1] - de + tau * jd[1] + g.kd_y * (vd[1] - v[1]) + g.kp_y * (pd[1] - p[1]),
            ad[2] - dd + tau * jd[2] + g.kd_z * (vd[2] - v[2]) + g.kp_z * (pd[2] - p[2]))


def _ref_attitude(est, accel, yaw_rad, yaw_rate, lim):
    an, ae, ad = accel
    h = math.hypot(an, ae)
    if h > lim.max_horizontal_accel_m_s2:
        s = lim.max_horizontal_accel_m_s2 / h
        an, ae = an * s, ae * s
    c, s = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
    roll = (ae * c - an * s) / GRAVITY_M_S2
    pitch = -(an * c + ae * s) / GRAVITY_M_S2
    tilt = math.hypot(roll, pitch)
    if tilt > lim.max_tilt_rad:
        k = lim.max_tilt_rad / tilt
        roll, pitch = roll * k, pitch * k
    thrust = lim.mass_kg * (GRAVITY_M_S2 - ad) / max(0.5, math.cos(est.roll_rad)
                                                      * math.cos(est.pitch_rad))
    thrust = min(lim.max_thrust_n, max(lim.min_thrust_n, thrust))
    return AttitudeTarget(roll, pitch, yaw_rad, yaw_rate, thrust)


def _ref_torques(est, target, g, lim):
    ixx, iyy, izz = lim.inertia_kg_m2
    p, q, r = est.rates_frd_rad_s
    yaw_err = math.remainder(target.yaw_rad - est.yaw_rad, math.tau)
    return (ixx * (g.kp_roll * (target.roll_rad - est.roll_rad)
                   + g.kd_roll * (target.roll_rate_rad_s - p)),
            iyy * (g.kp_pitch * (target.pitch_rad - est.pitch_rad)
                   + g.kd_pitch * (target.pitch_rate_rad_s - q)),
            izz * (target.yaw_accel_rad_s2 + g.kp_yaw * yaw_err
                   + g.kd_yaw * (target.yaw_rate_rad_s - r)))


def _ref_mix(thrust_n, torque_nm, rc):
    tx, ty, tz = torque_nm
    base = thrust_n * 0.25
    half_l = 0.5 / rc.arm_m
    roll, pitch = tx * half_l, ty * half_l
    yaw = tz * 0.25 / rc.torque_to_thrust_m
    t_min, t_max = rc.thrust_min_n, rc.thrust_max_n
    lo = min(base + pitch, base - pitch) - t_min
    hi = t_max - max(base + roll, base - roll)
    lo2 = min(base + roll, base - roll) - t_min
    hi2 = t_max - max(base + pitch, base - pitch)
    room = max(0.0, min(lo, hi, lo2, hi2))
    yaw = max(-room, min(room, yaw))
    t = (base + pitch - yaw, base + roll + yaw, base - pitch - yaw, base - roll + yaw)
    return tuple(min(t_max, max(t_min, x)) for x in t)


def _ref_wrench(speeds, rc):
    t1, t2, t3, t4 = (rc.k_f * w * w for w in speeds)
    return t1 + t2 + t3 + t4, (rc.arm_m * (t2 - t4), rc.arm_m * (t1 - t3),
                               rc.torque_to_thrust_m * (t2 + t4 - t1 - t3))


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return Vehicle(VehicleConfig(noise=True, seed=3))


def test_cascade_and_rotors_match_the_plain_python(vehicle: Vehicle):
    g, lim, rc = vehicle.gains, vehicle.limits, vehicle.rotors
    rng = random.Random(11)

    def u(a):
        return rng.uniform(-a, a)

    for i in range(3000):
        est = NavEstimate((u(50), u(50), u(20)), (u(15), u(15), u(5)), u(0.6), u(0.6), u(4),
                          (u(3), u(3), u(2)))
        jerk = (0.0, 0.0, 0.0) if i % 3 == 0 else (u(20), u(20), u(10))
        tgt = PositionTarget((u(50), u(50), u(20)), (u(15), u(15), u(5)) if i % 4 else
                             (0.0, 0.0, 0.0), (u(6), u(6), u(4)), u(4), u(1), jerk,
                             0.0 if i % 5 else u(2))
        a = commanded_acceleration(est, tgt, g, lim)
        assert _same(a, _ref_accel(est, tgt, g, lim))
        att = attitude_for_acceleration(est, a, tgt.yaw_rad, tgt.yaw_rate_rad_s, lim)
        assert _same(att, _ref_attitude(est, a, tgt.yaw_rad, tgt.yaw_rate_rad_s, lim))
        att = position_loop(est, tgt, g, lim)
        torque = attitude_loop(est, att, g, lim)
        assert _same(torque, _ref_torques(est, att, g, lim))
        thrusts = motors.mix(att.thrust_n, torque, rc)
        assert _same(thrusts, _ref_mix(att.thrust_n, torque, rc))
        speeds = motors.speeds_for_thrusts(thrusts, rc)
        assert _same(speeds, tuple(math.sqrt(t * (1.0 / rc.k_f)) for t in thrusts))
        w = (rng.uniform(0, 900), rng.uniform(0, 900), rng.uniform(0, 900), rng.uniform(0, 900))
        lagged = motors.lag(w, speeds, 0.3)
        assert _same(lagged, tuple(x + 0.3 * (c - x) for x, c in zip(w, speeds, strict=True)))
        assert _same(motors.wrench(lagged, rc), _ref_wrench(lagged, rc))


def test_fused_step_matches_the_dataclass_chain():
    """vehicle._rotor_step (one kernel) == _rotor_commands + motors.lag + motors.wrench, at
    every step of a flight through the position, altitude-hold, attitude and idle setpoints."""
    v = Vehicle(VehicleConfig(noise=True, seed=3))
    seen = set()

    def run(steps):
        for _ in range(steps):
            sp = v.modes.update(v.time_s, v.est, v.sticks, 0.0)  # dt 0: no mode state advanced
            w0, cmd0 = v.rotor_speeds, v.thrust_cmd_n
            ref = v._rotor_commands(sp, v.est)
            ref_speeds = motors.lag(w0, ref, v._lag)
            ref_cmd = v.thrust_cmd_n
            v.rotor_speeds, v.thrust_cmd_n = w0, cmd0
            speeds, f, torque = v._rotor_step(sp, v.est)
            assert _same(speeds, ref_speeds) and _same((f, torque), motors.wrench(speeds, v.rotors))
            assert v.thrust_cmd_n == ref_cmd
            v.rotor_speeds, v.thrust_cmd_n = w0, cmd0
            seen.add(type(sp).__name__ if v.armed else "disarmed")
            v.step()

    run(300)
    assert v.commands.set_mode(FlightMode.GUIDED).accepted and v.commands.arm().accepted
    run(10)
    assert v.commands.takeoff(5.0).accepted
    run(1500)
    v.commands.set_sticks(StickInput(roll=0.1, pitch=0.1, throttle=0.5))
    assert v.commands.set_mode(FlightMode.ALT_HOLD).accepted
    run(250)
    assert v.commands.set_mode(FlightMode.STABILIZE).accepted
    run(100)
    assert {"PositionTarget", "AltHoldSetpoint", "AttitudeTarget", "disarmed"} <= seen


# -- the whole step, bit for bit: a 60 s flight hashed at every step ----

# sha256 of the flight below at main 4607ae3 (plain-Python glue around the kernels); any change
# to the step's arithmetic, its order or the noise streams changes it (and so does an intended
# change of the physics or of a parameter default the flight uses: then re-take them)
FLIGHT_SHA256 = {
    True: "d95e66e019f377a8eaa430f606b42d0cd237aed38d079ddde35f18194466d681",
    False: "ce6ed5784639be339d5cab05fa808952daffe3a57257ad816720c2c6ef47b502",
}


def flight_digest(noise: bool, steps: int = 15000) -> tuple[str, Vehicle]:
    """15,000 steps (60 s, seed 3, 4 m/s wind from 60 deg with 1.5 m/s turbulence): GUIDED
    take-off to 10 m, reposition at 10 m/s, ALT_HOLD and STABILIZE on the sticks, an AUTO square
    from LOITER, LAND. Hashes the true state, the estimate, the battery, rotors, thrust command,
    wind, time, flags and mode at every step, every event, and a telemetry snapshot every 25."""
    import hashlib
    import struct

    from firmware_sitl.types import MissionItem

    v = Vehicle(VehicleConfig(noise=noise, seed=3))
    cmd = v.commands
    # ACC_MAX_XY as it was when the digests were taken (main later raised its default to 7)
    for name, value in (("SIM_WIND_SPD", 4.0), ("SIM_WIND_DIR", 60.0), ("SIM_WIND_TURB", 1.5),
                        ("ACC_MAX_XY", 5.0)):
        v.params.set(name, value, persist=False)
    h = hashlib.sha256()
    for i in range(steps):
        if i == 500:
            assert cmd.set_mode(FlightMode.GUIDED).accepted and cmd.arm().accepted
            assert cmd.takeoff(10.0).accepted
        elif i == 2500:
            g = v.ned_to_geodetic((60.0, 20.0, 0.0))
            assert cmd.reposition(g.latitude_deg, g.longitude_deg, 12.0, 10.0).accepted
        elif i == 5000:
            cmd.set_sticks(StickInput(roll=0.1, pitch=-0.1, throttle=0.55, yaw=0.2))
            assert cmd.set_mode(FlightMode.ALT_HOLD).accepted
        elif i == 5750:
            cmd.set_sticks(StickInput(roll=-0.05, pitch=0.05, throttle=0.5))
            assert cmd.set_mode(FlightMode.STABILIZE).accepted
        elif i == 6000:
            home = v.home
            items = [MissionItem(0, 16, 0, (0, 0, 0, 0), home.latitude_deg, home.longitude_deg,
                                 home.altitude_amsl_m)]
            for k, (n, e) in enumerate(((30.0, 0.0), (30.0, 30.0), (0.0, 30.0), (0.0, 0.0))):
                g = v.ned_to_geodetic((n, e, 0.0))
                items.append(MissionItem(1 + k, 16, 3, (0, 0, 0, 0), g.latitude_deg,
                                         g.longitude_deg, 10.0))
            assert cmd.set_mission(items).accepted
            cmd.set_sticks(None)
            assert cmd.set_mode(FlightMode.LOITER).accepted and cmd.mission_start(1).accepted
        elif i == 9750:
            assert cmd.land().accepted
        v.step()
        h.update(struct.pack("<13d", *v.x))
        e = v.est
        h.update(struct.pack("<12d", *e.position_ned_m, *e.velocity_ned_m_s, e.roll_rad,
                             e.pitch_rad, e.yaw_rad, *e.rates_frd_rad_s))
        b = v.battery.state
        h.update(struct.pack("<4d4d5d", b.consumed_mah, b.energy_used_wh, b.voltage_v,
                             b.current_a, *v.rotor_speeds, v.thrust_cmd_n, *v.wind_ned_m_s,
                             v.time_s))
        h.update(bytes((v.armed, v.landed, v.contact, int(v.modes.mode))))
        for ev in v.drain_events():
            h.update(repr(ev).encode())
        if i % 25 == 0:
            h.update(repr(v.telemetry()).encode())
    return h.hexdigest(), v


@pytest.mark.parametrize("noise", [True, False])
def test_whole_flight_is_bit_identical(noise: bool):
    digest, v = flight_digest(noise)
    assert v.landed and v.armed  # touched down, disarm delay still running
    assert digest == FLIGHT_SHA256[noise]


def test_rotor_thrusts_use_cpythons_float_power():
    """k_F w ** 2 as CPython computes it (libm pow), which differs from k_F w w now and then."""
    from firmware_sitl.step_kernels import rotor_thrusts

    rng = random.Random(5)
    k_f, differs = 1.3e-5, 0
    for _ in range(50000):
        w = tuple(rng.uniform(0.0, 1200.0) for _ in range(4))
        assert _same(rotor_thrusts(*w, k_f, 2.0), tuple(k_f * x ** 2 for x in w))
        differs += any(x ** 2 != x * x for x in w)
    assert differs > 0  # the case the runtime exponent is there for does occur


def test_nav_estimate_is_the_dataclass():
    from firmware_sitl.estimator import nav_estimate

    args = ((1.0, -2.0, -0.0), (0.5, NAN, 3.0), 0.1, -0.2, 3.0, (0.0, 1e-300, -1.0))
    fast, ref = nav_estimate(*args), NavEstimate(*args)
    assert type(fast) is NavEstimate and repr(fast) == repr(ref)
    assert all(getattr(fast, f) is getattr(ref, f) for f in NavEstimate.__slots__)
