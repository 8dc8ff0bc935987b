"""The planner's fast energy estimate against SITL flights, per mission, within 3 % (issue 11).

Each mission is flown through the in-process SITL (companion.planning.energy's faithful
estimate: take-off, settle, then the reference streamed at 250 Hz; energy from the battery) with
sensor noise off and on, in still air and in a 5 m/s wind the autopilot is not told about. The
fast estimate is differential flatness with the same aero law (firmware_sitl/aero.py) and the
same wind. Measured when written: every case within 0.2 %, but the 12 m/s leg into the 5 m/s
wind (−0.7 %: the autopilot, not knowing the wind, ends the leg ~3 m behind its reference).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.planning.energy import TrajectorySamples
from companion.planning.timing import plan_min_derivative

pytestmark = pytest.mark.unit

TOLERANCE = 0.03
ALTITUDE_M = 10.0


def straight_leg(length_m: float, speed_m_s: float, accel_m_s2: float = 2.5,
                 climb_ratio: float = 0.0, dt_s: float = 0.004) -> TrajectorySamples:
    """East (ENU) over ``length_m`` at ``speed_m_s``: smooth (1 − cos) acceleration, cruise,
    deceleration; optionally climbing ``climb_ratio`` m per m along the way."""
    ramp = speed_m_s / accel_m_s2
    ramp_m = 0.5 * speed_m_s * ramp
    cruise = (length_m - 2.0 * ramp_m) / speed_m_s
    total = 2.0 * ramp + cruise
    t = np.arange(0.0, total + 1e-9, dt_s)
    w = 2.0 * math.pi

    def ramp_up(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = tt / ramp
        return (speed_m_s * ramp * (0.5 * s * s + (np.cos(w * s) - 1.0) / (w * w)),
                speed_m_s * (s - np.sin(w * s) / w), speed_m_s / ramp * (1.0 - np.cos(w * s)))

    x, v, a = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    up, mid, down = t < ramp, (t >= ramp) & (t < ramp + cruise), t >= ramp + cruise
    x[up], v[up], a[up] = ramp_up(t[up])
    x[mid], v[mid] = ramp_m + speed_m_s * (t[mid] - ramp), speed_m_s
    xr, vr, ar = ramp_up(total - t[down])
    x[down], v[down], a[down] = length_m - xr, vr, -ar
    d = np.array([1.0, 0.0, climb_ratio]) / math.hypot(1.0, climb_ratio)
    return TrajectorySamples(t, x[:, None] * d + [0.0, 0.0, ALTITUDE_M], v[:, None] * d,
                             a[:, None] * d, np.gradient(a, t)[:, None] * d)


def square(side_m: float = 40.0) -> TrajectorySamples:
    corners = np.array([[0.0, 0.0], [side_m, 0.0], [side_m, side_m], [0.0, side_m], [0.0, 0.0]])
    waypoints = np.column_stack((corners, np.full(5, ALTITUDE_M)))
    return TrajectorySamples.from_polynomial(plan_min_derivative(waypoints, 4, 8.0, 2.5))


def vertical_climb(height_m: float = 20.0) -> TrajectorySamples:
    waypoints = np.array([[0.0, 0.0, ALTITUDE_M], [0.0, 0.0, ALTITUDE_M + height_m]])
    return TrajectorySamples.from_polynomial(plan_min_derivative(waypoints, 4, 3.0, 2.0))


MISSIONS = {
    "straight 200 m at 12 m/s": lambda: straight_leg(200.0, 12.0),
    "40 m square, min snap": square,
    "vertical climb 20 m": vertical_climb,
    "climbing leg 150 m at 8 m/s": lambda: straight_leg(150.0, 8.0, climb_ratio=0.15),
}
WINDS = {"still air": None, "5 m/s from the east": np.array([-5.0, 0.0, 0.0]),
         "5 m/s from the south": np.array([0.0, 5.0, 0.0])}
CROSSWIND_MISSIONS = ("straight 200 m at 12 m/s", "40 m square, min snap")
CASES = [(m, w, noise) for m in MISSIONS for w in WINDS for noise in (False, True)
         if w != "5 m/s from the south" or (noise and m in CROSSWIND_MISSIONS)]


@pytest.fixture(scope="module")
def samples() -> dict[str, TrajectorySamples]:
    return {name: build() for name, build in MISSIONS.items()}


@pytest.mark.parametrize(("mission", "wind", "noise"), CASES)
def test_fast_estimate_matches_the_sitl_battery(samples, mission, wind, noise):
    s = samples[mission]
    w = WINDS[wind]
    fast = s.fast(wind_m_s=w)
    flown = s.faithful(noise=noise, wind_m_s=w, hover_altitude_m=float(s.position_m[0, 2]))
    # it did fly the mission: GPS bias with noise; in a wind the autopilot's PD (no integrator,
    # drag fed forward at the ground velocity) lags ~1 m behind into a 17 m/s airspeed
    assert flown.rms_error_m < (2.5 if noise else 1.5 if w is not None else 0.3)
    print(f"{mission}, {wind}, noise {noise}: fast {fast.energy_wh:.4f} Wh, SITL "
          f"{flown.energy_wh:.4f} Wh ({100 * (fast.energy_wh / flown.energy_wh - 1):+.2f} %), "
          f"rms {flown.rms_error_m:.2f} m")
    assert fast.energy_wh == pytest.approx(flown.energy_wh, rel=TOLERANCE)
    assert fast.mean_power_w == pytest.approx(flown.mean_power_w, rel=TOLERANCE)


def test_wind_changes_the_estimate_as_it_changes_the_flight(samples):
    """Both see a headwind at 12 m/s (airspeed 17) cost more than still air, and a tailwind
    (airspeed 7, near minimum power) cost less: the model is not hover × time."""
    s = samples["straight 200 m at 12 m/s"]
    energies = {}
    for name, wind in (("head", [-5.0, 0.0, 0.0]), ("still", None), ("tail", [5.0, 0.0, 0.0])):
        energies[name] = (s.fast(wind_m_s=wind).energy_wh,
                          s.faithful(wind_m_s=wind, hover_altitude_m=ALTITUDE_M).energy_wh)
    for i in (0, 1):
        assert energies["head"][i] > 1.1 * energies["still"][i] > 1.1 * energies["tail"][i]


def test_coarse_planner_grid_keeps_the_estimate(samples):
    """The companion estimates on a 20 ms grid (companion/planner.py): same energy within 0.2 %."""
    poly = plan_min_derivative(np.array([[0.0, 0.0, ALTITUDE_M], [40.0, 0.0, ALTITUDE_M],
                                         [40.0, 40.0, ALTITUDE_M], [0.0, 40.0, ALTITUDE_M],
                                         [0.0, 0.0, ALTITUDE_M]]), 4, 8.0, 2.5)
    fine = samples["40 m square, min snap"].fast(wind_m_s=[0.0, 5.0, 0.0])
    coarse = TrajectorySamples.from_polynomial(poly, 0.02).fast(wind_m_s=[0.0, 5.0, 0.0])
    assert coarse.energy_wh == pytest.approx(fine.energy_wh, rel=0.002)
