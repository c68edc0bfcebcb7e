"""The reproduction command writes every file it promises, and results.json holds what the
issue (18, item 9) asks of it."""

from __future__ import annotations

import json

import pytest

from app.repro import FIGURES, REPORT, RESULTS
from app.repro.__main__ import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_reproduce_writes_every_promised_png_results_and_the_report(repro_run):
    out, paths = repro_run
    assert [p.name for p in paths] == [*FIGURES, RESULTS, REPORT]
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 10_000, name
    text = (out / REPORT).read_text(encoding="utf-8")
    for name in FIGURES:
        assert name in text, name
    # the report carries this run's own measurements (from results.json), not only the
    # paper's printed constants
    r = json.loads((out / RESULTS).read_text(encoding="utf-8"))
    ours = r["table7"]
    assert f"| {ours['iapf']['iterations']} |" in text or str(ours["iapf"]["iterations"]) in text
    assert str(r["tpnr"]["iapf"]["iterations"]) in text


def test_results_json_has_the_keys_the_issue_lists(repro_run):
    out, _ = repro_run
    r = json.loads((out / RESULTS).read_text(encoding="utf-8"))  # plain JSON, no NaN tricks
    for key in ("tpnr", "lmt", "table7", "sensitivity", "many_scenes", "table8", "claims",
                "escape_case", "fig17"):
        assert key in r, key
    for planner in ("apf", "iapf"):
        for field in ("status", "reason", "iterations", "planner"):
            assert field in r["tpnr"][planner], (planner, field)
    assert {"goal_obstacle_distance", "d_0"} <= set(r["tpnr"])
    assert all("max_step" in row for row in r["sensitivity"]["rows"])
    assert r["many_scenes"]["scenes"] == {"arm": 50, "plane": 50}


def _planners(node):
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "planner":
                yield v
            elif k == "planners":
                yield from (p for p in (v.values() if isinstance(v, dict) else v) if p)
            else:
                yield from _planners(v)
    elif isinstance(node, list):
        for v in node:
            yield from _planners(v)


def test_every_record_names_its_planner_and_none_is_the_fallback(results):
    names = list(_planners(results))
    assert len(names) > 100  # every plane, arm, sensitivity, ablation and cycle record
    assert set(names) <= {"apf", "iapf"}


def test_every_arm_experiment_says_whether_it_used_the_robots_world(results):
    for section in (results["table7"], results["sensitivity"], results["many_scenes"]["arm"],
                    results["escape_case"], results["table8"]):
        assert isinstance(section["robot_world"], bool)


def test_module_entry_point_requires_an_output_folder(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    help_text = capsys.readouterr().out
    assert "--out" in help_text and "--sync-doc" in help_text and "--scenes" in help_text
