"""`citrus-planner`: plan a file in-process, refusals, serve's wiring, reproduce's delegation."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import app.cli as cli

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_plan_prints_the_response_of_the_paper_example(capsys):
    assert cli.main(["plan", str(EXAMPLES / "paper_table6.json")]) == 0
    body = json.loads(capsys.readouterr().out)
    request = json.loads((EXAMPLES / "paper_table6.json").read_text())
    assert body["status"] == "reached"
    waypoints = np.array(body["waypoints"])
    np.testing.assert_allclose(waypoints[0], request["start"], atol=1e-12)
    np.testing.assert_allclose(waypoints[-1], request["goal"], atol=1e-9)


def test_plan_of_the_small_tree_reaches_the_fruit(capsys):
    assert cli.main(["plan", str(EXAMPLES / "small_tree.json"), "--compact"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    body = json.loads(out)
    assert body["status"] == "reached" and body["retreat"] is not None
    np.testing.assert_allclose(body["waypoints"][-1], body["goal"], atol=1e-9)
    np.testing.assert_allclose(body["trajectory"]["points"][-1]["positions"], body["goal"],
                               atol=1e-9)


def test_plan_with_plot_writes_a_picture_of_the_plan(tmp_path, capsys):
    out = tmp_path / "pictures" / "tree.png"
    assert cli.main(["plan", str(EXAMPLES / "small_tree.json"), "--compact", "--plot", str(out)]) == 0
    response = json.loads(capsys.readouterr().out)
    assert response["status"] == "reached"
    samples = response["diagnostics"]["samples"]  # asked for, to draw the curves against time
    assert samples["t"][0] == 0.0 and samples["t"][-1] == pytest.approx(
        response["metrics"]["duration_s"])
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_plan_with_plot_into_an_unwritable_place_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["plan", str(EXAMPLES / "paper_table6.json"), "--plot", str(blocker / "x.png")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_plan_file_returns_request_and_response():
    request, response = cli.plan_file(EXAMPLES / "paper_table6.json")
    assert request["goal"] == response["goal"] and response["status"] == "reached"


def test_refused_request_prints_the_service_error_and_exits_1(tmp_path, capsys):
    bad = json.loads((EXAMPLES / "paper_table6.json").read_text())
    bad["scene"]["spheres"].append({"center": [0.526, -0.1355, 0.042], "radius": 0.05})
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    assert cli.main(["plan", str(path)]) == 1
    assert json.loads(capsys.readouterr().out)["reason"] == "start_in_collision"

    bad["start"] = [0.0] * 5
    path.write_text(json.dumps(bad))
    assert cli.main(["plan", str(path)]) == 1
    body = json.loads(capsys.readouterr().out)
    assert body["reason"] == "wrong_shape" and body["detail"][0]["loc"] == ["body", "start"]


@pytest.mark.parametrize("content", [None, "{not json", "[1, 2]"])
def test_unreadable_request_exits_2(tmp_path, capsys, content):
    path = tmp_path / "request.json"
    if content is not None:
        path.write_text(content)
    assert cli.main(["plan", str(path)]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_serve_runs_one_uvicorn_with_the_pool_sized_by_workers(monkeypatch):
    calls = []
    monkeypatch.setattr("uvicorn.Server.run", lambda server, *a, **kw: calls.append(server))
    assert cli.main(["serve", "--host", "0.0.0.0", "--port", "9001", "--workers", "3"]) == 0
    (server,) = calls
    assert (server.config.host, server.config.port) == ("0.0.0.0", 9001)
    assert server.config.workers in (None, 1)  # never several uvicorn processes over the pool
    settings = server.config.app.state.settings
    assert settings.workers == 3 and settings.port == 9001


def test_serve_takes_what_no_flag_says_from_the_environment(monkeypatch):
    calls = []
    monkeypatch.setattr("uvicorn.Server.run", lambda server, *a, **kw: calls.append(server))
    monkeypatch.setenv("CITRUS_PORT", "9123")
    monkeypatch.setenv("CITRUS_WORKERS", "1")
    assert cli.main(["serve"]) == 0  # the image's command: no flags
    (server,) = calls
    assert server.config.port == 9123
    assert server.config.app.state.settings.workers == 1


def test_serve_refuses_a_bad_setting(monkeypatch, capsys):
    monkeypatch.setattr("uvicorn.Server.run", lambda *a, **kw: pytest.fail("must not start"))
    assert cli.main(["serve", "--workers", "0"]) == 2
    assert "workers" in capsys.readouterr().err


def test_reproduce_delegates_to_app_repro(monkeypatch, tmp_path, capsys):
    seen = []
    fake = types.ModuleType("app.repro")
    fake.reproduce = lambda out: seen.append(out) or [out / "report.md"]
    monkeypatch.setitem(sys.modules, "app.repro", fake)
    assert cli.main(["reproduce", "--out", str(tmp_path)]) == 0
    assert seen == [tmp_path]
    assert "report.md" in capsys.readouterr().out


def test_reproduce_without_app_repro_exits_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "app.repro", None)  # makes the import fail
    assert cli.main(["reproduce", "--out", str(tmp_path)]) == 2
    assert "app.repro is not available" in capsys.readouterr().err


def test_plan_with_url_sends_the_api_key_from_the_flag_or_the_environment(monkeypatch, capsys):
    """``--api-key`` (else ``$CITRUS_API_KEY``) reaches the service as a bearer token; none is
    sent without either."""
    import httpx

    import app.client as client_module

    seen = []

    def answer(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers.get("authorization"))
        return httpx.Response(401, json={"detail": [], "reason": "unauthorized",
                                         "moveit_error_code": 99999})

    real = client_module.PlannerClient

    def with_mock(*args, **kwargs):
        return real(*args, transport=httpx.MockTransport(answer), **kwargs)

    monkeypatch.setattr(client_module, "PlannerClient", with_mock)
    request = str(EXAMPLES / "paper_table6.json")
    monkeypatch.delenv("CITRUS_API_KEY", raising=False)
    assert cli.main(["plan", request, "--url", "http://planner"]) == 1
    monkeypatch.setenv("CITRUS_API_KEY", "from-env")
    assert cli.main(["plan", request, "--url", "http://planner"]) == 1
    assert cli.main(["plan", request, "--url", "http://planner", "--api-key", "from-flag"]) == 1
    assert seen == [None, "Bearer from-env", "Bearer from-flag"]
    assert '"reason": "unauthorized"' in capsys.readouterr().out
