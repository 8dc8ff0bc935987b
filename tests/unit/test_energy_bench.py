"""The energy bench's pure parts: missions, polyline distance, flight span, medians, --only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecoswarm.energy_bench.metrics import distance_to_polyline, flight_metrics, polyline_ned
from ecoswarm.energy_bench.missions import MISSIONS, by_name
from ecoswarm.energy_bench.report import build_parser, select, table
from ecoswarm.energy_bench.run import Flight, median_flight
from ecoswarm.energy_bench.sitl import Sample

pytestmark = pytest.mark.unit


def test_missions_round_trip_to_gps() -> None:
    names = {m.name for m in MISSIONS}
    assert names == {"square40", "square250", "L", "climb3d", "survey20"}
    assert len(by_name(["survey20"])[0].points_m) == 20
    sq = by_name(["square40"])[0]
    wps = sq.waypoints()
    assert wps[0]["lat"] == pytest.approx(44.418163) and wps[0]["alt_m"] == 10.0
    # 40 m east is ~0.000503 deg of longitude at 44.4 deg north
    assert (wps[1]["lon"] - wps[0]["lon"]) * 111_320 * math.cos(math.radians(44.418)) == \
        pytest.approx(40.0, abs=0.1)
    assert sq.length_m == pytest.approx(160.0)


def test_distance_to_polyline() -> None:
    vertices = np.array([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)])
    pts = np.array([(5.0, 2.0), (12.0, 5.0), (-3.0, -4.0), (10.0, 10.0)])
    assert distance_to_polyline(pts, vertices) == pytest.approx([2.0, 2.0, 5.0, 0.0])


def _sample(t: float, n: float, d: float, e_wh: float, armed: bool, contact: bool,
            ref: tuple | None = None, gps_east_m: float = 0.0) -> Sample:
    """A tick at (n, 0, d) NED whose estimate is ``gps_east_m`` off to the east."""
    return Sample(t, n, 0.0, d, 1.0, 0.0, 0.0, e_wh, armed, contact, contact, 4, ref, n,
                  gps_east_m, d)


def test_flight_metrics_span_arming_to_touchdown() -> None:
    sq = by_name(["square40"])[0]
    samples = [_sample(0.0, 0, 0, 0.01, False, True), _sample(1.0, 0, 0, 0.02, True, True)]
    samples += [_sample(1.0 + k, 0, -10.0, 0.02 + 0.05 * k, True, False, (0.0, 0.0, -9.0),
                        gps_east_m=-0.3 * k) for k in range(1, 11)]
    samples += [_sample(12.0, 0, 0, 0.60, True, True), _sample(14.0, 0, 0, 0.61, False, True)]
    m = flight_metrics(samples, sq, home_down_m=0.0)
    assert m.energy_wh == pytest.approx(0.60 - 0.01)  # the tick before arming to touchdown
    assert m.duration_s == pytest.approx(12.0)
    assert m.landed and m.disarmed
    assert m.track_rms_m == pytest.approx(1.0)
    assert m.max_off_polyline_m == pytest.approx(0.0)
    assert m.wp_miss_m[0] == pytest.approx(0.0) and m.wp_miss_m[1] == pytest.approx(
        math.hypot(40.0, 0.0))
    # the estimate drifts 3 m west of the truth: off the square's west side by that much
    assert m.gps_error_max_m == pytest.approx(3.0)
    assert m.max_off_polyline_est_xy_m == pytest.approx(3.0)
    assert m.wp_miss_est_m[1] == pytest.approx(40.3)  # the estimate 0.3 m further west
    # first and last waypoint (take-off, landing point) are judged horizontally
    late = [_sample(1.0 + k, 30.0, -2.0, 0.02 + 0.05 * k, True, False) for k in range(1, 11)]
    m = flight_metrics(samples[:2] + late + samples[-2:], sq, home_down_m=0.0)
    assert m.wp_miss_m[-1] == pytest.approx(0.0)  # over (0, 0) at the ground, not at 10 m
    assert m.wp_miss_m[1] == pytest.approx(math.hypot(40.0, 10.0))  # the others in 3-D
    assert polyline_ned(sq, -0.5)[1].tolist() == [0.0, 0.0, -10.5]


def test_median_over_repeats_and_table() -> None:
    flights = [Flight("square40", "calm", "auto", r, "ok", energy_wh=e, duration_s=60.0,
                      wp_miss_m=[1.0, e]) for r, e in enumerate((3.0, 3.2, 9.0))]
    flights.append(Flight("square40", "calm", "auto", 3, "timeout", reason="slow"))
    row = median_flight(flights)
    assert row.energy_wh == pytest.approx(3.2) and row.wp_miss_m == [1.0, 3.2]
    assert any("1 of 4 repeats failed" in n for n in row.notes)
    other = Flight("square40", "calm", "minenergy", 0, "not available", reason="no such")
    md = table([row, other])
    assert "| square40 | calm | auto | 3.200 | 1.00 |" in md
    assert "not available: no such" in md


def test_only_selects_missions_planners_and_wind() -> None:
    args = build_parser().parse_args(["--only", "L,minacc,calm"])
    missions, planners, winds = select(args)
    assert [m.name for m in missions] == ["L"] and planners == ["minacc"]
    assert [w.speed_m_s for w in winds] == [0.0]
    args = build_parser().parse_args(["--quick", "--wind", "0"])
    missions, planners, winds = select(args)
    assert [m.name for m in missions] == ["square40"] and len(winds) == 1
