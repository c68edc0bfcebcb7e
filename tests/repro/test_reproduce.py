"""The reproduction command writes every file it promises."""

from __future__ import annotations

import pytest

from app.core.settings import Method
from app.repro import FIGURES, REPORT, ec63m, lmt, reproduce, tpnr
from app.repro.plane import RunSummary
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
    for name in FIGURES:
        assert name in text
    # the report carries our own measurements (the runs are deterministic: a second run gives
    # the same iterations), not only the paper's constants
    for runs in (tpnr.run(), lmt.run()):
        for run in runs.values():
            s = RunSummary.of(run)
            arrival = "never" if s.arrival_iteration is None else str(s.arrival_iteration)
            assert f"| {s.iterations} | {arrival} |" in text, s.method
    arm = ec63m.run_both(repeats=1)
    apf, iapf = arm[Method.APF].iteration_count, arm[Method.IAPF].iteration_count
    assert f"ours {iapf} / {apf} = {iapf / apf:.0%}" in text


def test_module_entry_point_requires_an_output_folder(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "--out" in capsys.readouterr().out
