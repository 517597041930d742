"""Decisions: objective signs, the knee point, hypervolume and its box, choice rules.

Every expected value is worked by hand from the definitions of DESIGN §7 and the README
(a staircase area, a distance from a line), or is a brute-force non-dominated set."""

import tomllib

import numpy as np
import pandas as pd
import pytest

import moo
from moo.decision import (HypervolumeTracker, check_rule, choose, hypervolume, knee_point, knee_reason,
                          margins, nondominated, objective_matrix, tracker_for)
from moo.runs import start_run
from moo.spec import SpecError
from run_checks import NSGA, ROOT, nondominated_mask, read_csv


def test_knee_point_of_a_hand_made_front():
    # In normalised units the front is (0, 1), (0.2, 0.3), (0.5, 0.15), (1, 0): distances from
    # the line x + y = 1 are 0, 0.354, 0.247, 0 → the second point. Scaled to engineering
    # units (m/s², Pa) so that the normalisation matters.
    Z = np.array([[0, 1], [0.2, 0.3], [0.5, 0.15], [1, 0]])
    F = np.column_stack([0.6 + 0.4 * Z[:, 0], 2e8 + 3e8 * Z[:, 1]])
    assert knee_point(F) == 1
    assert knee_point(F[::-1]) == 2
    # three objectives: the point nearest the ideal of the normalised front
    F3 = np.array([[0, 1, 1], [0.4, 0.4, 0.5], [1, 0, 0.2], [0.9, 0.9, 0]])
    assert knee_point(F3) == 1
    assert knee_point(np.empty((0, 2))) is None


def test_hypervolume_is_a_share_of_the_box():
    # Points (1, 0.5) and (0.5, 1) in the box [0, 2]²: dominated area 1·1.5 + 1.5·1 − 1·1 = 2 of 4.
    F = np.array([[1.0, 0.5], [0.5, 1.0]])
    assert hypervolume(F, [0, 0], [2, 2]) == pytest.approx(0.5)
    assert hypervolume(F[:0], [0, 0], [2, 2]) == 0.0
    assert hypervolume([[3.0, 0.1]], [0, 0], [2, 2]) == 0.0  # beyond the reference point
    assert hypervolume([[0.0, 0.0]], [0, 0], [2, 2]) == pytest.approx(1.0)
    # a point past the ideal counts as at the ideal: (−0.5, 0.5) in [0, 1]² dominates half
    assert hypervolume([[-0.5, 0.5]], [0, 0], [1, 1]) == pytest.approx(0.5)
    assert hypervolume([], [0, 0], [1, 1]) == 0.0
    with pytest.raises(ValueError, match="does not lie beyond the ideal"):
        hypervolume(F, [0, 0], [2, 0])


def test_tracker_waits_for_enough_feasible_designs_then_keeps_its_box():
    hv = HypervolumeTracker(ideal=[0.0, 0.0])
    front = np.array([[1.0, 4.0], [2.0, 2.0]])
    # generation 1: 40 designs, 3 feasible; 10 % of 40 = 4 are needed
    assert hv(front, front[:1].repeat(3, 0), 40, 1) == 0.0 and hv.box() is None
    # generation 2: two more feasible → reference 1.1 × nadir (2, 4) = (2.2, 4.4)
    value = hv(front, front, 40, 2)
    assert hv.box() == {"ideal": [0.0, 0.0], "reference": pytest.approx([2.2, 4.4]), "generation": 2}
    # [1, 2.2]×[4, 4.4] ∪ [2, 2.2]×[2, 4.4], overlap [2, 2.2]×[4, 4.4]
    area = 1.2 * 0.4 + 0.2 * 2.4 - 0.2 * 0.4
    assert value == pytest.approx(area / (2.2 * 4.4))
    # later generations keep the box, and the value stays a share (≤ 1)
    better = np.array([[0.5, 1.0]])
    assert hv(better, better, 40, 3) == pytest.approx((2.2 - 0.5) * (4.4 - 1.0) / (2.2 * 4.4))
    assert hv.box()["generation"] == 2


def test_one_objective_takes_the_worst_feasible_design_of_the_generation():
    hv = HypervolumeTracker(ideal=[0.0])
    value = hv(np.array([[0.7]]), np.array([[0.7], [0.9], [1.0]]), 10, 1)
    assert hv.box()["reference"] == pytest.approx([1.1])
    assert value == pytest.approx(1 - 0.7 / 1.1)


def test_objective_signs_and_choice_rules():
    front = pd.DataFrame({"aw_max": [0.6, 0.7, 0.9], "tau": [3e8, 2e8, 1e8], "life": [5.0, 9.0, 7.0]})
    F = objective_matrix(front, ["aw_max", "life"], maximize={"life"})
    np.testing.assert_array_equal(F, [[0.6, -5.0], [0.7, -9.0], [0.9, -7.0]])
    assert nondominated(F).tolist() == [0, 1]
    assert choose(front, ["aw_max"]) == 0
    assert choose(front, ["life"], maximize={"life"}) == 1
    assert choose(front, ["aw_max", "tau"], "best:tau") == 2
    assert choose(front, ["aw_max", "life"], "best:life", maximize={"life"}) == 1
    assert choose(front.iloc[:0], ["aw_max", "tau"]) is None
    with pytest.raises(ValueError, match="expected 'knee' or 'best:<metric>'"):
        check_rule("middle")
    with pytest.raises(ValueError, match="metric of the front"):
        choose(front, ["aw_max", "tau"], "best:nothing")


def test_the_knee_reason_says_least_or_greatest():
    assert knee_reason(["aw_max"]) == "the design of least aw_max"
    assert knee_reason(["life"], {"life"}) == "the design of greatest life"
    assert "farthest from the line" in knee_reason(["aw_max", "tau"])


def test_margins_are_limit_minus_value():
    spec = moo.load_problem_spec(NSGA)
    out = margins(spec, {"tau_peak_max": 450e6})
    assert out["margin:tau_peak_max<= [SI]"] == pytest.approx(50e6)
    assert out["margin:tau_peak_max<= [-]"] == pytest.approx(0.1)


def _problem(tmp_path, objectives):
    doc = (ROOT / NSGA).read_text().replace('vehicle = "vehicles/', f'vehicle = "{ROOT}/problems/vehicles/')
    start = doc.index("[objectives]")
    end = doc.index("[[constraints]]")
    path = tmp_path / "p.toml"
    path.write_text(doc[:start] + objectives + "\n" + doc[end:])
    return path


MAXIMIZE = """[objectives]
minimize = ["aw_max"]
maximize = ["spring_index@secondary"]
ideal = { "spring_index@secondary" = 10.0 }
"""


def test_maximised_objectives_need_an_ideal(tmp_path):
    no_ideal = MAXIMIZE.replace('ideal = { "spring_index@secondary" = 10.0 }', "")
    with pytest.raises(SpecError, match=r"objectives\.ideal: maximised objective 'spring_index@secondary'"):
        moo.load_problem_spec(_problem(tmp_path, no_ideal))
    spec = moo.load_problem_spec(_problem(tmp_path, MAXIMIZE))
    assert spec.objectives == ("aw_max", "spring_index@secondary") and spec.maximize == ("spring_index@secondary",)
    assert tracker_for(spec).ideal.tolist() == [0.0, -10.0]
    bad = MAXIMIZE + 'reference = { aw_max = 2.0, "spring_index@secondary" = 12.0 }\n'
    with pytest.raises(SpecError, match="worse side of the ideal"):
        moo.load_problem_spec(_problem(tmp_path, bad))


def test_a_maximised_objective_runs_to_the_right_front(tmp_path):
    """Minimise aw_max, maximise the secondary spring index: the stored front is the
    brute-force non-dominated set of (aw_max, −index) over every feasible logged design."""
    run = start_run(_problem(tmp_path, MAXIMIZE), {"pop": 16, "gen": 4, "seed": 3}, root=tmp_path / "runs")
    log = read_csv(run.folder / "evaluations.csv")
    feas = log[log["feasible"]]
    F = np.column_stack([feas["aw_max"], -feas["spring_index@secondary"]])
    expected = {tuple(r) for r in feas[nondominated_mask(F)][["c_p", "c_s", "d_p", "d_s"]].to_numpy()}
    front = read_csv(run.folder / "front.csv")
    assert {tuple(r) for r in front[["c_p", "c_s", "d_p", "d_s"]].to_numpy()} == expected
    m = run.manifest()
    assert m["maximize"] == ["spring_index@secondary"]
    assert m["hypervolume_box"]["ideal"] == [0.0, -10.0]
    assert 0.0 <= m["progress"]["hypervolume"] <= 1.0
    assert tomllib.loads((run.folder / "problem.toml").read_text())["objectives"]["maximize"] == \
        ["spring_index@secondary"]
