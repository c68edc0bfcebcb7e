"""``GET /viewer``: the 3-D viewer of plans, served from the package (``docs/viewer.md``).

The page (``static/viewer/``: HTML, its modules and three.js, vendored) sends a request to the
plan or cycle route, asks ``POST /v1/fk`` where the arm's capsules are along the answer and
``POST /v1/check`` how far they are from everything, and plays the motion. It is open like
``/docs``: the page, its assets, the examples (``examples/*.json``, read-only) need no API key
(``open_paths``); what it asks the planning routes carries the key the user types into the
page. ``GET /viewer/environment``, the robot's own surroundings, is protected like any route.

Nothing here imports the numerical core: the surroundings are read from the robot's TOML with
``tomllib`` (the workers parse the same file with ``app.core.collision.environment``).
``page_html`` also builds the self-contained file of ``citrus-planner plan --view``
(``app.view``).
"""

from __future__ import annotations

import json
import tomllib
from functools import lru_cache
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse

from app.api.deps import Settings
from app.core.defaults import ROBOTS_DIR, SAFETY_MARGIN

VIEWER_DIR = Path(__file__).resolve().parent / "static" / "viewer"
EXAMPLES_DIR = Path(__file__).resolve().parents[2] / "examples"
"""The repository's ``examples/`` (a source checkout); an installed wheel has none and serves
``app.models.examples`` under the same names instead."""

PAGE_PATH = "/viewer"
STATIC_PREFIX = "/viewer/static"
EXAMPLES_PREFIX = "/viewer/examples"
ENVIRONMENT_PATH = "/viewer/environment"
THREE_VERSION = "0.183.2"

MODULES = ("motion.js", "scene3d.js", "app.js")
"""The page's own modules, imported as ``viewer/<name>``."""
VENDOR = {"three": "vendor/three.module.min.js",
          "three/addons/controls/OrbitControls.js": "vendor/OrbitControls.js"}
THREE_CORE = "vendor/three.core.min.js"

CONTENT_TYPES = {".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
                 ".html": "text/html; charset=utf-8", "": "text/plain; charset=utf-8"}

router = APIRouter(include_in_schema=False)


def assets() -> dict[str, Path]:
    """Every file the page may load, by its path under ``/viewer/static/``."""
    return {p.relative_to(VIEWER_DIR).as_posix(): p for p in sorted(VIEWER_DIR.rglob("*"))
            if p.is_file() and p.name != "README.md" and p.name != "index.html"}


@lru_cache(maxsize=1)
def examples() -> dict[str, Any]:
    """The example requests by file name: ``examples/*.json``, else the package's copies."""
    found = {p.name: p for p in sorted(EXAMPLES_DIR.glob("*.json"))} if EXAMPLES_DIR.is_dir() else {}
    if found:
        return found
    from app.models import examples as shipped

    return {"paper_table6.json": shipped.PAPER_TABLE6_EXAMPLE,
            "small_tree.json": shipped.SMALL_TREE_EXAMPLE,
            "citrus_tree_cycle.json": shipped.CYCLE_EXAMPLE}


def open_paths() -> frozenset[str]:
    """The viewer's URL paths that need no API key: the page, its assets, the examples."""
    return frozenset({PAGE_PATH, EXAMPLES_PREFIX}
                     | {f"{STATIC_PREFIX}/{name}" for name in assets()}
                     | {f"{EXAMPLES_PREFIX}/{name}" for name in examples()})


@lru_cache(maxsize=8)
def robot_environment(robot: str) -> list[dict]:
    """The ``[[environment]]`` entries of ``robots/<robot>.toml`` as JSON objects, in the
    file's order (disabled ones included, with ``"enabled": false``)."""
    path = ROBOTS_DIR / f"{robot}.toml"
    if not path.is_file():
        return []
    with path.open("rb") as f:
        return list(tomllib.load(f).get("environment", []))


def _json_for_script(value: Any) -> str:
    """JSON that is safe inside ``<script type="application/json">`` (no ``</script>``)."""
    return (json.dumps(value, separators=(",", ":"), allow_nan=False)
            .replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
            .replace("\u2028", "\\u2028").replace("\u2029", "\\u2029"))


def _template() -> str:
    return (VIEWER_DIR / "index.html").read_text(encoding="utf-8")


def routes_of(app) -> dict[str, str | None]:
    """Which route the page sends each call to: the ``/v1`` route when the app has it, the
    unversioned one otherwise; None when the app has neither (the page then says so). Read
    from the app's OpenAPI document, the public list of its routes."""
    paths = set(app.openapi().get("paths", {}))

    def pick(name: str) -> str | None:
        for path in (f"/v1/{name}", f"/{name}"):
            if path in paths:
                return path
        return None

    return {"plan": pick("plan"), "cycle": pick("plan/cycle"), "fk": pick("fk"),
            "check": pick("check")}


def page_html(config: dict[str, Any], *, inline: bool = False) -> str:
    """The viewer page with ``config`` embedded. ``inline``: one self-contained file (styles
    and every module inlined, nothing fetched), as ``citrus-planner plan --view`` writes it;
    else the page ``GET /viewer`` serves, which loads its assets from ``/viewer/static/``."""
    html = _template().replace("<!--viewer:config-->", _json_for_script(config))
    if not inline:
        imports = {name: f"{STATIC_PREFIX}/{path}" for name, path in VENDOR.items()}
        imports["viewer/"] = f"{STATIC_PREFIX}/"
        style = f'<link rel="stylesheet" href="{STATIC_PREFIX}/viewer.css">'
        boot = (f'<script type="importmap">{json.dumps({"imports": imports})}</script>\n'
                f'<script type="module" src="{STATIC_PREFIX}/app.js"></script>')
    else:
        css = (VIEWER_DIR / "viewer.css").read_text(encoding="utf-8")
        style = f"<style>\n{css}</style>"
        sources = {name: (VIEWER_DIR / path).read_text(encoding="utf-8")
                   for name, path in VENDOR.items()}
        sources["three/core"] = (VIEWER_DIR / THREE_CORE).read_text(encoding="utf-8")
        for name in MODULES:
            sources[f"viewer/{name}"] = (VIEWER_DIR / name).read_text(encoding="utf-8")
        core_import = '"./three.core.min.js"'
        if sources["three"].count(core_import) != 2:
            raise RuntimeError(f"three.module.min.js no longer imports {core_import} twice:"
                               " update app.api.viewer for the vendored three.js")
        boot = (f'<script type="application/json" id="viewer-sources">{_json_for_script(sources)}'
                f'</script>\n<script>\n{_INLINE_BOOT}</script>')
    return html.replace("<!--viewer:style-->", style).replace("<!--viewer:boot-->", boot)


_INLINE_BOOT = """\
// Every module from the JSON above as a blob: URL, three.js's one relative import pointed at
// its core, then an import map for the bare names and the page's entry point.
(() => {
  const src = JSON.parse(document.getElementById("viewer-sources").textContent);
  const url = (text) => URL.createObjectURL(new Blob([text], { type: "text/javascript" }));
  const core = url(src["three/core"]);
  const imports = { three: url(src.three.split('"./three.core.min.js"').join(JSON.stringify(core))) };
  for (const [name, text] of Object.entries(src)) {
    if (name !== "three" && name !== "three/core") imports[name] = url(text);
  }
  const map = document.createElement("script");
  map.type = "importmap";
  map.textContent = JSON.stringify({ imports });
  document.head.append(map);
  import("viewer/app.js");
})();
"""


def served_config(request: Request, settings) -> dict[str, Any]:
    return {
        "mode": "served",
        "robot": settings.robot,
        "routes": routes_of(request.app),
        "examples": list(examples()),
        "examples_url": f"{EXAMPLES_PREFIX}/",
        "environment_url": ENVIRONMENT_PATH,
        "auth": settings.api_key is not None,
        "safety_margin": SAFETY_MARGIN,
        "three": THREE_VERSION,
    }


@router.get(PAGE_PATH)
async def viewer_page(request: Request, settings: Settings) -> HTMLResponse:
    return HTMLResponse(page_html(served_config(request, settings)),
                        headers={"Cache-Control": "no-cache"})


@router.get(STATIC_PREFIX + "/{path:path}")
async def viewer_asset(path: str):
    file = assets().get(path)
    if file is None:
        raise HTTPException(status_code=404)
    return FileResponse(file, media_type=CONTENT_TYPES.get(file.suffix, CONTENT_TYPES[""]))


@router.get(EXAMPLES_PREFIX)
async def viewer_examples() -> JSONResponse:
    return JSONResponse({"examples": list(examples())})


@router.get(EXAMPLES_PREFIX + "/{name}")
async def viewer_example(name: str):
    found = examples().get(name)
    if found is None:
        raise HTTPException(status_code=404)
    if isinstance(found, Path):
        return FileResponse(found, media_type="application/json")
    return JSONResponse(found)


@router.get(ENVIRONMENT_PATH)
async def viewer_environment(settings: Settings) -> JSONResponse:
    """The robot's fixed surroundings as ``robots/<robot>.toml`` lists them; a request's
    ``environment`` merges with them by name (the page does the merge to draw them)."""
    return JSONResponse({"robot": settings.robot, "environment": robot_environment(settings.robot),
                         "safety_margin": SAFETY_MARGIN})
