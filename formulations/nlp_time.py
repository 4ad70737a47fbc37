r"""``nlp_time``: the exact NLP with arrival-time windows (the paper's eq. 5 with eq. 4's passing time).

No velocity-limit filter: the ceiling is the road limit ``problem.v_limit``, and each obstacle
is a constraint on the arrival times :math:`t_i` at the grid points, which are unknowns of
the problem next to :math:`v` and :math:`a`:

.. math::

    \min_{v, a, t} -\sum_i w_i v_i^2 \quad\text{s.t.}\quad
    &v_{i+1}^2 - v_i^2 = 2 a_i \Delta s_i,\; 0 \le v_i \le v_{\lim,i},\;
    a_{\min,i} \le a_i \le a_{\max,i},\;
    j_{\min,i}\Delta s_i \le (a_{i+1} - a_i)\, v_i \le j_{\max,i}\Delta s_i, \\
    &(t_{i+1} - t_i)(v_i + v_{i+1}) = 2\Delta s_i,\quad
    0 \le t_{i+1} - t_i \le \Delta t_{\max},\quad t_0 = 0,

plus the windows of the branch below. The time row is the exact time of a segment of constant
acceleration, :math:`2\Delta s_i / (v_i + v_{i+1})`, multiplied out so that nothing divides by a
speed: it stays smooth at :math:`v = 0`, and with :math:`\Delta t_{\max}` (option ``dt_max``,
default 10 s) it bounds every segment's mean speed from below by :math:`2\Delta s_i/\Delta t_{\max}`,
so that the feasible set is bounded and the plan does not rest before its horizon (see
*Standstill*).

**Windows.** An obstacle :math:`s_{obs}(t) = s_{in} + v_{obs}(t - t_{in})`, :math:`t \in [t_{in},
t_{out}]`, is either *yielded* or *passed*; with :math:`s^* = s_{in} - d_\beta` and :math:`T(s)`
the ego's arrival time at :math:`s`:

* yield, moving obstacle: :math:`s_{ego}(t) \le s_{obs}(t) - d_\beta` on the window, which
  (positions being monotone in time) is exactly
  :math:`T(s) \ge \Lambda(s) = t_{in} + (s - s^*)/v_{obs}` for :math:`s^* < s \le s_{out} - d_\beta`
  (and :math:`T(s) \ge t_{out}` beyond, implied). It is imposed as lower bounds
  :math:`t_i \ge \Lambda(s_i)` at the end points of every segment that meets that interval, and
  between them by the *tangent row* :math:`v_i(\Lambda(s_{i+1}) - t_i) \le \Delta s_i`. Within a
  segment of constant acceleration :math:`T` is concave where the vehicle accelerates (it lies
  above its chord, so the end points suffice) and convex where it brakes (it lies above its
  tangent :math:`t_i + (s - s_i)/v_i` at the left end, which the row keeps above the linear
  :math:`\Lambda`): the constraint holds *between* grid points too, never only at them. What
  it costs: on a braking segment the tangent row asks for
  about :math:`\Delta s_i (v_i - v_{i+1})/(v_i + v_{i+1})` metres more than needed (none at a
  steady speed, about 1 mm braking at 1 m/s^2 from 2 m/s on a 0.1 m grid), and a segment that
  contains :math:`s^*` sees the obstacle's line extended back to its start (nothing when
  :math:`s^*` is on the grid). Where the window ends inside a segment,
  :math:`s_e < s_{out} - d_\beta < s_{e+1}`, it ends there exactly: :math:`t_{e+1} \ge t_{out}`,
  the tangent row over :math:`[s_e, s_{out} - d_\beta]` only, and the interpolation row
  :math:`t_e + (1 - \sqrt{1 - \theta})(t_{e+1} - t_e) \ge t_{out}` (a segment covers its first
  fraction :math:`\theta` of length in at least :math:`1 - \sqrt{1-\theta}` of its time, the pass
  row's bound read backwards), so that :math:`T(s_{out} - d_\beta) \ge t_{out}`.
* yield, static obstacle: :math:`s_{ego}(t) \le s^*` on the window, i.e. :math:`T(s^*) \ge
  t_{out}`: the bound :math:`t_m \ge t_{out}` at the last grid point :math:`s_m \le s^*` (exact
  when :math:`s^*` is on the grid, otherwise up to one segment early). The vehicle arrives there
  late enough and drives on once the obstacle has left. In this model a wait is a stop at a
  grid point left with a tiny acceleration: a segment that starts at rest takes
  :math:`2\Delta s_i / v_{i+1}`, up to :math:`\Delta t_{\max}`, so that waiting longer takes
  several such segments. Where no plan can arrive that late (the envelopes below say so, or
  Ipopt finds the branch infeasible) the branch is solved as the filter does it: the speed is 0
  from :math:`s_m` to the end of the path, the plan ends in a stop there
  (``extras["stop_at_s"]``) and every later arrival time is infinite.
* pass: the vehicle is beyond :math:`s_{in}` (by :data:`PASS_MARGIN`) when the obstacle enters:
  :math:`T(s_p) \le t_{in}`, :math:`s_p = s_{in} + 10^{-5}` m, with :math:`s_p \in [s_k, s_{k+1})`
  posed as :math:`t_k + \sqrt{\theta}\,(t_{k+1} - t_k) \le t_{in}`, :math:`\theta = (s_p - s_k)/\Delta s_k`.
  The fraction of a segment's time spent on its first :math:`\theta` of length,
  :math:`\theta (v_k + v_{k+1}) / (v_k + v(s_p))`, is at most :math:`\sqrt\theta` for every
  constant acceleration (:math:`v(s_p) \ge \sqrt\theta\, v_{k+1}`; equality from rest), so the
  row is conservative, and exact in that worst case. The obstacle then enters behind the
  vehicle, which the safety verdict ignores.

**Branches.** Passing or yielding is a discrete choice per obstacle. For up to
``max_branching`` obstacles (default :data:`MAX_BRANCHING` = 4) every one of the :math:`2^k`
combinations is a branch. A branch whose windows contradict each other or the rigorous
envelopes of the limits (:func:`arrival_envelopes`: no plan of the model arrives anywhere
earlier or later) is dropped without a solve (:func:`check_windows`); every other one is solved
by Ipopt with the same compiled NLP (only numbers change), and the best *safe* plan by
objective is returned (each is judged by :func:`problems.metrics.clearance`). Beyond that many
obstacles the initial plan decides (each obstacle passed if it enters behind that plan,
yielded otherwise) and one branch is solved; if it has no safe plan, the branch that yields
everything (the filter's choice) is solved next. If no branch has a safe plan that keeps
:math:`d_\beta` (an obstacle cutting in closer than that, which the safety verdict still allows
the filtered plans), the search is repeated with yields that keep :data:`MIN_YIELD_GAP` only;
``extras["yield_margin_m"]`` says which. ``extras["branches"]`` holds the decision per
obstacle, ``extras["start"]`` the initial guess that led to the plan and
``extras["branch_solve_time_s"]`` its Ipopt call's time, ``extras["nlps_solved"]`` the number of
Ipopt calls (``Result.solve_time`` is their sum) and ``extras["branch_log"]`` what happened to
every branch and start (``"ipopt"``: whether that start was an Ipopt call).

**Initial guesses** (option ``init``). The problem is non-convex, and its local optima differ
mainly in *where* the vehicle waits: :math:`-\sum b` does not price time, so a wait costs only
the speed lost around it, least where the vehicle is slow anyway (near a slow start). Each
branch is therefore solved from up to two starts, and the better result kept:

* the plan of the filtered formulation (``"nlp"``, the default: the filtered ``nlp`` with
  ``obstacle_model``; ``"lp"``: the filtered LP, cheaper), for the branch it fits: its own
  pass/yield pattern, and moving wherever the branch moves (:func:`window_violation` is finite).
  Where it keeps :math:`d_\beta` it is a feasible point of that branch, so Ipopt starts from a
  point at least as good as the filtered plan (tested on the built-ins and the README example);
* :func:`wait_profile`: the jerk-filtered road profile with one wait inserted as early as the
  windows allow, which meets the pass windows and most yield windows.

Where the filtered plan is a feasible point of the branch (:func:`window_violation` at most
1e-9 s, and safe), it is also a candidate as it is, so the branch set is never worse than it
even if Ipopt ended worse than it started. A filtered plan can fail to be one: it may come
closer than :math:`d_\beta` to an obstacle it yields to (the verdict asks for a gap >= 0 only,
this formulation for :math:`d_\beta`), or rest where the branch moves on (then it is a start
only, moving on from its rest, :func:`repaired_plan`).

A branch without any window (no obstacle constrains it) whose start would be the filtered
``nlp``'s plan under an unlowered ceiling is not solved again: that plan is the plain exact
NLP's optimum and feasible for the branch, hence its optimum (an obstacle-free problem costs
one filtered ``nlp``). ``init="wait"`` skips the initial solve; otherwise its time is in
``extras["init_time_s"]`` (and in ``Result.total_time``).

**Standstill.** A segment with both ends at rest takes infinite time, which no window can
use: each branch has a *horizon*, the last point with a finite arrival time, beyond which the
time rows are frozen (:class:`CompiledTimeNLP`) and nothing is constrained (a yield holds, a
pass is impossible). The horizon is where the problem forces a rest (road limit 0 at both ends
of a segment; a first segment that the initial state holds at rest), a static obstacle's stop,
or, in a variant solved for every branch where the road has one, the first stop line (a point
with a zero limit): the plan rests there for an unspecified time, as the filtered formulations
may; otherwise it touches and goes (arrives at rest and leaves with a jump of acceleration at
rest, which the model allows). ``extras["rest_at_s"]`` says which was chosen.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems.metrics import V_REST
from problems.errors import ProblemError, UnknownNameError
from problems.model import (ACCELERATION, ARRIVAL_WINDOWS, EXACT_JERK, FIRST_SPEED, INITIAL_ACCELERATION, SEGMENT_TIME,
                            TERMINAL_ACCELERATION, TIME_STEP, WINDOW_INTERPOLATION, YIELD_TANGENT, CrossedBounds, Model,
                            Numbers, dynamics, initial_speed, speed_ceiling)
from problems.obstacle_filter import ObstacleFilterResult
from problems.problem import Obstacle, Problem

from .base import FORMULATIONS, Formulation, clip_to_bounds, register, timed_braking_check
from .result import FAILED, INFEASIBLE, SOLVED, UNSAFE, Result, make_result, no_plan
from .conic import make_solver
from .nlp import _ipopt_call
from .solvers import SolverSpec, limit_keywords, split_limits
from .status import conic_status

PASS, YIELD = "pass", "yield"
#: Obstacles up to which every pass/yield combination is solved (option ``max_branching``).
MAX_BRANCHING = 4
#: How far beyond ``s_in`` (m) a passing plan must be when the obstacle enters: the safety
#: verdict counts an obstacle entering within ``GAP_TOL`` (1e-9 m) behind the vehicle as ahead.
PASS_MARGIN = 1e-5
#: The gap (m) yields keep when no branch can keep ``d_beta`` (an obstacle cutting in within
#: ``d_beta`` of the vehicle): the safety verdict's 0, plus room for the round-off of summed
#: segment times (up to ~2e-7 m measured).
MIN_YIELD_GAP = 1e-5
#: Tolerance (m) when a window's end is compared with grid points (``s_i = i ds`` rounds).
S_TOL = 1e-9
#: Ipopt options of this formulation over jerkplan's defaults (user ``solver_options`` win): the
#: monotone barrier update needed 1950 instead of 2654 iterations over 21 branch solves of the
#: built-ins and the test cases, and at most 348 instead of 899 on the hardest (a branch that
#: must wait mid-road), with the same optima or better ones.
IPOPT_OPTIONS = {"mu_strategy": "monotone"}
#: Values of the option ``init``.
INIT_OPTIONS = ("nlp", "lp", "wait")


# ---------------------------------------------------------------------------- the compiled NLP
#: The time-window NLP as blocks: the exact NLP's (:data:`formulations.nlp.MODEL`: unknowns
#: [v, a], b = v^2 eliminated, the dynamics from the second segment on, the exact jerk) with the
#: arrival times ``t`` as unknowns too, and the time blocks of :mod:`problems.model`: the segment
#: time (= 0), the time step (in [0, dt_max]), the yield tangent and the window interpolation rows
#: (free where a branch does not use them), the windows' bounds on ``t``. A branch is numbers only:
#: its windows in ``Numbers.windows``, its stops as a ceiling of 0 (:meth:`TimeWindowNLP.branch_numbers`).
MODEL = Model(unknowns=("v", "a", "t"), params=("ds", "w", "r", "sigma", "c", "mu"), blocks=(
    dynamics(first=1), speed_ceiling("v"), ACCELERATION, EXACT_JERK, initial_speed("v"), INITIAL_ACCELERATION,
    FIRST_SPEED, TERMINAL_ACCELERATION, SEGMENT_TIME, TIME_STEP, YIELD_TANGENT, WINDOW_INTERPOLATION,
    ARRIVAL_WINDOWS))


class CompiledTimeNLP:
    r"""An Ipopt ``nlpsol`` of the time-window NLP (:data:`MODEL`), built once for ``n`` grid points.

    Unknowns ``x = [v (N), a (N), t (N)]``; parameters ``p = [ds, w, r, sigma, c, mu]``
    (``r``, ``sigma``, ``c``, ``mu``: one per segment); rows, in order:

    * dynamics :math:`v_{i+1}^2 - v_i^2 - 2 a_i \Delta s_i = 0`, ``i = 1 .. N-2`` (row 0 is fixed by
      ``v_1``'s bounds, as in :class:`formulations.nlp.CompiledNLP`);
    * exact jerk :math:`(a_{i+1} - a_i) v_i \in [j_{\min}, j_{\max}]\Delta s_i`;
    * time :math:`(t_{i+1} - t_i)(v_i + v_{i+1} + \sigma_i) - r_i = 0`: with :math:`r_i = 2\Delta s_i`,
      :math:`\sigma_i = 0` the exact segment time, with :math:`r_i = 0`, :math:`\sigma_i = 1` a segment
      at rest (its time frozen at 0 and the row still regular: its gradient in ``t`` is 1);
    * step :math:`t_{i+1} - t_i \in [0, \Delta t_{\max}]`;
    * tangent :math:`v_i (c_i - t_i) \le \ell_i` (free where no yield window needs it);
    * interpolation :math:`l_i \le t_i + \mu_i (t_{i+1} - t_i) \le u_i` (a pass, or the end of a
      yield window inside the segment; free where neither is).

    Every branch of every problem with ``n`` points is a new set of numbers for this one
    program: window bounds are bounds on ``t``, and unused rows get infinite bounds.
    """

    def __init__(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any]):
        t = MODEL.transcribe(n)
        self.n = n
        self.limits = split_limits(solver_options)[1]
        self.solver = make_solver(spec, lambda: ca.nlpsol(
            "time_window_nlp", spec.plugin, {"x": t.x, "p": t.p, "f": t.f, "g": t.g},
            spec.build_options("nlp", solver_options)))


# ---------------------------------------------------------------------------- windows of a branch
@dataclass
class Windows:
    r"""The numbers one branch adds to the exact NLP (see the module docstring).

    Attributes
    ----------
    lb_t, ub_t : ndarray, shape (N,)
        Bounds on the arrival times (``t_0 = 0``).
    tangent, tangent_len : ndarray, shape (N-1,)
        :math:`c_i` and :math:`\ell_i` of the tangent rows :math:`v_i (c_i - t_i) \le \ell_i`
        (``c_i = -inf``: none; :math:`\ell_i = \Delta s_i` but where a window ends inside segment i).
    pass_mu, pass_l, pass_u : ndarray, shape (N-1,)
        :math:`\mu_i` and the bounds of the interpolation rows
        :math:`l_i \le t_i + \mu_i (t_{i+1} - t_i) \le u_i`: ``u`` for a pass, ``l`` for the end of a
        yield window inside the segment (``-inf``/``inf``: none).
    horizon : int
        The last point with a finite arrival time: the plan rests over segment ``horizon``
        (``N - 1``: it never rests). Every segment from there on has its time row frozen
        (:class:`CompiledTimeNLP`): later arrivals are infinite, nothing constrains them.
    zero_v : ndarray of int
        Points whose speed the branch sets to 0 (a stop behind a static obstacle from
        ``stop_index`` on, or the far end of a rest at a stop line).
    stop_index : int or None
        Where a static obstacle's yield branch ends the plan in a stop (speed 0 from there).
    rest_at : int or None
        The stop line (road limit 0) the branch rests at, waiting an unspecified time.
    reasons : list of str
        Contradictions found while the windows were built (the branch is then dropped).
    """

    lb_t: np.ndarray
    ub_t: np.ndarray
    tangent: np.ndarray
    tangent_len: np.ndarray
    pass_mu: np.ndarray
    pass_l: np.ndarray
    pass_u: np.ndarray
    horizon: int
    zero_v: np.ndarray
    stop_index: int | None = None
    rest_at: int | None = None
    reasons: list[str] = field(default_factory=list)

    @property
    def active(self) -> bool:
        """Whether any window constrains the arrival times (else the branch is the plain NLP)."""
        return bool(np.any(self.lb_t > 0) or np.any(np.isfinite(self.tangent)) or np.any(np.isfinite(self.pass_u))
                    or np.any(np.isfinite(self.pass_l)))

    @property
    def frozen(self) -> np.ndarray:
        """Segments without a time row: from the first rest on (boolean, shape (N-1,))."""
        out = np.zeros(len(self.pass_u), dtype=bool)
        out[self.horizon:] = True
        return out


def first_forced_rest(problem: Problem) -> int:
    """The first segment every plan has at rest (``N - 1`` if none): road limit 0 at both of its
    ends, or a first segment that the initial state holds at rest (``v0 = 0``, ``a0 <= 0``)."""
    zero = problem.v_limit == 0.0
    rest = zero[:-1] & zero[1:]
    if problem.v0 == 0.0 and problem.v0**2 + 2.0 * problem.a0 * problem.ds[0] <= 0.0:
        rest[0] = True
    found = np.flatnonzero(rest)
    return int(found[0]) if found.size else problem.n - 1


def first_stop_line(problem: Problem) -> int | None:
    """The first interior point where the road limit is 0 and the next one is not (a stop line
    a plan may rest at, or touch and go), before any forced rest; ``None`` if there is none."""
    zero = problem.v_limit == 0.0
    lines = np.flatnonzero(zero[1:-1] & ~zero[2:]) + 1
    lines = lines[lines < first_forced_rest(problem)]
    return int(lines[0]) if lines.size else None


def _static_stop_index(problem: Problem, obstacle: Obstacle, margin: float) -> int:
    """The last grid point at or behind ``s_in - margin`` (-1 if the path starts beyond it)."""
    return int(np.searchsorted(problem.s, obstacle.s_in - margin + S_TOL, side="right")) - 1


def branch_windows(problem: Problem, decisions: tuple[str, ...], stops: frozenset[int] = frozenset(),
                   rest_at: int | None = None, margin: float | None = None) -> Windows:
    """The time windows of one branch: ``decisions[k]`` is ``"pass"`` or ``"yield"`` for obstacle ``k``.

    ``stops`` holds the static obstacles whose yield ends the plan in a stop (instead of a late
    arrival at ``s_in - d_beta``); ``rest_at`` a stop line (:func:`first_stop_line`) where the
    plan rests (speed 0 at the next point too) instead of touching and going; ``margin`` the gap
    a yield keeps (default ``problem.d_beta``, written :math:`d_\beta` above). Contradictions
    found on the way are in ``Windows.reasons``.
    """
    d_beta = problem.d_beta if margin is None else float(margin)
    s, ds, n = problem.s, problem.ds, problem.n
    horizon = first_forced_rest(problem)
    zero_v: list[int] = []
    reasons: list[str] = []
    stop_index = None
    for k in stops:
        m = _static_stop_index(problem, problem.obstacles[k], d_beta)
        stop_index = m if stop_index is None else min(stop_index, m)
    if stop_index is not None:
        if stop_index < 1:
            reasons.append(f"the path starts within {d_beta:g} m of a static obstacle: no stop behind it")
            stop_index = max(stop_index, 1)
        if stop_index < horizon:
            horizon = stop_index
            zero_v.extend(range(stop_index, n))
    if rest_at is not None:
        if not (1 <= rest_at < horizon and problem.v_limit[rest_at] == 0.0):
            raise ValueError(f"rest_at = {rest_at} is not a stop line before the first rest")
        horizon = rest_at
        zero_v.append(rest_at + 1)
    lb_t = np.zeros(n)
    ub_t = np.full(n, np.inf)
    ub_t[0] = 0.0
    tangent = np.full(n - 1, -np.inf)
    tangent_len = ds.copy()
    mu = np.full(n - 1, np.nan)  # nan: the segment's interpolation row is unused so far
    lo = np.full(n - 1, -np.inf)
    u = np.full(n - 1, np.inf)
    order = sorted(range(len(decisions)), key=lambda j: decisions[j] != PASS)  # passes claim their rows first
    for k in order:
        obs, decision, label = problem.obstacles[k], decisions[k], f"obstacle {k}"
        if decision == PASS:
            s_p = obs.s_in + PASS_MARGIN
            if s_p <= s[0]:
                continue  # it enters behind the start: nothing to pass
            if s_p > s[-1]:
                reasons.append(f"{label}: s_in = {obs.s_in:g} m is at or beyond the end of the path: no passing it")
                continue
            i = min(int(np.searchsorted(s, s_p, side="right")) - 1, n - 2)
            if i >= horizon:
                reasons.append(f"{label}: the plan rests at s = {s[horizon]:g} m, before s_in = {obs.s_in:g} m")
                continue
            # T(s_p) <= t_i + sqrt(theta) (t_{i+1} - t_i): merged, the larger weight and the earlier time
            mu[i] = np.fmax(mu[i], math.sqrt(min(max((s_p - s[i]) / ds[i], 0.0), 1.0)))
            u[i] = min(u[i], obs.t_in)
        elif decision == YIELD:
            s_star = obs.s_in - d_beta
            if obs.v == 0.0:
                if k in stops:
                    continue  # the stop keeps the vehicle behind s* for good
                m = _static_stop_index(problem, obs, d_beta)
                if m < 0:
                    reasons.append(f"{label}: the path starts within {d_beta:g} m of it")
                elif m < horizon:  # (from the horizon on the plan rests: never beyond s* in finite time)
                    lb_t[m] = max(lb_t[m], obs.t_out)
                continue
            s_end = s_star + obs.v * (obs.t_out - obs.t_in)
            segs = np.flatnonzero((s[1:] > s_star + S_TOL) & (s[:-1] < s_end - S_TOL))
            segs = segs[segs < horizon]
            inside = np.flatnonzero((s > s_star + S_TOL) & (s <= s_end + S_TOL))  # (a window on no segment: at s_0)
            pts = np.union1d(np.union1d(segs, segs + 1), inside[inside <= horizon])
            if not pts.size:
                continue
            lam = obs.t_in + (s - s_star) / obs.v  # the obstacle's line (minus d_beta), extended
            # the window ends inside segment e: T >= Lambda on [s_e, s_end] and T(s_end) >= t_out
            # (then T >= t_out beyond), instead of the line extended to s_{e+1}
            e = int(segs[-1]) if segs.size else -1
            theta = (s_end - s[e]) / ds[e] if e >= 0 else 1.0
            exact_end = e >= 0 and s[e + 1] > s_end + S_TOL and not np.isfinite(u[e])
            if exact_end:
                lam[e + 1] = obs.t_out
            lb_t[pts] = np.maximum(lb_t[pts], lam[pts])
            tangent[segs] = np.maximum(tangent[segs], lam[segs + 1])
            if exact_end:
                # T(s_end) >= t_e + (1 - sqrt(1 - theta)) (t_{e+1} - t_e) for every constant
                # acceleration: merged, the smaller weight and the later time; the tangent row
                # then stops at s_end
                mu[e] = np.fmin(mu[e], 1.0 - math.sqrt(1.0 - theta))
                lo[e] = max(lo[e], obs.t_out)
                tangent_len[e] = min(tangent_len[e], s_end - s[e])
        else:
            raise UnknownNameError(f"decision {decision!r} for obstacle {k} is unknown: choose 'pass' or 'yield'")
    if lb_t[0] > 0.0:
        reasons.append(f"a yield window needs the vehicle at s = {s[0]:g} m later than t = 0")
    return Windows(lb_t, ub_t, tangent, tangent_len, np.nan_to_num(mu, nan=0.0), lo, u, horizon,
                   np.array(sorted(set(zero_v)), dtype=int), stop_index, rest_at, reasons)


def arrival_envelopes(problem: Problem, dt_max: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Rigorous earliest and latest arrival times of every plan of the exact model.

    The speed envelopes are rolled out from the fixed initial state as in
    :func:`formulations.base.braking_check`: the lower one brakes as hard as ``a_min`` and
    ``j_min`` allow, :math:`\underline b_{i+1} = \max(0, \underline b_i + 2\underline a_i\Delta s_i)`,
    the upper one accelerates as hard as ``a_max`` and ``j_max`` allow, with the jerk row's
    largest change of acceleration :math:`j_{\max}\Delta s_i/\underline v_i` (at the lowest
    speed, where the row is weakest; unbounded at rest), capped by the road limit. Every plan
    lies between them, so its segment times lie between :math:`2\Delta s_i/(\bar v_i + \bar v_{i+1})`
    and :math:`\min(\Delta t_{\max}, 2\Delta s_i/(\underline v_i + \underline v_{i+1}))`. Cheap, and
    only used to drop branches that no plan can meet.

    Returns
    -------
    earliest, latest : ndarray, shape (N,)
        Cumulative bounds on :math:`t_i` (``latest`` is finite thanks to ``dt_max``).
    """
    ds = problem.ds
    b_lo, b_hi = _speed_envelopes(problem)
    v_lo, v_hi = np.sqrt(b_lo), np.sqrt(b_hi)
    with np.errstate(divide="ignore"):
        fastest = 2.0 * ds / (v_hi[:-1] + v_hi[1:])
        slowest = np.minimum(dt_max, 2.0 * ds / (v_lo[:-1] + v_lo[1:]))
    return np.concatenate([[0.0], np.cumsum(fastest)]), np.concatenate([[0.0], np.cumsum(slowest)])


def check_windows(w: Windows, earliest: np.ndarray, latest: np.ndarray) -> str:
    """Why no plan can meet the windows ``w`` (empty if this cheap test finds nothing).

    Arrival times are non-decreasing, so the lower bounds carry forward (running maximum) and
    the upper ones backward (running minimum); a pass row implies ``t_k <= u_k``. Only points up
    to ``w.horizon`` have finite times."""
    if w.reasons:
        return w.reasons[0]
    h = w.horizon
    lo = np.maximum.accumulate(np.maximum(w.lb_t[: h + 1], earliest[: h + 1]))
    ub = w.ub_t[: h + 1].copy()
    ub[:-1] = np.minimum(ub[:-1], w.pass_u[:h])
    hi = np.minimum.accumulate(np.minimum(ub, latest[: h + 1])[::-1])[::-1]
    bad = np.flatnonzero(lo > hi + 1e-9)
    if bad.size:
        i = int(bad[0])
        return (f"no plan can be at point {i} between t = {lo[i]:.4g} s (earliest the windows and the limits allow) "
                f"and t = {hi[i]:.4g} s (latest)")
    return ""


def window_violation(problem: Problem, w: Windows, v: np.ndarray, t: np.ndarray, dt_max: float) -> float:
    """Largest violation (s) of the time rows of branch ``w`` by a plan with speeds ``v`` and
    arrival times ``t`` (its exact ones, :func:`problems.obstacle_filter.plan_times`).

    Bounds and windows, tangent and pass rows, and ``dt_max`` on every segment up to the
    horizon; ``inf`` when the plan rests before the branch's horizon (its times are infinite
    there) or moves where the branch has speed 0. For checking that a given plan (e.g. the
    filtered NLP's) is a feasible point of a branch: with the limits, which the metrics check,
    these are all of the branch's constraints.
    """
    v = np.asarray(v, dtype=float)
    t = np.asarray(t, dtype=float)
    h = w.horizon
    if not np.all(np.isfinite(t[: h + 1])) or np.any(v[w.zero_v] > V_REST):
        return math.inf
    tt = t[: h + 1]
    worst = float(np.max(np.diff(tt) - dt_max, initial=0.0))
    worst = max(worst, float(np.max(np.maximum(w.lb_t[: h + 1] - tt, 0.0))))
    worst = max(worst, float(np.max(np.maximum(tt - w.ub_t[: h + 1], 0.0))))
    seg = np.arange(h)
    active = np.isfinite(w.tangent[seg])
    if active.any():
        k = seg[active]
        with np.errstate(divide="ignore"):  # the tangent row in time: t_k + len_k / v_k >= c_k
            reach = np.where(v[k] > 0, tt[k] + w.tangent_len[k] / np.where(v[k] > 0, v[k], 1.0), np.inf)
        worst = max(worst, float(np.max(np.maximum(w.tangent[k] - reach, 0.0))))
    active = np.isfinite(w.pass_u[seg]) | np.isfinite(w.pass_l[seg])
    if active.any():
        k = seg[active]
        row = tt[k] + w.pass_mu[k] * (tt[k + 1] - tt[k])
        worst = max(worst, float(np.max(np.maximum(np.maximum(row - w.pass_u[k], w.pass_l[k] - row), 0.0))))
    return worst


def _speed_envelopes(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(b_lo, b_hi)``: the rigorous squared-speed envelopes of :func:`arrival_envelopes`."""
    n, ds = problem.n, problem.ds
    b_lo = np.zeros(n)
    b_hi = np.zeros(n)
    b_lo[0] = b_hi[0] = problem.v0**2
    a_lo = a_hi = problem.a0
    for i in range(n - 1):
        v_lo = math.sqrt(b_lo[i])
        if i == 0:  # fixed by the initial state
            b_lo[1] = b_hi[1] = max(problem.v0**2 + 2.0 * problem.a0 * ds[0], 0.0)
        else:
            b_lo[i + 1] = max(0.0, b_lo[i] + 2.0 * a_lo * ds[i])
            b_hi[i + 1] = max(0.0, min(problem.v_limit[i + 1] ** 2, b_hi[i] + 2.0 * a_hi * ds[i]))
        if v_lo > 0.0:
            a_lo = max(problem.a_min[i + 1], a_lo + problem.j_min[i] * ds[i] / v_lo)
            a_hi = min(problem.a_max[i + 1], a_hi + problem.j_max[i] * ds[i] / v_lo)
        else:
            a_lo, a_hi = problem.a_min[i + 1], problem.a_max[i + 1]
    return b_lo, b_hi


def _accelerations(problem: Problem, v: np.ndarray) -> np.ndarray:
    """``a`` of speeds ``v`` from the dynamics, within the limits, ``a_0 = a0``."""
    a = np.zeros(problem.n)
    a[:-1] = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * problem.ds)
    a = np.clip(a, problem.a_min, problem.a_max)
    a[0] = problem.a0
    return a


def repaired_plan(problem: Problem, plan: Result, w: Windows) -> tuple[np.ndarray, np.ndarray]:
    """``(v, a)`` of a filtered plan that rests before the branch's horizon, made to move on.

    The filtered plan stops for good (or waits) where the filter's ceiling says so, e.g. one
    grid point past :math:`s^*` behind a static obstacle, where the branch keeps moving. Up to
    that rest the guess is the plan; from there on it is the jerk filter's start from rest
    under the road limit (0 where ``w`` sets the speed to 0), as in :func:`wait_profile`. A plan
    that rests nowhere before the horizon is returned as it is.
    """
    from problems.jerk_filter import jerk_filter_problem

    h = w.horizon
    resting = np.flatnonzero(~np.isfinite(plan.t[: h + 1]))
    if not resting.size:
        return plan.v, plan.a
    q = int(resting[0]) - 1  # the plan rests over segment q
    limit = np.array(problem.v_limit, dtype=float)
    limit[w.zero_v] = 0.0
    stopped = limit.copy()
    stopped[q] = 0.0
    v = np.array(plan.v, dtype=float)
    v[q:] = np.minimum(jerk_filter_problem(problem, stopped).v_f, limit)[q:]
    a = _accelerations(problem, v)
    a[:q] = plan.a[:q]
    return v, a


def wait_profile(problem: Problem, w: Windows, dt_max: float) -> tuple[np.ndarray, np.ndarray]:
    r"""``(v, a)``: the initial guess of a branch that no given plan fits: drive, and wait once.

    The jerk filter's profile of the road limit (the fastest plan worth considering, 0 from a
    branch's stop on) meets every pass window a plan can meet; where it arrives before a yield
    window allows, the guess waits instead, once, as early as it can: it stops at the first
    point :math:`q` that the hardest braking can reach at rest and that lies beyond every pass
    window (the jerk filter of the limit with a 0 at :math:`q` gives the braking and the
    start), and creeps over the segments before :math:`q` for the longest delay the windows
    need (at most ``dt_max / 2`` per segment). Waiting early is what the optimum of
    :math:`-\sum b` does, since a wait where the vehicle is slow anyway costs the least speed.
    Not a feasible point in general (the creep breaks a jerk row or two), but close to one,
    and with the structure of the solution: Ipopt repairs the rest.
    """
    from problems.jerk_filter import jerk_filter_problem

    ds = problem.ds
    limit = np.array(problem.v_limit, dtype=float)
    limit[w.zero_v] = 0.0
    v = np.minimum(jerk_filter_problem(problem, limit).v_f, limit)
    v[0] = problem.v0
    h = w.horizon
    late = np.flatnonzero(w.lb_t[: h + 1] > guess_times(problem, v, w, dt_max)[: h + 1] + 1e-9)
    if late.size:
        b_lo, _ = _speed_envelopes(problem)
        at_rest = np.flatnonzero(b_lo <= 0.0)
        passes = np.flatnonzero(np.isfinite(w.pass_u[:h]))
        q = max(int(at_rest[0]) if at_rest.size else 1, int(passes[-1]) + 2 if passes.size else 1)
        q = min(max(q, 2), h)
        stopped = limit.copy()
        stopped[q] = 0.0
        v = np.minimum(jerk_filter_problem(problem, stopped).v_f, limit)
        v[0] = problem.v0
        t = guess_times(problem, v, w, dt_max)
        wait = float(np.max(w.lb_t[q: h + 1] - t[q: h + 1], initial=0.0))
        if wait > 0.0:
            k = min(q - 1, max(1, math.ceil(2.0 * wait / dt_max)))
            creep = float(np.sum(ds[q - k: q])) / wait  # k segments of ds_i / creep seconds each
            v[q - k: q + 1] = np.minimum(creep, limit[q - k: q + 1])
    return v, _accelerations(problem, v)


def guess_times(problem: Problem, v: np.ndarray, w: Windows, dt_max: float) -> np.ndarray:
    """Arrival times of speeds ``v`` with every segment time clipped to ``dt_max`` (0 where ``w``
    freezes the time rows), the ``t`` part of an initial guess."""
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore"):
        seg = np.where(vsum > 0, np.minimum(2.0 * problem.ds / np.where(vsum > 0, vsum, 1.0), dt_max), dt_max)
    seg[w.frozen] = 0.0
    return np.concatenate([[0.0], np.cumsum(seg)])


def decisions_of(problem: Problem, result: Result) -> tuple[str, ...] | None:
    """The branch a plan fits: each obstacle passed if it entered behind the plan, else yielded
    (``None`` for a plan without a profile)."""
    if result.status not in (SOLVED, UNSAFE):
        return None
    return tuple(YIELD if c.ahead else PASS for c in result.metrics.clearances)


@dataclass(frozen=True)
class Variant:
    """How a branch treats rests: ``stops`` (static obstacles whose yield ends in a stop) and
    ``rest_at`` (a stop line the plan rests at); the default moves everywhere it can."""

    stops: frozenset = frozenset()
    rest_at: int | None = None


@register
class TimeWindowNLP(Formulation):
    name = "nlp_time"
    description = "exact NLP with arrival-time windows (eq. 5 + eq. 4): pass or yield each obstacle, no filter"
    problem_class = "nlp"
    solvers = ("ipopt",)
    defaults = {"objective": "sum_b", "init": "nlp", "dt_max": 10.0, "max_branching": MAX_BRANCHING}
    uses_obstacle_filter = False
    model = MODEL
    hard = MODEL.hard  # the exact limits; the windows are judged by the safety verdict

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str) -> CompiledTimeNLP:
        user = dict(solver_options)
        return CompiledTimeNLP(n, spec, {**user, "ipopt": {**IPOPT_OPTIONS, **user.get("ipopt", {})}})

    # ------------------------------------------------------------------ options
    @staticmethod
    def _validate(options: dict[str, Any]) -> tuple[str, float, int]:
        init = options["init"]
        if init not in INIT_OPTIONS:
            raise UnknownNameError(f"init {init!r} is unknown: choose 'nlp' (start from the filtered NLP's plan), "
                                   f"'lp' (the filtered LP's) or 'wait' (no initial solve)")
        dt_max = options["dt_max"]
        if isinstance(dt_max, bool) or not isinstance(dt_max, (int, float, np.floating)) or not math.isfinite(dt_max) \
                or dt_max <= 0:
            raise ProblemError("dt_max", f"must be a finite number of seconds > 0, got {dt_max!r}")
        k = options["max_branching"]
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= 8:
            raise ProblemError("max_branching", f"must be an integer from 0 to 8 (it solves up to 2^k branches), "
                                                f"got {k!r}")
        return init, float(dt_max), int(k)

    # ------------------------------------------------------------------ one start of one branch
    def branch_numbers(self, problem: Problem, w: Windows, options: Mapping[str, Any], dt_max: float
                       ) -> tuple[np.ndarray, ...]:
        """``(p, lbx, ubx, lbg, ubg)`` of branch ``w``: :data:`MODEL`'s numbers under the road limit
        (the objective's reference too), with the branch's windows and ``dt_max`` in the blocks'
        :class:`~problems.model.Numbers` and its points at rest (``w.zero_v``) as a ceiling of 0.
        Raises :class:`problems.model.CrossedBounds` where the branch's bounds cross."""
        base = self.context(problem, problem.v_limit, options)
        ceiling = base.ceiling.copy()
        ceiling[w.zero_v] = 0.0  # speed 0 there: the ceiling block's [0, 0] (v_1's block clips into it)
        ctx = Numbers(ceiling=ceiling, weights=base.weights, v_f=base.v_f, a_end=base.a_end, windows=w,
                      dt_max=float(dt_max))
        return MODEL.numbers(problem, ctx)

    def _solve_branch(self, problem: Problem, program: CompiledTimeNLP, spec: SolverSpec, w: Windows,
                      x0: np.ndarray, options: dict[str, Any], dt_max: float) -> Result:
        """One Ipopt call on the numbers of branch ``w`` (:meth:`branch_numbers`) from ``x0 = [v, a, t]``;
        a branch whose bounds cross is ``infeasible`` without a call."""
        n = problem.n
        try:
            pval, lbx, ubx, lbg, ubg = self.branch_numbers(problem, w, options, dt_max)
        except CrossedBounds as proof:  # this branch has no point; the others may
            return no_plan(problem, self.name, spec.name, INFEASIBLE, f"pre-check: {proof}",
                           v_ceiling=problem.v_limit, v_hat=problem.v_limit, extras={})
        out = _ipopt_call(program, spec, np.clip(x0, lbx, ubx), pval, lbx, ubx, lbg, ubg, n, n_x=3 * n)
        status, message = conic_status(spec, out)
        x, objective, solve_time = out.x, out.objective, out.solve_time
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            x = clip_to_bounds(x, lbx, ubx)
        b = x[:n] ** 2  # the profile is rebuilt from b (its times from v, exactly, by the metrics)
        if finite:
            b[0] = problem.v0**2
        return make_result(problem, self.name, spec.name, status, message, b, x[n:2 * n], objective=objective,
                           iterations=out.iterations, build_time=0.0, solve_time=solve_time,
                           v_ceiling=problem.v_limit, v_hat=problem.v_limit, extras={})

    # ------------------------------------------------------------------ the branch search
    def _search(self, problem: Problem, program: CompiledTimeNLP, spec: SolverSpec, options: dict[str, Any],
                dt_max: float, init: str, plan: Result | None, fitted: tuple[str, ...] | None,
                branches: list[tuple[str, ...]], envelopes: tuple[np.ndarray, np.ndarray], line: int | None,
                heuristic: bool, margin: float) -> tuple:
        """Every branch, variant and start with yields that keep ``margin``: ``(best, log, nlps,
        iterations, solve_time)``, ``best = (result, decisions, windows, start)`` or ``None``."""
        earliest, latest = envelopes
        log: list[dict[str, Any]] = []
        best: tuple[Result, tuple[str, ...], Windows, str] | None = None
        nlps, iterations, solve_time = 0, 0, 0.0
        for decisions in branches:
            if best is not None and heuristic:
                break  # the heuristic's fallback is only for a first branch without a safe plan
            statics = frozenset(j for j, (o, d) in enumerate(zip(problem.obstacles, decisions))
                                if d == YIELD and o.v == 0)
            variants = [Variant()] + ([Variant(rest_at=line)] if line is not None else [])
            solved_any = False
            for variant in variants + ([Variant(stops=statics)] if statics else []):
                if variant.stops and solved_any:
                    break  # the stop behind a static obstacle is the fallback of a late arrival
                w = branch_windows(problem, decisions, variant.stops, variant.rest_at, margin)
                entry: dict[str, Any] = {
                    "branch": decisions, "margin_m": margin,
                    "rest_at_s": None if w.rest_at is None else float(problem.s[w.rest_at]),
                    "stop_at_s": None if w.stop_index is None else float(problem.s[w.stop_index])}
                why = check_windows(w, earliest, latest)
                if why:
                    log.append({**entry, "start": None, "ipopt": False, "status": "dropped", "reason": why})
                    continue
                starts = [("wait", wait_profile(problem, w, dt_max))]
                violation = math.inf if plan is None or decisions != fitted else \
                    window_violation(problem, w, plan.v, plan.t, dt_max)
                if violation < math.inf:
                    # without windows the branch is the plain exact NLP: the plan's start suffices
                    starts = [(plan.formulation, (plan.v, plan.a))] + (starts if w.active else [])
                elif plan is not None and decisions == fitted and plan.status in (SOLVED, UNSAFE) \
                        and not np.all(np.isfinite(plan.t[: w.horizon + 1])):
                    # it rests where the branch moves on: start from it, moving on from its rest
                    starts.insert(0, (f"{plan.formulation} (moving on from its rest)",
                                      repaired_plan(problem, plan, w)))
                feasible_plan = violation <= 1e-9 and plan.status == SOLVED and plan.metrics.safe
                if feasible_plan:
                    # a feasible point of this branch is a candidate plan itself: an Ipopt run that
                    # ends worse than it started cannot make the branch worse than the filtered plan
                    starts.append((f"{plan.formulation} (as it is)", None))
                if feasible_plan and not w.active and init == "nlp" \
                        and np.array_equal(plan.v_hat, problem.v_limit):
                    # the filter lowered nothing: the plan is the plain exact NLP's optimum, and it
                    # is feasible here, so it is this branch's optimum already (no Ipopt call)
                    starts = [("nlp (already optimal)", None)]
                for start, guess in starts:
                    if guess is None:
                        result = replace(plan, formulation=self.name, iterations=0, solve_time=0.0, build_time=0.0,
                                         extras={})
                    else:
                        x0 = np.concatenate([guess[0], guess[1], guess_times(problem, guess[0], w, dt_max)])
                        result = self._solve_branch(problem, program, spec, w, x0, options, dt_max)
                        nlps += 1
                        iterations += result.iterations or 0
                        solve_time += result.solve_time
                    safe = result.status == SOLVED and result.metrics.safe
                    solved_any |= result.status == SOLVED
                    log.append({**entry, "start": start, "ipopt": guess is not None,
                                "status": UNSAFE if result.status == SOLVED and not safe else result.status,
                                "objective": result.objective, "iterations": result.iterations,
                                "solve_time_s": result.solve_time, "message": result.message})
                    if safe and (best is None or result.objective < best[0].objective):
                        best = (result, decisions, w, start)
        return best, log, nlps, iterations, solve_time

    # ------------------------------------------------------------------ all branches
    def _solve(self, problem: Problem, spec: SolverSpec, solver_options: Mapping[str, Any] | None,
               options: dict[str, Any], obstacle: ObstacleFilterResult | None) -> Result:
        init, dt_max, max_branching = self._validate(options)
        n, k = problem.n, len(problem.obstacles)
        extras: dict[str, Any] = {"filter_time_s": 0.0, "objective_kind": options["objective"], "dt_max": dt_max,
                                  "init": init}
        def empty(status: str, message: str, solve_time: float = 0.0, build: float = 0.0) -> Result:
            return no_plan(problem, self.name, spec.name, status, message, build_time=build, solve_time=solve_time,
                           v_ceiling=problem.v_limit, v_hat=problem.v_limit, extras=extras)

        feasible, diagnosis, extras["precheck_time_s"] = timed_braking_check(problem, problem.v_limit, jerk=True)
        if not feasible:
            extras.update(branches=None, nlps_solved=0, branch_log=[])
            return empty(INFEASIBLE, f"pre-check: {diagnosis}")
        plan = None
        if init != "wait" or k > max_branching:  # the beyond-max_branching heuristic needs a plan
            plan = FORMULATIONS["nlp" if init == "nlp" else "lp"].solve(
                problem, objective=options["objective"], a_end=options["a_end"],
                obstacle_model=options["obstacle_model"],
                **limit_keywords(solver_options))  # the initial plan under the same limits
            extras.update(init_plan=plan.formulation, init_status=plan.status, init_objective=plan.objective,
                          init_time_s=plan.total_time)
        fitted = decisions_of(problem, plan) if plan is not None else None
        if k <= max_branching:
            branches = list(itertools.product((PASS, YIELD), repeat=k))
            if fitted in branches:  # the initial plan's branch first
                branches.remove(fitted)
                branches.insert(0, fitted)
        else:  # the initial plan decides; yielding everything (the filter's choice) is the fallback
            everything = tuple(YIELD for _ in range(k))
            branches = list(dict.fromkeys([fitted or everything, everything]))
            extras["heuristic"] = (f"{k} obstacles > max_branching = {max_branching}: each obstacle passed if it "
                                   f"enters behind the {plan.formulation} plan, else yielded (then all yielded if "
                                   f"that branch has no safe plan)")
        program, build = self.compiled(n, spec, solver_options)
        earliest, latest = arrival_envelopes(problem, dt_max)
        line = first_stop_line(problem)

        search = dict(problem=problem, program=program, spec=spec, options=options, dt_max=dt_max, init=init,
                      plan=plan, fitted=fitted, branches=branches, envelopes=(earliest, latest), line=line,
                      heuristic=k > max_branching)
        best, log, nlps, iterations, solve_time = self._search(**search, margin=problem.d_beta)
        margin = problem.d_beta
        if best is None:  # no branch keeps d_beta: yield with the verdict's gap (plus round-off) instead
            margin = MIN_YIELD_GAP
            best, more, nlps2, iterations2, solve_time2 = self._search(**search, margin=margin)
            log, nlps, iterations, solve_time = log + more, nlps + nlps2, iterations + iterations2, \
                solve_time + solve_time2
        extras["yield_margin_m"] = margin
        extras.update(nlps_solved=nlps, iterations_total=iterations, branch_log=log)
        if best is None:
            extras["branches"] = None
            statuses = {e["status"] for e in log}
            status = FAILED if statuses & {FAILED, UNSAFE} else INFEASIBLE
            first = next((e for kind in (status, UNSAFE, "dropped") for e in log if e["status"] == kind), None)
            detail = (first.get("message") or first.get("reason")) if first else "no branch to solve"
            return empty(status, f"no safe plan in {len(branches)} branch{'es' if len(branches) != 1 else ''} "
                                 f"({nlps} NLPs): {detail}", solve_time, build)
        result, decisions, w, start = best
        extras.update(branches=decisions, rest_at_s=None if w.rest_at is None else float(problem.s[w.rest_at]),
                      stop_at_s=None if w.stop_index is None else float(problem.s[w.stop_index]), start=start,
                      branch_solve_time_s=result.solve_time)
        label = "/".join(decisions) if decisions else "no obstacle"
        how = f"from the start '{start}', best of {nlps} NLPs" if nlps else \
            "the filtered nlp's plan: no window binds, no NLP solved"
        if margin < problem.d_beta:
            how += f"; no branch keeps d_beta = {problem.d_beta:g} m, the yields keep {margin:g} m"
        return Result(problem=result.problem, formulation=self.name, solver=spec.name, status=result.status,
                      message=f"{result.message} (branch {label}, {how})",
                      profile=result.profile, metrics=result.metrics, objective=result.objective,
                      iterations=result.iterations, build_time=build, solve_time=solve_time,
                      v_ceiling=problem.v_limit, v_hat=problem.v_limit, extras=extras)
