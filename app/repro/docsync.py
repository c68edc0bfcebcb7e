"""``docs/reproduction.md`` against a run of ``reproduce``: fill its numbers in, or find where
they disagree.

The document carries two kinds of markers, both invisible once rendered:

* blocks ``<!-- BEGIN repro:NAME -->`` ... ``<!-- END repro:NAME -->``, whose body is
  ``report.block(NAME, results)``, the very table the report prints;
* inline values ``<!--v:KEY|FORMAT-->TEXT<!--/v-->``, where KEY is a dotted path into
  ``results.json`` (list items by index) and FORMAT a Python format spec (``.2f``, ``.0%``,
  ``d``; none: ``str``). ``<!--t:KEY|FORMAT-->`` is the same for a wall time.

Blocks named ``timings...`` and ``t:`` values are filled but never compared: wall times differ
from run to run. Everything else must equal what the run gives, or ``mismatches`` names it.

    python -m app.repro --out out/repro --sync-doc docs/reproduction.md   # rewrite the numbers
    python -m app.repro.docsync out/repro/results.json docs/reproduction.md  # check only
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from app.repro.report import BLOCKS, block, load_results

BLOCK = re.compile(
    r"(?P<open><!-- BEGIN repro:(?P<name>\w+) -->\n)(?P<body>.*?)(?P<close><!-- END repro:(?P=name) -->)",
    re.S,
)
"""A block; its body is every line between the two markers, each ending in a newline."""
INLINE = re.compile(r"<!--(?P<kind>[vt]):(?P<key>[^|>]+?)(?:\|(?P<fmt>[^>]*?))?-->(?P<text>.*?)<!--/v-->")


def lookup(results: dict, key: str):
    """The value at dotted ``key`` in ``results`` (list items by integer index)."""
    value = results
    for part in key.split("."):
        if isinstance(value, list):
            value = value[int(part)]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise KeyError(f"{key!r}: no {part!r}")
    return value


def render_value(results: dict, key: str, fmt: str | None) -> str:
    value = lookup(results, key)
    return str(value) if not fmt else format(value, fmt)


def is_timing_block(name: str) -> bool:
    return name.startswith("timings")


def fill(text: str, results: dict) -> str:
    """``text`` with every block body and inline value regenerated from ``results``."""
    def one_block(m):
        return m["open"] + block(m["name"], results) + "\n" + m["close"]

    def one_value(m):
        fmt = f"|{m['fmt']}" if m["fmt"] else ""
        return f"<!--{m['kind']}:{m['key']}{fmt}-->{render_value(results, m['key'], m['fmt'])}<!--/v-->"

    return INLINE.sub(one_value, BLOCK.sub(one_block, text))


def markers(text: str) -> tuple[list[str], list[str]]:
    """Block names and inline keys in ``text``, in order."""
    return [m["name"] for m in BLOCK.finditer(text)], [m["key"] for m in INLINE.finditer(text)]


def mismatches(text: str, results: dict) -> list[str]:
    """Every checked block or inline value of ``text`` that differs from ``results`` (timings
    aside), as readable lines; empty when the document agrees with the run."""
    out = []
    for m in BLOCK.finditer(text):
        name = m["name"]
        if name not in BLOCKS:
            out.append(f"block {name!r}: unknown (app.repro.report.BLOCKS has no such block)")
            continue
        if is_timing_block(name):
            continue
        want = block(name, results) + "\n"
        if m["body"] != want:
            got_lines, want_lines = m["body"].splitlines(), want.splitlines()
            diff = next((f"line {k + 1}: doc {a!r} / run {b!r}"
                         for k, (a, b) in enumerate(zip(got_lines, want_lines)) if a != b),
                        f"{len(got_lines)} lines in the doc, {len(want_lines)} in the run")
            out.append(f"block {name!r} differs: {diff}")
    for m in INLINE.finditer(text):
        if m["kind"] == "t":
            continue
        try:
            want = render_value(results, m["key"], m["fmt"])
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            out.append(f"value {m['key']!r}: {exc}")
            continue
        if m["text"] != want:
            out.append(f"value {m['key']!r}: doc {m['text']!r}, run {want!r}")
    return out


def sync(doc: Path | str, results: dict) -> bool:
    """Rewrite ``doc``'s numbers from ``results``; True if anything changed."""
    path = Path(doc)
    text = path.read_text(encoding="utf-8")
    new = fill(text, results)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


def main(argv: list[str] | None = None) -> int:
    """``python -m app.repro.docsync RESULTS_JSON DOC``: exit 1 and list the disagreements."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        sys.stderr.write("usage: python -m app.repro.docsync RESULTS_JSON DOC\n")
        return 2
    found = mismatches(Path(args[1]).read_text(encoding="utf-8"), load_results(args[0]))
    for line in found:
        sys.stdout.write(line + "\n")
    return 1 if found else 0


if __name__ == "__main__":
    raise SystemExit(main())
