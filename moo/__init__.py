"""railmoo: evolutionary multi-objective design of railway vehicle suspensions."""

from .evaluation import evaluate
from .spec import SpecError, load_problem_spec

__all__ = ["evaluate", "load_problem_spec", "SpecError"]
__version__ = "0.1.0"
