"""Algorithms, termination and the generation loop (no files: the run store is a hook)."""

from __future__ import annotations

import math

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.moo.nsga3 import NSGA3
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.util.ref_dirs import get_reference_directions

from .decision import objective_signs
from .spec import SpecError


def make_algorithm(settings, n_obj):
    """A pymoo algorithm from :class:`moo.spec.AlgorithmSettings`."""
    ops = dict(crossover=SBX(eta=settings.crossover_eta, prob=settings.crossover_prob),
               mutation=PM(eta=settings.mutation_eta), eliminate_duplicates=True)
    if settings.name == "nsga2":
        _need(n_obj >= 2, "nsga2", "two or more objectives", n_obj)
        return NSGA2(pop_size=settings.pop, **ops)
    if settings.name == "nsga3":
        _need(n_obj >= 2, "nsga3", "two or more objectives (three or more is its purpose)", n_obj)
        dirs = get_reference_directions("das-dennis", n_obj, n_partitions=settings.partitions)
        if settings.pop < len(dirs):
            raise SpecError("<algorithm>", "algorithm.pop", f"NSGA-III needs pop ≥ the {len(dirs)} reference "
                            f"directions of {settings.partitions} partitions, got {settings.pop}")
        return NSGA3(ref_dirs=dirs, pop_size=settings.pop, **ops)
    if settings.name == "ga":
        _need(n_obj == 1, "ga", "exactly one objective", n_obj)
        return GA(pop_size=settings.pop, **ops)
    raise SpecError("<algorithm>", "algorithm.name", f"{settings.name!r} has no pymoo generation loop")


def reference_direction_count(partitions, n_obj):
    """Das–Dennis reference directions of NSGA-III: C(partitions + n_obj − 1, n_obj − 1)."""
    return math.comb(partitions + n_obj - 1, n_obj - 1)


def _need(ok, name, what, n_obj):
    if not ok:
        raise SpecError("<algorithm>", "algorithm.name", f"{name} needs {what}; the problem has {n_obj}")


def termination(settings):
    """pymoo termination: an evaluation budget when set, else a generation count."""
    return ("n_evals", settings.evaluations) if settings.evaluations else ("n_gen", settings.gen)


class MultiStartSLSQP:
    """Multi-start SLSQP (scipy) on a single-objective problem, for comparison with the
    gradient methods of seeds 000/001. One start is one "generation" of the run loop,
    so it checkpoints and resumes like the evolutionary algorithms. Gradients are
    scipy's finite differences in the (log-scaled) search space."""

    def __init__(self, starts=8, maxiter=100):
        self.starts, self.maxiter = starts, maxiter

    def setup(self, problem, termination=None, seed=None, **kwargs):
        if problem.n_obj != 1:
            raise SpecError("<algorithm>", "algorithm.name",
                            f"slsqp needs exactly one objective; the problem has {problem.n_obj}")
        self.problem, self.seed = problem, seed
        self.random_state = np.random.default_rng(seed)
        self.n_gen, self.n_eval, self.results = 0, 0, []
        self.x0 = problem.xl + self.random_state.random((self.starts, problem.n_var)) * (problem.xu - problem.xl)
        return self

    def has_next(self):
        return self.n_gen < self.starts

    def next(self):
        from scipy.optimize import minimize

        p = self.problem
        span = p.xu - p.xl
        seen = {}  # scipy asks for the objective and each constraint separately at the same u

        def evaluate(u):  # u in [0, 1]^n: well-scaled finite differences
            x = (p.xl + np.clip(u, 0, 1) * span)[None, :]
            key = p.to_physical(x).tobytes()  # nearby u (a few ulps apart) can be the same design
            if key not in seen:
                out = {}
                p._evaluate(x, out)
                self.n_eval += 1
                seen[key] = (out["F"][0, 0], out["G"][0], bool(p.batches[-1][1].feasible[0]))
            return seen[key]

        cons = [{"type": "ineq", "fun": (lambda u, j=j: -evaluate(u)[1][j])} for j in range(p.n_ieq_constr)]
        res = minimize(lambda u: evaluate(u)[0], (self.x0[self.n_gen] - p.xl) / span, method="SLSQP",
                       bounds=[(0, 1)] * p.n_var, constraints=cons,
                       options={"maxiter": self.maxiter, "ftol": 1e-9})
        f, _, feasible = evaluate(res.x)  # the start's result, as evaluated (and logged)
        x = p.to_physical(p.xl + np.clip(res.x, 0, 1) * span)[0]
        value = objective_signs(p.objective_names, p.maximize)[0] * f  # F is −value when maximised
        self.results.append({"design": dict(zip(p.var_names, map(float, x))),
                             p.objective_names[0]: float(value), "feasible": feasible,
                             "success": bool(res.success), "message": str(res.message),
                             "iterations": int(res.nit)})
        self.n_gen += 1


def run_generations(algorithm, on_generation, should_stop=lambda: False):
    """Advance ``algorithm`` generation by generation, calling ``on_generation(algorithm)``
    after each; stop early when ``should_stop()`` (checked at generation boundaries)."""
    while algorithm.has_next() and not should_stop():
        algorithm.next()
        on_generation(algorithm)


def build(settings, problem):
    """Set up the algorithm of ``settings`` on ``problem`` with its seed and termination."""
    if settings.name == "slsqp":
        return MultiStartSLSQP(settings.starts).setup(problem, seed=settings.seed)
    algorithm = make_algorithm(settings, problem.n_obj)
    algorithm.setup(problem, termination=termination(settings), seed=settings.seed, verbose=False)
    return algorithm
