r"""Oracles: time-optimal references that no formulation can beat (issue 14, part 3).

Each oracle maps a :class:`~problems.problem.Problem` onto an external time-optimal planner
and returns the travel time over the whole path (``s_0`` to ``s_{N-1}``):

``ruckig`` (pip ``ruckig``)
    The time-optimal jerk-limited 1-D trajectory of Ruckig (Berscheid and Kroeger, RSS 2021),
    for *constant* limits on a straight road: one speed limit ``V``, one ``a_min``/``a_max``,
    jerk ``J = max(j_max, -j_min)`` (Ruckig's jerk limit is symmetric: the wider of the two is
    a relaxation, so the bound stays a bound). With ``v_terminal = 0`` (stop at the end) it is
    Ruckig's position interface from ``(0, v0, a0)`` to ``(L, 0, 0)`` with ``v >= 0``; otherwise
    the velocity interface from ``(v0, a0)`` to ``(V, 0)`` (the earliest arrival: no
    jerk-limited trajectory is faster at any time), then cruising at ``V``, timed to ``s = L``
    (a terminal upper bound ``v_terminal > 0`` is dropped: a relaxation). Not applicable where
    the limits vary along the path (speed zones, curvature, per-point a or j limits).
``toppra`` (pip ``toppra``)
    TOPP-RA (Pham and Pham, IEEE T-RO 2018) on the path ``q(s) = s`` with the problem's own
    grid as TOPP-RA's grid, the per-point speed limit ``v_limit`` (road, zones, curvature;
    obstacles ignored) and the acceleration limits (collocated at the grid points; per-point
    limits relaxed to their widest constant values), *without* jerk limits. TOPP-RA's discrete
    model is jerkplan's own: ``x_{i+1} = x_i + 2 ds_i u_i`` with ``x = v^2`` and ``u = a`` constant
    on a segment, the limits at the grid points. Its greedy profile is the largest ``v^2`` at
    every point over all trajectories from ``v0`` (``a0`` not imposed: a relaxation) that can
    still meet the end (``v_{N-1} <= v_terminal``, or free), so its travel time, in jerkplan's
    segment times ``2 ds / (v_i + v_{i+1})``, is a lower bound on every plan on the same grid,
    jerk-limited or not, up to round-off.
``copp`` (pip ``copp-py``)
    COPP's TOPP3 (time-optimal with jerk limits, linearised third-order constraints, solved as
    an LP by Clarabel) on the same 1-D path: a *peer* for minimum travel time, not a bound (its
    jerk linearisation is an inner approximation, so it is feasible but not optimal).

Every oracle is optional: without its package, or where it does not apply, the result says so
(status ``"skipped"`` / ``"not applicable"`` and a reason). Discretisation: Ruckig plans in
continuous time, jerkplan on the grid (the acceleration is constant over a segment and the jerk
row uses the segment's left speed), so a plan may beat Ruckig's time by a discretisation
error; :func:`discretisation_tolerance` states the allowance the tests use.
"""

from __future__ import annotations

import importlib.util
import math
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from problems.errors import JerkplanError
from problems.problem import Problem

SOLVED, SKIPPED, NOT_APPLICABLE, FAILED = "solved", "skipped", "not applicable", "failed"
#: oracle name -> (pip package, import name, what it bounds)
ORACLES: dict[str, tuple[str, str, str]] = {
    "ruckig": ("ruckig", "ruckig", "lower bound, jerk-limited, constant limits, straight road"),
    "toppra": ("toppra", "toppra", "lower bound without jerk limits, per-point speed limits"),
    "copp": ("copp-py", "copp_py", "peer: time-optimal with linearised jerk limits (TOPP3-LP)"),
}


@dataclass(frozen=True)
class OracleResult:
    """One oracle's answer on one problem.

    Attributes
    ----------
    name : str
        ``"ruckig"``, ``"toppra"`` or ``"copp"``.
    status : str
        ``"solved"``, ``"skipped"`` (package missing), ``"not applicable"`` or ``"failed"``.
    travel_time_s : float
        Time from ``s_0`` to ``s_{N-1}``, s (NaN unless solved).
    lower_bound : bool
        Whether it bounds every formulation's travel time from below (Ruckig, TOPP-RA), or is a
        peer (COPP).
    reason : str
        Why it was skipped, what was relaxed, or the solver's message.
    solve_time_s : float
    extras : dict
        Oracle-specific values (Ruckig's phase times, TOPP-RA's speed profile on the grid).
    """

    name: str
    status: str
    travel_time_s: float = math.nan
    lower_bound: bool = True
    reason: str = ""
    solve_time_s: float = 0.0
    extras: Mapping[str, Any] = field(default_factory=dict)

    @property
    def solved(self) -> bool:
        return self.status == SOLVED


def available(name: str) -> bool:
    """Whether the oracle's package imports here."""
    if name not in ORACLES:
        raise JerkplanError(f"oracle: unknown name {name!r}: choose one of {', '.join(ORACLES)}")
    return importlib.util.find_spec(ORACLES[name][1]) is not None


def _missing(name: str) -> OracleResult:
    pip_name = ORACLES[name][0]
    return OracleResult(name, SKIPPED, lower_bound=name != "copp",
                        reason=f"{pip_name} is not installed (pip install {pip_name}, or "
                               f"pip install -e '.[oracles]')")


def constant_limits(problem: Problem) -> tuple[float, float, float, float, float] | None:
    """``(V, a_min, a_max, j_min, j_max)`` when every limit is the same at every point, else None
    (the speed limit of the last point aside when a terminal velocity is imposed there)."""
    out = []
    v_lim = problem.v_limit[:-1] if problem.v_terminal is not None else problem.v_limit
    for arr in (v_lim, problem.a_min, problem.a_max, problem.j_min, problem.j_max):
        arr = np.asarray(arr, dtype=float)
        if not np.all(arr == arr[0]):
            return None
        out.append(float(arr[0]))
    return tuple(out)  # type: ignore[return-value]


# ----------------------------------------------------------------------------- Ruckig
def _ruckig_trajectory(v0: float, a0: float, limits: tuple[float, float, float, float, float],
                       target: tuple[float, float, float] | None):
    """Ruckig's time-optimal 1-D trajectory: to the state ``(p, v, a)`` (position interface) or,
    with ``target=None``, to ``(v, a) = (V, 0)`` (velocity interface). Returns ``(result, traj)``."""
    from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

    V, a_min, a_max, j_min, j_max = limits
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v0], [a0]
    inp.max_velocity, inp.min_velocity = [V], [0.0]  # jerkplan does not reverse
    inp.max_acceleration, inp.min_acceleration = [a_max], [a_min]
    inp.max_jerk = [max(j_max, -j_min)]  # symmetric in Ruckig: the wider limit, a relaxation
    if target is None:
        inp.control_interface = ControlInterface.Velocity
        inp.target_position, inp.target_velocity, inp.target_acceleration = [0.0], [V], [0.0]
    else:
        inp.target_position, inp.target_velocity, inp.target_acceleration = [target[0]], [target[1]], [target[2]]
    traj = Trajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    return result, traj


def _time_at_position(traj, length: float) -> float:
    """The first time the trajectory reaches ``length`` (it moves forward: v >= 0), by bisection."""
    lo, hi = 0.0, traj.duration
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if traj.at_time(mid)[0][0] >= length:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-13 * max(1.0, hi):
            break
    return hi


def ruckig_oracle(problem: Problem) -> OracleResult:
    """Ruckig's time-optimal jerk-limited travel time over the path (see the module docstring).

    Returns
    -------
    OracleResult
        ``extras``: ``mode`` (``"stop"`` or ``"speed change + cruise"``), ``profile_duration_s``
        (Ruckig's trajectory), ``relaxed`` (what was relaxed to keep it a bound).
    """
    if not available("ruckig"):
        return _missing("ruckig")
    limits = constant_limits(problem)
    if limits is None:
        return OracleResult("ruckig", NOT_APPLICABLE, reason="the limits vary along the path (speed zones, "
                            "curvature or per-point a/j limits): Ruckig takes constant limits")
    from ruckig import Result

    V, a_min, a_max, j_min, j_max = limits
    length = float(problem.s[-1] - problem.s[0])
    relaxed = [f"jerk +/-{max(j_max, -j_min):g} (the wider of {j_min:g}, {j_max:g})"] if j_max != -j_min else []
    t0 = time.perf_counter()
    stop = problem.v_terminal is not None and problem.v_terminal == 0.0
    if stop:
        # the grid's jerk row vanishes at rest, so a plan may arrive at rest still braking: the
        # faster of the arrivals with a = 0 and with a = a_min (the latter is, in practice)
        result, traj = _ruckig_trajectory(problem.v0, problem.a0, limits, (length, 0.0, 0.0))
        braking = _ruckig_trajectory(problem.v0, problem.a0, limits, (length, 0.0, a_min))
        if braking[0] in (Result.Working, Result.Finished) and \
                (result not in (Result.Working, Result.Finished) or braking[1].duration < traj.duration):
            result, traj = braking
            relaxed.append("arrives at rest with a = a_min (the grid's jerk row vanishes at rest)")
        mode = "stop"
    else:
        if problem.v_terminal is not None:
            relaxed.append(f"v_terminal {problem.v_terminal:g} dropped")
        result, traj = _ruckig_trajectory(problem.v0, problem.a0, limits, None)
        mode = "speed change + cruise"
    elapsed = time.perf_counter() - t0
    if result not in (Result.Working, Result.Finished):
        return OracleResult("ruckig", FAILED, reason=f"Ruckig: {result}", solve_time_s=elapsed)
    duration = float(traj.duration)
    if stop:
        T = duration
    else:
        reached = float(traj.at_time(duration)[0][0])
        T = _time_at_position(traj, length) if reached >= length else duration + (length - reached) / V
    return OracleResult("ruckig", SOLVED, T, True, "; ".join(relaxed) or "exact mapping",
                        time.perf_counter() - t0, {"mode": mode, "profile_duration_s": duration})


# ----------------------------------------------------------------------------- TOPP-RA
def toppra_oracle(problem: Problem) -> OracleResult:
    """TOPP-RA's time-optimal travel time without jerk limits, on the problem's grid.

    Returns
    -------
    OracleResult
        ``extras["v"]``: its speed at the grid points, shape (N,) (a pointwise upper bound on
        every plan's speed, up to TOPP-RA's round-off).
    """
    if not available("toppra"):
        return _missing("toppra")
    import logging

    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)  # it warns on every retry
    s = np.asarray(problem.s, dtype=float)
    v_lim = np.asarray(problem.v_limit, dtype=float)
    a_lo, a_hi = float(np.min(problem.a_min)), float(np.max(problem.a_max))
    relaxed = ["a0 not imposed"]
    if not (np.all(problem.a_min == a_lo) and np.all(problem.a_max == a_hi)):
        relaxed.append(f"acceleration limits relaxed to [{a_lo:g}, {a_hi:g}]")
    t0 = time.perf_counter()
    path = ta.SplineInterpolator(s, s[:, None])  # q(s) = s: q' = 1, q'' = 0
    vel = constraint.JointVelocityConstraintVarying(
        lambda x: np.array([[-1.0, 1.0]]) * np.interp(x, s, v_lim))
    acc = constraint.JointAccelerationConstraint(np.array([[a_lo, a_hi]]),
                                                 discretization_scheme=constraint.DiscretizationType.Collocation)
    inst = algo.TOPPRA([vel, acc], path, gridpoints=s, parametrizer="ParametrizeConstAccel")
    v0 = float(problem.v0)
    # the fastest end speed reachable from v0 (free end), within v_terminal when one is given
    reach = inst.compute_reachable_sets(v0, v0)
    if reach is None or not np.all(np.isfinite(reach[-1])):
        return OracleResult("toppra", FAILED, reason="TOPP-RA: the end is not reachable from v0",
                            solve_time_s=time.perf_counter() - t0)
    x_end = float(reach[-1, 1])
    if problem.v_terminal is not None:
        x_end = min(x_end, problem.v_terminal ** 2)
    x_end *= 1.0 - 1e-12  # inside the set, against round-off at its edge
    sdd, sd, _ = inst.compute_parameterization(v0, math.sqrt(max(x_end, 0.0)))
    elapsed = time.perf_counter() - t0
    if sd is None or not np.all(np.isfinite(sd)):
        return OracleResult("toppra", FAILED, reason="TOPP-RA: no parameterization (uncontrollable)",
                            solve_time_s=elapsed)
    v = np.asarray(sd, dtype=float)
    vsum = v[:-1] + v[1:]
    T = float(np.sum(2.0 * np.diff(s) / vsum)) if np.all(vsum > 0) else math.inf
    return OracleResult("toppra", SOLVED, T, True, "; ".join(relaxed), elapsed, {"v": v})


# ----------------------------------------------------------------------------- COPP
def copp_oracle(problem: Problem) -> OracleResult:
    """COPP's TOPP3 (linearised jerk limits, an LP by Clarabel) on ``q(s) = s``: a peer for
    minimum travel time (see :func:`_copp_solve`)."""
    if not available("copp"):
        return _missing("copp")
    t0 = time.perf_counter()
    try:
        T, extras = _copp_solve(problem)
    except Exception as exc:  # its CoppError and input errors: a status, not a traceback
        return OracleResult("copp", FAILED, lower_bound=False, reason=f"COPP: {str(exc).splitlines()[0][:200]}",
                            solve_time_s=time.perf_counter() - t0)
    return OracleResult("copp", SOLVED, T, False, "peer (inner approximation of the jerk limits)",
                        time.perf_counter() - t0, extras)


def _copp_solve(problem: Problem) -> tuple[float, dict[str, Any]]:
    """COPP on ``q(s) = s`` (first derivative 1, higher ones 0, so its axis velocity,
    acceleration and jerk are the vehicle's), its stations the grid, the problem's per-point
    limits: first its TOPP2 by reachability (no jerk, ``a = v^2`` at the stations), then
    TOPP3-LP with the jerk rows linearised at that profile, from ``(v0^2, a0)`` to
    ``(v_{N-1}^2, 0)``, where the end speed is ``v_terminal`` (or, free, the TOPP2 profile's).
    COPP's ``a`` is jerkplan's ``b``, its ``b`` (the path acceleration) jerkplan's ``a``; the
    plan is then measured in jerkplan's exact model (``extras``: its jerk and speed violations
    there, which differ from COPP's own discretisation of the jerk)."""
    import copp_py as copp

    from problems.metrics import measure

    s = np.asarray(problem.s, dtype=float)
    n = problem.n
    col = lambda x: np.asarray(x, dtype=float).reshape(n, 1)  # noqa: E731  (station-major, 1 axis)
    # COPP wants strictly positive upper and negative lower speed limits: a zero limit (a stop
    # line) becomes 1 mm/s, which lets the plan creep through it instead of resting
    v_up = np.maximum(problem.v_limit, 1e-3)
    robot = copp.Robot(1)
    robot.append_s(s)
    robot.set_q(col(s), col(np.ones(n)), col(np.zeros(n)), 0, dddq=col(np.zeros(n)))
    robot.add_velocity_limits(col(v_up), col(-v_up), start_idx_s=0, length=n)
    robot.add_acceleration_limits(col(problem.a_max), col(problem.a_min), start_idx_s=0, length=n)
    robot.add_jerk_limits(col(problem.j_max), col(problem.j_min), start_idx_s=0, length=n)
    b0 = problem.v0 ** 2
    b_end = None if problem.v_terminal is None else min(problem.v_terminal, float(v_up[-1])) ** 2
    topp2 = copp.solver.topp2_ra.solve(copp.solver.topp2_ra.Problem(
        robot.constraints, idx_s_interval=(0, n - 1),
        a_boundary=(b0, b_end if b_end is not None else 0.999 * float(v_up[-1]) ** 2)))
    b_ref = np.maximum(np.asarray(topp2, dtype=float), 1e-6)
    if b_end is None:
        b_end = float(b_ref[-1])
    prob = copp.solver.topp3_lp.Problem(robot.constraints, b_ref, idx_s_start=0, a_boundary=(b0, b_end),
                                        b_boundary=(problem.a0, 0.0), num_stationary_max=1)
    prof = copp.solver.topp3_lp.solve(prob)
    b = np.maximum(np.asarray(prof.a, dtype=float), 0.0)
    a = np.asarray(prof.b, dtype=float)
    profile, m = measure(problem, b, a)
    return float(m.travel_time_s), {"v": profile.v, "max_jerk_violation": m.max_jerk_violation,
                                   "max_v_violation": m.max_v_violation, "max_a_violation": m.max_a_violation,
                                   "max_dynamics_residual": m.max_dynamics_residual}


# ----------------------------------------------------------------------------- all of them
def oracles(problem: Problem, names: Iterable[str] = tuple(ORACLES)) -> dict[str, OracleResult]:
    """Every requested oracle on ``problem`` (name -> :class:`OracleResult`)."""
    run = {"ruckig": ruckig_oracle, "toppra": toppra_oracle, "copp": copp_oracle}
    out = {}
    for name in names:
        if name not in run:
            raise JerkplanError(f"oracle: unknown name {name!r}: choose one of {', '.join(run)}")
        out[name] = run[name](problem)
    return out


def discretisation_tolerance(problem: Problem, oracle: str, plan_time_s: float = 0.0) -> float:
    """How far (s) a plan on ``problem``'s grid may come below the oracle's travel time.

    TOPP-RA solves jerkplan's own discrete model (same grid, same segment dynamics), so only
    its round-off separates them: ``1e-9`` relative plus ``1e-9`` s (its forward pass trims each
    ``x_{i+1}`` by ~1e-8 inside the controllable set, which only lengthens its time).
    Ruckig plans in continuous time, jerkplan on the grid: the acceleration is constant over a
    segment, the jerk row uses the segment's left speed (the segment takes less than
    ``ds / v_i`` while accelerating) and vanishes at rest. The allowance is one segment time at
    the top speed, ``max(ds) / max(v_limit)``: on 110 random constant-limit problems (``ds``
    0.05-0.25 m, ``V`` 2-6 m/s, free end or stop) no ``lp`` or ``nlp`` plan came closer to
    Ruckig than 0.034 of it *above* (none below).
    """
    if oracle == "toppra":
        return 1e-9 + 1e-9 * abs(plan_time_s)
    return float(np.max(problem.ds)) / float(np.max(problem.v_limit))


def excess(plan_time_s: float, oracle: OracleResult) -> float:
    """A plan's travel time over the oracle's, relative (``(T - T_oracle) / T_oracle``); NaN
    when either is missing."""
    if not oracle.solved or not math.isfinite(oracle.travel_time_s) or not math.isfinite(plan_time_s):
        return math.nan
    return (plan_time_s - oracle.travel_time_s) / oracle.travel_time_s
