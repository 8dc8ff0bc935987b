"""`ecoswarm sitl`: run N emulated autopilots, each a MAVLink 2 endpoint ArduCopter-alike.

Instance i has sysid (sysid-base + i) and a TCP server on 127.0.0.1:(5760 + 10·i); optional
UDP out to a GCS, UDP in and a serial device. Parameters persist in one file per sysid under
--state-dir. When ready, one line per instance goes to stdout (and to --ready-file as JSON):

    ecoswarm-sitl ready instance=0 sysid=1 tcp=127.0.0.1:5760
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
from pathlib import Path

import pymap3d

from ecoswarm_common.farm import FarmError, load_farm
from ecoswarm_common.keys import KeyStore
from ecoswarm_common.link_uri import LinkError
from firmware_sitl.mavlink.endpoint import VehicleEndpoint
from firmware_sitl.mavlink.server import SitlServer
from firmware_sitl.mavlink.signing import SigningError, parse_key
from firmware_sitl.transport import Port, open_port
from firmware_sitl.types import GeoPoint

DEFAULT_HOME = "44.418163,26.086555,80"  # thesis GPS-hold point, ~80 m AMSL
DEFAULT_STATE_DIR = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local/state")) / \
    "ecoswarm" / "sitl"


class CliError(ValueError):
    """A bad option value; the message says which and why."""


def _home(text: str) -> GeoPoint:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise CliError(f"--home {text!r}: expected LAT,LON,ALT_M") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 9000):
        raise CliError(f"--home {text!r}: out of range")
    return GeoPoint(lat, lon, alt)


def _east_of(home: GeoPoint, east_m: float) -> GeoPoint:
    """The point ``east_m`` metres east of ``home`` (pymap3d), for spacing instances."""
    if east_m == 0.0:
        return home
    lat, lon, alt = pymap3d.ned2geodetic(0.0, east_m, 0.0, home.latitude_deg,
                                         home.longitude_deg, home.altitude_amsl_m)
    return GeoPoint(float(lat), float(lon), float(alt))


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise CliError(f"--param {text!r}: expected NAME=VALUE") from None


def _with_offset(hostport: str, offset: int) -> str:
    host, _, port = hostport.rpartition(":")
    if not port.isdigit():
        raise CliError(f"{hostport!r}: expected HOST:PORT")
    return f"{host or '127.0.0.1'}:{int(port) + offset}"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm sitl", description=__doc__.split("\n")[0])
    p.add_argument("--instances", "-n", type=int, default=1, help="number of vehicles (1)")
    p.add_argument("--home", default=DEFAULT_HOME, help=f"LAT,LON,ALT_M ({DEFAULT_HOME})")
    p.add_argument("--spacing", type=float, default=0.0, metavar="M",
                   help="place instance i this many metres east of --home (0: all at home)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="simulation speed-up over the wall clock; 0 = as fast as possible")
    p.add_argument("--sysid-base", type=int, default=1, help="sysid of instance 0 (1)")
    p.add_argument("--tcp-host", default="127.0.0.1", help="TCP server address (127.0.0.1)")
    p.add_argument("--tcp-port-base", type=int, default=5760,
                   help="TCP port of instance 0, +10 per instance; 0 = any free port (5760)")
    p.add_argument("--no-tcp", action="store_true", help="no TCP server")
    p.add_argument("--udp-out", nargs="?", const="127.0.0.1:14550", default=None,
                   metavar="HOST:PORT", help="also send to a GCS over UDP (127.0.0.1:14550)")
    p.add_argument("--udp-in", default=None, metavar="HOST:PORT",
                   help="also listen on UDP, port +10 per instance")
    p.add_argument("--serial", action="append", default=[], metavar="DEVICE:BAUD",
                   help="serial device for instance k (repeat in instance order)")
    p.add_argument("--uri", action="append", default=[], metavar="URI",
                   help="extra transport for instance 0 (tcp:, udp:, udpin:, serial:, loop:)")
    p.add_argument("--signing-key", default=None,
                   help="MAVLink 2 signing key for every vehicle: 64 hex digits or a "
                        "passphrase (default: a key stored per sysid by SETUP_SIGNING, if any)")
    p.add_argument("--signing-keys", type=Path, default=None, metavar="DIR",
                   help="key store shared with GCS and companion: instance sysid N signs "
                        "and verifies with DIR/sysid<N>.key (`ecoswarm keys new`)")
    p.add_argument("--state-dir", type=Path, default=DEFAULT_STATE_DIR,
                   help=f"per-vehicle parameter files ({DEFAULT_STATE_DIR})")
    p.add_argument("--no-persist", action="store_true", help="do not read or write state")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter at start (not persisted); repeatable")
    p.add_argument("--seed", type=int, default=0, help="noise seed of instance 0 (+i)")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors")
    p.add_argument("--gps", default=None, metavar="RECEIVER",
                   help="GPS receiver from the airframe file: neo_m8 (fitted) or zed_f9p_rtk")
    p.add_argument("--farm", type=Path, default=None, metavar="FILE",
                   help="ground sensors (TOML or JSON, ecoswarm_common.farm) the vehicles "
                        "collect from; all instances share one progress per sensor")
    p.add_argument("--duration", type=float, default=None, help="stop after this sim time (s)")
    p.add_argument("--ready-file", type=Path, default=None, help="write the ports here (JSON)")
    p.add_argument("--log-level", default="WARNING", help="Python logging level (WARNING)")
    return p


def _ports(args: argparse.Namespace, i: int) -> list[Port]:
    ports: list[Port] = []
    if not args.no_tcp:
        port = 0 if args.tcp_port_base == 0 else args.tcp_port_base + 10 * i
        ports.append(open_port(f"tcp:{args.tcp_host}:{port}"))
    if args.udp_out:
        ports.append(open_port(f"udp:{args.udp_out}"))
    if args.udp_in:
        ports.append(open_port(f"udpin:{_with_offset(args.udp_in, 10 * i)}"))
    if i < len(args.serial):
        ports.append(open_port(f"serial:{args.serial[i]}"))
    if i == 0:
        ports.extend(open_port(uri) for uri in args.uri)
    if not ports:
        raise CliError(f"instance {i} has no transport (remove --no-tcp or add one)")
    return ports


def _key_store(args: argparse.Namespace) -> KeyStore | None:
    if args.signing_keys is None:
        return None
    if args.signing_key:
        raise CliError("--signing-key and --signing-keys: give one of them")
    return KeyStore(args.signing_keys)


def _stored_key(store: KeyStore, sysid: int) -> bytes:
    key = store.load(sysid)
    if key is None:
        raise CliError(f"--signing-keys {store.root}: no key for sysid {sysid} (make one with "
                       f"`ecoswarm keys new --dir {store.root} --sysid {sysid}`)")
    return key


def _build(args: argparse.Namespace) -> list[VehicleEndpoint]:
    from firmware_sitl.airframe import AirframeError
    from firmware_sitl.farm_world import FarmWorld
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    home = _home(args.home)
    try:
        farm = load_farm(args.farm) if args.farm is not None else None
    except FarmError as exc:
        raise CliError(f"--farm {exc}") from None
    world = FarmWorld(farm, home.altitude_amsl_m) if farm is not None else None
    overrides = [_param(t) for t in args.param]
    shared_key = parse_key(args.signing_key) if args.signing_key else None
    store = _key_store(args)
    endpoints = []
    for i in range(args.instances):
        sysid = args.sysid_base + i
        if not 1 <= sysid <= 254:
            raise CliError(f"instance {i}: sysid {sysid} outside 1..254")
        state = None if args.no_persist else args.state_dir
        params_path = state / f"params_sysid{sysid}.json" if state else None
        key_path = state / f"signing_sysid{sysid}.key" if state else None
        try:
            vehicle = Vehicle(VehicleConfig(sysid=sysid, home=_east_of(home, i * args.spacing),
                                            seed=args.seed + i,
                                            noise=not args.no_noise, params_path=params_path,
                                            gps_receiver=args.gps, farm=farm),
                              farm_world=world)
        except AirframeError as exc:
            raise CliError(f"--gps: {exc}") from None
        for name, value in overrides:
            try:
                vehicle.params.set(name, value, persist=False)
            except ValueError as exc:
                raise CliError(f"--param: {exc}") from None
        key = shared_key if store is None else _stored_key(store, sysid)
        if key is None and store is None and key_path is not None and key_path.exists():
            key = bytes.fromhex(key_path.read_text().strip())
        if state is not None:
            state.mkdir(parents=True, exist_ok=True)
        endpoints.append(VehicleEndpoint(vehicle, sysid, _ports(args, i), key, key_path))
    return endpoints


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    if args.instances < 1:
        print("ecoswarm sitl: --instances must be >= 1", file=sys.stderr)
        return 2
    try:
        endpoints = _build(args)
    except (CliError, LinkError, SigningError, OSError) as exc:
        print(f"ecoswarm sitl: {exc}", file=sys.stderr)
        return 2
    server = SitlServer(endpoints, speedup=args.speedup if args.speedup > 0 else None)
    ready = []
    for i, ep in enumerate(endpoints):
        uris = [port.uri for port in ep.ports]
        tcp = next((u[4:] for u in uris if u.startswith("tcp:")), None)
        ready.append({"instance": i, "sysid": ep.sysid, "tcp": tcp, "uris": uris})
        print(f"ecoswarm-sitl ready instance={i} sysid={ep.sysid} "
              + " ".join(u.replace(":", "=", 1) for u in uris), flush=True)
    if args.ready_file is not None:
        tmp = args.ready_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(ready))
        tmp.replace(args.ready_file)

    def _stop(signum: int, frame: object) -> None:
        server.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        server.run(until_sim_s=args.duration)
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    status = main()
    # Everything is closed and persisted by now; skip the interpreter's ~1 s teardown of the
    # numerical libraries so test fixtures that stop many SITL processes stay quick.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
