"""Section 4.5 of the reproduction: Figure 16 and Table 8 for citrus 2 on our PSE tree."""

from __future__ import annotations

import pytest

from app.core.cycle import MotionKind
from app.repro import FIGURES, cycle

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def cycle_run():
    return cycle.run(repeats=1)


def test_citrus_2_is_picked_from_the_initial_preset_in_three_reached_motions(cycle_run, robot):
    citrus = cycle_run.citrus
    assert citrus.index == 1 and citrus.picked
    assert cycle_run.result.order == (0, 1, 2)
    assert citrus.start.tolist() == robot.presets["initial"].tolist()  # after citrus 1's cycle
    for kind in MotionKind:
        m = citrus.motion(kind)
        assert m.reached, kind
        assert len(m.result.trace["iterates"]) == m.metrics.iterations + 1  # Figure 16's curves
        assert cycle_run.motion_time_ms[kind]["median"] > 0.0
        assert m.metrics.field_total_error_deg <= 1.0 + 1e-9  # the paper's ~1 degree level
    assert cycle_run.timed_runs == 1


def test_figures_are_written_and_listed_by_the_report(cycle_run, tmp_path):
    paths = cycle.write(tmp_path, cycle_run)
    assert [p.name for p in paths] == list(cycle.FIGURES)
    assert tuple(FIGURES[-len(cycle.FIGURES):]) == cycle.FIGURES
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 20_000, p.name


def test_table8_rows_stand_beside_the_papers(cycle_run):
    rec = cycle.record(cycle_run)
    text = "\n".join(cycle.render(rec))
    for needle in ("Table 8", "113", "0.40 s", "1.33", "315", "1.12 s", "1.10", "299", "1.04 s",
                   "1.13", "2.56 s", "is ours", "pre-grasp", *cycle.FIGURES):
        assert needle in text, needle
    for kind in MotionKind:
        assert f"| {kind.value} | paper |" in text and f"| {kind.value} | ours | reached | iapf |" in text
    citrus = cycle_run.citrus
    assert f"| {citrus.motion('picking').metrics.iterations} |" in text


def test_cycle_record_is_the_field_alone_with_timed_motions(cycle_run):
    rec = cycle.record(cycle_run)
    assert rec["citrus"] == 2
    for kind, row in rec["rows"].items():
        ours = row["ours"]
        assert ours["planner"] == "iapf", kind  # no RRT fallback in the paper's runs
        assert ours["motion_duration_s"] > 0.0
        assert ours["max_off_line_rad"] >= 0.0
    # Figure 17's nearest: the arm moves far longer than it takes to plan the moves
    assert rec["citrus_motion_time_s"] > 100 * rec["citrus_planning_ms"]["max"] / 1e3
