"""Copy the service's schemas (app/models/*.py) into citrus_planner_client/models/.

    python clients/python/sync_models.py           # after a change to app/models/
    python clients/python/sync_models.py --check   # exit 1 when the copy is stale (the tests)

The client ships the service's own pydantic models so that it needs neither the service nor
its numeric stack; generating them keeps one source of truth. Imports of ``app.models`` are
rewritten, and so are those of ``app.core.defaults`` (pure Python constants, shipped beside
the models as ``_defaults.py``); a schema module importing anything else of ``app`` is
refused, because the client could not carry it.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE.parents[1] / "app" / "models"
DEFAULTS = HERE.parents[1] / "app" / "core" / "defaults.py"
TARGET = HERE / "citrus_planner_client" / "models"
HEADER = ("# Generated from app/models/{name} by clients/python/sync_models.py: edit the service's "
          "schema, then run it.\n")
_APP_IMPORT = re.compile(r"^\s*(from|import)\s+app(\.|\s|$)(?!models\b)", re.M)


def generated() -> dict[str, str]:
    """File name -> the client's text of every schema module."""
    out = {}
    for path in sorted(SOURCE.glob("*.py")):
        text = path.read_text()
        text = re.sub(r"\bapp\.models\b", "citrus_planner_client.models", text)
        text = re.sub(r"^from app\.core import defaults\b",
                      "from citrus_planner_client.models import _defaults as defaults", text,
                      flags=re.M)
        text = re.sub(r"\bapp\.core\.defaults\b", "citrus_planner_client.models._defaults", text)
        if _APP_IMPORT.search(text):
            raise SystemExit(f"{path}: imports from app beyond app.models; the client cannot "
                             "ship it")
        out[path.name] = HEADER.format(name=path.name) + text
    defaults = DEFAULTS.read_text()
    if _APP_IMPORT.search(defaults):
        raise SystemExit(f"{DEFAULTS}: imports from app; the client cannot ship it")
    out["_defaults.py"] = HEADER.replace("app/models/{name}", "app/core/defaults.py") + defaults
    return out


def stale() -> list[str]:
    """Names of the client's model files that differ from (or are missing in) app/models."""
    want = generated()
    have = {p.name: p.read_text() for p in TARGET.glob("*.py")} if TARGET.is_dir() else {}
    return sorted(n for n in set(want) | set(have) if want.get(n) != have.get(n))


def main(argv: list[str]) -> int:
    if "--check" in argv:
        names = stale()
        if names:
            print(f"stale client models: {names}; run clients/python/sync_models.py")
            return 1
        return 0
    TARGET.mkdir(parents=True, exist_ok=True)
    want = generated()
    for extra in set(p.name for p in TARGET.glob("*.py")) - set(want):
        (TARGET / extra).unlink()
    for name, text in want.items():
        (TARGET / name).write_text(text)
    print(f"wrote {len(want)} model modules into {TARGET.relative_to(HERE)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
