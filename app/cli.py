"""``citrus-planner``: serve the API, plan a request file, reproduce the paper.

    citrus-planner serve [--host H] [--port P] [--workers N] [--queue-size Q]
    citrus-planner plan request.json [--url URL [--api-key KEY]]  # prints the response JSON
    citrus-planner plan request.json --view plan.html  # and writes the 3-D viewer
    citrus-planner reproduce --out DIR

Exit codes of ``plan``: 0 a plan was made (``status`` says whether it reached), 1 the request
was refused (the error JSON is printed, as the service would answer), 2 usage or I/O errors.
Imports are deferred to each subcommand, so ``plan --url`` never loads the numeric core.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Sequence, TextIO

EXIT_OK, EXIT_REFUSED, EXIT_USAGE = 0, 1, 2


class RequestRefused(Exception):
    """A plan request was refused; ``body`` is the error JSON, ``status_code`` its HTTP code."""

    def __init__(self, body: dict, status_code: int | None):
        super().__init__(body.get("reason", "refused"))
        self.body = body
        self.status_code = status_code


# -- serve ------------------------------------------------------------------------------------


def serve(host: str | None, port: int | None, workers: int | None, queue_size: int | None) -> int:
    """Run ONE uvicorn process whose lifespan starts the pool of ``workers`` planners.

    Flags left out (None) come from the ``CITRUS_*`` environment. The socket opens at once and
    the pool warms up behind it (``app.api.lifecycle``). Returns the exit status: 0 after a
    normal shutdown, 1 when the pool could not start.
    """
    import uvicorn

    from app.api.lifecycle import begin_shutdown, lifecycle_of, uvicorn_log_config
    from app.api.main import create_app
    from app.api.server import uvicorn_options
    from app.api.settings import ServiceSettings

    overrides = {k: v for k, v in (("host", host), ("port", port), ("workers", workers),
                                   ("queue_size", queue_size)) if v is not None}
    settings = ServiceSettings(**overrides)
    app = create_app(settings)
    state = lifecycle_of(app)

    class Server(uvicorn.Server):
        def handle_exit(self, sig: int, frame: Any) -> None:
            # not ready from the signal on, while the open connections still drain; new and
            # queued work is refused at once (issue 15, app.api.lifecycle.begin_shutdown)
            begin_shutdown(app)
            super().handle_exit(sig, frame)

    server = Server(uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        log_config=uvicorn_log_config(settings.log_level),
        access_log=False,  # the service's own JSON line per request replaces uvicorn's
        # issue 15: the graceful window (CITRUS_SHUTDOWN_GRACE_S, was 10 s here), a cap on
        # connections, a read timeout per request, JSON 400s (app.api.server)
        **uvicorn_options(settings),
    ))

    def fatal() -> None:
        server.should_exit = True

    state.on_fatal = fatal
    server.run()
    return 1 if state.error is not None else 0


# -- plan -------------------------------------------------------------------------------------


def load_request(path: Path) -> dict:
    """The JSON object in ``path`` (``-`` reads stdin). Raises OSError/ValueError."""
    text = sys.stdin.read() if str(path) == "-" else Path(path).read_text()
    payload = json.loads(text)
    if not isinstance(payload, dict):
        raise ValueError("a plan request is a JSON object")
    return payload


API_KEY_ENV = "CITRUS_API_KEY"
"""The environment variable ``plan --url`` reads the service's API key from (as the service
reads its own)."""


def plan_in_process(payload: dict) -> dict:
    """Validate and plan ``payload`` here, as a worker would; returns the response JSON.

    Raises ``RequestRefused`` with the error JSON the service would send.
    """
    from pydantic import ValidationError

    from app.api.errors import core_error_body, validation_error_body
    from app.api.jobs import job_from_request
    from app.api.settings import get_settings
    from app.api.worker import initialize, plan_job
    from app.core.errors import PlannerInputError
    from app.models import PlanRequest, PlanResponse

    from app.api.jobs import cycle_job_from_request
    from app.api.worker import cycle_job
    from app.models.cycle import CycleRequest, CycleResponse

    cycle = is_cycle(payload)
    model, response_model = (CycleRequest, CycleResponse) if cycle else (PlanRequest, PlanResponse)
    try:
        request = model.model_validate(payload)
    except ValidationError as exc:
        raise RequestRefused(validation_error_body(exc, prefix=("body",)), 422) from None
    # as a service's worker does before it says ready: the kernels load (or compile) here,
    # not inside the request's time budget
    initialize(get_settings().robot, warmup=True)
    try:
        if cycle:
            result = cycle_job(cycle_job_from_request(request, get_settings()))
        else:
            result = plan_job(job_from_request(request, get_settings()))
    except PlannerInputError as exc:
        raise RequestRefused(core_error_body(exc), 422) from None
    if not cycle and not request.wants_diagnostics:
        result["diagnostics"] = None  # as the service answers
    return response_model.model_validate(result).model_dump(mode="json")


def is_cycle(payload: dict) -> bool:
    """A ``/plan/cycle`` body (it lists ``fruits``) rather than a ``/plan`` one."""
    return "fruits" in payload


def plan_over_http(payload: dict, url: str, timeout_s: float,
                   api_key: str | None = None) -> dict:
    """Send ``payload`` to a running service (``api_key``: its bearer key); returns the
    response JSON."""
    from app.client import PlannerClient, PlannerError

    with PlannerClient(url, timeout=timeout_s, api_key=api_key) as client:
        try:
            if is_cycle(payload):
                return client.plan_cycle(payload).model_dump(mode="json")
            return client.plan(payload).model_dump(mode="json")
        except PlannerError as exc:
            body = {"detail": exc.detail, "reason": exc.reason,
                    "moveit_error_code": exc.moveit_error_code}
            if not exc.detail:
                body["message"] = str(exc)
            raise RequestRefused(body, exc.status_code) from None


_PLOT_SAMPLE_DT = 0.01
"""Seconds between the samples a ``--plot`` asks for (the motion curves against time)."""


def plan_file(path: Path, url: str | None = None, timeout_s: float = 30.0, *,
              sample_dt: float | None = None, api_key: str | None = None) -> tuple[dict, dict]:
    """``(request, response)`` for the request in ``path``: planned here or by ``url``.

    The one entry point for anything that wants the plan of a file (``--plot`` draws from the
    pair). ``sample_dt``: ask for the timed motion sampled at that step (seconds) unless the
    request already says. Raises ``RequestRefused``, ``OSError``, ``ValueError``.
    """
    payload = load_request(path)
    if sample_dt is not None:
        motion = payload.setdefault("motion", {})
        if isinstance(motion, dict):
            motion.setdefault("sample_dt", sample_dt)
    response = plan_over_http(payload, url, timeout_s, api_key) if url \
        else plan_in_process(payload)
    return payload, response


def _print_json(data: Any, out: TextIO, compact: bool) -> None:
    text = json.dumps(data, separators=(",", ":")) if compact else json.dumps(data, indent=2)
    try:
        out.write(text + "\n")
        out.flush()
    except BrokenPipeError:  # `citrus-planner plan f.json | head`: the reader left
        devnull = os.open(os.devnull, os.O_WRONLY)  # the Python docs' recipe: no second
        os.dup2(devnull, sys.stdout.fileno())  # error when the interpreter flushes at exit


def _cmd_plan(args: argparse.Namespace) -> int:
    try:
        request, response = plan_file(Path(args.request), args.url, args.timeout,
                                      sample_dt=_PLOT_SAMPLE_DT if args.plot else None,
                                      api_key=args.api_key or os.environ.get(API_KEY_ENV))
    except RequestRefused as exc:
        _print_json(exc.body, sys.stdout, args.compact)
        return EXIT_REFUSED
    except (OSError, ValueError) as exc:
        print(f"citrus-planner plan: cannot read {args.request}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ImportError as exc:  # planning here needs the core; --plot needs matplotlib
        from app.extras import missing_extra

        missing = missing_extra(exc, "citrus-planner plan without --url")
        if missing is None:
            raise
        print(f"citrus-planner plan: {missing}", file=sys.stderr)
        return EXIT_USAGE
    _print_json(response, sys.stdout, args.compact)
    if args.plot:
        # matplotlib only when a picture is asked for (the optional [plot] extra)
        from app.extras import missing_extra

        try:
            from app.plot import plot_cycle_response, plot_plan_response
        except ImportError as exc:
            missing = missing_extra(exc, "citrus-planner plan --plot")
            if missing is None:
                raise
            print(f"citrus-planner plan: {missing}", file=sys.stderr)
            return EXIT_USAGE

        draw = plot_cycle_response if is_cycle(request) else plot_plan_response
        try:
            written = draw(request, response, Path(args.plot))
        except OSError as exc:
            print(f"citrus-planner plan: cannot write {args.plot}: {exc}", file=sys.stderr)
            return EXIT_USAGE
        print(f"citrus-planner plan: wrote {written}", file=sys.stderr)
    if args.view:
        return _write_view(request, response, args)
    return EXIT_OK


def _write_view(request: dict, response: dict, args: argparse.Namespace) -> int:
    """``--view``: the viewer of this plan as one self-contained HTML file (``app.view``)."""
    from app.view import write_view

    try:
        written = write_view(request, response, Path(args.view), source=str(args.request))
    except OSError as exc:
        print(f"citrus-planner plan: cannot write {args.view}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"citrus-planner plan: wrote {written}", file=sys.stderr)
    return EXIT_OK


# -- reproduce --------------------------------------------------------------------------------


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from app.extras import missing_extra

    try:
        from app.repro import reproduce
    except ImportError as exc:
        missing = missing_extra(exc, "citrus-planner reproduce")
        if missing is not None:
            print(f"citrus-planner reproduce: {missing}", file=sys.stderr)
            return EXIT_USAGE
        print(
            "citrus-planner reproduce: the reproduction package app.repro is not available"
            f" in this installation ({exc})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    written = reproduce(Path(args.out))
    for path in written or ():
        print(path)
    return EXIT_OK


# -- parser -----------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="citrus-planner",
        description="Collision-free motion planning for the EC63 arm of a citrus-picking robot.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("serve", help="run the HTTP service (one uvicorn process + a worker pool)")
    p.add_argument("--host", default=None, help="bind address (default CITRUS_HOST or 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default CITRUS_PORT or 8000)")
    p.add_argument("--workers", type=int, default=None,
                   help="planning worker processes (default CITRUS_WORKERS or 2; size it to the cores)")
    p.add_argument("--queue-size", type=int, default=None,
                   help="requests that may wait for a worker (default CITRUS_QUEUE_SIZE or 8)")

    p = sub.add_parser("plan", help="plan the request in a JSON file and print the response")
    p.add_argument("request", help="request JSON file (a POST /plan body, or a POST /plan/cycle "
                   "body: one with 'fruits'), or - for stdin")
    p.add_argument("--url", default=None,
                   help="plan through a running service at URL instead of in this process")
    p.add_argument("--timeout", type=float, default=30.0, help="HTTP timeout with --url, seconds")
    p.add_argument("--api-key", default=None,
                   help=f"the service's API key with --url (default: ${API_KEY_ENV}); sent as "
                   "a bearer token")
    p.add_argument("--compact", action="store_true", help="print the JSON on one line")
    p.add_argument("--plot", default=None, metavar="PNG",
                   help="also draw the scene, the arm at start and goal, the tool's path and "
                   "the joint curves into this PNG")
    p.add_argument("--view", default=None, metavar="HTML",
                   help="also write the 3-D viewer of this plan as one self-contained HTML file "
                   "(opens offline; the arm's kinematics and clearances are computed here)")

    p = sub.add_parser("reproduce", help="reproduce the paper's figures and tables")
    p.add_argument("--out", required=True, help="output directory")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "serve":
        try:
            return serve(args.host, args.port, args.workers, args.queue_size)
        except ValueError as exc:  # pydantic's ValidationError of the settings
            print(f"citrus-planner serve: invalid setting: {exc}", file=sys.stderr)
            return EXIT_USAGE
    if args.command == "plan":
        return _cmd_plan(args)
    return _cmd_reproduce(args)


if __name__ == "__main__":
    sys.exit(main())
