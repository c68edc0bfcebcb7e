"""Benchmark of the viewer's frame rate (issue 17: >= 15 fps at 960x540 in headless Chromium's
software renderer).

Run from the repository root (about half a minute; needs Debian's chromium and Playwright,
both part of `make setup` and `.ci/run`):

    .venv/bin/python bench/bench_viewer.py [--seconds 5] [--size 960x540]

Two cases, each planned in-process and written as `citrus-planner plan --view` writes it (the
same page `GET /viewer` serves, with its frames embedded):

- a 500-primitive scene (`app.core.scenarios.large_canopy(seed=0, 500)`: 450 foliage spheres,
  50 branches) and the plan through it;
- the three-fruit cycle of `examples/citrus_tree_cycle.json`: nine planned motions (picking,
  releasing, initialization per fruit) plus each fruit's approach and retreat.

Each is opened in headless Chromium (`--disable-gpu`: WebGL on SwiftShader, the CPU), the
canvas sized to `--size`, and played in real time (from the start again whenever it ends);
after one second of warm-up the page's own frame counter (`window.__viewer.counter`, one
count per rendered frame) is read over `--seconds`. Printed: frames per second, the mean time
between frames, the canvas' pixels, draw calls and triangles per frame. Nothing is asserted;
the target stands beside each figure with `met` or `MISSED`.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_core import git_commit, load  # noqa: E402

TARGET_FPS = 15.0
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

MEASURE = """async ([seconds]) => {
  const v = window.__viewer;
  const loop = setInterval(() => { if (!v.state.playing) { v.seek(0); v.play(); } }, 50);
  v.seek(0); v.play();
  await new Promise((r) => setTimeout(r, 1000));
  const r0 = v.counter.renders, c0 = performance.now();
  await new Promise((r) => setTimeout(r, seconds * 1000));
  const r1 = v.counter.renders, c1 = performance.now();
  clearInterval(loop); v.pause();
  const info = v.view.renderer.info.render;
  const canvas = v.view.renderer.domElement;
  return {frames: r1 - r0, seconds: (c1 - c0) / 1000, width: canvas.width, height: canvas.height,
          calls: info.calls, triangles: info.triangles, duration: v.state.tl.duration,
          motions: v.state.tl.motions.length,
          primitives: ['spheres', 'segments', 'boxes'].reduce((n, k) =>
            n + ((v.state.request.scene || {})[k] || []).length, 0)};
}"""


def large_scene_case() -> tuple[dict, dict]:
    from app.cli import plan_in_process
    from app.core.scenarios import large_canopy

    case = large_canopy(0, 500)
    request = {
        "start": case.start.tolist(), "goal": case.goal.tolist(),
        "scene": {"spheres": [{"center": s[:3].tolist(), "radius": float(s[3])}
                              for s in case.scene.spheres()],
                  "segments": [{"start": s[:3].tolist(), "end": s[3:6].tolist(), "radius": float(s[6])}
                               for s in case.scene.segments()]},
        "planner": {"time_budget_ms": 3000},
    }
    return request, plan_in_process(request)


def cycle_case() -> tuple[dict, dict]:
    from app.cli import plan_in_process

    request = json.loads((ROOT / "examples" / "citrus_tree_cycle.json").read_text())
    return request, plan_in_process(request)


def measure(context, html: Path, size: tuple[int, int], seconds: float) -> dict:
    page = context.new_page()
    try:
        page.goto(html.as_uri())
        page.wait_for_function("() => window.__viewer && window.__viewer.state.ready", timeout=60_000)
        page.evaluate("""([w, h]) => { const s = document.getElementById('stage');
            s.style.flex = 'none'; s.style.width = w + 'px'; s.style.height = h + 'px'; }""", list(size))
        page.wait_for_timeout(300)  # the resize observer, then a frame
        return page.evaluate(MEASURE, [seconds])
    finally:
        page.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--size", default="960x540")
    parser.add_argument("--case", choices=("scene", "cycle"), default=None,
                        help="only this case (default: both)")
    args = parser.parse_args()
    size = tuple(int(x) for x in args.size.lower().split("x"))

    from playwright.sync_api import sync_playwright

    from app.view import view_document

    out = Path(tempfile.mkdtemp(prefix="bench-viewer-"))
    cases = {}
    for name, make in (("500-primitive scene", large_scene_case), ("three-fruit cycle", cycle_case)):
        if args.case and not name.endswith(args.case):
            continue
        request, response = make()
        path = out / f"{name.split()[0]}.html"
        path.write_text(view_document(request, response, source=name), encoding="utf-8")
        cases[name] = path

    print(f"bench_viewer: commit {git_commit()}, {platform.node()}, {load()}, "
          f"canvas {size[0]}x{size[1]}, {args.seconds:g} s per case, headless chromium"
          " (--disable-gpu: software WebGL)")
    with sync_playwright() as p:
        profile = tempfile.mkdtemp(prefix="bench-viewer-chromium-")
        context = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, args=ARGS, headless=True,
            viewport={"width": size[0] + 360, "height": size[1] + 120})
        renderer = context.new_page()
        renderer.set_content("<canvas id=c></canvas>")
        gl = renderer.evaluate("""() => { const g = document.getElementById('c').getContext('webgl2');
            const e = g && g.getExtension('WEBGL_debug_renderer_info');
            return g ? (e ? g.getParameter(e.UNMASKED_RENDERER_WEBGL) : 'webgl2') : 'none'; }""")
        renderer.close()
        print(f"  WebGL renderer: {gl}")
        try:
            for name, path in cases.items():
                r = measure(context, path, size, args.seconds)
                fps = r["frames"] / r["seconds"]
                verdict = "met" if fps >= TARGET_FPS else "MISSED"
                print(f"  {name:22s} {r['primitives']:4d} primitives, {r['motions']:2d} motions"
                      f" ({r['duration']:.1f} s): {fps:5.1f} fps ({1000 / max(fps, 1e-9):5.1f} ms"
                      f" a frame) at {r['width']}x{r['height']}, {r['calls']} draw calls,"
                      f" {r['triangles']} triangles; target >= {TARGET_FPS:g} fps: {verdict}")
        finally:
            context.close()


if __name__ == "__main__":
    main()
