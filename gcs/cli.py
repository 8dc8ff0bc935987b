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
    p.add_argument("--database-url", default=None, help="SQLAlchemy URL (SQLite in state dir)")
    p.add_argument("--state-dir", default=None, help="database and tlogs directory")
    p.add_argument("--tile-url", default=None, help="map tiles; '' for the offline grid only")
    p.add_argument("--log-level", default="warning")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    overrides = {k: v for k, v in {"host": a.host, "port": a.port, "links": a.link,
                                   "companion_url": a.companion, "database_url": a.database_url,
                                   "state_dir": a.state_dir, "tile_url": a.tile_url}.items()
                 if v is not None}
    settings = Settings(**overrides)
    import uvicorn

    from gcs.app import create_app

    print(f"ecoswarm gcs on http://{settings.host}:{settings.port}/  links: "
          f"{', '.join(settings.links)}  database: {settings.resolved_database_url}")
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                log_level=a.log_level)
    return 0


if __name__ == "__main__":
    sys.exit(main())
