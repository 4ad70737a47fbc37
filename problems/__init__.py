"""What to solve: the problem description, scenarios, and the filters that transform a problem."""

from .errors import JerkplanError, ProblemError, ScenarioError, SolverUnavailableError, UnknownNameError
from .jerk_filter import JerkFilterResult, jerk_filter, jerk_filter_problem
from .obstacle_filter import ObstacleFilterResult, velocity_limit_filter
from .problem import Obstacle, Problem
from .scenario import builtin_scenarios, dump_scenario, load_scenario, problem_from_dict, problem_to_dict

__all__ = [
    "JerkplanError", "ProblemError", "ScenarioError", "SolverUnavailableError", "UnknownNameError",
    "JerkFilterResult", "jerk_filter", "jerk_filter_problem", "ObstacleFilterResult", "velocity_limit_filter",
    "Obstacle", "Problem", "builtin_scenarios", "dump_scenario", "load_scenario", "problem_from_dict",
    "problem_to_dict",
]
