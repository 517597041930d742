"""Plain-text and JSON renderings of evaluation results (no files, no plots)."""

from __future__ import annotations

import numpy as np

from .dynamics.comfort import comfort_band
from .dynamics.metrics import metric_names, metric_unit
from .evaluation import format_value


def finite_json(obj):
    """``obj`` with non-finite floats (a non-physical design's metrics) as None: strict JSON."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def chosen_json(spec, front):
    """The chosen design of a front and why (the knee rule of DESIGN §7), SI units."""
    from .studies import choose

    k = choose(front, list(spec.objectives), "knee")
    if k is None:
        return None
    objs = list(spec.objectives)
    if len(objs) == 1:
        why = f"the design of least {objs[0]}"
    elif len(objs) == 2:
        why = ("knee point of the front: with each objective scaled to [0, 1] between the front's best "
               "and worst values, the design farthest from the line joining the two extreme designs — "
               "the one where improving either objective further costs most in the other")
    else:
        why = "the design nearest the ideal point, each objective scaled to [0, 1] over the front"
    row = front.iloc[k]
    out = {"index": k, "rule": "knee", "why": why,
           "design": {v.name: float(row[v.name]) for v in spec.variables},
           "objectives": {o: float(row[o]) for o in objs},
           "constraints": {c.metric: float(row[c.metric]) for c in spec.constraints}}
    if "aw_max" in row:
        out["comfort"] = f"ISO 2631-1 Annex C: {comfort_band(float(row['aw_max']))}"
    return finite_json(out)


def _operating(spec):
    op = spec.operating
    return {"speed": op.speed, "eccentricity": op.eccentricity, "track": op.spectrum().label,
            "track_model": op.track_model, "track_class": op.track_class, "track_preset": op.track_preset}


def evaluation_json(spec, row):
    """The JSON object of ``moo evaluate --json`` for one evaluated row (SI units)."""
    names = metric_names(spec.vehicle)
    return {
        "design": {v: float(row[v]) for v in spec.var_names},
        "operating": _operating(spec),
        "metrics": {m: float(row[m]) for m in names},
        "units": {m: metric_unit(m) for m in names},
        "feasible": bool(row["feasible"]),
        "reason": row["reason"],
    }


def evaluation_table(spec, row):
    """A readable table of one design: design, operating point, metrics with units."""
    op = _operating(spec)
    lines = [f"problem   {spec.name}  ({spec.vehicle.name})",
             f"operating speed {op['speed']:g} m/s, eccentricity {op['eccentricity']:g} m, {op['track']}",
             "", "design"]
    for v in spec.variables:
        lines.append(f"  {v.name:8s} {row[v.name]:<12.6g} {v.unit:6s} ({v.path})")
    lines += ["", "metrics"]
    for m in metric_names(spec.vehicle):
        if "@" in m and m.split("@")[1] in {e.name for e in spec.vehicle.elements}:
            continue  # per-spring detail: in --json
        text = format_value(m, row[m])
        extra = f"  ISO 2631: {comfort_band(row[m])}" if m.startswith("aw") else ""
        lines.append(f"  {m:28s} {text:>14s}{extra}")
    lines += ["", "feasible  " + ("yes" if row["feasible"] else f"no: {row['reason']}"),
              "(per-spring values: --json)"]
    return "\n".join(lines)


def runs_table(manifests):
    """One line per run: id, status, progress, created."""
    if not manifests:
        return "no runs"
    lines = [f"{'id':48s} {'status':11s} {'algorithm':9s} {'gen':>5s} {'evals':>7s} {'feasible':>8s} "
             f"{'hypervol':>8s}  created"]
    for m in manifests:
        p = m.get("progress", {})
        lines.append(f"{m['id']:48s} {m['status']:11s} {m['algorithm']['name']:9s} {p.get('generation', 0):5d} "
                     f"{p.get('evaluations', 0):7d} {p.get('feasible', 0):8d} {p.get('hypervolume', 0):8.4f}  "
                     f"{m['created']}")
    return "\n".join(lines)


def _design_line(spec, row):
    return ", ".join(f"{v.name} = {row[v.name]:.4g} {v.unit}".rstrip() for v in spec.variables)


def run_summary(run, rows=20):
    """``moo show``: manifest summary, front table with units, best per objective, knee."""
    from .optimize import knee_point

    m = run.manifest()
    spec = run.spec()
    p = m["progress"]
    a = m["algorithm"]
    out = [f"run       {m['id']}  ({m['status']})",
           f"problem   {m['problem']}  hash {m['problem_hash'][:12]}",
           f"algorithm {a['name']}  pop {a['pop']}  gen {a['gen']}  seed {a['seed']}  backend {m['backend']}",
           f"progress  generation {p['generation']}, {p['evaluations']} evaluations, {p['feasible']} feasible, "
           f"hypervolume {p['hypervolume']:.4f}, {p['elapsed']:.1f} s"]
    if m.get("error"):
        out.append(f"error     {m['error']}")
    front = run.front()
    if front is None or not len(front):
        out.append("front     no feasible design yet")
        if m.get("least_infeasible"):
            li = m["least_infeasible"]
            out.append(f"least infeasible: {_design_line(spec, li['design'])}  ({li['design'].get('reason', '')})")
        return "\n".join(out)
    objs = list(spec.objectives)
    front = front.sort_values(objs[0]).reset_index(drop=True)
    cols = spec.var_names + objs + [c.metric for c in spec.constraints if c.metric not in objs]
    head = [f"{c}" + (f" [{_unit(spec, c)}]" if _unit(spec, c) else "") for c in cols]
    widths = [max(len(h), 11) for h in head]
    shown = front.iloc[np.unique(np.linspace(0, len(front) - 1, min(rows, len(front))).round().astype(int))]
    out += ["", f"front: {len(front)} designs, feasible and non-dominated"
            + (f"; {len(shown)} shown, evenly spread (all: moo export {m['id']})" if len(shown) < len(front) else ""),
            "  " + "  ".join(h.rjust(w) for h, w in zip(head, widths))]
    for _, row in shown.iterrows():
        out.append("  " + "  ".join(_cell(spec, c, row[c]).rjust(w) for c, w in zip(cols, widths)))
    out.append("")
    for o in objs:
        best = front.loc[front[o].idxmin()]
        out.append(f"best {o}: {format_value(o, best[o])} at {_design_line(spec, best)}")
    k = knee_point(front[objs].to_numpy(float))
    if k is not None and len(objs) >= 2:
        row = front.iloc[k]
        vals = ", ".join(f"{o} = {format_value(o, row[o])}" for o in objs)
        out.append(f"knee point: {vals} at {_design_line(spec, row)}")
        if "aw_max" in objs:
            out.append(f"  ISO 2631 comfort: {comfort_band(row['aw_max'])}")
    return "\n".join(out)


def _unit(spec, col):
    for v in spec.variables:
        if v.name == col:
            return v.unit
    unit = metric_unit(col)
    return {"Pa": "MPa", "m": "mm"}.get(unit, "" if unit == "-" else unit)


def _cell(spec, col, value):
    if col in spec.var_names:
        return f"{value:.5g}"
    scale = {"Pa": 1e-6, "m": 1e3}.get(metric_unit(col), 1.0)
    return f"{value * scale:.5g}"


def deviation_tables(study):
    """Seed-003 Tables 3–4 layout: per parameter, σ | acceleration | stress | feasibility."""
    t = study.table("deviation.csv")
    m = study.manifest()
    design = ", ".join(f"{k} = {v:.4g}" for k, v in m["design"].items())
    out = [f"deviation study {m['id']} of run {m['run']} ({m['design_rule']} design: {design})"]
    for param, g in t.groupby("parameter", sort=False):
        out += ["", f"{param}: value × σ, other parameters held",
                f"  {'σ':>5s} {'value':>11s} {'aw_max [m/s²]':>14s} {'tau_rms_total_max [MPa]':>24s} "
                f"{'tau_peak_max [MPa]':>19s}  feasible"]
        for _, r in g.iterrows():
            ok = "yes" if r["feasible"] in (True, "True") else f"no ({r['reason']})"
            out.append(f"  {r['sigma']:5.2f} {r['value']:11.5g} {_num(r, 'aw_max', 1):>14s} "
                       f"{_num(r, 'tau_rms_total_max', 1e-6):>24s} {_num(r, 'tau_peak_max', 1e-6):>19s}  {ok}")
    return "\n".join(out)


def _num(row, col, scale):
    try:
        return f"{float(row[col]) * scale:.4f}"
    except (KeyError, TypeError, ValueError):
        return "-"
