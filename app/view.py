"""``citrus-planner plan FILE --view OUT.html``: the viewer as one self-contained HTML file.

The file holds the page of ``GET /viewer`` with its styles, its modules and three.js inlined,
and the request, the response, the forward kinematics of the motion's samples and their
clearance states embedded: it opens by double-click, offline, and fetches nothing.

The samples are the page's own (``static/viewer/motion.js``: the timeline of motions, the
quintic between trajectory points, 30 Hz and at most 2000 samples, the runs of samples with a
fruit held); ``timeline``, ``configuration_at``, ``sample_times`` and ``held_runs`` restate
them here so the kinematics can be computed before the page exists (``tests/viewer`` check
that both agree). The kinematics and the clearances are computed in this process by the code
the service's workers run for ``POST /v1/fk`` and ``POST /v1/check``
(``app.api.inspect_worker``).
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


def _fruit_radius(f: dict | None) -> float:
    from app.core.defaults import DEFAULT_FRUIT_RADIUS

    r = (f or {}).get("radius")
    return DEFAULT_FRUIT_RADIUS if r is None else float(r)


def timeline(request: dict, response: dict) -> dict:
    """The motions of an answer in order, as ``motion.js`` ``timeline`` lays them out:
    ``{"start", "motions": [{"kind", "traj", "t0", "t1", "offset"}], "held": [(from, until,
    radius)], "duration"}``; ``held``: when the gripper holds a fruit (``until`` None: to the
    end)."""
    motions: list[dict] = []
    held: list[list] = []
    clock = [0.0]

    def add(kind: str, traj: Any) -> bool:
        if not traj or not isinstance(traj.get("points"), list) or not traj["points"]:
            return False
        t0, t1 = traj["points"][0]["time_from_start"], traj["points"][-1]["time_from_start"]
        motions.append({"kind": kind, "traj": traj, "t0": clock[0], "t1": clock[0] + (t1 - t0),
                        "offset": t0})
        clock[0] += t1 - t0
        return True

    if not isinstance(request.get("fruits"), list):
        if add("picking", response.get("trajectory")) and response.get("retreat"):
            held.append([clock[0], None, _fruit_radius(request.get("fruit"))])
            add("retreat", response["retreat"])
    else:
        radii = [_fruit_radius(f) for f in request["fruits"]]
        for f in response.get("fruits") or []:
            for step in f.get("steps") or []:
                if step.get("type") != "gripper":
                    add(step.get("kind"), step.get("trajectory"))
                elif step.get("action") == "close":
                    held.append([clock[0], None, radii[f["index"]]])
                elif step.get("action") == "open" and held and held[-1][1] is None:
                    held[-1][1] = clock[0]
    return {"start": response.get("start") or request.get("start"), "motions": motions,
            "held": [tuple(h) for h in held], "duration": clock[0]}


def held_runs(tl: dict, times: list[float]) -> list[tuple[int, int, float | None]]:
    """``motion.js`` ``heldRuns``: ``(from, to, held fruit radius or None)`` of the runs of
    consecutive samples that hold the same fruit (or none)."""
    runs: list[list] = []
    for i, t in enumerate(times):
        held = next((k for k, (a, b, _r) in enumerate(tl["held"])
                     if t >= a and (b is None or t < b)), None)
        if runs and runs[-1][3] == held:
            runs[-1][1] = i + 1
        else:
            runs.append([i, i + 1, None if held is None else tl["held"][held][2], held])
    return [(a, b, r) for a, b, r, _ in runs]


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


# -- the kinematics and the clearances, in this process -----------------------------------------


def _job(kind: str, body: dict):
    """The job ``POST /v1/<kind>`` would hand a worker for ``body``."""
    from app.api import inspect_jobs
    from app.api.settings import get_settings
    from app.models.inspect import CheckRequest, FKRequest

    model = {"fk": FKRequest, "check": CheckRequest}[kind]
    request = model.model_validate_json(json.dumps(body))
    return getattr(inspect_jobs, f"{kind}_job_from_request")(request, get_settings())


def forward_kinematics(qs: list[list[float]]) -> dict:
    """``POST /v1/fk``'s answer for the configurations ``qs``, computed here by the worker's
    code (``app.api.inspect_worker.fk_job``), in batches of the route's most."""
    from app.api.inspect_worker import fk_job
    from app.models.inspect import MAX_CONFIGURATIONS

    out: dict = {}
    for i in range(0, len(qs), MAX_CONFIGURATIONS):
        part = fk_job(_job("fk", {"configurations": qs[i:i + MAX_CONFIGURATIONS]}))
        out = part if not out else {**out, "poses": out["poses"] + part["poses"]}
    return out


def clearances(request: dict, qs: list[list[float]], runs, margin: float) -> dict:
    """What the page asks ``POST /v1/check`` (one path per run of ``held_runs``, the held
    fruit's radius with it), computed here by the worker's code
    (``app.api.inspect_worker.check_job``): ``{valid, min_clearance_m, message, states}``
    with one state per configuration."""
    from app.api.inspect_worker import check_job

    states: list[dict] = []
    summary = {"valid": True, "min_clearance_m": None, "message": None}
    for start, stop, radius in runs:
        part = qs[start:stop]
        body = {"path": part if len(part) > 1 else part * 2,
                "scene": request.get("scene") or {}, "safety_margin": margin}
        if request.get("environment") is not None:
            body["environment"] = request["environment"]
        if radius is not None:
            body["held_fruit_radius"] = radius
        answer = check_job(_job("check", body))
        states += answer["states"][:len(part)]
        if not answer["valid"] and summary["valid"]:
            summary["valid"], summary["message"] = False, answer["message"]
        m = answer["min_clearance_m"]
        if m is not None and (summary["min_clearance_m"] is None or m < summary["min_clearance_m"]):
            summary["min_clearance_m"] = m
    return {**summary, "states": states}


# -- the file ------------------------------------------------------------------------------------


def view_document(request: dict, response: dict, *, source: str = "") -> str:
    """The self-contained viewer of one planned request (``request``, ``response``: JSON)."""
    from app.api.settings import get_settings
    from app.api.viewer import page_html, robot_environment
    from app.core.defaults import SAFETY_MARGIN

    settings = get_settings()
    tl = timeline(request, response)
    ts = sample_times(tl["duration"])
    qs = [configuration_at(tl, t) for t in ts]
    runs = held_runs(tl, ts)
    margin = ((request.get("planner") or {}).get("safety_margin"))
    margin = SAFETY_MARGIN if margin is None else float(margin)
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
            "frames": {"t": ts, "q": qs, "runs": runs, "fk": forward_kinematics(qs),
                       "check": clearances(request, qs, runs, margin)},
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
