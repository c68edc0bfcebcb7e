"""Write requirements.lock: the serving closure of pyproject.toml at the versions of the tested venv.

    .venv/bin/python deploy/lock.py            # (make lock) after `make test` passed

The versions come from the venv the test suite ran in (``pip freeze``), so the image gets
exactly what was tested; the set of packages comes from resolving ``pip install .`` (no extras),
so nothing the tests alone need (pytest, schemathesis...) goes into the image. pip only: a
dry-run resolution with the frozen versions as constraints, nothing is installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
OWN = {"citrus-planner", "citrus-planner-client"}
"""Installed from the source tree by the Dockerfile, not pinned."""


def main() -> int:
    frozen = subprocess.run(
        [sys.executable, "-m", "pip", "freeze", "--exclude-editable"],
        check=True, capture_output=True, text=True,
    ).stdout
    with tempfile.TemporaryDirectory() as tmp:
        constraints = Path(tmp) / "constraints.txt"
        constraints.write_text(frozen)
        report = Path(tmp) / "report.json"
        subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--dry-run", "--ignore-installed",
             "--report", str(report), "-c", str(constraints),
             str(ROOT / "clients" / "python"), str(ROOT)],
            check=True,
        )
        resolved = json.loads(report.read_text())["install"]
    pins = sorted(
        (item["metadata"]["name"].lower(), item["metadata"]["version"])
        for item in resolved
        if item["metadata"]["name"].lower() not in OWN
    )
    lines = [
        "# The serving image's dependencies, pinned (deploy/lock.py wrote it from the tested venv:",
        "# `make lock`). The Dockerfile installs exactly these, then the package with --no-deps.",
        *(f"{name}=={version}" for name, version in pins),
    ]
    LOCK.write_text("\n".join(lines) + "\n")
    print(f"deploy/lock.py: {len(pins)} pinned packages -> {LOCK.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
