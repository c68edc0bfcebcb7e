"""What a worker runs for ``/v1/fk``, ``/v1/ik`` and ``/v1/check``: the request onto the core
(``app.api.convert``'s scene, environment and fruit mappings), ``app.core.inspect``, and the
report back into the responses' plain JSON types (non-finite numbers as null).
"""

from __future__ import annotations

from app.api import convert
from app.api.inspect_jobs import CheckJob, FKJob, IKJob
from app.core import inspect
from app.core.model.robot import load_robot

MOVEIT_CODES = {
    None: 1,  # SUCCESS
    "in_collision": -2,  # INVALID_MOTION_PLAN
    "start_state_in_collision": -10,  # START_STATE_IN_COLLISION
    "not_certified": 99999,  # FAILURE
    "no_ik_solution": -31,  # NO_IK_SOLUTION
    "goal_in_collision": -12,  # GOAL_IN_COLLISION
}
"""``moveit_msgs/MoveItErrorCodes`` of each inspection reason."""


def _pose(p: inspect.Pose) -> dict:
    return {"position": p.position.tolist(), "quaternion": p.quaternion.tolist()}


def _kinematics(k: inspect.Kinematics) -> dict:
    return {
        "tool": _pose(k.tool),
        "links": [{"name": f.name, **_pose(f.pose)} for f in k.links],
        "capsules": [{"name": c.name, "link": c.link, "a": c.a.tolist(), "b": c.b.tolist(),
                      "radius": c.radius} for c in k.capsules],
    }


def _pair(p: inspect.Pair | None) -> dict | None:
    if p is None:
        return None
    return {"link": p.link, "body": p.body, "kind": p.kind, "distance_m": p.distance,
            "point_on_link": None if p.point_on_link is None else p.point_on_link.tolist(),
            "point_on_body": None if p.point_on_body is None else p.point_on_body.tolist()}


def _state(s: inspect.State) -> dict:
    return {"valid": s.valid, "clearance_m": dict(s.clearance), "min_clearance_m": s.min_clearance,
            "links": dict(s.links), "closest": _pair(s.closest)}


def fk_job(job: FKJob) -> dict:
    """Forward kinematics of one ``/v1/fk`` job; the ``FKResponse`` as plain JSON types."""
    robot = load_robot(job.robot)
    req = job.request
    one = req.configuration is not None
    poses = inspect.forward(robot, req.configuration if one else req.configurations,
                            field="configuration" if one else "configurations")
    return convert.json_safe({
        "joint_names": list(robot.joint_names),
        "tool_frame": robot.model.frames[robot.tool_frame_id].name,
        "poses": [_kinematics(k) for k in poses],
    })


def ik_job(job: IKJob) -> dict:
    """Every IK branch of one ``/v1/ik`` job; the ``IKResponse`` as plain JSON types."""
    robot = load_robot(job.robot)
    req = job.request
    scene = convert.scene(req.scene)
    env = convert.environment(robot, req.environment)
    if req.fruit is not None:
        report = inspect.ik_branches(robot, scene, env, fruit=convert.fruit(req.fruit),
                                     start=req.start, clamp_tol=job.clamp_tol)
    else:
        target = inspect.tool_target(req.tool_pose.position, req.tool_pose.quaternion)
        report = inspect.ik_branches(robot, scene, env, tool_pose=target, start=req.start,
                                     clamp_tol=job.clamp_tol)
    return convert.json_safe({
        "reachable": report.reachable,
        "reason": report.reason,
        "moveit_error_code": MOVEIT_CODES[report.reason],
        "message": report.message,
        "target": _pose(report.target),
        "solutions": [{**_state(b.state), "configuration": b.configuration.tolist(),
                       "within_limits": b.within_limits, "collision_free": b.collision_free}
                      for b in report.branches],
    })


def _where(c: inspect.Contact) -> str:
    if c.configuration_index is not None:
        return f"at configuration {c.configuration_index}"
    return f"on the move {c.segment}-{c.segment + 1} at t = {c.t:.4f}"


def _message(report: inspect.CheckReport) -> str | None:
    c = report.contact
    if c is None:
        return None
    if report.reason == "not_certified":
        least = "" if c.pair is None else f" (at its least slack, {inspect.describe(c.pair)})"
        return f"the move {c.segment}-{c.segment + 1} could not be certified free{least}"
    return f"{inspect.describe(c.pair)} {_where(c)}"


def _contact(c: inspect.Contact | None) -> dict | None:
    if c is None:
        return None
    pair = _pair(c.pair) or dict.fromkeys(("link", "body", "kind", "distance_m", "point_on_link",
                                           "point_on_body"))
    return {"configuration_index": c.configuration_index, "segment": c.segment, "t": c.t,
            "configuration": c.configuration.tolist(), **pair}


def check_job(job: CheckJob) -> dict:
    """Check one ``/v1/check`` job; the ``CheckResponse`` as plain JSON types."""
    robot = load_robot(job.robot)
    req = job.request
    one = req.configuration is not None
    report = inspect.check(
        robot, convert.scene(req.scene), convert.environment(robot, req.environment),
        req.configuration if one else req.path, path=not one, margin=req.safety_margin,
        held_radius=req.held_fruit_radius, field="configuration" if one else "path",
        clamp_tol=job.clamp_tol)
    return convert.json_safe({
        "valid": report.valid,
        "reason": report.reason,
        "moveit_error_code": MOVEIT_CODES[report.reason],
        "message": _message(report),
        "clearance_m": report.clearance,
        "min_clearance_m": report.min_clearance,
        "contact": _contact(report.contact),
        "states": [_state(s) for s in report.states],
    })
