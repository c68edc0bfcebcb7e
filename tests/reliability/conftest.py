"""Fixtures of the reliability suite: one real `citrus-planner serve` for the whole session
(fuzzing, overload, access, logs), with an API key, two workers and a short queue.

``RELIABILITY_SCALE`` (default 1) multiplies every example count and flood size, for a
longer release run: ``RELIABILITY_SCALE=20 pytest tests/reliability -s`` (see
docs/reliability.md).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterator

import pytest

from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE
from tests.reliability.live import Server, serve_process

SCALE = float(os.environ.get("RELIABILITY_SCALE", "1"))

API_KEY = "reliability-suite-key-4f1c2e9a"
AUTH = {"Authorization": f"Bearer {API_KEY}"}

WORKERS = 2
QUEUE_SIZE = 2
SERVER_ENV = {
    "CITRUS_API_KEY": API_KEY,
    "CITRUS_TIME_BUDGET_MS": "300",  # fuzzed options cannot keep a worker for seconds
    "CITRUS_MAX_TIME_BUDGET_MS": "500",
    "CITRUS_TIMEOUT_MARGIN_MS": "2000",
    "CITRUS_QUEUE_TIMEOUT_MS": "5000",
    "CITRUS_RETRY_AFTER_S": "1",
    "CITRUS_MAX_BODY_BYTES": "262144",
    "CITRUS_ACCESS_LOG": "true",
    # issue 15's bounds, tightened so that their tests take seconds: a request has 2 s to
    # arrive; 160 connections at most (the overload flood holds 48)
    "CITRUS_REQUEST_READ_TIMEOUT_S": "2",
    "CITRUS_MAX_CONNECTIONS": "160",
}


def scaled(n: int) -> int:
    return max(1, round(n * SCALE))


@pytest.fixture(scope="session")
def server(tmp_path_factory) -> Iterator[Server]:
    log = tmp_path_factory.mktemp("server") / "server.log"
    with serve_process(log, workers=WORKERS, queue_size=QUEUE_SIZE, env=SERVER_ENV) as live:
        yield live


@pytest.fixture
def paper() -> dict:
    return copy.deepcopy(PAPER_TABLE6_EXAMPLE)


@pytest.fixture
def tree() -> dict:
    return copy.deepcopy(SMALL_TREE_EXAMPLE)
