"""Connections the server must bound before any request reaches the app (issue 15, item 3):
slow headers and bodies (slowloris), connections that never send anything, more connections
than the service allows, malformed request lines. Raw sockets against the session's real
server (`citrus-planner serve`, CITRUS_REQUEST_READ_TIMEOUT_S=2, CITRUS_MAX_CONNECTIONS=160).

Each of these was open before: a slowloris connection was held for ever (uvicorn has no
header timeout), so were idle ones, and nothing bounded how many there were.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from urllib.parse import urlsplit

import httpx
import pytest

from tests.reliability.conftest import AUTH, SERVER_ENV

# alone on the machine (`make test`'s second run): the read timeouts are asserted to the second
pytestmark = pytest.mark.serial

READ_TIMEOUT_S = float(SERVER_ENV["CITRUS_REQUEST_READ_TIMEOUT_S"])
MAX_CONNECTIONS = int(SERVER_ENV["CITRUS_MAX_CONNECTIONS"])
GIVE_UP_S = READ_TIMEOUT_S + 6.0
"""How long a test waits for the server to act before calling it held for ever."""


def _connect(server) -> socket.socket:
    url = urlsplit(server.url)
    sock = socket.create_connection((url.hostname, url.port), timeout=GIVE_UP_S)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def _read_all(sock: socket.socket, timeout_s: float) -> bytes:
    """Everything the server sends until it closes (or ``timeout_s``)."""
    sock.settimeout(timeout_s)
    data = b""
    try:
        while chunk := sock.recv(65536):
            data += chunk
    except (socket.timeout, ConnectionResetError):
        pass
    return data


def _error(raw: bytes) -> tuple[int, dict, dict]:
    head, _, body = raw.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {k.strip().lower(): v.strip() for k, _, v in
               (line.partition(":") for line in lines[1:])}
    return int(lines[0].split()[1]), headers, json.loads(body)


def _trickle(sock: socket.socket, data: bytes, every_s: float, stop: threading.Event) -> None:
    for byte in data:
        if stop.is_set():
            return
        try:
            sock.send(bytes([byte]))
        except OSError:
            return
        time.sleep(every_s)


def test_headers_sent_byte_by_byte_get_a_408_within_the_read_timeout(server, paper):
    """Slowloris: a request line and headers that never end, a byte every 50 ms. Within the
    read timeout the server answers the JSON 408 and closes; meanwhile it serves others."""
    sock = _connect(server)
    endless = b"POST /plan HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"a" * 10_000
    stop = threading.Event()
    sender = threading.Thread(target=_trickle, args=(sock, endless, 0.05, stop), daemon=True)
    t0 = time.monotonic()
    sender.start()
    try:
        served = httpx.post(f"{server.url}/plan", json=paper, headers=AUTH, timeout=30)
        assert served.status_code == 200  # the slow client holds no worker and no slot
        raw = _read_all(sock, GIVE_UP_S)
        took = time.monotonic() - t0
    finally:
        stop.set()
        sender.join(5)
        sock.close()
    assert raw, f"the connection was still held after {GIVE_UP_S} s: no header timeout"
    print(f"\nslowloris: 408 after {took:.2f} s (read timeout {READ_TIMEOUT_S:g} s)")
    status, headers, body = _error(raw)
    assert (status, body["reason"]) == (408, "request_timeout")
    assert headers["content-type"] == "application/json" and headers["connection"] == "close"
    assert "headers" in body["detail"][0]["msg"]
    assert READ_TIMEOUT_S - 0.2 <= took <= READ_TIMEOUT_S + 1.5, took


def test_a_body_sent_byte_by_byte_gets_a_408_too(server):
    sock = _connect(server)
    body = b'{"start": [0, 0, 0, 0, 0, 0], "goal": [0, 0, 0, 0, 0, 0]}' + b" " * 4000
    head = (f"POST /plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            f"Authorization: {AUTH['Authorization']}\r\nContent-Length: {len(body)}\r\n\r\n")
    sock.sendall(head.encode())
    stop = threading.Event()
    sender = threading.Thread(target=_trickle, args=(sock, body, 0.05, stop), daemon=True)
    sender.start()
    try:
        raw = _read_all(sock, GIVE_UP_S)
    finally:
        stop.set()
        sender.join(5)
        sock.close()
    assert raw, "a trickled body held its connection for ever"
    status, _, error = _error(raw)
    assert (status, error["reason"]) == (408, "request_timeout")
    assert "body" in error["detail"][0]["msg"]


def test_a_connection_that_sends_nothing_is_closed(server):
    sock = _connect(server)
    t0 = time.monotonic()
    try:
        raw = _read_all(sock, GIVE_UP_S)
        took = time.monotonic() - t0
    finally:
        sock.close()
    assert raw == b"" and took < READ_TIMEOUT_S + 1.5, f"held {took:.1f} s"


def test_connections_past_the_cap_are_refused_with_json_and_the_service_recovers(server, paper):
    """Idle connections cannot exhaust the descriptors: past CITRUS_MAX_CONNECTIONS each new
    one is answered 503 too_many_connections and closed at once."""
    opened: list[socket.socket] = []
    try:
        for _ in range(MAX_CONNECTIONS + 20):
            opened.append(_connect(server))
        refused = []
        for sock in opened[-20:]:
            raw = _read_all(sock, 1.0)
            if raw:
                refused.append(_error(raw))
        assert len(refused) >= 15, f"only {len(refused)} of 20 over the cap were refused"
        for status, headers, body in refused:
            assert (status, body["reason"]) == (503, "too_many_connections")
            assert headers["retry-after"] == "1" and headers["connection"] == "close"
    finally:
        for sock in opened:
            sock.close()
    time.sleep(0.2)
    assert httpx.post(f"{server.url}/plan", json=paper, headers=AUTH, timeout=30).status_code == 200


def test_a_malformed_request_line_gets_the_json_400(server):
    sock = _connect(server)
    try:
        sock.sendall(b"NOT AN HTTP REQUEST\r\n\r\n")
        raw = _read_all(sock, 5.0)
    finally:
        sock.close()
    status, headers, body = _error(raw)
    assert (status, body["reason"]) == (400, "invalid_request")
    assert headers["content-type"] == "application/json"


def test_head_health_answers_like_get(server):
    head = httpx.head(f"{server.url}/health", timeout=10)
    assert head.status_code == httpx.get(f"{server.url}/health", timeout=10).status_code == 200
    assert head.content == b""
