"""The request's collision model (``collision.world``): what a held-fruit-only model checks."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.collision.environment import Environment
from app.core.collision.world import collision_model
from app.core.model.robot import load_robot
from app.core.scenarios import paper_table6

RADIUS = 0.04


@pytest.fixture(scope="module")
def robot():
    return load_robot("ec63m")


def test_a_held_only_model_checks_the_fruits_pairs_and_nothing_else(robot):
    """With ``held_only`` every slot but the fruit's is empty (inf) and the fruit's holds its
    distance to the nearest sphere, computed here from the tool point alone; its self slots
    are the full holding model's slots of the pairs with the fruit, value for value."""
    scene = paper_table6().scene
    full = collision_model(robot, scene, Environment(), influence=np.inf, held_radius=RADIUS)
    only = collision_model(robot, scene, Environment(), influence=np.inf, held_radius=RADIUS,
                           held_only=True)
    fruit = len(full.capsule_names) - 1
    ncap = fruit + 1
    pairs = full.world.self_pairs
    with_fruit = np.flatnonzero((pairs == fruit).any(axis=1))
    assert len(with_fruit) and len(with_fruit) < len(pairs)
    np.testing.assert_array_equal(only.world.self_pairs, pairs[with_fruit])
    centres, radii = scene.capsules[:, :3], scene.capsules[:, 6]
    rng = np.random.default_rng(3)
    for q in rng.uniform(robot.lower, robot.upper, size=(200, robot.nq)):
        s_full, s_only = full.slacks(q, 0.0), only.slacks(q, 0.0)
        assert np.all(np.isinf(s_only[:fruit]))
        tool = robot.tool_pose(q).translation
        nearest = float(np.min(np.linalg.norm(centres - tool, axis=1) - radii)) - RADIUS
        assert s_only[fruit] == pytest.approx(nearest, abs=1e-9)
        assert s_only[fruit] == pytest.approx(s_full[fruit], abs=1e-12)
        np.testing.assert_allclose(s_only[ncap:], s_full[ncap + with_fruit], atol=1e-12)


def test_held_only_needs_a_held_fruit(robot):
    with pytest.raises(ValueError, match="held_radius"):
        collision_model(robot, paper_table6().scene, held_only=True)
