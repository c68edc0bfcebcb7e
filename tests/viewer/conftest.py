"""The viewer's fixtures: one real service on a loopback port (uvicorn in a thread, its worker
pool, an API key) and Debian's Chromium, headless, driven by Playwright.

Chromium is the system's (``/usr/bin/chromium``; ``.ci/run`` installs it): Playwright's own
browser download cannot work here. The browser tests are skipped, saying why, only when that
browser cannot start; anything else that goes wrong fails them.

``CITRUS_VIEWER_SHOTS=DIR`` makes the tests also save their screenshots in DIR (docs/images
holds the ones docs/viewer.md shows).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import pytest

from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.api.viewer import routes_of
from tests.reliability.live import serve_in_thread

CHROMIUM = os.environ.get("CITRUS_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]
API_KEY = "viewer-suite-key-7d2b9e41c0"
SHOTS = os.environ.get("CITRUS_VIEWER_SHOTS")


def service_app():
    """The service as it ships, with a key."""
    app = create_app(ServiceSettings(workers=1, queue_size=4, api_key=API_KEY, access_log=False,
                                     time_budget_ms=2000.0))
    routes_of(app)  # the page reads the routes from the OpenAPI document: build it now
    return app


@pytest.fixture(scope="session")
def service() -> Iterator[str]:
    """The base URL of a real, warm service."""
    with serve_in_thread(service_app()) as url:
        yield url


def _launch(playwright, **kwargs):
    profile = tempfile.mkdtemp(prefix="viewer-chromium-")
    try:
        return playwright.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True, **kwargs), profile
    except Exception:
        shutil.rmtree(profile, ignore_errors=True)
        raise


@pytest.fixture(scope="package")
def browser_context() -> Iterator:
    """One headless Chromium with a fresh profile for the viewer's tests (each opens its own
    page). Closed after them: Playwright's sync API keeps an event loop running in this
    thread, and a later test's ``asyncio.run`` in the same process (xdist's order) failed."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.skip(f"chromium cannot start: {CHROMIUM} is not installed (.ci/run installs "
                    "Debian's chromium; or set CITRUS_CHROMIUM)")
    with sync_playwright() as p:
        try:
            context, profile = _launch(p, viewport={"width": 1280, "height": 720})
        except Exception as exc:  # the browser itself cannot start here
            pytest.skip(f"chromium cannot start: {str(exc).splitlines()[0]}")
        try:
            yield context
        finally:
            context.close()
            shutil.rmtree(profile, ignore_errors=True)


@dataclass
class Watched:
    """A page with everything it said and asked for."""

    page: object
    allowed: set[str]
    errors: list[str] = field(default_factory=list)
    outside: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)

    def assert_clean(self) -> None:
        assert self.errors == [], f"console errors: {self.errors}"
        assert self.outside == [], f"requests to another host: {self.outside}"


@pytest.fixture
def watched(browser_context) -> Iterator:
    """``watched(allowed_hosts)``: a new page whose console errors and uncaught exceptions are
    recorded, and whose requests to any host but ``allowed_hosts`` are recorded and aborted
    (a ``file://`` page may ask for no host at all)."""
    pages = []

    def open_page(allowed: set[str]) -> Watched:
        page = browser_context.new_page()
        w = Watched(page, allowed)
        page.on("console", lambda m: w.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda exc: w.errors.append(f"uncaught: {exc}"))

        def route(r) -> None:
            url = r.request.url
            w.requests.append(url)
            parsed = urlparse(url)
            if parsed.scheme in ("http", "https", "ws", "wss") and parsed.netloc not in allowed:
                w.outside.append(url)
                r.abort()
            elif parsed.scheme == "file" and allowed:
                w.outside.append(url)
                r.abort()
            else:
                r.continue_()

        page.route("**/*", route)
        pages.append(page)
        return w

    yield open_page
    for page in pages:
        page.close()


@pytest.fixture(scope="session")
def shots(tmp_path_factory) -> Path:
    """Where the tests save screenshots (also copied to ``CITRUS_VIEWER_SHOTS``)."""
    return tmp_path_factory.mktemp("viewer-shots")


def save_shot(shots: Path, png: bytes, name: str) -> Path:
    """Keep a screenshot; with ``CITRUS_VIEWER_SHOTS``, also a small copy (256 colours) there."""
    path = shots / name
    path.write_bytes(png)
    if SHOTS:
        import io

        from PIL import Image

        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        small = Image.open(io.BytesIO(png)).convert("RGB").quantize(
            colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        small.save(Path(SHOTS) / name, optimize=True)
    return path
