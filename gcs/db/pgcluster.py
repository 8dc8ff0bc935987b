"""A throwaway PostgreSQL server in a temporary directory, for tests and benchmarks.

    with PgCluster.start() as pg:            # initdb + pg_ctl start on a free loopback port
        url = pg.create_database("t1")        # postgresql+psycopg://ecoswarm:…@127.0.0.1:P/t1
        ...
        pg.drop_database("t1")
    # stopped (pg_ctl stop -m fast) and its directory removed

The binaries are Debian's (``apt-get install postgresql``: /usr/lib/postgresql/<N>/bin, the
newest N), or the ``ECOSWARM_PG_BIN`` directory. PostgreSQL refuses to run as root: as root
the server runs as the ``postgres`` user the Debian package creates (its directory in /tmp,
owned by that user). It listens on 127.0.0.1 only (socket in its own directory), with a
random password for its superuser ``ecoswarm`` (scram-sha-256). ``fsync`` stays on: the
figures measured on it are those of a real server.
"""

from __future__ import annotations

import os
import pwd
import secrets
import shutil
import socket
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

SUPERUSER = "ecoswarm"
RUN_AS = "postgres"  # when we are root


class PgUnavailable(RuntimeError):
    """No PostgreSQL server binaries here (the message says how to install them)."""


class PgFailed(RuntimeError):
    """initdb or pg_ctl failed; the message carries the end of its output or log."""


def find_bin_dir() -> Path:
    env = os.environ.get("ECOSWARM_PG_BIN")
    if env:
        if (Path(env) / "pg_ctl").is_file():
            return Path(env)
        raise PgUnavailable(f"ECOSWARM_PG_BIN={env} holds no pg_ctl")
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl"),
                   key=lambda p: int(p.parent.parent.name) if p.parent.parent.name.isdigit()
                   else 0)
    if not found:
        raise PgUnavailable("no PostgreSQL server (/usr/lib/postgresql/*/bin/pg_ctl): "
                            "apt-get install postgresql (tools/setup_postgres.sh)")
    return found[-1].parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class PgCluster:
    """A running server: ``url(db)`` names a database on it, ``admin_url`` the maintenance
    one (``postgres``)."""

    root: Path
    bin_dir: Path
    port: int
    password: str
    user: pwd.struct_passwd | None  # whom the server runs as (None: ourselves)

    @property
    def data_dir(self) -> Path:
        return self.root / "data"

    @property
    def log_path(self) -> Path:
        return self.root / "server.log"

    def url(self, database: str) -> str:
        return (f"postgresql+psycopg://{SUPERUSER}:{self.password}@127.0.0.1:{self.port}/"
                f"{database}")

    @property
    def admin_url(self) -> str:
        return self.url("postgres")

    # -- lifecycle ---------------------------------------------------------------------------
    @classmethod
    def start(cls, tries: int = 3) -> PgCluster:
        bin_dir = find_bin_dir()
        user = pwd.getpwnam(RUN_AS) if os.geteuid() == 0 else None
        if os.geteuid() == 0 and user is None:
            raise PgUnavailable(f"running as root and no {RUN_AS!r} user to run PostgreSQL as")
        root = Path(tempfile.mkdtemp(prefix="ecoswarm-pg-"))
        cluster = cls(root, bin_dir, 0, secrets.token_urlsafe(18), user)
        try:
            cluster._initdb()
            for attempt in range(tries):  # a free port can be taken before the server binds
                cluster.port = _free_port()
                try:
                    cluster.resume()
                    break
                except PgFailed:
                    if attempt == tries - 1:
                        raise
        except BaseException:
            cluster.remove()
            raise
        return cluster

    def _run(self, argv: list[str], timeout_s: float = 120.0) -> str:
        kw: dict = {}
        if self.user is not None:
            kw = {"user": self.user.pw_uid, "group": self.user.pw_gid, "extra_groups": []}
        env = dict(os.environ, LC_ALL="C.UTF-8", LANG="C.UTF-8")
        if self.user is not None:
            env["HOME"] = str(self.root)
        p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s, env=env,
                           cwd=self.root, **kw)
        if p.returncode != 0:
            log = self.log_path.read_text(errors="replace")[-2000:] if \
                self.log_path.exists() else ""
            raise PgFailed(f"{Path(argv[0]).name} failed ({p.returncode}): "
                           f"{(p.stdout + p.stderr)[-2000:]}\n{log}")
        return p.stdout

    def _initdb(self) -> None:
        (self.root / "sock").mkdir()
        pwfile = self.root / "pw"
        pwfile.write_text(self.password + "\n")
        if self.user is not None:
            for path in (self.root, self.root / "sock", pwfile):
                os.chown(path, self.user.pw_uid, self.user.pw_gid)
        self._run([str(self.bin_dir / "initdb"), "-D", str(self.data_dir), "-U", SUPERUSER,
                   f"--pwfile={pwfile}", "--auth=scram-sha-256", "-E", "UTF8",
                   "--locale=C.UTF-8", "--no-instructions"])
        pwfile.unlink()

    def _pg_ctl(self, *args: str) -> str:
        return self._run([str(self.bin_dir / "pg_ctl"), "-D", str(self.data_dir), *args])

    def resume(self) -> None:
        """Start the server (again, after ``stop``) on its port."""
        self._pg_ctl("start", "-w", "-t", "60", "-l", str(self.log_path),
                     "-o", f"-k {self.root / 'sock'} -p {self.port} "
                           "-c listen_addresses=127.0.0.1")

    def stop(self) -> None:
        if (self.data_dir / "postmaster.pid").exists():
            self._pg_ctl("stop", "-m", "fast", "-w", "-t", "60")

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> PgCluster:
        return self

    def __exit__(self, *_: object) -> None:
        try:
            self.stop()
        finally:
            self.remove()

    # -- databases ---------------------------------------------------------------------------
    def create_database(self, name: str) -> str:
        """A new empty database ``name``; its URL."""
        self._admin(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def drop_database(self, name: str) -> None:
        """Drop ``name``, closing any session still on it (a killed GCS's, say)."""
        self._admin(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def _admin(self, sql: str) -> None:
        import psycopg

        with psycopg.connect(host="127.0.0.1", port=self.port, user=SUPERUSER,
                             password=self.password, dbname="postgres",
                             autocommit=True, connect_timeout=10) as conn:
            conn.execute(sql)  # type: ignore[arg-type]
