"""The pymoo problem: search space, F and G (normalisation, penalties), maximised objectives.

References: the problem file's bounds and limit, hand-computed constraint values, and
the DESIGN §7 rule that physically rejected designs get finite penalties."""

import numpy as np
import pytest

import moo
from moo.evaluation import evaluate_arrays
from moo.problem import PENALTY_OBJECTIVE, PENALTY_VIOLATION, objectives_and_constraints
from run_checks import DESIGN, LIMIT, LIMIT_METRIC, NSGA, OBJECTIVES

SPEC = moo.load_problem_spec(NSGA)


def test_search_space_is_log10_for_dampings():
    p = moo.load_problem(NSGA)
    for j, name in enumerate(p.var_names):
        lo, hi = DESIGN[name]["bounds"]
        log = name.startswith("c_")  # dampings: log by default (DESIGN §7 / README)
        assert p.xl[j] == pytest.approx(np.log10(lo) if log else lo)
        assert p.xu[j] == pytest.approx(np.log10(hi) if log else hi)
    X = np.array([[2e4, 5e5, 0.04, 0.06], [1e6, 1e4, 0.07, 0.03]])
    np.testing.assert_allclose(p.to_physical(p.to_search(X)), X, rtol=1e-14)


def test_objectives_and_constraints_of_evaluated_designs():
    rng = np.random.default_rng(7)
    X = np.column_stack([10 ** rng.uniform(4, 6, 60), 10 ** rng.uniform(4, 6, 60),
                         rng.uniform(0.03, 0.07, 60), rng.uniform(0.03, 0.07, 60)])
    X[0, 1] = -1.0  # non-physical
    p = moo.load_problem(NSGA)
    out = {}
    p._evaluate(p.to_search(np.abs(X)), out)  # the pymoo route takes search-space vectors
    result = evaluate_arrays(SPEC, X)
    F, G = p.objectives_and_constraints(result.metrics, result.valid)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(G))
    assert (F[0] == PENALTY_OBJECTIVE).all() and (G[0] == PENALTY_VIOLATION).all()
    ok = result.valid
    np.testing.assert_array_equal(F[ok], np.column_stack([result.metrics[o][ok] for o in OBJECTIVES]))
    np.testing.assert_allclose(G[ok, 0], result.metrics[LIMIT_METRIC][ok] / LIMIT - 1, rtol=1e-12)
    # feasible ⇔ G ≤ 0 for valid designs
    np.testing.assert_array_equal(result.feasible[ok], G[ok, 0] <= 0)
    assert out["F"].shape == (60, 2) and np.all(np.isfinite(out["F"]))


def test_constraint_normalisation_and_signs_by_hand():
    metrics = {"a": np.array([1.0, 3.0]), "b": np.array([-6.0, -2.0]), "c": np.array([0.5, np.nan])}
    valid = np.array([True, True])
    # a ≤ 2: (a − 2)/2; b ≥ −4: −(b + 4)/4; c maximised: F = −c
    F, G = objectives_and_constraints(metrics, valid, ["a", "c"], [("a", 2.0, 1.0), ("b", -4.0, -1.0)],
                                      maximize=("c",))
    np.testing.assert_allclose(G[0], [-0.5, 0.5])
    assert F[0].tolist() == [1.0, -0.5]
    # a non-finite objective is a penalty, not a NaN for pymoo
    assert (F[1] == PENALTY_OBJECTIVE).all() and (G[1] == PENALTY_VIOLATION).all()


def test_operating_overrides_reach_the_problem():
    p = moo.load_problem(NSGA, speed=40.0, eccentricity=-1.0, track_class=5)
    op = p.spec.operating
    assert (op.speed, op.eccentricity, op.track_class) == (40.0, -1.0, 5)
