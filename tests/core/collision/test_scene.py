"""Scene input checks and the compiled capsule array."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.errors import InvalidGeometryError, NonFiniteError, ShapeError
from app.core.collision.scene import MAX_PRIMITIVES, Scene

SPHERES = np.array([[0.4, 0.1, 0.3, 0.12], [0.4, -0.1, 0.35, 0.05], [0.0, 0.5, 0.2, 0.01]])
SEGMENTS = np.array([[0.3, 0.0, 0.2, 0.3, 0.0, 0.6, 0.005], [0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.02]])


def test_spheres_and_segments_compile_to_capsules():
    s = Scene.from_primitives(SPHERES, SEGMENTS)
    assert len(s) == 5 and s.n_spheres == 3 and s.n_segments == 2
    assert s.capsules.shape == (5, 7) and s.capsules.flags["C_CONTIGUOUS"]
    # a sphere is a zero-length segment
    np.testing.assert_array_equal(s.capsules[:3, 0:3], SPHERES[:, :3])
    np.testing.assert_array_equal(s.capsules[:3, 3:6], SPHERES[:, :3])
    np.testing.assert_array_equal(s.capsules[:3, 6], SPHERES[:, 3])
    np.testing.assert_array_equal(s.capsules[3:], SEGMENTS)
    np.testing.assert_array_equal(s.spheres(), SPHERES)
    np.testing.assert_array_equal(s.segments(), SEGMENTS)


def test_sequences_and_empty_inputs():
    s = Scene.from_primitives(SPHERES.tolist(), [tuple(r) for r in SEGMENTS])
    np.testing.assert_array_equal(s.capsules, Scene.from_primitives(SPHERES, SEGMENTS).capsules)
    assert len(Scene.from_primitives()) == 0 and len(Scene.empty()) == 0
    only = Scene.from_primitives(segments=SEGMENTS)
    assert only.n_spheres == 0 and only.n_segments == 2
    assert Scene.from_primitives(spheres=SPHERES).n_segments == 0


@pytest.mark.parametrize("radius", [0.0, -0.01, -1e-300])
def test_rejects_non_positive_sphere_radius(radius):
    bad = SPHERES.copy()
    bad[2, 3] = radius
    with pytest.raises(InvalidGeometryError) as e:
        Scene.from_primitives(bad, SEGMENTS)
    assert e.value.field == "spheres[2].radius"
    assert e.value.reason == "invalid_geometry"


@pytest.mark.parametrize("radius", [0.0, -0.005])
def test_rejects_non_positive_segment_radius(radius):
    bad = SEGMENTS.copy()
    bad[1, 6] = radius
    with pytest.raises(InvalidGeometryError) as e:
        Scene.from_primitives(SPHERES, bad)
    assert e.value.field == "segments[1].radius"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("column", [0, 3])
def test_rejects_non_finite_numbers(value, column):
    bad = SPHERES.copy()
    bad[1, column] = value
    with pytest.raises(NonFiniteError) as e:
        Scene.from_primitives(bad)
    assert e.value.field is not None and e.value.field.startswith("spheres[1]")
    bad = SEGMENTS.copy()
    bad[0, column + 3] = value
    with pytest.raises(NonFiniteError) as e:
        Scene.from_primitives(SPHERES, bad)
    assert e.value.field.startswith("segments[0]")


@pytest.mark.parametrize(
    "spheres, segments, field",
    [
        (np.zeros((2, 3)), (), "spheres"),
        (np.ones((2, 5)), (), "spheres"),
        (np.ones(4), (), "spheres"),  # one sphere must still be a row
        ((), np.ones((1, 6)), "segments"),
        ((), np.ones((2, 4)), "segments"),
        ((), np.ones((1, 7, 1)), "segments"),
        ([[0, 0, 0, 0.1], [0, 0, 0.1]], (), "spheres"),  # ragged
        ([["a", "b", "c", "d"]], (), "spheres"),
    ],
)
def test_rejects_wrong_widths(spheres, segments, field):
    with pytest.raises(ShapeError) as e:
        Scene.from_primitives(spheres, segments)
    assert e.value.field == field


def test_rejects_coordinates_in_wrong_units():
    bad = SPHERES.copy()
    bad[0, 1] = 400.0  # millimetres, surely
    with pytest.raises(InvalidGeometryError) as e:
        Scene.from_primitives(bad)
    assert e.value.field == "spheres[0]"


def test_primitive_count_limit():
    rng = np.random.default_rng(3)
    sph = np.column_stack([rng.uniform(-1, 1, (MAX_PRIMITIVES - 1, 3)), np.full(MAX_PRIMITIVES - 1, 0.01)])
    seg = np.array([[0, 0, 0, 0.1, 0, 0, 0.01]])
    assert len(Scene.from_primitives(sph, seg)) == MAX_PRIMITIVES
    with pytest.raises(InvalidGeometryError) as e:
        Scene.from_primitives(sph, np.vstack([seg, seg]))
    assert e.value.field == "scene"
    with pytest.raises(InvalidGeometryError):
        Scene.from_primitives(np.vstack([sph, sph[:2]]))


@pytest.mark.parametrize("index", range(5))
def test_without_removes_one_primitive(index):
    s = Scene.from_primitives(SPHERES, SEGMENTS)
    w = s.without(index)
    assert len(w) == 4
    np.testing.assert_array_equal(w.capsules, np.delete(s.capsules, index, axis=0))
    if index < 3:
        assert w.n_spheres == 2
        np.testing.assert_array_equal(w.spheres(), np.delete(SPHERES, index, axis=0))
        np.testing.assert_array_equal(w.segments(), SEGMENTS)
    else:
        assert w.n_spheres == 3
        np.testing.assert_array_equal(w.spheres(), SPHERES)
        np.testing.assert_array_equal(w.segments(), np.delete(SEGMENTS, index - 3, axis=0))
    # the original is untouched
    assert len(s) == 5 and s.n_spheres == 3


@pytest.mark.parametrize("index", [-1, -2, -3, -5])
def test_without_negative_index_counts_from_the_end(index):
    s = Scene.from_primitives(SPHERES, SEGMENTS)
    w = s.without(index)
    positive = s.without(index % len(s))
    np.testing.assert_array_equal(w.capsules, positive.capsules)
    assert w.n_spheres == positive.n_spheres


@pytest.mark.parametrize("index", [5, -6])
def test_without_out_of_range(index):
    with pytest.raises(IndexError):
        Scene.from_primitives(SPHERES, SEGMENTS).without(index)
