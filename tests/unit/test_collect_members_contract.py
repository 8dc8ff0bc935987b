"""One companion per vehicle (issue 13 item 3): a member's share in the mission contract, its
plan on board for the GCS's fixed order, its watch (only its own sensors, the GCS's progress
folded in) and the GCS's assignment and handoff (``gcs.member_plan``)."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
from pydantic import ValidationError
from test_collect_mission_contract import COLLECT, _plan

from companion.collect_watch import CollectWatch
from companion.mission.collect import plan_collect
from companion.mission.plan import Fix
from companion.mission.schema import MissionIn
from companion.planner import mission_frame
from companion.planning.collection.problem import CollectionError
from ecoswarm_common.sensor_report import SensorReports, report_name
from gcs.member_plan import Refused, formation_assignment, handoff_assignment, local_m, solve

pytestmark = pytest.mark.unit


def _member(sysid: int, layer: int, sensors: list[int]) -> dict:
    body = copy.deepcopy(COLLECT)
    body["vehicles"] = [v for v in body["vehicles"] if v["sysid"] == sysid]
    return {**body, "member": {"layer": layer, "sensors": sensors}}


def _fixes() -> dict[int, Fix]:
    return {v["sysid"]: Fix(v["waypoints"][0]["lat"], v["waypoints"][0]["lon"])
            for v in COLLECT["vehicles"]}


def test_a_share_names_the_sensor_index_or_the_vehicles_it_does_not_fit() -> None:
    with pytest.raises(ValidationError, match="sensor index 30 is not in") as err:
        MissionIn.model_validate(_member(1, 0, [2, 30]))
    assert err.value.errors()[0]["loc"] == ("member", "sensors", 1)
    with pytest.raises(ValidationError, match="for a mission of one vehicle, not 3"):
        MissionIn.model_validate({**COLLECT, "member": {"layer": 0, "sensors": [1]}})
    with pytest.raises(ValidationError, match="listed twice"):
        MissionIn.model_validate(_member(1, 0, [4, 4]))


def test_the_member_plans_its_share_on_board_in_the_gcs_order_at_its_layer() -> None:
    a = formation_assignment(COLLECT, _fixes(), {1: 11.1, 2: 11.1, 3: 11.1})
    assert sorted(i for sh in a.shares for i in sh.sensors) == list(range(30))
    formation = {vp.sysid: vp for vp in a.plan.vehicles}
    assert {sh.sysid for sh in a.shares if sh.sensors} == set(formation)  # empty: on the ground
    for sh in (sh for sh in a.shares if sh.sensors):
        spec = MissionIn.model_validate(_member(sh.sysid, sh.layer, list(sh.sensors))).to_spec()
        plan = plan_collect(spec, mission_frame(spec), {}, {})
        (vp,) = plan.vehicles
        assert [v.sensor_index for v in plan.info["visits"][sh.sysid]] == list(sh.sensors)
        # the same layer, pass points and energy as the formation's plan for that route
        assert vp.waypoints_m[0, 2] == pytest.approx(formation[sh.sysid].waypoints_m[0, 2])
        assert vp.energy_wh == pytest.approx(formation[sh.sysid].energy_wh, rel=1e-3)


def test_a_share_its_layer_cannot_reach_is_refused_naming_the_sensor() -> None:
    body = _member(1, 19, [0])  # 8 m + 19 × the layer spacing: far above a 25 m radio
    spec = MissionIn.model_validate(body).to_spec()
    with pytest.raises(CollectionError, match="does not reach layer 19") as err:
        plan_collect(spec, mission_frame(spec), {}, {})
    assert err.value.sensor == "S1"


def test_the_members_watch_keeps_to_its_share_and_folds_the_gcs_progress() -> None:
    spec = MissionIn.model_validate(_member(2, 1, [0, 1, 2])).to_spec()
    reports = SensorReports()
    reports.fold(report_name("D", 0), 60.0)
    reports.fold(report_name("C", 0), 20.0)  # its own vehicle: 20 of 60 kB of S1 in
    watch = CollectWatch(spec, {2: SimpleNamespace(sensors=reports)})  # type: ignore[dict-item]
    try:
        left = watch.remaining_kb()
        assert left[0] == pytest.approx(40.0) and left[1] == 60.0 and left[2] == 60.0
        assert all(kb == 0.0 for i, kb in left.items() if i > 2)  # the others' sensors
        watch.share({1: 0.0, 0: 50.0})  # another member completed S2; S1 as the GCS saw it
        left = watch.remaining_kb()
        assert left[0] == pytest.approx(40.0) and left[1] == 0.0 and left[2] == 60.0
        watch.assign((5,))  # the GCS's handoff
        left = watch.remaining_kb()
        assert left[5] == 60.0 and left[0] == left[2] == 0.0
    finally:
        watch.shutdown()


def test_the_handoff_gives_every_incomplete_sensor_to_the_members_left() -> None:
    _, plan = _plan()
    gone = plan.vehicles[0].sysid
    here = {v.sysid: np.asarray(v.reference.sample(5.0).position_m) for v in plan.vehicles
            if v.sysid != gone}
    left = {i: (0.0 if i % 3 == 0 else 60.0) for i in range(30)}
    out = handoff_assignment(plan, here, left, {s: 11.1 for s in here})
    assert {sh.sysid for sh in out.shares} == set(here)
    taken = sorted(i for sh in out.shares for i in sh.sensors)
    named = {s.name for s in plan.info["problem"].sensors}
    assert set(out.uncollected) <= named
    assert sorted(taken + [i for i in range(30) if f"S{i + 1}" in out.uncollected]) == \
        [i for i in range(30) if left[i] > 0]
    # a layer keeps its index: nobody changes altitude
    layer = {v.sysid: k for k, v in enumerate(plan.info["problem"].vehicles)}
    assert all(sh.layer == layer[sh.sysid] for sh in out.shares)
    p = local_m(plan, Fix(COLLECT["sensors"][0]["lat"], COLLECT["sensors"][0]["lon"], 8.0))
    assert p[2] == 8.0


def test_a_formation_the_batteries_cannot_carry_is_refused_as_a_value() -> None:
    body = copy.deepcopy(COLLECT)
    for v in body["vehicles"]:
        v["battery_wh"] = 1.0
    out = solve(formation_assignment, body, _fixes(), {})
    assert isinstance(out, Refused) and "Wh" in out.message, out
