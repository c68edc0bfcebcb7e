"""The allowed-collision matrix: which of the arm's link pairs are never checked, and why.

Generated from the URDF the way MoveIt's setup assistant builds its default collisions, and
stored beside the URDF in SRDF's ``<disable_collisions link1 link2 reason/>`` form
(``robots/<name>.srdf``). A pair is disabled only when it is

- ``Adjacent``: the two links are consecutive bodies of the chain (joined by joints with no
  body between them), so their capsules overlap at the joint by construction; or
- ``Always``: in contact in every one of ``samples`` random configurations within the joint
  limits (a seeded generator, so the file is reproducible).

A pair never seen touching stays enabled: the rare folds are exactly what must be caught
(MoveIt would also disable "Never" pairs; we do not). The picked fruit, while held, is the
pseudo-link ``held_fruit`` (a sphere at the tool point) and gets its own rows.

Regenerate with ``python -m app.core.model.acm robots/ec63m.urdf 0.04 > robots/ec63m.srdf``
(the second argument: the held fruit's radius, m, ``ik.DEFAULT_FRUIT_RADIUS``; a test checks
that the shipped file is what this generates).
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

HELD_FRUIT = "held_fruit"
"""The pseudo-link of a fruit held in the gripper."""

DEFAULT_SAMPLES = 20_000
DEFAULT_SEED = 0


def read_srdf(path: Path) -> dict[frozenset, str]:
    """Disabled link pairs of an SRDF file, each with its reason."""
    root = ET.parse(path).getroot()
    out = {}
    for node in root.iter("disable_collisions"):
        out[frozenset((node.get("link1"), node.get("link2")))] = node.get("reason", "")
    return out


def _bodies(model: pin.Model, geom: pin.GeometryModel) -> list[str]:
    """Link names in chain order of the bodies that carry collision geometry."""
    order = []
    for obj in geom.geometryObjects:
        if obj.name == HELD_FRUIT:
            continue
        name = model.frames[obj.parentFrame].name
        if name not in order:
            order.append(name)
    return order


def generate(urdf: Path, *, fruit_radius: float, tool_frame: str = "tool",
             samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED) -> dict[frozenset, str]:
    """Disabled pairs (``Adjacent`` or ``Always``) of the robot in ``urdf`` plus the held fruit.

    Geometry comes from the URDF through Pinocchio and contact from coal; ``fruit_radius`` (m)
    is the held fruit's sphere at the tool frame.
    """
    model = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION)
    tool = model.frames[model.getFrameId(tool_frame)]
    geom.addGeometryObject(pin.GeometryObject(
        HELD_FRUIT, tool.parentJoint, tool.placement, coal.Sphere(fruit_radius)))
    link_of = []
    for obj in geom.geometryObjects:
        link_of.append(HELD_FRUIT if obj.name == HELD_FRUIT else model.frames[obj.parentFrame].name)
    bodies = [b for b in _bodies(model, geom) if b != HELD_FRUIT]
    # consecutive bodies along the chain; the fruit sits in the gripper of the last one
    adjacent = {frozenset(p) for p in zip(bodies, bodies[1:])}
    adjacent.add(frozenset((bodies[-1], HELD_FRUIT)))
    links = bodies + [HELD_FRUIT]
    pairs = [frozenset((a, b)) for i, a in enumerate(links) for b in links[i + 1:]]
    index = {p: [] for p in pairs}
    for g1 in range(geom.ngeoms):
        for g2 in range(g1 + 1, geom.ngeoms):
            key = frozenset((link_of[g1], link_of[g2]))
            if key in index:
                index[key].append(len(geom.collisionPairs))
                geom.addCollisionPair(pin.CollisionPair(g1, g2))
    data, gdata = model.createData(), geom.createData()
    rng = np.random.default_rng(seed)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    always = {p: True for p in pairs}
    for _ in range(samples):
        q = lo + (hi - lo) * rng.random(model.nq)
        pin.computeDistances(model, data, geom, gdata, q)
        for p in pairs:
            if always[p] and not any(gdata.distanceResults[i].min_distance <= 0.0 for i in index[p]):
                always[p] = False
    out = {p: "Adjacent" for p in adjacent}
    for p in pairs:
        if p not in out and always[p]:
            out[p] = "Always"
    return out


def to_srdf(robot_name: str, disabled: dict[frozenset, str], note: str) -> str:
    """The SRDF text of ``disabled`` pairs (sorted, so the file is stable)."""
    lines = ['<?xml version="1.0"?>', f"<!-- {note} -->", f'<robot name="{robot_name}">']
    for pair, reason in sorted(disabled.items(), key=lambda kv: sorted(kv[0])):
        a, b = sorted(pair)
        lines.append(f'  <disable_collisions link1="{a}" link2="{b}" reason="{reason}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def srdf_text(urdf: Path, fruit_radius: float) -> str:
    """The SRDF file this module generates for ``urdf`` (what ``robots/`` ships)."""
    disabled = generate(urdf, fruit_radius=fruit_radius)
    note = (f"Generated by app/core/model/acm.py from {urdf.name}: {DEFAULT_SAMPLES} random"
            f" configurations, seed {DEFAULT_SEED}; pairs disabled only when Adjacent or in"
            f" contact in every sample (Always); held fruit radius {fruit_radius:g} m."
            " Regenerate; do not edit by hand.")
    return to_srdf(pin.buildModelFromUrdf(str(urdf)).name, disabled, note)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m app.core.model.acm ROBOT.urdf FRUIT_RADIUS_M > ROBOT.srdf",
              file=sys.stderr)
        return 2
    sys.stdout.write(srdf_text(Path(argv[0]), float(argv[1])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
