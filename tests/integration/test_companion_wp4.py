"""WP4 end to end in the SITL with sensor noise on: minimum-snap and minimum-acceleration
flown through the companion, against the same waypoints flown as a plain AUTO mission that
stops at each waypoint (the thesis's AUTO: WP_STOP 1 flies rest-to-rest lines, here at
WPNAV_SPEED 5 m/s and WPNAV_ACCEL 2.5 m/s²; the SITL's default is ArduCopter's S-curve AUTO at
10 m/s that cuts corners, docs/sitl.md). The companion flies twice per planner: with AUTO's
limits, and with limits nearer the airframe's (8 m/s, 4 m/s², ~22° tilt). Prints the figures;
docs/companion.md explains them (with equal limits AUTO's bang-coast-bang legs are shorter in
time than any smooth polynomial, and hover power dominates energy).

Host stalls: on a loaded 2-CPU host the whole container is sometimes descheduled for ~100 ms
(the SITL too, which then catches up in a burst); the vehicle then flies without fresh
setpoints for up to 0.15 s of vehicle time, more at higher speed-ups. The mission record
reports the tracking RMS with and without the samples near such a stall; the figures of the
flights at AUTO's limits are required in full, those of the faster ones without stalls."""

from __future__ import annotations

import json
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from companion.testing import Companion, upload_mission, wait_for, wp4_waypoints

pytestmark = pytest.mark.integration
SPEEDUP = 1.5  # a loaded host stalls us 100 ms at times: at 3x that is 0.3 s of flight
V_MAX, A_MAX = 5.0, 2.5  # the AUTO flight's WPNAV_SPEED, WPNAV_ACCEL
THESIS_AUTO = {"WP_STOP": 1, "WPNAV_SPEED": V_MAX, "WPNAV_RADIUS": 1.0}  # the plain mission


def _fly_companion(c: Companion, planner: str, v_max: float, a_max: float) -> dict:
    body = {"name": f"wp4 {planner}", "planner": planner,
            "limits": {"v_max_m_s": v_max, "a_max_m_s2": a_max}, "safety_distance_m": 1.0,
            "altitude_m": 3.0, "finish": "land", "setpoint_rate_hz": 25,
            "vehicles": [{"sysid": 1, "waypoints": wp4_waypoints()}]}
    r = c.http.post("/api/v1/missions", json=body)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    planned = r.json()["vehicles"][0]
    assert c.http.post(f"/api/v1/missions/{mid}/start").status_code == 200
    done = c.wait_state(mid, ("done", "failed", "aborted"), 60.0 + planned["duration_s"] / SPEEDUP)
    assert done["state"] == "done", done
    meas = done["measured"]["1"]
    return {"planner": planner, "limits": [v_max, a_max], "planned_s": planned["duration_s"],
            "planned_wh": planned["energy_wh"], "measured_wh": meas["energy_integrated_wh"],
            "battery_wh": meas["energy_wh"], "duration_s": meas["duration_s"],
            "rms_m": done["tracking_rms_m"], "max_m": done["tracking_max_m"],
            "rms_unstalled_m": done["tracking_rms_unstalled_m"],
            "stalls": done["streamer_stalls"],
            "replans": done["replans"]}


def _fly_auto(c: Companion) -> dict:
    """GUIDED take-off to 3 m, AUTO through WP2..WP4 (WP1 is the take-off point), LAND: the
    whole flight, arming to disarm, as the companion's missions are measured."""
    ap = c.service.autopilot(1)
    wps = wp4_waypoints()
    home = ap.summary()
    items = [(m.MAV_CMD_NAV_WAYPOINT, m.MAV_FRAME_GLOBAL, 0, home["lat"], home["lon"],
              home["alt_amsl_m"])]
    items += [(m.MAV_CMD_NAV_WAYPOINT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0, w["lat"],
               w["lon"], w["alt_m"]) for w in wps[1:]]
    upload_mission(ap, items)
    e0, t0, b0 = ap.energy_integrated_wh, ap.vehicle_time_s(), ap.energy_wh
    ap.set_mode("GUIDED")
    ap.arm()
    ap.takeoff(3.0)
    wait_for(lambda: abs(ap.summary()["alt_rel_m"] - 3.0) < 0.25, 30.0, "take-off")
    c.service.clock.sleep(1.0)
    ap.latest.pop("MISSION_ITEM_REACHED", None)
    ap.set_mode("AUTO")
    last = len(items) - 1
    wait_for(lambda: (r := ap.latest.get("MISSION_ITEM_REACHED")) is not None and
             r.seq == last, 60.0, "last AUTO waypoint")
    ap.set_mode("LAND")
    wait_for(lambda: not ap.armed, 60.0, "landed and disarmed")
    e1, t1, b1 = ap.energy_integrated_wh, ap.vehicle_time_s(), ap.energy_wh
    return {"planner": "AUTO", "measured_wh": e1 - e0, "battery_wh": b1 - b0,
            "duration_s": t1 - t0}


def _with_vehicle(sitl_factory, fly, *args) -> dict:
    """Each flight on a fresh SITL: the same start, battery and noise seed for every one."""
    sitl = sitl_factory(instances=1, speedup=SPEEDUP,
                        params={"FS_GCS_ENABLE": 0, **THESIS_AUTO})
    with Companion(autopilots=[sitl[0].pymavlink_url], speedup=SPEEDUP) as c:
        c.wait_ready([1])
        out = fly(c, *args)
    sitl.stop()
    return out


def test_wp4_companion_vs_auto(sitl_factory) -> None:
    t_wall = time.monotonic()
    runs = [_with_vehicle(sitl_factory, _fly_companion, planner, v, a)
            for planner, v, a in (("minsnap", V_MAX, A_MAX), ("minacc", V_MAX, A_MAX),
                                  ("minsnap", 8.0, 4.0), ("minacc", 8.0, 4.0))]
    auto = _with_vehicle(sitl_factory, _fly_auto)
    for r in runs:
        r["ratio_vs_auto"] = r["measured_wh"] / auto["measured_wh"]
    print("\nWP4 figures (vehicle time):", json.dumps(runs + [auto], indent=1))
    print(f"wall time {time.monotonic() - t_wall:.1f} s at {SPEEDUP}x")
    for r in runs:
        assert r["rms_unstalled_m"] <= 0.2, r  # the companion's own tracking, every flight
        if r["limits"] == [V_MAX, A_MAX]:
            assert r["rms_m"] <= 0.2, r  # the required figure, stalls included
        # the whole-flight estimate (take-off, trajectory, LAND) and the SITL's battery agree
        # (measured here: 0.0-0.9 %)
        assert abs(r["measured_wh"] - r["planned_wh"]) < 0.03 * r["planned_wh"], r
        assert abs(r["battery_wh"] - r["measured_wh"]) < 0.1, r
    fast = {r["planner"]: r for r in runs if r["limits"] == [8.0, 4.0]}
    assert fast["minacc"]["ratio_vs_auto"] <= 0.9, fast
    assert fast["minsnap"]["ratio_vs_auto"] <= 1.0, fast  # 0.86-0.87 when no stall hits it
    assert abs(auto["battery_wh"] - auto["measured_wh"]) < 0.1
