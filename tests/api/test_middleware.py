"""The body's one parse (``app.api.middleware.parse_body``) and the routes that read it."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.api import middleware as M

_SCALARS = (st.none() | st.booleans() | st.integers() | st.text()
            | st.floats(allow_nan=False, allow_infinity=True))
_VALUES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=5)
                       | st.dictionaries(st.text(max_size=8), inner, max_size=5), max_leaves=40)


@settings(max_examples=300, deadline=None)
@given(_VALUES, st.sampled_from([(", ", ": "), (",", ":")]), st.sampled_from([None, 2]),
       st.booleans())
def test_what_jiter_parses_is_what_json_loads_gives(value, separators, indent, ascii_only):
    """Any JSON text (floats to the last bit, Infinity, escapes, unicode): the same value as
    ``json.loads``, or left to it."""
    body = json.dumps(value, separators=separators, indent=indent,
                      ensure_ascii=ascii_only).encode()
    parsed, where = M.parse_body(body)
    assert where is None
    if parsed is not M._UNPARSED:
        assert repr(parsed) == repr(json.loads(body))


@pytest.mark.parametrize("body", [
    b"\xef\xbb\xbf" + b'{"start": [0.0]}',           # a UTF-8 byte order mark
    b"[" * 250 + b"]" * 250,                           # nesting past jiter's 200
    b'{"name": "\\ud800"}',                            # a lone surrogate
    b'{"start": [0.0,',                                # not JSON: FastAPI says where
    b'{"start": [0.0] x}',
])
def test_what_jiter_refuses_goes_to_json_loads_as_before(body):
    assert M.parse_body(body) == (M._UNPARSED, None)


def test_a_repeated_key_is_found_with_its_path():
    """Also in a body only ``json.loads`` takes (a byte order mark): it is still refused."""
    body = b'{"scene": {"spheres": [{"center": [0, 0, 1], "radius": 0.1, "radius": 0.2}]}}'
    for sent in (body, b"\xef\xbb\xbf" + body):
        assert M.parse_body(sent) == (M._UNPARSED, ["scene", "spheres", 0, "radius"])


def test_the_routes_read_the_body_parsed_once(client, paper, monkeypatch):
    """With ``json.loads`` gone from the middleware (the parse ``ParsedBodyRoute`` falls back
    to), a plan still answers: its body was parsed by ``parse_body`` and read from the scope.
    A body jiter leaves (a byte order mark, which ``json.loads`` takes) plans as before, and
    without ``json.loads`` it cannot be read."""
    bom = b"\xef\xbb\xbf" + json.dumps(paper).encode()
    headers = {"content-type": "application/json"}
    r = client.post("/v1/plan", content=bom, headers=headers)
    assert r.status_code == 200 and r.json()["status"] == "reached"

    class NoLoads:
        @staticmethod
        def loads(*_a, **_k):
            raise ValueError("parsed twice")

    monkeypatch.setattr(M, "json", NoLoads)
    r = client.post("/v1/plan", json=paper)
    assert r.status_code == 200 and r.json()["status"] == "reached"
    assert client.post("/v1/plan", content=bom, headers=headers).status_code != 200
