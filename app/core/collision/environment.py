"""The robot's fixed surroundings: the plane it stands on, its vehicle, the storage box.

They are data beside the URDF (``[[environment]]`` entries of ``robots/<name>.toml``), so a
user with another vehicle edits a file, not code. Each entry has a unique ``name`` and a
``type``:

- ``plane``: the mounting plane, the half-space below ``height`` (m) is solid; ``exempt``
  names the link capsules that stand on it (the base column);
- ``box``: ``center`` (m), ``half_extents`` (m, each > 0), optional ``quaternion``
  ``[x, y, z, w]`` (unit, as ``geometry_msgs/Quaternion``);
- ``sphere``: ``center``, ``radius``; ``capsule``: ``a``, ``b``, ``radius`` (a camera mast).

A request's ``environment`` merges with the robot's by name (``merge``): an entry with a known
name replaces it, ``"enabled": false`` removes it (the plane only this way, explicitly), a new
name adds one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.core.defaults import MAX_COORDINATE, QUATERNION_TOLERANCE
from app.core.errors import InvalidGeometryError, NonFiniteError, ShapeError




def _vector(value, n: int, field_name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"must be {n} numbers", field=field_name) from None
    if arr.shape != (n,):
        raise ShapeError(f"must be {n} numbers, got shape {arr.shape}", field=field_name)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError("must be finite numbers", field=field_name)
    if np.any(np.abs(arr) > MAX_COORDINATE):
        raise InvalidGeometryError(f"a value exceeds {MAX_COORDINATE} m (units are metres)",
                                   field=field_name)
    return arr


def _positive(value, field_name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ShapeError("must be a number", field=field_name) from None
    if not math.isfinite(v):
        raise NonFiniteError("must be a finite number", field=field_name)
    if not 0.0 < v <= MAX_COORDINATE:
        raise InvalidGeometryError(f"must be > 0 m, got {v:g}", field=field_name)
    return v


def box_rotation(quaternion, field_name: str) -> np.ndarray:
    """The rotation matrix (box to world) of a unit quaternion ``[x, y, z, w]``.

    A norm within ``QUATERNION_TOLERANCE`` of 1 is normalised; anything else raises
    ``InvalidGeometryError`` naming the field.
    """
    if quaternion is None:
        return np.eye(3)
    try:
        qv = np.asarray(quaternion, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError("must be 4 numbers [x, y, z, w]", field=field_name) from None
    if qv.shape != (4,):
        raise ShapeError(f"must be 4 numbers [x, y, z, w], got shape {qv.shape}", field=field_name)
    if not np.all(np.isfinite(qv)):
        raise NonFiniteError("must be finite numbers", field=field_name)
    norm = float(np.linalg.norm(qv))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise InvalidGeometryError(
            f"must be a unit quaternion [x, y, z, w] (norm {norm:.9g})", field=field_name)
    x, y, z, w = qv / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def box_row(center, half_extents, quaternion, field_name: str) -> np.ndarray:
    """The kernel's row ``[c (3), R (9, row-major), h (3)]`` of a checked box."""
    c = _vector(center, 3, f"{field_name}.center")
    h = _vector(half_extents, 3, f"{field_name}.half_extents")
    bad = np.flatnonzero(~(h > 0.0))
    if len(bad):
        raise InvalidGeometryError(f"must be > 0 m, got {h[bad[0]]:g}",
                                   field=f"{field_name}.half_extents[{bad[0]}]")
    rot = box_rotation(quaternion, f"{field_name}.quaternion")
    return np.concatenate([c, rot.reshape(-1), h])


@dataclass(frozen=True)
class EnvironmentEntry:
    """One named body of the robot's surroundings (checked, kernel-ready)."""

    name: str
    type: str
    box: np.ndarray | None = None
    """For ``box``: the kernel row (``box_row``)."""
    capsule: np.ndarray | None = None
    """For ``sphere`` / ``capsule``: ``[ax, ay, az, bx, by, bz, r]``."""
    height: float | None = None
    """For ``plane``: metres."""
    exempt: tuple[str, ...] = ()
    """For ``plane`` and ``box``: link capsules it does not apply to (what stands on it or is
    bolted through it)."""


TYPES = ("plane", "box", "sphere", "capsule")


def parse_entry(raw: dict, field_name: str) -> EnvironmentEntry | None:
    """An entry from its table/JSON form; None when it says ``enabled = false``."""
    if not isinstance(raw, dict):
        raise ShapeError("must be an object with a name and a type", field=field_name)
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise ShapeError("must be a non-empty string", field=f"{field_name}.name")
    if raw.get("enabled", True) is False:
        return None
    kind = raw.get("type")
    if kind not in TYPES:
        raise ShapeError(f"must be one of {list(TYPES)}", field=f"{field_name}.type")
    known = {"name", "type", "enabled", "note"} | {
        "plane": {"height", "exempt"}, "box": {"center", "half_extents", "quaternion", "exempt"},
        "sphere": {"center", "radius"}, "capsule": {"a", "b", "radius"},
    }[kind]
    extra = sorted(set(raw) - known)
    if extra:
        raise ShapeError(f"unknown field for a {kind}", field=f"{field_name}.{extra[0]}")
    exempt = raw.get("exempt", [])
    if not isinstance(exempt, (list, tuple)) or not all(isinstance(e, str) for e in exempt):
        raise ShapeError("must be a list of link capsule names", field=f"{field_name}.exempt")
    if kind == "plane":
        h = _vector([raw.get("height", 0.0)], 1, f"{field_name}.height")[0]
        return EnvironmentEntry(name, kind, height=float(h), exempt=tuple(exempt))
    if kind == "box":
        return EnvironmentEntry(name, kind, box=box_row(
            raw.get("center"), raw.get("half_extents"), raw.get("quaternion"), field_name),
            exempt=tuple(exempt))
    r = _positive(raw.get("radius"), f"{field_name}.radius")
    if kind == "sphere":
        c = _vector(raw.get("center"), 3, f"{field_name}.center")
        return EnvironmentEntry(name, kind, capsule=np.concatenate([c, c, [r]]))
    a = _vector(raw.get("a"), 3, f"{field_name}.a")
    b = _vector(raw.get("b"), 3, f"{field_name}.b")
    return EnvironmentEntry(name, kind, capsule=np.concatenate([a, b, [r]]))


@dataclass(frozen=True)
class Environment:
    """The robot's surroundings: named entries, at most one plane."""

    entries: tuple[EnvironmentEntry, ...] = field(default_factory=tuple)

    @staticmethod
    def parse(raws, field_name: str = "environment") -> "Environment":
        """Entries from their table/JSON form (a list); names must be unique."""
        if raws is None:
            return Environment()
        if not isinstance(raws, (list, tuple)):
            raise ShapeError("must be a list of entries", field=field_name)
        out, seen = [], set()
        for i, raw in enumerate(raws):
            entry = parse_entry(raw, f"{field_name}[{i}]")
            name = raw.get("name")
            if name in seen:
                raise ShapeError(f"the name {name!r} is used twice", field=f"{field_name}[{i}].name")
            seen.add(name)
            if entry is not None:
                out.append(entry)
        env = Environment(tuple(out))
        env._check_planes(field_name)
        return env

    def _check_planes(self, field_name: str) -> None:
        if sum(e.type == "plane" for e in self.entries) > 1:
            raise InvalidGeometryError("at most one mounting plane", field=field_name)

    def merge(self, raws, field_name: str = "environment") -> "Environment":
        """This environment with a request's entries merged by name (module docstring)."""
        if raws is None:
            return self
        if not isinstance(raws, (list, tuple)):
            raise ShapeError("must be a list of entries", field=field_name)
        entries = {e.name: e for e in self.entries}
        seen = set()
        for i, raw in enumerate(raws):
            entry = parse_entry(raw, f"{field_name}[{i}]")
            name = raw["name"]
            if name in seen:
                raise ShapeError(f"the name {name!r} is used twice", field=f"{field_name}[{i}].name")
            seen.add(name)
            if entry is None:
                entries.pop(name, None)
            else:
                entries[name] = entry
        env = Environment(tuple(entries.values()))
        env._check_planes(field_name)
        return env

    @property
    def plane(self) -> EnvironmentEntry | None:
        return next((e for e in self.entries if e.type == "plane"), None)

    @property
    def boxes(self) -> list[EnvironmentEntry]:
        return [e for e in self.entries if e.type == "box"]

    @property
    def capsules(self) -> list[EnvironmentEntry]:
        return [e for e in self.entries if e.type in ("sphere", "capsule")]

    def names(self) -> list[str]:
        return [e.name for e in self.entries]
