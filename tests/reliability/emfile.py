"""Real descriptor exhaustion against `citrus-planner serve` (issue 15, item 3): the figures of
docs/reliability.md, "A pool that heals". A script, not a test (it takes a minute or two):

    python -m tests.reliability.emfile [REPO [NOFILE [MAX_CONNECTIONS [HOLD]]]]
    python -m tests.reliability.emfile . 200 1000 300     # the default: no cap in effect
    python -m tests.reliability.emfile . 200 120 300      # the cap below the descriptor limit

It starts the server of REPO (put first on PYTHONPATH, so an older tree can be measured with
this venv) under ``ulimit -n NOFILE`` with ``CITRUS_MAX_CONNECTIONS``, opens HOLD idle
connections, SIGKILLs a worker while they are open, closes them, and prints /health over
time, how many connections were refused, and how many lines the server logged.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx


def main(argv: list[str]) -> None:
    args = argv + [".", "200", "1000", "300"][len(argv):]
    repo, nofile, cap, hold = str(Path(args[0]).resolve()), int(args[1]), int(args[2]), int(args[3])
    sys.path.insert(0, repo)
    from tests.reliability.live import children, free_port, is_worker, wait_healthy

    port = free_port()
    log = Path(tempfile.gettempdir()) / f"citrus-emfile-{nofile}-{cap}.log"
    env = {k: v for k, v in os.environ.items() if not k.startswith("CITRUS_")}
    env.update({"CITRUS_MAX_CONNECTIONS": str(cap), "CITRUS_REQUEST_READ_TIMEOUT_S": "120",
                "PYTHONPATH": repo})
    exe = str(Path(sys.executable).with_name("citrus-planner"))
    with open(log, "w") as out:
        proc = subprocess.Popen(
            ["bash", "-c", f"ulimit -n {nofile}; exec {exe} serve --port {port} --workers 2"],
            env=env, stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    fds = lambda: len(os.listdir(f"/proc/{proc.pid}/fd"))  # noqa: E731
    try:
        wait_healthy(url, 300, alive=lambda: proc.poll() is None)
        print(f"ready; server descriptors {fds()}")
        held, failed = [], 0
        for _ in range(hold):
            sock = socket.socket()
            sock.settimeout(2)
            try:
                sock.connect(("127.0.0.1", port))
                held.append(sock)
            except OSError:
                failed += 1
                sock.close()
        time.sleep(1.0)
        refused = 0
        for sock in held:
            sock.setblocking(False)
            try:
                refused += sock.recv(4096).startswith(b"HTTP/1.1 503")
            except OSError:
                pass
        print(f"opened {len(held)} connections ({failed} failed), {refused} answered 503 "
              f"too_many_connections; server descriptors {fds()}")

        def health() -> str:
            try:
                return httpx.get(f"{url}/health", timeout=2).json()["status"]
            except Exception as exc:  # refused, reset, or the 503 of the connection cap
                return type(exc).__name__

        victim = [p for p in children(proc.pid) if is_worker(p)][0]
        os.kill(victim, signal.SIGKILL)
        t_kill = time.monotonic()
        seen = []
        for _ in range(8):
            seen.append((round(time.monotonic() - t_kill, 1), health()))
            time.sleep(0.5)
        print("after the kill, connections held:", seen)
        for sock in held:
            sock.close()
        t_free = time.monotonic()
        status = health()
        while status != "ok" and time.monotonic() - t_free < 90:
            time.sleep(0.2)
            status = health()
        print(f"connections closed; /health {status} {time.monotonic() - t_free:.1f} s later")
        paper = json.loads(Path(repo, "examples/paper_table6.json").read_text())
        answer = httpx.post(f"{url}/plan", json=paper, timeout=30)
        print("a plan:", answer.status_code, answer.json().get("status"))
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
    text = log.read_text(errors="replace")
    print(f"log {log}: {len(text.splitlines())} lines, {len(text)} bytes; respawn_failed "
          f"{text.count('respawn_failed')}, 'refused a connection' "
          f"{text.count('refused a connection')}, tracebacks {text.count('Traceback')}")


if __name__ == "__main__":
    main(sys.argv[1:])
