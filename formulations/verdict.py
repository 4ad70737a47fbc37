r"""The verdict: a result is ``solved`` only when its returned profile says so.

A solver's "optimal" is a claim about *its* variables, to *its* tolerances, in *its* units
(``b = v^2``, rows scaled by the grid). A user reads m/s, m/s^2 and m/s^3. So every result a
solver calls solved is checked here, on the profile jerkplan returns, against the constraints
the formulation imposes as hard ones, in those units:

=================  ==============================================================  ==========
check              what                                                            tolerance
=================  ==============================================================  ==========
initial state      :math:`|v_0 - v0|`, :math:`|a_0 - a0|`                            ``V_TOL``, ``A_TOL``
dynamics           :math:`|(b_{i+1} - b_i)/(2\Delta s_i) - a_i|` (in m/s^2)            ``A_TOL``
dynamics (speed)   :math:`|\sqrt{b_{i+1}} - \sqrt{\max(b_i + 2\Delta s_i a_i, 0)}|`   ``V_TOL`` x max(1, v) + 3.2e-6
terminal           :math:`|a_{N-1}|` with ``a_end="zero"``                             ``A_TOL``
ceiling            :math:`v_i - v_{ceiling,i}` (the formulation's own ceiling)         ``V_TOL``
acceleration       distance of :math:`a_i` to :math:`[a_{\min,i}, a_{\max,i}]`          ``A_TOL``
exact jerk         distance of :math:`(a_{i+1}-a_i) v_i/\Delta s_i` to its limits      ``J_TOL``
=================  ==============================================================  ==========

each tolerance being ``1e-6`` in its unit, times ``max(1, |limit|)`` for the limits (a relative
1e-6 of a 30 m/s ceiling). The dynamics are checked in m/s too: next to standstill 1e-6 m/s^2 on
a 5 cm segment is 3e-4 m/s of speed; the 3.2e-6 m/s is the square root of
:data:`problems.model.B_ROUNDOFF` (1e-11 m^2/s^2 of ``b``), the round-off of an interior point at
rest. Every check is a block's (:mod:`problems.model`): a formulation with a ``model`` is checked
by its blocks (the LP's linearised jerk rows too, at ``10 J_TOL`` in m/s^3); one without says
which of the last three limits it imposes hard (:attr:`formulations.base.Formulation.hard`): the
soft ones none of them; the first four hold for every formulation. A result that breaks one is ``failed``,
and its message says which limit, by how much, where, and what the solver had said.

The objective reported is the formulation's objective *of the returned profile*
(:meth:`formulations.base.Formulation.profile_objective`), not the solver's number; the
solver's own is kept in ``extras["solver_objective"]``. Where the two differ by more than
``OBJ_RTOL`` relative, the solver's claim of optimality rested on a number that is not its
profile's (``banded_ipm``'s :math:`c^Tx + x^THx/2` with :math:`H \sim 1/\Delta s^3` on a
0.1 mm segment is round-off): the result is ``failed`` too.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from problems.model import (A_TOL, ACCELERATION, EXACT_JERK, INITIAL_ACCELERATION, J_TOL,  # noqa: F401 (re-exported)
                            TERMINAL_ACCELERATION, V_TOL, Breach, Model, Numbers, dynamics, initial_speed,
                            speed_ceiling)

from .result import FAILED, SOLVED, Result

if TYPE_CHECKING:  # pragma: no cover
    from problems.metrics import Profile
    from problems.problem import Problem

    from .base import Formulation

#: Relative difference between the solver's objective and the profile's that is reported.
OBJ_RTOL = 1e-6
#: Hard limits a formulation may declare (the initial state, dynamics and terminal condition
#: are always checked).
LIMITS = frozenset({"ceiling", "a", "j"})


def breaches(result: Result, hard: frozenset[str], a_end: str) -> list[Breach]:
    """Every check of the module docstring that the result's profile fails (empty: it passes),
    for a formulation without a model (``hard``: the limits it imposes)."""
    return profile_breaches(result.problem, result.profile, result.v_ceiling, hard, a_end)


#: The checks of a formulation without a model: the blocks every formulation has, and the limits
#: by the name of its ``hard`` set.
_ALWAYS = (dynamics(), initial_speed("b"), INITIAL_ACCELERATION, TERMINAL_ACCELERATION)
_LIMIT_BLOCKS = {"ceiling": speed_ceiling("b"), "a": ACCELERATION, "j": EXACT_JERK}


def profile_breaches(prob: "Problem", p: "Profile", v_ceiling: np.ndarray, hard: frozenset[str],
                     a_end: str) -> list[Breach]:
    """:func:`breaches` of a profile ``p`` (:func:`problems.metrics.profile_from`) under the
    ceiling ``v_ceiling``, shape (N,): the standard blocks' checks (:mod:`problems.model`)."""
    model = Model(unknowns=("b", "a"), blocks=_ALWAYS + tuple(_LIMIT_BLOCKS[k] for k in sorted(hard)))
    ctx = Numbers(ceiling=np.asarray(v_ceiling, dtype=float), weights=np.ones(prob.n), a_end=a_end)
    return model.breaches(prob, p, ctx)


class _AtPoint:
    """``result`` seen at another point ``(b, a)`` (what :meth:`profile_objective` reads)."""

    def __init__(self, result: Result, b: np.ndarray, a: np.ndarray) -> None:
        self._result, self.b, self.a = result, b, a

    def __getattr__(self, name: str):
        return getattr(self._result, name)


def judge_profile(formulation: "Formulation", result: Result, options: dict) -> Result:
    """The verdict of the module docstring on one result of ``formulation``.

    Results that are not ``solved`` pass through unchanged. A solved one gets the objective of
    its profile; one that breaks a hard constraint becomes ``failed``.
    """
    if result.status != SOLVED:
        return result
    if formulation.model is not None:  # its blocks' checks (problems.model)
        found = formulation.model.breaches(result.problem, result.profile, formulation.result_context(result, options))
    else:
        found = breaches(result, formulation.hard, options["a_end"]) + list(formulation.own_breaches(result, options))
    if found:
        worst = found[0]
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        return replace(result, status=FAILED, message=(
            f"not solved: the returned profile {worst.describe()}{more}; {result.message}"))
    reported = result.objective
    actual = formulation.profile_objective(result, options)
    if actual is None or not math.isfinite(actual):
        return result
    result.extras["solver_objective"] = reported
    raw = result.extras.pop("solver_profile", None)
    # a formulation that moved the solver's point afterwards (lp_soft projects round-off above a
    # zero ceiling onto it: 2e-9 of b, 2e-4 of objective at weight 1e5) says where it was; the
    # solver's number is checked against that point's objective, the reported one is the profile's
    claimed = actual if raw is None else formulation.profile_objective(_AtPoint(result, *raw), options)
    if not (abs(claimed - reported) <= OBJ_RTOL * (1.0 + abs(claimed))):
        # its optimality rests on its own objective (a gap, a certificate): no longer established
        return replace(result, status=FAILED, objective=float(actual), message=(
            f"not solved: the solver's objective {reported:.9g} is not that of its profile, {actual:.9g}, so "
            f"its optimality is not established; {result.message}"))
    return replace(result, objective=float(actual))
