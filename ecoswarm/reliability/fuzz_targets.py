"""What the fuzzers feed and the invariants checked after every input (tests and bench).

Each target is a :class:`Target`: a name, a Hypothesis strategy and ``check(value)``, which
returns normally when the input was handled correctly and raises otherwise: the exception
that escaped (a crash), or :class:`FuzzFailure` naming the broken invariant. MAVLink targets
run the real code in-process exactly as their transports do (bytes in, frames out):

- ``sitl``: a Vehicle and its VehicleEndpoint behind a loopback port, stepped by SitlServer;
  a handler exception (the endpoint logs and counts it) is a crash.
- ``companion``: FrameSplitter -> Router.handle -> CompanionService._on_local ->
  Autopilot.on_message, the reader thread's path, on real Link objects.
- ``gcs``: gcs.telemetry MavLink.feed -> TelemetryHub -> VehicleState, with a WebSocket
  subscriber and a reply waiter, inside an asyncio loop.

After each input every MAVLink target must still answer: a burst of valid probe frames gets
its reply (SITL: COMMAND_ACK; companion and GCS: the heartbeat is taken).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ecoswarm.reliability import fuzz_strategies as fs

M = mavlink2
MAX_SIGNED_FRAME_BYTES = 12 + 255 + 13  # a pending partial frame is shorter than this
PROBE_BYTES = 2 * MAX_SIGNED_FRAME_BYTES


class FuzzFailure(AssertionError):
    """An input broke an invariant; ``kind`` is the short name used to group failures."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind = kind


@dataclass(frozen=True, slots=True)
class Target:
    """One fuzz target: ``check`` raises on a crash or a broken invariant."""

    name: str
    what: str  # one line for the report
    strategy: st.SearchStrategy[Any]
    check: Callable[[Any], None]


def strict_json(value: object, what: str) -> None:
    """``value`` must serialise as standard JSON (no NaN/Infinity: browsers reject them)."""
    try:
        json.dumps(value, allow_nan=False)
    except ValueError as exc:
        raise FuzzFailure("non-finite number in JSON", f"{what}: {exc}: {value!r:.300}") from None


def _finite(x: object) -> bool:
    return not isinstance(x, float) or math.isfinite(x)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@contextmanager
def logged_errors(logger_name: str) -> Iterator[list[logging.LogRecord]]:
    """Collect WARNING+ records of a logger tree (and keep them off stderr meanwhile)."""
    logger = logging.getLogger(logger_name)
    handler = _Records()
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False
    try:
        yield handler.records
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def raise_logged(records: list[logging.LogRecord]) -> None:
    """Re-raise the first exception a handler logged and swallowed (or fail on the record)."""
    for r in records:
        if r.exc_info and r.exc_info[1] is not None:
            raise r.exc_info[1]
    for r in records:
        if r.levelno >= logging.WARNING and "cannot pack" in r.getMessage():
            raise FuzzFailure("reply cannot be packed", r.getMessage())


# -- SITL -----------------------------------------------------------------------------------------
def probe_burst(msg: mavlink2.MAVLink_message, src_system: int, src_component: int,
                key: bytes | None = None) -> bytes:
    """Copies of ``msg``, > 1.5 maximal frames in all, each with no start byte after its
    first: a frame the splitter cannot check (unknown id after a stray start byte) swallows
    at most 280 bytes, so at least one copy gets through whatever came before."""
    mav = M.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    if key is not None:
        fs.configure_outgoing(mav, key, 7)
    out: list[bytes] = []
    for _ in range(1024):  # a start byte in the fixed part (sysid 254): take what we have
        frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        if 0xFD not in frame[1:] and 0xFE not in frame[1:]:
            out.append(frame)
            if sum(map(len, out)) >= PROBE_BYTES:
                break
    while sum(map(len, out)) < PROBE_BYTES:
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(out)


def _probe_frames(key: bytes | None) -> bytes:
    """REQUEST_MESSAGE(HEARTBEAT) to any system, signed when the vehicle has a key."""
    msg = M.MAVLink_command_long_message(0, 0, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                         M.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
    return probe_burst(msg, 250, 190, key)


def check_telemetry_finite(tel: object) -> None:
    """Every float of a firmware_sitl Telemetry snapshot (tuples and GeoPoints too) finite."""
    for f in fields(tel):  # type: ignore[arg-type]
        value = getattr(tel, f.name)
        values = value if isinstance(value, tuple) else (value,)
        if f.name in ("global_position", "gps_position", "home") and value is not None:
            values = (value.latitude_deg, value.longitude_deg, value.altitude_amsl_m)
        if not all(_finite(v) for v in values):
            raise FuzzFailure("vehicle state not finite", f"{f.name} = {value!r}")


def check_sitl(case: tuple[bool, list[bytes]]) -> None:
    """Feed the reads to a fresh vehicle endpoint, one service tick (20 ms) after each."""
    from firmware_sitl.mavlink.endpoint import VehicleEndpoint
    from firmware_sitl.mavlink.server import SitlServer
    from firmware_sitl.transport import LoopbackPort, loopback_client
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    signed, reads = case
    key = fs.FUZZ_KEY if signed else None
    name = "fuzz-sitl"  # one name, reused: the registry of loopback ports does not grow
    vehicle = Vehicle(VehicleConfig(sysid=1, params_path=None))
    endpoint = VehicleEndpoint(vehicle, 1, [LoopbackPort(name)], signing_key=key)
    server = SitlServer([endpoint], speedup=None)
    client = loopback_client(name)
    with logged_errors("firmware_sitl") as records:
        for data in reads:
            client.write(data)
            server.run(until_sim_s=server.time_s + 0.02)
        raise_logged(records)
        check_telemetry_finite(vehicle.telemetry())
        if len(endpoint.channels()) > 1 or len(endpoint._refusals) > 64:
            raise FuzzFailure("endpoint tables grow", f"{len(endpoint.channels())} channels, "
                              f"{len(endpoint._refusals)} refusal texts")
        client.read()
        client.write(_probe_frames(key))
        server.run(until_sim_s=server.time_s + 0.1)
        raise_logged(records)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    replies = parser.parse_buffer(client.read()) or []
    if not any(m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE
               for m in replies):
        raise FuzzFailure("endpoint stopped answering", "no COMMAND_ACK to REQUEST_MESSAGE")
    endpoint.close()


# what VehicleEndpoint dispatches (its ``_dispatch`` table)
SITL_HANDLED = ("HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "SET_MODE",
                "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                "RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL", "REQUEST_DATA_STREAM",
                "FILE_TRANSFER_PROTOCOL", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
                "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_ACK")
SITL = Target("sitl", "SITL VehicleEndpoint (bytes in, 20 ms tick each)",
              st.tuples(st.booleans(), fs.mavlink_inputs(SITL_HANDLED)), check_sitl)


# -- companion -------------------------------------------------------------------------------------
class _CompanionRig:
    """A CompanionService wired as start() wires it, without its threads (we are the reader).

    The links' transports are real UDP sockets aimed at a port nobody reads: what the router
    forwards is really sent, and lost, as on a radio with nobody listening."""

    def __init__(self) -> None:
        from companion.link import open_transport

        self._ap_transport = open_transport("udp:127.0.0.1:9")
        self._gcs_transport = open_transport("udp:127.0.0.1:9")

    def fresh(self):  # noqa: ANN201 - (service, autopilot link, gcs link)
        from companion.autopilot import Autopilot
        from companion.link import Link
        from companion.service import CompanionService
        from companion.settings import CompanionSettings

        service = CompanionService(CompanionSettings(autopilots=[], gcs=[], state_dir=None))
        ap_link = Link("autopilot0", "autopilot", self._ap_transport, service.router.handle)
        gcs_link = Link("gcs0", "gcs", self._gcs_transport, service.router.handle)
        ap = Autopilot(ap_link.uri, service.router, service.clock)
        service._ap_of_link[ap_link] = ap
        service.autopilots.append(ap)
        for link in (ap_link, gcs_link):
            service.links.append(link)
            service.router.add(link)
        return service, ap_link, gcs_link


_companion_rig: _CompanionRig | None = None


def check_companion(case: list[tuple[bool, bytes]]) -> None:
    """Each read arrives on the autopilot link (True) or the GCS link (False)."""
    from companion.link import FrameSplitter

    global _companion_rig
    if _companion_rig is None:
        _companion_rig = _CompanionRig()
    service, ap_link, gcs_link = _companion_rig.fresh()
    splitters = {ap_link: FrameSplitter(), gcs_link: FrameSplitter()}
    for from_autopilot, data in case:
        link = ap_link if from_autopilot else gcs_link
        for frame in splitters[link].feed(data):  # Link._run's loop, exceptions not caught
            service.router.handle(link, frame)
    for splitter in splitters.values():
        if len(splitter._buf) >= MAX_SIGNED_FRAME_BYTES:
            raise FuzzFailure("splitter buffer grows", f"{len(splitter._buf)} bytes pending")
    ap = service.autopilots[0]
    strict_json(ap.summary(), "companion vehicle summary (GET /api/v1/vehicles)")
    pos = ap.position_ned()
    if pos is not None and not all(map(math.isfinite, pos)):
        raise FuzzFailure("vehicle state not finite", f"position_ned = {pos}")
    if len(service.router._seen) > 256 or len(ap.texts) > 50:
        raise FuzzFailure("router/autopilot tables grow", f"{len(service.router._seen)} routes")
    if ap.sysid == 0:
        raise FuzzFailure("companion adopted sysid 0", "a broadcast id taken as the vehicle's")
    sysid = ap.sysid or 1
    ap.last_heartbeat_s = None
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                     0, 0, M.MAV_STATE_STANDBY, 3)
    probe = probe_burst(hb, sysid, 1)
    for frame in splitters[ap_link].feed(probe):
        service.router.handle(ap_link, frame)
    if ap.last_heartbeat_s is None:
        raise FuzzFailure("companion stopped taking heartbeats", f"sysid {sysid}")


# what Autopilot.on_message / summary() and CompanionService._on_local read
COMPANION_HANDLED = ("HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "PARAM_VALUE", "BATTERY_STATUS",
                     "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS",
                     "GPS_RAW_INT", "EXTENDED_SYS_STATE", "REQUEST_DATA_STREAM", "COMMAND_LONG")
COMPANION = Target("companion", "companion FrameSplitter, Router, Autopilot.on_message",
                   st.lists(st.tuples(st.booleans(), st.one_of(
                       st.lists(fs.focused_frames(COMPANION_HANDLED), min_size=1,
                                max_size=4).map(b"".join),
                       fs.byte_streams())), min_size=1, max_size=4), check_companion)


# -- GCS reader ------------------------------------------------------------------------------------
_loop: asyncio.AbstractEventLoop | None = None


async def _gcs_case(reads: list[bytes]) -> None:
    from gcs.telemetry.hub import SUBSCRIBER_QUEUE, TelemetryHub
    from gcs.telemetry.link import MavLink

    hub = TelemetryHub([], request_rate_hz=10.0)
    link = MavLink("tcp:127.0.0.1:9", hub.sysid, hub.compid, hub._on_message, hub._on_frame)
    sub = hub.subscribe()
    waiter = hub.expect(1, {"COMMAND_ACK"}, lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    try:
        for data in reads:
            link.feed(data)
    finally:
        hub.release(waiter)
    waiting = len(sub)
    texts = sub.drain()
    for text in texts:
        try:
            json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
        except ValueError as exc:
            raise FuzzFailure("non-finite number in JSON",
                              f"WebSocket message {exc}: {text:.300}") from None
    for state in hub.vehicles.values():
        strict_json(state.snapshot(), f"vehicle {state.sysid} snapshot")
    if len(hub.vehicles) > 254 or waiting > SUBSCRIBER_QUEUE + len(hub.vehicles):
        raise FuzzFailure("hub tables grow", f"{len(hub.vehicles)} vehicles")
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                     M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4,
                                     M.MAV_STATE_STANDBY, 3)
    link.feed(probe_burst(hb, 42, 1))
    if 42 not in hub.vehicles or hub.vehicles[42].mode != "GUIDED":
        raise FuzzFailure("GCS link stopped decoding", "probe HEARTBEAT of sysid 42 not seen")


def check_gcs(reads: list[bytes]) -> None:
    global _loop
    if _loop is None:
        _loop = asyncio.new_event_loop()
    _loop.run_until_complete(_gcs_case(reads))


# what gcs.telemetry.state folds in (its ``_HANDLERS``) and the command layer awaits
GCS_HANDLED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "VFR_HUD", "ATTITUDE", "SYS_STATUS",
               "BATTERY_STATUS", "GPS_RAW_INT", "MISSION_CURRENT", "MISSION_ITEM_REACHED",
               "EXTENDED_SYS_STATE", "HOME_POSITION", "STATUSTEXT", "COMMAND_ACK")
GCS = Target("gcs", "GCS MavLink.feed, TelemetryHub, VehicleState (+ WebSocket JSON)",
             fs.mavlink_inputs(GCS_HANDLED), check_gcs)


# -- tlog ------------------------------------------------------------------------------------------
def check_tlog(data: bytes) -> None:
    from gcs.tlog import iter_tlog, read_track

    for _ in iter_tlog(data):
        pass
    strict_json(read_track(data), "tlog track (GET .../track)")


def _tlog_records() -> st.SearchStrategy[bytes]:
    stamp = st.integers(0, (1 << 64) - 1).map(lambda t: t.to_bytes(8, "big"))
    record = st.tuples(stamp, st.one_of(fs.focused_frames(GCS_HANDLED),
                                        fs.byte_chunks())).map(b"".join)
    return st.one_of(st.lists(record, max_size=8).map(b"".join), st.binary(max_size=200))


TLOG = Target("tlog", "gcs.tlog iter_tlog / read_track", _tlog_records(), check_tlog)


# -- parsers: scenario -----------------------------------------------------------------------------
def _load(paths: tuple[Path, ...]) -> tuple[Any, ...]:
    return tuple(json.loads(p.read_text()) for p in paths)


SCENARIOS = _load(tuple(p for p in fs.seed_files("*.json")
                        if json.loads(p.read_text()).get("planner")))


def _scenario_finite(sc: Any) -> None:
    import numpy as np

    numbers = [sc.dt_s, sc.horizon_s, sc.limits.v_max_m_s, sc.limits.a_max_m_s2,
               sc.safety_distance_m, sc.separation_m or 0.0]
    if not all(math.isfinite(x) for x in numbers) or sc.dt_s <= 0 or sc.horizon_s <= 0:
        raise FuzzFailure("silent wrong result", f"scenario numbers {numbers}")
    for v in sc.vehicles:
        if not np.all(np.isfinite(v.waypoints)):
            raise FuzzFailure("silent wrong result", f"vehicle {v.id} waypoints {v.waypoints}")


def check_scenario_dict(doc: Any) -> None:
    from companion.planning.errors import PlanningError
    from companion.planning.registry import scenario_from_dict
    from companion.planning.scenario import scenario_to_dict

    try:
        sc = scenario_from_dict(doc)
    except PlanningError as exc:
        _named(exc.message)
        return
    _scenario_finite(sc)
    strict_json(scenario_to_dict(sc), "scenario_to_dict")


def check_scenario_text(text: str) -> None:
    from companion.planning.errors import PlanningError
    from companion.planning.registry import load_scenario

    with tempfile.NamedTemporaryFile("wb", suffix=".json", delete=False) as f:
        f.write(text.encode("utf-8", "surrogateescape"))  # "\udcff": a byte that is not UTF-8
    try:
        sc = load_scenario(f.name)
    except PlanningError as exc:
        _named(exc.message)
        return
    finally:
        Path(f.name).unlink()
    _scenario_finite(sc)


def _named(message: str) -> None:
    if not message.strip():
        raise FuzzFailure("typed error without a cause", repr(message))


SCENARIO_DICT = Target("scenario", "companion.planning.scenario_from_dict (JSON documents)",
                       fs.json_documents(SCENARIOS), check_scenario_dict)
SCENARIO_TEXT = Target("scenario-file", "companion.planning.load_scenario (file text)",
                       fs.json_texts(SCENARIOS), check_scenario_text)


# -- parsers: HTTP mission bodies ------------------------------------------------------------------
COMPANION_BODIES = (
    {"name": "fuzz", "planner": "minsnap", "limits": {"v_max_m_s": 3, "a_max_m_s2": 2},
     "altitude_m": 5, "finish": "land", "vehicles": [{"sysid": 1, "waypoints": [
         {"lat": 44.4181, "lon": 26.0865}, {"lat": 44.4184, "lon": 26.0869, "alt_m": 8}]}],
     "obstacles": [{"kind": "circle", "lat": 44.4182, "lon": 26.0867, "radius_m": 5},
                   {"kind": "polygon", "vertices": [{"lat": 44.41, "lon": 26.08},
                                                    {"lat": 44.42, "lon": 26.08},
                                                    {"lat": 44.42, "lon": 26.09}]}]},
    {"limits": {"v_max_m_s": 5, "a_max_m_s2": 3}, "planner": "optacc", "separation_m": 3,
     "dt_s": 0.5, "vehicles": [{"sysid": 1, "waypoints": [{"lat": 1, "lon": 2}]},
                               {"sysid": 2, "waypoints": [{"lat": 1.0001, "lon": 2}]}]},
)


def _numbers(x: Any) -> Iterator[float]:
    if isinstance(x, float):
        yield x
    elif isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list | tuple):
        for v in x:
            yield from _numbers(v)
    elif hasattr(x, "__dataclass_fields__"):
        for f in fields(x):
            yield from _numbers(getattr(x, f.name))


def check_companion_body(doc: Any) -> None:
    from pydantic import ValidationError

    from companion.api.schemas import MissionIn

    try:
        body = MissionIn.model_validate(doc)
    except ValidationError:
        return
    spec = body.to_spec(25.0)
    # NaN is ObstacleSpec's "no centre" for polygons and boxes; everything else is a number
    shapes = [o.vertices if o.kind != "circle" else (o.lat_deg, o.lon_deg, o.radius_m)
              for o in spec.obstacles]
    bad = [x for x in _numbers((spec.vehicles, shapes, spec.v_max_m_s, spec.a_max_m_s2,
                                spec.altitude_m, spec.dt_s)) if not math.isfinite(x)]
    if bad or any(not -90 <= w.lat_deg <= 90 for v in spec.vehicles for w in v.waypoints):
        raise FuzzFailure("silent wrong result", f"MissionSpec with {bad}: {spec!r:.300}")


def _gcs_bodies() -> tuple[Any, ...]:
    out = []
    for b in COMPANION_BODIES:
        d = json.loads(json.dumps(b))
        for v in d["vehicles"]:
            for w in v["waypoints"]:
                w.setdefault("alt_m", 6)
        d["obstacles"] = [o for o in d.get("obstacles", []) if o["kind"] != "box"]
        d.pop("dt_s", None)
        d["sensors"] = [{"name": "s\u00e9nsor", "lat": 1, "lon": 2, "range_m": 50}]
        out.append(d)
    return tuple(out)


GCS_BODIES = _gcs_bodies()


def check_gcs_body(doc: Any) -> None:
    """gcs.schemas MissionIn + gcs.missions.validate, then the KML export must be XML."""
    import xml.etree.ElementTree as ET

    from pydantic import ValidationError

    from gcs.core.config import Settings
    from gcs.core.errors import InvalidField
    from gcs.missions.kml import export_kml
    from gcs.missions.validate import check_mission
    from gcs.schemas.mission import MissionIn

    try:
        m = MissionIn.model_validate(doc)
        check_mission(m, Settings(state_dir=Path(tempfile.gettempdir()), links=[]))
    except (ValidationError, InvalidField):
        return
    try:
        ET.fromstring(export_kml(m.model_dump()))
    except ET.ParseError as exc:
        raise FuzzFailure("KML export is not XML", f"{exc} for name {m.name!r}") from None


COMPANION_BODY = Target("companion-api-body", "companion.api.schemas MissionIn -> MissionSpec",
                        fs.json_documents(COMPANION_BODIES), check_companion_body)
GCS_BODY = Target("gcs-mission-body", "gcs MissionIn + validate.check_mission + export_kml",
                  fs.json_documents(GCS_BODIES), check_gcs_body)


# -- parsers: mission files ------------------------------------------------------------------------
PLAN_FILES = _load(fs.seed_files("*.plan"))
WAYPOINT_TEXTS = tuple(p.read_text() for p in fs.seed_files("*.waypoints"))


def _imported_ok(out: dict, what: str) -> None:
    for w in out["waypoints"]:
        if not (all(map(math.isfinite, (w["lat"], w["lon"], w["alt_m"])))
                and -90 <= w["lat"] <= 90 and -180 <= w["lon"] <= 180):
            raise FuzzFailure("silent wrong result", f"{what} waypoint {w}")
    if out["home"] is not None and not all(map(math.isfinite, out["home"])):
        raise FuzzFailure("silent wrong result", f"{what} home {out['home']}")
    strict_json(out, what)


def _check_import(parse, case: tuple[str, bool], what: str) -> None:  # noqa: ANN001
    """A mission-file importer: a valid import or InvalidField naming the cause."""
    from gcs.core.errors import InvalidField

    text, drop = case
    try:
        out = parse(text, drop_unsupported=drop)
    except InvalidField as exc:
        _named(exc.message)
        return
    _imported_ok(out, what)


def check_plan_text(case: tuple[str, bool]) -> None:
    from gcs.missions.plan_file import parse_plan

    _check_import(parse_plan, case, "parse_plan")


def check_waypoints_text(case: tuple[str, bool]) -> None:
    from gcs.missions.waypoints_file import parse_waypoints

    _check_import(parse_waypoints, case, "parse_waypoints")


HOSTILE_CELLS = ("nan", "inf", "-inf", "1e999", "-0", "99999999999999999999999", "", "0x10",
                 "\u0661", "1_0", "16.5", "-1", "4294967296", "+3", "3e2", "NaN")


@st.composite
def waypoint_texts(draw: st.DrawFn) -> str:
    """A real .waypoints file with cells replaced, rows dropped or duplicated."""
    lines = draw(st.sampled_from(WAYPOINT_TEXTS)).splitlines()
    for _ in range(draw(st.integers(1, 4))):
        n = draw(st.integers(0, len(lines) - 1))
        cols = lines[n].split("\t")
        how = draw(st.sampled_from(["cell", "cell", "cell", "drop", "dup", "cols"]))
        if how == "cell":
            c = draw(st.integers(0, len(cols) - 1))
            cols[c] = draw(st.one_of(st.sampled_from(HOSTILE_CELLS), st.text(max_size=6)))
            lines[n] = "\t".join(cols)
        elif how == "drop":
            del lines[n]
        elif how == "dup":
            lines.insert(n, lines[n])
        else:
            lines[n] = "\t".join(cols[:draw(st.integers(0, len(cols)))])
        if not lines:
            break
    return "\n".join(lines)


PLAN = Target("plan-file", "gcs.missions.plan_file.parse_plan (QGC .plan)",
              st.tuples(fs.json_texts(PLAN_FILES), st.booleans()), check_plan_text)
WAYPOINTS = Target("waypoints-file", "gcs.missions.waypoints_file.parse_waypoints (QGC WPL)",
                   st.tuples(st.one_of(waypoint_texts(), fs.mutated_text(WAYPOINT_TEXTS)),
                             st.booleans()), check_waypoints_text)

MAVLINK_TARGETS = (SITL, COMPANION, GCS, TLOG)
PARSER_TARGETS = (SCENARIO_DICT, SCENARIO_TEXT, COMPANION_BODY, GCS_BODY, PLAN, WAYPOINTS)
ALL_TARGETS = MAVLINK_TARGETS + PARSER_TARGETS
