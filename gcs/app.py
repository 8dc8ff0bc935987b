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
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from gcs.api.headers import SecurityHeaders
from gcs.api.main import api_router
from gcs.core.config import Settings
from gcs.core.errors import GcsError
from gcs.db.recovery import recover
from gcs.db.session import init_db, make_engine
from gcs.execution import Executor
from gcs.login_limit import LimitConfig, LoginLimiter
from gcs.recorder import FlightRecorder
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub, load_signing_keys
from gcs.tlog_retention import TlogLimits

API = "/api/v1"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    companion_token = settings.resolved_companion_token()  # a bad token file fails here

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.state_dir.mkdir(parents=True, exist_ok=True)
        engine = make_engine(settings.resolved_database_url)
        app.state.sessions = init_db(engine, settings.first_admin_password)
        # close what a GCS that died left open (flights, executing missions): gcs.db.recovery
        app.state.recovery = await asyncio.to_thread(recover, app.state.sessions,
                                                     settings.tlog_dir)
        hub = TelemetryHub(settings.links, settings.gcs_sysid, settings.gcs_compid,
                           settings.request_rate_hz, settings.heartbeat_hz,
                           load_signing_keys(settings.signing_keys))
        app.state.hub = hub
        app.state.commander = Commander(hub, settings.command_timeout_s)
        app.state.executor = Executor(hub, app.state.commander, settings.companion_url,
                                      companion_token=companion_token)
        app.state.recorder = FlightRecorder(hub, settings.tlog_dir, app.state.sessions,
                                            TlogLimits.from_settings(settings))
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
    app.state.login_limiter = LoginLimiter(LimitConfig(
        settings.login_max_failures_per_user, settings.login_max_failures_per_address,
        settings.login_window_s))
    # same origin only unless configured; bearer tokens, no cookies: no credentials mode
    app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                       allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
                       allow_headers=["Authorization", "Content-Type"], max_age=600)
    app.add_middleware(SecurityHeaders, tile_url=settings.tile_url)

    @app.exception_handler(GcsError)
    async def _gcs_error(_: Request, exc: GcsError) -> JSONResponse:
        return JSONResponse(exc.to_dict(), status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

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
    web = settings.web_dir
    if (web / "node_modules").is_dir():
        app.mount("/vendor", StaticFiles(directory=web / "node_modules"), name="vendor")
    if web.is_dir():
        app.mount("/static", StaticFiles(directory=web), name="static")

        @app.get("/", include_in_schema=False)
        async def index() -> FileResponse:
            return FileResponse(web / "index.html")

    return app
