"""Design vectors of a problem → the vehicle's stage values and assembled matrices.

The one mapping from a problem's ``[design]`` variables (columns of X, SI units) to the
inputs of :mod:`moo.dynamics`; the evaluator, the benchmark, the time-domain checks and
the report analysis all go through it.
"""

from __future__ import annotations

import numpy as np

from .dynamics.vehicle import assemble, stage_values


def design_vector(spec, design):
    """(n_var,) array from a dict (variable name → SI value) or a vector in ``[design]`` order."""
    if isinstance(design, dict):
        return np.array([float(design[n]) for n in spec.var_names])
    return np.asarray(design, dtype=float)


def design_values(spec, X):
    """Per-design stage values of the vehicle (:func:`moo.dynamics.vehicle.stage_values`).

    Parameters
    ----------
    spec : ProblemSpec
    X : array_like (n, n_var)
        Designs, SI units, columns in ``[design]`` order.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    return stage_values(spec.vehicle, {v.path: X[:, j] for j, v in enumerate(spec.variables)}, len(X))


def assembled(spec, X):
    """The assembled vehicle (M, C, K, inputs, output maps) of designs X at the problem's
    operating condition; returns ``(Assembly, stage values)``."""
    values = design_values(spec, X)
    op = spec.operating
    return assemble(spec.vehicle, values, op.speed, op.eccentricity), values
