"""Who may call the service: the bearer key, the open routes, CORS, the robot a request
cannot choose, and refusals that happen before parsing reaches the planner."""

from __future__ import annotations

import warnings

import httpx
import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*httpx2")
    from fastapi.testclient import TestClient

from app.api import access
from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.core.model.robot import load_robot
from app.models import ErrorResponse
from tests.reliability.conftest import API_KEY, AUTH, SERVER_ENV


def refused_401(response: httpx.Response, invalid_token: bool) -> None:
    assert response.status_code == 401, response.text
    challenge = response.headers["WWW-Authenticate"]
    assert challenge.startswith("Bearer ")
    assert ('error="invalid_token"' in challenge) == invalid_token
    body = response.json()
    ErrorResponse.model_validate(body)
    assert body["reason"] == "unauthorized"
    assert API_KEY not in response.text


@pytest.mark.parametrize("headers, invalid_token", [
    ({}, False),
    ({"Authorization": "Bearer not-the-key-of-this-service"}, True),
    ({"Authorization": f"Bearer {API_KEY}x"}, True),
    ({"Authorization": f"Bearer {API_KEY[:-1]}"}, True),
    ({"Authorization": f"Basic {API_KEY}"}, True),
    ({"Authorization": API_KEY}, True),
    ({"Authorization": "Bearer"}, True),
    ({"X-API-Key": API_KEY}, False),
])
def test_plan_needs_the_bearer_key(server, paper, headers, invalid_token):
    refused_401(httpx.post(f"{server.url}/plan", json=paper, headers=headers), invalid_token)


def test_the_right_key_plans_and_the_scheme_is_case_insensitive(server, paper):
    for scheme in ("Bearer", "bearer", "BEARER"):
        response = httpx.post(f"{server.url}/plan", json=paper, timeout=30,
                              headers={"Authorization": f"{scheme} {API_KEY}"})
        assert response.status_code == 200 and response.json()["status"] == "reached"


def test_every_route_but_the_open_ones_is_protected(server):
    # every route is protected by default, one that does not exist yet too, and a stranger
    # cannot tell one that exists from one that does not
    for method, path in (("POST", "/plan/cycle"), ("POST", "/plan/next"), ("GET", "/plan"),
                         ("GET", "/nope"), ("DELETE", "/health/x"), ("OPTIONS", "/plan")):
        refused_401(httpx.request(method, f"{server.url}{path}"), invalid_token=False)
    assert httpx.post(f"{server.url}/plan/next", headers=AUTH).status_code == 404
    assert httpx.post(f"{server.url}/plan/cycle", headers=AUTH).status_code == 422  # no body
    for path in ("/health", "/docs", "/openapi.json"):
        assert httpx.get(f"{server.url}{path}").status_code == 200, path
    assert access.OPEN_PATHS == {"/health", "/docs", "/docs/oauth2-redirect", "/redoc",
                                 "/openapi.json"}


def test_refused_before_the_body_is_read(server):
    # a body far over the size limit, without the key: 401, not 413 (nothing was read)
    big = b"[" + b"0," * (int(SERVER_ENV["CITRUS_MAX_BODY_BYTES"])) + b"0]"
    response = httpx.post(f"{server.url}/plan", content=big,
                          headers={"Content-Type": "application/json"})
    refused_401(response, invalid_token=False)
    response = httpx.post(f"{server.url}/plan", content=big,
                          headers={"Content-Type": "application/json", **AUTH})
    assert response.status_code == 413 and response.json()["reason"] == "body_too_large"


def test_the_key_is_decided_by_compare_digest_on_fixed_length_digests(monkeypatch):
    """What the constant-time claim rests on (the timing itself is the standard library's
    promise; nothing here measures time): a token of any length becomes a SHA-256 digest of
    the key digest's length, so no comparison short-circuits on length, and
    ``hmac.compare_digest`` alone decides: replaced by one that always refuses, the right key
    is refused; by one that always accepts, a wrong key of another length is accepted."""
    auth = access.BearerAuth(app=None, api_key=API_KEY)

    def scope(token: str) -> dict:
        return {"type": "http", "headers": [(b"authorization", f"Bearer {token}".encode())]}

    for token in ("", "x", "y" * 5000, API_KEY):
        assert len(access._digest(token.encode())) == len(auth._key_digest) == 32
    assert auth._authorized(scope(API_KEY)) == (True, True)
    for token in (API_KEY[:-1], API_KEY + "x", API_KEY[0], API_KEY[::-1]):
        assert auth._authorized(scope(token)) == (False, True), token
    monkeypatch.setattr(access.hmac, "compare_digest", lambda a, b: False)
    assert auth._authorized(scope(API_KEY)) == (False, True)
    monkeypatch.setattr(access.hmac, "compare_digest", lambda a, b: True)
    assert auth._authorized(scope("y" * 5000)) == (True, True)


def test_openapi_declares_the_scheme_only_when_a_key_is_set(server):
    secured = httpx.get(f"{server.url}/openapi.json").json()
    assert secured["components"]["securitySchemes"][access.SCHEME_NAME]["scheme"] == "bearer"
    assert secured["paths"]["/plan"]["post"]["security"] == [{access.SCHEME_NAME: []}]
    assert "401" in secured["paths"]["/plan"]["post"]["responses"]
    assert "security" not in secured["paths"]["/health"]["get"]
    plain = create_app(ServiceSettings()).openapi()
    assert "securitySchemes" not in plain.get("components", {})
    assert "401" not in plain["paths"]["/plan"]["post"]["responses"]


def test_settings_refuse_weak_keys_without_echoing_them():
    with pytest.raises(ValueError) as refused:
        ServiceSettings(api_key="short-secret")
    assert "short-secret" not in str(refused.value)
    assert ServiceSettings(api_key="  ").api_key is None  # empty: authentication off
    assert "reliability" not in repr(ServiceSettings(api_key=API_KEY))


# -- CORS -----------------------------------------------------------------------------------


def _preflight(client, origin: str):
    return client.options("/plan", headers={
        "Origin": origin, "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization,content-type"})


def test_no_cors_unless_configured():
    client = TestClient(create_app(ServiceSettings()))
    response = client.get("/nope", headers={"Origin": "https://ui.example"})
    assert "access-control-allow-origin" not in response.headers
    assert _preflight(client, "https://ui.example").status_code == 405  # no CORS at all


def test_cors_for_the_configured_origins_only():
    settings = ServiceSettings(cors_origins="https://ui.example, http://127.0.0.1:5173",
                               api_key=API_KEY)
    assert settings.cors_origins == ["https://ui.example", "http://127.0.0.1:5173"]
    client = TestClient(create_app(settings))
    ok = _preflight(client, "https://ui.example")  # no key needed for a preflight
    assert ok.status_code == 200
    assert ok.headers["access-control-allow-origin"] == "https://ui.example"
    assert "authorization" in ok.headers["access-control-allow-headers"].lower()
    assert _preflight(client, "https://evil.example").status_code == 400
    simple = client.get("/nope", headers={"Origin": "https://ui.example", **AUTH})
    assert simple.headers["access-control-allow-origin"] == "https://ui.example"
    assert "x-request-id" in simple.headers["access-control-expose-headers"].lower()
    other = client.get("/nope", headers={"Origin": "https://evil.example", **AUTH})
    assert "access-control-allow-origin" not in other.headers
    with pytest.raises(ValueError):
        ServiceSettings(cors_origins="ui.example")  # not an origin


# -- robots and limits --------------------------------------------------------------------------


def test_a_request_cannot_choose_the_robot(server, paper):
    for field in ("robot", "urdf", "robot_path"):
        body = {**paper, field: "../../../etc/passwd"}
        response = httpx.post(f"{server.url}/plan", json=body, headers=AUTH)
        assert response.status_code == 422, response.text
        assert response.json()["detail"][0]["type"] == "extra_forbidden"
    schema = httpx.get(f"{server.url}/openapi.json").json()["components"]["schemas"]
    request_fields = {f for name in ("PlanRequest", "PlannerOptions", "SceneSpec", "Fruit")
                      for f in schema[name]["properties"]}
    assert not request_fields & {"robot", "urdf", "path", "robot_path", "file"}


def test_the_service_loads_only_shipped_robots():
    for name in ("../robots/ec63m", "/etc/passwd", "ec63m.urdf", "EC63M", "", "ec63m/../x"):
        with pytest.raises(ValueError):
            ServiceSettings(robot=name)
        with pytest.raises(ValueError):
            load_robot(name)
    assert ServiceSettings(robot="ec63m").robot == "ec63m"


def test_too_many_primitives_never_reach_a_worker(server, paper):
    far = {"center": [5.0, 5.0, 5.0], "radius": 0.01}
    paper["scene"]["spheres"] = [far] * 2001
    response = httpx.post(f"{server.url}/plan", json=paper, timeout=30,
                          headers={**AUTH, "X-Request-ID": "too-many-primitives"})
    assert response.status_code == 422 and response.json()["reason"] == "invalid_geometry"
    (line,) = server.lines_for("too-many-primitives")
    assert "worker_time_ms" not in line  # refused in the web process, by the schema
