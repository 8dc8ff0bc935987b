"""FastAPI dependencies: the one CompanionService of the app."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from companion.service import CompanionService


def get_service(request: Request) -> CompanionService:
    return request.app.state.service


ServiceDep = Annotated[CompanionService, Depends(get_service)]
