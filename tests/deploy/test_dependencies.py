"""What the serving install needs is among its dependencies, not only among the tests'."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _compiled_linear_algebra() -> list[str]:
    """``module:function:line`` of each matrix product or ``np.linalg`` call inside a numba
    kernel of ``app/``: numba compiles those against LAPACK and BLAS from scipy."""
    found = []
    for path in sorted((ROOT / "app").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef):
                continue
            if not any("jit" in ast.unparse(d) for d in node.decorator_list):
                continue
            for sub in ast.walk(node):
                product = isinstance(sub, ast.BinOp) and isinstance(sub.op, ast.MatMult)
                linalg = isinstance(sub, ast.Attribute) and ast.unparse(sub).startswith(
                    ("np.linalg.", "np.dot", "numpy.linalg.", "numpy.dot"))
                if product or linalg:
                    found.append(f"{path.relative_to(ROOT)}:{node.name}:{sub.lineno}")
    return found


def _name(requirement: str) -> str:
    for stop in "<>=!~[; ":
        requirement = requirement.split(stop)[0]
    return requirement.strip().lower()


def test_the_kernels_linear_algebra_has_scipy_in_the_service_and_the_image():
    """The IK's damped solve and the approach's rotations are compiled matrix products:
    without scipy in the serving install their first compile raised ImportError, so the
    image built from requirements.lock (no test extras, no toppra to bring scipy in) failed
    at its first plan with a fruit."""
    uses = _compiled_linear_algebra()
    assert uses, "no compiled linear algebra found: this test no longer checks anything"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "scipy" in {_name(r) for r in project["dependencies"]}, uses
    pinned = {_name(line) for line in (ROOT / "requirements.lock").read_text().splitlines()
              if line and not line.startswith("#")}
    assert "scipy" in pinned, uses
