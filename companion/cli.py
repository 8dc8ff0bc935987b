"""`ecoswarm companion`: plan, fly and relay for one or more autopilots.

    ecoswarm companion --autopilot tcp:127.0.0.1:5760 [--autopilot URI …] \\
        [--gcs udp:127.0.0.1:14550] [--api 127.0.0.1:8100]

Autopilot URIs: tcp:HOST:PORT (connect), udp:HOST:PORT (send to), udpin:HOST:PORT (listen),
serial:/dev/ttyX:BAUD. GCS URIs the same (QGC/MAVProxy: udp:127.0.0.1:14550). The HTTP API
(OpenAPI at /openapi.json) is on 127.0.0.1:8100 by default. Settings not given here come from
ECOSWARM_COMPANION_* environment variables (companion.settings).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from ecoswarm_common.keys import KeyStoreError
from ecoswarm_common.link_uri import LinkError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm companion", description=__doc__.split("\n")[0])
    p.add_argument("--autopilot", action="append", default=[], metavar="URI",
                   help="autopilot link (repeatable; default tcp:127.0.0.1:5760)")
    p.add_argument("--gcs", action="append", default=[], metavar="URI",
                   help="GCS link (repeatable), e.g. udp:127.0.0.1:14550")
    p.add_argument("--api", default=None, metavar="HOST:PORT",
                   help="HTTP API address (127.0.0.1:8100)")
    p.add_argument("--state-dir", type=Path, default=None, help="where missions are persisted")
    p.add_argument("--api-token-file", type=Path, default=None,
                   help="HTTP API bearer token file (default <state dir>/api_token, created "
                        "0600; or ECOSWARM_COMPANION_API_TOKEN)")
    p.add_argument("--speedup", type=float, default=None,
                   help="SITL speed-up: run the companion clock this much faster (1)")
    p.add_argument("--setpoint-rate", type=float, default=None, metavar="HZ",
                   help="default setpoint stream rate, 1..50 Hz (25)")
    p.add_argument("--gcs-loss", choices=("rtl", "continue"), default=None,
                   help="on GCS link loss: return home (rtl, default) or continue")
    p.add_argument("--signing-keys", type=Path, default=None, metavar="DIR",
                   help="MAVLink 2 key store shared with GCS and SITL: sign as sysid N with "
                        "DIR/sysid<N>.key, forward only what verifies")
    p.add_argument("--log-level", default="WARNING", help="Python logging level (WARNING)")
    return p


def settings_from_args(args: argparse.Namespace):  # noqa: ANN201 - CompanionSettings
    from companion.settings import CompanionSettings

    over: dict = {}
    if args.autopilot:
        over["autopilots"] = args.autopilot
    if args.gcs:
        over["gcs"] = args.gcs
    if args.api:
        host, _, port = args.api.rpartition(":")
        if not port.isdigit():
            raise ValueError(f"--api {args.api!r}: expected HOST:PORT")
        over["api_host"], over["api_port"] = host or "127.0.0.1", int(port)
    for name, key in (("state_dir", "state_dir"), ("api_token_file", "api_token_file"),
                      ("speedup", "speedup"),
                      ("setpoint_rate", "setpoint_rate_hz"), ("gcs_loss", "gcs_loss_action"),
                      ("signing_keys", "signing_keys")):
        if getattr(args, name) is not None:
            over[key] = getattr(args, name)
    return CompanionSettings(**over)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    from ecoswarm_common.log_redact import install_on_root, uvicorn_log_config

    install_on_root()  # no token in a log line, whatever logs it
    from pydantic import ValidationError

    from companion.api.auth import resolve_api_token

    try:
        settings = settings_from_args(args)
        api_token = resolve_api_token(settings)  # ApiTokenError is a ValueError
    except (ValueError, ValidationError) as exc:
        print(f"ecoswarm companion: {exc}", file=sys.stderr)
        return 2
    import uvicorn

    from companion.api import create_app
    from companion.service import CompanionService

    try:
        service = CompanionService(settings)
    except KeyStoreError as exc:
        print(f"ecoswarm companion: {exc}", file=sys.stderr)
        return 2
    try:
        service.start()
    except (LinkError, OSError) as exc:
        print(f"ecoswarm companion: {exc}", file=sys.stderr)
        service.stop()
        return 2
    config = uvicorn.Config(create_app(service, api_token), host=settings.api_host,
                            port=settings.api_port,
                            log_level=args.log_level.lower(), log_config=uvicorn_log_config())
    server = uvicorn.Server(config)
    signal.signal(signal.SIGTERM, lambda *_: setattr(server, "should_exit", True))
    try:
        server.run()
    except KeyboardInterrupt:  # Ctrl-C: stop as on SIGTERM, without a traceback
        pass
    finally:
        service.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
