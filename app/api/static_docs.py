"""``/docs`` (Swagger UI) and ``/redoc`` served from the package, for an orchard network
without internet access (FastAPI's defaults load both from a CDN and are blank offline).

The assets are vendored unmodified in ``app/api/static/`` (``README.md`` there says which
versions) and shipped as package data; their URLs are open like the docs pages themselves,
so a configured API key does not blank the docs either.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

STATIC_DIR = Path(__file__).resolve().parent / "static"
ASSETS_PREFIX = "/docs/static"
SWAGGER_UI_VERSION = "5.36.0"
REDOC_VERSION = "2.5.4"

SWAGGER_JS = f"{ASSETS_PREFIX}/swagger-ui/swagger-ui-bundle.js"
SWAGGER_CSS = f"{ASSETS_PREFIX}/swagger-ui/swagger-ui.css"
FAVICON = f"{ASSETS_PREFIX}/swagger-ui/favicon-32x32.png"
REDOC_JS = f"{ASSETS_PREFIX}/redoc/redoc.standalone.js"

DOCS_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc"})


def asset_paths() -> frozenset[str]:
    """URL paths of every shipped asset (open routes: no API key needed)."""
    return frozenset(
        f"{ASSETS_PREFIX}/{p.relative_to(STATIC_DIR).as_posix()}"
        for p in STATIC_DIR.rglob("*") if p.is_file() and p.name != "README.md"
    )


def install_offline_docs(app: FastAPI, title: str) -> None:
    """Add ``/docs``, ``/docs/oauth2-redirect``, ``/redoc`` and the assets to ``app``
    (created with ``docs_url=None, redoc_url=None``)."""
    openapi_url = app.openapi_url or "/openapi.json"
    oauth2_redirect = "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{title} - Swagger UI",
            swagger_js_url=SWAGGER_JS,
            swagger_css_url=SWAGGER_CSS,
            swagger_favicon_url=FAVICON,
            oauth2_redirect_url=oauth2_redirect,
            # the default validator badge is an image from an outside host
            swagger_ui_parameters={"validatorUrl": None},
        )

    @app.get(oauth2_redirect, include_in_schema=False)
    async def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=openapi_url,
            title=f"{title} - ReDoc",
            redoc_js_url=REDOC_JS,
            redoc_favicon_url=FAVICON,
            with_google_fonts=False,  # fonts from an outside host; the system's serve offline
        )

    app.mount(ASSETS_PREFIX, StaticFiles(directory=STATIC_DIR), name="docs-static")
