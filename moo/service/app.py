"""The HTTP service (``moo serve``): a FastAPI app over the run store.

It validates requests and calls :mod:`moo.runs`, :mod:`moo.studies` and
:mod:`moo.reports`; every job, its progress and its results live in the run store, so a
restart of the server loses nothing but the generations in flight.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac
import ipaddress
import json
import math
import threading
import tomllib
from functools import lru_cache
from pathlib import Path

from fastapi import FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException

from ..dynamics.metrics import metric_unit
from ..report_text import chosen_json, finite_json
from ..runs import (ENDED, IdempotencyConflict, JobStateError, QueueFull, RunError, RunStore, cancel_job,
                    check_run_id, csv_text, requeue_job, submit_run)
from ..spec import SpecError, load_problem_spec, problem_files, problem_from_dict
from .schemas import MAX_BODY_BYTES, MAX_CONDITIONS, MAX_GEN, MAX_POP, RunRequest, SweepRequest

STATIC = Path(__file__).parent / "static"


class ApiError(Exception):
    """An error answered as ``{"error": ..., "detail": ...}`` with ``status``."""

    def __init__(self, status, error, detail=None):
        super().__init__(error)
        self.status, self.error, self.detail = status, error, detail


def _unprocessable(field, message, error="invalid request"):
    """A 422 naming the request field at fault."""
    return ApiError(422, error, [{"field": field, "message": message}])


def is_loopback(host):
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")


class _Guard:
    """ASGI middleware in front of ``/api``: the bearer token (when the service has one),
    the Host (a tokenless service answers loopback names only, against DNS rebinding),
    the Origin of POSTs (no cross-site requests from other pages) and the body size."""

    def __init__(self, app, token, hosts):
        self.app, self.token, self.hosts = app, token, hosts

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        host = headers.get(b"host", b"").decode("latin-1")
        name = host.split("]")[0] + "]" if host.startswith("[") else host.rsplit(":", 1)[0]
        if self.hosts is not None and name not in self.hosts:
            return await _send(send, 400, "unknown host", f"Host {host!r}: this service answers "
                                                          f"{', '.join(self.hosts)} only (start it with --token "
                                                          f"to serve other names)")
        if scope["path"].startswith("/api"):
            if self.token is not None:
                given = headers.get(b"authorization", b"").decode("latin-1")
                if not hmac.compare_digest(given.encode(), f"Bearer {self.token}".encode()):
                    return await _send(send, 401, "unauthorized",
                                       "this service needs the header 'Authorization: Bearer <token>'",
                                       [(b"www-authenticate", b"Bearer")])
            origin = headers.get(b"origin")
            if scope["method"] == "POST" and origin is not None and \
                    origin.decode("latin-1").split("://", 1)[-1] != host:
                return await _send(send, 403, "cross-site request",
                                   f"Origin {origin.decode('latin-1')!r} is not this service ({host})")
            length = headers.get(b"content-length")
            if length is not None and length.isdigit() and int(length) > MAX_BODY_BYTES:
                return await _send(send, 413, "request too large",
                                   f"{int(length)} bytes; at most {MAX_BODY_BYTES} (inline problems ≤ 1 MiB)")
            if length is None and scope["method"] == "POST":  # chunked: read it, up to the limit
                body, more = b"", True
                while more:
                    message = await receive()
                    if message["type"] == "http.disconnect":
                        return
                    body += message.get("body", b"")
                    more = message.get("more_body", False)
                    if len(body) > MAX_BODY_BYTES:
                        return await _send(send, 413, "request too large", f"at most {MAX_BODY_BYTES} bytes")
                receive = _replay(body, receive)
        await self.app(scope, receive, send)


def _replay(body, receive):
    sent = False

    async def replay():
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


async def _send(send, status, error, detail, headers=()):
    body = json.dumps({"error": error, "detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            *headers]})
    await send({"type": "http.response.body", "body": body})


def _request_hash(body):
    doc = body.model_dump(exclude={"idempotency_key"})
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _problem_json(spec, path):
    return {
        "file": path.name, "name": spec.name, "description": spec.description, "vehicle": spec.vehicle.name,
        "operating": {"speed": spec.operating.speed, "eccentricity": spec.operating.eccentricity,
                      "track": spec.operating.spectrum().label},
        "variables": [{"name": v.name, "path": v.path, "lower": v.lower, "upper": v.upper, "unit": v.unit,
                       "log": v.log} for v in spec.variables],
        "objectives": [{"metric": o, "unit": metric_unit(o)} for o in spec.objectives],
        "constraints": [{"metric": c.metric, "max": c.max, "min": c.min, "unit": metric_unit(c.metric)}
                        for c in spec.constraints],
        "algorithm": {k: v for k, v in vars(spec.algorithm).items() if v is not None},
    }


def _fraction(m):
    """Share of the job done, 0…1, from its progress."""
    p, a = m.get("progress", {}), m.get("algorithm", {})
    if m.get("status") == "completed":
        return 1.0
    if m.get("kind") == "sweep":
        return p.get("conditions_done", 0) / max(p.get("conditions", 1), 1)
    if a.get("name") == "slsqp":
        return 0.0
    if a.get("evaluations"):
        return min(p.get("evaluations", 0) / a["evaluations"], 1.0)
    return min(p.get("generation", 0) / max(a.get("gen", 1), 1), 1.0)


def _summary(m):
    a = m.get("algorithm", {})
    return {"id": m["id"], "kind": m.get("kind", "run"), "name": m.get("name", m["id"]),
            "problem": m.get("problem"), "status": m["status"],
            "algorithm": {k: a.get(k) for k in ("name", "pop", "gen", "seed")},
            "progress": {**m.get("progress", {}), "fraction": _fraction(m)},
            "created": m.get("created"), "updated": m.get("updated"), "error": m.get("error"),
            "objectives": m.get("objectives")}


def create_app(runs_dir="runs", problems_dir="problems", reports_dir="reports", token=None, pool=None):
    """The FastAPI app. ``pool`` (a :class:`~moo.service.pool.WorkerPool`) is started with the
    app and stopped with it; without one, jobs wait in the queue for another executor."""
    store = RunStore(runs_dir)
    problems_dir, reports_dir = Path(problems_dir), Path(reports_dir)
    report_lock = threading.Lock()

    @contextlib.asynccontextmanager
    async def lifespan(app):
        if pool is not None:
            await asyncio.to_thread(pool.start)
        yield
        if pool is not None:
            await asyncio.to_thread(pool.stop)

    app = FastAPI(title="railmoo", version=_version(), lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Evolutionary multi-objective design of railway vehicle suspensions: "
                              "queue optimizations and sweeps, watch them, read their fronts and reports.")
    app.add_middleware(_Guard, token=token, hosts=None if token else LOOPBACK_HOSTS)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    # -------------------------------------------------------------- errors
    @app.exception_handler(ApiError)
    async def _api_error(request, exc):
        return JSONResponse({"error": exc.error, "detail": exc.detail}, status_code=exc.status)

    for cls, status, error in ((QueueFull, 429, "queue full"), (IdempotencyConflict, 409, "idempotency conflict"),
                               (JobStateError, 409, "conflict")):
        app.add_exception_handler(cls, _answer(status, error))

    @app.exception_handler(RunError)
    async def _run_error(request, exc):  # e.g. a problem name that makes no valid run id
        return JSONResponse({"error": "invalid request", "detail": str(exc)}, status_code=422)

    @app.exception_handler(Exception)
    async def _internal(request, exc):
        return JSONResponse({"error": "internal error", "detail": f"{type(exc).__name__}: {exc}"},
                            status_code=500)

    @app.exception_handler(RequestValidationError)
    async def _request_invalid(request, exc):
        detail = [{"field": ".".join(str(p) for p in e["loc"] if p != "body") or "body",
                   "message": e["msg"].removeprefix("Value error, ")} for e in exc.errors()]
        return JSONResponse({"error": "invalid request", "detail": detail}, status_code=422)

    @app.exception_handler(HTTPException)
    async def _http(request, exc):
        return JSONResponse({"error": _REASONS.get(exc.status_code, "error"), "detail": exc.detail},
                            status_code=exc.status_code, headers=getattr(exc, "headers", None))

    def open_run(run_id):
        try:
            check_run_id(run_id)
        except RunError as exc:
            raise ApiError(400, "invalid run id", str(exc)) from None
        try:
            return store.open(run_id)
        except RunError as exc:
            raise ApiError(404, "unknown run", str(exc)) from None

    @lru_cache(maxsize=256)
    def run_spec(run_id, problem_hash):  # problem.toml never changes: parse it once
        return store.open(run_id).spec()

    def spec_of(req):
        """The ProblemSpec of a request: a file of problems/ or an inline TOML document."""
        try:
            if req.problem is not None:
                paths = problem_files(problems_dir)
                files = {p.name: p for p in paths} | {p.stem: p for p in paths}
                if req.problem not in files:
                    raise _unprocessable("problem", f"unknown problem {req.problem!r}; expected one of "
                                              f"{', '.join(p.name for p in paths)}")
                spec = load_problem_spec(files[req.problem])
            else:
                try:
                    doc = tomllib.loads(req.problem_toml)
                except tomllib.TOMLDecodeError as exc:
                    raise _unprocessable("problem_toml", f"not valid TOML: {exc}") from None
                spec = problem_from_dict(doc, "<problem_toml>", base_dir=problems_dir, confine_to=problems_dir)
        except SpecError as exc:
            field = "problem_toml" if req.problem_toml else "problem"
            raise _unprocessable(field, str(exc), "invalid problem") from None
        return spec

    def check_limits(spec, req):
        """The size limits, on the settings the run will use (the request's, else the problem's)."""
        a = spec.algorithm.overridden(req.algorithm_overrides())
        directions = math.comb(a.partitions + len(spec.objectives) - 1, len(spec.objectives) - 1)
        for field, value, limit in (("pop", a.pop, MAX_POP), ("gen", a.gen, MAX_GEN),
                                    ("evaluations", a.evaluations or 0, MAX_POP * MAX_GEN),
                                    ("starts", a.starts, MAX_POP),
                                    ("partitions", directions if a.name == "nsga3" else 0, MAX_POP)):
            if value > limit:
                what = "reference directions" if field == "partitions" else "from the problem's [algorithm]"
                raise _unprocessable(field, f"{value} ({what}); at most {limit}")

    def queued(call):
        try:
            run, created = call()
        except (SpecError, ValueError) as exc:
            raise _unprocessable(_field_of(exc), str(exc)) from None
        m = run.manifest()
        return JSONResponse({"id": run.id, "status": m["status"], "created": created},
                            status_code=202 if created else 200)

    # -------------------------------------------------------------- the page
    @app.get("/", include_in_schema=False)
    def page():
        return FileResponse(STATIC / "index.html")

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js():
        import plotly

        return FileResponse(Path(plotly.__file__).parent / "package_data" / "plotly.min.js",
                            media_type="application/javascript")

    # -------------------------------------------------------------- problems
    @app.get("/api/problems", summary="problem files with their variables, objectives and constraints")
    def problems():
        out = []
        for path in problem_files(problems_dir):
            try:
                out.append(_problem_json(load_problem_spec(path), path))
            except SpecError as exc:
                out.append({"file": path.name, "error": str(exc)})
        return finite_json(out)

    # -------------------------------------------------------------- runs
    @app.post("/api/runs", status_code=202, summary="queue an optimization run")
    def post_run(req: RunRequest):
        spec = spec_of(req)
        check_limits(spec, req)
        try:
            spec = spec.with_operating(req.speed, req.eccentricity, req.track_class)
        except SpecError as exc:
            raise _unprocessable(_field_of(exc), str(exc)) from None
        return queued(lambda: submit_run(spec, req.algorithm_overrides(), req.name, req.workers,
                                         req.idempotency_key, _request_hash(req), store.root))

    @app.post("/api/sweeps", status_code=202, summary="queue a sweep over speed, eccentricity, track class")
    def post_sweep(req: SweepRequest):
        from ..studies import check_rule, parse_values, submit_sweep

        spec = spec_of(req)
        check_limits(spec, req)
        try:
            check_rule(req.design)
        except ValueError as exc:
            raise _unprocessable("design", str(exc)) from None
        values = {}
        for field in ("speed", "eccentricity", "track_class"):
            v = getattr(req, field)
            try:
                values[field] = parse_values(v, field.replace("_", "-")) if isinstance(v, str) else v
            except ValueError as exc:
                raise _unprocessable(field, str(exc)) from None
        classes = None if values["track_class"] is None else [int(c) for c in values["track_class"]]
        count = math.prod(len(v) for v in (values["speed"], values["eccentricity"], classes) if v)
        if count > MAX_CONDITIONS:
            raise _unprocessable("speed", f"{count} conditions (speed × eccentricity × track class); "
                                    f"at most {MAX_CONDITIONS}")
        return queued(lambda: submit_sweep(spec, values["speed"], values["eccentricity"], classes,
                                           req.algorithm_overrides(), req.design, req.name, req.workers,
                                           req.idempotency_key, _request_hash(req), store.root))

    @app.get("/api/runs", summary="runs and studies with status and progress, newest first")
    def list_runs(kind: str | None = Query(None, pattern="^(run|sweep|deviation)$"),
                  status: str | None = Query(None, max_length=20)):
        ms = [m for m in store.list() if (kind is None or m.get("kind", "run") == kind)
              and (status is None or m["status"] == status)]
        ms.sort(key=lambda m: (m.get("created", ""), m["id"]), reverse=True)
        return finite_json([_summary(m) for m in ms])

    # Status and front are the requests a page polls: served on the event loop (a small file
    # read, no thread hop) and serialized with json.dumps directly.
    @app.get("/api/runs/{run_id}", summary="manifest and progress of a run")
    async def get_run(run_id: str):
        m = open_run(run_id).manifest()
        return _json({**m, "progress": {**m.get("progress", {}), "fraction": _fraction(m)}})

    front_cache = {}  # run id → (front.csv stat, JSON text): rebuilt only when the file changes

    def front_key(run):
        try:
            st = (run.folder / "front.csv").stat()
            return st.st_mtime_ns, st.st_size
        except FileNotFoundError:
            return None

    def front_json(run, m, metrics, key):
        front = run.front()
        if front is None:
            front = run.evaluations().iloc[:0]
        spec = run_spec(run.id, m["problem_hash"])
        if metrics == "summary":  # the front table: variables, objectives, constrained metrics
            keep = [*spec.var_names, *spec.objectives, *(c.metric for c in spec.constraints)]
            front = front[list(dict.fromkeys(keep))]
        units = {v.name: v.unit for v in spec.variables} | {c: metric_unit(c) for c in front.columns
                                                            if c not in spec.var_names}
        text = json.dumps(finite_json({
            "objectives": list(spec.objectives), "variables": spec.var_names,
            "constraints": [{"metric": c.metric, "max": c.max, "min": c.min} for c in spec.constraints],
            "columns": list(front.columns), "units": units, "size": len(front),
            "data": {c: front[c].tolist() for c in front.columns},
            "chosen": chosen_json(spec, front) if len(front) else None}), allow_nan=False)
        if len(front_cache) >= 64:
            front_cache.pop(next(iter(front_cache)))
        front_cache[(run.id, metrics)] = (key, text)
        return text

    @app.get("/api/runs/{run_id}/front", summary="the feasible non-dominated designs (SI units)",
             description="JSON: `data` maps each column to its values (one per design): the design "
                         "variables, objectives and constrained metrics, or with `?metrics=all` every "
                         "metric; `chosen` is the knee design and why. `?format=csv`: the stored front.csv "
                         "(every metric).")
    async def get_front(run_id: str, format: str = Query("json", pattern="^(json|csv)$"),
                        metrics: str = Query("summary", pattern="^(summary|all)$")):
        run = open_run(run_id)
        m = run.manifest()
        if m.get("kind", "run") != "run":
            raise ApiError(409, "not a run", f"{run_id!r} is a {m['kind']}; its results are in its report")
        if format == "csv":
            front = run.front()
            text = csv_text(front if front is not None else run.evaluations().iloc[:0])
            return Response(text, media_type="text/csv",
                            headers={"content-disposition": f'attachment; filename="{run_id}-front.csv"'})
        head = json.dumps({"id": run_id, "status": m["status"], "generation": m["progress"]["generation"]})
        key, hit = front_key(run), front_cache.get((run_id, metrics))
        if hit is not None and hit[0] == key:
            body = hit[1]
        else:  # front.csv changed: pandas, off the event loop
            body = await asyncio.to_thread(front_json, run, m, metrics, key)
        return Response(head[:-1] + ", " + body[1:], media_type="application/json")

    @app.get("/api/runs/{run_id}/evaluations", summary="the evaluation log, paged")
    def get_evaluations(run_id: str, offset: int = Query(0, ge=0), limit: int = Query(500, ge=1, le=5000)):
        run = open_run(run_id)
        if run.kind != "run":
            raise ApiError(409, "not a run", f"{run_id!r} is a {run.kind}; it has no evaluation log")
        df, total = run.evaluation_page(offset, limit)
        return finite_json({"id": run_id, "offset": offset, "limit": limit, "total": total,
                            "columns": list(df.columns), "size": len(df),
                            "data": {c: df[c].tolist() for c in df.columns}})

    @app.post("/api/runs/{run_id}/cancel", status_code=202, summary="cancel (at the next generation)")
    def post_cancel(run_id: str):
        open_run(run_id)
        m = cancel_job(store, run_id)
        return {"id": run_id, "status": "cancelling" if m["status"] == "running" else m["status"]}

    @app.post("/api/runs/{run_id}/resume", status_code=202, summary="queue again from its checkpoint")
    def post_resume(run_id: str):
        open_run(run_id)
        return {"id": run_id, "status": requeue_job(store, run_id)["status"]}

    @app.get("/api/runs/{run_id}/report", response_class=HTMLResponse,
             summary="the HTML report (figures inlined)")
    def get_report(run_id: str):
        from ..reports import self_contained_report

        run = open_run(run_id)
        m = run.manifest()
        if m.get("kind", "run") == "run" and not m.get("progress", {}).get("evaluations"):
            raise ApiError(409, "no report yet", f"run {run_id!r} is {m['status']} and has evaluated nothing")
        if m.get("kind") == "sweep" and m["status"] != "completed":
            raise ApiError(409, "no report yet", f"sweep {run_id!r} is {m['status']}; its report comes "
                                                 f"when every condition is done")
        with report_lock:
            return HTMLResponse(self_contained_report(run, reports_dir))

    @app.get("/api/runs/{run_id}/events", summary="Server-Sent Events: one per generation, and status changes")
    async def get_events(run_id: str, request: Request):
        run = open_run(run_id)
        try:
            after = int(request.headers.get("last-event-id", "0"))
        except ValueError:
            after = 0
        return StreamingResponse(_events(run, request, after), media_type="text/event-stream",
                                 headers={"cache-control": "no-cache", "x-accel-buffering": "no"})

    return app


async def _events(run, request, after, period=0.2, keepalive=15.0):
    """Tail ``progress.jsonl`` (one event per generation) and the status of the manifest.

    The manifest is read before the log: a run's progress lines are written before its
    manifest changes, so when the status read says ended, the log read after it is whole."""
    offset, status, progress, quiet = 0, None, None, 0.0
    while True:
        m = run.manifest()
        lines, offset = run.progress_lines(offset)
        for p in lines:
            if p["generation"] > after:
                after = p["generation"]
                yield f"id: {after}\nevent: generation\ndata: {json.dumps(finite_json(p))}\n\n"
                quiet = 0.0
        if m["status"] != status or (m.get("kind") == "sweep" and m.get("progress") != progress):
            status, progress = m["status"], m.get("progress")
            data = {"status": status, "progress": {**progress, "fraction": _fraction(m)}, "error": m.get("error")}
            yield f"event: status\ndata: {json.dumps(finite_json(data))}\n\n"
            quiet = 0.0
        if status in ENDED or await request.is_disconnected():
            return
        await asyncio.sleep(period)
        quiet += period
        if quiet >= keepalive:
            yield ": keep-alive\n\n"
            quiet = 0.0


def _answer(status, error):
    async def handler(request, exc):
        return JSONResponse({"error": error, "detail": str(exc)}, status_code=status)

    return handler


def _json(obj):
    return Response(json.dumps(finite_json(obj), allow_nan=False), media_type="application/json")


_REASONS = {400: "bad request", 401: "unauthorized", 404: "not found", 405: "method not allowed",
            409: "conflict", 413: "request too large", 422: "invalid request", 429: "queue full"}


def _field_of(exc):
    """The request field a SpecError or ValueError names (``algorithm.pop`` → ``pop``)."""
    key = getattr(exc, "key", "") or ""
    last = key.rsplit(".", 1)[-1]
    return {"name": "algorithm", "class": "track_class"}.get(last, last) or "body"


def _version():
    from .. import __version__

    return __version__


def serve(host="127.0.0.1", port=8000, workers=1, runs_dir="runs", dask=None, token=None,
          problems_dir="problems", reports_dir="reports", stale_after=60.0):
    """Run the service until interrupted (``moo serve``)."""
    import uvicorn

    from ..runs import service_lock
    from .pool import WorkerPool

    if not is_loopback(host) and not token:
        raise ValueError(f"--host {host}: not a loopback address, so the service needs --token (or MOO_TOKEN) "
                         f"and every /api call then needs 'Authorization: Bearer <token>'")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers: expected a whole number ≥ 1, got {workers!r}")
    with service_lock(runs_dir):
        pool = WorkerPool(runs_dir, workers, dask, stale_after)
        app = create_app(runs_dir, problems_dir, reports_dir, token, pool)
        print(f"railmoo service on http://{host}:{port}/ — run store {runs_dir}/, {workers} worker"
              f"{'s' if workers > 1 else ''}{', Dask ' + dask if dask else ''}"
              f"{', token required' if token else ''}", flush=True)
        # open event streams are closed 3 s after Ctrl-C / SIGTERM, so the server always stops
        uvicorn.run(app, host=host, port=port, log_level="warning", access_log=False, timeout_graceful_shutdown=3)
