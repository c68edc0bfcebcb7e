"""INTERIM: ``POST /v1/fk`` and ``POST /v1/check`` for the viewer's tests while the service has
none of its own (another branch adds them to the worker). Computed in the test process with
``app.view``'s interim functions; installed only when the app lacks the routes, so it is dead
as soon as they are on main (and is then deleted)."""

from __future__ import annotations

from functools import lru_cache

from fastapi import APIRouter, Body

from app.api.viewer import routes_of


@lru_cache(maxsize=1)
def _robot():
    from app.core.model.robot import load_robot

    return load_robot()


router = APIRouter()


@router.post("/v1/fk")
def fk(body: dict = Body(...)) -> dict:
    from app.view import fk_states

    return fk_states(_robot(), body["configurations"])


@router.post("/v1/check")
def check(body: dict = Body(...)) -> dict:
    from app.api.convert import json_safe
    from app.view import check_states

    return json_safe(check_states(_robot(), body, body["path"], body.get("safety_margin", 0.005)))


def install(app) -> None:
    routes = routes_of(app)
    if routes["fk"] is None and routes["check"] is None:
        app.include_router(router)
        app.openapi_schema = None
