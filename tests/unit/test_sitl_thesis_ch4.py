"""Thesis chapter 4 reproduced on the SITL vehicle (noise off, as the thesis's simulations).

Tracking metric: RMS over the flight of the 3D distance between the true position and the
reference, as a percentage of the reference path length; also the final deviation 2 s after the
reference ends. The thesis reports 0.37 % for the line (4.7) and does not print T; we fly each
reference with a minimum-jerk time law over T = 5 s, from hover.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sitl import rigid_body
from firmware_sitl.airframe import GRAVITY_M_S2, load_airframe
from firmware_sitl.track import fly_reference, hover_vehicle
from firmware_sitl.types import FlightMode
from firmware_sitl.vehicle import VehicleConfig

pytestmark = pytest.mark.unit


def min_jerk_law(T: float):
    """s(t) in [0, 1] with zero velocity and acceleration at both ends, and its derivatives."""

    def law(t: float) -> tuple[float, float, float]:
        s = min(max(t / T, 0.0), 1.0)
        return (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / T,
                (60 * s - 180 * s**2 + 120 * s**3) / T**2)

    return law


def line(end_ned, end_yaw: float, T: float):
    law = min_jerk_law(T)

    def ref(t):
        f, fd, fdd = law(t)
        return (tuple(c * f for c in end_ned), tuple(c * fd for c in end_ned),
                tuple(c * fdd for c in end_ned), end_yaw * f, end_yaw * fd)

    return ref


def helix(radius_m: float, climb_m: float, turns: float, T: float):
    """Thesis `spirală(t)`: one climbing turn, starting at the hover point."""
    law = min_jerk_law(T)

    def ref(t):
        f, fd, fdd = law(t)
        th, thd, thdd = 2 * math.pi * turns * f, 2 * math.pi * turns * fd, \
            2 * math.pi * turns * fdd
        c, s = math.cos(th), math.sin(th)
        p = (radius_m * (c - 1.0), radius_m * s, -climb_m * f)
        v = (-radius_m * s * thd, radius_m * c * thd, -climb_m * fd)
        a = (-radius_m * (c * thd**2 + s * thdd), radius_m * (-s * thd**2 + c * thdd),
             -climb_m * fdd)
        return p, v, a, 0.0, 0.0

    return ref


def test_line_4_7_with_linie_gains_within_thesis_accuracy():
    v = hover_vehicle(VehicleConfig(noise=False, gains="linie"))
    r = fly_reference(v, line((1.0, 1.0, -2.2), 0.0, 5.0), 5.0)
    assert r.path_length_m == pytest.approx(math.sqrt(1 + 1 + 2.2**2), rel=1e-3)
    assert 100 * r.rms_error_m / r.path_length_m <= 0.37
    assert 100 * r.final_error_m / r.path_length_m <= 0.37


def test_altitude_and_yaw_move_4_3():
    v = hover_vehicle(VehicleConfig(noise=False, gains="linie"))
    r = fly_reference(v, line((0.0, 0.0, -2.2), 1.0, 5.0), 5.0, tail_s=4.0)
    assert 100 * r.rms_error_m / r.path_length_m <= 0.37
    assert r.final_error_m < 0.01
    # yaw with the linie gains (K_p 4, K_d 0.1) is lightly damped but gets to 1 rad
    assert r.true_yaw_rad[-1] == pytest.approx(1.0, abs=0.05)


def test_spiral_with_spirala_gains():
    v = hover_vehicle(VehicleConfig(noise=False, gains="spirala"))
    r = fly_reference(v, helix(1.0, 2.2, 1.0, 10.0), 10.0)
    assert r.path_length_m > 6.0
    assert 100 * r.rms_error_m / r.path_length_m <= 0.37
    assert r.error_m.max() < 0.05


def test_hover_thrust_equals_weight_and_power_is_about_190_w():
    v = hover_vehicle(VehicleConfig(noise=False))
    v.step(500)
    af = load_airframe()
    assert sum(v.rotor_thrusts) == pytest.approx(af.frame.mass_kg * GRAVITY_M_S2, rel=2e-3)
    power = v.battery.state.voltage_v * v.battery.state.current_a
    assert 171.0 <= power <= 209.0  # 190 W +- 10 %


def test_free_fall_with_motors_off():
    v = hover_vehicle(VehicleConfig(noise=False), altitude_m=60.0, settle_s=3.0)
    assert v.commands.disarm(force=True).accepted
    v.step(75)  # 0.3 s: the motors spin down (30 ms lag)
    assert max(v.rotor_speeds) < 20.0
    vd0, d0 = v.true_velocity_ned_m_s[2], v.true_position_ned_m[2]
    v.step(250)
    # level fall, quadratic drag on the top area: v' = g - k v^2, integrated exactly over 1 s
    k = rigid_body.BodyConstants.of(load_airframe()).drag_z_per_mass_1_m
    v_terminal = math.sqrt(GRAVITY_M_S2 / k)
    a0 = math.atanh(vd0 / v_terminal)
    a1 = a0 + GRAVITY_M_S2 / v_terminal * 1.0
    vd1 = v_terminal * math.tanh(a1)
    d1 = d0 + v_terminal**2 / GRAVITY_M_S2 * math.log(math.cosh(a1) / math.cosh(a0))
    assert v.true_velocity_ned_m_s[2] == pytest.approx(vd1, rel=2e-3)
    assert v.true_position_ned_m[2] == pytest.approx(d1, abs=0.01)
    assert v.modes.mode == FlightMode.GUIDED and not v.armed


def test_tracking_is_deterministic_for_a_seed():
    a = hover_vehicle(VehicleConfig(noise=True, seed=3), settle_s=1.0)
    b = hover_vehicle(VehicleConfig(noise=True, seed=3), settle_s=1.0)
    c = hover_vehicle(VehicleConfig(noise=True, seed=4), settle_s=1.0)
    assert a.x == b.x
    assert a.x != c.x
    assert np.isfinite(a.x).all()
