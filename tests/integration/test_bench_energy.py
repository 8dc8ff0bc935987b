"""`ecoswarm bench energy --quick`, end to end on one small mission: AUTO and one companion
planner flown in the in-process SITL (noise on) with a real companion process. Checks that
the report is written and its figures are sane and finite; no timing assertions. With the RTK
receiver (GPS error ~1 cm, so the true position is what the vehicle flies on) `minenergy` keeps
issue 11's bounds on the true position: corridor_m + 0.5 from the polyline, waypoint_radius_m +
0.5 of every waypoint, and at most 0.90x the energy of AUTO."""

from __future__ import annotations

import json
import math

import pytest

from ecoswarm.energy_bench.report import main

pytestmark = pytest.mark.integration


def test_bench_energy_quick_square40(tmp_path, capsys) -> None:
    code = main(["--quick", "--only", "square40,auto,minacc,calm", "--out", str(tmp_path),
                 "--speedup", "8"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "| square40 | calm | auto |" in printed
    report = json.loads((tmp_path / "energy.json").read_text())
    flights = {f["planner"]: f for f in report["flights"]}
    assert set(flights) == {"auto", "minacc"}
    for name, f in flights.items():
        assert f["status"] == "ok", f
        for key in ("energy_wh", "duration_s", "mean_power_w", "max_off_polyline_m",
                    "max_off_polyline_xy_m", "max_wp_miss_m"):
            assert f[key] is not None and math.isfinite(f[key]), (name, key, f[key])
        assert f["energy_wh"] > 0 and f["duration_s"] > 0
        assert 100.0 < f["mean_power_w"] < 400.0, f  # a 1.5 kg quad, hover ~190 W
        assert len(f["wp_miss_m"]) == 5
        assert f["landed"] and f["disarmed"], f
    assert flights["minacc"]["track_rms_m"] is not None
    assert math.isfinite(flights["minacc"]["track_rms_m"])
    assert flights["minacc"]["solve_time_s"] is not None
    assert (tmp_path / "energy.md").read_text().count("| square40 |") == 2
    assert (tmp_path / "energy.png").stat().st_size > 0
    assert (tmp_path / "profile.png").stat().st_size > 0


def test_bench_energy_minenergy_rtk_true_position_bounds(tmp_path) -> None:
    # 3x, not 6x: the companion streams in real time, and at 6x a 0.5 s wall stall of a
    # loaded CI box is the autopilot's 3 s GUID_TIMEOUT (it fell to LOITER once in CI)
    code = main(["--only", "square40,auto,minenergy,calm", "--gps", "zed_f9p_rtk",
                 "--out", str(tmp_path), "--speedup", "3"])
    assert code == 0
    report = json.loads((tmp_path / "energy.json").read_text())
    assert report["settings"]["gps"] == "zed_f9p_rtk"
    flights = {f["planner"]: f for f in report["flights"]}
    auto, me = flights["auto"], flights["minenergy"]
    assert auto["status"] == "ok" and me["status"] == "ok", (auto, me)
    assert me["gps_error_max_m"] < 0.3, me  # the RTK receiver, not the NEO-M8
    corridor_m, waypoint_radius_m = 2.0, 1.0  # the scenario's defaults the bench flies
    assert me["max_off_polyline_xy_m"] <= corridor_m + 0.5, me
    assert me["max_wp_miss_m"] <= waypoint_radius_m + 0.5, me
    assert me["energy_wh"] <= 0.90 * auto["energy_wh"], (me["energy_wh"], auto["energy_wh"])
