"""Shared fixtures: the shipped arm, loaded once for the whole session."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from app.core.model.robot import RobotModel, load_robot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The EC63M arm from ``robots/ec63m.urdf`` (read-only: tests never mutate it)."""
    return load_robot()


# The motion's kernels compiled in a process of their own while this one compiles the
# planner's (``app.api.worker.warm_motion``: on a fresh machine 130 s instead of 200 s)
_WARM_MOTION = "from app.api.worker import warm_motion; warm_motion('ec63m')"


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the planning kernels before the first test (``_compile_kernels``), in the
    process that starts the others: under xdist (``make test``) its workers then load them
    from the cache instead of each compiling them on a fresh machine."""
    if not hasattr(session.config, "workerinput") and not session.config.option.collectonly:
        _compile_kernels()


def _compile_kernels() -> None:
    """The planning kernels compiled into numba's cache (or loaded from it) once, before the
    first test: the services the tests start then load them in seconds. On a fresh machine
    the compile takes minutes, and each of a service's workers spent it inside the test's
    wait for ``/readyz`` (300 s): on a slow day both workers' compiles together ran past it,
    and every service-backed test of the first files errored. The motion's half compiles in
    a second process meanwhile (``_WARM_MOTION``); whatever it has not cached yet when this
    one's warm-up reaches it, this one compiles itself, so the helper only ever saves time."""
    from app.api.worker import initialize

    if (os.cpu_count() or 1) < 2:  # side by side on one core: only more work
        initialize("ec63m")
        return
    helper = subprocess.Popen([sys.executable, "-c", _WARM_MOTION], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        initialize("ec63m")
    finally:
        try:
            _, err = helper.communicate(timeout=900)
        except subprocess.TimeoutExpired:
            helper.kill()
            _, err = helper.communicate()
    # the warm-up above covers what the helper compiles: its failure is a finding, not a
    # reason to stop
    if helper.returncode != 0:
        warnings.warn(f"the motion kernels' warm-up failed: {err.decode()[-2000:]}")


# -- distribution over processes (pytest-xdist) ---------------------------------------------------

# Groups that take longest, started first so that the two workers end together (seconds in
# one process on the 2-core machine; the rest of the suite is files of a few seconds each).
_LONG_FIRST = (
    "tests/reliability",                       # its service: fuzz, access, logs... ~60 s
    "tests/deploy/test_balancing.py",         # ~30 s
    "tests/repro",                             # one reproduce run, 20-35 s, and its readers
    "tests/core/motion/test_timing.py",       # ~20-35 s
    "tests/reliability/test_properties.py",   # ~20 s
    "tests/viewer",                            # one service and one browser, ~30 s
)


def _shared_session_fixture(item: pytest.Item) -> str | None:
    """The directory of the first session fixture below ``tests/`` itself that ``item``
    uses (a service, a reproduce run, a browser), else None."""
    for defs in item._fixtureinfo.name2fixturedefs.values():
        fixture = defs[-1]
        if fixture.scope == "session" and fixture.baseid not in ("", "tests"):
            return fixture.baseid
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under xdist, one group per file (its module fixtures built once), and one per
    directory for the files that share a session fixture of that directory (built once, not
    once per worker); the long groups first."""
    if not hasattr(config, "workerinput"):
        return
    group: dict[str, str] = {}  # test file -> its group
    for item in items:
        shared = _shared_session_fixture(item)
        if shared is not None:
            group[item.path] = shared
        else:
            group.setdefault(item.path, item.nodeid.split("::", 1)[0])
    order = {name: i for i, name in enumerate(_LONG_FIRST)}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group[item.path]))
    items.sort(key=lambda item: order.get(group[item.path], len(order)))
