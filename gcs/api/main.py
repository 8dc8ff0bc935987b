"""The /api/v1 router: one router per domain."""

from fastapi import APIRouter

from gcs.api.routes import (
    auth,
    execution,
    farm,
    files,
    flights,
    health,
    missions,
    plans,
    users,
    vehicles,
    ws,
)
from gcs.api.routes import signing as signing_routes

api_router = APIRouter()
for r in (health, auth, users, vehicles, files, missions, execution, plans, flights, ws,
          signing_routes, farm):
    api_router.include_router(r.router)
