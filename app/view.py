"""``citrus-planner plan FILE --view OUT.html``: the viewer as one self-contained HTML file.

The file holds the page of ``GET /viewer`` with its styles, its modules and three.js inlined,
and the request, the response, the forward kinematics of the motion's samples and their
clearance states embedded: it opens by double-click, offline, and fetches nothing.

The samples are the page's own (``static/viewer/motion.js``: the timeline of motions, the
quintic between trajectory points, 30 Hz and at most 2000 samples); ``timeline``,
``configuration_at`` and ``sample_times`` restate them here so the kinematics can be computed
before the page exists (``tests/viewer`` check that both agree). The kinematics and the
clearances are computed in this process by the code the service's workers run for
``POST /v1/fk`` and ``POST /v1/check``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path
from typing import Any

SAMPLE_RATE_HZ = 30.0
MAX_SAMPLES = 2000

# -- the page's timeline, restated (motion.js) ---------------------------------------------------


def _quintic(a: dict, b: dict, T: float, s: float) -> list[float]:
    """Positions at ``s`` s after point ``a`` on the quintic through ``a`` and ``b`` (``T`` s
    apart): ``motion.js`` ``quintic``, operation for operation."""
    n = len(a["positions"])
    if not T > 0:
        return list(b["positions"])
    va, vb = a.get("velocities") or [0.0] * n, b.get("velocities") or [0.0] * n
    aa, ab = a.get("accelerations") or [0.0] * n, b.get("accelerations") or [0.0] * n
    T2 = T * T
    T3 = T2 * T
    T4 = T3 * T
    T5 = T4 * T
    out = []
    for j in range(n):
        p0, p1 = a["positions"][j], b["positions"][j]
        v0, v1, a0, a1 = va[j] or 0.0, vb[j] or 0.0, aa[j] or 0.0, ab[j] or 0.0
        c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T3)
        c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T4)
        c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * T - (a0 - a1) * T2) / (2 * T5)
        out.append(p0 + s * (v0 + s * (a0 / 2 + s * (c3 + s * (c4 + s * c5)))))
    return out


def _trajectory_at(traj: dict, t: float) -> list[float]:
    pts = traj["points"]
    if len(pts) == 1 or t <= pts[0]["time_from_start"]:
        return list(pts[0]["positions"])
    if t >= pts[-1]["time_from_start"]:
        return list(pts[-1]["positions"])
    lo, hi = 0, len(pts) - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if pts[mid]["time_from_start"] <= t:
            lo = mid
        else:
            hi = mid
    a, b = pts[lo], pts[hi]
    return _quintic(a, b, b["time_from_start"] - a["time_from_start"], t - a["time_from_start"])


def _joint_trajectory(x: Any) -> dict | None:
    """``motion.js`` ``asJointTrajectory``: issue 13's JointTrajectory as it is, or the older
    ``{waypoints, times}`` with its velocities estimated the same way."""
    if x is None:
        return None
    if isinstance(x.get("points"), list):
        return x
    wps = x.get("waypoints")
    if not isinstance(wps, list) or not wps:
        return None
    times = x.get("times")
    if not isinstance(times, list) or len(times) != len(wps):
        times = list(range(len(wps)))
    info = x.get("trajectory") or {}
    vel, acc = info.get("velocities"), info.get("accelerations")
    n, last = len(wps[0]), len(wps) - 1
    points = []
    for i, q in enumerate(wps):
        v = vel[i] if isinstance(vel, list) else None
        if not v:
            i0, i1 = max(0, i - 1), min(last, i + 1)
            dt = times[i1] - times[i0]
            v = [0.0] * n if i in (0, last) or not dt > 0 else \
                [(wps[i1][j] - wps[i0][j]) / dt for j in range(n)]
        points.append({"positions": q, "velocities": v,
                       "accelerations": acc[i] if isinstance(acc, list) else [0.0] * n,
                       "time_from_start": times[i]})
    return {"joint_names": [], "points": points}


def timeline(request: dict, response: dict) -> dict:
    """The motions of a response in order, as ``motion.js`` ``timeline`` lays them out:
    ``{"start", "motions": [{"kind", "traj", "t0", "t1", "offset"}], "duration"}``."""
    motions: list[dict] = []
    clock = [0.0]

    def add(kind: str, x: Any) -> None:
        jt = _joint_trajectory(x)
        if not jt or not jt["points"]:
            return
        t0, t1 = jt["points"][0]["time_from_start"], jt["points"][-1]["time_from_start"]
        motions.append({"kind": kind, "traj": jt, "t0": clock[0], "t1": clock[0] + (t1 - t0),
                        "offset": t0})
        clock[0] += t1 - t0

    if not isinstance(request.get("fruits"), list):
        if isinstance((response.get("trajectory") or {}).get("points"), list) or "retreat" in response:
            add("picking", response.get("trajectory"))
            if response.get("retreat") and motions:
                add("retreat", response["retreat"])
        else:
            add("picking", response)
            ap = response.get("approach") or {}
            if ap.get("approach") and motions:
                add("approach", ap["approach"])
                add("retreat", ap.get("retreat"))
    else:
        for f in response.get("fruits") or []:
            if isinstance(f.get("steps"), list):
                for step in f["steps"]:
                    if step.get("type") != "gripper":
                        add(step.get("kind"), step.get("trajectory"))
            else:
                for m in f.get("motions") or []:
                    add(m["kind"], m)
                    ap = f.get("approach") or {}
                    if m["kind"] == "picking" and ap.get("approach"):
                        add("approach", ap["approach"])
                        add("retreat", ap.get("retreat"))
    return {"start": response.get("start") or request.get("start"), "motions": motions,
            "duration": clock[0]}


def configuration_at(tl: dict, t: float) -> list[float]:
    """``motion.js`` ``configurationAt``."""
    ms = tl["motions"]
    if not ms:
        return list(tl["start"])
    k = 0
    while k < len(ms) - 1 and t > ms[k]["t1"]:
        k += 1
    m = ms[k]
    return _trajectory_at(m["traj"], min(max(t, m["t0"]), m["t1"]) - m["t0"] + m["offset"])


def sample_times(duration: float, rate: float = SAMPLE_RATE_HZ, most: int = MAX_SAMPLES) -> list[float]:
    """``motion.js`` ``sampleTimes``: ``rate`` Hz, at most ``most`` samples, the end included."""
    if not duration > 0:
        return [0.0]
    n = math.floor(duration * rate + 1e-9) + 1
    step = 1 / rate
    if n + 1 > most:
        n, step = most, duration / (most - 1)
    ts = [min(duration, i * step) for i in range(n)]
    if ts[-1] < duration - 1e-9:
        ts.append(duration)
    return ts


def samples(request: dict, response: dict) -> tuple[list[float], list[list[float]]]:
    """The page's sample times and the configurations at them."""
    tl = timeline(request, response)
    ts = sample_times(tl["duration"])
    return ts, [configuration_at(tl, t) for t in ts]


# -- the kinematics and the clearances, in this process -----------------------------------------


def fk_states(robot, qs) -> dict:
    """``POST /v1/fk``'s answer for ``qs``.

    INTERIM, until the worker's ``/v1/fk`` (another branch) is on main: then this calls it.
    """
    import numpy as np
    import pinocchio as pin

    from app.core.collision.geometry import link_segments

    data = robot.model.createData()
    states = []
    for q in qs:
        q = np.asarray(q, dtype=float)
        ca, cb = link_segments(robot.chain, q)
        pin.framesForwardKinematics(robot.model, data, q)
        tool = data.oMf[robot.tool_frame_id]
        links = []
        for j in range(1, robot.model.njoints):
            m = data.oMi[j]
            links.append({"name": robot.model.names[j], "position": m.translation.tolist(),
                          "quaternion": pin.Quaternion(m.rotation).coeffs().tolist()})
        states.append({
            "capsules": [{"name": name, "link": link, "a": ca[k].tolist(), "b": cb[k].tolist(),
                          "radius": float(robot.chain.cap_radius[k])}
                         for k, (name, link) in enumerate(zip(robot.capsule_names, robot.capsule_links))],
            "tool": {"position": tool.translation.tolist(),
                     "quaternion": pin.Quaternion(tool.rotation).coeffs().tolist()},
            "links": links,
        })
    return {"joint_names": list(robot.joint_names), "poses": states}


def check_states(robot, request: dict, qs, safety_margin: float) -> dict:
    """``POST /v1/check``'s answer for ``qs`` in the request's scene and surroundings.

    INTERIM, until the worker's ``/v1/check`` (another branch) is on main: then this calls it.
    Per link: the least clearance to the scene's and the surroundings' bodies and the other
    links the SRDF checks; the closest pair with its points.
    """
    import numpy as np

    from app.api import convert
    from app.core.collision import certify as K
    from app.core.collision.geometry import capsule_box, capsule_plane, link_segments, pair_scalar
    from app.core.collision.world import collision_model
    from app.models.plan import EnvironmentEntry, SceneSpec

    scene = convert.scene(SceneSpec.model_validate_json(json.dumps(request.get("scene") or {})))
    entries = request.get("environment")
    if entries is not None:
        entries = [EnvironmentEntry.model_validate_json(json.dumps(e)) for e in entries]
    cm = collision_model(robot, scene, convert.environment(robot, entries))
    w = cm.world
    names = list(robot.capsule_names)
    kinds = {K.SCENE: "scene", K.ENVIRONMENT: "environment", K.SELF: "self"}
    out, least = [], {"scene": math.inf, "environment": math.inf, "self": math.inf}
    for q in qs:
        ca, cb = link_segments(robot.chain, np.asarray(q, dtype=float))
        links = {n: math.inf for n in names}
        by_kind = {"scene": math.inf, "environment": math.inf, "self": math.inf}
        best = None

        def consider(k, d, p, n, body, kind):
            nonlocal best
            links[names[k]] = min(links[names[k]], d)
            by_kind[kind] = min(by_kind[kind], d)
            if best is None or d < best[0]:
                best = (d, names[k], body, kind, p, [p[i] - d * n[i] for i in range(3)])

        for k in range(len(names)):
            a, b, r = ca[k], cb[k], float(w.cap_radius[k])
            for i, o in enumerate(w.obstacles):
                if int(w.obstacle_skip[i]) >> k & 1:
                    continue
                d, px, py, pz, nx, ny, nz = pair_scalar(*a, *b, r, *o[0:3], *o[3:6], o[6])
                consider(k, d, [px, py, pz], [nx, ny, nz], cm.obstacle_names[i],
                         kinds[int(w.obstacle_kind[i])])
            for i in range(len(w.boxes)):
                if int(w.box_skip[i]) >> k & 1:
                    continue
                d, px, py, pz, nx, ny, nz = capsule_box(*a, *b, r, w.boxes, i)
                consider(k, d, [px, py, pz], [nx, ny, nz], cm.box_names[i],
                         kinds[int(w.box_kind[i])])
            if math.isfinite(w.plane[0]) and not int(w.plane_skip[0]) >> k & 1:
                d, px, py, pz, nx, ny, nz = capsule_plane(*a, *b, r, float(w.plane[0]))
                consider(k, d, [px, py, pz], [nx, ny, nz], cm.plane_name, "environment")
        for i, j in w.self_pairs:
            i, j = int(i), int(j)
            d, px, py, pz, nx, ny, nz = pair_scalar(*ca[i], *cb[i], float(w.cap_radius[i]),
                                                    *ca[j], *cb[j], float(w.cap_radius[j]))
            consider(i, d, [px, py, pz], [nx, ny, nz], names[j], "self")
            links[names[j]] = min(links[names[j]], d)
        for kind in least:
            least[kind] = min(least[kind], by_kind[kind])
        out.append({
            "clearance_m": by_kind,
            "min_clearance_m": min(by_kind.values()),
            "links": links,
            "closest": None if best is None else {
                "link": best[1], "body": best[2], "kind": best[3], "distance_m": best[0],
                "point_on_link": best[4], "point_on_body": best[5]},
        })
    least_all = min(least.values())
    return {"valid": least_all > 0, "clearance_m": least, "min_clearance_m": least_all,
            "contact": least_all <= 0, "states": out, "safety_margin": safety_margin}


# -- the file ------------------------------------------------------------------------------------


def view_document(request: dict, response: dict, *, source: str = "") -> str:
    """The self-contained viewer of one planned request (``request``, ``response``: JSON)."""
    from app.api import convert
    from app.api.settings import get_settings
    from app.api.viewer import page_html, robot_environment
    from app.core.defaults import SAFETY_MARGIN
    from app.core.model.robot import load_robot

    settings = get_settings()
    robot = load_robot(settings.robot)
    ts, qs = samples(request, response)
    margin = ((request.get("planner") or {}).get("safety_margin"))
    margin = SAFETY_MARGIN if margin is None else float(margin)
    path = qs if len(qs) > 1 else qs * 2
    check = convert.json_safe(check_states(robot, request, path, margin))
    check["states"] = check["states"][:len(qs)]
    stamp = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M")
    config = {
        "mode": "file",
        "robot": settings.robot,
        "routes": {"plan": None, "cycle": None, "fk": None, "check": None},
        "examples": [],
        "safety_margin": SAFETY_MARGIN,
        "data": {
            "request": request,
            "response": response,
            "environment": robot_environment(settings.robot),
            "frames": {"t": ts, "q": qs, "fk": convert.json_safe(fk_states(robot, qs)),
                       "check": check},
            "note": f"{source or 'a request'}, planned in-process by citrus-planner plan"
                    f" --view on {stamp}. Nothing here is fetched.",
        },
    }
    return page_html(config, inline=True)


def write_view(request: dict, response: dict, out: Path, *, source: str = "") -> Path:
    """Write ``view_document`` to ``out``; returns the path written."""
    out = Path(out)
    out.write_text(view_document(request, response, source=source), encoding="utf-8")
    return out
