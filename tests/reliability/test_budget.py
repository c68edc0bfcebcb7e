"""A budget that covers the work (issue 15, item 2): the heaviest valid scene the schema admits
(2000 spheres of 2-5 cm within 0.8 m of the base, seeded, clear of the arm at the start and
the goal) answers within its budget plus the margin, with no worker killed, whether the field
reaches, the search runs out of time, or IK eats the budget first; a cycle stops at its total
budget. Over HTTP against the session's real server (300 ms default budget, 500 ms cap, 2 s
margin). Before: the coal checker of such a scene took 3.2 s to build outside the budget, and
every such request was a 504 that killed its worker.
"""

from __future__ import annotations

import copy
import threading
import time

import httpx
import numpy as np
import pytest

from app.models.examples import CYCLE_EXAMPLE
from tests.reliability.conftest import AUTH, SERVER_ENV
from tests.reliability.scenes import START, dense_request, dense_spheres, line

# alone on the machine (`make test`'s second run): a plan's answer must come within its budget
# plus a margin
pytestmark = pytest.mark.serial

BUDGET_S = float(SERVER_ENV["CITRUS_MAX_TIME_BUDGET_MS"]) / 1000.0
MARGIN_S = float(SERVER_ENV["CITRUS_TIMEOUT_MARGIN_MS"]) / 1000.0


@pytest.fixture(scope="module")
def dense() -> dict[str, dict]:
    """The three dense requests (generated once: ~2 s)."""
    from app.core.collision.scene import Scene
    from app.core.fruit import Fruit
    from app.core.model.robot import load_robot
    from app.core.motion.pipeline import plan_motion

    start = [0.0, -1.5708, 1.5708, 0.0, 0.0, 0.0]
    fruit = (0.5, 0.02, 0.4)
    ap = plan_motion(load_robot(), Scene.empty(), start, fruit=Fruit(fruit)).approach
    clear = line(start, ap.q_pregrasp, 64) + line(ap.q_pregrasp, ap.q_grasp, 16)
    budget = {"time_budget_ms": BUDGET_S * 1000.0}
    return {
        "open": dense_request(2000, **budget),
        "closed": dense_request(2000, open_line=False, **budget),
        "fruit": {"start": start, "fruit": {"position": list(fruit)},
                  "scene": {"spheres": dense_spheres(2000, clear_of=clear)},
                  "planner": budget},
    }


def _restarts(server) -> int:
    return httpx.get(f"{server.url}/health", timeout=10).json()["worker_restarts"]


@pytest.mark.parametrize("kind", ["open", "closed", "fruit"])
def test_a_2000_sphere_scene_answers_within_budget_and_margin(server, dense, kind):
    before = _restarts(server)
    t0 = time.monotonic()
    response = httpx.post(f"{server.url}/plan", json=dense[kind], headers=AUTH, timeout=60)
    took = time.monotonic() - t0
    assert response.status_code == 200, response.text[:500]
    body = response.json()
    worker_s = body["metrics"]["worker_time_ms"] / 1000.0
    print(f"\n2000 spheres, {kind}: {body['status']}/{body['reason']} in {took * 1e3:.0f} ms "
          f"(worker {worker_s * 1e3:.0f} ms, planning {body['metrics']['planning_time_ms']:.0f} ms,"
          f" budget {BUDGET_S * 1e3:.0f} ms)")
    assert took < BUDGET_S + MARGIN_S
    assert _restarts(server) == before, "a worker was killed"
    if kind == "open":
        assert body["status"] == "reached"
    elif kind == "closed":
        assert (body["status"], body["reason"]) == ("not_reached", "time_budget")
        assert body["metrics"]["planning_time_ms"] <= BUDGET_S * 1e3 * 1.1
    if body["status"] == "not_reached":
        assert body["reason"] == "time_budget"


def test_two_clients_looping_on_dense_scenes_leave_the_others_served(server, dense, paper):
    """Issue 15: two clients looping on the 2000-sphere scene cut everyone's throughput from
    14/s to 0.2/s (each of their requests held a worker for the whole hard timeout)."""
    stop = threading.Event()
    statuses: list[int] = []

    def loop(kind: str) -> None:
        with httpx.Client(headers=AUTH, timeout=60) as client:
            while not stop.is_set():
                statuses.append(client.post(f"{server.url}/plan", json=dense[kind]).status_code)

    looping = [threading.Thread(target=loop, args=(k,), daemon=True) for k in ("open", "closed")]
    for t in looping:
        t.start()
    served = 0
    t0 = time.monotonic()
    with httpx.Client(headers=AUTH, timeout=60) as client:
        while time.monotonic() - t0 < 4.0:
            response = client.post(f"{server.url}/plan", json=paper)
            served += response.status_code == 200
            if response.status_code == 503:
                time.sleep(0.05)
    rate = served / (time.monotonic() - t0)
    stop.set()
    for t in looping:
        t.join(30)
    print(f"\npaper plans beside two dense loops: {rate:.1f}/s; dense answers {sorted(set(statuses))}")
    assert set(statuses) <= {200, 503}, statuses  # never 504
    assert rate > 1.0


def test_a_cycle_stops_at_its_total_budget(server):
    """The fruits whose turn comes after the cycle's total budget are skipped with
    time_budget, at once; the answer is a 200 within the budget and the extra."""
    body = copy.deepcopy(CYCLE_EXAMPLE)
    body["total_time_budget_ms"] = 1.0
    t0 = time.monotonic()
    response = httpx.post(f"{server.url}/plan/cycle", json=body, headers=AUTH, timeout=60)
    took = time.monotonic() - t0
    assert response.status_code == 200, response.text
    out = response.json()
    assert out["picked"] == [] and len(out["skipped"]) == len(body["fruits"])
    assert {f["reason"] for f in out["fruits"]} == {"time_budget"}
    assert took < 1.0 + MARGIN_S


def test_twenty_copies_of_one_fruit_are_one_pick(server):
    body = copy.deepcopy(CYCLE_EXAMPLE)
    body["fruits"] = [copy.deepcopy(body["fruits"][0]) for _ in range(20)]
    response = httpx.post(f"{server.url}/plan/cycle", json=body, headers=AUTH, timeout=120)
    assert response.status_code == 200, response.text
    out = response.json()
    assert out["picked"] == [0] and out["skipped"] == list(range(1, 20))
    assert {f["reason"] for f in out["fruits"][1:]} == {"duplicate_fruit"}
    assert np.allclose(out["fruits"][5]["start"], out["fruits"][1]["start"])
