"""Energy of a trajectory (companion.planning.energy): fast flatness estimate and SITL flight.

Reference values come from the SITL's own pieces (airframe, mixer, aero power law) evaluated
independently here, or from closed-form cases (hover, steady level flight: aero.level_flight).
The estimate against SITL flights per mission, with wind and noise: test_energy_vs_sitl.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.planning.energy import (
    EnergyEstimate,
    TrajectorySamples,
    enu_to_ned,
    estimate_energy_faithful,
    estimate_energy_fast,
    hover_power_w,
    mix_vectorised,
    ned_to_enu,
    yaw_enu_to_ned,
)
from companion.planning.errors import InvalidInput
from companion.planning.timing import plan_min_derivative
from firmware_sitl import aero, motors
from firmware_sitl.airframe import GRAVITY_M_S2, load_airframe

pytestmark = pytest.mark.unit

AF = load_airframe()
K = aero.AeroConstants.of(AF)
WAYPOINTS = np.array([[0.0, 0.0, 3.0], [20.0, 10.0, 3.0], [30.0, -5.0, 4.0], [10.0, -15.0, 3.5]])


def _hover(duration_s: float = 6.0, n: int = 1501):
    t = np.linspace(0.0, duration_s, n)
    zero = np.zeros((n, 3))
    return t, zero + [5.0, -2.0, 3.0], zero, zero


@pytest.fixture(scope="module")
def min_snap_flight() -> tuple[TrajectorySamples, EnergyEstimate, EnergyEstimate]:
    poly = plan_min_derivative(WAYPOINTS, 4, 10.0, 1.5)
    samples = TrajectorySamples.from_polynomial(poly)
    return samples, samples.fast(), samples.faithful()


def test_hover_power_is_the_sitl_airframe_momentum_theory_value():
    p = AF.power
    per_rotor = AF.frame.mass_kg * GRAVITY_M_S2 / 4.0
    ideal = per_rotor**1.5 / math.sqrt(2.0 * p.air_density_kg_m3 * AF.rotor.disk_area_m2)
    expected = p.avionics_power_w + 4.0 * ideal / (p.figure_of_merit * p.motor_esc_efficiency)
    assert hover_power_w() == pytest.approx(expected, rel=1e-9)  # Glauert's Newton solve
    assert 185.0 < expected < 200.0  # GUIDE 3: ~190 W for the 1.54 kg F450, 10" props


def test_hover_fast_gives_hover_power_and_energy():
    t, p, v, a = _hover()
    est = estimate_energy_fast(t, p, v, a)
    assert est.mean_power_w == pytest.approx(hover_power_w(), rel=1e-9)
    assert est.peak_power_w == pytest.approx(hover_power_w(), rel=1e-9)
    assert est.energy_wh == pytest.approx(hover_power_w() * 6.0 / 3600.0, rel=1e-9)
    assert est.duration_s == pytest.approx(6.0)
    assert est.max_tilt_rad == pytest.approx(0.0, abs=1e-12)
    assert est.saturated_fraction == 0.0


def test_hover_faithful_gives_hover_power():
    t, p, v, a = _hover()
    est = estimate_energy_faithful(t, p, v, a)
    assert est.method == "faithful"
    assert est.mean_power_w == pytest.approx(hover_power_w(), rel=2e-3)
    assert est.rms_error_m < 0.05


def test_fast_and_faithful_agree_on_a_smooth_min_snap_flight(min_snap_flight):
    _, fast, flown = min_snap_flight
    assert fast.duration_s == pytest.approx(flown.duration_s, abs=0.01)
    assert fast.mean_power_w == pytest.approx(flown.mean_power_w, rel=0.02)
    assert fast.energy_wh == pytest.approx(flown.energy_wh, rel=0.02)
    assert fast.peak_power_w == pytest.approx(flown.peak_power_w, rel=0.05)
    assert flown.rms_error_m < 0.2
    # flying at a few m/s costs less than hovering (translational lift, GUIDE 3), the
    # accelerations more: the peak is above hover
    assert fast.mean_power_w < hover_power_w() - 3.0
    assert fast.peak_power_w > hover_power_w()


def test_faster_flight_of_the_same_path_costs_less_energy_and_more_peak_power():
    """Forward flight: the a_max 2 flight (5.5 m/s peak, 19 s) draws less mean power and
    about half the energy of the a_max 0.5 one (2.8 m/s, 39 s), but a higher peak."""
    fast, flown = [], []
    for a_max in (0.5, 2.0):
        samples = TrajectorySamples.from_polynomial(plan_min_derivative(WAYPOINTS, 3, 10.0,
                                                                        a_max))
        fast.append(samples.fast())
        flown.append(samples.faithful())
    for est in (fast, flown):
        assert est[1].mean_power_w < est[0].mean_power_w - 3.0
        assert est[1].energy_wh < 0.6 * est[0].energy_wh
        assert est[1].peak_power_w > est[0].peak_power_w + 1.0
    for a, b in zip(fast, flown, strict=True):
        assert a.energy_wh == pytest.approx(b.energy_wh, rel=0.01)


def test_snap_and_finite_differences_give_the_same_energy(min_snap_flight):
    samples, with_snap, _ = min_snap_flight
    without = estimate_energy_fast(samples.t_s, samples.position_m, samples.velocity_m_s,
                                   samples.acceleration_m_s2, samples.jerk_m_s3)
    no_jerk = estimate_energy_fast(samples.t_s, samples.position_m, samples.velocity_m_s,
                                   samples.acceleration_m_s2)
    assert without.energy_wh == pytest.approx(with_snap.energy_wh, rel=1e-5)
    assert no_jerk.energy_wh == pytest.approx(with_snap.energy_wh, rel=1e-5)
    np.testing.assert_allclose(without.power_w, with_snap.power_w, rtol=1e-4)


def _level_tilt(speed_m_s: float, forward_force_n: float) -> tuple[float, float]:
    """Tilt (rad) and thrust (N) of level flight at airspeed V with an extra forward force
    m a: the fixed point of aero.level_flight's balance, written independently (scalar)."""
    h, w, theta = 0.5 * K.air_density_kg_m3, AF.weight_n, 0.0
    for _ in range(60):
        drag_x = h * K.drag_area_x_m2 * (speed_m_s * math.cos(theta)) ** 2
        drag_z = h * K.drag_area_z_m2 * (speed_m_s * math.sin(theta)) ** 2
        horizontal = forward_force_n + drag_x * math.cos(theta) + drag_z * math.sin(theta)
        vertical = w - drag_x * math.sin(theta) + drag_z * math.cos(theta)
        theta = math.atan2(horizontal, vertical)
    return theta, math.hypot(horizontal, vertical)


def _uniform_rotor_power(speed_m_s: float, tilt_rad: float, thrust_n: float) -> float:
    rotor = aero.rotor_power_w(thrust_n / 4.0, speed_m_s * math.sin(tilt_rad),
                               speed_m_s * math.cos(tilt_rad), *K.rotor_args)
    return AF.power.avionics_power_w + 4.0 * rotor


@pytest.mark.parametrize("speed", [4.0, 8.0, 12.0, 15.0])
def test_constant_velocity_is_steady_level_flight_with_quadratic_drag(speed):
    n = 501
    t = np.linspace(0.0, 5.0, n)
    vel = np.tile([speed, 0.0, 0.0], (n, 1))
    pos = np.column_stack((speed * t, np.zeros(n), np.full(n, 3.0)))
    est = estimate_energy_fast(t, pos, vel, np.zeros((n, 3)))
    tilt, thrust = _level_tilt(speed, 0.0)
    assert est.mean_power_w == pytest.approx(_uniform_rotor_power(speed, tilt, thrust),
                                             rel=1e-9)
    assert est.max_tilt_rad == pytest.approx(tilt, rel=1e-9)
    curve = aero.level_flight(K, AF.frame.mass_kg, speed)
    assert est.mean_power_w == pytest.approx(float(curve["power_w"][0]), rel=1e-6)


def test_constant_horizontal_acceleration_tilts_and_raises_thrust():
    n, acc = 201, 3.0
    t = np.linspace(0.0, 2.0, n)
    a = np.tile([0.0, acc, 0.0], (n, 1))  # ENU: north
    v = np.column_stack((np.zeros(n), acc * t, np.zeros(n)))
    p = np.column_stack((np.zeros(n), 0.5 * acc * t**2, np.zeros(n)))
    est = estimate_energy_fast(t, p, v, a)
    expected = [_uniform_rotor_power(acc * ti, *_level_tilt(acc * ti, AF.frame.mass_kg * acc))
                for ti in t]
    # the tilt grows with the drag: a small pitch acceleration, rotor thrusts a hair apart
    np.testing.assert_allclose(est.power_w, expected, rtol=1e-5)


def test_wind_is_airspeed_for_the_estimate():
    n = 501
    t = np.linspace(0.0, 5.0, n)
    zero = np.zeros((n, 3))
    hover_in_wind = estimate_energy_fast(t, zero, zero, zero, wind_m_s=[0.0, 8.0, 0.0])
    still = float(aero.level_flight(K, AF.frame.mass_kg, 8.0)["power_w"][0])
    assert hover_in_wind.mean_power_w == pytest.approx(still, rel=1e-6)
    assert hover_in_wind.mean_power_w < 0.9 * hover_power_w()
    vel = np.tile([10.0, 0.0, 0.0], (n, 1))  # east at 10 m/s over the ground
    pos = np.column_stack((10.0 * t, np.zeros(n), np.full(n, 3.0)))
    head = estimate_energy_fast(t, pos, vel, zero, wind_m_s=[-5.0, 0.0, 0.0])
    tail = estimate_energy_fast(t, pos, vel, zero, wind_m_s=[5.0, 0.0, 0.0])
    for est, airspeed in ((head, 15.0), (tail, 5.0)):
        curve = aero.level_flight(K, AF.frame.mass_kg, airspeed)
        assert est.mean_power_w == pytest.approx(float(curve["power_w"][0]), rel=1e-6)
    ned = estimate_energy_fast(t, enu_to_ned(pos), enu_to_ned(vel), zero, frame="ned",
                               wind_m_s=enu_to_ned(np.array([-5.0, 0.0, 0.0])))
    assert ned.energy_wh == pytest.approx(head.energy_wh, rel=1e-12)
    with pytest.raises(InvalidInput) as info:
        estimate_energy_fast(t, pos, vel, zero, wind_m_s=[1.0, np.nan, 0.0])
    assert info.value.field == "wind_m_s"


def test_frames_enu_and_ned_give_the_same_estimate(min_snap_flight):
    samples, enu, _ = min_snap_flight
    ned = estimate_energy_fast(samples.t_s, enu_to_ned(samples.position_m),
                               enu_to_ned(samples.velocity_m_s),
                               enu_to_ned(samples.acceleration_m_s2),
                               enu_to_ned(samples.jerk_m_s3), yaw_rad=np.zeros(len(samples.t_s)),
                               frame="ned", snap_m_s4=enu_to_ned(samples.snap_m_s4))
    assert ned.energy_wh == pytest.approx(enu.energy_wh, rel=1e-12)
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(enu_to_ned(v), [[2.0, 1.0, -3.0]])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)
    assert float(yaw_enu_to_ned(np.pi / 2)) == pytest.approx(0.0)  # ENU north = NED 0


def test_yaw_turn_in_hover_costs_almost_nothing():
    n = 2001
    t = np.linspace(0.0, 8.0, n)
    yaw = np.pi * (1.0 - np.cos(np.pi * t / 8.0)) / 2.0  # 0 → π, rest to rest
    zero = np.zeros((n, 3))
    est = estimate_energy_fast(t, zero, zero, zero, yaw_rad=yaw)
    assert est.mean_power_w == pytest.approx(hover_power_w(), rel=1e-3)


def test_vectorised_mixer_matches_the_sitl_mixer():
    rc = motors.RotorConstants.of(AF)
    rng = np.random.default_rng(7)
    thrust = rng.uniform(1.0, 32.0, 500)
    torque = rng.normal(scale=[0.6, 0.6, 0.3], size=(500, 3))
    ours = mix_vectorised(thrust, torque, rc)
    theirs = np.array([motors.mix(float(thrust[i]), tuple(torque[i]), rc) for i in range(500)])
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


def test_two_column_input_is_horizontal_flight():
    poly = plan_min_derivative(WAYPOINTS[:, :2], 4, 10.0, 1.0)
    s = TrajectorySamples.from_polynomial(poly)
    flat = estimate_energy_fast(s.t_s, s.position_m, s.velocity_m_s, s.acceleration_m_s2)
    pad = np.zeros((len(s.t_s), 1))
    three = estimate_energy_fast(s.t_s, np.hstack((s.position_m, pad)),
                                 np.hstack((s.velocity_m_s, pad)),
                                 np.hstack((s.acceleration_m_s2, pad)))
    assert flat.energy_wh == pytest.approx(three.energy_wh, rel=1e-12)


def test_held_plan_densifies_exactly():
    dt = 1.0
    u = np.array([[1.0, 0.5], [0.0, 0.0], [-1.0, -0.5], [0.0, 0.0]])  # last: at rest
    r, v = [np.zeros(2)], [np.zeros(2)]
    for k in range(3):
        r.append(r[-1] + v[-1] * dt + 0.5 * u[k] * dt**2)
        v.append(v[-1] + u[k] * dt)
    t = dt * np.arange(4)
    s = TrajectorySamples.from_held(t, np.array(r), np.array(v), u)
    knots = np.searchsorted(s.t_s, t)
    np.testing.assert_allclose(s.position_m[knots], r, atol=1e-12)
    np.testing.assert_allclose(s.velocity_m_s[knots], v, atol=1e-12)
    est = s.fast()
    assert est.duration_s == pytest.approx(3.0)
    assert est.mean_power_w > hover_power_w()
    assert est.saturated_fraction == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"t_s": [0.0, 0.0, 1.0]}, "t_s"),
        ({"t_s": [0.0]}, "t_s"),
        ({"pos_m": np.full((3, 3), np.nan)}, "pos_m[0]"),
        ({"vel_m_s": np.zeros((2, 3))}, "vel_m_s"),
        ({"acc_m_s2": np.zeros((3, 4))}, "acc_m_s2"),
        ({"acc_m_s2": np.tile([0.0, 0.0, -GRAVITY_M_S2], (3, 1))}, "acc_m_s2"),  # free fall
        ({"yaw_rad": [0.0, 1.0]}, "yaw"),
        ({"frame": "nwu"}, "frame"),
        ({"t_s": "abc"}, "t_s"),
    ],
)
def test_bad_input_raises_typed_errors(kwargs, field):
    args = {"t_s": [0.0, 0.5, 1.0], "pos_m": np.zeros((3, 3)), "vel_m_s": np.zeros((3, 3)),
            "acc_m_s2": np.zeros((3, 3))}
    args.update(kwargs)
    with pytest.raises(InvalidInput) as info:
        estimate_energy_fast(**args)
    assert info.value.field == field
    assert info.value.to_dict()["cause"] == "invalid_input"


def test_faithful_refuses_bad_input_before_flying():
    with pytest.raises(InvalidInput):
        estimate_energy_faithful([0.0, 1.0], np.zeros((2, 3)), np.zeros((2, 3)),
                                 np.zeros((2, 3)), setpoint_rate_hz=0.0)
    with pytest.raises(InvalidInput):
        estimate_energy_faithful([1.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)),
                                 np.zeros((2, 3)))


def _flat_of_polynomial(poly, t):
    from companion.planning.energy import flat_state

    pos, vel, acc, jerk = poly.sample_all(t)
    snap = poly.sample(t, 4)
    ned = [enu_to_ned(x[:, :3]) for x in (pos, vel, acc, jerk, snap)]
    yaw = yaw_enu_to_ned(pos[:, 3])
    return ned, yaw, flat_state(t, ned[1], ned[2], ned[3], ned[4], yaw, AF)


@pytest.fixture(scope="module")
def yawing_flight():
    waypoints = np.array([[0.0, 0.0, 3.0], [4.0, 3.0, 4.0], [8.0, -1.0, 3.5]])
    return plan_min_derivative(waypoints, 4, 5.0, 2.0, yaw_rad=np.array([0.0, 1.0, -0.5]))


def test_flat_body_rates_match_the_derivative_of_the_attitude(yawing_flight):
    t = np.arange(0.0, yawing_flight.duration_s, 0.002)
    _, _, state = _flat_of_polynomial(yawing_flight, t)
    rot = state.rotation
    skew = np.einsum("nji,njk->nik", rot, np.gradient(rot, t, axis=0))  # Rᵀ Ṙ = [ω]×
    omega = np.column_stack((skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]))
    np.testing.assert_allclose(omega[2:-2], state.rates_frd_rad_s[2:-2], atol=1e-4)
    assert np.max(np.abs(state.rates_frd_rad_s)) > 0.3  # the case does rotate
    gram = np.einsum("nij,nik->njk", rot, rot)  # RᵀR = I: a rotation at every sample
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-12)


def test_flat_rotor_thrusts_fly_the_sitl_rigid_body_open_loop(yawing_flight):
    """Feed the flatness rotor thrusts, unaltered, to the SITL's own motors and rigid body."""
    from firmware_sitl import rigid_body

    dt = 0.004
    n = int(yawing_flight.duration_s / dt)
    t_k = dt * np.arange(n + 1)
    (pos, vel, _, _, _), yaw, at_knots = _flat_of_polynomial(yawing_flight, t_k)
    _, _, mid = _flat_of_polynomial(yawing_flight, t_k[:-1] + dt / 2)  # zero-order hold
    rot = at_knots.rotation[0]
    w = math.sqrt(1.0 + np.trace(rot)) / 2.0
    quat = (w, (rot[2, 1] - rot[1, 2]) / (4 * w), (rot[0, 2] - rot[2, 0]) / (4 * w),
            (rot[1, 0] - rot[0, 1]) / (4 * w))
    x = (*pos[0], *vel[0], *quat, *at_knots.rates_frd_rad_s[0])
    rc, body = motors.RotorConstants.of(AF), rigid_body.BodyConstants.of(AF)
    worst = 0.0
    for i in range(n):
        thrust, torque = motors.wrench(motors.speeds_for_thrusts(tuple(mid.rotor_thrust_n[i]), rc),
                                       rc)
        x = rigid_body.step(x, thrust, torque, body, dt)
        worst = max(worst, float(np.linalg.norm(np.array(x[:3]) - pos[i + 1])))
    assert worst < 0.01  # m, over ~8 s open loop
    assert math.remainder(rigid_body.yaw_of(x) - yaw[-1], math.tau) == pytest.approx(0.0, abs=1e-3)
