"""A farm's data collected with one companion per vehicle, as on board (issue 13 item 3).

Real processes on loopback, nothing mocked: the world of ``test_collect_mission`` (one
`ecoswarm sitl --farm` process, three vehicles 6 m apart, a fault proxy each, 30 sensors, 800
mAh packs, SITL at 2×), but one `ecoswarm companion` process PER vehicle (one ``--autopilot``
each, its own GCS link) and the GCS with ``companion_urls`` naming the three. The GCS assigns
the sensors once for the formation (``gcs.members``), each companion plans its share's pass
points and trajectory on board and flies it, the GCS pushes the farm's progress to them and
hands a leaving member's sensors to the others.

1. ``test_thirty_sensors_one_companion_per_vehicle``: bad input first (a range ≤ 0 is a 422
   naming the sensor at the GCS; a member's share naming a sensor not in the mission is a 422
   at the companion), then the mission: every sensor collected, every vehicle home with at
   least the reserve, each having landed at its own end, separation kept (the GCS measures it
   from telemetry: no companion sees the others' vehicles).
2. ``test_a_member_that_loses_its_link_hands_its_sensors_over``: the member with the most
   sensors loses its autopilot link with sensors still to collect; its mission ends, the GCS
   reassigns what it left to the other two, who replan on board, and everything is collected.
3. ``test_a_member_at_its_battery_reserve_goes_home_and_the_others_finish``: that member's
   pack is really smaller than the mission says (set in flight): its companion sends it home
   at the reserve, the GCS hands over what it left, everything is collected.
"""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from test_collect_mission import (
    FLIGHT_WALL_S,
    FLOWN_TOLERANCE_M,
    SEPARATION_M,
    Watch,
    all_collected,
    farm_world,
    landed_home_with_reserve,
    mission,
    plan_and_start,
    running_gcs,
    save_and_start,
    shrink_pack,
    start_companion,
    wait_vehicles,
)

from companion.testing import wait_for
from ecoswarm.reliability.stack import free_udp_port, stop_process

pytestmark = pytest.mark.integration


@pytest.fixture
def members(sitl_factory, tmp_path: Path) -> Iterator[dict]:
    """Three SITL vehicles on one farm → a fault proxy each → a companion each → the GCS."""
    from gcs.core.config import Settings

    f, sitl, proxies = farm_world(sitl_factory, tmp_path)
    token = secrets.token_urlsafe(32)  # one API token for the three (the GCS has one)
    comps, urls, udps = [], [], []
    try:
        for p in proxies:
            d = tmp_path / f"companion{len(comps) + 1}"
            d.mkdir()
            (d / "api_token").write_text(token + "\n")
            (d / "api_token").chmod(0o600)
            udps.append(free_udp_port())
            proc, url = start_companion([p.uri], udps[-1], d)
            comps.append(proc)
            urls.append(url)
        settings = Settings(state_dir=tmp_path / "gcs",
                            links=[f"udpin:127.0.0.1:{u}" for u in udps],
                            companion_urls=urls, companion_token=token, heartbeat_hz=10.0,
                            tile_url="")
        with running_gcs(settings) as gcs:
            clients = [httpx.Client(base_url=u + "/api/v1", timeout=30.0,
                                    headers={"Authorization": f"Bearer {token}"})
                       for u in urls]
            yield {"gcs": gcs, "companions": clients, "sitl": sitl, "proxies": proxies,
                   "farm": f}
            for c in clients:
                c.close()
    finally:
        for proc in comps:
            stop_process(proc)
        for p in proxies:
            p.__exit__(None, None, None)


def wait_done(stack: dict, mid: int) -> dict:
    gcs = stack["gcs"]
    end = ("done", "failed", "aborted", "lost")
    progress: dict = {}
    try:
        progress = wait_for(lambda: (p := gcs.get(f"/missions/{mid}/progress").json())[
            "state"] in end and p, FLIGHT_WALL_S, f"GCS mission {mid} to end", 0.5)
    finally:
        p = progress or gcs.get(f"/missions/{mid}/progress").json()
        print("\nformation", {k: p.get(k) for k in ("state", "message", "min_separation_m",
                                                   "replans", "handoffs", "measured")},
              "\nevents", p.get("events"),
              "\nmembers", [(v["sysid"], v["member_state"], v["reason"]) for v in
                            p.get("vehicles", [])])
    return progress


def test_thirty_sensors_one_companion_per_vehicle(members: dict) -> None:
    gcs = members["gcs"]
    # bad input: a typed 422 naming the sensor, nothing stored, nothing flown
    bad = mission(members["farm"])
    bad["sensors"][4]["range_m"] = 0.0
    r = gcs.post("/missions", json=bad)
    assert r.status_code == 422 and "S5" in r.text and "range_m" in r.text, r.text
    share = {**mission(members["farm"]), "vehicles": [{"sysid": 1}],
             "member": {"layer": 0, "sensors": [3, 30]}}
    r = members["companions"][0].post("/missions", json=share)
    assert r.status_code == 422 and "sensor index 30" in r.text, r.text

    _, mid = plan_and_start(members)
    progress = wait_done(members, mid)
    assert progress["state"] == "done", progress
    assert progress["via"] == "companions"
    flown = {v["sysid"]: v for v in progress["vehicles"]}
    assert sorted(flown) == [1, 2, 3], flown  # one member per vehicle, each with sensors
    assert all(v["member_state"] == "done" for v in flown.values()), flown
    # each companion flew its own vehicle only, its share in the GCS's order, on board
    for c, sysid in zip(members["companions"], (1, 2, 3), strict=True):
        rec = c.get(f"/missions/{flown[sysid]['companion_mission']}").json()
        assert [v["sysid"] for v in rec["vehicles"]] == [sysid], rec["vehicles"]
        assert rec["state"] == "done", rec
        print(f"sysid {sysid} on board:", [e for e in rec["events"] if "replan" in e])
    farm_now = all_collected(gcs)
    assert farm_now["collected_kb"] == pytest.approx(30 * 60.0, abs=0.1)
    assert all(r["assigned_sysid"] in (1, 2, 3) for r in farm_now["sensors"]), farm_now
    by = {int(s) for row in farm_now["sensors"] for s, kb in row["by_sysid_kb"].items()
          if kb > 0}
    assert by == {1, 2, 3}, by
    landed_home_with_reserve(gcs, [1, 2, 3])
    assert progress["min_separation_m"] is not None
    assert progress["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, progress
    energy = {s: m.get("energy_wh") for s, m in progress["measured"].items()}
    durations = {s: m.get("duration_s") for s, m in progress["measured"].items()}
    print("measured energy (Wh)", energy, "durations (s)", durations)


def test_a_member_that_loses_its_link_hands_its_sensors_over(members: dict) -> None:
    gcs = members["gcs"]
    _, mid = plan_and_start(members)
    start = gcs.get(f"/missions/{mid}/progress").json()
    cut = max(start["vehicles"], key=lambda v: len(v["sensors"]))
    sysid = cut["sysid"]
    comp = members["companions"][sysid - 1]
    inst = next(s for s in members["sitl"] if s.sysid == sysid)

    def under_way() -> dict | None:  # collecting, two to four of its sensors still to go
        rec = comp.get(f"/missions/{cut['companion_mission']}").json()
        if rec["state"] != "flying" or rec["phase"] != "tracking":
            return None
        p = gcs.get("/farm/progress").json()
        rows = {r["index"]: r for r in p["sensors"]}
        mine = [i for i, r in rows.items() if r["by_sysid_kb"].get(str(sysid), 0) > 0]
        visits = rec["vehicles"][0]["visits"]
        pending = [v["index"] for v in visits
                   if (rows.get(v["index"]) or {"remaining_kb": 60.0})["remaining_kb"]]
        return {"rows": rows, "pending": pending} if mine and 2 <= len(pending) <= 4 \
            else None

    at = wait_for(under_way, 120.0, f"sysid {sysid} under way", 0.2)
    members["proxies"][sysid - 1].cut()
    watch = Watch(inst.pymavlink_url)  # straight to the SITL, sending nothing
    try:
        progress = wait_done(members, mid)
        assert progress["state"] == "done", progress
        events = progress["events"]
        assert any(e.startswith(f"sysid {sysid} leaves the formation") for e in events), events
        handoff = [e for e in events if e.startswith("handoff of ")]
        assert handoff and f"from sysid [{sysid}]" in handoff[0], events
        farm_now = all_collected(gcs)
        final = {r["index"]: r for r in farm_now["sensors"]}
        # /farm/progress names the new owners: nothing is the cut member's any more
        assert all(r["assigned_sysid"] != sysid for r in farm_now["sensors"]), farm_now

        def others_kb(row: dict | None) -> float:
            return 0.0 if row is None else sum(kb for s, kb in row["by_sysid_kb"].items()
                                               if s != str(sysid))

        left_kb = sum((at["rows"].get(i) or {"remaining_kb": 60.0})["remaining_kb"]
                      for i in at["pending"])
        theirs_kb = sum(others_kb(final.get(i)) - others_kb(at["rows"].get(i))
                        for i in at["pending"])
        print(f"sysid {sysid} cut with {len(at['pending'])} sensors ({left_kb:.0f} kB) to go; "
              f"the others collected {theirs_kb:.0f} kB of them")
        assert theirs_kb >= 0.5 * left_kb, (theirs_kb, left_kb)
        others = [s for s in (1, 2, 3) if s != sysid]
        landed_home_with_reserve(gcs, others)
        assert progress["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, progress
        wait_for(lambda: "RTL" in watch.modes and watch.disarmed_after_rtl, 60.0,
                 f"sysid {sysid} RTL and disarmed", 0.5)
    finally:
        watch.close()


def test_a_member_at_its_battery_reserve_goes_home_and_the_others_finish(members: dict) -> None:
    gcs = members["gcs"]
    body = mission(members["farm"])
    for v in body["vehicles"]:
        v["battery_wh"] = 8.9  # what the operator believes: the 800 mAh pack
    wait_vehicles(gcs)
    mid = save_and_start(gcs, body)
    start = gcs.get(f"/missions/{mid}/progress").json()
    small = max(start["vehicles"], key=lambda v: len(v["sensors"]))
    sysid = small["sysid"]
    inst = next(s for s in members["sitl"] if s.sysid == sysid)
    shrink_pack(inst.pymavlink_url, sysid)
    watch = Watch(inst.pymavlink_url)
    try:
        progress = wait_done(members, mid)
        assert progress["state"] == "done", progress
        gone = next(v for v in progress["vehicles"] if v["sysid"] == sysid)
        assert gone["member_state"] == "failed" and "≤ the reserve 20%: RTL" in gone["reason"], \
            gone
        events = progress["events"]
        left = [e for e in events if e.startswith(f"sysid {sysid} leaves the formation")]
        assert left and "reserve" in left[0], events
        handoff = [e for e in events if e.startswith("handoff of ")]
        print("reserve:", left[0], "| handoff:", handoff)
        if handoff:  # it had sensors left (else they were complete when it went home)
            assert f"from sysid [{sysid}]" in handoff[0], handoff
        assert "RTL" in watch.modes, watch.modes
        farm_now = all_collected(gcs)
        assert farm_now["collected_kb"] == pytest.approx(30 * 60.0, abs=0.1)
        landed_home_with_reserve(gcs, [s for s in (1, 2, 3) if s != sysid])
        assert progress["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, progress
    finally:
        watch.close()
