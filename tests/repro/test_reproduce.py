"""The reproduction command writes every file it promises."""

from __future__ import annotations

import pytest

from app.repro import FIGURES, REPORT, reproduce
from app.repro.__main__ import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_reproduce_writes_every_promised_png_and_the_report(tmp_path):
    out = tmp_path / "repro"
    paths = reproduce(out, timing_repeats=1)
    assert [p.name for p in paths] == [*FIGURES, REPORT]
    for name in FIGURES:
        path = out / name
        assert path.is_file(), name
        data = path.read_bytes()
        assert data[:8] == PNG_SIGNATURE, name
        assert len(data) > 10_000, name
    text = (out / REPORT).read_text(encoding="utf-8")
    for needle in ("TPNR", "LMT", "EC63M", "549", "238", "43%"):
        assert needle in text
    for name in FIGURES:
        assert name in text


def test_module_entry_point_requires_an_output_folder(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "--out" in capsys.readouterr().out
