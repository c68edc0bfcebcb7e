"""docs/reproduction.md against this run of ``reproduce`` (issue 18, item 6): every table and
every marked number on the page is what the run gives, timings aside."""

from __future__ import annotations

import re
from pathlib import Path

from app.repro import docsync
from app.repro.report import BLOCKS

DOCS = Path(__file__).resolve().parents[2] / "docs"
DOC = DOCS / "reproduction.md"


def _text() -> str:
    return DOC.read_text(encoding="utf-8")


def test_the_doc_agrees_with_the_run(results):
    found = docsync.mismatches(_text(), results)
    assert not found, (
        "docs/reproduction.md disagrees with reproduce's output; rerun"
        " `python -m app.repro --out out/repro --sync-doc docs/reproduction.md` and reread the"
        " prose around what changed:\n" + "\n".join(found))


def test_table6_page_shows_the_runs_table7(results):
    text = (DOCS / "table6.md").read_text(encoding="utf-8")
    assert docsync.markers(text)[0] == ["table7"]
    assert docsync.mismatches(text, results) == []


def test_the_doc_embeds_every_block_and_marks_its_numbers():
    names, keys = docsync.markers(_text())
    assert sorted(names) == sorted(BLOCKS)  # none dropped, none unknown, none twice
    assert len(keys) >= 40
    checked = [k for k in re.findall(r"<!--v:([^|>]+)", _text())]
    assert len(checked) >= 40  # most prose numbers are compared, not just filled


def _bump_first_digit(s: str) -> str:
    m = re.search(r"\d", s)
    assert m, "no digit to change"
    return s[:m.start()] + str((int(m[0]) + 1) % 10) + s[m.end():]


def test_a_changed_number_is_caught_and_a_changed_timing_is_not(results):
    text = docsync.fill(_text(), results)
    assert docsync.mismatches(text, results) == []
    # a checked inline value
    value = next(v for v in docsync.INLINE.finditer(text) if v["kind"] == "v")
    bad = text[:value.start("text")] + _bump_first_digit(value["text"]) + text[value.end("text"):]
    assert any(value["key"] in line for line in docsync.mismatches(bad, results))
    # a number inside a checked block
    table7 = next(b for b in docsync.BLOCK.finditer(text) if b["name"] == "table7")
    body = table7["body"]
    row = body.index("| APF | ours |")
    bad = text[:table7.start("body")] + body[:row] + _bump_first_digit(body[row:]) \
        + text[table7.end("body"):]
    assert any("table7" in line for line in docsync.mismatches(bad, results))
    # and fill puts it back
    assert docsync.fill(bad, results) == text
    # a wall time may differ
    timings = next(b for b in docsync.BLOCK.finditer(text) if b["name"] == "timings")
    bad = text[:timings.start("body")] + "anything\n" + text[timings.end("body"):]
    assert docsync.mismatches(bad, results) == []
