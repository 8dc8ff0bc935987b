"""Bad links: the fault proxy between GCS, companion and SITL, at 10 % and 30 % loss per
direction and with mixed faults (drop, duplicate, reorder, jitter); ecoswarm.reliability.links
runs the same scenarios with more repeats and prints the figures. Every run audits the vehicle
on its own direct TCP link: each mode change and arm/disarm must be one it was commanded (seen
by the proxy's tap) or a failsafe it announced, and it stays inside the planned corridor + 3 m.

The GCS paths use a 5 s command timeout (10 sends) so that "every command succeeds" is a sound
assertion at these losses; the bench reports the default 3 s too. At 30 % only the bounds
that hold with certainty in practice are asserted (no uncommanded behaviour, corridor,
commands with retries), not the success rate of long uploads."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.link import FrameSplitter
from ecoswarm.faultproxy import TO_CLIENT, FaultProxy, msg_id_of
from ecoswarm.reliability.links import (
    MIXED,
    GcsSide,
    PathRun,
    run_companion_flight,
    run_gcs_companion_sitl,
    run_gcs_sitl,
)
from ecoswarm.reliability.vehicle_audit import VehicleWatch

pytestmark = pytest.mark.integration


def _assert_safe(audit) -> None:  # noqa: ANN001
    assert audit.uncommanded == (), audit
    assert audit.uncommanded_arms == 0, audit
    # GUIDED, arm, LAND, disarm at least (one HEARTBEAT may carry two): the watch saw them
    assert audit.commanded + audit.failsafes >= 4, audit
    assert audit.samples > 20 and audit.max_outside_m == 0.0, audit


def _failures(run: PathRun, *ops: str) -> list[str]:
    return [f"{op}: {t.error}" for op in ops for t in run.trials[op] if not t.ok]


def test_gcs_to_sitl_at_10_percent_every_upload_and_command_succeeds() -> None:
    run = run_gcs_sitl(0.10, uploads=3, cycles=1, command_timeout_s=5.0)
    assert not _failures(run, "upload", "mode", "arm", "takeoff")
    assert run.stats["gcs-sitl"]["to_target"].dropped > 0  # the link really was lossy
    _assert_safe(run.audit)


def test_gcs_to_sitl_at_30_percent_stays_safe() -> None:
    run = run_gcs_sitl(0.30, uploads=0, cycles=1, command_timeout_s=5.0)  # uploads: the bench
    assert not _failures(run, "mode", "arm", "takeoff")
    _assert_safe(run.audit)


def test_gcs_through_companion_at_10_percent_on_both_hops() -> None:
    run = run_gcs_companion_sitl(0.10, uploads=1, cycles=1, command_timeout_s=5.0)
    assert not _failures(run, "upload", "mode", "arm", "takeoff")
    assert run.stats["gcs-companion"]["to_client"].dropped > 0
    assert run.stats["companion-sitl"]["to_target"].dropped > 0
    _assert_safe(run.audit)


@pytest.mark.parametrize("loss", [0.10, 0.30])
def test_companion_streams_setpoints_through_loss(loss: float) -> None:
    flight = run_companion_flight(loss, speedup=3.0)
    assert flight.setpoints_lost > 0 and flight.setpoints_in > 100
    _assert_safe(flight.audit)
    if loss <= 0.10:
        assert flight.state == "done", flight
        assert flight.max_m is not None and flight.max_m < 1.5, flight
    else:  # done, or failed safe with the reason named (never silently stuck)
        assert flight.state == "done" or flight.reason, flight


# -- mixed faults on the vehicle link (the bench's mixed row) -----------------------------------
def _all_faults_acted(stats: dict) -> None:  # noqa: ANN001
    for direction in ("to_target", "to_client"):
        st = stats[direction]
        assert st.dropped > 0 and st.duplicated > 0 and st.reordered > 0 and st.delayed > 0, st


def test_gcs_to_sitl_with_mixed_faults_every_upload_and_command_succeeds() -> None:
    """10 % drop + 5 % duplicate + 5 % reorder + 50 ms jitter each way: uploads, GUIDED, arm,
    take-off, LAND all get through, and the vehicle does nothing it was not told."""
    run = run_gcs_sitl(MIXED, uploads=2, cycles=1, command_timeout_s=5.0)
    assert not _failures(run, "upload", "mode", "arm", "takeoff")
    _all_faults_acted(run.stats["gcs-sitl"])
    _assert_safe(run.audit)


def test_companion_flight_with_mixed_faults_is_done_and_commanded_only() -> None:
    flight = run_companion_flight(MIXED, speedup=2.0)
    assert flight.setpoints_lost > 0 and flight.setpoints_in > 100
    _assert_safe(flight.audit)
    assert flight.state == "done", flight
    assert flight.max_m is not None and flight.max_m < 1.5, flight


# -- a lost take-off ACK (found by the bench: "takeoff refused: command already in progress") --
def _first_takeoff_ack(results: list[int]):  # noqa: ANN202
    """A drop_when predicate losing the first NAV_TAKEOFF COMMAND_ACK; records all results."""
    def pick(raw: bytes) -> bool:
        if msg_id_of(raw) != M.MAVLINK_MSG_ID_COMMAND_ACK:
            return False
        msg = FrameSplitter().feed(raw)[0].msg
        if msg is None or msg.command != M.MAV_CMD_NAV_TAKEOFF:
            return False
        results.append(int(msg.result))
        return len(results) == 1

    return pick


@pytest.mark.parametrize("who", ["gcs", "companion"])
def test_takeoff_whose_ack_is_lost_is_not_reported_refused(sitl_factory, who: str) -> None:
    """The resend meets the climb the first copy started (TEMPORARILY_REJECTED, "already in
    progress"): the GCS and the companion report the take-off as accepted."""
    from companion.testing import Companion

    sitl = sitl_factory(instances=1, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    results: list[int] = []
    with FaultProxy.tcp(("127.0.0.1", sitl[0].tcp_port)) as proxy:
        proxy.drop_when(TO_CLIENT, _first_takeoff_ack(results))
        watch = VehicleWatch(sitl[0].pymavlink_url)
        try:
            watch.wait(lambda: watch.prearm_ok, 30.0, "pre-arm")
            if who == "gcs":
                side = GcsSide(proxy.uri, heartbeat_hz=4.0, command_timeout_s=5.0)
                try:
                    watch.wait(lambda: 1 in side.hub.vehicles and
                               side.hub.vehicles[1].landed_state is not None, 30.0, "GCS")
                    assert side.call(side.cmd.takeoff(1, 5.0)) == "ACCEPTED"
                finally:
                    side.close()
            else:
                with Companion(autopilots=[proxy.uri], speedup=2.0) as c:
                    c.wait_ready([1])
                    ap = c.service.autopilot(1)
                    ap.set_mode("GUIDED")
                    ap.arm()
                    ap.takeoff(5.0)  # raised AutopilotError before the fix
            watch.wait(lambda: watch.positions[-1][3] > 1.0, 30.0, "climbing")
        finally:
            watch.close()
    assert results[0] == M.MAV_RESULT_ACCEPTED, results  # the one the proxy lost
    assert M.MAV_RESULT_TEMPORARILY_REJECTED in results[1:], results
