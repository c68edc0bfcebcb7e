"""The viewer's routes without a browser: what is open, what is served, what ships."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.api import viewer
from tests.viewer.conftest import API_KEY

ROOT = Path(__file__).resolve().parents[2]
AUTH = {"Authorization": f"Bearer {API_KEY}"}


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(ServiceSettings(api_key=API_KEY)))  # no lifespan, no pool


def test_the_page_its_assets_and_the_examples_need_no_key(client):
    page = client.get("/viewer")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    config = json.loads(page.text.split('id="viewer-config">')[1].split("</script>")[0])
    assert config["mode"] == "served" and config["auth"] is True
    assert config["routes"]["plan"] in ("/v1/plan", "/plan")
    assert config["safety_margin"] == 0.005
    for name in viewer.assets():
        r = client.get(f"/viewer/static/{name}")
        assert r.status_code == 200, name
    assert client.get("/viewer/static/vendor/three.module.min.js").headers["content-type"] \
        .startswith("text/javascript")
    names = client.get("/viewer/examples").json()["examples"]
    assert set(names) == {p.name for p in (ROOT / "examples").glob("*.json")}
    for name in names:
        assert client.get(f"/viewer/examples/{name}").json() == \
            json.loads((ROOT / "examples" / name).read_text())


def test_nothing_else_under_viewer_is_open(client):
    for path in ("/viewer/environment", "/viewer/static/vendor/README.md",
                 "/viewer/static/../viewer.py", "/viewer/examples/nope.json", "/viewer/x"):
        assert client.get(path).status_code == 401, path
    for path in ("/viewer/static/vendor/README.md", "/viewer/static/index.html",
                 "/viewer/examples/nope.json", "/viewer/examples/..%2Fpyproject.toml"):
        assert client.get(path, headers=AUTH).status_code == 404, path


def test_the_surroundings_are_the_robots_toml_read_without_the_core(client):
    body = client.get("/viewer/environment", headers=AUTH).json()
    names = [e["name"] for e in body["environment"]]
    assert body["robot"] == "ec63m" and names[0] == "mounting_plane"
    assert {"vehicle_deck", "control_cabinet", "storage_box_front"} <= set(names)
    from app.core.model.robot import load_robot  # the workers' parse of the same file

    enabled = [e["name"] for e in body["environment"] if e.get("enabled", True)]
    assert enabled == [e.name for e in load_robot().environment.entries]
    probe = ("import sys; from fastapi.testclient import TestClient; import app.api.main as m; "
             "c = TestClient(m.create_app()); assert c.get('/viewer/environment').status_code == 200; "
             "assert c.get('/viewer').status_code == 200; "
             "print(sorted({'numpy', 'pinocchio', 'numba', 'coal'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_page_is_the_served_one_and_the_file_inlines_everything():
    served = viewer.page_html({"mode": "served"})
    assert '<script type="importmap">' in served and "/viewer/static/app.js" in served
    inline = viewer.page_html({"mode": "file", "x": "</script><script>alert(1)</script>"}, inline=True)
    assert "/viewer/static" not in inline and "http://" not in inline.split("viewer-sources")[0]
    assert inline.count("</script>") == inline.count("<script")  # the embedded JSON closes nothing
    assert "three.core.min.js" not in inline.split("viewer-sources")[0]


def test_the_wheel_ships_the_viewer(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q",
                    "-w", str(tmp_path)], check=True, capture_output=True, timeout=300)
    wheel = next(tmp_path.glob("citrus_planner-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in viewer.assets():
        assert f"app/api/static/viewer/{name}" in names, name
    assert "app/api/static/viewer/index.html" in names and "app/view.py" in names
