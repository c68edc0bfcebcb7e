"""Shared fixtures: the shipped arm, loaded once for the whole session."""

from __future__ import annotations

import pytest

from app.core.model.robot import RobotModel, load_robot


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The EC63M arm from ``robots/ec63m.urdf`` (read-only: tests never mutate it)."""
    return load_robot()
