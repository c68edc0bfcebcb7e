"""What the run's results.json shows beyond the paper's figures (issue 18, items 3-5 and 7):
Table 7 under other loop settings, the ablations, the arm escape case, the paper's claims."""

from __future__ import annotations

import numpy as np
import pytest

from app.repro import ablation, sensitivity
from app.core.settings import Method


def _rows(results, varied):
    return [r for r in results["sensitivity"]["rows"] if r["varied"] == varied]


def test_sensitivity_covers_three_step_caps_eta_and_d0(results):
    caps = [r["value"] for r in _rows(results, "max_step")]
    assert len(caps) >= 3 and 0.005 in caps and 0.02 in caps
    assert len(_rows(results, "eta")) >= 3 and len(_rows(results, "d_0")) >= 3
    for r in results["sensitivity"]["rows"]:
        for m in ("apf", "iapf"):
            assert {"iterations", "time_ms", "field_total_error_deg", "status"} <= set(r[m])


def test_iapf_iterations_are_its_path_length_over_the_step_cap(results):
    """The reason Table 7's counts agree: IAPF's steps are capped and almost all full."""
    for r in _rows(results, "max_step"):
        i = r["iapf"]
        assert i["status"] == "reached"
        assert i["iterations"] == pytest.approx(i["path_length_rad"] / r["max_step"], rel=0.05)


def test_the_iteration_ratio_moves_with_the_step_cap(results):
    """The agreement with the paper's 43 % is set by the step cap: a finer cap narrows IAPF's
    advantage, a coarser one widens it (IAPF's count is its path length over the cap)."""
    rows = _rows(results, "max_step")
    ratios = [r["iteration_ratio"] for r in rows]
    assert all(r is not None for r in ratios)
    assert all(a > b for a, b in zip(ratios, ratios[1:])), ratios
    assert ratios[0] - ratios[-1] > 0.1


def test_apf_stopped_at_the_papers_1_85_deg(results):
    row = sensitivity.row(results["sensitivity"], "goal_tolerance_deg", "paper")
    assert row["apf"]["goal_tolerance_deg"] == pytest.approx(1.85)
    assert row["apf"]["status"] == "reached"
    assert row["apf"]["field_total_error_deg"] <= 1.85 + 1e-9
    default = sensitivity.row(results["sensitivity"], "max_step", 0.01)
    assert row["apf"]["iterations"] < default["apf"]["iterations"]  # it gets there earlier


def test_with_the_stop_rule_out_of_the_way_apf_rests_short_and_iapf_lands(results):
    """The fair form of the 45.41 % claim: each field's own resting error on Table 6."""
    e = results["claims"]["error_reduction"]
    o = e["open_stop"]
    assert o["apf_status"] == "not_reached" and o["apf_reason"] == "local_minimum"
    assert o["apf_deg"] > 0.5 and o["iapf_status"] == "reached" and o["iapf_deg"] < 0.01
    # as run, both errors are bounded by the shared stop, so the reduction says little
    s = e["shared_stop"]
    assert s["apf_deg"] <= s["tolerance_deg"] + 1e-9 and s["iapf_deg"] <= s["tolerance_deg"] + 1e-9
    assert e["paper"] == pytest.approx(0.4541, abs=1e-4)
    assert results["claims"]["time_reduction"]["paper"] == pytest.approx(0.5489, abs=1e-4)


@pytest.mark.parametrize("family", ["arm", "plane"])
def test_ablation_summaries_follow_from_the_per_scene_outcomes(results, family):
    fam = results["many_scenes"][family]
    n = results["many_scenes"]["scenes"][family]
    assert n >= 50 and len(fam["seeds"]) == n
    for name, rows in fam["per_scene"].items():
        assert len(rows) == n
        summary = fam["summary"][name]
        assert summary["success"] == sum(r["reached"] for r in rows)
        assert summary["escape_scenes"] == sum(r["escapes"] > 0 for r in rows)
        assert summary["planners"] == ["apf" if name.startswith("apf") else "iapf"]
    # F_t is what the escape ablation removes: it never fires there, and fires somewhere else
    assert fam["summary"]["iapf_no_escape"]["escape_scenes"] == 0
    assert fam["summary"]["iapf"]["escape_scenes"] > 0


def test_the_arm_ablations_each_cost_successes(results):
    s = results["many_scenes"]["arm"]["summary"]
    assert s["iapf"]["success"] > s["iapf_no_escape"]["success"]
    assert s["iapf"]["success"] > s["iapf_no_sigmoid"]["success"]
    assert s["iapf"]["success"] > s["apf"]["success"]
    # the joint-space attraction does most: with IAPF's magnitude at the frame origins instead
    assert s["iapf"]["success"] > s["iapf_cartesian"]["success"]
    assert not results["many_scenes"]["arm"]["not_run"]


def test_the_escape_case_is_a_stall_that_f_t_frees(results):
    e = results["escape_case"]
    w, b = e["with_escape"], e["without_escape"]
    assert b["status"] == "not_reached" and b["reason"] == "local_minimum" and b["escapes"] == 0
    assert w["status"] == "reached" and w["escapes"] >= 1 and w["escape_spans"]
    assert w["planner"] == b["planner"] == "iapf"
    # both runs are one run until the stall: F_t first acts from the iterate where the run
    # without it stopped
    assert w["escape_spans"][0][0] == b["iterates"] - 1
    arm = results["many_scenes"]["arm"]
    k = arm["seeds"].index(e["seed"])
    assert arm["per_scene"]["iapf"][k]["iterations"] == w["iterations"]
    assert arm["per_scene"]["iapf_no_escape"][k]["iterations"] == b["iterations"]


def test_plane_scene_is_seeded_and_blocked():
    a, b = ablation.plane_scene(7), ablation.plane_scene(7)
    np.testing.assert_array_equal(a.centres, b.centres)
    np.testing.assert_array_equal(a.start, b.start)
    assert not np.array_equal(a.start, ablation.plane_scene(8).start)
    assert ablation._segment_hits(a.start, a.goal, a.centres, a.radii)
    gaps = np.linalg.norm(a.centres - a.goal, axis=1) - a.radii
    assert gaps.min() >= ablation.PLANE_CLEARANCE
    assert np.linalg.norm(a.start - a.goal) >= ablation.PLANE_MIN_SEPARATION


def test_variant_settings_take_out_one_part_each():
    from app.repro.ec63m import settings_for

    base_i, base_a = settings_for(Method.IAPF), settings_for(Method.APF)
    v = {n: ablation.variant_settings(n, base_i, base_a) for n in ablation.VARIANTS
         if n not in ablation.NOT_RUN}
    assert v["iapf_no_sigmoid"].iapf.u_a_max == 0.0 and v["iapf_no_sigmoid"].loop == base_i.loop
    assert not v["iapf_no_escape"].loop.escape and v["iapf_no_escape"].iapf == base_i.iapf
    assert v["apf_escape"].loop.escape and v["apf_escape"].method == Method.APF
    assert all(not s.fallback for s in v.values())
