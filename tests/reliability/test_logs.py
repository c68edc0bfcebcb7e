"""One JSON line per request on the service's stderr, tied to the response by X-Request-ID;
never the body, never the key."""

from __future__ import annotations

import httpx
import pytest

from tests.reliability.conftest import API_KEY, AUTH

LINE_FIELDS = {"ts", "level", "logger", "msg", "request_id", "method", "path", "status",
               "duration_ms", "client"}


def test_one_line_per_request_with_the_planning_time(server, paper):
    response = httpx.post(f"{server.url}/plan", json=paper, timeout=30,
                          headers={**AUTH, "X-Request-ID": "plan-1"})
    assert response.status_code == 200 and response.headers["X-Request-ID"] == "plan-1"
    (line,) = server.lines_for("plan-1")
    assert LINE_FIELDS <= set(line)
    assert (line["method"], line["path"], line["status"]) == ("POST", "/plan", 200)
    assert line["level"] == "info" and line["logger"] == "citrus_planner.access"
    metrics = response.json()["metrics"]
    assert line["planning_time_ms"] == pytest.approx(metrics["planning_time_ms"], abs=1e-3)
    assert line["worker_time_ms"] == pytest.approx(metrics["worker_time_ms"], abs=1e-3)
    assert line["plan_status"] == "reached"
    assert line["duration_ms"] >= line["worker_time_ms"]


@pytest.mark.parametrize("status, reason, request_kwargs", [
    (422, "joint_limits", {"json": {"start": [0.0] * 6, "goal": [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]}}),
    (422, "invalid_request", {"content": b"{not json"}),
    (413, "body_too_large", {"content": b" " * 300_000}),
    (401, "unauthorized", {"json": {}, "auth": False}),
    (404, "not_found", {"json": {}, "path": "/nope"}),
])
def test_refusals_are_logged_with_their_reason(server, status, reason, request_kwargs):
    request_kwargs = dict(request_kwargs)
    path = request_kwargs.pop("path", "/plan")
    headers = {"X-Request-ID": f"refused-{reason}", "Content-Type": "application/json"}
    if request_kwargs.pop("auth", True):
        headers.update(AUTH)
    response = httpx.post(f"{server.url}{path}", headers=headers, timeout=30, **request_kwargs)
    assert response.status_code == status, response.text
    assert response.headers["X-Request-ID"] == f"refused-{reason}"
    (line,) = server.lines_for(f"refused-{reason}")
    assert (line["status"], line["reason"]) == (status, reason)


@pytest.mark.parametrize("offered", [
    "has spaces", "x" * 129, "-starts-with-a-dash", "new\\nline", "semi;colon", "",
])
def test_an_insane_request_id_is_replaced(server, offered):
    response = httpx.get(f"{server.url}/health", headers={"X-Request-ID": offered})
    given = response.headers["X-Request-ID"]
    assert given != offered and len(given) == 32 and int(given, 16) >= 0
    assert len(server.lines_for(given)) == 1


def test_sane_request_ids_are_kept(server):
    for offered in ("a", "A1.b_c:d-e", "0" * 128, "3f2b9c1e-7d4a-4c1b-9b2e-5a6d7e8f9a0b"):
        since = len(server.access_lines())  # the fuzzer may have sent the same id before
        response = httpx.get(f"{server.url}/health", headers={"X-Request-ID": offered})
        assert response.headers["X-Request-ID"] == offered
        assert len(server.lines_for(offered, since=since)) == 1


def test_without_an_id_each_request_gets_its_own(server):
    ids = {httpx.get(f"{server.url}/health").headers["X-Request-ID"] for _ in range(5)}
    assert len(ids) == 5


def test_no_body_and_no_key_in_the_log(server, paper):
    marker = 0.123456789123
    paper["scene"]["spheres"].append({"center": [5.0, 5.0, 5.0], "radius": marker})
    httpx.post(f"{server.url}/plan", json=paper, headers=AUTH, timeout=30)
    httpx.post(f"{server.url}/plan", json={"secret_field_marker": marker}, headers=AUTH)
    httpx.post(f"{server.url}/plan", json=paper,
               headers={"Authorization": "Bearer wrong-key-marker-0123456789"})
    log = server.log()
    for secret in (str(marker), "secret_field_marker", API_KEY, "wrong-key-marker"):
        assert secret not in log, secret
