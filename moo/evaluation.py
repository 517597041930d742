"""Design vectors of a problem → every metric, feasibility and reason (``moo.evaluate``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .dynamics.metrics import evaluate_vehicle, metric_names, metric_unit
from .dynamics.vehicle import stage_values
from .spec import ProblemSpec, load_problem_spec, wire_diameter_limit


def as_spec(problem, speed=None, eccentricity=None, track_class=None):
    """A :class:`ProblemSpec` from a path or a spec, at an optional other operating point."""
    spec = problem if isinstance(problem, ProblemSpec) else load_problem_spec(Path(problem))
    if speed is None and eccentricity is None and track_class is None:
        return spec
    return spec.with_operating(speed, eccentricity, track_class)


def design_matrix(spec, X):
    """(n, n_var) float array from an array or a DataFrame with the variable names.

    DataFrame columns not named are filled from :meth:`ProblemSpec.default_design`;
    columns that are neither variables nor metrics are an error.
    """
    names = spec.var_names
    if isinstance(X, pd.DataFrame):
        allowed = set(names) | set(metric_names(spec.vehicle)) | {"feasible", "reason", "generation"}
        unknown = [c for c in X.columns if c not in allowed]
        if unknown:
            raise ValueError(f"{spec.file}: unknown design variable(s) {unknown}; expected {names}")
        default = spec.default_design()
        return np.column_stack([X[c].to_numpy(float) if c in X else np.full(len(X), default[c])
                                for c in names])
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.ndim != 2 or X.shape[1] != len(names):
        raise ValueError(f"{spec.file}: expected designs of shape (n, {len(names)}) for {names}, "
                         f"got {np.shape(X)}")
    return X


def evaluate_arrays(spec, X, chunk=1000):
    """Evaluate designs; the array form behind :func:`evaluate`.

    Returns
    -------
    metrics : dict[str, ndarray]
        Every metric (SI), (n,) each.
    feasible : ndarray (n,), bool
        Physically valid and every constraint met.
    reason : list[str]
        Empty where feasible; otherwise every cause, joined by "; ".
    """
    X = design_matrix(spec, X)
    n = len(X)
    reasons = [[] for _ in range(n)]
    # Non-physical values are infeasible; they are evaluated at a stand-in design (to keep
    # the batch whole) whose metrics are then blanked, so no row shows another's numbers.
    X_eval = X.copy()
    nonphysical = np.zeros(n, dtype=bool)
    for j, v in enumerate(spec.variables):
        bad = ~np.isfinite(X[:, j]) | (X[:, j] <= 0)
        D = wire_diameter_limit(spec.vehicle, v.path)
        if D is not None:
            bad |= X[:, j] >= D
        for i in np.flatnonzero(bad):
            reasons[i].append(f"{v.name} = {X[i, j]:g} {v.unit} is not a physical value".replace("  ", " "))
        X_eval[bad, j] = 0.5 * (v.lower + v.upper)
        nonphysical |= bad
    values = stage_values(spec.vehicle, {v.path: X_eval[:, j] for j, v in enumerate(spec.variables)}, n)
    op = spec.operating
    metrics, valid, why = evaluate_vehicle(spec.vehicle, values, op.speed, op.eccentricity,
                                           op.spectrum(), spec.analysis, chunk=chunk)
    for k in metrics:
        metrics[k][nonphysical] = np.nan
    valid &= ~nonphysical
    for i in np.flatnonzero(~valid & ~nonphysical):
        reasons[i].append(why[i])
    for c in spec.constraints:
        value = metrics[c.metric]
        for limit, over, sign in ((c.max, value > c.max if c.max is not None else None, ">"),
                                  (c.min, value < c.min if c.min is not None else None, "<")):
            if limit is None:
                continue
            for i in np.flatnonzero(over & valid):
                reasons[i].append(f"{c.metric} {format_value(c.metric, value[i])} {sign} "
                                  f"{format_value(c.metric, limit)}")
    reason = ["; ".join(r) for r in reasons]
    feasible = np.array([not r for r in reason])
    return metrics, feasible, reason


def evaluate(problem, X, *, speed=None, eccentricity=None, track_class=None):
    """Evaluate designs of a problem: one row per design.

    Parameters
    ----------
    problem : str, Path or ProblemSpec
        A problem TOML file or a loaded problem.
    X : array_like (n, n_var) or DataFrame
        Designs, columns in the order of the problem's ``[design]`` table (SI units), or
        a DataFrame with the variable names (missing ones take the default design).
    speed, eccentricity, track_class : optional
        Operating overrides: m/s, m, track class.

    Returns
    -------
    DataFrame
        The design variables, every metric (SI units, see ``metric_unit``),
        ``feasible`` and ``reason``.
    """
    spec = as_spec(problem, speed, eccentricity, track_class)
    Xm = design_matrix(spec, X)
    metrics, feasible, reason = evaluate_arrays(spec, Xm)
    df = pd.DataFrame(Xm, columns=spec.var_names)
    df = pd.concat([df, pd.DataFrame({k: metrics[k] for k in metric_names(spec.vehicle)})], axis=1)
    df["feasible"] = feasible
    df["reason"] = reason
    return df


DISPLAY = {"Pa": ("MPa", 1e-6), "m": ("mm", 1e3)}


def format_value(metric, value):
    """A metric value with its unit, in the unit engineers read (MPa, mm)."""
    unit = metric_unit(metric)
    shown, scale = DISPLAY.get(unit, (unit, 1.0))
    text = f"{value * scale:.4g}"
    return text if shown == "-" else f"{text} {shown}"


def acceleration_psd(spec, design, f, weighting=None):
    """Car-body acceleration PSDs of one design at every evaluation point.

    Parameters
    ----------
    spec : ProblemSpec
    design : dict or array_like
        Variable name → value (SI), or a vector in ``[design]`` order.
    f : array_like
        Frequencies, Hz.
    weighting : str, optional
        "wk", "wd" or "wk-asymptotic" to apply |W(f)|²; None for unweighted.

    Returns
    -------
    dict[str, ndarray]
        Point name → S_a(f) in (m/s²)²/Hz.
    """
    from .dynamics.comfort import WEIGHTINGS
    from .dynamics.grid import FrequencyGrid
    from .dynamics.response import frequency_response
    from .dynamics.vehicle import assemble

    x = np.array([design[n] for n in spec.var_names]) if isinstance(design, dict) else np.asarray(design, float)
    values = stage_values(spec.vehicle, {v.path: x[None, j] for j, v in enumerate(spec.variables)}, 1)
    op = spec.operating
    asm = assemble(spec.vehicle, values, op.speed, op.eccentricity)
    f = np.asarray(f, dtype=float)
    sp = op.spectrum()
    H, _, _ = frequency_response(asm.M, asm.C, asm.K, asm.inputs, asm.delays, asm.point_rows,
                                 np.zeros((len(asm.point_rows), len(asm.delays))),
                                 FrequencyGrid(f, np.ones_like(f)))
    S = np.abs(H[0]) ** 2 * sp.temporal_psd_hz(f, op.speed) * (2 * np.pi * f) ** 4
    if weighting is not None:
        S = S * WEIGHTINGS[weighting](f)
    return dict(zip(spec.vehicle.points, S))
