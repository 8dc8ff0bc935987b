"""The endpoint over the in-memory loopback with a real Vehicle (no sockets, no processes)."""

from __future__ import annotations

import itertools
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ecoswarm_common.link_uri import LinkError
from firmware_sitl.mavlink import endpoint as ep_mod
from firmware_sitl.mavlink.endpoint import VehicleEndpoint
from firmware_sitl.mavlink.server import SitlServer
from firmware_sitl.transport import LoopbackPort, loopback_client, open_port
from firmware_sitl.types import FlightMode

pytestmark = pytest.mark.unit
M = mavlink2
_names = itertools.count()


class Client:
    def __init__(self, name: str) -> None:
        self.link = loopback_client(name)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.inbox: list = []

    def send(self, msg) -> None:
        self.link.write(msg.pack(self.mav))

    def read(self) -> list:
        data = self.link.read()
        msgs = [m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        self.inbox.extend(msgs)
        return msgs

    def of(self, kind: str) -> list:
        return [m for m in self.inbox if m.get_type() == kind]


@pytest.fixture
def rig():  # (vehicle, endpoint, server, client)
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    name = f"unit{next(_names)}"
    vehicle = Vehicle(VehicleConfig(sysid=1, params_path=None))
    vehicle.params.set("FS_GCS_ENABLE", 0, persist=False)
    endpoint = VehicleEndpoint(vehicle, 1, [LoopbackPort(name)])
    server = SitlServer([endpoint], speedup=None)
    client = Client(name)
    return vehicle, endpoint, server, client


def run(server: SitlServer, client: Client, seconds: float) -> None:
    server.run(until_sim_s=server.time_s + seconds)
    client.read()


def command(server, client, cmd: int, *p: float, confirmation: int = 0):
    params = list(p) + [0.0] * (7 - len(p))
    client.send(M.MAVLink_command_long_message(1, 1, cmd, confirmation, *params))
    run(server, client, 0.1)
    acks = [a for a in client.of("COMMAND_ACK") if a.command == cmd]
    assert acks, f"no ACK for {cmd}"
    return acks[-1]


def test_heartbeat_identity_and_mode_bits(rig) -> None:
    vehicle, _, server, client = rig
    run(server, client, 6.0)  # GPS fix, home
    hb = client.of("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (2, 3, 1, 1)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert command(server, client, 176, 1, 4).result == 0
    assert command(server, client, 400, 1).result == 0
    run(server, client, 1.1)
    hb = client.of("HEARTBEAT")[-1]
    assert hb.custom_mode == FlightMode.GUIDED
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & 8
    assert hb.system_status == M.MAV_STATE_ACTIVE
    sys_status = client.of("SYS_STATUS")[-1]
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS


def test_command_results_and_reasons(rig) -> None:
    _, _, server, client = rig
    run(server, client, 0.5)
    assert command(server, client, 4242).result == M.MAV_RESULT_UNSUPPORTED
    assert command(server, client, 400, 1).result == M.MAV_RESULT_FAILED  # no GPS yet
    texts = [t.text for t in client.of("STATUSTEXT")]
    assert any("PreArm" in t for t in texts), texts
    client.send(M.MAVLink_set_mode_message(1, 1, 2))  # SET_MODE ALT_HOLD
    run(server, client, 0.1)
    assert client.of("COMMAND_ACK")[-1].command == M.MAVLINK_MSG_ID_SET_MODE
    assert command(server, client, 511, 30, 0).result == 0  # ATTITUDE back to default
    assert command(server, client, 511, 12345, 1000).result == M.MAV_RESULT_DENIED


def test_params_list_and_set(rig) -> None:
    vehicle, _, server, client = rig
    client.send(M.MAVLink_param_request_list_message(1, 1))
    run(server, client, 0.1)
    values = client.of("PARAM_VALUE")
    assert len(values) == len(vehicle.params) == values[0].param_count
    client.send(M.MAVLink_param_set_message(1, 1, b"ANGLE_MAX", 30.0, 9))
    run(server, client, 0.1)
    assert client.of("PARAM_VALUE")[-1].param_value == 30.0 and vehicle.params["ANGLE_MAX"] == 30


def test_sticks_pass_through_and_time_out(rig, monkeypatch: pytest.MonkeyPatch) -> None:
    vehicle, _, server, client = rig
    client.send(M.MAVLink_rc_channels_override_message(1, 1, 1600, 1500, 1500, 1500,
                                                       *([0] * 14)))
    run(server, client, 0.1)
    assert vehicle.sticks is not None and vehicle.sticks.roll == pytest.approx(0.2)
    now = ep_mod.time.monotonic()
    monkeypatch.setattr(ep_mod.time, "monotonic", lambda: now + 10.0)
    run(server, client, 0.1)
    assert vehicle.sticks is None


def test_garbage_never_escapes_and_heartbeat_continues(rig) -> None:
    _, endpoint, server, client = rig
    rng = random.Random(3)
    msgs = [M.MAVLink_command_long_message(1, 1, rng.randint(0, 600), 0,
                                           *[rng.choice([float("nan"), 1e38, -1.0, 0.0, 5.0])
                                             for _ in range(7)]) for _ in range(300)]
    for m in msgs:
        client.send(m)
        client.link.write(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40))))
    run(server, client, 3.0)
    assert endpoint.errors == 0
    assert len(client.of("HEARTBEAT")) >= 3


def test_open_port_dispatch_errors() -> None:
    for uri in ("nonsense", "ftp:x", "tcp:127.0.0.1", "udp:host:notaport"):
        with pytest.raises(LinkError):
            open_port(uri)
    with pytest.raises(LinkError):
        loopback_client("never-opened")
    port = open_port("loop:dispatch")
    assert isinstance(port, LoopbackPort) and port.uri == "loop:dispatch"


def test_uploaded_exclusion_circle_triggers_the_fence_failsafe(rig) -> None:
    """An obstacle sent as a fence exclusion circle reaches the vehicle's geofence failsafe."""
    vehicle, _, server, client = rig
    run(server, client, 6.0)
    home = vehicle.telemetry().home
    lat_obstacle = home.latitude_deg + 30 / 111_320
    client.send(M.MAVLink_mission_count_message(1, 1, 1, M.MAV_MISSION_TYPE_FENCE))
    run(server, client, 0.05)
    client.send(M.MAVLink_mission_item_int_message(
        1, 1, 0, 5, 5004, 0, 1, 8.0, 0, 0, 0, round(lat_obstacle * 1e7),
        round(home.longitude_deg * 1e7), 0, M.MAV_MISSION_TYPE_FENCE))
    run(server, client, 0.05)
    assert client.of("MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED
    assert len(vehicle.fence().exclusion_circles) == 1
    for cmd, p in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, 10))):
        assert command(server, client, cmd, *p).result == 0
    run(server, client, 12.0)
    # fly north through the obstacle with DO_REPOSITION (COMMAND_INT, relative altitude)
    client.send(M.MAVLink_command_int_message(
        1, 1, 6, 192, 0, 0, -1, 1, 0, float("nan"),
        round((home.latitude_deg + 60 / 111_320) * 1e7), round(home.longitude_deg * 1e7), 10.0))
    run(server, client, 25.0)
    texts = [t.text for t in client.of("STATUSTEXT")]
    assert any("ence" in t and "breach" in t.lower() for t in texts), texts
    assert vehicle.telemetry().mode in (FlightMode.RTL, FlightMode.LAND)


def test_forced_arm_and_disarm(rig) -> None:
    vehicle, _, server, client = rig
    run(server, client, 0.2)  # no GPS fix yet: a normal arm is refused
    assert command(server, client, 400, 1).result == M.MAV_RESULT_FAILED
    assert command(server, client, 400, 1, 21196).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.armed
    assert command(server, client, 400, 0, 21196).result == M.MAV_RESULT_ACCEPTED
    assert not vehicle.armed


def test_set_home_long_and_int_and_reposition_needs_flight(rig) -> None:
    vehicle, _, server, client = rig
    run(server, client, 6.0)
    assert command(server, client, 179, 0, 0, 0, 0, 44.5, 26.1, 90.0).result == 0
    assert vehicle.home.latitude_deg == pytest.approx(44.5)
    client.send(M.MAVLink_command_int_message(1, 1, 6, 179, 0, 0, 0, 0, 0, 0,
                                              round(44.4 * 1e7), round(26.0 * 1e7), 5.0))
    run(server, client, 0.1)
    assert client.of("COMMAND_ACK")[-1].result == 0
    assert vehicle.home.altitude_amsl_m == pytest.approx(95.0)  # relative to the old home
    assert command(server, client, 179, 1).result == 0  # here
    assert vehicle.home.latitude_deg == pytest.approx(44.418163, abs=1e-4)
    assert command(server, client, 179, 0, 0, 0, 0, float("nan"), 0, 0).result == \
        M.MAV_RESULT_DENIED


def test_guided_waypoint_and_amsl_reposition(rig) -> None:
    """MAVProxy's `guided` (MISSION_ITEM_INT current=2) and MAVSDK's goto (DO_REPOSITION,
    COMMAND_INT, MAV_FRAME_GLOBAL_INT = AMSL altitude) both fly the vehicle there."""
    vehicle, _, server, client = rig
    run(server, client, 6.0)
    for cmd, p in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, 10))):
        assert command(server, client, cmd, *p).result == 0
    run(server, client, 10.0)
    home = vehicle.home
    lat = home.latitude_deg + 15 / 111_320
    client.send(M.MAVLink_mission_item_int_message(
        1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0, round(lat * 1e7), round(home.longitude_deg * 1e7),
        12.0, 0))
    run(server, client, 12.0)
    assert client.of("MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED
    n, _, d = vehicle.true_position_ned_m
    assert abs(n - 15) < 1.5 and abs(-d - 12) < 1.0
    client.send(M.MAVLink_command_int_message(
        1, 1, 5, 192, 0, 0, -1, 1, 0, float("nan"), round(home.latitude_deg * 1e7),
        round(home.longitude_deg * 1e7), home.altitude_amsl_m + 8.0))
    run(server, client, 12.0)
    n, _, d = vehicle.true_position_ned_m
    assert abs(n) < 1.5 and abs(-d - 8) < 1.0


def test_long_statustext_is_chunked() -> None:
    from firmware_sitl.mavlink.telemetry import statustext

    text = "Fence breach: 312 m from home, beyond radius 300 m: RTL (and more words)"
    msgs = statustext(2, text, 7)
    assert len(msgs) == 2 and {m.id for m in msgs} == {7}
    assert [m.chunk_seq for m in msgs] == [0, 1]
    assert "".join(m.text for m in msgs) == text
    assert statustext(6, "short", 9)[0].id == 0



def test_frames_carry_increasing_sequence_numbers(rig):
    _, _, server, client = rig
    run(server, client, 3.0)
    seqs = [m.get_seq() for m in client.inbox]
    assert len(seqs) > 50
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_uploaded_spline_and_loiter_turns_mission_is_flown_in_auto(rig) -> None:
    """A mission with NAV_SPLINE_WAYPOINT and NAV_LOITER_TURNS, uploaded over MAVLink, is
    accepted and flown in AUTO: MISSION_ITEM_REACHED for the spline, the circle and the end."""
    vehicle, _, server, client = rig
    run(server, client, 6.0)
    home = vehicle.home

    def item(seq: int, cmd: int, p: tuple, north_m: float, alt_m: float = 10.0):
        lat = round((home.latitude_deg + north_m / 111_320) * 1e7)
        return M.MAVLink_mission_item_int_message(
            1, 1, seq, 6, cmd, 0, 1, *p, lat, round(home.longitude_deg * 1e7), alt_m, 0)

    items = [item(0, 16, (0, 0, 0, 0), 0.0, 0.0), item(1, 22, (0, 0, 0, 0), 0.0),
             item(2, 82, (0, 0, 0, 0), 30.0), item(3, 18, (1, 0, 8.0, 0), 50.0),
             item(4, 16, (0, 0, 0, 0), 0.0)]
    client.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    for it in items:
        run(server, client, 0.05)
        client.send(it)
    run(server, client, 0.05)
    assert client.of("MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED
    assert command(server, client, 176, 1, 4).result == 0  # GUIDED
    assert command(server, client, 400, 1).result == 0
    assert command(server, client, 176, 1, 3).result == 0  # AUTO: take-off item first
    run(server, client, 60.0)
    reached = [m.seq for m in client.of("MISSION_ITEM_REACHED")]
    assert reached[:4] == [1, 2, 3, 4], reached
    n, e, _ = vehicle.true_position_ned_m
    assert abs(n) < 1.0 and abs(e) < 1.0
