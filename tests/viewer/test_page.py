"""The viewer in a real browser (headless Chromium, its software WebGL) against a real service,
and the self-contained file of ``citrus-planner plan --view``.

Every page is watched (``conftest.watched``): a console error, an uncaught exception or a
request to another host fails the test.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from PIL import Image

from tests.viewer.conftest import API_KEY, save_shot

ROOT = Path(__file__).resolve().parents[2]
BACKGROUND = (0xF3, 0xF5, 0xF7)


# -- pictures -----------------------------------------------------------------------------------


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def drawn_fraction(png: bytes) -> float:
    """The fraction of pixels that are not the scene's background colour."""
    img = _pixels(png)
    return float(np.mean(np.abs(img - np.array(BACKGROUND)).sum(axis=2) > 24))


def changed_fraction(a: bytes, b: bytes) -> float:
    """The fraction of pixels that differ between two pictures of the same size."""
    ia, ib = _pixels(a), _pixels(b)
    assert ia.shape == ib.shape
    return float(np.mean(np.abs(ia - ib).sum(axis=2) > 24))


def canvas(page) -> bytes:
    """The 3-D view as the user sees it, once the page has drawn its latest change."""
    page.wait_for_function("() => !window.__viewer.view.dirty", timeout=10_000)
    return page.locator("#view").screenshot()


# -- driving the page ---------------------------------------------------------------------------


def open_viewer(watched, service: str):
    w = watched({urlparse(service).netloc})
    w.page.goto(f"{service}/viewer")
    w.page.wait_for_function("() => window.__viewer && window.__viewer.state.ready", timeout=20_000)
    return w


def choose(page, example: str) -> None:
    page.select_option("#example", example)
    page.wait_for_function("() => document.getElementById('status').textContent.startsWith('Ready')",
                           timeout=20_000)


def plan(page) -> str:
    page.click("#plan")
    page.wait_for_function("() => !window.__viewer.state.busy && (window.__viewer.state.frames"
                           " || window.__viewer.state.error)", timeout=60_000)
    assert page.evaluate("window.__viewer.state.error") is None, page.inner_text("#status")
    return page.inner_text("#status")


def scrub(page, t: float) -> None:
    page.fill("#scrub", str(t))  # the user's scrubber: sets it and fires its input event


def arm(page) -> dict:
    """Where the page drew each link (mesh positions, m)."""
    return page.evaluate("""() => Object.fromEntries([...window.__viewer.view.links].map(
        ([name, l]) => [name, l.mesh.position.toArray()]))""")


def assert_not_stored(page) -> None:
    stored = page.evaluate("""() => ({local: localStorage.length, session: sessionStorage.length,
        cookie: document.cookie, url: location.href, html: document.documentElement.outerHTML})""")
    assert stored["local"] == 0 and stored["session"] == 0 and stored["cookie"] == ""
    assert API_KEY not in stored["url"] and API_KEY not in stored["html"]


# -- the served page ----------------------------------------------------------------------------


def test_a_plan_posted_from_the_page_comes_back_and_plays(watched, service, shots):
    w = open_viewer(watched, service)
    page = w.page
    page.fill("#api-key", API_KEY)
    choose(page, "small_tree.json")
    before = canvas(page)
    assert drawn_fraction(before) > 0.05  # the scene, the surroundings and the arm at start
    status = plan(page)
    assert status.startswith("reached"), status
    state = page.evaluate("""() => { const s = window.__viewer.state;
        return {duration: s.tl.duration, frames: s.frames.t.length, checks: s.checks && s.checks.length,
                kinds: s.tl.motions.map(m => m.kind), scrubMax: Number(document.getElementById('scrub').max)}; }""")
    assert state["duration"] > 0.5 and state["scrubMax"] == pytest.approx(state["duration"])
    assert state["frames"] == state["checks"] >= 0.5 * 30  # 30 Hz, one check state per frame
    assert state["kinds"][0] == "picking" and "retreat" in state["kinds"]
    assert "mm" in page.inner_text("#clearance")  # clearances from /v1/check
    scrub(page, 0.3 * state["duration"])
    early, early_arm = canvas(page), arm(page)
    scrub(page, 0.95 * state["duration"])
    late, late_arm = canvas(page), arm(page)
    assert drawn_fraction(late) > 0.05
    assert changed_fraction(early, late) > 0.002, "the scrubber did not move the arm"
    assert early_arm["gripper"] != late_arm["gripper"]
    assert float(page.input_value("#scrub")) == pytest.approx(0.95 * state["duration"], abs=1e-3)
    joints = page.inner_text("#joints")
    assert "joint1" in joints and "°" in joints
    scrub(page, 0.55 * state["duration"])
    save_shot(shots, page.screenshot(), "viewer-plan.png")
    assert_not_stored(page)
    w.assert_clean()


def test_a_cycle_shows_its_motions_in_order_and_plays_in_real_time(watched, service, shots):
    w = open_viewer(watched, service)
    page = w.page
    page.fill("#api-key", API_KEY)
    choose(page, "citrus_tree_cycle.json")
    status = plan(page)
    assert status.startswith("cycle:"), status
    kinds = page.evaluate("window.__viewer.state.tl.motions.map(m => m.kind)")
    assert kinds.count("picking") >= 2 and kinds.count("releasing") == kinds.count("picking")
    assert kinds[:1] == ["picking"] and kinds[-1] == "initialization"
    items = page.locator("#motions li").all_inner_texts()
    assert any("gripper close" in i for i in items) and any("gripper open" in i for i in items)
    assert len(items) == len(kinds) + page.evaluate("window.__viewer.state.tl.events.length")
    # real time: 1.5 s of the page's clock moves the motion on by as much
    page.click("#play")
    played = page.evaluate("""() => new Promise((done) => {
        const v = window.__viewer, t0 = v.state.t, c0 = performance.now();
        setTimeout(() => { const t1 = v.state.t, c1 = performance.now(); v.pause();
                           done({motion: t1 - t0, clock: (c1 - c0) / 1000}); }, 1500); })""")
    assert played["motion"] == pytest.approx(played["clock"], rel=0.15, abs=0.1), played
    assert page.inner_text("#play") == "Play"
    renders = page.evaluate("window.__viewer.counter.renders")
    assert renders > 10
    duration = page.evaluate("window.__viewer.state.tl.duration")
    release = page.evaluate("window.__viewer.state.tl.motions.find(m => m.kind === 'releasing').t1")
    scrub(page, release - 0.3)
    assert drawn_fraction(canvas(page)) > 0.05
    save_shot(shots, page.screenshot(), "viewer-cycle.png")
    # clicking a motion jumps to its start
    page.locator("#motions li[data-motion='1']").click()
    t = page.evaluate("window.__viewer.state.t")
    assert t == pytest.approx(page.evaluate("window.__viewer.state.tl.motions[1].t0"))
    assert 0 < t < duration
    w.assert_clean()


def test_without_the_key_the_page_asks_for_it_and_sends_nothing(watched, service):
    w = open_viewer(watched, service)
    page = w.page
    page.fill("#request", (ROOT / "examples" / "paper_table6.json").read_text())  # pasted
    page.click("#plan")
    page.wait_for_function("() => window.__viewer.state.error", timeout=10_000)
    assert "API key" in page.inner_text("#status")
    choose(page, "paper_table6.json")
    assert "API key" in page.inner_text("#status")
    page.click("#plan")
    page.wait_for_function("() => window.__viewer.state.error", timeout=10_000)
    assert "API key" in page.inner_text("#status")
    sent = [u for u in w.requests if urlparse(u).path.startswith(("/v1", "/plan"))]
    assert sent == []  # nothing the service would refuse with a 401
    assert drawn_fraction(canvas(page)) > 0.05  # the scene is drawn all the same
    w.assert_clean()


def test_the_page_keeps_working_when_check_answers_404(watched, service):
    w = open_viewer(watched, service)
    page = w.page
    check = page.evaluate("window.__viewer.config.routes.check")
    page.route(f"**{check}", lambda r: r.fulfill(
        status=404, content_type="application/json",
        body=json.dumps({"detail": [{"loc": ["path"], "msg": "Not Found", "type": "not_found",
                                     "reason": "not_found"}], "reason": "not_found"})))
    page.fill("#api-key", API_KEY)
    page.set_input_files("#upload", str(ROOT / "examples" / "paper_table6.json"))  # uploaded
    page.wait_for_function("() => document.getElementById('status').textContent.startsWith('Ready')",
                           timeout=20_000)
    assert json.loads(page.input_value("#request")) == \
        json.loads((ROOT / "examples" / "paper_table6.json").read_text())
    status = plan(page)
    assert "clearance unavailable" in status
    assert "clearance unavailable" in page.inner_text("#clearance")
    scrub(page, 0.5 * page.evaluate("window.__viewer.state.tl.duration"))
    assert drawn_fraction(canvas(page)) > 0.05
    # the browser itself logs the 404 it was given; the page adds no error of its own
    own = [e for e in w.errors if "status of 404" not in e]
    assert own == [] and len(w.errors) <= 2, w.errors
    w.errors.clear()
    w.assert_clean()


# -- the file of `citrus-planner plan --view` ---------------------------------------------------


@pytest.fixture(scope="module")
def view_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("view") / "small_tree.html"
    exe = Path(sys.executable).with_name("citrus-planner")
    done = subprocess.run([str(exe), "plan", str(ROOT / "examples" / "small_tree.json"),
                           "--view", str(out), "--compact"],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "reached"
    return out


def test_the_view_file_opens_offline_and_plays(watched, view_file, shots):
    w = watched(set())  # a file: no host at all
    page = w.page
    page.goto(view_file.as_uri())
    page.wait_for_function("() => window.__viewer && window.__viewer.state.ready", timeout=20_000)
    assert page.evaluate("window.__viewer.config.mode") == "file"
    assert page.inner_text("#status").startswith("reached")
    assert "mm" in page.inner_text("#clearance")
    duration = page.evaluate("window.__viewer.state.tl.duration")
    scrub(page, 0.2 * duration)
    early = canvas(page)
    assert drawn_fraction(early) > 0.05
    scrub(page, 0.9 * duration)
    late = canvas(page)
    assert changed_fraction(early, late) > 0.002
    save_shot(shots, page.screenshot(), "viewer-file.png")
    assert [u for u in w.requests if not u.startswith(("blob:", "data:", "file:"))] == []
    assert [u for u in w.requests if u.startswith("file:")] == [view_file.as_uri()]
    w.assert_clean()


def test_the_file_embeds_the_samples_the_page_would_take(watched, view_file):
    """app.view restates the page's timeline in Python: the page's own sampling of the
    embedded response gives the same times and, to rounding, the same configurations."""
    w = watched(set())
    page = w.page
    page.goto(view_file.as_uri())
    page.wait_for_function("() => window.__viewer && window.__viewer.state.ready", timeout=20_000)
    result = page.evaluate("""() => { const v = window.__viewer, M = v.motion, s = v.state;
        const f = JSON.parse(document.getElementById('viewer-config').textContent).data.frames;
        const ts = M.sampleTimes(s.tl.duration);
        let worst = 0;
        ts.forEach((t, i) => M.configurationAt(s.tl, t).q.forEach((x, j) =>
            { worst = Math.max(worst, Math.abs(x - f.q[i][j])); }));
        const runs = M.heldRuns(s.tl, ts).map(r => [r.from, r.to, r.radius]);
        return {same_times: JSON.stringify(ts) === JSON.stringify(f.t), worst, n: ts.length,
                same_runs: JSON.stringify(runs) === JSON.stringify(f.runs), runs,
                fk: f.fk.poses.length, check: f.check.states.length}; }""")
    assert result["same_times"] and result["worst"] < 1e-12, result
    assert result["same_runs"] and len(result["runs"]) == 2, result  # the retreat holds the fruit
    assert result["fk"] == result["check"] == result["n"]
    w.assert_clean()
