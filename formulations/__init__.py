"""How to pose the problem: one module per formulation, behind a registry.

>>> from problems import load_scenario
>>> from formulations import solve
>>> result = solve(load_scenario("paper"), formulation="lp", solver="highs")
>>> result.status
'solved'
"""

from .base import FORMULATIONS, Formulation, get_formulation, register, solve
from .result import FAILED, INFEASIBLE, SOLVED, UNSAFE, Result
from .solvers import SOLVERS, Limits, SolverSpec

from . import lp, qp, nlp, soft_lp, nlp_time, autoware_qp, qp_linf, slp  # noqa: E402,F401  (registers the built-in formulations)

__all__ = ["FORMULATIONS", "Formulation", "Limits", "Result", "SOLVERS", "SolverSpec", "get_formulation", "register", "solve",
           "SOLVED", "INFEASIBLE", "FAILED", "UNSAFE"]
