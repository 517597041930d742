"""Optimization runs and the run store: kill/resume, backends, algorithms, bad input, CLI.

Every assertion is against a fact that does not come from the code under test: the
problem files (variables, objectives, the 500 MPa limit), the definition of a
non-dominated set, a fresh evaluation of a stored design, an uninterrupted run with the
same seed, or what a file system listing shows.
"""

from __future__ import annotations

import io
import json
import os
import random
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import moo
from moo import cli
from moo.parallel import BackendError, make_backend
from moo.runs import RunError, RunStore, resume_run, start_run, write_atomic
from moo.spec import SpecError

ROOT = Path(__file__).resolve().parents[1]
NSGA = "problems/younesian2009.toml"
GA = "problems/younesian2009-ga.toml"
MOO = str(Path(sys.executable).with_name("moo"))
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")

_doc = tomllib.loads((ROOT / NSGA).read_text())
VARS = list(_doc["design"])                       # c_p, c_s, d_p, d_s
OBJECTIVES = _doc["objectives"]["minimize"]       # aw_max, tau_rms_total_max
LIMIT_METRIC = _doc["constraints"][0]["metric"]   # tau_peak_max
LIMIT = _doc["constraints"][0]["max"]             # 500e6 Pa
GA_OBJECTIVES = tomllib.loads((ROOT / GA).read_text())["objectives"]["minimize"]
assert LIMIT == 500e6 and LIMIT_METRIC == "tau_peak_max" and GA_OBJECTIVES == ["aw_max"]

KILLED = ["--pop", "40", "--gen", "30", "--seed", "3"]
POP, GEN = 40, 30


# ------------------------------------------------------------------ helpers

def read_csv(path_or_bytes):
    src = io.BytesIO(path_or_bytes) if isinstance(path_or_bytes, bytes) else path_or_bytes
    return pd.read_csv(src, keep_default_na=False, dtype={"reason": str})


def read_log(path):
    """The complete lines of an evaluations log, and any partial last line (bytes)."""
    raw = Path(path).read_bytes()
    cut = raw.rfind(b"\n") + 1
    return read_csv(raw[:cut]), raw[cut:]


def check_log(log, pop, at_least):
    """Generations 1..G all present and contiguous, G ≥ at_least (the generations known
    complete); no generation has more designs than the population, and the first, once
    complete, has all of them. (A generation past ``at_least`` may be cut short: a hard
    kill can stop an append part-way.)"""
    gens = log["generation"].to_numpy()
    assert np.all(np.diff(gens) >= 0), "generations out of order"
    present = np.unique(gens)
    assert present.tolist() == list(range(1, len(present) + 1)), present
    assert len(present) >= at_least
    counts = log.groupby("generation").size()
    if at_least >= 1:
        assert counts.loc[1] == pop
    assert counts.max() <= pop
    return len(present)


def check_feasibility(log):
    """feasible ⇔ no reason; feasible ⇒ within the stress limit; over the limit ⇒ infeasible."""
    feasible = log["feasible"].to_numpy(bool)
    assert np.array_equal(feasible, (log["reason"] == "").to_numpy())
    tau = log[LIMIT_METRIC].to_numpy(float)
    assert np.all(tau[feasible] <= LIMIT)
    assert not feasible[tau > LIMIT].any()


def nondominated_mask(F):
    F = np.asarray(F, float)
    return np.array([not np.any(np.all(F <= f, axis=1) & np.any(F < f, axis=1)) for f in F], bool)


def designs(df):
    return {tuple(r) for r in df[VARS].to_numpy(float)}


def check_front(front, log, objectives, logged=True):
    """The front is exactly the feasible non-dominated set of every logged design.

    With ``logged=False`` the front may hold designs of a generation the log does not have
    yet (a run stopped between the two): it must then be the non-dominated set of the log
    and itself together."""
    assert len(front) > 0
    assert front["feasible"].all()
    assert (front[LIMIT_METRIC] <= LIMIT).all()
    assert not front.duplicated(VARS).any(), "the same design twice on the front"
    assert nondominated_mask(front[objectives]).all()
    if logged:
        assert designs(front) <= designs(log)
    pool = pd.concat([log[log["feasible"].to_numpy(bool)], front], ignore_index=True).drop_duplicates(VARS)
    expected = pool[nondominated_mask(pool[objectives])]
    assert designs(front) == designs(expected)


def store_listing(store):
    """Everything in the store, hidden entries (.creating-*, temporaries) included."""
    store = Path(store)
    return sorted(p.name for p in store.iterdir()) if store.exists() else []


def temporaries(folder):
    return [p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp") or p.name.startswith(".")]


def manifest(folder):
    try:
        return json.loads((Path(folder) / "run.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def generation(folder):
    m = manifest(folder)
    return m["progress"]["generation"] if m else -1


def spawn(args, log_to):
    with open(log_to, "ab") as fh:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([MOO, *map(str, args)], cwd=ROOT, env=ENV, stdout=fh, stderr=fh)


def wait_until(cond, proc, timeout=60, pause=0.002):
    """True once cond() holds; False if the process ended first."""
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            return cond()
        if time.monotonic() - t0 > timeout:
            proc.kill()
            proc.wait()
            pytest.fail("timed out waiting for the run")
        if pause:
            time.sleep(pause)
    return True


def run_cli(argv, capsys):
    """``moo ARGV`` in this process: (exit code, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """An uninterrupted ``moo run`` (subprocess, one BLAS thread) of the killed runs' settings."""
    store = tmp_path_factory.mktemp("clean")
    r = subprocess.run([MOO, "run", NSGA, *KILLED, "--name", "clean", "--runs-dir", str(store)],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return store / "clean"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A finished small NSGA-II run (in this process)."""
    store = tmp_path_factory.mktemp("small")
    run = start_run(NSGA, algorithm={"pop": 20, "gen": 8, "seed": 4}, name="small", root=store)
    return run


def assert_same_result(folder, reference):
    for name in ("front.csv", "evaluations.csv"):
        assert (Path(folder) / name).read_bytes() == (Path(reference) / name).read_bytes(), name
    for f in (folder, reference):
        assert manifest(f)["status"] == "completed"


# ------------------------------------------------------------------ 1. kill and resume

@pytest.mark.slow
def test_kill_and_resume_matches_uninterrupted_run(tmp_path, clean):
    store = tmp_path / "runs"
    folder = store / "killed"
    proc = spawn(["run", NSGA, *KILLED, "--name", "killed", "--runs-dir", store], tmp_path / "out.txt")
    assert wait_until(lambda: manifest(folder) is not None, proc)
    # A run whose process is alive cannot be resumed from under it.
    if proc.poll() is None:
        with pytest.raises(RunError, match="still running"):
            resume_run("killed", root=store)
    assert wait_until(lambda: generation(folder) >= 8, proc), "the run ended before generation 8"
    proc.kill()
    proc.wait()

    m = manifest(folder)
    assert m["status"] == "running"  # SIGKILL: no chance to say otherwise
    g = m["progress"]["generation"]
    assert 8 <= g < GEN
    log, partial = read_log(folder / "evaluations.csv")
    assert list(log.columns[:5]) == ["generation", *VARS]
    check_log(log, POP, at_least=g)
    # The manifest is written after the log: its counts match the log's first g generations.
    assert (log["generation"] <= g).sum() == m["progress"]["evaluations"]
    assert not partial or log["generation"].max() >= g
    check_feasibility(log)

    r = subprocess.run([MOO, "resume", "killed", "--runs-dir", str(store)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "completed" in r.stdout
    assert_same_result(folder, clean)
    assert temporaries(folder) == []

    log = read_csv(folder / "evaluations.csv")
    assert check_log(log, POP, at_least=GEN) == GEN
    m = manifest(folder)
    assert m["progress"]["generation"] == GEN and m["progress"]["evaluations"] == len(log)
    check_front(read_csv(folder / "front.csv"), log, OBJECTIVES)


@pytest.mark.slow
def test_kills_at_many_moments(tmp_path, clean):
    """Hard kills at different moments of a generation (before the first checkpoint, between
    the log append and the checkpoint, at random), a polite SIGTERM, a torn last line, and
    resumes on different backends: the result is the uninterrupted run's, byte for byte."""
    store = tmp_path / "runs"
    folder = store / "k"
    logf = folder / "evaluations.csv"
    ckpt = folder / "checkpoint.pkl"
    out = tmp_path / "out.txt"
    rng = random.Random(20240901)
    seen = set()

    def log_size():
        try:
            return logf.stat().st_size
        except FileNotFoundError:
            return -1

    def log_ahead_of_checkpoint():
        """The last append is newer than the checkpoint (or there is none yet)."""
        return not ckpt.exists() or ckpt.stat().st_mtime_ns < logf.stat().st_mtime_ns

    def after_kill(proc, label):
        proc.wait()
        m = manifest(folder)
        log, partial = read_log(logf)
        g = m["progress"]["generation"]
        if len(log):
            check_log(log, POP, at_least=g)
        assert (log["generation"] <= g).sum() == m["progress"]["evaluations"]
        if partial or (len(log) and (log["generation"] > g).sum() % POP):
            seen.add("in the middle of an append")
        if len(log) and log["generation"].max() > g and log_ahead_of_checkpoint():
            seen.add("between append and checkpoint")
        if not ckpt.exists():
            seen.add("before the first checkpoint")
        seen.add(label)
        return m

    # (a) Killed right after its first generation reached the log: no checkpoint yet.
    proc = spawn(["run", NSGA, *KILLED, "--name", "k", "--runs-dir", store], out)
    assert wait_until(lambda: manifest(folder) is not None, proc)
    header = log_size()
    wait_until(lambda: log_size() > header, proc, pause=0)
    proc.kill()
    m = after_kill(proc, "first append")
    assert m["status"] == "running"

    backends = [[], ["--workers", "2"]]
    for i, how in enumerate(["append window", "random", "sigterm", "append window", "torn line"]):
        proc = spawn(["resume", "k", "--runs-dir", store, *backends[i % 2]], out)
        g0 = generation(folder)
        if not wait_until(lambda: generation(folder) > g0, proc):
            break  # finished already
        if how in ("append window", "torn line"):
            # (b) the moment the next generation is appended, before its checkpoint
            size = log_size()
            if not wait_until(lambda: log_size() != size, proc, pause=0):
                break
            proc.kill()
        elif how == "random":
            time.sleep(rng.uniform(0.0, 0.15))
            proc.kill()
        else:  # (c) polite: SIGTERM marks the run interrupted
            proc.send_signal(signal.SIGTERM)
        m = after_kill(proc, how)
        if m["status"] == "completed":
            break
        if how == "sigterm":  # a polite stop also brings the front up to date
            assert m["status"] == "interrupted"
            check_front(read_csv(folder / "front.csv"), read_log(logf)[0], OBJECTIVES, logged=False)
        if how == "torn line":  # as if the kill had hit the middle of an append
            with open(logf, "ab") as fh:
                fh.write(b"99,123456.7,2")
            assert read_log(logf)[1].endswith(b"99,123456.7,2")

    print("kill moments hit:", sorted(seen))
    assert {"before the first checkpoint", "between append and checkpoint", "sigterm"} <= seen, seen
    if manifest(folder)["status"] != "completed":
        r = subprocess.run([MOO, "resume", "k", "--runs-dir", str(store)], cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    assert_same_result(folder, clean)
    assert temporaries(folder) == []
    assert store_listing(store) == ["k"]


def test_stop_and_resume_in_process(tmp_path, small):
    """A run stopped at a generation boundary ends 'interrupted' and resumes to the result
    of the uninterrupted run."""
    gens = []
    run = start_run(NSGA, algorithm={"pop": 20, "gen": 8, "seed": 4}, name="small", root=tmp_path,
                    on_progress=lambda p: gens.append(p["generation"]), should_stop=lambda: len(gens) >= 3)
    m = run.manifest()
    assert m["status"] == "interrupted" and m["progress"]["generation"] == 3 == gens[-1]
    assert check_log(read_csv(run.folder / "evaluations.csv"), 20, 3) == 3
    resume_run("small", root=tmp_path)
    assert_same_result(run.folder, small.folder)
    with pytest.raises(RunError, match="nothing to resume"):
        resume_run("small", root=tmp_path)


# ------------------------------------------------------------------ 2. backends

@pytest.mark.slow
def test_backends_give_identical_results(tmp_path):
    settings = {"pop": 20, "gen": 8, "seed": 5}
    runs = {label: start_run(NSGA, algorithm=settings, name=label, root=tmp_path, **kw)
            for label, kw in (("serial", {}), ("joblib", {"workers": 2}), ("dask", {"dask": "local"}))}
    backends = {k: r.manifest()["backend"] for k, r in runs.items()}
    assert backends["serial"] == "serial" and "2" in backends["joblib"] and "dask" in backends["dask"]
    for label in ("joblib", "dask"):
        assert_same_result(runs[label].folder, runs["serial"].folder)
    log = read_csv(runs["serial"].folder / "evaluations.csv")
    assert check_log(log, 20, 8) == 8
    # A population smaller than twice the workers (4 designs on 3 workers) as well.
    spec = moo.load_problem_spec(NSGA)
    X = log[VARS].to_numpy(float)[:4]
    serial = make_backend().evaluate(spec, X)
    loky = make_backend(3)
    try:
        parallel = loky.evaluate(spec, X)
    finally:
        loky.close()
    assert serial[2] == parallel[2] and np.array_equal(serial[1], parallel[1])
    for k in serial[0]:
        assert np.array_equal(serial[0][k], parallel[0][k], equal_nan=True), k
    check_feasibility(log)
    check_front(read_csv(runs["serial"].folder / "front.csv"), log, OBJECTIVES)


def test_a_design_alone_evaluates_as_in_a_batch():
    rng = np.random.default_rng(0)
    X = np.column_stack([10 ** rng.uniform(4, 6, 12), 10 ** rng.uniform(4, 6, 12),
                         rng.uniform(0.03, 0.07, 12), rng.uniform(0.03, 0.07, 12)])
    batch = moo.evaluate(NSGA, X)
    alone = pd.concat([moo.evaluate(NSGA, X[i:i + 1]) for i in range(len(X))], ignore_index=True)
    pd.testing.assert_frame_equal(alone, batch, check_exact=True)


# ------------------------------------------------------------------ 3. GA

def test_ga_best_design_is_feasible_and_reproducible(tmp_path):
    run = start_run(GA, algorithm={"pop": 20, "gen": 10, "seed": 2}, name="ga", root=tmp_path)
    m = run.manifest()
    assert m["status"] == "completed" and m["algorithm"]["name"] == "ga"
    log = read_csv(run.folder / "evaluations.csv")
    assert check_log(log, 20, 10) == 10
    check_feasibility(log)
    front = read_csv(run.folder / "front.csv")
    check_front(front, log, GA_OBJECTIVES)
    best = front.loc[front["aw_max"].idxmin()]
    assert best["feasible"] and best[LIMIT_METRIC] <= LIMIT
    assert best["aw_max"] == log.loc[log["feasible"], "aw_max"].min()
    again = moo.evaluate(GA, pd.DataFrame([best[VARS].to_dict()])).iloc[0]
    assert again["aw_max"] == best["aw_max"]  # evaluation is deterministic
    # (the static stresses of a design evaluated alone may differ in the last bit: see
    # test_a_design_alone_evaluates_as_in_a_batch)
    assert again[LIMIT_METRIC] == pytest.approx(best[LIMIT_METRIC], rel=1e-14)
    assert again[LIMIT_METRIC] <= LIMIT
    assert bool(again["feasible"]) and again["reason"] == ""


# ------------------------------------------------------------------ 4. SLSQP

@pytest.mark.slow
def test_slsqp_multistart(tmp_path):
    # In a child with one BLAS thread: one design at a time, threads only get in the way.
    code = ("import sys; from moo.runs import start_run; "
            "start_run(sys.argv[1], algorithm={'name': 'slsqp', 'starts': 2, 'seed': 1}, "
            "name='slsqp', root=sys.argv[2])")
    r = subprocess.run([sys.executable, "-c", code, GA, str(tmp_path)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    run = RunStore(tmp_path).open("slsqp")
    m = run.manifest()
    assert m["status"] == "completed" and m["algorithm"]["name"] == "slsqp"
    assert m["progress"]["generation"] == 2
    starts = m["slsqp"]
    assert len(starts) == 2
    bounds = _doc["design"]
    for s in starts:
        assert set(s) >= {"design", "aw_max", "feasible", "success", "message", "iterations"}
        for v in VARS:  # physical units, inside the problem's bounds
            lo, hi = bounds[v]["bounds"]
            assert lo <= s["design"][v] <= hi
        again = moo.evaluate(GA, pd.DataFrame([s["design"]])).iloc[0]
        assert again["aw_max"] == s["aw_max"]
        assert bool(again["feasible"]) == s["feasible"] == (again[LIMIT_METRIC] <= LIMIT)
    log = read_csv(run.folder / "evaluations.csv")
    assert not log.duplicated(VARS).any(), "a design evaluated twice"
    assert len(log) == m["progress"]["evaluations"]
    check_feasibility(log)
    feasible = [s for s in starts if s["feasible"]]
    front = run.front()
    if not feasible and front is None:  # reported, not hidden
        assert m["least_infeasible"] is not None
        return
    assert feasible, "SLSQP found feasible designs but no start reports one"
    check_front(front, log, GA_OBJECTIVES)
    best = min(feasible, key=lambda s: s["aw_max"])
    assert front["aw_max"].min() <= best["aw_max"]
    assert moo.evaluate(GA, pd.DataFrame([best["design"]])).iloc[0][LIMIT_METRIC] <= LIMIT


# ------------------------------------------------------------------ 5. NSGA-III

def test_nsga3_on_two_objectives(tmp_path, capsys):
    code, out, err = run_cli(["run", NSGA, "--algorithm", "nsga3", "--pop", "20", "--gen", "8",
                              "--seed", "6", "--name", "n3", "--runs-dir", tmp_path], capsys)
    assert code == 0, err
    m = manifest(tmp_path / "n3")
    assert m["status"] == "completed" and m["algorithm"]["name"] == "nsga3"
    log = read_csv(tmp_path / "n3" / "evaluations.csv")
    assert check_log(log, 20, 8) == 8
    check_feasibility(log)
    check_front(read_csv(tmp_path / "n3" / "front.csv"), log, OBJECTIVES)


# ------------------------------------------------------------------ 6. bad input

BAD_CLI = [
    (["run", NSGA, "--algorithm", "foo"], "invalid choice"),
    (["run", NSGA, "--pop", "3", "--gen", "2"], "pop"),
    (["run", NSGA, "--pop", "20", "--gen", "0"], "gen"),
    (["run", NSGA, "--pop", "20", "--evaluations", "10"], "evaluations"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--seed", "-1"], "seed"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--workers", "-1"], "--workers"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--workers", "0"], "--workers"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", "../evil"], "invalid run id"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", "a/b"], "invalid run id"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", ".."], "invalid run id"),
    (["run", NSGA, "--algorithm", "ga", "--pop", "20", "--gen", "2"], "one objective"),
    (["run", NSGA, "--algorithm", "slsqp"], "one objective"),
    (["run", GA, "--algorithm", "nsga2", "--pop", "20", "--gen", "2"], "two or more objectives"),
    (["run", GA, "--algorithm", "nsga3", "--pop", "20", "--gen", "2"], "two or more objectives"),
    (["run", NSGA, "--algorithm", "nsga3", "--pop", "8", "--gen", "2"], "reference"),
    (["run", "problems/nonexistent.toml"], "not found"),
    (["resume", "nope"], "unknown run"),
    (["resume", "../x"], "invalid run id"),
    (["resume", "small"], "nothing to resume"),
    (["show", "nope"], "unknown run"),
    (["export", "../small"], "invalid run id"),
]


@pytest.mark.parametrize("argv, message", BAD_CLI,
                         ids=[" ".join(Path(x).stem if x.startswith("problems/") else x for x in a)
                              for a, _ in BAD_CLI])
def test_bad_input_is_a_clear_error_and_leaves_no_folder(argv, message, small, capsys):
    store = small.folder.parent
    before = store_listing(store)
    outside = store_listing(store.parent)
    code, out, err = run_cli([*argv, "--runs-dir", store], capsys)
    assert code == 2
    assert message in err
    assert "Traceback" not in err
    if message != "invalid choice":  # argparse's own usage message otherwise
        assert err.startswith("error: ") and err.count("\n") == 1
    assert store_listing(store) == before == ["small"]
    assert store_listing(store.parent) == outside  # nothing beside the store either ('../evil')
    assert manifest(small.folder)["status"] == "completed"


@pytest.mark.slow
def test_unreachable_dask_scheduler(tmp_path, capsys):
    store = tmp_path / "runs"
    code, out, err = run_cli(["run", NSGA, "--pop", "20", "--gen", "2", "--dask", "tcp://127.0.0.1:1",
                              "--runs-dir", store], capsys)
    assert code == 2 and err.startswith("error: --dask tcp://127.0.0.1:1") and "Traceback" not in err
    assert store_listing(store) == []


@pytest.mark.parametrize("kwargs, error, message", [
    ({"algorithm": {"name": "foo"}}, SpecError, "unknown algorithm"),
    ({"algorithm": {"pop": 3}}, SpecError, "pop"),
    ({"algorithm": {"pop": 20, "gen": 2}, "workers": 0}, BackendError, "--workers"),
    ({"algorithm": {"pop": 20, "gen": 2}, "workers": -1}, BackendError, "--workers"),
    ({"algorithm": {"pop": 20, "gen": 2}, "workers": 1.5}, BackendError, "--workers"),
    ({"algorithm": {"pop": 20, "gen": 2}, "name": "../evil"}, RunError, "invalid run id"),
    ({"algorithm": {"name": "ga", "pop": 20, "gen": 2}}, SpecError, "one objective"),
])
def test_bad_start_run_arguments(kwargs, error, message, tmp_path):
    store = tmp_path / "runs"
    with pytest.raises(error, match=message):
        start_run(NSGA, root=store, **kwargs)
    assert store_listing(store) == []
    assert store_listing(tmp_path) in ([], ["runs"])


def test_bad_resume_arguments(tmp_path, small):
    with pytest.raises(RunError, match="unknown run"):
        resume_run("nope", root=tmp_path)
    with pytest.raises(RunError, match="invalid run id"):
        resume_run("../x", root=tmp_path)
    with pytest.raises(RunError, match="nothing to resume"):
        resume_run("small", root=small.folder.parent)
    assert store_listing(tmp_path) == []


# ------------------------------------------------------------------ 7. show, runs, export

def test_show_runs_export(small, capsys):
    store = small.folder.parent
    front = read_csv(small.folder / "front.csv")

    code, out, err = run_cli(["runs", "--runs-dir", store], capsys)
    assert code == 0, err
    line = next(l for l in out.splitlines() if l.startswith("small "))
    assert "completed" in line and "nsga2" in line

    for argv in (["show", "small"], ["show"]):  # default: the newest run
        code, out, err = run_cli([*argv, "--runs-dir", store], capsys)
        assert code == 0, err
        assert "MPa" in out and "m/s²" in out
        assert f"front: {len(front)} designs" in out
        knee = [l for l in out.splitlines() if l.startswith("knee point:")]
        assert len(knee) == 1
    # The knee (DESIGN §7): normalised by the front's ideal and nadir, the design farthest
    # from the line through the two extremes.
    F = front[OBJECTIVES].to_numpy(float)
    assert len(F) > 2
    Z = (F - F.min(axis=0)) / (F.max(axis=0) - F.min(axis=0))
    a, b = Z[Z[:, 0].argmin()], Z[Z[:, 1].argmin()]
    d = (b - a) / np.linalg.norm(b - a)
    k = front.iloc[np.argmax(np.abs(d[0] * (Z[:, 1] - a[1]) - d[1] * (Z[:, 0] - a[0])))]
    assert f"aw_max = {k['aw_max']:.4g} m/s²" in knee[0]
    assert f"tau_rms_total_max = {k['tau_rms_total_max'] * 1e-6:.4g} MPa" in knee[0]

    code, out, err = run_cli(["export", "small", "--format", "csv", "--runs-dir", store], capsys)
    assert code == 0, err
    header = out.splitlines()[0].split(",")
    assert set(VARS + OBJECTIVES + [LIMIT_METRIC, "feasible"]) <= set(header)
    assert out.encode() == (small.folder / "front.csv").read_bytes()

    code, out, err = run_cli(["export", "small", "--format", "json", "--runs-dir", store], capsys)
    assert code == 0, err

    def no_nan(name):
        raise AssertionError(f"{name} is not JSON")

    doc = json.loads(out, parse_constant=no_nan)
    assert doc["run"]["id"] == "small" and doc["run"]["status"] == "completed"
    assert len(doc["front"]) == len(front)
    for rec, (_, row) in zip(doc["front"], front.iterrows()):
        assert set(rec) == set(front.columns)
        for c in front.columns:  # the exported values are the stored ones, not rounded
            assert rec[c] == row[c], c


# ------------------------------------------------------------------ 8. atomic writes

def test_write_atomic_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "file.json"
    write_atomic(target, "one")
    write_atomic(target, b"two")
    write_atomic(target, json.dumps({"three": 3}))
    assert json.loads(target.read_text()) == {"three": 3}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.json"]

    (tmp_path / "folder").mkdir()  # cannot replace a directory by a file
    with pytest.raises(OSError):
        write_atomic(tmp_path / "folder", "x")
    with pytest.raises(TypeError):  # not text or bytes: fails mid-write
        write_atomic(target, 123)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.json", "folder"]
    assert json.loads(target.read_text()) == {"three": 3}  # the old content survives a failed write


def test_hypervolume_tracker_normalises_by_the_first_front_with_a_range():
    from moo.optimize import HypervolumeTracker

    hv = HypervolumeTracker()
    assert hv(np.array([[1.0, 5.0]])) == 0.0  # a single point: nothing to normalise by yet
    # The first front with a range sets ideal (1, 1) and nadir (3, 5): the front then
    # covers 1.1² − (area above the staircase) in normalised units.
    value = hv(np.array([[1.0, 5.0], [3.0, 1.0]]))
    assert value == pytest.approx(1.1 * 0.1 + 0.1 * 1.1 - 0.1 * 0.1)
    # Later fronts keep that normalisation: the ideal point alone fills 1.1².
    assert hv(np.array([[1.0, 1.0]])) == pytest.approx(1.21)


def test_a_run_being_executed_is_locked(tmp_path):
    from moo.runs import RunStore

    run = start_run(NSGA, {"pop": 8, "gen": 2, "seed": 1}, root=tmp_path)
    with run.locked():
        (run.folder / ".lock").write_text("1")  # pid 1 is alive: another executor
        with pytest.raises(RunError, match="being executed by process 1"):
            with RunStore(tmp_path).open(run.id).locked():
                pass
    assert not (run.folder / ".lock").exists()
