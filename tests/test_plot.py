"""``app.plot`` writes PNGs of a plan and of a cycle, on Agg canvases, without pyplot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from app.api import convert
from app.core.cycle import Fruit, plan_cycle
from app.core.planning.planner import plan
from app.core.scenarios import paper_table6
from app.core.settings import iapf_defaults, with_overrides
from app.plot import plot_cycle, plot_plan, tool_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parents[1]


def assert_png(path: Path) -> None:
    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 20_000  # a drawn figure, not an empty canvas


def test_plot_plan_writes_a_png(robot, tmp_path):
    case = paper_table6()
    res = plan(robot, case.scene, case.start, case.goal, iapf_defaults())
    assert res.reached
    out = plot_plan(robot, case.scene, case.start, case.goal, res.waypoints, tmp_path / "a" / "plan.png",
                    title="Table 6")
    assert out == tmp_path / "a" / "plan.png"
    assert_png(out)
    out = plot_plan(robot, case.scene, case.start, case.goal, res.waypoints, tmp_path / "b.png",
                    joint_curves=False, fruit=([0.4, 0.0, 0.6], 0.04))
    assert_png(out)


def test_plot_plan_draws_a_plan_that_did_not_reach(robot, tmp_path):
    case = paper_table6()
    res = plan(robot, case.scene, case.start, case.goal,
               with_overrides(iapf_defaults(), fallback=False, loop={"max_iterations": 5}))
    assert not res.reached and len(res.waypoints) == 0
    assert_png(plot_plan(robot, case.scene, case.start, case.goal, res.waypoints, tmp_path / "n.png"))


def test_plot_cycle_writes_a_png_with_a_skipped_fruit(robot, tmp_path):
    req = convert.load_cycle_request(ROOT / "examples" / "citrus_tree_cycle.json")
    tree = convert.scene(req.scene)
    fruits = [convert.fruit(req.fruits[1]), Fruit(np.array([1.6, 0.0, 0.6]), None, 0.04)]
    res = plan_cycle(robot, tree, req.start, fruits)
    assert res.picked == (0,) and res.skipped == (1,)
    assert_png(plot_cycle(robot, tree, res, tmp_path / "cycle.png"))


def test_tool_path_follows_the_forward_kinematics(robot):
    a, b = np.zeros(6), np.r_[0.5, -0.4, 0.3, 0.0, 0.2, 0.0]
    path = tool_path(robot, np.array([a, b]), step=0.01)
    assert len(path) == int(np.ceil(np.linalg.norm(b - a) / 0.01)) + 1
    np.testing.assert_allclose(path[0], robot.tool_pose(a).translation, atol=1e-12)
    np.testing.assert_allclose(path[-1], robot.tool_pose(b).translation, atol=1e-12)
    assert tool_path(robot, np.zeros((0, 6))).shape == (0, 3)


def test_importing_the_plot_module_leaves_pyplot_alone():
    code = ("import sys, app.plot; import matplotlib;"
            " assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported';"
            " print(matplotlib.get_backend())")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_plot_plan_response_draws_a_request_and_its_json_response(robot, tmp_path):
    import json

    from app.core.model.ik import picking_configuration
    from app.plot import plot_plan_response

    request = json.loads((ROOT / "examples" / "citrus_tree.json").read_text())
    req = convert.load_cycle_request(ROOT / "examples" / "citrus_tree_cycle.json")
    scene = convert.scene(req.scene)  # the cycle's tree; the /plan file adds the other fruits as spheres
    fruit = request["fruit"]
    sol = picking_configuration(robot, scene, fruit["position"], fruit["approach"], start=request["start"])
    res = plan(robot, scene, request["start"], sol.goal, iapf_defaults())
    response = {"status": res.status.value, "reason": None, "method": res.method,
                "start": res.start.tolist(), "goal": res.goal.tolist(),
                "waypoints": res.waypoints.tolist(),
                "metrics": {"iterations": res.metrics.iterations,
                            "planning_time_ms": res.metrics.planning_time_ms}}
    assert_png(plot_plan_response(request, response, tmp_path / "r.png", robot))
