"""The companion's HTTP/JSON API (FastAPI): one router per domain, OpenAPI at /openapi.json;
every route but the health check needs the bearer token (companion.api.auth)."""

from __future__ import annotations

import math

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from companion.api.auth import TokenRequired, resolve_api_token
from companion.api.farm import router as farm_router
from companion.api.health import router as health_router
from companion.api.missions import missions, plans
from companion.geo import GeoError
from companion.planning.errors import PlanningError
from companion.service import CompanionService, ServiceError


def _loc(field: str | None) -> list[str | int]:
    """``vehicles[0].waypoints`` as pydantic's (and the GCS's) ["body", "vehicles", 0, ...]."""
    parts = field.replace("[", ".").replace("]", "").split(".") if field else []
    return ["body", *(int(p) if p.isdigit() else p for p in parts if p)]


def _json_safe(x: object) -> object:
    """NaN and infinities (which the 422 echoes back as the bad input) as strings."""
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def create_app(service: CompanionService, api_token: str | None = None) -> FastAPI:
    """``api_token`` None = resolved from the service's settings (companion.api.auth)."""
    app = FastAPI(title="ecoswarm companion",
                  description="Plans, flies and relays: the thesis's on-board RETPINC unit.",
                  version="1.0")
    app.state.service = service
    app.state.api_token = api_token or resolve_api_token(service.settings)
    app.include_router(health_router)  # /health public, /vehicles need the token
    app.include_router(plans, dependencies=[TokenRequired])
    app.include_router(missions, dependencies=[TokenRequired])
    app.include_router(farm_router)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = jsonable_encoder(exc.errors(), custom_encoder={
            float: lambda f: f if math.isfinite(f) else str(f)})
        return JSONResponse(status_code=422, content={"detail": _json_safe(errors)})

    @app.exception_handler(PlanningError)
    async def planning_error(request: Request, exc: PlanningError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": [
            {"loc": _loc(exc.field), "msg": exc.message, "type": exc.cause}]})

    @app.exception_handler(GeoError)
    async def geo_error(request: Request, exc: GeoError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": [
            {"loc": _loc(exc.field), "msg": str(exc), "type": "invalid_input"}]})

    @app.exception_handler(ServiceError)
    async def service_error(request: Request, exc: ServiceError) -> JSONResponse:
        if exc.status == 422:
            return JSONResponse(status_code=422, content={"detail": [
                {"loc": _loc(exc.field), "msg": str(exc), "type": "invalid_input"}]})
        return JSONResponse(status_code=exc.status, content={"detail": str(exc)})

    return app
