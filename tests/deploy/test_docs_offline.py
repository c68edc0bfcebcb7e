"""/docs and /redoc work without internet access: every asset comes from the service itself."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from urllib.parse import urljoin, urlparse

import httpx
import pytest

from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.api.static_docs import asset_paths
from tests.deploy.conftest import API_KEY


class References(HTMLParser):
    """Every URL a page makes the browser load: src and href attributes, and url(...) or
    string URLs in inline scripts."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("src", "href") and value:
                self.urls.append(value)
        self._in_script = tag == "script"

    def handle_endtag(self, tag):
        self._in_script = False

    def handle_data(self, data):
        if self._in_script:
            self.urls += re.findall(r"""["'`]((?:https?:)?//[^"'`\s]+|/[A-Za-z][^"'`\s]*)["'`]""",
                                    data)


def references(html: str) -> list[str]:
    parser = References()
    parser.feed(html)
    return parser.urls


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_page_loads_nothing_from_another_host_and_every_asset_answers(live, page):
    response = httpx.get(f"{live.url}{page}")
    assert response.status_code == 200
    urls = references(response.text)
    assert any(u.endswith(".js") for u in urls), urls  # the UI's bundle is referenced
    for url in urls:
        absolute = urljoin(f"{live.url}{page}", url)
        assert urlparse(absolute).netloc == urlparse(live.url).netloc, url
        if url.endswith((".js", ".css", ".png")) or url == "/openapi.json":
            assert httpx.get(absolute).status_code == 200, url


def test_the_asset_bundles_are_the_real_uis(live):
    js = httpx.get(f"{live.url}/docs/static/swagger-ui/swagger-ui-bundle.js")
    assert js.headers["content-type"].startswith(("application/javascript", "text/javascript"))
    assert "SwaggerUIBundle" in js.text and len(js.content) > 500_000
    redoc = httpx.get(f"{live.url}/docs/static/redoc/redoc.standalone.js")
    assert "Redoc" in redoc.text and len(redoc.content) > 500_000


def test_the_docs_stay_open_when_a_key_is_required():
    from fastapi.testclient import TestClient

    client = TestClient(create_app(ServiceSettings(api_key=API_KEY)))  # no lifespan, no pool
    assert asset_paths(), "no asset shipped"
    for path in ["/docs", "/redoc", *sorted(asset_paths())]:
        assert client.get(path).status_code == 200, path
    assert client.post("/plan", json={}).status_code == 401
