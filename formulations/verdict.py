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
terminal           :math:`|a_{N-1}|` with ``a_end="zero"``                             ``A_TOL``
ceiling            :math:`v_i - v_{ceiling,i}` (the formulation's own ceiling)         ``V_TOL``
acceleration       distance of :math:`a_i` to :math:`[a_{\min,i}, a_{\max,i}]`          ``A_TOL``
exact jerk         distance of :math:`(a_{i+1}-a_i) v_i/\Delta s_i` to its limits      ``J_TOL``
=================  ==============================================================  ==========

each tolerance being ``1e-6`` in its unit, times ``max(1, |limit|)`` for the limits (a relative
1e-6 of a 30 m/s ceiling). A formulation declares which of the last three it imposes hard
(:attr:`formulations.base.Formulation.hard`): the QPs have no jerk row, the soft ones none of
the three; the first three hold for every formulation. A result that breaks one is ``failed``,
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
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .result import FAILED, SOLVED, Result

if TYPE_CHECKING:  # pragma: no cover
    from problems.metrics import Profile
    from problems.problem import Problem

    from .base import Formulation

#: Tolerance on speeds, m/s.
V_TOL = 1e-6
#: Tolerance on accelerations (limits, initial state, the dynamics), m/s^2.
A_TOL = 1e-6
#: Tolerance on the exact jerk, m/s^3.
J_TOL = 1e-6
#: Relative difference between the solver's objective and the profile's that is reported.
OBJ_RTOL = 1e-6
#: Hard limits a formulation may declare (the initial state, dynamics and terminal condition
#: are always checked).
LIMITS = frozenset({"ceiling", "a", "j"})


@dataclass(frozen=True)
class Breach:
    """One constraint the profile breaks beyond its tolerance."""

    what: str      # e.g. "exact jerk limit"
    amount: float  # by how much, in ``unit``
    unit: str
    s: float       # where (m)
    tol: float

    def describe(self) -> str:
        return f"breaks the {self.what} by {self.amount:.3g} {self.unit} at s = {self.s:g} m (tolerance {self.tol:g})"


def _worst(excess: np.ndarray, tol: np.ndarray | float, s: np.ndarray, what: str, unit: str) -> Breach | None:
    """The largest ``excess - tol`` > 0, as a :class:`Breach` (``None`` when all are within)."""
    if excess.size == 0:
        return None
    over = excess - tol
    bad = ~(over <= 0)  # NaN counts as a breach
    if not bad.any():
        return None
    k = int(np.nanargmax(np.where(bad, np.nan_to_num(over, nan=np.inf), -np.inf)))
    t = tol[k] if np.ndim(tol) else tol
    return Breach(what, float(excess[k]), unit, float(s[k]), float(t))


def linear_jerk_breach(prob: "Problem", b: np.ndarray, a: np.ndarray, lo_pj: np.ndarray, hi_pj: np.ndarray,
                       what: str = "LP's linearised jerk row") -> Breach | None:
    """The worst breach of the pseudo-jerk rows ``lo_pj <= (a_{i+1} - a_i)/ds_i <= hi_pj``
    (shape (N-1,)), in m/s^3: a row's excess times ``j_max_i / hi_pj_i`` (``j_min_i / lo_pj_i``
    below), i.e. times the reference speed the row was linearised at. So a solution of the
    formulation's *own* problem is checked in the exact jerk's units, whatever ``1/ds`` scales
    its rows by (on a 1e-4 m segment a row in 1/s^2 units is 1e4 times larger), allowing for
    the round-off of ``a`` computed from ``b``."""
    ds = prob.ds
    pj = np.diff(a) / ds
    upper, lower = np.isfinite(hi_pj) & (hi_pj > 0), np.isfinite(lo_pj) & (lo_pj < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        to_jerk_up = np.where(upper, prob.j_max[:-1] / np.where(upper, hi_pj, 1.0), 0.0)
        to_jerk_down = np.where(lower, prob.j_min[:-1] / np.where(lower, lo_pj, -1.0), 0.0)
        exc = np.maximum(np.where(upper, (pj - hi_pj) * to_jerk_up, 0.0),
                         np.where(lower, (lo_pj - pj) * to_jerk_down, 0.0))
    # ten times the exact jerk's: the row is a surrogate (the exact jerk is checked at J_TOL),
    # and an interior point such as FATROP stops ~1e-6 outside it
    tol = 10.0 * J_TOL * np.maximum(1.0, np.maximum(-prob.j_min[:-1], prob.j_max[:-1]))
    # a from b in double precision: eps b / ds per acceleration, / ds again per row. On a 1e-5 m
    # segment beside b ~ 4 m^2/s^2 that is ~9e-6 /s^2 (x v_f in m/s^3), far above any solver's
    # tolerance: the row cannot be checked more finely than that (the last row: a_{N-1} is given)
    bb = np.abs(np.asarray(b, dtype=float))
    rough = np.zeros(ds.size)
    if ds.size > 1:
        big = np.maximum(np.maximum(bb[:-2], bb[1:-1]), bb[2:])
        rough[:-1] = 4.0 * np.finfo(float).eps * big / (ds[:-1] * np.minimum(ds[:-1], ds[1:]))
    return _worst(exc, tol + rough * to_jerk_up, prob.s[:-1], what, "m/s^3")


def breaches(result: Result, hard: frozenset[str], a_end: str) -> list[Breach]:
    """Every check of the module docstring that the result's profile fails (empty: it passes)."""
    return profile_breaches(result.problem, result.profile, result.v_ceiling, hard, a_end)


def profile_breaches(prob: "Problem", p: "Profile", v_ceiling: np.ndarray, hard: frozenset[str],
                     a_end: str) -> list[Breach]:
    """:func:`breaches` of a profile ``p`` (:func:`problems.metrics.profile_from`) under the
    ceiling ``v_ceiling``, shape (N,)."""
    s, ds = prob.s, prob.ds
    b, v, a = p.b, p.v, p.a
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
        return [Breach("finite profile", math.nan, "", float(s[0]), 0.0)]
    out = []
    out.append(_worst(np.array([abs(v[0] - prob.v0)]), V_TOL, s[:1], "initial speed v0", "m/s"))
    out.append(_worst(np.array([abs(a[0] - prob.a0)]), A_TOL, s[:1], "initial acceleration a0", "m/s^2"))
    out.append(_worst(np.abs(np.diff(b) / (2.0 * ds) - a[:-1]), A_TOL, s[:-1], "dynamics b' = 2a", "m/s^2"))
    if a_end == "zero":
        out.append(_worst(np.array([abs(a[-1])]), A_TOL, s[-1:], "terminal condition a = 0", "m/s^2"))
    if "ceiling" in hard:
        c = np.asarray(v_ceiling, dtype=float)
        out.append(_worst(v - c, V_TOL * np.maximum(1.0, c), s, "speed ceiling", "m/s"))
    if "a" in hard:
        lo, hi = prob.a_min, prob.a_max
        out.append(_worst(np.maximum(a - hi, lo - a), A_TOL * np.maximum(1.0, np.maximum(-lo, hi)), s,
                          "acceleration limit", "m/s^2"))
    if "j" in hard:
        j = p.jerk[:-1]
        lo, hi = prob.j_min[:-1], prob.j_max[:-1]
        defined = np.isfinite(j)  # NaN: an acceleration jump at rest, which the model allows
        exc = np.where(defined, np.maximum(j - hi, lo - j), 0.0)
        out.append(_worst(exc, J_TOL * np.maximum(1.0, np.maximum(-lo, hi)), s[:-1], "exact jerk limit", "m/s^3"))
    return [x for x in out if x is not None]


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
