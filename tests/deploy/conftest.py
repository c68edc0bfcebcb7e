"""One real `citrus-planner serve` (one worker) for the deployment tests: probes, metrics, the
offline docs and the standalone client, over HTTP on loopback."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.reliability.live import Server, serve_process

API_KEY = "deploy-suite-key-0123456789abcdef"


@pytest.fixture(scope="session")
def live(tmp_path_factory) -> Iterator[Server]:
    """No API key: the open surface as an orchestrator and a scraper see it."""
    log = tmp_path_factory.mktemp("deploy") / "server.log"
    with serve_process(log, workers=1, queue_size=2) as server:
        yield server
