"""Prometheus exposition at ``GET /metrics`` (prometheus-client, text format 0.0.4).

Series (every name starts ``citrus_planner_``):

- ``http_requests_total{route, method, status, reason}``: every HTTP request; ``route`` is the
  matched route's template (``/plan``, ``/docs/static`` for the assets), ``unmatched`` for any
  other path (so a scan of random URLs cannot grow the series), ``reason`` the error body's code
  (``queue_full``, ``unauthorized``...) or empty;
- ``http_request_duration_seconds{route, method}``: histogram, from the first byte of the
  request to the end of the response, as the access log's ``duration_ms``;
- ``plans_total{route, status, reason}``: planning outcomes (``reached``/``not_reached`` with
  the reason; a cycle: ``done``);
- ``plan_stage_seconds{route, stage}``: histograms of the times each answer reports:
  ``planning`` (the core's ``planning_time_ms``), ``loop``, ``validation``, ``smoothing``,
  ``timing`` (the time parameterisation), ``ik``, ``worker`` (the whole job in its worker),
  and for a cycle ``planning``, ``ik`` and ``worker``;
- ``pool_workers{state}`` (``configured``, ``alive``, ``busy``), ``pool_queue_depth``,
  ``pool_in_flight``, ``pool_capacity``, ``pool_ready``, ``pool_worker_restarts_total``: read
  from the pool at scrape time;
- ``build_info{version, robot}``.

Open like ``/health`` unless ``CITRUS_METRICS_REQUIRE_KEY=true`` (then it needs the API key
like any planning route). Each app has its own registry (tests build many apps in one process).
The web process is the only one that records: workers report their times in the answers.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Iterator
from typing import Any

from fastapi import APIRouter, FastAPI, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Histogram
from prometheus_client import generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app import __version__

log = logging.getLogger("citrus_planner.metrics")

METRICS_PATH = "/metrics"
PREFIX = "citrus_planner"
UNMATCHED = "unmatched"

LATENCY_BUCKETS_S = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0,
                     10.0, 30.0, 60.0)
"""Seconds: a warm plan takes a few ms, a budget is 1 s by default (at most 60), a cycle longer."""

_LOG_STATE_KEY = "citrus_log"
"""Where ``app.api.logs.note`` keeps a request's fields (the error ``reason`` among them)."""

router = APIRouter()


class ServiceMetrics:
    """The app's registry and series (``app.state.metrics``)."""

    def __init__(self, app: FastAPI, robot: str) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            f"{PREFIX}_http_requests", "HTTP requests by route, method, status and reason.",
            ["route", "method", "status", "reason"], registry=self.registry)
        self.latency = Histogram(
            f"{PREFIX}_http_request_duration_seconds",
            "Time from the request's arrival to the end of its response, seconds.",
            ["route", "method"], buckets=LATENCY_BUCKETS_S, registry=self.registry)
        self.plans = Counter(
            f"{PREFIX}_plans", "Planning outcomes by route, status and reason.",
            ["route", "status", "reason"], registry=self.registry)
        self.stages = Histogram(
            f"{PREFIX}_plan_stage_seconds",
            "Times the answers report, by stage: planning (the core's planning_time_ms), loop, "
            "validation, smoothing, timing, ik, worker (the whole job in its worker), seconds.",
            ["route", "stage"], buckets=LATENCY_BUCKETS_S, registry=self.registry)
        self.registry.register(_PoolCollector(app, robot))

    def observe_plan(self, route: str, response: Any) -> None:
        """Record a ``PlanResponse`` (or any object with ``status``, ``reason``, ``metrics``)."""
        self.plans.labels(route, response.status, response.reason or "").inc()
        self._stages(route, response.metrics, _PLAN_STAGES)
        self._stages(route, getattr(response, "diagnostics", None), _DIAGNOSTIC_STAGES)

    def observe_cycle(self, route: str, response: Any) -> None:
        """Record a ``CycleResponse``: its outcome and its planning, IK and worker times."""
        self.plans.labels(route, "done", "").inc()
        self._stages(route, response, _CYCLE_STAGES)

    def _stages(self, route: str, source: Any, stages: dict[str, str]) -> None:
        # getattr: a field the schema drops or makes optional is skipped, not an error
        for stage, name in stages.items():
            value_ms = getattr(source, name, None) if source is not None else None
            if value_ms is not None:
                self.stages.labels(route, stage).observe(value_ms / 1e3)

    def exposition(self) -> bytes:
        return generate_latest(self.registry)


_PLAN_STAGES = {"planning": "planning_time_ms", "worker": "worker_time_ms"}
_DIAGNOSTIC_STAGES = {"loop": "loop_time_ms", "validation": "validation_time_ms",
                      "smoothing": "smoothing_time_ms", "timing": "timing_time_ms",
                      "ik": "ik_time_ms"}
_CYCLE_STAGES = {"planning": "planning_time_ms", "ik": "ik_time_ms", "worker": "worker_time_ms"}
"""Stage label -> the answer's field, ms."""


class _PoolCollector(Collector):
    """The pool's figures at scrape time (nothing to keep in step between scrapes)."""

    def __init__(self, app: FastAPI, robot: str) -> None:
        self.app = app
        self.robot = robot

    def describe(self) -> Iterable[Metric]:
        return []  # the families depend on nothing but the pool: no duplicate-name checks

    def collect(self) -> Iterator[Metric]:
        info = GaugeMetricFamily(f"{PREFIX}_build_info", "Version and robot model.",
                                 labels=["version", "robot"])
        info.add_metric([__version__, self.robot], 1.0)
        yield info
        pool = getattr(self.app.state, "pool", None)
        if pool is None:
            return
        s = pool.stats()
        workers = GaugeMetricFamily(f"{PREFIX}_pool_workers",
                                    "Planning worker processes: configured, alive (and warm), "
                                    "busy (planning now).", labels=["state"])
        workers.add_metric(["configured"], s.size)
        workers.add_metric(["alive"], s.alive)
        workers.add_metric(["busy"], s.busy)
        yield workers
        yield GaugeMetricFamily(f"{PREFIX}_pool_queue_depth",
                                "Requests admitted and waiting for a worker.", value=s.waiting)
        yield GaugeMetricFamily(f"{PREFIX}_pool_in_flight",
                                "Requests admitted (waiting plus planning).", value=s.in_flight)
        yield GaugeMetricFamily(f"{PREFIX}_pool_capacity",
                                "Most requests admitted at once (workers + queue).",
                                value=s.capacity)
        yield GaugeMetricFamily(f"{PREFIX}_pool_ready",
                                "1 while the pool runs and a worker can plan.",
                                value=float(s.running and s.alive > 0))
        yield CounterMetricFamily(f"{PREFIX}_pool_worker_restarts",
                                  "Workers replaced since start (died or timed out).",
                                  value=s.restarts)


def route_of(app: Any, scope: Scope) -> str:
    """The template of the route that handled ``scope`` (``/plan``, ``/docs/static``), else
    of the one it would have matched (a request refused before routing: 401, 413, 503 at the
    gate), else ``unmatched``."""
    path = getattr(scope.get("route"), "path", None)  # set by the router as it dispatched
    if path:
        return path
    partial = None
    for route in _flat_routes(getattr(app, "routes", ())):
        match, _ = route.matches(scope)
        if match == Match.FULL:
            return route.path
        if match == Match.PARTIAL and partial is None:
            partial = route.path  # the path is right, the method is not
    return partial or UNMATCHED


def _flat_routes(routes: Iterable[Any]) -> Iterator[Any]:
    """Routes with a ``path``, looking into included routers (FastAPI may keep an included
    router whole instead of copying its routes)."""
    for route in routes:
        if getattr(route, "path", None):
            yield route
            continue
        inner = getattr(route, "original_router", None) or getattr(route, "router", None)
        if inner is not None and inner is not route:
            yield from _flat_routes(getattr(inner, "routes", ()))


class MetricsMiddleware:
    """ASGI middleware (outermost): counts every HTTP request and times it."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = 500  # unless a response starts: what the outermost handler sends

        async def send_and_watch(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_and_watch)
        finally:
            self._record(scope, status, time.perf_counter() - t0)

    def _record(self, scope: Scope, status: int, seconds: float) -> None:
        app = scope.get("app")
        metrics: ServiceMetrics | None = getattr(getattr(app, "state", None), "metrics", None)
        if metrics is None:
            return
        try:
            route = route_of(app, scope)
            method = scope.get("method", "")
            noted = (scope.get("state") or {}).get(_LOG_STATE_KEY) or {}
            reason = noted.get("reason") or ""
            metrics.requests.labels(route, method, str(status), str(reason)).inc()
            metrics.latency.labels(route, method).observe(seconds)
        except Exception:  # a metric must never fail a request
            log.exception("could not record the metrics of a request")


def observe(request: Request, response: Any) -> None:
    """Record a planning route's answer (``PlanResponse`` or ``CycleResponse``) in the app's
    metrics: the one hook a planning route calls."""
    metrics: ServiceMetrics | None = getattr(request.app.state, "metrics", None)
    if metrics is None:
        return
    route = getattr(request.scope.get("route"), "path", request.url.path)
    if hasattr(response, "metrics"):
        metrics.observe_plan(route, response)
    else:
        metrics.observe_cycle(route, response)


def install_metrics(app: FastAPI, robot: str) -> None:
    """The registry, the ``/metrics`` route and the middleware (call it last, so the
    middleware is the outermost and sees every answer, the outer middlewares' own included)."""
    app.state.metrics = ServiceMetrics(app, robot)
    app.include_router(router)
    app.add_middleware(MetricsMiddleware)


@router.get(METRICS_PATH, summary="Prometheus metrics", response_class=Response,
            # the bare media type: parameters such as version= confuse OpenAPI tools
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                             "description": "Prometheus text exposition format "
                             f"({CONTENT_TYPE_LATEST})."}})
async def get_metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.exposition(), media_type=CONTENT_TYPE_LATEST)
