"""Plots and HTML reports of runs, sweeps and deviation studies.

``write_report(run)`` writes ``reports/<id>/index.html``, a plain single page (inline
CSS, no external resources) with its figures beside it as PNG and SVG and its tables
as CSV. What a report holds depends on the kind of the folder:

- a run: Pareto front with ISO 2631 comfort bands and the stress limit, decision
  variables along the front and a trade-off table, a design-space map over two design
  variables, convergence, W_k-weighted acceleration PSDs against the baseline and a
  time-domain check of the chosen design;
- a deviation study: aw_max and stresses against σ for every parameter, with the
  seed-003 Tables 3–4 layout;
- a sweep: the table of conditions and the optimal design variables against speed
  per eccentricity and per track class (seed 003 Figs 9–12).

Plotting uses matplotlib's object API (``matplotlib.figure.Figure``, no pyplot), so
no global backend is touched; every file is written with :func:`moo.runs.write_atomic`
and ``index.html`` last. Values are shown in the units engineers read: stresses in
MPa, accelerations in m/s², dampings in N·s/m, wire diameters in m.
"""

from __future__ import annotations

import html
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .dynamics.comfort import COMFORT_BANDS, comfort_band
from .dynamics.metrics import metric_unit
from .runs import RunError, RunStore, write_atomic

DPI = 110
INFEASIBLE_GREY = "#c8c8c8"
CHOSEN = dict(marker="*", s=260, color="#d62728", edgecolor="black", linewidths=0.8, zorder=10)
BAND_COLOURS = ("#2ca02c", "#98df8a", "#ffdd57", "#ff9f40", "#ff6347", "#b22222")

# Display units of SI metric units, and the scale from SI.
DISPLAY = {"Pa": ("MPa", 1e-6), "m": ("mm", 1e3)}
SHORT = {"aw_max": r"$a_{w,\max}$", "aw_ks": r"$a_{w,KS}$",
         "tau_rms_total_max": r"$\tau_{rms,total,\max}$", "tau_peak_max": r"$\tau_{peak,\max}$",
         "tau_static_max": r"$\tau_{static,\max}$", "tau_dyn_max": r"$\tau_{dyn,\max}$",
         "unloading_max": "wheel unloading (max)"}
LONG = {"aw_max": "W$_k$-weighted RMS acceleration, worst body point",
        "aw_ks": "W$_k$-weighted RMS acceleration, K–S aggregate",
        "tau_rms_total_max": "RMS total shear stress √(τ$_s$² + τ$_d$²), worst spring",
        "tau_peak_max": "peak shear stress τ$_s$ + 3τ$_d$, worst spring",
        "tau_static_max": "static shear stress, worst spring",
        "tau_dyn_max": "dynamic RMS shear stress, worst spring"}
PARAMETER_WORDS = {"damping": "damping", "coil.d": "wire diameter", "coil.D": "coil diameter",
                   "coil.n_active": "active coils", "coil.G": "shear modulus", "stiffness": "spring stiffness"}
OPERATING = {"speed": ("speed", "m/s"), "eccentricity": ("eccentricity", "m")}


# ---------------------------------------------------------------- units and labels

def display_unit(metric):
    """(unit, scale) a metric is shown in: MPa for stresses, mm for lengths, else SI."""
    unit = metric_unit(metric)
    return DISPLAY.get(unit, (unit, 1.0))


def shown(metric, values):
    """Metric values (SI) in their display unit."""
    return np.asarray(values, dtype=float) * display_unit(metric)[1]


def metric_label(metric, long=True):
    """Axis label of a metric with its display unit, e.g. '$a_{w,max}$ … [m/s²]'."""
    unit = display_unit(metric)[0]
    name = SHORT.get(metric, metric)
    text = f"{name}, {LONG[metric]}" if long and metric in LONG else name
    return f"{text} [{unit}]"


def unit_text(unit):
    """A variable unit as printed: 'N s/m' → 'N·s/m'; '' → '-'."""
    return unit.strip().replace("*", "·").replace(" ", "·") if unit and unit.strip() else "-"


def variable_words(var):
    """'secondary damping' for path 'secondary.damping'."""
    stage, _, parameter = var.path.partition(".")
    return f"{stage} {PARAMETER_WORDS.get(parameter, parameter)}"


def variable_label(var, newline=False):
    sep = "\n" if newline else " "
    return f"{var.name}{sep}{variable_words(var)}{sep}[{unit_text(var.unit)}]"


def _fmt(x, digits=4):
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return "" if np.isnan(x) else f"{x:.{digits}g}"
    return str(x)


def _safe(name):
    return re.sub(r"[^A-Za-z0-9_.-]", "_", str(name))


def _bool(series):
    return series.map(lambda v: v if isinstance(v, (bool, np.bool_)) else str(v).lower() == "true").to_numpy(bool)


# ---------------------------------------------------------------- the page

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 2em;
       border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
p.caption { color: #444; margin: 0.3em 0 0.8em; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
table { border-collapse: collapse; font-size: 0.88em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th { background: #f3f3f3; } td.text, th.text { text-align: left; }
tr.chosen td { background: #fff3cd; font-weight: 600; } tr.infeasible td { color: #999; }
.summary th { text-align: left; width: 15em; } .links { font-size: 0.9em; }
.note { background: #f8f8f8; border-left: 3px solid #bbb; padding: 0.4em 0.8em; }
"""


class _Page:
    """Sections of one report page; figures and tables are written as they come."""

    def __init__(self, folder, title):
        self.folder = Path(folder)
        self.title = title
        self.summary = []   # (label, html)
        self.sections = []  # html blocks
        self.files = []

    def _write(self, name, data):
        write_atomic(self.folder / name, data)
        self.files.append(name)

    def figure(self, name, fig, title, caption):
        for fmt in ("png", "svg"):
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=DPI, bbox_inches="tight", pad_inches=0.08)
            self._write(f"{name}.{fmt}", buf.getvalue())
            fig.set_layout_engine("none")  # the layout found for the PNG serves the SVG too
        self.sections.append(
            f"<h2>{html.escape(title)}</h2>\n<p class=\"caption\">{html.escape(caption)}</p>\n"
            f"<img src=\"{name}.png\" alt=\"{html.escape(title)}\">\n"
            f"<p class=\"links\"><a href=\"{name}.svg\">SVG</a></p>")

    def table(self, name, df, title, caption, highlight=None, dim=None, heading=True):
        """A table (column names carry their units) as CSV and as an HTML table."""
        self._write(f"{name}.csv", df.to_csv(index=False))
        self.sections.append(("<h2>" if heading else "<h3>") + html.escape(title) + ("</h2>" if heading else "</h3>")
                             + f"\n<p class=\"caption\">{html.escape(caption)}</p>\n"
                             + html_table(df, highlight, dim)
                             + f"\n<p class=\"links\"><a href=\"{name}.csv\">CSV</a></p>")

    def note(self, title, text):
        self.sections.append(f"<h2>{html.escape(title)}</h2>\n<p class=\"note\">{html.escape(text)}</p>")

    def render(self):
        rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td class=\"text\">{v}</td></tr>" for k, v in self.summary)
        return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
                f"<title>{html.escape(self.title)}</title>\n<style>{CSS}</style></head><body>\n"
                f"<h1>{html.escape(self.title)}</h1>\n<table class=\"summary\">\n{rows}\n</table>\n"
                + "\n".join(self.sections) + "\n</body></html>\n")


def html_table(df, highlight=None, dim=None):
    """HTML of a DataFrame; numbers to 4 significant digits, text columns left-aligned."""
    text_cols = {c for c in df.columns if not pd.api.types.is_numeric_dtype(df[c])
                 or pd.api.types.is_bool_dtype(df[c])}

    def cls(c):
        return " class=\"text\"" if c in text_cols else ""

    head = "".join(f"<th{cls(c)}>{html.escape(str(c))}</th>" for c in df.columns)
    body = []
    for i, (_, row) in enumerate(df.iterrows()):
        kind = "chosen" if highlight is not None and highlight[i] else (
            "infeasible" if dim is not None and dim[i] else "")
        cells = "".join(f"<td{cls(c)}>{html.escape(_fmt(row[c]))}</td>" for c in df.columns)
        body.append((f"<tr class=\"{kind}\">" if kind else "<tr>") + f"{cells}</tr>")
    return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n" + "\n".join(body) + "\n</tbody></table>"


def _new_figure(w=8.0, h=5.0, **kw):
    return Figure(figsize=(w, h), layout="constrained", **kw)


# ---------------------------------------------------------------- common pieces

def _source_spec(run):
    """The problem of a run, of a deviation's source run, or of a sweep's first condition."""
    store = RunStore(run.folder.parent)
    m = run.manifest()
    if run.kind == "run":
        return run.spec()
    if run.kind == "deviation":
        return store.open(m["run"]).spec()
    table = run.table("sweep.csv")
    for rid in ([] if table is None else table["run"]):
        try:
            return store.open(str(rid)).spec()
        except RunError:
            continue
    from .evaluation import as_spec

    return as_spec(m["problem_file"])


def _operating_text(spec):
    op = spec.operating
    return (f"speed {op.speed:g} m/s, car-body eccentricity {op.eccentricity:g} m, "
            f"track {op.spectrum().label}, analysis band {spec.analysis.band[0]:g}–{spec.analysis.band[1]:g} Hz")


def _algorithm_text(a):
    if not a:
        return "-"
    budget = f"{a['evaluations']} evaluations" if a.get("evaluations") else f"{a.get('gen')} generations"
    return f"{a.get('name')}, population {a.get('pop')}, {budget}, seed {a.get('seed')}"


def _design_text(spec, row):
    return ", ".join(f"{v.name} = {float(row[v.name]):.4g} {unit_text(v.unit)}" for v in spec.variables)


def _stress_limit(spec):
    """The first maximum constraint on a stress metric: (metric, limit Pa) or None."""
    for c in spec.constraints:
        if c.metric.startswith("tau") and c.max is not None:
            return c.metric, float(c.max)
    return None


def _constraint_text(spec):
    parts = []
    for c in spec.constraints:
        unit, scale = display_unit(c.metric)
        if c.max is not None:
            parts.append(f"{c.metric} ≤ {c.max * scale:g} {unit}")
        if c.min is not None:
            parts.append(f"{c.metric} ≥ {c.min * scale:g} {unit}")
    return ", ".join(parts) or "none"


def _shade_comfort(ax, axis="x"):
    """ISO 2631-1 Annex C bands shaded over the current limits of the comfort axis."""
    lo, hi = ax.get_xlim() if axis == "x" else ax.get_ylim()
    handles = []
    for (a, b, name), colour in zip(COMFORT_BANDS, BAND_COLOURS):
        a0, b0 = a, b
        a, b = max(a, lo), min(b, hi)
        if a >= b:
            continue
        span = ax.axvspan if axis == "x" else ax.axhspan
        # Bands overlap on purpose (ISO 2631-1 Annex C): overlaps show as blended colours.
        span(a, b, color=colour, alpha=0.2, lw=0, zorder=0)
        rng = f"> {a0:g}" if not np.isfinite(b0) else (f"< {b0:g}" if a0 == 0 else f"{a0:g}–{b0:g}")
        handles.append(Patch(color=colour, alpha=0.2, label=f"ISO 2631 {rng} m/s²: {name}"))
    (ax.set_xlim if axis == "x" else ax.set_ylim)(lo, hi)
    return handles


def _finite(*arrays):
    ok = np.ones(len(arrays[0]), bool)
    for a in arrays:
        ok &= np.isfinite(np.asarray(a, float))
    return ok


def _comfort_html(aw):
    return f"{aw:.4g} m/s² — ISO 2631-1 Annex C: {html.escape(comfort_band(aw))}"


# ---------------------------------------------------------------- the run report

def _chosen(run, spec, front, objectives):
    """(row, description, feasible) of the design a run report is about."""
    from .studies import choose

    if front is not None and len(front):
        k = choose(front, objectives, "knee")
        what = "knee point of the front" if len(objectives) > 1 else f"best {objectives[0]}"
        return front.iloc[k], what, True
    li = run.manifest().get("least_infeasible") or {}
    if li.get("design"):
        return pd.Series(li["design"]), "least infeasible design (the run found no feasible design)", False
    return None, "none (no design evaluated)", False


def _run_report(run, page):
    m = run.manifest()
    spec = run.spec()
    objectives = list(m.get("objectives") or spec.objectives)
    evals = run.evaluations()
    front = run.front()
    row, what, feasible = _chosen(run, spec, front, objectives)
    page.title = f"railmoo run {run.id}"
    p = m.get("progress", {})
    page.summary += [
        ("problem", html.escape(f"{spec.name} — {spec.description}" if spec.description else spec.name)),
        ("vehicle", html.escape(spec.vehicle.name)),
        ("operating condition", html.escape(_operating_text(spec))),
        ("objectives", html.escape("minimize " + ", ".join(objectives))),
        ("constraints", html.escape(_constraint_text(spec))),
        ("algorithm", html.escape(_algorithm_text(m.get("algorithm")))),
        ("progress", html.escape(f"{m.get('status', '?')}: generation {p.get('generation', 0)}, "
                                 f"{p.get('evaluations', 0)} evaluations, {p.get('feasible', 0)} feasible, "
                                 f"front of {0 if front is None else len(front)} designs, "
                                 f"{p.get('elapsed', 0):.3g} s")),
    ]
    if row is not None:
        page.summary += [("chosen design", html.escape(f"{what}: {_design_text(spec, row)}"))]
        if "aw_max" in row:
            page.summary += [("ride comfort aw_max", _comfort_html(float(row["aw_max"])))]
        for metric in dict.fromkeys([*objectives, *(c.metric for c in spec.constraints)]):
            if metric in row and metric != "aw_max":
                unit, scale = display_unit(metric)
                page.summary += [(metric, f"{float(row[metric]) * scale:.4g} {html.escape(unit)}")]
        if not feasible and row.get("reason"):
            page.summary += [("why infeasible", html.escape(str(row["reason"])))]

    _fig_pareto(page, spec, evals, front, row, objectives, what)
    if front is not None and len(front):
        _fig_parallel(page, spec, front, row, objectives)
        _table_tradeoff(page, spec, front, row, objectives)
    else:
        page.note("Decision variables along the front", "The run has no feasible design, so there is no front.")
    if row is None:
        return
    _fig_design_map(page, spec, row, objectives)
    _fig_convergence(page, evals, objectives)
    design = {v: float(row[v]) for v in spec.var_names}
    _fig_psd(page, spec, design)
    _fig_time(page, spec, design)


def _view_limits(values, keep, log=False, pad=0.06):
    v = np.asarray(values, float)[keep]
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    lo, hi = v.min(), v.max()
    if log and lo > 0:
        r = (hi / lo) ** pad if hi > lo else 1.5
        return lo / r, hi * r
    span = hi - lo if hi > lo else abs(hi) * 0.1 or 1.0
    return lo - pad * span, hi + pad * span


def _fig_pareto(page, spec, evals, front, row, objectives, what):
    feasible_row = front is not None and len(front) > 0
    limit = _stress_limit(spec)
    if len(objectives) >= 2:
        xm, ym = objectives[0], objectives[1]
    else:
        xm = objectives[0]
        ym = limit[0] if limit else ("tau_peak_max" if xm != "tau_peak_max" else "aw_max")
    x, y = shown(xm, evals[xm]), shown(ym, evals[ym])
    feas = _bool(evals["feasible"])
    ok = _finite(x, y)
    fig = _new_figure(9.5, 5.6)
    ax = fig.add_subplot()
    # The view: every feasible design, plus infeasible ones up to twice the stress limit.
    focus = ok & feas if (ok & feas).any() else ok
    ylim_hi = np.nanmax(y[focus]) if focus.any() else 1.0
    if limit and ym.startswith("tau"):
        ylim_hi = max(ylim_hi, 1.6 * limit[1] * display_unit(ym)[1])
    in_view = ok & (y <= ylim_hi)
    xl = _view_limits(x, in_view)
    yl = _view_limits(y, in_view)
    hidden = int((ok & ~in_view).sum())
    ax.scatter(x[ok & ~feas], y[ok & ~feas], s=14, color=INFEASIBLE_GREY, zorder=2,
               label=f"infeasible designs ({int((ok & ~feas).sum())}"
                     + (f", {hidden} beyond the plotted range)" if hidden else ")"))
    ax.scatter(x[ok & feas], y[ok & feas], s=16, color="#1f77b4", alpha=0.55, zorder=3,
               label=f"feasible designs ({int((ok & feas).sum())})")
    if len(objectives) >= 2 and front is not None and len(front):
        order = np.argsort(front[xm].to_numpy(float))
        fx, fy = shown(xm, front[xm])[order], shown(ym, front[ym])[order]
        ax.plot(fx, fy, "-o", color="#ff7f0e", ms=5, lw=1.6, zorder=5,
                label=f"non-dominated front ({len(front)})")
    if row is not None:
        ax.scatter([float(row[xm]) * display_unit(xm)[1]], [float(row[ym]) * display_unit(ym)[1]],
                   label=f"chosen: {what}" if feasible_row else what, **CHOSEN)
    if xl:
        ax.set_xlim(*xl)
    if yl:
        ax.set_ylim(yl[0], max(yl[1], ylim_hi * 1.02) if limit and ym.startswith("tau") else yl[1])
    handles = []
    if limit:
        lim = limit[1] * display_unit(ym)[1]
        unit = display_unit(limit[0])[0]
        if ym == limit[0]:
            label = f"limit {limit[0]} ≤ {lim:g} {unit}"
        elif ym.startswith("tau"):
            label = (f"{lim:g} {unit} limit — it applies to {limit[0]},\n"
                     f"not to the plotted {ym} (≤ {limit[0]}); drawn for scale")
        else:
            label = None
        if label:
            ax.axhline(lim, color="#d62728", lw=1.5, ls="--", zorder=4, label=label)
    if xm.startswith("aw"):
        handles = _shade_comfort(ax, "x")
    ax.set_xlabel(metric_label(xm))
    ax.set_ylabel(metric_label(ym))
    ax.grid(True, alpha=0.3)
    h, _ = ax.get_legend_handles_labels()
    ax.legend(handles=h + handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.95)
    if len(objectives) >= 2:
        title = f"Pareto front: {xm} vs {ym}"
        caption = (f"Every design evaluated during the run ({len(evals)}; infeasible ones in light grey), "
                   f"the feasible non-dominated front and the chosen design ({what}), "
                   f"with the stress limit and the ISO 2631-1 comfort bands along the {xm} axis.")
        if len(objectives) > 2:
            caption += f" Only the first two of the {len(objectives)} objectives are drawn."
    else:
        title = f"Evaluated designs: {xm} vs {ym}"
        caption = (f"Single-objective run: {xm} against {ym} of every evaluated design "
                   f"(infeasible in light grey), the best feasible design marked, the stress limit "
                   f"and the ISO 2631-1 comfort bands shaded.")
    ax.set_title(title)
    page.figure("pareto", fig, title, caption)


def _fig_parallel(page, spec, front, row, objectives):
    from matplotlib import cm
    from matplotlib.colors import Normalize

    def norm(var, values):
        v = np.asarray(values, float)
        if var.log:
            return (np.log(v) - np.log(var.lower)) / (np.log(var.upper) - np.log(var.lower))
        return (v - var.lower) / (var.upper - var.lower)

    colour_by = objectives[0]
    c = shown(colour_by, front[colour_by])
    cmap, cnorm = cm.viridis, Normalize(np.nanmin(c), np.nanmax(c) if np.nanmax(c) > np.nanmin(c) else np.nanmin(c) + 1)
    n = len(spec.variables)
    xs = np.arange(n)
    fig = _new_figure(max(7.5, 2.0 * n + 2), 5.2)
    ax = fig.add_subplot()
    Z = np.column_stack([norm(v, front[v.name]) for v in spec.variables])
    for z, ci in zip(Z, c):
        ax.plot(xs, z, color=cmap(cnorm(ci)), lw=1.3, alpha=0.85)
    if row is not None:
        ax.plot(xs, [norm(v, [float(row[v.name])])[0] for v in spec.variables], color="black", lw=3, ls="-",
                marker="*", ms=14, mfc="#d62728", label="chosen design", zorder=5)
    base = spec.default_design()
    ax.plot(xs, [norm(v, [base[v.name]])[0] for v in spec.variables], color="#555", lw=1.6, ls="--",
            marker="s", ms=5, label="baseline design" if spec.baseline else "mid-bounds design", zorder=4)
    for i, v in enumerate(spec.variables):
        ax.axvline(i, color="#888", lw=0.8, zorder=0)
        ax.annotate(f"{v.upper:.3g}", (i, 1.0), xytext=(3, 3), textcoords="offset points", fontsize=8)
        ax.annotate(f"{v.lower:.3g}", (i, 0.0), xytext=(3, -11), textcoords="offset points", fontsize=8)
    ax.set_xticks(xs, [variable_label(v, newline=True) + (" (log)" if v.log else "") for v in spec.variables],
                  fontsize=9)
    ax.set_xlim(-0.2, n - 0.6)
    ax.set_ylim(-0.08, 1.08)
    ax.set_ylabel("position within the bounds, (x − lower)/(upper − lower) [-]\n(log x for log-scaled variables)")
    sm = cm.ScalarMappable(norm=cnorm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label=metric_label(colour_by, long=False) + " of the front design")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.22), ncol=2)
    title = "Decision variables along the front"
    ax.set_title(title + f" (parallel coordinates, coloured by {colour_by})")
    page.figure("parallel", fig, title,
                f"Each line is one of the {len(front)} front designs, variables normalised by their bounds "
                f"(log-scaled variables on a log scale), coloured by {colour_by}; bound values are printed "
                f"at the ends of each axis; the chosen and the baseline designs are drawn thick and dashed.")


def _table_tradeoff(page, spec, front, row, objectives, count=12):
    order = np.argsort(front[objectives[0]].to_numpy(float), kind="stable")
    pick = sorted(set(np.round(np.linspace(0, len(order) - 1, min(count, len(order)))).astype(int)))
    rows = list(order[pick])
    chosen_index = None
    if row is not None:
        match = np.flatnonzero(np.all([np.isclose(front[v].to_numpy(float), float(row[v]), rtol=1e-12)
                                       for v in spec.var_names], axis=0))
        if len(match):
            chosen_index = int(match[0])
            if chosen_index not in rows:
                rows.append(chosen_index)
    rows.sort(key=lambda i: float(front[objectives[0]].iloc[i]))
    metrics = list(dict.fromkeys([*objectives, *(c.metric for c in spec.constraints)]))
    out = {"front row": rows}
    for v in spec.variables:
        out[f"{v.name} [{unit_text(v.unit)}]"] = front[v.name].to_numpy(float)[rows]
    for mname in metrics:
        out[f"{mname} [{display_unit(mname)[0]}]"] = shown(mname, front[mname].to_numpy(float)[rows])
    if "aw_max" in front:
        out["ISO 2631 comfort (aw_max)"] = [comfort_band(a) for a in front["aw_max"].to_numpy(float)[rows]]
    out["chosen"] = ["yes" if i == chosen_index else "" for i in rows]
    df = pd.DataFrame(out)
    page.table("tradeoff", df, "Objective trade-off along the front",
               f"{len(df)} front designs spread evenly along {objectives[0]} (of {len(front)}), "
               f"with their design variables, objectives and constrained metrics; the chosen design is highlighted.",
               highlight=[i == chosen_index for i in rows])


def nice_levels(lo, hi, log=False, count=14):
    """Contour levels at round numbers covering [lo, hi] (1-1.5-2-3-5 steps when log)."""
    from matplotlib import ticker

    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        return np.array([lo - 0.5, lo + 0.5]) if np.isfinite(lo) else np.array([0.0, 1.0])
    if log:
        for mant in ((1, 2, 5), (1, 1.5, 2, 3, 5, 7), (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8)):
            k = np.arange(np.floor(np.log10(lo)) - 1, np.ceil(np.log10(hi)) + 1)
            cand = np.sort(np.outer(10.0 ** k, mant).ravel())
            inside = cand[(cand >= lo) & (cand <= hi)]
            if len(inside) >= count - 4 or mant[-1] == 8:
                below, above = cand[cand < lo], cand[cand > hi]
                return np.concatenate([below[-1:], inside, above[:1]])
    return ticker.MaxNLocator(count).tick_values(lo, hi)


def _map_variables(spec):
    by_path = {v.path: v for v in spec.variables}
    a, b = by_path.get("secondary.damping"), by_path.get("secondary.coil.d")
    if a is not None and b is not None:
        return a, b
    return spec.variables[0], spec.variables[1]


def _fig_design_map(page, spec, row, objectives, n=40):
    from matplotlib import ticker
    from matplotlib.colors import LogNorm

    from .evaluation import evaluate

    if len(spec.variables) < 2:
        return
    vx, vy = _map_variables(spec)
    gx = np.geomspace(vx.lower, vx.upper, n) if vx.log else np.linspace(vx.lower, vx.upper, n)
    gy = np.geomspace(vy.lower, vy.upper, n) if vy.log else np.linspace(vy.lower, vy.upper, n)
    GX, GY = np.meshgrid(gx, gy)
    X = np.tile([float(row[v]) for v in spec.var_names], (GX.size, 1))
    X[:, spec.var_names.index(vx.name)] = GX.ravel()
    X[:, spec.var_names.index(vy.name)] = GY.ravel()
    df = evaluate(spec, X)  # one call for the whole grid
    limit = _stress_limit(spec)
    panels = list(objectives[:2])
    if len(panels) == 1:
        panels.append(limit[0] if limit and limit[0] != panels[0] else "tau_rms_total_max")
    fig = _new_figure(6.0 * len(panels), 5.2)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    valid = ~df["reason"].str.contains("unstable|singular|non-finite|not a physical", regex=True).to_numpy()
    others = [v for v in spec.variables if v not in (vx, vy)]
    for ax, metric in zip(axes, panels):
        Z = np.where(valid, shown(metric, df[metric]), np.nan).reshape(GX.shape)
        zmin, zmax = np.nanmin(Z), np.nanmax(Z)
        log = zmin > 0 and zmax / zmin > 6
        levels = nice_levels(zmin, zmax, log)
        cs = ax.contourf(GX, GY, Z, levels=levels, cmap="viridis",
                         norm=LogNorm(levels[0], levels[-1]) if log else None, extend="neither")
        cs.set_rasterized(True)  # filled areas as an image in the SVG; lines and text stay vector
        cbar = fig.colorbar(cs, ax=ax, label=metric_label(metric, long=False))
        cbar.set_ticks(levels[::2] if len(levels) > 12 else levels)
        cbar.ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.4g}"))
        cbar.ax.yaxis.set_minor_formatter(ticker.NullFormatter())
        lines = ax.contour(GX, GY, Z, levels=levels[1::2], colors="white", linewidths=0.6, alpha=0.9)
        for text in ax.clabel(lines, fmt=lambda v: f"{v:.4g}", fontsize=7, colors="black"):
            text.set_bbox(dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.6))
        handles = []
        if limit:
            T = np.where(valid, df[limit[0]].to_numpy(float), np.nan).reshape(GX.shape)
            lim_u, lim_s = display_unit(limit[0])
            if np.nanmin(T) < limit[1] < np.nanmax(T):
                ax.contourf(GX, GY, T, levels=[limit[1], np.inf], colors=["white"], alpha=0.45)
                ax.contour(GX, GY, T, levels=[limit[1]], colors="#d62728", linewidths=2.2)
            handles.append(Line2D([], [], color="#d62728", lw=2.2,
                                  label=f"{limit[0]} = {limit[1] * lim_s:g} {lim_u}"))
            handles.append(Patch(facecolor="white", alpha=0.6, edgecolor="#999",
                                 label=f"{limit[0]} > {limit[1] * lim_s:g} {lim_u} (infeasible, faded)"))
        ax.scatter([float(row[vx.name])], [float(row[vy.name])], **CHOSEN)
        handles.append(Line2D([], [], marker="*", color="#d62728", mec="black", ms=14, ls="", label="chosen design"))
        if (~valid).any():
            ax.contourf(GX, GY, (~valid).reshape(GX.shape).astype(float), levels=[0.5, 1.5], colors=["#444"])
            handles.append(Patch(color="#444", label="unstable / invalid"))
        if vx.log:
            ax.set_xscale("log")
        if vy.log:
            ax.set_yscale("log")
        ax.set_xlabel(variable_label(vx))
        ax.set_ylabel(variable_label(vy))
        ax.set_title(metric_label(metric, long=False).split(" [")[0] + f" over {vx.name} × {vy.name}")
        ax.legend(handles=handles, fontsize=8, loc="lower left", framealpha=0.9)
    fixed = ", ".join(f"{v.name} = {float(row[v.name]):.4g} {unit_text(v.unit)}" for v in others)
    title = f"Design-space map over {vx.name} and {vy.name}"
    fig.suptitle(title + (f" (other variables at the chosen design: {fixed})" if fixed else ""), fontsize=10)
    page.figure("design_map", fig, title,
                f"{', '.join(panels)} on a {n}×{n} grid of {variable_words(vx)} × {variable_words(vy)} "
                f"(other variables held at the chosen design{': ' + fixed if fixed else ''}), "
                f"with the stress-limit contour (infeasible side faded) and the chosen design marked (seed 003 Fig. 4).")


def convergence(evals, objectives, reference=1.1):
    """Hypervolume and feasible fraction per generation, recomputed from the log.

    The hypervolume of generation g is that of the feasible non-dominated set of every
    design evaluated up to g, objectives normalised by the ideal and nadir of the first
    generation whose feasible non-dominated set spans a range in every objective (the
    first with feasible designs, unless that one is a single point), reference point
    ``reference``. With one objective the best feasible value so far is returned instead.

    Returns
    -------
    DataFrame
        generation, evaluated, feasible_fraction, hypervolume (or best), and the
        generation the normalisation comes from in ``.attrs["normalised_by"]``.
    """
    from .bench import normalised_hypervolume
    from .optimize import nondominated

    gens = np.sort(evals["generation"].unique())
    feas = _bool(evals["feasible"])
    F_all = evals[list(objectives)].to_numpy(float)
    ok = feas & np.all(np.isfinite(F_all), axis=1)
    rows, ideal, nadir, by = [], None, None, None
    for g in gens:
        upto = ok & (evals["generation"].to_numpy() <= g)
        if ideal is None and upto.any():
            F = F_all[upto]
            P = F[nondominated(F)]
            if len(objectives) == 1 or np.all(P.max(axis=0) > P.min(axis=0)):
                ideal, nadir, by = P.min(axis=0), P.max(axis=0), int(g)
    if ideal is None and ok.any():  # never a spread: scale by the one point
        P = F_all[ok][nondominated(F_all[ok])]
        ideal, nadir, by = P.min(axis=0), P.max(axis=0), int(gens[0])
    for g in gens:
        this = evals["generation"].to_numpy() == g
        upto = ok & (evals["generation"].to_numpy() <= g)
        r = {"generation": int(g), "evaluated": int(this.sum()), "feasible_fraction": float(feas[this].mean())}
        if len(objectives) == 1:
            r["best"] = float(F_all[upto, 0].min()) if upto.any() else np.nan
        else:
            if upto.any() and ideal is not None:
                F = F_all[upto]
                r["hypervolume"] = normalised_hypervolume(F[nondominated(F)], ideal, nadir, reference)
            else:
                r["hypervolume"] = 0.0
        rows.append(r)
    df = pd.DataFrame(rows)
    df.attrs["normalised_by"] = by
    return df


def _fig_convergence(page, evals, objectives):
    conv = convergence(evals, objectives)
    fig = _new_figure(11, 4.2)
    a1, a2 = fig.subplots(1, 2)
    g = conv["generation"].to_numpy()
    if len(objectives) == 1:
        a1.plot(g, shown(objectives[0], conv["best"]), "-o", ms=4, drawstyle="steps-post",
                label=f"best feasible {objectives[0]} so far")
        a1.legend(fontsize=8, loc="upper right")
        a1.set_ylabel("best feasible " + metric_label(objectives[0], long=False))
        a1.set_title(f"Best feasible {objectives[0]} so far")
        what = f"the best feasible {objectives[0]} among everything evaluated so far"
    else:
        a1.plot(g, conv["hypervolume"], "-o", ms=4, label="hypervolume of the feasible non-dominated set")
        if conv.attrs["normalised_by"] is not None:
            a1.axvline(conv.attrs["normalised_by"], color="#888", ls=":", lw=1.2,
                       label=f"normalisation: ideal/nadir of generation {conv.attrs['normalised_by']}")
        a1.set_ylabel("normalised hypervolume [-]")
        a1.set_title("Hypervolume per generation")
        a1.legend(fontsize=8, loc="lower right")
        what = (f"the hypervolume of the feasible non-dominated set of everything evaluated so far "
                f"(objectives normalised by the ideal and nadir of generation {conv.attrs['normalised_by']}, "
                f"reference point 1.1)")
    a2.bar(g, 100 * conv["feasible_fraction"], color="#2ca02c", alpha=0.75, label="feasible designs")
    a2.set_ylim(0, 105)
    a2.set_ylabel("feasible designs in the generation [%]")
    a2.set_title("Feasible fraction per generation")
    a2.legend(fontsize=8, loc="lower right")
    from matplotlib import ticker

    for ax in (a1, a2):
        ax.set_xlabel("generation [-]")
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        ax.grid(True, alpha=0.3)
    page.figure("convergence", fig, "Convergence",
                f"Left: {what}, per generation, recomputed from evaluations.csv; right: the share of each "
                f"generation's designs that are feasible.")
    page._write("convergence.csv", conv.to_csv(index=False))


def _fig_psd(page, spec, design):
    from matplotlib import ticker

    from .evaluation import acceleration_psd, evaluate

    lo, hi = spec.analysis.band
    f = np.geomspace(lo, hi, 900)
    base = spec.default_design()
    base_name = "baseline design" if spec.baseline else "mid-bounds design"
    S1 = acceleration_psd(spec, design, f, weighting="wk")
    S0 = acceleration_psd(spec, base, f, weighting="wk")
    ev = evaluate(spec, np.array([[design[v] for v in spec.var_names], [base[v] for v in spec.var_names]]))
    fig = _new_figure(9.5, 5.4)
    ax = fig.add_subplot()
    colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
    for i, point in enumerate(spec.vehicle.points):
        c = colours[i % len(colours)]
        ax.loglog(f, S1[point], color=c, lw=1.6, label=f"{point}, chosen: a_w = {ev[f'aw@{point}'][0]:.3g} m/s²")
        ax.loglog(f, S0[point], color=c, lw=1.1, ls="--",
                  label=f"{point}, {base_name}{'' if ev['feasible'][1] else ' (infeasible)'}: "
                        f"a_w = {ev[f'aw@{point}'][1]:.3g} m/s²")
    peak = max(float(np.max(s)) for s in list(S1.values()) + list(S0.values()))
    ax.set_ylim(peak * 1e-6, peak * 3)
    ax.set_xlim(lo, hi)
    ticks = [t for t in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200) if lo <= t <= hi]
    ax.set_xticks(sorted(set(ticks + [lo, hi])), [f"{t:g}" for t in sorted(set(ticks + [lo, hi]))])
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("W$_k$-weighted acceleration PSD [(m/s²)²/Hz]")
    ax.set_title("W$_k$-weighted vertical acceleration PSD at the car-body points")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    base_text = _design_text(spec, base)
    feas = "" if bool(ev["feasible"][1]) else f" (the {base_name} is infeasible: {ev['reason'][1]})"
    page.figure("psd", fig, "Weighted acceleration spectra",
                f"ISO 2631-1 W_k-weighted acceleration PSD at every car-body evaluation point over the "
                f"analysis band, chosen design (solid) against the {base_name} ({base_text}, dashed){feas}.")


def time_histories(spec, design, sigmas=(0.5, 1.0, 1.5), duration=10.0, dt=1e-3, seed=1):
    """Acceleration and coil shear stress histories of a design and its wire-diameter deviations.

    The secondary wire diameter (the variable with path ``secondary.coil.d``, else the
    first wire diameter) is scaled by each σ; every design runs on the same track
    realisation (periodic, ``duration`` s, :func:`moo.dynamics.timedomain.track_inputs`).

    Returns
    -------
    dict
        ``t`` (N,) s; ``point`` the car-body point of largest a_w and ``spring`` the most
        stressed spring of the scaled stage (both of the σ = 1 design); ``variable``;
        per σ: ``acc`` (N,) m/s², ``tau`` (N,) Pa = s·|F_static/n + k₁·δ(t)|, ``design``,
        ``row`` (the spectral metrics of that design).
    """
    from .dynamics.springs import shear_stress_per_force
    from .dynamics.timedomain import simulate_histories, track_inputs
    from .dynamics.vehicle import assemble, stage_values, static_state
    from .evaluation import evaluate

    vehicle, op = spec.vehicle, spec.operating
    by_path = {v.path: v for v in spec.variables}
    var = by_path.get("secondary.coil.d") or next((v for v in spec.variables if v.path.endswith("coil.d")), None)
    stage = var.path.split(".")[0] if var else next((s.name for s in vehicle.stages if s.coil is not None), None)
    if var is None:
        sigmas = (1.0,)
    designs = []
    for s in sigmas:
        d = dict(design)
        if var is not None:
            d[var.name] = design[var.name] * s
        designs.append(d)
    ev = evaluate(spec, np.array([[d[n] for n in spec.var_names] for d in designs]))
    i1 = int(np.argmin(np.abs(np.asarray(sigmas) - 1.0)))
    points = list(vehicle.points)
    point = max(points, key=lambda p: float(ev[f"aw@{p}"][i1]))
    elements = [j for j, e in enumerate(vehicle.elements) if e.stage == stage] if stage else []
    spring = max(elements, key=lambda j: float(ev[f"tau_peak@{vehicle.elements[j].name}"][i1])) if elements else None
    band = spec.analysis.band
    dt = min(dt, 0.4 / band[1])
    dt = duration / round(duration / dt)
    out = {"t": None, "point": point, "spring": None if spring is None else vehicle.elements[spring].name,
           "stage": stage, "variable": var, "sigmas": list(sigmas), "cases": []}
    r = None
    for s, d, (_, row) in zip(sigmas, designs, ev.iterrows()):
        values = stage_values(vehicle, {v.path: np.array([d[v.name]]) for v in spec.variables}, 1)
        asm = assemble(vehicle, values, op.speed, op.eccentricity)
        if r is None:
            r = track_inputs(op.spectrum(), op.speed, band, duration, dt, asm.delays,
                             np.random.default_rng(seed), 1)[0]
        case = {"sigma": s, "design": d, "row": row, "acc": None, "tau": None, "error": None}
        try:
            rows_d = asm.element_rows[[spring]] if spring is not None else np.zeros((0, asm.M.shape[0]))
            t, delta, acc = simulate_histories(asm.M, asm.C[0], asm.K[0], asm.inputs, r, dt, rows_d,
                                               asm.point_rows[[points.index(point)]])
        except ValueError as exc:  # unstable: no steady state to show
            case["error"] = str(exc)
            out["cases"].append(case)
            continue
        out["t"] = t
        case["acc"] = acc[0]
        if spring is not None:
            force, _ = static_state(asm)
            v = values[stage]
            k1 = float(v["spring_rate"][0])
            n = vehicle.stage(stage).springs
            sf = float(shear_stress_per_force(v["d"][0], v["D"][0], spec.analysis.stress_factor))
            case["tau"] = sf * np.abs(force[0, spring] / n + k1 * delta[0])
        out["cases"].append(case)
    return out


def _fig_time(page, spec, design):
    h = time_histories(spec, design)
    cases = [c for c in h["cases"] if c["acc"] is not None]
    if not cases:
        page.note("Time-domain check", "The chosen design is not asymptotically stable; no steady state to simulate.")
        return
    limit = _stress_limit(spec)
    var = h["variable"]
    n = len(h["cases"])
    fig = _new_figure(12, 2.7 * n + 0.8)
    axes = fig.subplots(n, 2, squeeze=False, sharex=True)
    t = h["t"]
    amax = max(np.abs(c["acc"]).max() for c in cases)
    colours = {0.5: "#1f77b4", 1.0: "#2ca02c", 1.5: "#d62728"}
    for (a1, a2), c in zip(axes, h["cases"]):
        col = colours.get(c["sigma"], "#444")
        lab = f"σ = {c['sigma']:g}" + (f" ({var.name} = {c['design'][var.name]:.4g} {unit_text(var.unit)})" if var else "")
        if c["acc"] is None:
            for ax in (a1, a2):
                ax.text(0.5, 0.5, f"{lab}: {c['error']}", transform=ax.transAxes, ha="center")
            continue
        rms = float(np.sqrt(np.mean(c["acc"] ** 2)))
        spectral_a = float(c["row"]["a_rms@" + h["point"]])
        a1.plot(t, c["acc"], color=col, lw=0.6, rasterized=True,
                label=f"{lab}: simulated RMS {rms:.3g} m/s² (spectral a_rms {spectral_a:.3g} m/s²)")
        a1.set_ylim(-1.1 * amax, 1.75 * amax)  # headroom for the legend
        a1.set_ylabel(f"acceleration at\n{h['point']} [m/s²]")
        a1.legend(fontsize=7, loc="upper left", framealpha=0.9)
        if c["tau"] is not None:
            tau = c["tau"] * 1e-6
            spectral = float(c["row"][f"tau_peak@{h['spring']}"]) * 1e-6
            static = float(c["row"][f"tau_static@{h['spring']}"]) * 1e-6
            a2.plot(t, tau, color=col, lw=0.6, rasterized=True,
                    label=f"{lab}: simulated max {tau.max():.4g} MPa (spectral τ_peak {spectral:.4g} MPa)")
            a2.axhline(static, color="#555", lw=0.8, ls=":", label=f"static stress {static:.4g} MPa")
            lo, hi = tau.min(), tau.max()
            span = hi - lo
            if limit:
                lim = limit[1] * 1e-6
                if lo - 1.5 * span <= lim <= hi + 1.5 * span:  # near the trace: draw it
                    a2.axhline(lim, color="#d62728", lw=1.4, ls="--", label=f"limit on {limit[0]}: {lim:g} MPa")
                    lo, hi = min(lo, lim), max(hi, lim)
                else:  # far away: say where it is rather than squash the trace
                    side = "below" if lim < lo else "above"
                    a2.plot([], [], color="#d62728", lw=1.4, ls="--",
                            label=f"limit on {limit[0]}: {lim:g} MPa ({side} this axis)")
            span = hi - lo
            a2.set_ylim(lo - 0.15 * span, hi + 0.9 * span)
            a2.set_ylabel(f"shear stress,\n{h['spring']} [MPa]")
            a2.legend(fontsize=7, loc="upper left", framealpha=0.9, ncol=1)
        a1.grid(True, alpha=0.3)
        a2.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time t [s]")
    axes[-1, 1].set_xlabel("time t [s]")
    axes[0, 0].set_title(f"Car-body acceleration (unweighted)\nat the point of largest a_w: {h['point']}",
                         fontsize=10)
    axes[0, 1].set_title(f"Coil shear stress (static + dynamic)\nmost stressed {h['stage']} spring: "
                         f"{h['spring']}", fontsize=10)
    dt = t[1] - t[0]
    page.figure("time_history", fig, "Time-domain check",
                f"Periodic steady-state response of the chosen design and of its {var.name if var else ''} scaled "
                f"by σ = {', '.join(f'{s:g}' for s in h['sigmas'])} on one {t[-1] + dt:g} s track realisation "
                f"(dt = {dt:g} s, exact first-order-hold integration): unweighted acceleration at {h['point']} and "
                f"τ(t) = s·|F_static/n + k₁·δ(t)| of spring {h['spring']}, with the spectral values for comparison "
                f"(seed 003 Figs 7–8).")


# ---------------------------------------------------------------- the deviation report

def _parameter_info(spec, name):
    """(label, unit) of a deviation parameter."""
    for v in spec.variables:
        if v.name == name:
            return f"{v.name} ({variable_words(v)})", unit_text(v.unit)
    words, unit = OPERATING.get(name, (name, "-"))
    return words, unit


def _mark_infeasible(ax, x, y, feas, colour):
    bad = ~feas & np.isfinite(y)
    if bad.any():
        ax.scatter(x[bad], y[bad], s=60, facecolors="white", edgecolors=colour, linewidths=1.5, zorder=6)
        ax.scatter(x[bad], y[bad], s=18, marker="x", color="#d62728", zorder=7)
    return bool(bad.any())


def _infeasible_handle():
    return Line2D([], [], marker="X", mfc="#d62728", mec="#444", ms=8, ls="", label="infeasible design")


def _legend(ax, extra=(), **kw):
    h, _ = ax.get_legend_handles_labels()
    ax.legend(handles=h + [e for e in extra if e is not None], fontsize=8, **kw)


def _plain_log(axis):
    """Log axis ticks as plain numbers (300, 500, 1000 MPa rather than 3×10²)."""
    from matplotlib import ticker

    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    lo, hi = sorted(axis.get_view_interval())
    if lo > 0 and hi / lo < 100:
        axis.set_minor_formatter(ticker.FuncFormatter(
            lambda v, _: f"{v:g}" if v > 0 and round(v / 10 ** np.floor(np.log10(v))) in (2, 3, 5) else ""))


def _stress_axis(ax, stresses, lim, limit):
    """Draw the stress limit (MPa) and go logarithmic when the stresses span over 4×."""
    if lim:
        ax.axhline(lim, color="#d62728", ls="--", lw=1.4, label=f"limit {limit[0]} ≤ {lim:g} MPa")
    ys = np.asarray(stresses, dtype=float)
    ys = ys[np.isfinite(ys)]
    if len(ys) and ys.max() / max(ys.min(), 1e-9) > 4:
        ax.set_yscale("log")
        _plain_log(ax.yaxis)


def _deviation_report(run, page):
    m = run.manifest()
    spec = _source_spec(run)
    table = run.table("deviation.csv")
    page.title = f"railmoo deviation study {run.id}"
    feas_all = _bool(table["feasible"])
    params = list(dict.fromkeys(table["parameter"]))
    design = m.get("design", {})
    nominal = table[np.isclose(table["sigma"].to_numpy(float), 1.0)]
    page.summary += [
        ("problem", html.escape(f"{spec.name} — {spec.description}" if spec.description else spec.name)),
        ("source run", html.escape(str(m.get("run")))),
        ("operating condition", html.escape(_operating_text(spec))),
        ("algorithm of the source run", html.escape(_algorithm_text(m.get("algorithm")))),
        ("design (σ = 1)", html.escape(f"{m.get('design_rule', 'knee')}: "
                                       + ", ".join(f"{k} = {v:.4g} {_parameter_info(spec, k)[1]}"
                                                   for k, v in design.items()))),
        ("σ values", html.escape(", ".join(f"{s:g}" for s in m.get("sigmas", sorted(table["sigma"].unique()))))),
        ("evaluations", html.escape(f"{len(table)} ({int(feas_all.sum())} feasible)")),
    ]
    if len(nominal):
        r0 = nominal.iloc[0]
        page.summary += [("ride comfort aw_max (σ = 1)", _comfort_html(float(r0["aw_max"])))]
        for metric in ("tau_rms_total_max", "tau_peak_max"):
            page.summary += [(f"{metric} (σ = 1)", f"{float(r0[metric]) * 1e-6:.4g} MPa")]
    limit = _stress_limit(spec)
    lim = limit[1] * 1e-6 if limit else None

    # Overview: every parameter on one axes (seed 003 Figs 5–6).
    fig = _new_figure(12, 4.8)
    a1, a2 = fig.subplots(1, 2)
    colours = [f"C{i}" for i in range(10)]
    any_bad = False
    for i, p in enumerate(params):
        d = table[table["parameter"] == p].sort_values("sigma")
        s, feas = d["sigma"].to_numpy(float), _bool(d["feasible"])
        aw, tp = d["aw_max"].to_numpy(float), shown("tau_peak_max", d["tau_peak_max"])
        label = _parameter_info(spec, p)[0]
        a1.plot(s, aw, "-o", color=colours[i % 10], ms=4, label=label)
        a2.plot(s, tp, "-o", color=colours[i % 10], ms=4, label=label)
        any_bad = _mark_infeasible(a1, s, aw, feas, colours[i % 10]) | any_bad
        _mark_infeasible(a2, s, tp, feas, colours[i % 10])
    _stress_axis(a2, shown("tau_peak_max", table["tau_peak_max"]), lim, limit)
    a1.set_ylabel(metric_label("aw_max", long=False))
    a2.set_ylabel(metric_label("tau_peak_max", long=False))
    a1.set_title("Acceleration against deviation σ")
    a2.set_title("Peak shear stress against deviation σ")
    for ax in (a1, a2):
        ax.set_xlabel("deviation σ = value / value at the chosen design [-]")
        ax.grid(True, which="both", alpha=0.3)
    _legend(a1, [_infeasible_handle() if any_bad else None])
    _legend(a2, [_infeasible_handle() if any_bad else None])
    page.figure("deviation_overview", fig, "Deviation overview",
                "aw_max (left) and tau_peak_max (right) when each parameter alone is scaled by σ about the "
                "chosen design, infeasible points hollow with a red cross, the stress limit dashed.")

    # One figure and one table per parameter (seed 003 Figs 5–6, Tables 3–4).
    for p in params:
        d = table[table["parameter"] == p].sort_values("sigma").reset_index(drop=True)
        s, feas = d["sigma"].to_numpy(float), _bool(d["feasible"])
        label, unit = _parameter_info(spec, p)
        fig = _new_figure(12, 4.4)
        a1, a2 = fig.subplots(1, 2)
        aw = d["aw_max"].to_numpy(float)
        a1.plot(s, aw, "-o", color="C0", ms=5, label="aw_max")
        bad = _mark_infeasible(a1, s, aw, feas, "C0")
        for metric, c in (("tau_rms_total_max", "C1"), ("tau_peak_max", "C2")):
            y = shown(metric, d[metric])
            a2.plot(s, y, "-o", color=c, ms=5, label=metric)
            _mark_infeasible(a2, s, y, feas, c)
        _stress_axis(a2, shown("tau_peak_max", d["tau_peak_max"]), lim, limit)
        values = d["value"].to_numpy(float)
        nominal_value = float(values[np.argmin(np.abs(s - 1))]) if len(s) else 0.0
        for ax in (a1, a2):
            ax.set_xlabel("deviation σ [-]")
            ax.grid(True, which="both", alpha=0.3)
            _legend(ax, [_infeasible_handle() if bad else None])
            if nominal_value:
                top = ax.secondary_xaxis("top", functions=(lambda x, v=nominal_value: x * v,
                                                           lambda x, v=nominal_value: x / v))
                top.set_xlabel(f"{p} [{unit}]", fontsize=8)
                top.tick_params(labelsize=7)
        a1.set_ylabel(metric_label("aw_max", long=False))
        a2.set_ylabel("coil shear stress, worst spring [MPa]")
        fig.suptitle(f"Deviation of {label}", fontsize=11)
        safe = _safe(p)
        page.figure(f"deviation_{safe}", fig, f"Deviation of {label}",
                    f"aw_max (left) and tau_rms_total_max, tau_peak_max (right) against σ, {p} scaled by σ about "
                    f"its chosen value {nominal_value:.4g} {unit} (top axis), others held; infeasible points hollow.")
        tab = pd.DataFrame({
            "σ [-]": s,
            f"{p} [{unit}]": values,
            "acceleration aw_max [m/s²]": aw,
            "stress tau_rms_total_max [MPa]": shown("tau_rms_total_max", d["tau_rms_total_max"]),
            "tau_peak_max [MPa]": shown("tau_peak_max", d["tau_peak_max"]),
            "feasible": ["yes" if f else f"no: {r}" for f, r in zip(feas, d["reason"])],
        })
        page.table(f"deviation_{safe}", tab, f"Table: deviation of {label}",
                   f"Seed 003 Tables 3–4 layout: the metrics for each σ of {p}; σ = 1 is the chosen design.",
                   highlight=list(np.isclose(s, 1.0)), dim=list(~feas), heading=False)


# ---------------------------------------------------------------- the sweep report

def _sweep_report(run, page):
    m = run.manifest()
    table = run.table("sweep.csv")
    spec = _source_spec(run)
    page.title = f"railmoo sweep {run.id}"
    if table is None or not len(table):
        page.summary += [("status", html.escape(f"{m.get('status')}: no sweep.csv yet"))]
        return
    feas = _bool(table["feasible"])
    speeds = sorted(table["speed"].unique())
    ecc = sorted(table["eccentricity"].unique())
    classes = sorted(table["track_class"].unique())
    op = spec.operating
    ref_e = op.eccentricity if op.eccentricity in ecc else ecc[0]
    ref_c = op.track_class if op.track_class in classes else classes[0]
    page.summary += [
        ("problem", html.escape(f"{spec.name} — {spec.description}" if spec.description else spec.name)),
        ("objectives", html.escape("minimize " + ", ".join(spec.objectives))),
        ("constraints", html.escape(_constraint_text(spec))),
        ("conditions", html.escape(f"{len(table)}: speeds {', '.join(f'{v:g}' for v in speeds)} m/s; "
                                   f"eccentricities {', '.join(f'{e:g}' for e in ecc)} m; "
                                   f"track classes {', '.join(str(c) for c in classes)} "
                                   f"({op.track_model})")),
        ("feasible conditions", html.escape(f"{int(feas.sum())} of {len(table)}")),
        ("design rule", html.escape(str(m.get("rule", "knee")) if len(spec.objectives) > 1
                                    else f"best {spec.objectives[0]} (one objective)")),
        ("algorithm", html.escape(_algorithm_text(m.get("algorithm")))),
        ("status", html.escape(str(m.get("status")))),
    ]
    _table_sweep(page, spec, table, feas)
    by_path = {v.path: v for v in spec.variables}
    cp, cs = by_path.get("primary.damping"), by_path.get("secondary.damping")
    dp, ds = by_path.get("primary.coil.d"), by_path.get("secondary.coil.d")
    hollow = Line2D([], [], marker="o", mfc="white", mec="#444", ls="", ms=8,
                    label="no feasible design — least infeasible shown")
    markers = "osD^v<>p"
    styles = ["-", "--", ":", "-."]
    plotted = []  # (values, feasible) of the figure being drawn

    def series(ax, d, var, colour, label, marker="o", ls="-"):
        d = d.sort_values("speed")
        x, y, f = d["speed"].to_numpy(float), d[var.name].to_numpy(float), _bool(d["feasible"])
        ax.plot(x, y, ls=ls, color=colour, lw=1.4, marker=marker, ms=7, mfc=colour, mec=colour, label=label)
        plotted.append((y, f))
        ax.scatter(x[f], y[f], marker=marker, s=45, color=colour, zorder=5)
        ax.scatter(x[~f], y[~f], marker=marker, s=75, facecolors="white", edgecolors=colour, linewidths=1.6,
                   zorder=6)

    def grouped(ax, d, column, groups, variables, label):
        """One colour per group (eccentricity or track class), one line style per variable."""
        for i, g in enumerate(groups):
            for j, v in enumerate(variables):
                series(ax, d[d[column] == g], v, f"C{i}", label(v, g), markers[j % len(markers)],
                       styles[j % len(styles)])

    def finish(ax, fig, var_list, name, title, caption):
        y = np.concatenate([p[0] for p in plotted]) if plotted else np.array([])
        bad = bool(plotted) and not np.concatenate([p[1] for p in plotted]).all()
        plotted.clear()
        y = y[np.isfinite(y) & (y > 0)]
        if all(v.log for v in var_list) and len(y) and y.max() / y.min() > 3:  # log only over a wide span
            ax.set_yscale("log")
        ax.set_xlabel("speed v [m/s]")
        unit = unit_text(var_list[0].unit)
        ax.set_ylabel(("optimal " + variable_label(var_list[0]) if len(var_list) == 1
                       else f"optimal {' and '.join(v.name for v in var_list)} [{unit}]"))
        ax.grid(True, which="both", alpha=0.3)
        h, _ = ax.get_legend_handles_labels()
        if bad:
            h.append(hollow)
        ax.legend(handles=h, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_title(title)
        page.figure(name, fig, title, caption)

    for var, fig_no, name in ((cp, 9, "sweep_cp"), (cs, 10, "sweep_cs")):
        if var is None:
            continue
        fig = _new_figure(9, 5)
        ax = fig.add_subplot()
        d0 = table[table["track_class"] == ref_c]
        for i, e in enumerate(ecc):
            series(ax, d0[d0["eccentricity"] == e], var, f"C{i}", f"e = {e:g} m", markers[i % len(markers)])
        finish(ax, fig, [var], name, f"Optimal {variable_words(var)} {var.name} against speed (seed 003 Fig. {fig_no})",
               f"The optimal {var.name} of every condition against speed, one line per eccentricity, track class "
               f"{ref_c}; hollow markers: no feasible design, the least infeasible shown.")
    if dp is not None or ds is not None:
        fig = _new_figure(9, 5)
        ax = fig.add_subplot()
        vs = [v for v in (dp, ds) if v is not None]
        grouped(ax, table[table["track_class"] == ref_c], "eccentricity", ecc, vs,
                lambda v, e: f"{v.name}, e = {e:g} m")
        finish(ax, fig, vs, "sweep_diameters", "Optimal wire diameters against speed (seed 003 Fig. 11)",
               f"Optimal {' and '.join(v.name for v in vs)} against speed, one colour per eccentricity, track class "
               f"{ref_c}; hollow markers: no feasible design, the least infeasible shown.")
    dampings = [v for v in (cp, cs) if v is not None]
    if dampings:
        fig = _new_figure(9, 5)
        ax = fig.add_subplot()
        grouped(ax, table[table["eccentricity"] == ref_e], "track_class", classes, dampings,
                lambda v, c: f"{v.name}, track class {c}")
        finish(ax, fig, dampings, "sweep_track", "Optimal dampings against speed per track class (seed 003 Fig. 12)",
               f"Optimal {' and '.join(v.name for v in dampings)} against speed, one colour per track class, "
               f"eccentricity {ref_e:g} m; hollow markers: no feasible design, the least infeasible shown.")


def _table_sweep(page, spec, table, feas):
    out = {"speed [m/s]": table["speed"], "eccentricity [m]": table["eccentricity"],
           "track class": table["track_class"].astype(int),
           "feasible": ["yes" if f else "no" for f in feas], "chosen": table["chosen"].astype(str),
           "front size": table["front_size"].astype(int)}
    for v in spec.variables:
        if v.name in table:
            out[f"{v.name} [{unit_text(v.unit)}]"] = table[v.name].to_numpy(float)
    for metric in ("aw_max", "tau_rms_total_max", "tau_peak_max", "tau_static_max",
                   *[c for c in table.columns if c in spec.objectives]):
        if metric in table and f"{metric} [{display_unit(metric)[0]}]" not in out:
            out[f"{metric} [{display_unit(metric)[0]}]"] = shown(metric, table[metric])
    if "aw_max" in table:
        out["ISO 2631 comfort (aw_max)"] = [comfort_band(a) for a in table["aw_max"].to_numpy(float)]
    for c in table.columns:
        mm = re.fullmatch(r"margin:(.+?)(<=|>=) \[(SI|-)\]", c)
        if not mm:
            continue
        metric, op, kind = mm.groups()
        sign = "≤" if op == "<=" else "≥"
        if kind == "SI":
            unit, scale = display_unit(metric)
            out[f"margin to {metric} {sign} limit [{unit}]"] = table[c].to_numpy(float) * scale
        else:
            out[f"margin to {metric} {sign} limit [%]"] = 100 * table[c].to_numpy(float)
    out["reason"] = table["reason"].astype(str)
    out["run"] = table["run"].astype(str)
    df = pd.DataFrame(out)
    page.table("sweep_conditions", df, "Conditions",
               "One row per operating condition: its chosen design (for conditions without a feasible design, "
               "the least infeasible one, greyed), its metrics, the constraint margins (negative: violated) "
               "and the run holding it.", dim=list(~feas))


# ---------------------------------------------------------------- entry point

def write_report(run, out_root="reports"):
    """Write the HTML report of a run, a sweep or a deviation study.

    Parameters
    ----------
    run : moo.runs.Run
        An optimization run (kind "run"), a sweep or a deviation study.
    out_root : path
        Reports folder; the report goes to ``<out_root>/<run.id>/``.

    Returns
    -------
    pathlib.Path
        The written ``index.html``, with its PNG/SVG figures and CSV tables beside it.
    """
    folder = Path(out_root) / run.id
    folder.mkdir(parents=True, exist_ok=True)
    page = _Page(folder, f"railmoo report {run.id}")
    kind = run.kind
    if kind == "run":
        _run_report(run, page)
    elif kind == "deviation":
        _deviation_report(run, page)
    elif kind == "sweep":
        _sweep_report(run, page)
    else:
        raise RunError(f"{run.id!r}: no report for a folder of kind {kind!r}")
    path = folder / "index.html"
    write_atomic(path, page.render())
    return path


def self_contained_report(run, out_root="reports"):
    """The report of ``run`` as one HTML document (figures and tables inlined as data
    URIs), written first if missing or older than the run's manifest."""
    import base64

    path = Path(out_root) / run.id / "index.html"
    if not path.exists() or path.stat().st_mtime < run.manifest_path.stat().st_mtime:
        path = write_report(run, out_root)
    kinds = {"png": "image/png", "svg": "image/svg+xml", "csv": "text/csv"}

    def inline(match):
        attr, name, ext = match.groups()
        data = base64.b64encode((path.parent / f"{name}.{ext}").read_bytes()).decode()
        return f'{attr}="data:{kinds[ext]};base64,{data}"'

    return re.sub(r'(src|href)="([A-Za-z0-9_.-]+)\.(png|svg|csv)"', inline, path.read_text())
