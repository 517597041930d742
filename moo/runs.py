"""The run store: every byte written under ``runs/`` is written here.

Layout of one run, ``runs/<id>/``:

- ``run.json``: id, status (queued, running, completed, failed, interrupted, cancelled),
  times, seed, algorithm settings, package versions, problem hash, progress, error, and
  for jobs of the service's queue a ``job`` record (queue order, workers, idempotency key);
- ``problem.toml``: the exact problem, vehicle inlined, operating point and algorithm
  as used;
- ``evaluations.csv``: every evaluated design (generation, variables, every metric,
  feasible, reason), an append-only log: each generation's rows are appended and
  fsynced *before* the checkpoint that records the file's length, and a resume first
  cuts the file back to that length, so a kill at any moment leaves it consistent;
- ``front.csv``: the feasible non-dominated set so far, with all metrics;
- ``checkpoint.pkl``: the algorithm (its random generator included), the archive and
  the log length after the last completed generation;
- ``progress.jsonl``: one line per completed generation (the service's live events);
- ``cancel``: present when a cancel was asked; the run stops at the next generation.

The queue: a job is a run-store entry with status ``queued``; workers take them in the
order of ``job.queued_ns`` under ``runs/.queue.lock`` (an ``flock``), reading the index
``runs/.jobs/`` (``queued/<ns>.<id>`` markers, ``running/<id>`` heartbeats), so a restart of
the service loses nothing but the generation in flight.

Every file but the log is replaced atomically (temporary file in the same folder,
fsync, ``os.replace``).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import os
import pickle
import re
import shutil
import signal
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from . import optimize
from .dynamics.metrics import metric_names
from .evaluation import as_spec
from .parallel import make_backend
from .problem import SuspensionProblem
from .spec import AlgorithmSettings, problem_document, problem_from_dict

RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
FINAL = ("completed",)


class RunError(RuntimeError):
    """A run that cannot be created, found or resumed."""


class RunLocked(RunError):
    """A run being executed by another live process."""


def default_root():
    return Path(os.environ.get("MOO_RUNS_DIR", "runs"))


def check_run_id(run_id):
    """A run id is a safe folder name (no separators, no '..')."""
    if not isinstance(run_id, str) or not RUN_ID.match(run_id) or ".." in run_id:
        raise RunError(f"invalid run id {run_id!r}: expected letters, digits, '.', '_', '-' "
                       f"(starting with a letter or digit, at most 128)")
    return run_id


def safe_id(text):
    """``text`` made a valid run id: other characters become '-', at most 120 kept."""
    text = re.sub(r"[^A-Za-z0-9._-]+", "-", text).replace("..", ".").lstrip("._-")
    return (text or "run")[:120]


def write_atomic(path, data):
    """Write bytes or text to ``path`` atomically: temp file in the folder, fsync, replace."""
    path = Path(path)
    data = data.encode() if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:  # an error or a polite kill mid-write leaves no temporary file
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _remove_temporaries(folder):
    """Temporary files of atomic writes cut short by a hard kill (``.NAME.PID.tmp``)."""
    for tmp in Path(folder).glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _now():
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _versions():
    import joblib
    import pymoo
    import scipy

    from . import __version__

    return {"railmoo": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
            "pymoo": pymoo.__version__, "pandas": pd.__version__, "joblib": joblib.__version__}


def _toml(doc):
    import tomli_w

    return tomli_w.dumps(doc)


class Run:
    """One run folder."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.id = self.folder.name

    # -- files
    @property
    def manifest_path(self):
        return self.folder / "run.json"

    def manifest(self):
        try:
            return json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            raise RunError(f"run {self.id!r}: no run.json in {self.folder}") from None

    def update(self, **fields):
        m = self.manifest()
        m.update(fields, updated=_now())
        write_atomic(self.manifest_path, json.dumps(m, indent=2, default=_json_default))
        return m

    def spec(self):
        import tomllib

        path = self.folder / "problem.toml"
        return problem_from_dict(tomllib.loads(path.read_text()), str(path), Path.cwd())

    def evaluations(self):
        return _read_csv(self.folder / "evaluations.csv")

    def front(self):
        path = self.folder / "front.csv"
        if not path.exists():
            return None
        return _read_csv(path)

    # -- the log and the checkpoint
    def append_rows(self, df):
        """Append rows to evaluations.csv, fsynced; returns the file's new length (bytes)."""
        with open(self.folder / "evaluations.csv", "ab") as fh:
            fh.write(csv_text(df, header=False).encode())
            fh.flush()
            os.fsync(fh.fileno())
            return fh.tell()

    def cut_log(self, length):
        with open(self.folder / "evaluations.csv", "r+b") as fh:
            fh.truncate(length)
            fh.flush()
            os.fsync(fh.fileno())

    @contextlib.contextmanager
    def locked(self):
        """Hold ``.lock`` (created exclusively, holding our pid) while the run executes,
        so two ``moo resume`` of one run cannot interleave; a stale lock is taken over."""
        path = self.folder / ".lock"
        for _ in range(2):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                break
            except FileExistsError:
                try:
                    pid = int(path.read_text() or 0)
                except (OSError, ValueError):
                    pid = 0
                if _alive(pid) and pid != os.getpid():
                    raise RunLocked(f"run {self.id!r} is being executed by process {pid}") from None
                path.unlink(missing_ok=True)
        else:
            raise RunError(f"run {self.id!r}: cannot take its lock {path}")
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        try:
            yield self
        finally:
            path.unlink(missing_ok=True)

    @contextlib.contextmanager
    def marking_failures(self):
        """Mark the run ``interrupted`` (Ctrl-C, SIGTERM) or ``failed`` (with the error)."""
        try:
            yield self
        except KeyboardInterrupt:
            self.update(status="interrupted")
            raise
        except Exception as exc:
            self.update(status="failed", error=f"{type(exc).__name__}: {exc}")
            raise

    def save_checkpoint(self, state):
        try:
            data = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, AttributeError, TypeError):
            # Some pymoo operators (GA's tournament) hold decorated local functions that
            # plain pickle refuses; cloudpickle stores them by value (and is slower).
            import cloudpickle

            data = cloudpickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        write_atomic(self.folder / "checkpoint.pkl", data)

    def load_checkpoint(self):
        path = self.folder / "checkpoint.pkl"
        if not path.exists():
            return None
        with open(path, "rb") as fh:
            return pickle.load(fh)

    def write_front(self, df):
        write_atomic(self.folder / "front.csv", csv_text(df))

    def write_table(self, name, df):
        """A study table (``sweep.csv``, ``deviation.csv``) beside the manifest."""
        write_atomic(self.folder / name, csv_text(df))

    def table(self, name):
        path = self.folder / name
        if not path.exists():
            return None
        return _read_csv(path)

    @property
    def kind(self):
        return self.manifest().get("kind", "run")

    def evaluation_page(self, offset=0, limit=1000):
        """Rows ``offset … offset+limit-1`` of the evaluation log and its total row count.

        Reads complete lines only: a generation being appended is not half-shown."""
        path = self.folder / "evaluations.csv"
        picked, total = [], 0
        with open(path, "rb") as fh:
            header = fh.readline()
            for line in fh:
                if not line.endswith(b"\n"):
                    break
                if offset <= total < offset + limit:
                    picked.append(line)
                total += 1
        df = _read_csv(io.BytesIO(header + b"".join(picked)))
        return df, total

    # -- the progress log (one JSON line per generation)
    def append_progress(self, progress):
        with open(self.folder / "progress.jsonl", "ab") as fh:
            fh.write((json.dumps(progress) + "\n").encode())
            fh.flush()
            os.fsync(fh.fileno())

    def progress_lines(self, offset=0):
        """(progress records appended since byte ``offset``, the new offset). A file cut
        shorter by a resume is read again from its start."""
        try:
            with open(self.folder / "progress.jsonl", "rb") as fh:
                if os.fstat(fh.fileno()).st_size < offset:
                    offset = 0
                fh.seek(offset)
                data = fh.read()
        except FileNotFoundError:
            return [], offset
        end = data.rfind(b"\n") + 1
        return [json.loads(line) for line in data[:end].splitlines()], offset + end

    def cut_progress(self, generation):
        """Drop the progress lines after ``generation`` (those of generations a resume redoes)."""
        lines, _ = self.progress_lines()
        kept = "".join(json.dumps(p) + "\n" for p in lines if p["generation"] <= generation)
        write_atomic(self.folder / "progress.jsonl", kept)

    # -- job control
    @property
    def heartbeat_path(self):
        return self.folder.parent / ".jobs" / "running" / self.id

    def beat(self):
        """Record a sign of life of the process executing this job."""
        self.heartbeat_path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(self.heartbeat_path, json.dumps({"pid": os.getpid(), "time": time.time()}))


    def request_cancel(self):
        write_atomic(self.folder / "cancel", _now())

    def cancel_requested(self):
        return (self.folder / "cancel").exists()


def csv_text(df, header=True):
    """CSV of a DataFrame, floats written with ``repr`` (exact round trip), NaN empty.

    Several times faster than ``DataFrame.to_csv`` for the wide metric tables."""
    import csv

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    if header:
        writer.writerow(df.columns)
    cols = []
    for name in df.columns:
        values = df[name].to_numpy()
        if values.dtype.kind == "f":
            cols.append(["" if v != v else repr(v) for v in values.tolist()])
        else:
            cols.append([str(v) for v in values.tolist()])
    writer.writerows(zip(*cols))
    return buf.getvalue()


def _read_csv(path):
    """A run-store table: numbers as floats (NaN where empty), ``reason`` as text."""
    df = pd.read_csv(path, dtype={"reason": object})
    if "reason" in df:
        df["reason"] = df["reason"].astype(object).where(df["reason"].notna(), "").astype(str)
    return df


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(repr(o))


class RunStore:
    """The folder of runs (``runs/`` by default, ``MOO_RUNS_DIR`` overrides)."""

    def __init__(self, root=None):
        self.root = Path(root) if root is not None else default_root()

    def open(self, run_id):
        check_run_id(run_id)
        folder = self.root / run_id
        if not (folder / "run.json").exists():
            raise RunError(f"unknown run {run_id!r} (no {folder}/run.json)")
        return Run(folder)

    def list(self):
        out = []
        if not self.root.exists():
            return out
        for folder in sorted(self.root.iterdir()):
            if folder.is_dir() and not folder.name.startswith(".") and (folder / "run.json").exists():
                try:
                    out.append(Run(folder).manifest())
                except (RunError, json.JSONDecodeError):
                    continue
        return out

    def newest(self, kinds=None):
        """Id of the most recently created run (of the given kinds: run, sweep, deviation)."""
        runs = [m for m in self.list() if kinds is None or m.get("kind", "run") in kinds]
        if not runs:
            what = " or ".join(kinds) if kinds else "run"
            raise RunError(f"no {what} in {self.root}")
        return max(runs, key=lambda m: (m["created"], m["id"]))["id"]

    def _new_folder(self, base_id, files):
        """A run folder with ``files`` (name → callable(run_id) → text), complete or not at
        all: written in a hidden folder, then renamed. A taken id gets a suffix -2, -3, …"""
        check_run_id(base_id)
        base_id = base_id[:120]  # room for a -N suffix within the 128 characters of an id
        self.root.mkdir(parents=True, exist_ok=True)
        run_id, k = base_id, 1
        while (self.root / run_id).exists():
            k += 1
            run_id = f"{base_id}-{k}"
        tmp = self.root / f".creating-{run_id}-{os.getpid()}"
        tmp.mkdir()
        try:
            for name, text in files.items():
                write_atomic(tmp / name, text(run_id))
            try:
                os.replace(tmp, self.root / run_id)
            except OSError:
                raise RunError(f"run id {run_id!r} was taken by another process; try again") from None
            _fsync_dir(self.root)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return Run(self.root / run_id)

    def create_study(self, kind, base_id, manifest, spec=None):
        """A study folder (sweep or deviation) with its manifest, and with ``spec`` its
        exact problem as ``problem.toml`` (vehicle inlined)."""
        def text(run_id):
            m = {"id": run_id, "kind": kind, "created": _now(), "updated": _now(), "pid": os.getpid(),
                 "versions": _versions(), **manifest}
            if m.get("job") is None:
                m.pop("job", None)
            return json.dumps(m, indent=2, default=_json_default)

        files = {"problem.toml": lambda _: _toml(problem_document(spec, spec.algorithm))} if spec else {}
        return self._new_folder(base_id, {**files, "run.json": text})

    def create(self, spec, settings, backend_name, name=None, status="running", job=None):
        """A new run folder: manifest, exact problem, evaluation log header."""
        doc = problem_document(spec, settings)
        problem_text = _toml(doc)
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
        header = ",".join(["generation", *spec.var_names, *metric_names(spec.vehicle), "feasible", "reason"])

        def manifest(run_id):
            return json.dumps({
                "id": run_id, "kind": "run", "name": name or spec.name, "problem": spec.name,
                "problem_file": spec.file, "status": status, "created": _now(), "updated": _now(),
                "seed": settings.seed, "algorithm": asdict(settings), "backend": backend_name,
                "versions": _versions(), "problem_hash": hashlib.sha256(problem_text.encode()).hexdigest(),
                "pid": os.getpid(), "objectives": list(spec.objectives),
                "constraints": [asdict(c) for c in spec.constraints],
                "progress": {"generation": 0, "evaluations": 0, "feasible": 0, "hypervolume": 0.0,
                             "elapsed": 0.0},
                "error": None, **({"job": job} if job else {}),
            }, indent=2)

        return self._new_folder(name or safe_id(f"{spec.name}-{stamp}-s{settings.seed}"), {
            "problem.toml": lambda _: problem_text, "evaluations.csv": lambda _: header + "\n",
            "run.json": manifest})


# ------------------------------------------------------------------ the job queue

QUEUE_LIMIT = 1000
ENDED = ("completed", "failed", "cancelled")


class QueueFull(RunError):
    """The queue holds its maximum number of waiting jobs."""


class IdempotencyConflict(RunError):
    """An idempotency key sent again with a different request."""


class JobStateError(RunError):
    """A job control (cancel, resume) that the job's status does not allow."""


@contextlib.contextmanager
def _flock(path, wait=True):
    """Hold an exclusive ``flock`` on ``path`` (freed by any death of its holder); with
    ``wait=False``, BlockingIOError when another process holds it."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        yield


def _queue_lock(root):
    return _flock(Path(root) / ".queue.lock")


def _jobs(store):
    """Manifests of every job (a full scan: for idempotency keys and the start-up check)."""
    return [m for m in store.list() if "job" in m]


# The queue's index, so that workers polling it read a folder listing, not every manifest:
# runs/.jobs/queued/<queued_ns>.<id> (empty, sorted = queue order) and
# runs/.jobs/running/<id> (the heartbeat of the job's worker: pid and time).

def _index(root, part):
    folder = Path(root) / ".jobs" / part
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _queued(store):
    """(marker path, run id) of the queued jobs, oldest first."""
    out = []
    for path in sorted(_index(store.root, "queued").iterdir()):
        ns, sep, run_id = path.name.partition(".")
        if sep and ns.isdigit():
            out.append((path, run_id))
    return out


def _mark_queued(store, run_id, queued_ns):
    write_atomic(_index(store.root, "queued") / f"{queued_ns:020d}.{run_id}", "")


def _unmark_queued(store, run_id):
    for path, rid in _queued(store):
        if rid == run_id:
            path.unlink(missing_ok=True)


def enqueue(store, create, workers=None, idempotency_key=None, request_hash=None, limit=None):
    """Add a job to the queue; ``create(job)`` makes its folder (status ``queued``).

    Returns ``(run, created)``: with an ``idempotency_key`` already used by the same
    request, the existing job and False. Raises QueueFull or IdempotencyConflict."""
    with _queue_lock(store.root):
        if idempotency_key is not None:
            for m in _jobs(store):
                if m["job"].get("idempotency_key") == idempotency_key:
                    if m["job"].get("request_hash") != request_hash:
                        raise IdempotencyConflict(
                            f"idempotency key {idempotency_key!r} was used for job {m['id']!r} with a "
                            f"different request")
                    return store.open(m["id"]), False
        _check_room(store, limit)
        job = {"queued_ns": time.time_ns(), "workers": workers, "idempotency_key": idempotency_key,
               "request_hash": request_hash, "restarts": 0}
        run = create(job)
        _mark_queued(store, run.id, job["queued_ns"])
        return run, True


def _check_room(store, limit=None):
    limit = QUEUE_LIMIT if limit is None else limit
    waiting = len(_queued(store))
    if waiting >= limit:
        raise QueueFull(f"the queue holds {waiting} waiting jobs (at most {limit}); try again later")


def submit_run(spec, algorithm=None, name=None, workers=None, idempotency_key=None, request_hash=None,
               root=None):
    """Queue a run of ``spec`` for the service's workers, validated as :func:`start_run`
    validates (algorithm settings, algorithm against problem). Returns ``(run, created)``."""
    from .parallel import SerialBackend

    settings = spec.algorithm.overridden(algorithm)
    settings.validated()
    optimize.build(settings, SuspensionProblem(spec, SerialBackend()))
    store = RunStore(root)
    return enqueue(store, lambda job: store.create(spec, settings, "pending", name, status="queued", job=job),
                   workers, idempotency_key, request_hash)


@contextlib.contextmanager
def service_lock(root):
    """Held by the one ``moo serve`` of a run store for its lifetime (freed by any death)."""
    try:
        with _flock(Path(root) / ".service.lock", wait=False):
            yield
    except BlockingIOError:
        raise RunError(f"another `moo serve` is serving the run store {root}") from None


def claim_next(store):
    """Take the oldest queued job (status → running, pid → this process), or None."""
    with _queue_lock(store.root):
        for marker, run_id in _queued(store):
            marker.unlink(missing_ok=True)
            try:
                run = store.open(run_id)
                if run.manifest()["status"] != "queued":
                    continue  # a marker left by a kill between two writes
            except (RunError, json.JSONDecodeError):
                continue
            run.update(status="running", pid=os.getpid(), started=_now())
            run.beat()
            return run
    return None


def heartbeats(store):
    """(pid, age in s) of every running job's heartbeat."""
    out = []
    for path in _index(store.root, "running").iterdir():
        try:
            beat = json.loads(path.read_text())
            out.append((int(beat["pid"]), time.time() - float(beat["time"])))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return out


def end_job(run):
    """The job's worker is done with it (whatever its status): drop its heartbeat."""
    run.heartbeat_path.unlink(missing_ok=True)


def cancel_job(store, run_id):
    """Cancel a job: a queued one at once, a running one at its next generation boundary."""
    with _queue_lock(store.root):
        run = store.open(run_id)
        m = run.manifest()
        status = m["status"]
        if "job" not in m and status == "running":
            raise JobStateError(f"run {run_id!r} is executed by process {m.get('pid')} outside the service "
                                f"(`moo run`); stop it there (Ctrl-C)")
        if status in ("queued", "interrupted"):  # no worker holds it (claims take this lock)
            _unmark_queued(store, run_id)
            return run.update(status="cancelled")
        if status == "running":
            run.request_cancel()
            return run.manifest()
        raise JobStateError(f"run {run_id!r} is {status}; only queued, running or interrupted runs can be "
                            f"cancelled")


def requeue_job(store, run_id):
    """Put a cancelled, interrupted or failed job back at the end of the queue; it resumes
    from its checkpoint."""
    with _queue_lock(store.root):
        run = store.open(run_id)
        m = run.manifest()
        if m.get("kind", "run") not in ("run", "sweep"):
            raise JobStateError(f"{run_id!r} is a {m['kind']} study; only runs and sweeps are resumed")
        if m["status"] not in ("cancelled", "interrupted", "failed"):
            raise JobStateError(f"run {run_id!r} is {m['status']}; only cancelled, interrupted or failed "
                                f"runs can be resumed")
        _check_room(store)
        (run.folder / "cancel").unlink(missing_ok=True)
        job = {**m.get("job", {"workers": None, "restarts": 0}), "queued_ns": time.time_ns()}
        m = run.update(status="queued", error=None, job=job)
        _mark_queued(store, run_id, job["queued_ns"])
        return m


def worker_alive(pid):
    """Whether ``pid`` is a live job worker (not a zombie, not a reused pid)."""
    if not _alive(pid):
        return False
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return b"moo.service.worker" in fh.read() or pid == os.getpid()
    except OSError:
        return True  # no /proc: trust the pid


def recover_jobs(store, full=False):
    """Re-queue the jobs a dead worker left: marked running, their worker process gone.
    With ``full`` (at start-up, and when a worker process ended) every job's manifest is
    read, and interrupted jobs (a worker stopped by a signal) are re-queued too. They are
    marked ``interrupted``, then queued in their old place, and resume from their
    checkpoints. A live worker keeps its job (:class:`~moo.service.pool.WorkerPool` kills
    a worker whose heartbeat stopped, and its job comes back here). Returns the ids
    re-queued."""
    out = []
    with _queue_lock(store.root):
        beats = {p.name for p in _index(store.root, "running").iterdir() if not p.name.startswith(".")}
        marked = {run_id for _, run_id in _queued(store)}
        candidates = {m["id"]: m for m in _jobs(store)} if full else {}
        for run_id in beats - set(candidates):
            try:
                candidates[run_id] = store.open(run_id).manifest()
            except (RunError, json.JSONDecodeError):
                (_index(store.root, "running") / run_id).unlink(missing_ok=True)
        for run_id, m in candidates.items():
            run = Run(store.root / run_id)
            status = m["status"]
            if status == "running" and not worker_alive(m.get("pid")):
                m = run.manifest()  # read again: the worker may have ended the job, then died
                status = m["status"]
                if status == "running":
                    run.update(status="interrupted", error="its worker process stopped")
                    status = "interrupted"
            if status == "interrupted" and "job" in m:
                job = {**m["job"], "restarts": m["job"].get("restarts", 0) + 1}
                run.update(status="queued", job=job)
                _mark_queued(store, run_id, job["queued_ns"])
                out.append(run_id)
            elif status == "queued" and run_id not in marked:  # killed between folder and marker
                _mark_queued(store, run_id, m["job"]["queued_ns"])
            if status != "running":
                end_job(run)
    return out


# ------------------------------------------------------------------ running

class _State:
    """What a checkpoint holds besides the algorithm."""

    def __init__(self, objectives):
        self.objectives = objectives
        self.tracker = optimize.HypervolumeTracker()
        self.front = None  # DataFrame of the feasible non-dominated rows so far
        self.least_infeasible = None  # (violation, row dict)
        self.feasible = 0
        self.evaluations = 0
        self.log_length = 0
        self.elapsed = 0.0
        self.hypervolume = 0.0
        self.generation = 0


def _rows(problem, batches, generation):
    frames = []
    names = metric_names(problem.spec.vehicle)
    for X, metrics, feasible, reason in batches:
        df = pd.DataFrame(X, columns=problem.var_names)
        df.insert(0, "generation", generation)
        df = pd.concat([df, pd.DataFrame({k: metrics[k] for k in names})], axis=1)
        df["feasible"] = feasible
        df["reason"] = reason
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else None


def _violation(problem, df):
    from .problem import objectives_and_constraints

    metrics = {c: df[c].to_numpy() for c in df.columns}
    _, G = objectives_and_constraints(metrics, list(df["reason"]), problem.objective_names, problem._limits)
    return np.clip(G, 0, None).sum(axis=1) if G.size else np.zeros(len(df))


def _advance_state(state, problem, rows):
    state.evaluations += len(rows)
    feas = rows[rows["feasible"].to_numpy(bool)]
    state.feasible += len(feas)
    pool = feas if state.front is None else pd.concat([state.front, feas], ignore_index=True)
    if len(pool):
        F = pool[state.objectives].to_numpy(float)
        state.front = pool.iloc[optimize.nondominated(F)].reset_index(drop=True)
        state.hypervolume = state.tracker(state.front[state.objectives].to_numpy(float),
                                          feas[state.objectives].to_numpy(float))
    if len(feas) < len(rows):
        bad = rows[~rows["feasible"].to_numpy(bool)]
        v = _violation(problem, bad)
        i = int(np.argmin(v))
        if state.least_infeasible is None or v[i] < state.least_infeasible[0]:
            state.least_infeasible = (float(v[i]), bad.iloc[i].to_dict())


def _progress(state):
    return {"generation": state.generation, "evaluations": state.evaluations, "feasible": state.feasible,
            "hypervolume": state.hypervolume, "elapsed": round(state.elapsed, 3)}


def execute(run, algorithm, problem, state, on_progress=None, should_stop=lambda: False):
    """The generation loop with its bookkeeping: log, front, checkpoint, manifest."""
    t0 = time.perf_counter() - state.elapsed
    last_front = [-np.inf]

    def on_generation(alg):
        state.generation += 1
        rows = _rows(problem, problem.drain(), state.generation)
        if rows is not None:
            _advance_state(state, problem, rows)
            state.log_length = run.append_rows(rows)
        state.elapsed = time.perf_counter() - t0
        # front.csv is a view of the checkpointed archive: refreshed at most once a second
        # while running, and always after the last generation.
        if state.front is not None and (state.elapsed - last_front[0] >= 1.0 or not alg.has_next()):
            run.write_front(state.front)
            last_front[0] = state.elapsed
        # The progress line goes first: a kill before the checkpoint leaves a line that the
        # resume cuts and writes again, never a generation without its line.
        run.append_progress(_progress(state))
        run.save_checkpoint({"algorithm": alg, "state": state})
        run.update(progress=_progress(state), least_infeasible=_least(state))
        if on_progress:
            on_progress(_progress(state))

    optimize.run_generations(algorithm, on_generation, should_stop)
    return state


def _least(state):
    if state.least_infeasible is None:
        return None
    v, row = state.least_infeasible
    return {"violation": v, "design": {k: row[k] for k in row if k != "generation"}}


def start_run(problem, algorithm=None, workers=None, dask=None, name=None, root=None, on_progress=None,
              operating=None, should_stop=lambda: False):
    """Create a run and execute it to the end.

    Parameters
    ----------
    problem : path or ProblemSpec
    algorithm : dict, optional
        Overrides of the problem's ``[algorithm]`` (name, pop, gen, evaluations, seed, …).
    workers, dask : optional
        Parallel evaluation (see :mod:`moo.parallel`).
    name : str, optional
        Run id to use (a safe folder name).
    root : path, optional
        Run store folder.
    operating : dict, optional
        ``speed``, ``eccentricity``, ``track_class`` overrides.

    Returns
    -------
    Run
    """
    spec = as_spec(problem, **(operating or {}))
    settings = spec.algorithm.overridden(algorithm)
    settings.validated()
    backend = make_backend(workers, dask)  # fails before any folder exists
    try:
        prob = SuspensionProblem(spec, backend)
        algo = optimize.build(settings, prob)  # validates the algorithm against the problem
        run = RunStore(root).create(spec, settings, backend.name, name)
        with run.locked():
            return _drive(run, algo, prob, _State(list(spec.objectives)), on_progress, should_stop)
    finally:
        backend.close()


def resume_run(run_id, workers=None, dask=None, root=None, on_progress=None, should_stop=lambda: False,
               stopped="interrupted"):
    """Continue an interrupted, failed or killed run from its last checkpoint.

    The algorithm's random generator is restored from the checkpoint, so the run ends
    with exactly the result an uninterrupted run would have reached. A queued job starts
    here too (it has no checkpoint yet). ``stopped`` is the status when ``should_stop``
    ends the run early.
    """
    run = RunStore(root).open(run_id)
    m = run.manifest()
    if m["status"] in FINAL:
        raise RunError(f"run {run_id!r} is {m['status']}; there is nothing to resume")
    if m["status"] == "running" and _alive(m.get("pid")) and m.get("pid") != os.getpid():
        raise RunError(f"run {run_id!r} is still running (pid {m['pid']})")
    backend = make_backend(workers, dask)
    try:
        with run.locked():
            return _resume_locked(run, m, backend, on_progress, should_stop, stopped)
    finally:
        backend.close()


def _resume_locked(run, m, backend, on_progress, should_stop, stopped):
    _remove_temporaries(run.folder)
    spec = run.spec()
    settings = AlgorithmSettings(**m["algorithm"])
    checkpoint = run.load_checkpoint()
    if checkpoint is None:  # killed before its first generation completed
        run.cut_log(_header_length(run))
        prob = SuspensionProblem(spec, backend)
        algo, state = optimize.build(settings, prob), _State(list(spec.objectives))
    else:
        algo, state = checkpoint["algorithm"], checkpoint["state"]
        prob = algo.problem
        prob.backend = backend
        run.cut_log(state.log_length)
    run.cut_progress(state.generation)
    run.update(status="running", pid=os.getpid(), error=None, backend=backend.name)
    return _drive(run, algo, prob, state, on_progress, should_stop, stopped)


def _header_length(run):
    with open(run.folder / "evaluations.csv", "rb") as fh:
        return len(fh.readline())


def _drive(run, algo, prob, state, on_progress, should_stop, stopped="interrupted"):
    main = threading.current_thread() is threading.main_thread()  # only it may set handlers
    previous = signal.getsignal(signal.SIGTERM) if main else None
    if previous is signal.SIG_DFL:  # a polite kill marks the run interrupted
        signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        with run.marking_failures():
            try:
                execute(run, algo, prob, state, on_progress, should_stop)
            finally:  # the throttled front view may lag by up to a second
                if state.front is not None:
                    run.write_front(state.front)
    finally:
        if previous is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, previous)
    done = not algo.has_next()
    extra = {"slsqp": getattr(algo, "results", None)} if hasattr(algo, "results") else {}
    run.update(status="completed" if done else stopped, **extra)
    return run


def _alive(pid):
    """Whether process ``pid`` exists and is not a zombie (a killed worker not yet reaped)."""
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True
