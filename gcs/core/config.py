"""GCS settings (pydantic-settings): environment variables prefixed ``ECOSWARM_GCS_``.

Example: ``ECOSWARM_GCS_DATABASE_URL=postgresql+psycopg://...`` or
``ECOSWARM_GCS_LINKS='["tcp:127.0.0.1:5760","udpin:0.0.0.0:14550"]'``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

REPO_ROOT = Path(__file__).resolve().parents[2]


def _default_state_dir() -> Path:
    return Path.home() / ".local" / "state" / "ecoswarm" / "gcs"


class Settings(BaseSettings):
    """Everything the GCS reads at start-up; nothing is read from the environment later."""

    model_config = SettingsConfigDict(env_prefix="ECOSWARM_GCS_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    state_dir: Path = Field(default_factory=_default_state_dir)
    # SQLAlchemy URL: empty = SQLite file in state_dir; postgresql+psycopg://USER:PW@HOST/DB
    # for a database shared by several GCS processes (gcs/README.md, "PostgreSQL")
    database_url: str = Field("", repr=False)
    gcs_id: str = Field("", max_length=64)  # name in a shared database; "" = state_dir/gcs_id
    web_dir: Path = REPO_ROOT / "web"
    # MAVLink links, one reader task each: tcp:HOST:PORT (client) or udpin:HOST:PORT (listen)
    links: list[str] = Field(default_factory=lambda: ["udpin:127.0.0.1:14550"])
    gcs_sysid: int = Field(255, ge=1, le=255)
    gcs_compid: int = Field(190, ge=0, le=255)
    companion_url: str = ""  # e.g. http://127.0.0.1:8100; empty = plain MAVLink missions
    # one companion per vehicle (each `ecoswarm companion` with one --autopilot): a collect
    # mission's sensors are assigned by the GCS and its members coordinated (gcs.members)
    companion_urls: list[str] = Field(default_factory=list)
    tile_url: str = "https://tile.openstreetmap.org/{z}/{x}/{y}.png"
    tile_attribution: str = "© OpenStreetMap contributors"
    fence_ceiling_m: float = Field(100.0, gt=0)  # ArduCopter FENCE_ALT_MAX default
    fence_radius_m: float = Field(300.0, gt=0)  # ArduCopter FENCE_RADIUS default
    max_mission_extent_m: float = Field(20000.0, gt=0)  # every point within this of the first
    token_ttl_s: float = Field(12 * 3600.0, gt=0)  # absolute: a shift, no sliding renewal
    ws_token_check_s: float = Field(5.0, gt=0)  # open WebSockets re-check their token this often
    login_max_failures_per_user: int = Field(5, ge=1)  # within login_window_s, then 429
    login_max_failures_per_address: int = Field(20, ge=1)  # within login_window_s, then 429
    login_window_s: float = Field(60.0, gt=0)
    # origins (scheme://host:port) other than the GCS's own allowed to call the API from a
    # browser (CORS) and to open the WebSocket; empty = same origin only
    cors_origins: list[str] = Field(default_factory=list)
    # bearer token of the companion's API (or companion_token_file); never in a repr
    companion_token: str = Field("", repr=False)
    companion_token_file: Path | None = None  # e.g. the companion's <state_dir>/api_token
    first_admin_password: str = Field("admin", repr=False)  # must be changed at first log-in
    # each WebSocket client gets at most this many snapshots per second of each vehicle; a
    # vehicle's newer snapshot replaces one still waiting (latest value, no queue growth)
    ws_rate_hz: float = Field(10.0, gt=0, le=50)
    # flight logs (gcs.recorder, gcs.tlog_retention): a flight's .tlog goes on in a new file
    # past tlog_max_file_mb; closed logs are deleted, oldest first, past tlog_max_age_days
    # and beyond tlog_max_total_mb for all logs (which must cover tlog_max_file_mb x the
    # vehicles flying at once: that much is kept free for the open logs); 0 = no limit
    tlog_max_file_mb: float = Field(16.0, gt=0)
    tlog_max_total_mb: float = Field(2000.0, ge=0)
    tlog_max_age_days: float = Field(30.0, ge=0)
    # a flight whose vehicle has been silent this long is closed (it vanished while armed);
    # heard again armed, it goes on in a new log
    flight_silence_timeout_s: float = Field(60.0, gt=0)
    # GCS HEARTBEAT rate; raise it when vehicles/companion run faster than real time (their
    # 5 s GCS-loss timers run on simulated time)
    heartbeat_hz: float = Field(1.0, gt=0, le=50)
    # six sends 0.5 s apart: at 10 % loss each way 1.5 s (three sends) lost ~1 command in 20
    # (ecoswarm bench reliability --only links)
    command_timeout_s: float = Field(3.0, gt=0)
    request_rate_hz: float = Field(10.0, ge=0)  # position/attitude stream rate asked of vehicles
    # MAVLink 2 signing key store (sysid<N>.key, `ecoswarm keys`), shared with companion and
    # SITL; None = signing off
    signing_keys: Path | None = None
    # HTTPS (gcs/tls.py): a PEM certificate and its key, or a self-signed pair made once and
    # kept in <state_dir>/tls (its SHA-256 fingerprint printed at start, in /health); neither =
    # plain HTTP. tls_names: more names/addresses for the self-signed one (a LAN name or IP)
    tls_cert_file: Path | None = None
    tls_key_file: Path | None = None
    tls_self_signed: bool = False
    tls_names: list[str] = Field(default_factory=list)
    hsts_max_age_s: int = Field(365 * 24 * 3600, ge=0)  # Strict-Transport-Security on https
    # drop (and count per sysid) every frame from a sysid that has no key in signing_keys:
    # such a sysid never becomes a vehicle; needs signing_keys
    keyed_only: bool = False

    @model_validator(mode="after")
    def _keyed_only_needs_keys(self) -> Settings:
        if self.keyed_only and self.signing_keys is None:
            raise ValueError("keyed_only needs signing_keys (--signing-keys DIR): without a "
                             "key store every frame would be dropped")
        return self

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{self.state_dir / 'gcs.sqlite3'}"

    @property
    def tlog_dir(self) -> Path:
        return self.state_dir / "tlogs"

    @property
    def tls_dir(self) -> Path:
        return self.state_dir / "tls"

    def resolved_companion_token(self) -> str:
        """``companion_token``, else the first line of ``companion_token_file``, else ''."""
        if self.companion_token or self.companion_token_file is None:
            return self.companion_token
        try:
            token = self.companion_token_file.read_text().strip()
        except OSError as exc:
            raise ValueError(f"companion_token_file {self.companion_token_file}: "
                             f"{exc.strerror}") from exc
        if not token:
            raise ValueError(f"companion_token_file {self.companion_token_file} is empty")
        return token


@lru_cache
def get_settings() -> Settings:
    return Settings()
