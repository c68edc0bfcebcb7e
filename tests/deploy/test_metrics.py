"""GET /metrics: Prometheus' text format, requests by route, status and reason, latency and
stage histograms, the pool's gauges and restarts; open, or behind the key when asked."""

from __future__ import annotations

import copy
import os
import signal

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE
from tests.api.conftest import wait_until
from tests.deploy.conftest import API_KEY

P = "citrus_planner_"


def scrape(url: str) -> dict[tuple[str, tuple], float]:
    """Every sample of /metrics as {(name, sorted labels): value}."""
    response = httpx.get(f"{url}/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    samples = {}
    for family in text_string_to_metric_families(response.text):
        for s in family.samples:
            samples[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return samples


def value(samples, name, **labels) -> float:
    return samples.get((P + name, tuple(sorted(labels.items()))), 0.0)


def test_requests_are_counted_by_route_status_and_reason(live):
    before = scrape(live.url)
    assert httpx.post(f"{live.url}/plan", json=PAPER_TABLE6_EXAMPLE, timeout=30).status_code == 200
    bad = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    bad["start"] = [0.0] * 5
    assert httpx.post(f"{live.url}/plan", json=bad).status_code == 422
    assert httpx.get(f"{live.url}/no/such/path-4711").status_code == 404
    after = scrape(live.url)

    def delta(name, **labels):
        return value(after, name, **labels) - value(before, name, **labels)

    ok = dict(route="/plan", method="POST", status="200", reason="")
    assert delta("http_requests_total", **ok) == 1
    assert delta("http_requests_total", route="/plan", method="POST", status="422",
                 reason="wrong_shape") == 1
    assert delta("http_requests_total", route="unmatched", method="GET", status="404",
                 reason="not_found") == 1
    assert "path-4711" not in httpx.get(f"{live.url}/metrics").text  # no series per URL
    assert delta("http_request_duration_seconds_count", route="/plan", method="POST") == 2
    assert delta("http_request_duration_seconds_sum", route="/plan", method="POST") > 0
    assert delta("plans_total", route="/plan", status="reached", reason="") == 1


def test_stage_histograms_come_from_the_answers(live):
    before = scrape(live.url)
    answer = httpx.post(f"{live.url}/plan", json={**SMALL_TREE_EXAMPLE, "diagnostics": True},
                        timeout=30).json()
    after = scrape(live.url)
    diag = answer["diagnostics"]
    stages = {"planning": answer["metrics"]["planning_time_ms"],
              "worker": answer["metrics"]["worker_time_ms"],
              "loop": diag["loop_time_ms"], "validation": diag["validation_time_ms"],
              "ik": diag["ik_time_ms"], "timing": diag["timing_time_ms"]}
    for stage, ms in stages.items():
        labels = dict(route="/plan", stage=stage)
        count = (value(after, "plan_stage_seconds_count", **labels)
                 - value(before, "plan_stage_seconds_count", **labels))
        total = (value(after, "plan_stage_seconds_sum", **labels)
                 - value(before, "plan_stage_seconds_sum", **labels))
        assert count == 1, stage
        assert total == pytest.approx(ms / 1e3, rel=1e-6, abs=1e-9), stage


def test_pool_gauges_and_restarts(live):
    samples = scrape(live.url)
    assert value(samples, "pool_workers", state="configured") == 1
    assert value(samples, "pool_workers", state="alive") == 1
    assert value(samples, "pool_workers", state="busy") == 0  # the scrape itself plans nothing
    assert value(samples, "pool_capacity") == 3  # 1 worker + queue of 2
    assert value(samples, "pool_queue_depth") == 0
    assert value(samples, "pool_ready") == 1
    assert value(samples, "build_info", version="0.1.0", robot="ec63m") == 1
    restarts = value(samples, "pool_worker_restarts_total")
    (pid,) = live.worker_pids()
    os.kill(pid, signal.SIGKILL)
    wait_until(lambda: value(scrape(live.url), "pool_worker_restarts_total") == restarts + 1,
               what="the restart to be counted")
    wait_until(lambda: value(scrape(live.url), "pool_workers", state="alive") == 1,
               timeout_s=120.0, what="the replacement worker")


def test_metrics_are_open_unless_they_are_put_behind_the_key():
    from fastapi.testclient import TestClient

    auth = {"Authorization": f"Bearer {API_KEY}"}
    open_metrics = TestClient(create_app(ServiceSettings(api_key=API_KEY)))  # no lifespan
    assert open_metrics.get("/metrics").status_code == 200
    assert open_metrics.get("/readyz").status_code == 503  # open, and not ready: no pool
    keyed = TestClient(create_app(ServiceSettings(api_key=API_KEY, metrics_require_key=True)))
    assert keyed.get("/metrics").status_code == 401
    assert keyed.get("/metrics", headers=auth).status_code == 200
    assert keyed.get("/livez").status_code == 200
