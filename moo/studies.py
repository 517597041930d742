"""Parametric sweeps of the optimum over operating conditions, and deviation studies.

A sweep re-optimizes the problem at every combination of speed, eccentricity and track
class; each condition is an independent run in the run store, and the sweep's own
folder holds its manifest and ``sweep.csv``. A deviation study scales each design
variable (and each operating parameter) of a chosen design by σ, others held, and
tabulates every metric (seed 003, Tables 3–4).
"""

from __future__ import annotations

import itertools
import os
import re

import numpy as np
import pandas as pd

from .dynamics.metrics import metric_names
from .evaluation import as_spec, evaluate
from .optimize import knee_point
from .runs import RunError, RunStore, enqueue, resume_run, start_run


MAX_VALUES = 1000  # values of one swept parameter


def parse_values(text, name):
    """'15:55:5' (start:stop:step, stop included) or '2,4,6' → list of floats."""
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            start, stop, step = parts
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            if n > MAX_VALUES:
                raise ValueError
            return [round(start + i * step, 10) for i in range(n)]
        return [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise ValueError(f"--{name} {text!r}: expected start:stop:step (stop ≥ start, step > 0, at most "
                         f"{MAX_VALUES} values) or a comma-separated list of numbers") from None


def _tag(value):
    return f"{value:g}".replace("-", "m").replace(".", "p")


def condition_id(sweep_id, speed, eccentricity, track_class):
    cls = "" if track_class is None else f"-c{track_class}"
    return f"{sweep_id}.v{_tag(speed)}-e{_tag(eccentricity)}{cls}"


# ------------------------------------------------------------------ choosing a design

def check_rule(rule):
    """A chosen-design rule: ``knee`` or ``best:<metric>``; ValueError otherwise."""
    if rule != "knee" and not re.fullmatch(r"best:.+", str(rule)):
        raise ValueError(f"--design {rule!r}: expected 'knee' or 'best:<metric>'")
    return rule


def choose(front, objectives, rule="knee"):
    """Row index of the chosen design of a front: ``knee`` (default) or ``best:<metric>``.

    With one objective the rule is always the minimum of it."""
    if front is None or not len(front):
        return None
    if len(objectives) == 1:
        return int(front[objectives[0]].to_numpy(float).argmin())
    if rule == "knee":
        return knee_point(front[list(objectives)].to_numpy(float))
    m = re.fullmatch(r"best:(.+)", rule)
    if m and m.group(1) in front.columns:
        return int(front[m.group(1)].to_numpy(float).argmin())
    raise ValueError(f"design rule {rule!r}: expected 'knee' or 'best:<metric>' with a metric of the front")


def margins(spec, row):
    """Constraint margins of a design: limit − value (SI) and as a fraction of the limit."""
    out = {}
    for c in spec.constraints:
        v = float(row[c.metric])
        if c.max is not None:
            out[f"margin:{c.metric}<= [SI]"] = c.max - v
            out[f"margin:{c.metric}<= [-]"] = 1.0 - v / c.max
        if c.min is not None:
            out[f"margin:{c.metric}>= [SI]"] = v - c.min
            out[f"margin:{c.metric}>= [-]"] = v / c.min - 1.0
    return out


# ------------------------------------------------------------------ sweeps

def _condition(args, should_stop=lambda: False):
    """Run (or resume, or keep) one condition; executed in a worker process, or here."""
    problem_file, op, overrides, run_id, root, workers, dask = args
    store = RunStore(root)
    try:
        run = store.open(run_id)
    except RunError:
        run = None
    if run is None:
        start_run(problem_file, overrides, workers=workers, dask=dask, name=run_id, root=root, operating=op,
                  should_stop=should_stop)
    elif run.manifest()["status"] != "completed":
        resume_run(run_id, workers=workers, dask=dask, root=root, should_stop=should_stop)
    return run_id


def sweep(problem, speeds, eccentricities, track_classes, algorithm=None, workers=1, dask=None,
          rule="knee", name=None, root=None, on_progress=None, sweep_id=None, should_stop=lambda: False,
          evaluation_workers=None, evaluation_dask=None):
    """Re-optimize at every combination of operating conditions.

    Parameters
    ----------
    problem : path
        Problem TOML file.
    speeds, eccentricities, track_classes : sequences
        m/s, m, track classes (None keeps the problem's value).
    algorithm : dict, optional
        Overrides of the problem's ``[algorithm]``.
    workers, dask : optional
        Conditions run in parallel: joblib processes, or a Dask scheduler.
    rule : str
        Chosen design of multi-objective fronts: ``knee`` or ``best:<metric>``.
    sweep_id : str, optional
        Resume this sweep (its finished conditions are kept).
    should_stop : callable, optional
        True cancels the sweep (status ``cancelled``): at the next generation boundary when
        the conditions run one after another, else as the conditions in flight end.
    evaluation_workers, evaluation_dask : optional
        How each population of each condition is evaluated (as ``moo run --workers/--dask``).

    Returns
    -------
    Run
        The sweep's folder; its ``sweep.csv`` has one row per condition.
    """
    store = RunStore(root)
    if sweep_id is None:
        sweep_id = plan_sweep(problem, speeds, eccentricities, track_classes, algorithm, rule, name, root).id
    sweep_run = store.open(sweep_id)
    m = sweep_run.manifest()
    if m.get("kind") != "sweep":
        raise RunError(f"{sweep_id!r} is not a sweep")
    problem = m["problem_file"] or str(sweep_run.folder / "problem.toml")  # None: stored inline
    conditions = [tuple(c) for c in m["conditions"]]
    algorithm, rule = m["overrides"], m["rule"]
    sid = sweep_run.id
    tasks = [(str(problem), {"speed": v, "eccentricity": e, "track_class": c}, algorithm,
              condition_id(sid, v, e, c), str(store.root), evaluation_workers, evaluation_dask)
             for v, e, c in conditions]
    serial = dask is None and (workers or 1) <= 1
    run_condition = (lambda t: _condition(t, should_stop)) if serial else _condition
    sweep_run.update(status="running")
    done = 0
    with sweep_run.marking_failures():
        for _ in _map(run_condition, tasks, workers, dask):
            if should_stop():  # the condition just returned may have been stopped part-way
                sweep_run.update(status="cancelled")
                return sweep_run
            done += 1
            sweep_run.update(progress={**sweep_run.manifest()["progress"], "conditions_done": done})
            if on_progress:
                on_progress(done, len(tasks))
        table = sweep_table(store, sid, problem, conditions, rule)
        sweep_run.write_table("sweep.csv", table)
    sweep_run.update(status="completed", feasible_conditions=int(table["feasible"].sum()))
    return sweep_run


def plan_sweep(problem, speeds, eccentricities, track_classes, algorithm=None, rule="knee", name=None,
               root=None, status="running", job=None):
    """Validate a sweep and create its folder (every condition checked before anything runs).

    ``problem`` is a problem file or a ProblemSpec; a spec is stored in the sweep's folder
    as ``problem.toml`` (vehicle inlined) for its conditions to read. ``status="queued"``
    with a ``job`` record makes it a job of the service's queue. Returns the Run."""
    store = RunStore(root)
    spec = as_spec(problem)
    check_rule(rule)
    if rule.startswith("best:") and rule[5:] not in metric_names(spec.vehicle):
        raise ValueError(f"--design {rule!r}: unknown metric {rule[5:]!r}")
    if track_classes and spec.operating.track_preset is not None:
        raise ValueError(f"--track-class: {spec.file} uses the track preset "
                         f"{spec.operating.track_preset!r}, which has no classes to sweep")
    classes = [int(c) for c in track_classes] if track_classes else [spec.operating.track_class]
    conditions = list(itertools.product(
        [float(v) for v in (speeds or [spec.operating.speed])],
        [float(e) for e in (eccentricities or [spec.operating.eccentricity])], classes))
    for v, e, c in conditions:  # every condition valid before anything runs
        spec.with_operating(v, e, c)
    algorithm = {k: v for k, v in (algorithm or {}).items() if v is not None}
    spec.algorithm.overridden(algorithm).validated()
    import datetime as _dt
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    base = name or f"sweep-{spec.name}-{stamp}"
    longest = max(len(condition_id(base + "-99", *c)) for c in conditions)
    if longest > 128:
        raise ValueError(f"sweep id {base!r} is too long: condition run ids would reach {longest} "
                         f"characters (at most 128)")
    inline = not isinstance(problem, (str, os.PathLike))
    sweep_run = store.create_study("sweep", base, {
        "problem": spec.name, "problem_file": None if inline else str(problem), "status": status,
        "var_names": spec.var_names,
        "conditions": conditions, "overrides": algorithm, "rule": rule,
        "algorithm": {**vars(spec.algorithm), **algorithm}, "job": job,
        "progress": {"generation": 0, "evaluations": 0, "feasible": 0, "hypervolume": 0.0,
                     "elapsed": 0.0, "conditions_done": 0, "conditions": len(conditions)}},
        spec if inline else None)
    return sweep_run


def submit_sweep(spec, speeds, eccentricities, track_classes, algorithm=None, rule="knee", name=None,
                 workers=None, idempotency_key=None, request_hash=None, root=None):
    """Queue a sweep for the service's workers. Returns ``(run, created)``."""
    store = RunStore(root)
    return enqueue(store, lambda job: plan_sweep(spec, speeds, eccentricities, track_classes, algorithm, rule,
                                                 name, root, status="queued", job=job),
                   workers, idempotency_key, request_hash)


def _map(fn, tasks, workers, dask):
    """Yield results as tasks finish: serially, with joblib (loky) or on Dask."""
    if dask is None and (workers or 1) <= 1:
        for t in tasks:
            yield fn(t)
        return
    from joblib import Parallel, delayed, parallel_config

    from .parallel import JoblibBackend

    if dask is not None:
        backend = JoblibBackend(workers or 2, dask)
        try:
            with parallel_config(backend="dask"):
                yield from Parallel(n_jobs=workers or -1, return_as="generator_unordered")(
                    delayed(fn)(t) for t in tasks)
        finally:
            backend.close()
        return
    yield from Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered")(
        delayed(fn)(t) for t in tasks)


def sweep_table(store, sweep_id, problem, conditions, rule="knee"):
    """One row per condition: the chosen (or least-infeasible) design, objectives, margins."""
    rows = []
    for v, e, c in conditions:
        run = store.open(condition_id(sweep_id, v, e, c))
        spec = run.spec()
        front = run.front()
        row = {"speed": v, "eccentricity": e, "track_class": c, "run": run.id}
        k = choose(front, list(spec.objectives), rule)
        if k is not None:
            chosen = front.iloc[k]
            row.update(feasible=True, chosen=rule if len(spec.objectives) > 1 else f"best:{spec.objectives[0]}",
                       front_size=len(front))
        else:
            li = run.manifest().get("least_infeasible") or {}
            chosen = pd.Series(li.get("design", {}))
            row.update(feasible=False, chosen="least infeasible", front_size=0)
        for name in spec.var_names:
            row[name] = float(chosen.get(name, np.nan))
        metrics = list(dict.fromkeys([*spec.objectives, *[c.metric for c in spec.constraints], "aw_max",
                                      "tau_rms_total_max", "tau_peak_max", "tau_static_max"]))
        for name in metrics:
            row[name] = float(chosen.get(name, np.nan))
        if len(chosen):
            row.update(margins(spec, chosen))
        row["reason"] = str(chosen.get("reason", ""))
        rows.append(row)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ deviation studies

def deviation(run_id, design="knee", sigmas=None, root=None, name=None):
    """Scale each design variable, then speed and eccentricity, of a run's chosen design.

    Parameters
    ----------
    run_id : str
        A completed (or at least checkpointed) optimization run.
    design : str
        ``knee``, ``best:<metric>``, a row number of the run's front, or ``baseline``
        (the problem's ``[baseline]`` design).
    sigmas : sequence of float
        Scale factors (default 0.5, 0.6, …, 1.5).

    Returns
    -------
    Run
        The study folder with ``deviation.csv``: parameter, σ, value, every metric,
        feasible, reason.
    """
    store = RunStore(root)
    run = store.open(run_id)
    spec = run.spec()
    front = run.front()
    if design == "baseline":
        base = pd.Series(spec.default_design())
    elif front is None or not len(front):
        raise RunError(f"run {run_id!r} has no feasible front to take a design from "
                       f"(use --design baseline)")
    elif re.fullmatch(r"\d+", str(design)):
        k = int(design)
        if k >= len(front):
            raise RunError(f"--design {design}: the front of {run_id!r} has {len(front)} rows (0..{len(front) - 1})")
        base = front.iloc[k]
    else:
        base = front.iloc[choose(front, list(spec.objectives), design)]
    sigmas = list(sigmas if sigmas is not None else np.round(np.arange(0.5, 1.5001, 0.1), 10))
    x0 = np.array([float(base[v]) for v in spec.var_names])
    frames = []
    for j, v in enumerate(spec.variables):
        X = np.repeat(x0[None, :], len(sigmas), axis=0)
        X[:, j] *= sigmas
        df = evaluate(spec, X)
        df.insert(0, "value", X[:, j])
        df.insert(0, "sigma", sigmas)
        df.insert(0, "parameter", v.name)
        frames.append(df)
    op = spec.operating
    for param, nominal in (("speed", op.speed), ("eccentricity", op.eccentricity)):
        for s in sigmas:
            value = nominal * s
            try:
                df = evaluate(spec, x0[None, :], **{param: value})
            except ValueError as exc:  # e.g. an eccentricity beyond the supports
                df = pd.DataFrame({n: [x0[i]] for i, n in enumerate(spec.var_names)})
                df["feasible"], df["reason"] = False, str(exc).split(": ", 2)[-1]
            df.insert(0, "value", value)
            df.insert(0, "sigma", s)
            df.insert(0, "parameter", param)
            frames.append(df)
    table = pd.concat(frames, ignore_index=True)
    study = store.create_study("deviation", name or f"{run_id}.deviation", {
        "run": run_id, "problem": spec.name, "status": "completed", "design_rule": str(design),
        "design": {v: float(base[v]) for v in spec.var_names}, "sigmas": sigmas,
        "algorithm": run.manifest()["algorithm"],
        "progress": {"generation": 0, "evaluations": len(table), "feasible": int(table["feasible"].sum()),
                     "hypervolume": 0.0, "elapsed": 0.0}})
    study.write_table("deviation.csv", table)
    return study
