"""railmoo: evolutionary multi-objective design of railway vehicle suspensions."""

from .evaluation import evaluate
from .spec import SpecError, load_problem_spec

__all__ = ["evaluate", "load_problem", "load_problem_spec", "SpecError"]
__version__ = "0.1.0"


def __getattr__(name):  # pymoo loads only when a pymoo problem is asked for
    if name == "load_problem":
        from .problem import load_problem

        return load_problem
    raise AttributeError(f"module 'moo' has no attribute {name!r}")
