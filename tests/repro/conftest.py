"""One run of ``reproduce`` for the whole repro suite: its folder and its ``results.json``."""

from __future__ import annotations

import pytest

from app.repro import RESULTS, load_results, reproduce


@pytest.fixture(scope="session")
def repro_run(tmp_path_factory):
    """``(out_dir, written paths)`` of ``reproduce`` with one timed run per planner (the
    figures other than timings do not depend on the number of timed runs)."""
    out = tmp_path_factory.mktemp("repro")
    return out, reproduce(out, timing_repeats=1)


@pytest.fixture(scope="session")
def results(repro_run):
    """The run's ``results.json``, read back from disk as a reader of the file would."""
    out, _ = repro_run
    return load_results(out / RESULTS)
