"""``python -m app.repro --out DIR``: write the reproduction's figures and report into DIR."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.repro import reproduce


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m app.repro",
        description="Reproduce section 4 of Tang et al. 2021 (figures 7-13, table 7).",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    parser.add_argument("--repeats", type=int, default=5,
                        help="timed EC63M runs per planner; the median is reported (default 5)")
    args = parser.parse_args(argv)
    for path in reproduce(args.out, timing_repeats=args.repeats):
        sys.stdout.write(f"{path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
