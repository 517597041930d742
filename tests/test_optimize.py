"""Algorithm set-up: pymoo algorithms from settings, termination, NSGA-III directions."""

import pytest
from pymoo.util.ref_dirs import get_reference_directions

from moo.optimize import make_algorithm, reference_direction_count, termination
from moo.spec import AlgorithmSettings, SpecError


@pytest.mark.parametrize("partitions, n_obj", [(12, 2), (4, 3), (3, 5)])
def test_reference_direction_count_is_pymoos(partitions, n_obj):
    dirs = get_reference_directions("das-dennis", n_obj, n_partitions=partitions)
    assert reference_direction_count(partitions, n_obj) == len(dirs)


def test_termination_is_a_budget_or_generations():
    assert termination(AlgorithmSettings(gen=7)) == ("n_gen", 7)
    assert termination(AlgorithmSettings(pop=10, evaluations=500)) == ("n_evals", 500)


def test_algorithms_match_their_objective_counts():
    assert type(make_algorithm(AlgorithmSettings(name="nsga2", pop=20), 2)).__name__ == "NSGA2"
    assert type(make_algorithm(AlgorithmSettings(name="ga", pop=20), 1)).__name__ == "GA"
    nsga3 = make_algorithm(AlgorithmSettings(name="nsga3", pop=20, partitions=12), 2)
    assert len(nsga3.ref_dirs) == 13
    with pytest.raises(SpecError, match="needs exactly one objective"):
        make_algorithm(AlgorithmSettings(name="ga"), 2)
    with pytest.raises(SpecError, match="two or more objectives"):
        make_algorithm(AlgorithmSettings(name="nsga2"), 1)
    with pytest.raises(SpecError, match="reference directions"):
        make_algorithm(AlgorithmSettings(name="nsga3", pop=8, partitions=12), 2)
