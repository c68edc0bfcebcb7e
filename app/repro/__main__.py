"""``python -m app.repro --out DIR``: write the reproduction's figures, results.json and report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.repro import RESULTS, load_results, reproduce
from app.repro.ablation import SCENES


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m app.repro",
        description="Reproduce section 4 of Tang et al. 2021 (figures 7-16, tables 7-8),"
                    " the sensitivity of Table 7 and the ablations of IAPF.",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    parser.add_argument("--repeats", type=int, default=10,
                        help="timed runs per Table 7 planner and picking cycle; median and"
                             " spread are reported (default 10)")
    parser.add_argument("--scenes", type=int, default=SCENES,
                        help=f"arm canopies and plane scenes of the ablations (default {SCENES};"
                             " fewer is quicker, and its figures differ from the docs')")
    parser.add_argument("--sync-doc", type=Path, default=None, metavar="DOC",
                        help="afterwards, rewrite DOC's marked numbers from this run"
                             " (docs/reproduction.md)")
    args = parser.parse_args(argv)
    for path in reproduce(args.out, timing_repeats=args.repeats, scenes=args.scenes):
        sys.stdout.write(f"{path}\n")
    if args.sync_doc is not None:
        from app.repro.docsync import sync

        changed = sync(args.sync_doc, load_results(args.out / RESULTS))
        sys.stdout.write(f"{args.sync_doc}: {'updated' if changed else 'unchanged'}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
