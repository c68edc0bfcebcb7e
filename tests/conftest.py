"""Shared fixtures: the shipped arm, loaded once for the whole session."""

from __future__ import annotations

import pytest

from app.core.model.robot import RobotModel, load_robot


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The EC63M arm from ``robots/ec63m.urdf`` (read-only: tests never mutate it)."""
    return load_robot()


@pytest.fixture(scope="session", autouse=True)
def kernels_compiled() -> None:
    """The planning kernels compiled into numba's cache (or loaded from it) once, before the
    first test: the services the tests start then load them in seconds. On a fresh machine
    the compile takes minutes, and each of a service's workers spent it inside the test's
    wait for ``/readyz`` (300 s): on a slow day both workers' compiles together ran past it,
    and every service-backed test of the first files errored."""
    from app.api.worker import initialize

    initialize("ec63m")
