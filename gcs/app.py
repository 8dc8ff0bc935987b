"""The GCS application: FastAPI with the API under /api/v1, the page at /, telemetry hub,
flight recorder and executor started in the lifespan; CORS (same origin unless configured),
browser security headers (gcs.api.headers) and the log-in limiter (gcs.login_limit)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, IntegrityError, OperationalError

from gcs.api.headers import SecurityHeaders
from gcs.api.main import api_router
from gcs.api.page import mount_page
from gcs.api.routes.ws import OpenSockets
from gcs.core.config import Settings
from gcs.core.errors import Conflict, DatabaseUnavailable, GcsError, InvalidField
from gcs.db.ownership import gcs_id
from gcs.db.recovery import recover
from gcs.db.session import init_db, make_engine
from gcs.execution import Executor
from gcs.login_limit import LimitConfig, LoginLimiter
from gcs.recorder import FlightRecorder
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub, load_signing_keys
from gcs.tlog_retention import TlogLimits
from gcs.tls import resolve_tls

API = "/api/v1"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    companion_token = settings.resolved_companion_token()  # a bad token file fails here
    tls = resolve_tls(settings)  # a bad certificate or key, or clashing options, fail here
    engine = make_engine(settings.resolved_database_url)  # an unsupported URL fails here

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.state_dir.mkdir(parents=True, exist_ok=True)
        owner = app.state.gcs_id = gcs_id(settings.state_dir, settings.gcs_id)
        # migrations wait for any other GCS migrating the same database: gcs.db.migrate
        app.state.sessions = await asyncio.to_thread(init_db, engine,
                                                     settings.first_admin_password)
        # close what this GCS left open when it died (flights, executing missions), never
        # another GCS's rows in a shared database: gcs.db.recovery
        app.state.recovery = await asyncio.to_thread(recover, app.state.sessions,
                                                     settings.tlog_dir, owner)
        hub = TelemetryHub(settings.links, settings.gcs_sysid, settings.gcs_compid,
                           settings.request_rate_hz, settings.heartbeat_hz,
                           load_signing_keys(settings.signing_keys), settings.keyed_only)
        app.state.hub = hub
        app.state.commander = Commander(hub, settings.command_timeout_s)
        app.state.executor = Executor(hub, app.state.commander, settings.companion_url,
                                      companion_token=companion_token,
                                      companion_urls=settings.companion_urls)
        app.state.recorder = FlightRecorder(hub, settings.tlog_dir, app.state.sessions,
                                            TlogLimits.from_settings(settings), owner=owner)
        await app.state.recorder.start()
        await hub.start()
        try:
            yield
        finally:
            await hub.stop()
            app.state.recorder.close_all()
            await app.state.executor.close()
            engine.dispose()

    app = FastAPI(title="ecoswarm GCS", version="0.1.0", lifespan=lifespan,
                  openapi_url="/openapi.json",
                  description="Browser ground control station: vehicles, commands, missions, "
                              "plan preview, execution, files, flight logs.")
    app.state.settings = settings
    app.state.tls = tls  # gcs.tls.TlsFiles or None: what `ecoswarm gcs` gives uvicorn
    app.state.open_sockets = OpenSockets()  # so disabling a user closes their WebSockets
    app.state.login_limiter = LoginLimiter(LimitConfig(
        settings.login_max_failures_per_user, settings.login_max_failures_per_address,
        settings.login_window_s))
    # same origin only unless configured; bearer tokens, no cookies: no credentials mode
    app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                       allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
                       allow_headers=["Authorization", "Content-Type"], max_age=600)
    app.add_middleware(SecurityHeaders, tile_url=settings.tile_url,
                       hsts_max_age_s=settings.hsts_max_age_s)

    @app.exception_handler(GcsError)
    async def _gcs_error(_: Request, exc: GcsError) -> JSONResponse:
        return JSONResponse(exc.to_dict(), status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    # the database's own refusals, typed: a unique key taken by a concurrent write (another
    # GCS on the same PostgreSQL), a value the server cannot store (PostgreSQL: a NUL character)
    @app.exception_handler(IntegrityError)
    async def _integrity(_: Request, exc: IntegrityError) -> JSONResponse:
        err = Conflict("the change conflicts with one made at the same time (try again): "
                       f"{str(exc.orig).splitlines()[0][:300]}")
        return JSONResponse(err.to_dict(), status_code=err.status_code)

    @app.exception_handler(DataError)
    async def _data(_: Request, exc: DataError) -> JSONResponse:
        err = InvalidField(f"the database refused a value: {str(exc.orig).splitlines()[0][:300]}")
        return JSONResponse(err.to_dict(), status_code=err.status_code)

    @app.exception_handler(OperationalError)
    async def _db_down(_: Request, exc: OperationalError) -> JSONResponse:
        err = DatabaseUnavailable("the database does not answer (try again): "
                                  f"{str(exc.orig).splitlines()[0][:300]}")
        return JSONResponse(err.to_dict(), status_code=err.status_code,
                            headers={"Retry-After": "2"})

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's default echoes the input, which fails to encode when it is NaN: keep
        # loc/msg/type only, and lead with a sentence naming the first field at fault.
        detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")),
                   "type": str(e.get("type", ""))} for e in exc.errors()]
        first = detail[0] if detail else {"loc": [], "msg": "invalid request"}
        field = ".".join(str(x) for x in first["loc"][1:]) or None
        message = f"{field}: {first['msg']}" if field else first["msg"]
        return JSONResponse({"cause": "invalid_input", "message": message, "field": field,
                             "detail": detail}, status_code=422)

    app.include_router(api_router, prefix=API)
    mount_page(app, settings.web_dir)  # warns, and says so on the page, without node_modules
    return app
