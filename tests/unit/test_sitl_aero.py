"""Forward-flight power and quadratic drag in the SITL (firmware_sitl/aero.py, rigid_body, wind).

The power curve is measured from the SITL battery while the vehicle flies (in-process lockstep,
noise off): take-off, then a reference that accelerates smoothly to a ground speed and cruises.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sitl import aero, rigid_body
from firmware_sitl.airframe import GRAVITY_M_S2, load_airframe
from firmware_sitl.power import PowerModel
from firmware_sitl.track import fly_reference, hover_vehicle
from firmware_sitl.vehicle import Vehicle, VehicleConfig
from firmware_sitl.wind import Wind, WindSettings, settings_for_velocity

pytestmark = pytest.mark.unit

AF = load_airframe()
K = aero.AeroConstants.of(AF)
CRUISE_S = 5.0  # measured window, after 2 s of settling at the cruise speed


def _cruise_reference(speed_m_s: float, accel_m_s2: float = 2.5):
    """North at ``speed_m_s`` after a smooth (1 − cos) acceleration; (reference, ramp time)."""
    ramp = max(speed_m_s / accel_m_s2, 1e-9)

    def reference(t: float):
        if t >= ramp:
            return ((speed_m_s * (0.5 * ramp + t - ramp), 0.0, 0.0), (speed_m_s, 0.0, 0.0),
                    (0.0, 0.0, 0.0), 0.0, 0.0)
        s, w = t / ramp, 2.0 * math.pi
        x = speed_m_s * ramp * (0.5 * s * s + (math.cos(w * s) - 1.0) / (w * w))
        v = speed_m_s * (s - math.sin(w * s) / w)
        a = speed_m_s / ramp * (1.0 - math.cos(w * s))
        return (x, 0.0, 0.0), (v, 0.0, 0.0), (a, 0.0, 0.0), 0.0, 0.0

    return reference, ramp


def cruise_power_w(ground_speed_m_s: float, wind: WindSettings | None = None,
                   noise: bool = False) -> float:
    """Mean electrical power (W, SITL battery V·I) in level cruise at a ground speed north."""
    v = hover_vehicle(VehicleConfig(noise=noise), settle_s=2.0)
    if wind is not None:
        for name, value in (("SIM_WIND_SPD", wind.speed_m_s),
                            ("SIM_WIND_DIR", wind.from_direction_deg),
                            ("SIM_WIND_DIR_Z", wind.vertical_direction_deg),
                            ("SIM_WIND_TURB", wind.turbulence_m_s)):
            v.params.set(name, value, persist=False)
        v.step(int(4.0 / v.STEP_S))  # settle against the wind
    reference, ramp = _cruise_reference(ground_speed_m_s)
    track = fly_reference(v, reference, ramp + 2.0 + CRUISE_S, tail_s=0.0)
    window = track.t_s > ramp + 2.0
    assert np.max(track.error_m[window]) < 0.5  # it does fly the reference
    return float(np.mean(track.power_w[window]))


@pytest.fixture(scope="module")
def power_curve() -> dict[float, float]:
    return {s: cruise_power_w(s) for s in (0.0, 3.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 14.0,
                                           15.0)}


# -- the rotor law ----

def _induced_velocity(thrust_n: float, v_through: float, v_inplane: float) -> float:
    """Back out v_i from the compiled power law (its other terms are closed form)."""
    power = aero.rotor_power_w(thrust_n, v_through, v_inplane, *K.rotor_args)
    ratio = thrust_n / K.hover_thrust_n
    mu = v_inplane / (math.sqrt(thrust_n / K.k_f_n_s2) * K.tip_radius_m)
    profile = K.profile_hover_w * ratio**1.5 * (1.0 + aero.PROFILE_MU_FACTOR * mu * mu)
    return (power * K.motor_esc_efficiency - thrust_n * v_through - profile) / (
        K.induced_factor * thrust_n)


@pytest.mark.parametrize("thrust_n", [2.0, K.hover_thrust_n, 7.0])
@pytest.mark.parametrize(("v_through", "v_inplane"),
                         [(0.0, 3.0), (1.5, 8.0), (3.0, 0.0), (-1.0, 12.0), (4.0, 15.0),
                          (-2.0, 0.5)])
def test_glauert_inflow_satisfies_its_equation(thrust_n, v_through, v_inplane):
    vh2 = thrust_n / (2.0 * K.air_density_kg_m3 * K.disk_area_m2)
    vi = _induced_velocity(thrust_n, v_through, v_inplane)
    # v_i = v_h^2 / sqrt(Vt^2 + (Vn + v_i)^2)
    assert vi == pytest.approx(vh2 / math.hypot(v_inplane, v_through + vi), rel=1e-6)
    assert vi > 0.0
    if v_through >= 0.0:  # climb or forward flight: less induced velocity than in hover
        assert vi <= math.sqrt(vh2) * (1.0 + 1e-9)


def test_rotor_law_reduces_to_momentum_theory_in_hover():
    t = K.hover_thrust_n
    vh = math.sqrt(t / (2.0 * K.air_density_kg_m3 * K.disk_area_m2))
    assert _induced_velocity(t, 0.0, 0.0) == pytest.approx(vh, rel=1e-9)
    ideal = t**1.5 / math.sqrt(2.0 * K.air_density_kg_m3 * K.disk_area_m2)
    hover = ideal / (AF.power.figure_of_merit * AF.power.motor_esc_efficiency)
    assert aero.rotor_power_w(t, 0.0, 0.0, *K.rotor_args) == pytest.approx(hover, rel=1e-9)
    pm = PowerModel.of(AF)
    total = pm.electrical_power_w((t,) * 4, armed=True)
    assert total == pytest.approx(4.0 * hover + AF.power.avionics_power_w, rel=1e-9)
    assert total == pytest.approx(190.0, rel=0.10)
    # axial climb: the exact momentum-theory solution v_i = -Vc/2 + sqrt(Vc^2/4 + v_h^2)
    climb = 3.0
    axial = -climb / 2.0 + math.sqrt(climb**2 / 4.0 + vh**2)
    assert _induced_velocity(t, climb, 0.0) == pytest.approx(axial, rel=1e-9)


def test_compiled_vehicle_power_uses_the_body_z_axis_as_thrust_direction():
    """Pitched 10 deg nose down flying north at 8 m/s: the disk sees V sin α = V sin 10 deg."""
    pm, t = PowerModel.of(AF), K.hover_thrust_n
    pitch = math.radians(-10.0)
    q = rigid_body.quaternion_from_euler(0.0, pitch, 0.0)
    got = pm.electrical_power_w((t,) * 4, True, (8.0, 0.0, 0.0), q)
    through, inplane = 8.0 * math.sin(-pitch), 8.0 * math.cos(pitch)
    want = K.avionics_w + 4.0 * aero.rotor_power_w(t, through, inplane, *K.rotor_args)
    assert got == pytest.approx(want, rel=1e-12)
    thrust_direction_ned = (-math.sin(pitch), 0.0, -math.cos(pitch))  # -z body
    vn, vt = aero.disk_inflow_m_s([8.0, 0.0, 0.0], thrust_direction_ned)
    assert (float(vn), float(vt)) == pytest.approx((through, inplane), rel=1e-12)


# -- drag in the rigid body ----

def test_rigid_body_drag_is_quadratic_on_the_airspeed():
    body = rigid_body.BodyConstants.of(AF)
    x0 = rigid_body.initial_state()
    moving = x0[:3] + (10.0, 0.0, 0.0) + x0[6:]
    dt = 1e-4
    # no thrust: dv/dt = g e_z + drag/m; drag on body x = -k_x |u| u
    x1 = rigid_body.step(moving, 0.0, (0.0, 0.0, 0.0), body, dt)
    assert (x1[3] - 10.0) / dt == pytest.approx(-body.drag_x_per_mass_1_m * 100.0, rel=1e-3)
    # the same airspeed from a 10 m/s south wind on a vehicle at rest: same force, other sign
    x2 = rigid_body.step(x0, 0.0, (0.0, 0.0, 0.0), body, dt, (10.0, 0.0, 0.0))
    assert x2[3] / dt == pytest.approx(body.drag_x_per_mass_1_m * 100.0, rel=1e-3)
    # moving with the air: no drag
    x3 = rigid_body.step(moving, 0.0, (0.0, 0.0, 0.0), body, dt, (10.0, 0.0, 0.0))
    assert x3[3] == pytest.approx(10.0, abs=1e-12)
    # the accelerometer reads the same drag
    f = rigid_body.specific_force_body(x0, 0.0, body, (10.0, 0.0, 0.0))
    assert f[0] == pytest.approx(body.drag_x_per_mass_1_m * 100.0, rel=1e-12)
    k = 0.5 * AF.power.air_density_kg_m3 * AF.aero.drag_area_front_m2 / AF.frame.mass_kg
    assert body.drag_x_per_mass_1_m == pytest.approx(k)
    assert aero.body_drag_n(K, (10.0, 0.0, 0.0))[0] == pytest.approx(-k * 100.0 * AF.frame.mass_kg)


# -- wind ----

def test_wind_settings_follow_arducopter_conventions():
    north = WindSettings(5.0, 0.0)  # from the north: the air moves south
    assert north.mean_ned_m_s() == pytest.approx((-5.0, 0.0, 0.0))
    east = WindSettings(5.0, 90.0)
    assert east.mean_ned_m_s() == pytest.approx((0.0, -5.0, 0.0), abs=1e-12)
    rising = WindSettings(2.0, 0.0, 90.0)
    assert rising.mean_ned_m_s() == pytest.approx((0.0, 0.0, -2.0), abs=1e-12)
    for w in [(3.0, -4.0, 0.5), (-5.0, 0.0, 0.0), (0.0, 0.0, 0.0)]:
        assert settings_for_velocity(w).mean_ned_m_s() == pytest.approx(w, abs=1e-12)


def test_turbulence_is_seeded_correlated_and_of_the_set_intensity():
    def series(seed: int) -> np.ndarray:
        wind = Wind(seed, WindSettings(5.0, 0.0, 0.0, 2.0))
        return np.array([wind.step(0.004, True) for _ in range(100_000)])  # 400 s

    a, b, c = series(1), series(1), series(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    gust = a - (-5.0, 0.0, 0.0)
    assert np.std(gust[:, 0]) == pytest.approx(2.0, rel=0.3)
    assert np.std(gust[:, 2]) == pytest.approx(1.0, rel=0.3)
    lag = int(1.0 / 0.004)  # 1 s apart the horizontal gust is still correlated (tau 5 s)
    assert np.corrcoef(gust[:-lag, 0], gust[lag:, 0])[0, 1] > 0.6
    calm = Wind(1, WindSettings(5.0, 0.0, 0.0, 2.0))
    assert calm.step(0.004, airborne=False) == pytest.approx((-5.0, 0.0, 0.0))


def test_vehicle_is_deterministic_in_turbulence():
    def fly(seed: int) -> tuple[float, ...]:
        v = Vehicle(VehicleConfig(seed=seed, noise=False))
        v.params.set("SIM_WIND_SPD", 4.0, persist=False)
        v.params.set("SIM_WIND_TURB", 1.5, persist=False)
        v.step(500)
        v.commands.set_mode(4)
        v.commands.arm()
        v.commands.takeoff(5.0)
        v.step(1500)
        return v.x

    assert fly(3) == fly(3)
    assert fly(3) != fly(4)


# -- the must-show: the power curve flown in the SITL ----

def test_sitl_level_flight_power_curve(power_curve):
    hover = power_curve[0.0]
    assert hover == pytest.approx(190.0, rel=0.10)
    speeds = sorted(power_curve)
    best = min(speeds, key=power_curve.get)
    assert 5.0 <= best <= 10.0
    assert 0.75 * hover <= power_curve[best] <= 0.92 * hover  # 8-25 % below hover
    assert power_curve[12.0] < hover < power_curve[14.0] < power_curve[15.0]  # crosses at 13.1
    assert power_curve[15.0] > power_curve[8.0] + 40.0  # drag work: 15 m/s costs more per s
    for s in speeds:  # the SITL flies the model's steady level-flight curve
        model = float(aero.level_flight(K, AF.frame.mass_kg, s)["power_w"][0])
        assert power_curve[s] == pytest.approx(model, rel=0.01), s


def test_airspeed_not_ground_speed_drives_power(power_curve):
    head = cruise_power_w(10.0, WindSettings(5.0, 0.0))  # airspeed 15 m/s
    tail = cruise_power_w(10.0, WindSettings(5.0, 180.0))  # airspeed 5 m/s
    assert head > tail + 40.0
    assert head == pytest.approx(power_curve[15.0], rel=0.01)
    assert tail == pytest.approx(power_curve[5.0], rel=0.01)
    hovering_in_wind = cruise_power_w(0.0, WindSettings(8.0, 270.0))  # airspeed 8 m/s
    assert hovering_in_wind == pytest.approx(power_curve[8.0], rel=0.01)


def test_drag_feed_forward_removes_the_cruise_lag():
    """CTL_FF_DRAG feeds the quadratic drag at the reference velocity forward: at 12 m/s the
    PD alone lags by ~drag / (m K_p), with the feed-forward only the modelling residue is left."""
    lags = []
    for ff in (0, 1):
        v = hover_vehicle(VehicleConfig(noise=False), settle_s=2.0,
                          params={"CTL_FF_DRAG": ff})
        reference, ramp = _cruise_reference(12.0)
        track = fly_reference(v, reference, ramp + 8.0, tail_s=0.0)
        steady = track.t_s > ramp + 5.0
        # the error the PD sees: its clock runs one 4 ms step ahead of the state it flies on
        # (Vehicle._step_once advances time first), so the state at t meets the reference at
        # t + 4 ms (5 cm further at 12 m/s)
        north0 = track.reference_ned_m[0, 0] - reference(0.0)[0][0]
        ref_north = np.array([north0 + reference(t + v.STEP_S)[0][0]
                              for t in track.t_s[steady]])
        behind = ref_north - track.true_ned_m[steady, 0]  # m
        lags.append(float(np.mean(behind)))
    tilt = float(aero.level_flight(K, AF.frame.mass_kg, 12.0)["tilt_rad"][0])
    expected = GRAVITY_M_S2 * math.tan(tilt) / 17.0  # K_p = 17 1/s^2 (spirala), m
    assert lags[0] == pytest.approx(expected, rel=0.1)
    assert abs(lags[1]) < 0.05 * lags[0]
