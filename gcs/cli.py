"""`ecoswarm gcs`: run the browser ground control station."""

from __future__ import annotations

import argparse
import sys

from gcs.core.config import Settings


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm gcs", description=__doc__)
    p.add_argument("--host", default=None, help="listen address (127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="HTTP port (8000)")
    p.add_argument("--link", action="append", default=None, metavar="URI",
                   help="MAVLink link, tcp:HOST:PORT or udpin:HOST:PORT; repeatable "
                        "(default udpin:127.0.0.1:14550)")
    p.add_argument("--companion", default=None, metavar="URL",
                   help="companion API, e.g. http://127.0.0.1:8100")
    p.add_argument("--companion-token-file", default=None, metavar="FILE",
                   help="the companion API's bearer token, e.g. its <state dir>/api_token "
                        "(or ECOSWARM_GCS_COMPANION_TOKEN)")
    p.add_argument("--database-url", default=None, metavar="URL",
                   help="SQLAlchemy URL: sqlite:///FILE (default: gcs.sqlite3 in the state "
                        "dir) or postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB, shared by "
                        "several GCS processes (or ECOSWARM_GCS_DATABASE_URL)")
    p.add_argument("--state-dir", default=None, help="database and tlogs directory")
    p.add_argument("--tile-url", default=None, help="map tiles; '' for the offline grid only")
    p.add_argument("--signing-keys", default=None, metavar="DIR",
                   help="MAVLink 2 key store (sysid<N>.key), shared with companion and SITL")
    p.add_argument("--log-level", default="warning")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    overrides = {k: v for k, v in {"host": a.host, "port": a.port, "links": a.link,
                                   "companion_url": a.companion,
                                   "companion_token_file": a.companion_token_file,
                                   "database_url": a.database_url,
                                   "state_dir": a.state_dir, "tile_url": a.tile_url,
                                   "signing_keys": a.signing_keys}.items()
                 if v is not None}
    settings = Settings(**overrides)
    if settings.signing_keys is not None:
        from ecoswarm_common.keys import KeyStore, KeyStoreError

        try:
            keys = KeyStore(settings.signing_keys).list()
        except KeyStoreError as exc:
            print(f"ecoswarm gcs: {exc}", file=sys.stderr)
            return 2
        print("signing keys: " + (", ".join(f"sysid {k.sysid} {k.fingerprint}" for k in keys)
                                  or "none yet"))
    import uvicorn
    from sqlalchemy.engine import make_url

    from ecoswarm_common.log_redact import uvicorn_log_config
    from gcs.app import create_app

    print(f"ecoswarm gcs on http://{settings.host}:{settings.port}/  links: "
          f"{', '.join(settings.links)}  database: "
          f"{make_url(settings.resolved_database_url).render_as_string(hide_password=True)}")
    try:
        app = create_app(settings)
    except ValueError as exc:  # an unreadable companion token file, an unsupported database
        print(f"ecoswarm gcs: {exc}", file=sys.stderr)
        return 2
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=a.log_level,
                log_config=uvicorn_log_config())  # tokens out of DEBUG handshake lines
    return 0


if __name__ == "__main__":
    sys.exit(main())
