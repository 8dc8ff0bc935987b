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
    p.add_argument("--companion-member", action="append", default=None, metavar="URL",
                   help="one companion per vehicle (repeatable): collect missions are "
                        "assigned by the GCS and flown by these (gcs/members.py)")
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
    p.add_argument("--tls-cert", default=None, metavar="FILE",
                   help="serve HTTPS with this PEM certificate (chain); needs --tls-key")
    p.add_argument("--tls-key", default=None, metavar="FILE",
                   help="the certificate's unencrypted PEM private key")
    p.add_argument("--tls-self-signed", action="store_true", default=None,
                   help="serve HTTPS with a self-signed certificate made once and kept in "
                        "<state dir>/tls; its SHA-256 fingerprint is printed")
    p.add_argument("--tls-name", action="append", default=None, metavar="NAME",
                   help="another host name or address for the self-signed certificate "
                        "(besides localhost, 127.0.0.1, this host's name); repeatable")
    p.add_argument("--keyed-only", action="store_true", default=None,
                   help="with --signing-keys: drop and count every frame from a sysid that has "
                        "no key (it never becomes a vehicle)")
    p.add_argument("--log-level", default="warning")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    overrides = {k: v for k, v in {"host": a.host, "port": a.port, "links": a.link,
                                   "companion_url": a.companion,
                                   "companion_urls": a.companion_member,
                                   "companion_token_file": a.companion_token_file,
                                   "database_url": a.database_url,
                                   "state_dir": a.state_dir, "tile_url": a.tile_url,
                                   "signing_keys": a.signing_keys,
                                   "tls_cert_file": a.tls_cert, "tls_key_file": a.tls_key,
                                   "tls_self_signed": a.tls_self_signed,
                                   "tls_names": a.tls_name,
                                   "keyed_only": a.keyed_only}.items()
                 if v is not None}
    try:
        settings = Settings(**overrides)
    except ValueError as exc:  # pydantic's ValidationError: the field and why
        print(f"ecoswarm gcs: {exc}", file=sys.stderr)
        return 2
    if settings.signing_keys is not None:
        from ecoswarm_common.keys import KeyStore, KeyStoreError

        try:
            keys = KeyStore(settings.signing_keys).list()
        except KeyStoreError as exc:
            print(f"ecoswarm gcs: {exc}", file=sys.stderr)
            return 2
        print("signing keys: " + (", ".join(f"sysid {k.sysid} {k.fingerprint}" for k in keys)
                                  or "none yet")
              + ("; keyed-only: frames from other sysids are dropped" if settings.keyed_only
                 else ""))
    import uvicorn
    from sqlalchemy.engine import make_url

    from ecoswarm_common.log_redact import uvicorn_log_config
    from gcs.app import create_app

    try:
        app = create_app(settings)
    except ValueError as exc:  # an unreadable companion token file, a bad TLS file (TlsError),
        # an unsupported database
        print(f"ecoswarm gcs: {exc}", file=sys.stderr)
        return 2
    tls = app.state.tls
    print(f"ecoswarm gcs on {'https' if tls else 'http'}://{settings.host}:{settings.port}/  "
          f"links: {', '.join(settings.links)}  database: "
          f"{make_url(settings.resolved_database_url).render_as_string(hide_password=True)}")
    if tls:
        print(f"TLS: {'self-signed ' if tls.self_signed else ''}certificate {tls.cert_path} "
              f"({tls.note}), valid until {tls.not_after_utc:%Y-%m-%d %H:%M} UTC\n"
              f"TLS SHA-256 fingerprint: {tls.fingerprint_sha256}", flush=True)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=a.log_level,
                log_config=uvicorn_log_config(),  # tokens out of DEBUG handshake lines
                ssl_certfile=tls and str(tls.cert_path), ssl_keyfile=tls and str(tls.key_path))
    return 0


if __name__ == "__main__":
    sys.exit(main())
