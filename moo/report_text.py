"""Plain-text and JSON renderings of evaluation results (no files, no plots)."""

from __future__ import annotations

from .dynamics.comfort import comfort_band
from .dynamics.metrics import metric_names, metric_unit
from .evaluation import format_value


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
