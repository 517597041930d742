"""Decisions on sets of designs, each made here once: the sign of maximised objectives,
non-dominated sets, the hypervolume and its normalisation, the knee point, the choice
rules of sweeps and constraint margins.

Optimizers, the run store, studies, reports, the benchmark and the service call these;
none of them decides on its own.
"""

from __future__ import annotations

import math
import re

import numpy as np

# ------------------------------------------------------------------ objectives


def objective_signs(objectives, maximize=()):
    """+1 for each minimised objective, −1 for each maximised one: F = sign · value."""
    return np.array([-1.0 if o in maximize else 1.0 for o in objectives])


def objective_matrix(table, objectives, maximize=()):
    """F (n, n_obj) in minimisation form: a maximised objective enters as −value (DESIGN §7).

    Parameters
    ----------
    table : DataFrame or dict of arrays
        Metric columns (SI).
    objectives : sequence of str
        Objective metrics, in the problem's order.
    maximize : collection of str
        The objectives that are maximised.
    """
    signs = objective_signs(objectives, maximize)
    cols = [np.asarray(table[o], dtype=float) * sign for o, sign in zip(objectives, signs)]
    return np.column_stack(cols) if cols else np.empty((0, 0))


def nondominated(F):
    """Indices of the non-dominated rows of F (minimisation)."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    if len(F) == 0:
        return np.array([], dtype=int)
    return np.asarray(NonDominatedSorting().do(np.asarray(F), only_non_dominated_front=True))


# ------------------------------------------------------------------ hypervolume

REFERENCE_STRETCH = 1.1  # reference point: ideal + 1.1·(nadir − ideal)
ENOUGH_FEASIBLE = 0.1    # share of the first generation's size that must be feasible


def hypervolume(F, ideal, reference):
    """Share of the box [ideal, reference] (minimisation form) dominated by the points F.

    0 when no point dominates the reference point, 1 when a point sits at the ideal; a
    point past the ideal (better than the problem's ideal) counts as at the ideal, so the
    share never exceeds 1. The reference point must lie beyond the ideal in every objective.
    """
    from pymoo.indicators.hv import HV

    ideal, reference = np.asarray(ideal, float), np.asarray(reference, float)
    if not np.all(reference > ideal):
        raise ValueError(f"hypervolume box: reference point {reference.tolist()} does not lie beyond the "
                         f"ideal {ideal.tolist()} in every objective")
    F = np.asarray(F, dtype=float).reshape(-1, len(ideal))
    if not len(F):
        return 0.0
    return float(HV(ref_point=np.ones(len(ideal)))((np.maximum(F, ideal) - ideal) / (reference - ideal)))


def reference_point(ideal, nadir, stretch=REFERENCE_STRETCH):
    """ideal + stretch·(nadir − ideal): the reference point 10 % beyond the nadir."""
    ideal = np.asarray(ideal, float)
    return ideal + stretch * (np.asarray(nadir, float) - ideal)


class HypervolumeTracker:
    """The hypervolume of a run's feasible non-dominated set, generation by generation.

    The value is the share of a fixed box of objective space that the set dominates
    (0…1). The box runs from the ideal point — 0 for minimised objectives (every metric
    is a magnitude ≥ 0), the problem's ``[objectives] ideal`` for maximised ones — to
    the reference point: the problem's ``[objectives] reference`` when it gives one,
    else ideal + 1.1·(nadir − ideal) with the nadir of the feasible non-dominated set
    (one objective: of the feasible designs of that generation) at the first generation
    after which at least 10 % of the first generation's size (and at least two designs)
    have been feasible. 0 until the reference point exists.

    Parameters
    ----------
    ideal : array_like (n_obj,)
        Lower corner of the box, minimisation form.
    reference : array_like (n_obj,), optional
        Upper corner, fixed by the problem.
    """

    def __init__(self, ideal, reference=None):
        self.ideal = np.asarray(ideal, dtype=float)
        self.reference = None if reference is None else np.asarray(reference, dtype=float)
        self.generation = 0 if reference is not None else None
        self.first_size = None
        self.feasible_seen = 0

    def __call__(self, front, feasible, evaluated, generation):
        """The hypervolume after a generation.

        Parameters
        ----------
        front : (m, n_obj)
            Feasible non-dominated objectives of everything evaluated so far.
        feasible : (k, n_obj)
            Feasible objectives of this generation.
        evaluated : int
            Designs evaluated in this generation.
        generation : int
        """
        front, feasible = np.asarray(front, float), np.asarray(feasible, float)
        if self.first_size is None:
            self.first_size = evaluated
        self.feasible_seen += len(feasible)
        need = max(2, math.ceil(ENOUGH_FEASIBLE * self.first_size))
        if self.reference is None and self.feasible_seen >= need and len(front):
            worst = feasible if front.shape[1] == 1 and len(feasible) else front
            ref = reference_point(self.ideal, worst.max(axis=0))
            if np.all(ref > self.ideal):
                self.reference, self.generation = ref, int(generation)
        if self.reference is None or not len(front):
            return 0.0
        return hypervolume(front, self.ideal, self.reference)

    def box(self):
        """The box as stored in a run's manifest (minimisation form), or None."""
        if self.reference is None:
            return None
        return {"ideal": self.ideal.tolist(), "reference": self.reference.tolist(),
                "generation": self.generation}


def tracker_for(spec):
    """The hypervolume tracker of a problem: its ideal and optional reference point."""
    sign = objective_signs(spec.objectives, spec.maximize)
    ideal = sign * np.array([spec.hypervolume_ideal.get(o, 0.0) for o in spec.objectives])
    reference = None
    if spec.hypervolume_reference:
        reference = sign * np.array([spec.hypervolume_reference[o] for o in spec.objectives])
    return HypervolumeTracker(ideal, reference)


# ------------------------------------------------------------------ the chosen design

def knee_point(F):
    """Index of the knee of a front (DESIGN §7): with two objectives, normalised by the
    front's ideal and nadir, the point farthest from the line through the extremes; with
    more, the point nearest the ideal. F in minimisation form."""
    F = np.asarray(F, dtype=float)
    if not len(F):
        return None
    lo, hi = F.min(axis=0), F.max(axis=0)
    Z = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    if len(F) <= 2:
        return int(np.argmin(Z.sum(axis=1)))
    if F.shape[1] != 2:
        return int(np.argmin(np.linalg.norm(Z, axis=1)))
    a, b = Z[np.argmin(Z[:, 0])], Z[np.argmin(Z[:, 1])]
    d = b - a
    if not np.any(d):
        return int(np.argmin(Z.sum(axis=1)))
    dist = np.abs(d[0] * (Z[:, 1] - a[1]) - d[1] * (Z[:, 0] - a[0])) / np.hypot(*d)
    return int(np.argmax(dist))


KNEE_WHY = {
    1: "the design of {least} {0}",
    2: ("knee point of the front: with each objective scaled to [0, 1] between the front's best "
        "and worst values, the design farthest from the line joining the two extreme designs — "
        "the one where improving either objective further costs most in the other"),
    3: "the design nearest the ideal point, each objective scaled to [0, 1] over the front",
}


def knee_reason(objectives, maximize=()):
    """Why the knee rule picks its design, in words, for this many objectives."""
    least = "greatest" if objectives[0] in maximize else "least"
    return KNEE_WHY[min(len(objectives), 3)].format(*objectives, least=least)


def check_rule(rule):
    """A chosen-design rule: ``knee`` or ``best:<metric>``; ValueError otherwise."""
    if rule != "knee" and not re.fullmatch(r"best:.+", str(rule)):
        raise ValueError(f"--design {rule!r}: expected 'knee' or 'best:<metric>'")
    return rule


def choose(front, objectives, rule="knee", maximize=()):
    """Row index of the chosen design of a front: ``knee`` (default) or ``best:<metric>``
    (least value; greatest for a maximised objective). With one objective the rule is
    always the best value of it. None for an empty front."""
    if front is None or not len(front):
        return None
    F = objective_matrix(front, objectives, maximize)
    if len(objectives) == 1:
        return int(F[:, 0].argmin())
    if rule == "knee":
        return knee_point(F)
    m = re.fullmatch(r"best:(.+)", rule)
    if m and m.group(1) in front.columns:
        sign = objective_signs([m.group(1)], maximize)[0]
        return int((sign * front[m.group(1)].to_numpy(float)).argmin())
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
