"""Property-based fuzzing of every MAVLink reader: SITL endpoint, companion, GCS, tlog.

The properties and strategies are the bench's (ecoswarm/reliability/fuzz_targets.py), run
here with few, derandomized examples; ``ecoswarm bench reliability --only fuzz`` runs
thousands. Each @example is an input that once broke an invariant (kept as a regression).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, example, given, settings

from ecoswarm.reliability import fuzz_targets as ft
from ecoswarm.reliability.fuzz_strategies import pack

pytestmark = pytest.mark.unit
M = ft.M
FUZZ = settings(max_examples=50, derandomize=True, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


def _frame(msg: object, sysid: int = 1, compid: int = 1) -> bytes:
    return pack(msg, sysid, compid, 0)


NAN_POSITION = M.MAVLink_local_position_ned_message(10, math.nan, 0, 0, 0, 0, 0)
HEARTBEAT_SYSID0 = M.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
INF_YAW = M.MAVLink_attitude_message(1, 0, 0, math.inf, 0, 0, 0)
NAN_GROUNDSPEED = M.MAVLink_vfr_hud_message(0, math.nan, 0, 0, 0, 0)


@FUZZ
@given(ft.SITL.strategy)
@example((False, [_frame(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))]))
@example((True, [_frame(M.MAVLink_set_position_target_local_ned_message(
    0, 1, 1, 1, 0, math.nan, math.inf, -math.inf, 0, 0, 0, 0, 0, 0, math.nan, 0))]))
def test_sitl_endpoint_survives_hostile_input(case) -> None:
    ft.check_sitl(case)


@FUZZ
@given(ft.COMPANION.strategy)
@example([(True, _frame(NAN_POSITION))])  # bug: NaN reached summary() -> API 500
@example([(True, _frame(HEARTBEAT_SYSID0, sysid=0))])  # bug: adopted sysid 0, then deaf
def test_companion_reader_survives_hostile_input(case) -> None:
    ft.check_companion(case)


@FUZZ
@given(ft.GCS.strategy)
@example([_frame(INF_YAW)])  # bug: heading NaN in the WebSocket JSON
@example([_frame(NAN_GROUNDSPEED)])  # bug: ground speed NaN in the WebSocket JSON
def test_gcs_reader_survives_hostile_input(reads) -> None:
    ft.check_gcs(reads)


@FUZZ
@given(ft.TLOG.strategy)
@example(b"\x00" * 8 + _frame(INF_YAW) + b"\x00" * 8 + _frame(
    M.MAVLink_global_position_int_message(5, 1, 2, 3, 4, 0, 0, 0, 65535)))
def test_tlog_reader_survives_hostile_input(data) -> None:
    ft.check_tlog(data)


def test_the_invariants_can_fail() -> None:
    """NaN in outgoing JSON and a non-finite vehicle state are reported, not passed."""
    with pytest.raises(ft.FuzzFailure, match="non-finite"):
        ft.strict_json({"heading_deg": math.nan}, "snapshot")
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    tel = Vehicle(VehicleConfig(sysid=1, params_path=None)).telemetry()
    ft.check_telemetry_finite(tel)
    from dataclasses import replace

    with pytest.raises(ft.FuzzFailure, match="position_ned_m"):
        ft.check_telemetry_finite(replace(tel, position_ned_m=(0.0, math.nan, 0.0)))
