"""The PSE scene: spheres for the canopy, line segments for the branches near the fruit, and
boxes (crates, posts, trellis frames).

Spheres and segments are stored in one array of capsules: a sphere is a segment of zero
length, so the distance kernel has one case for both, and the scene compiles once per request
into the contiguous ``(N, 7)`` array ``[ax, ay, az, bx, by, bz, radius]`` (metres). Boxes are
``(B, 15)`` rows ``[centre (3), rotation (9, row-major, box to world), half-extents (3)]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from app.core.collision.environment import box_row
from app.core.defaults import MAX_COORDINATE, MAX_PRIMITIVES
from app.core.errors import InvalidGeometryError, NonFiniteError, ShapeError



@dataclass(frozen=True)
class Scene:
    """Obstacles in the robot's base frame (metres).

    ``capsules[i] = [ax, ay, az, bx, by, bz, r]``; the first ``n_spheres`` rows are spheres
    (a == b), the rest branch segments. Build it with ``Scene.from_primitives``.
    """

    capsules: np.ndarray
    n_spheres: int
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 15)))

    @property
    def n_segments(self) -> int:
        return len(self.capsules) - self.n_spheres

    def __len__(self) -> int:
        return len(self.capsules)

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Each capsule row's name as errors and reports give it (``scene.spheres[3]``,
        ``scene.segments[0]``), made once: a request builds several collision models of one
        scene."""
        return tuple([f"scene.spheres[{i}]" for i in range(self.n_spheres)]
                     + [f"scene.segments[{i}]" for i in range(self.n_segments)])

    @staticmethod
    def empty() -> "Scene":
        return Scene(np.zeros((0, 7)), 0)

    @staticmethod
    def from_primitives(spheres=(), segments=(), boxes=()) -> "Scene":
        """Check and compile spheres ``(centre[3], radius)``, segments ``(a[3], b[3], radius)``
        and boxes ``(centre[3], half_extents[3], quaternion[4] [x, y, z, w] or None)``.

        Accepts arrays of shape (S, 4) and (G, 7), or sequences of such rows. Raises
        ``ShapeError``, ``NonFiniteError`` or ``InvalidGeometryError`` naming the first bad
        primitive (``spheres[3].radius``, ``boxes[0].half_extents[2]``).
        """
        sph = _as_rows(spheres, 4, "spheres")
        seg = _as_rows(segments, 7, "segments")
        if len(sph) + len(seg) + len(boxes) > MAX_PRIMITIVES:
            raise InvalidGeometryError(
                f"{len(sph) + len(seg) + len(boxes)} primitives exceed the maximum of"
                f" {MAX_PRIMITIVES}",
                field="scene",
            )
        rows = [box_row(*(tuple(b) + (None,) * (3 - len(b))), f"boxes[{i}]")
                for i, b in enumerate(boxes)]
        box_rows = np.array(rows, dtype=float).reshape(-1, 15)
        for name, rows, rcol in (("spheres", sph, 3), ("segments", seg, 6)):
            _check_rows(rows, name, rcol)
        caps = np.empty((len(sph) + len(seg), 7))
        caps[: len(sph), 0:3] = sph[:, 0:3]
        caps[: len(sph), 3:6] = sph[:, 0:3]
        caps[: len(sph), 6] = sph[:, 3]
        caps[len(sph) :] = seg
        return Scene(np.ascontiguousarray(caps), len(sph), np.ascontiguousarray(box_rows))

    def without(self, index: int) -> "Scene":
        """The scene with primitive ``index`` removed (e.g. a fruit once it is picked)."""
        # normalise first: a negative index would remove the right row but be counted as a
        # sphere below (-1 < n_spheres), mislabelling the rows; out of range raises IndexError
        index = range(len(self))[index]
        keep = np.ones(len(self), dtype=bool)
        keep[index] = False
        return Scene(self.capsules[keep], self.n_spheres - int(index < self.n_spheres), self.boxes)

    def with_segment(self, segment) -> "Scene":
        """The scene with one more branch segment ``[ax, ay, az, bx, by, bz, r]`` (checked),
        last among the capsules; spheres and boxes unchanged."""
        extra = Scene.from_primitives(segments=[segment])
        return Scene(np.ascontiguousarray(np.vstack([self.capsules, extra.capsules])),
                     self.n_spheres, self.boxes)

    def inside_sphere(self, centre, radius: float, tol: float = 1e-9) -> np.ndarray:
        """(P,) bool: which capsule primitives (spheres and segments, not boxes) lie wholly
        inside the sphere of ``centre`` and ``radius`` (m), ``tol`` m of slack: a fruit's calyx
        and the twigs inside it, which are not obstacles to the gripper that takes it."""
        caps = self.capsules
        centre = np.asarray(centre, dtype=float)
        far = np.maximum(np.linalg.norm(caps[:, 0:3] - centre, axis=1),
                         np.linalg.norm(caps[:, 3:6] - centre, axis=1))
        return far + caps[:, 6] <= radius + tol

    def spheres(self) -> np.ndarray:
        """Spheres as (S, 4) rows ``[cx, cy, cz, r]``."""
        c = self.capsules[: self.n_spheres]
        return np.concatenate([c[:, 0:3], c[:, 6:7]], axis=1)

    def segments(self) -> np.ndarray:
        """Segments as (G, 7) rows ``[ax, ay, az, bx, by, bz, r]``."""
        return self.capsules[self.n_spheres :].copy()


def _as_rows(rows, width: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(rows, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"must be rows of {width} numbers ({exc})", field=name) from None
    if arr.size == 0:
        return np.zeros((0, width))
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ShapeError(f"must be rows of {width} numbers, got shape {arr.shape}", field=name)
    return arr


def _check_rows(rows: np.ndarray, name: str, rcol: int) -> None:
    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise NonFiniteError("coordinates and radius must be finite", field=f"{name}[{i}]")
    big = (np.abs(rows[:, :rcol]) > MAX_COORDINATE).any(axis=1)
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise InvalidGeometryError(
            f"a coordinate exceeds {MAX_COORDINATE} m (units are metres)", field=f"{name}[{i}]"
        )
    bad_r = rows[:, rcol] <= 0.0
    if bad_r.any():
        i = int(np.flatnonzero(bad_r)[0])
        raise InvalidGeometryError(
            f"radius must be > 0 m, got {rows[i, rcol]:g}", field=f"{name}[{i}].radius"
        )
