"""Real servers on loopback for the reliability tests: `citrus-planner serve` in its own
process, or the app under uvicorn in a thread of the test process (so a test can swap the
job the workers run). Both bind 127.0.0.1 only and are stopped by the context managers."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import uvicorn

STARTUP_TIMEOUT_S = 120.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(url: str, timeout_s: float = STARTUP_TIMEOUT_S, alive=lambda: True) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        if not alive():
            raise RuntimeError("the server exited before it was ready")
        try:
            if httpx.get(f"{url}/health", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"/health not ready within {timeout_s} s")
        time.sleep(0.1)


def children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc/*/stat: works without CONFIG_PROC_CHILDREN)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2:].split()
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return sorted(found)


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return 0


def is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


@dataclass
class Server:
    proc: subprocess.Popen
    url: str
    log_path: Path

    def worker_pids(self) -> list[int]:
        return [p for p in children(self.proc.pid) if is_worker(p)]

    def rss(self) -> dict[str, int]:
        """RSS of the server process and of each of its children (workers, resource tracker)."""
        out = {"server": rss_bytes(self.proc.pid)}
        for pid in children(self.proc.pid):
            out[f"worker {pid}" if is_worker(pid) else f"child {pid}"] = rss_bytes(pid)
        return out

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def lines_for(self, request_id: str, timeout_s: float = 5.0, since: int = 0) -> list[dict]:
        """The access-log lines of ``request_id`` (from line ``since`` of the access log on),
        waiting for the first one (the service writes it just after the response is out)."""
        deadline = time.monotonic() + timeout_s

        def found() -> list[dict]:
            return [r for r in self.access_lines()[since:] if r["request_id"] == request_id]

        while not found() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.05)  # a second line, if there were one, would be right behind
        return found()

    def access_lines(self) -> list[dict]:
        """The JSON access-log lines the server wrote so far."""
        lines = []
        for line in self.log().splitlines():
            if line.startswith("{"):
                record = json.loads(line)
                if record.get("logger") == "citrus_planner.access":
                    lines.append(record)
        return lines


@contextmanager
def serve_process(log_path: Path, *, workers: int, queue_size: int,
                  env: dict[str, str] | None = None) -> Iterator[Server]:
    """`citrus-planner serve` on a free loopback port, its output in ``log_path`` (a file, not a
    pipe: a pipe nobody reads fills up and blocks the server)."""
    port = free_port()
    exe = Path(sys.executable).with_name("citrus-planner")
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("CITRUS_")}
    full_env.update(env or {})
    with open(log_path, "w") as out:
        proc = subprocess.Popen(
            [str(exe), "serve", "--host", "127.0.0.1", "--port", str(port),
             "--workers", str(workers), "--queue-size", str(queue_size)],
            env=full_env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        )
    server = Server(proc, f"http://127.0.0.1:{port}", log_path)
    try:
        try:
            wait_healthy(server.url, alive=lambda: proc.poll() is None)
        except RuntimeError as exc:
            raise RuntimeError(f"{exc}:\n{server.log()[-4000:]}") from None
        yield server
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)


@contextmanager
def serve_in_thread(app, settings=None) -> Iterator[str]:
    """``app`` under uvicorn in a thread of this process (its lifespan starts the pool); yields
    the base URL. The socket is bound here, so there is no port race. ``settings``: serve with
    the connection handling ``citrus-planner serve`` uses (``app.api.server``)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    options = {"timeout_graceful_shutdown": 5}
    if settings is not None:
        from app.api.server import uvicorn_options

        options.update(uvicorn_options(settings))
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on",
                            **options)
    server = uvicorn.Server(config)
    errors: list[BaseException] = []

    def run() -> None:
        try:
            server.run(sockets=[sock])
        except BaseException as exc:  # surfaced by the fixture below
            errors.append(exc)

    thread = threading.Thread(target=run, name="uvicorn-under-test", daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, alive=lambda: thread.is_alive())
        yield url
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()
        if errors:
            raise errors[0]


class RawConnection:
    """A minimal HTTP/1.1 keep-alive client on one loopback connection, for floods: requests
    are pre-serialised bytes and responses are kept raw, so the client spends as little of
    the shared CPU as possible (httpx costs about a millisecond a request in Python)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.reader = self.writer = None

    async def _connect(self) -> None:
        import asyncio

        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)

    async def request(self, raw: bytes) -> tuple[int, dict[str, str], bytes]:
        if self.writer is None:
            await self._connect()
        self.writer.write(raw)
        await self.writer.drain()
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        headers = {}
        for line in lines[1:]:
            if ":" in line:
                name, _, value = line.partition(":")
                headers[name.strip().lower()] = value.strip()
        body = await self.reader.readexactly(int(headers.get("content-length", "0")))
        if headers.get("connection", "").lower() == "close":
            await self.close()
        return status, headers, body

    async def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            try:
                await self.writer.wait_closed()
            except OSError:
                pass
            self.reader = self.writer = None


def raw_post(path: str, body: bytes, host: str, headers: dict[str, str] | None = None) -> bytes:
    """The bytes of ``POST path`` with a JSON body (keep-alive)."""
    lines = [f"POST {path} HTTP/1.1", f"Host: {host}", "Content-Type: application/json",
             f"Content-Length: {len(body)}"]
    lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body
