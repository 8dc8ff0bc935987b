"""Companion parts without a vehicle: frames, routing rules, clocks, frames of reference,
references, planning adapter, mission store, input schemas."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from pydantic import ValidationError
from pymavlink.dialects.v20 import ardupilotmega as m

from companion.api.schemas import MissionIn
from companion.clock import Clock, Periodic
from companion.geo import MissionFrame, VehicleFrame
from companion.link import Frame, FrameSplitter, Link
from companion.mission_store import MissionStore
from companion.planner import plan_mission, replan_from
from companion.planning.errors import InvalidInput
from companion.reference import HeldReference
from companion.router import Router
from companion.testing import LoopTransport, wp4_waypoints
from companion.timewarp import TimeWarp

pytestmark = pytest.mark.unit


def _frame(sysid: int = 1, comp: int = 1, msg=None, signed: bool = False) -> bytes:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    if signed:
        mav.signing.secret_key = bytes(32)
        mav.signing.link_id = 0
        mav.signing.timestamp = 1
        mav.signing.sign_outgoing = True
    return (msg or m.MAVLink_heartbeat_message(2, 3, 1, 4, 4, 3)).pack(mav)


def test_splitter_keeps_frames_byte_for_byte_through_garbage_and_splits() -> None:
    hb = _frame()
    signed = _frame(signed=True)
    v1 = m.MAVLink(None, srcSystem=9, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    old = m.MAVLink_heartbeat_message(2, 3, 1, 4, 4, 3).pack(v1, force_mavlink1=True)
    unknown = bytearray(_frame())
    unknown[7:10] = (60000).to_bytes(3, "little")  # an id no dialect knows: forwarded as is
    bad = bytearray(_frame())
    bad[-1] ^= 0xFF  # CRC broken: dropped
    stream = b"\x00garbage" + hb + bytes(bad) + signed + old + bytes(unknown) + hb
    s = FrameSplitter()
    frames: list[Frame] = []
    for i in range(0, len(stream), 7):  # arrives in small pieces
        frames += s.feed(stream[i:i + 7])
    raws = [f.raw for f in frames]
    assert raws == [hb, signed, old, bytes(unknown), hb]
    assert frames[3].msg is None and frames[3].msg_id == 60000
    assert frames[2].src_system == 9 and s.bad_crc >= 1




def test_router_rules() -> None:
    local: list[Frame] = []
    r = Router(on_local=lambda link, f: local.append(f))
    ap1, ap2 = (Link(n, "autopilot", LoopTransport(n), r.handle) for n in ("ap1", "ap2"))
    g1, g2 = (Link(n, "gcs", LoopTransport(n), r.handle) for n in ("g1", "g2"))
    for ln in (ap1, ap2, g1, g2):
        r.add(ln)
    s = FrameSplitter()

    def deliver(link: Link, raw: bytes) -> None:
        for f in s.feed(raw):
            r.handle(link, f)

    def clear() -> None:
        for ln in (ap1, ap2, g1, g2):
            ln.transport.written.clear()

    deliver(ap1, _frame(1))
    deliver(ap2, _frame(2))
    deliver(g1, _frame(255, 190, m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    # vehicle telemetry goes to every GCS, not to the other vehicle; a GCS's to everyone else
    gcs_hb = _frame(255, 190, m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert g1.transport.written == [_frame(1), _frame(2)]
    assert g2.transport.written == [_frame(1), _frame(2), gcs_hb]
    assert ap1.transport.written == [gcs_hb] and ap2.transport.written == [gcs_hb]
    clear()
    cmd = m.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    deliver(g1, _frame(255, 190, cmd))  # targeted: only where sysid 2 lives (and other GCSs)
    assert ap1.transport.written == [] and len(ap2.transport.written) == 1
    assert g2.transport.written == []
    clear()
    ack = m.MAVLink_command_ack_message(400, 0, 0, 0, 1, 191)  # to the companion
    deliver(ap1, _frame(1, 1, ack))
    assert g1.transport.written == [] and g2.transport.written == []
    clear()
    deliver(g1, _frame(255, 190, m.MAVLink_setup_signing_message(1, 1, bytes(32), 0)))
    assert not any(ln.transport.written for ln in (ap1, ap2, g2))
    assert len(local) == 6  # every frame is also handed over locally


def test_timewarp_pause_is_smooth_and_resumes() -> None:
    w = TimeWarp(0.0)
    assert w.state(2.0).tau_s == pytest.approx(2.0)
    w.ramp_to(2.0, 0.0, 1.0)
    mid = w.state(2.5)
    assert mid.rate == pytest.approx(0.5) and mid.rate_dot_1_s == pytest.approx(-1.0)
    stop = w.state(3.0).tau_s
    assert stop == pytest.approx(2.5) and w.stopped(3.5) and w.state(10.0).tau_s == stop
    w.ramp_to(10.0, 1.0, 1.0)
    assert w.state(11.0).tau_s == pytest.approx(3.0) and w.state(12.0).tau_s == 4.0
    taus = [w.state(t).tau_s for t in np.linspace(0, 12, 200)]
    assert all(b >= a for a, b in zip(taus, taus[1:], strict=False))


def test_periodic_runs_on_a_scaled_clock_without_drift() -> None:
    clock = Clock(speedup=5.0)
    loop = Periodic(clock, 50.0)
    t0 = time.monotonic()
    for _ in range(50):  # 1 s of vehicle time = 0.2 s wall
        loop.wait()
    assert time.monotonic() - t0 == pytest.approx(0.2, abs=0.05)
    with pytest.raises(ValueError):
        Clock(0.0)


def test_frames_round_trip() -> None:
    f = MissionFrame(44.418163, 26.086555)
    lat, lon = f.to_geo(30.0, -20.0)
    assert f.to_local(lat, lon) == pytest.approx((30.0, -20.0), abs=1e-6)
    # a vehicle whose EKF origin is 5 m east of the mission origin, 1 m below its home
    import pymap3d

    o = pymap3d.enu2geodetic(5.0, 0.0, 0.0, 44.418163, 26.086555, 80.0)
    glat, glon, galt = pymap3d.ned2geodetic(2.0, 3.0, -4.0, o[0], o[1], o[2])
    vf = VehicleFrame.measure(f, glat, glon, galt, (2.0, 3.0, -4.0), float(o[2]) + 1.0)
    assert (vf.origin_east_m, vf.origin_north_m, vf.home_up_m) == pytest.approx(
        (5.0, 0.0, 1.0), abs=1e-3)
    p = (7.0, 1.0, 3.0)
    assert vf.to_enu(vf.to_ned(p)) == pytest.approx(p)
    assert vf.to_ned(p) == pytest.approx((1.0, 2.0, -4.0), abs=1e-3)


def test_held_reference_is_exact_and_blends_acceleration() -> None:
    t = np.arange(5) * 0.5
    u = np.array([[1.0, 0], [0, 0], [-1.0, 0], [0, 0], [0, 0]])
    r, v = [np.zeros(2)], [np.zeros(2)]
    for k in range(4):
        r.append(r[-1] + v[-1] * 0.5 + 0.5 * u[k] * 0.25)
        v.append(v[-1] + u[k] * 0.5)
    ref = HeldReference(t, np.array(r), np.array(v), u, z_m=3.0)
    s = ref.sample(0.25)
    assert s.position_m == pytest.approx((0.5 * 0.0625, 0.0, 3.0))
    assert s.velocity_m_s == pytest.approx((0.25, 0.0, 0.0))
    assert ref.sample(0.5).acceleration_m_s2[0] == pytest.approx(0.5)  # blended at the step
    assert ref.sample(5.0).velocity_m_s == (0.0, 0.0, 0.0)


def _wp4(planner: str = "minsnap", **kw) -> MissionIn:
    return MissionIn.model_validate({"planner": planner, "limits": {"v_max_m_s": 5,
                                                                    "a_max_m_s2": 2.5},
                                     "vehicles": [{"sysid": 1, "waypoints": wp4_waypoints()}],
                                     **kw})


def test_wp4_plan_respects_limits_and_estimates_energy() -> None:
    plan = plan_mission(_wp4().to_spec())
    v = plan.vehicles[0]
    ts = np.linspace(0, v.reference.duration_s, 2000)
    samples = [v.reference.sample(float(t)) for t in ts]
    assert max(np.linalg.norm(s.velocity_m_s) for s in samples) <= 5.0 + 1e-6
    assert max(np.linalg.norm(s.acceleration_m_s2) for s in samples) <= 2.5 + 1e-6
    assert samples[0].position_m == pytest.approx((0, 0, 3.0), abs=1e-9)
    assert 150 < v.mean_power_w < 230 and v.path_energy_wh == pytest.approx(
        v.mean_power_w * v.reference.duration_s / 3600)
    # the whole flight: take-off to 3 m, the trajectory, the finish (WP4 lands: 3 m at 0.5 m/s)
    names = [p.name for p in v.phases]
    assert names[:2] == ["arming", "take-off climb"] and "landing descent" in names
    assert v.energy_wh == pytest.approx(v.path_energy_wh + sum(p.energy_wh for p in v.phases))
    path = plan.path(1)
    assert path[-1]["lat"] == pytest.approx(wp4_waypoints()[-1]["lat"], abs=1e-7)


@pytest.mark.parametrize("finish", ["land", "rtl"])
def test_a_replan_in_the_air_keeps_the_descent_and_the_finish(finish: str) -> None:
    """Replanned halfway, minenergy still ends low over the landing point (rtl: over home,
    flying the way back itself), the companion still LANDs there, and the new plan's energy
    is what is left of the flight: no second take-off."""
    spec = _wp4("minenergy", finish=finish, limits={"v_max_m_s": 15, "a_max_m_s2": 4}).to_spec()
    plan = plan_mission(spec)
    v = plan.vehicles[0]
    tau = 0.5 * v.reference.duration_s
    here = np.array(v.reference.sample(tau).position_m) + np.array([0.4, -0.3, 0.2])
    new = replan_from(spec, plan, {1: here}, tau, ())
    nv = new.vehicles[0]
    assert plan.info["finish_action"] == new.info["finish_action"] == "LAND"
    end = np.array(nv.reference.sample(nv.reference.duration_s).position_m)
    assert end == pytest.approx(v.waypoints_m[-1], abs=1e-6)  # 1.5 m over the landing point
    assert end[2] == pytest.approx(1.5)
    names = [p.name for p in nv.phases]
    assert "arming" not in names and "take-off climb" not in names
    assert nv.energy_wh == pytest.approx(nv.path_energy_wh + sum(p.energy_wh
                                                                  for p in nv.phases))
    assert nv.energy_wh < v.energy_wh


def test_discrete_planner_needs_start_and_goal_only() -> None:
    with pytest.raises(InvalidInput) as err:
        plan_mission(_wp4("irrtoptacc").to_spec())
    assert err.value.field == "vehicles[0].waypoints"


@pytest.mark.parametrize("mutate, loc", [
    (lambda b: b["vehicles"][0]["waypoints"][0].update(lat=math.nan), "lat"),
    (lambda b: b["vehicles"][0]["waypoints"][0].update(lat=95.0), "lat"),
    (lambda b: b["vehicles"][0].update(waypoints=[]), "waypoints"),
    (lambda b: b["vehicles"].append(dict(b["vehicles"][0])), "vehicles"),
    (lambda b: b.update(setpoint_rate_hz=100), "setpoint_rate_hz"),
    (lambda b: b.update(obstacles=[{"kind": "circle", "lat": 44.4}]), "obstacles"),
])
def test_bad_input_names_the_field(mutate, loc: str) -> None:
    body = json.loads(_wp4().model_dump_json())
    mutate(body)
    with pytest.raises(ValidationError) as err:
        MissionIn.model_validate(body)
    text = str(err.value)
    assert loc in text, text


def test_store_marks_interrupted_flights_failed(tmp_path) -> None:
    store = MissionStore(tmp_path)
    a = store.create("a", {"x": 1}, ())
    b = store.create("b", {"x": 2}, ())
    store.update(a.id, state="flying", phase="tracking", progress=0.4)
    store.update(b.id, state="done")
    again = MissionStore(tmp_path)
    ra, rb = again.get(a.id), again.get(b.id)
    assert ra.state == "failed" and ra.previous_state == "flying" and ra.progress == 0.4
    assert "restarted" in ra.reason and rb.state == "done"
    assert MissionStore(tmp_path).get(a.id).state == "failed"  # persisted, stays so


def test_a_deviation_replans_only_when_it_lasts() -> None:
    """Beyond replan_deviation_m for 0.5 s (a transient the PD takes back) no replan; for
    1.2 s a replan is asked for, naming the vehicle, the distance and τ; the stop then ramps
    the time warp and counts the replan in the record."""
    from companion.mission_store import MissionLog
    from companion.mission_types import ExecutorSettings
    from companion.replanning import Replanner

    store = MissionStore(None)
    rec = store.create("m", {}, ())
    rp = Replanner(ExecutorSettings(), MissionLog(store, rec.id), lambda here, tau: None,
                   lambda: {})
    for k in range(13):  # 25 Hz for 0.48 s, then back within the threshold
        rp.check_deviation(1, 2.0, 10.0 + 0.04 * k, 5.0)
    rp.check_deviation(1, 0.3, 10.56, 5.0)
    assert rp.pending == ""
    for k in range(31):
        rp.check_deviation(1, 2.0, 20.0 + 0.04 * k, 7.0 + 0.04 * k)
    assert rp.pending.startswith("sysid 1 deviates 2.00 m") and "τ=8.0 s" in rp.pending
    warp = TimeWarp(0.0)
    rp.start(1.0, warp, 2.0)
    assert rp.busy and store.get(rec.id).replans == 1 and not warp.stopped(2.0)
    assert warp.stopped(3.5)
    rp.shutdown()
