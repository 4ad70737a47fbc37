"""What the benchmark solves: its scenarios, grid sizes, solver groups and the oracles' problems.

The problem families themselves (:func:`problems.families.scaling_problem`,
:func:`problems.families.perturbed`) live with the model, where tests import them too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from problems.errors import JerkplanError

from .timing import Caps

#: LP solvers that keep their basis between solves (``warm_start=True``), timed on re-plans
WARM_SOLVERS = ("banded_simplex", "highspy")
#: jerkplan's own structure-exploiting solvers, timed on the scaling families too
NATIVE_SOLVERS = ("banded_simplex", "banded_ipm")
#: solvers timed against banded_ipm in the report's "solver peers" section
PEER_SOLVERS = ("hpipm", "fatrop", "proxqp", "piqp", "highs", "osqp")
#: Configurations the quick run leaves out, with why (measured on ``normal``, N = 300, this machine).
SLOW_IN_QUICK = {("autoware_qp", "qpoases"): "one solve takes ~130 s (4226 working-set changes of the sparse "
                                             "qpOASES on Autoware's QP; it cannot be interrupted)"}
#: Grid sizes of the scaling families, full run and ``--quick``.
SIZES = (100, 300, 1000, 3000, 10000)
QUICK_SIZES = (100, 300, 1000)
#: Wall-time cap of one configuration, s (``--case-budget``): its probe, untimed and timed calls.
CASE_BUDGET_S = 5.0
#: Hard limit on one call, s (``--solve-limit``): the call is killed and its row says ``timeout``.
SOLVE_LIMIT_S = 10.0
#: The NLOPT baseline's own hard limit, s: one SLSQP solve on ``normal`` took 20-46 s here.
NLOPT_LIMIT_S = 120.0
#: The scaling families' hard limit over ``--solve-limit``: their grids reach 33 times N = 300,
#: and Ipopt's first call at N = 10 000 (build 4.5 s included) took 18 s here under a load of 7.
SCALING_LIMIT_FACTOR = 6.0


@dataclass(frozen=True)
class Cases:
    """One run's choice of problems and effort.

    Attributes
    ----------
    quick : bool
        ``--quick``: one scenario, few runs, N <= 1000.
    runs : int
        Timed runs per configuration at most (30; quick 5).
    budget_s : float
        Seconds of timed runs per configuration at most (2; quick 0.4).
    names : tuple of str
        The N = 300 built-in scenarios timed (the on-road ones have their own grids:
        ``jerkplan simulate``); quick: ``normal``.
    replan_names : tuple of str
        Scenarios re-planned after :func:`problems.families.perturbed` (all but ``paper``).
    sizes : tuple of int
        Grid sizes of the scaling families.
    rounds : int
        Interleaved rounds of the head-to-head timing of issue 14's targets: ``runs`` if given, else
        41 (quick 11).
    caps : Caps
        The case budget and the hard limit on one call (:class:`~evaluation.bench.timing.Caps`;
        :data:`CASE_BUDGET_S`, :data:`SOLVE_LIMIT_S`).
    """

    quick: bool
    runs: int
    budget_s: float
    names: tuple[str, ...]
    replan_names: tuple[str, ...]
    sizes: tuple[int, ...]
    caps: Caps = Caps(CASE_BUDGET_S, SOLVE_LIMIT_S)
    rounds: int = 41

    @property
    def scaling_caps(self) -> Caps:
        """The caps of the scaling families: the case budget, the hard limit times
        :data:`SCALING_LIMIT_FACTOR`."""
        limit = self.caps.limit_s
        return Caps(self.caps.case_s, None if limit is None else limit * SCALING_LIMIT_FACTOR)

    @property
    def scaling_reference(self) -> str:
        """The scenario whose fastest solver per formulation is timed on the scaling families."""
        return "paper" if "paper" in self.names else self.names[0]


def cases(quick: bool = False, runs: int | None = None, sizes: Sequence[int] | None = None,
          case_budget_s: float | None = CASE_BUDGET_S, solve_limit_s: float | None = SOLVE_LIMIT_S) -> Cases:
    """The :class:`Cases` of a full or ``--quick`` run (``runs``, ``sizes``, the caps: overrides;
    a cap of ``None`` is no cap). A cap that is not a positive finite number of seconds is a
    one-line :class:`~problems.errors.JerkplanError` naming it."""
    from problems.scenario import builtin_scenarios

    for field, v in (("case_budget_s", case_budget_s), ("solve_limit_s", solve_limit_s)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                              or v <= 0):
            raise JerkplanError(f"{field} must be a positive finite number of seconds, got {v!r}")
    names = ("normal",) if quick else tuple(n for n in builtin_scenarios() if not n.startswith("onroad_"))
    return Cases(quick=quick, runs=runs or (5 if quick else 30), budget_s=0.4 if quick else 2.0, names=names,
                 replan_names=("normal",) if quick else tuple(n for n in names if n != "paper"),
                 sizes=tuple(sizes or (QUICK_SIZES if quick else SIZES)),
                 caps=Caps(None if case_budget_s is None else float(case_budget_s),
                           None if solve_limit_s is None else float(solve_limit_s)),
                 rounds=runs or (11 if quick else 41))


def oracle_problems(names: Sequence[str], quick: bool = False) -> dict[str, Any]:
    """The oracles' problems: the benchmark's built-ins (speed zones: TOPP-RA and COPP only), two
    straight 30 m roads with constant limits where Ruckig applies too (free end, stop at the
    end) and, in the full run, the straight on-road scenarios (a static obstacle, a cut-in)."""
    from problems.problem import Problem
    from problems.scenario import load_scenario

    out = {name: load_scenario(name) for name in names}
    for end in (None, 0.0):
        label = "straight_30m_" + ("free" if end is None else "stop")
        out[label] = Problem.uniform(0.1, 301, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5,
                                     v_terminal=end, name=label)
    if not quick:
        out.update({name: load_scenario(name) for name in ("onroad_stop", "onroad_cutin")})
    return out
