"""Without the optional [plot] extra (matplotlib), what needs it says so and names the extra,
instead of a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "examples" / "paper_table6.json"

WITHOUT_MATPLOTLIB = (
    "import sys; sys.modules['matplotlib'] = None  # as if it were not installed\n"
    "from app.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def cli_without_matplotlib(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", WITHOUT_MATPLOTLIB, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args", [["reproduce", "--out", "{tmp}"],
                                  ["plan", "--url", "{url}", str(PAPER), "--plot", "{tmp}/p.png"]])
def test_a_feature_needing_matplotlib_names_the_extra(live, tmp_path, args):
    args = [a.format(tmp=tmp_path, url=live.url) for a in args]
    done = cli_without_matplotlib(*args)
    assert done.returncode == 2, done.stderr
    assert "pip install 'citrus-planner[plot]'" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "p.png").exists()


def test_the_client_side_of_plan_needs_no_matplotlib(live):
    done = cli_without_matplotlib("plan", "--url", live.url, str(PAPER), "--compact")
    assert done.returncode == 0, done.stderr
    assert '"status":"reached"' in done.stdout
