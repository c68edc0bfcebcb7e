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


@pytest.fixture(scope="session", autouse=True)
def kernels_compiled() -> None:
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
