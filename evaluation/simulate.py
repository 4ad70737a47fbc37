r"""Closed loop: a receding-horizon planner driving a vehicle model among moving obstacles.

``jerkplan simulate SCENARIO --formulation F`` (or :func:`simulate`) runs the planner in the loop:

* **Cycles.** Every ``1 / rate`` seconds the planner re-plans from the vehicle's position and a
  speed and acceleration (see *Initial state*) with ``a_end="free"``, over a horizon that moves
  with the vehicle, with a fixed number of points (``horizon / ds + 1``, ``ds`` the scenario's smallest spacing; ``horizon``
  defaults to the scenario's length), so that a formulation is compiled once per run. Its
  points are the vehicle's position, then the scenario's own grid points ahead (the first one
  at least a tenth of a spacing away), then, past the end of the path, points on its last
  spacing. The limits there are those of the scenario point at or before each (the last
  point's past the end: a stop at the end of the path is kept, an open road goes on at its
  last limit). Aligned with the scenario's grid, the point where a static obstacle's
  following distance begins does not move from one cycle to the next. The LP is warm-started
  from the previous cycle's basis (``warm_start=True``) where its solver keeps one
  (``banded_simplex``, ``highspy``); the other formulations start cold (the NLP from the LP's
  solution of the same cycle, its default).
* **Initial state.** With ``initial_state="plan"`` (the default; Autoware's velocity smoother
  does the same) a re-plan starts from the last solved plan's own speed and acceleration at the
  vehicle's position (:meth:`_Plan.state_at`) while the measured speed is within
  ``replan_deviation`` (0.5 m/s) of it, and from the measured state otherwise (and before the
  first plan). The measured state is one the actuator lag has put behind the plan: where the
  plan brakes as hard as the limits allow, it is outside what the braking proofs accept, and
  the re-plan is ``infeasible``; the plan's own state is on a plan that was feasible, and the
  speed feedback brings the vehicle back to it. A cycle whose plan from the plan's state is
  not ``solved`` (the obstacles as seen now differ from those the last plan was made for) is
  planned again from the measured state, and that plan is taken if it is ``solved``
  (``measured_retries`` counts the second attempts). With ``"measured"`` every re-plan starts from
  the vehicle's speed and acceleration (the latter within the first point's limits). A vehicle
  over its speed limit (after its actuator lag) is counted in ``over_limit_cycles``, and a
  start above the first point's limit is planned from where it is: that limit is raised to the
  start's speed, as the velocity-limit filter does. A start whose deceleration brings it to
  rest within the first segment (``v^2 + 2 a ds_0 < 0``: the last half metre of a stop) cannot
  be planned by the arc-length model, which holds ``a_0`` over the whole first segment: the
  vehicle brakes to rest without a plan (status ``stopping``), at that deceleration, or along
  the last plan when it started from it.
* **Obstacles** move on their own trajectories (:class:`problems.problem.Obstacle`); each cycle
  the planner sees them in the moving frame (:func:`moving_frame_obstacles`): ``t_in`` and
  ``t_out`` shifted by the current time, ``s_in`` by the vehicle's position; one already on the
  path enters at ``t_in = 0`` at its current position; one that has left the path, or whose
  entry point or current position is behind the vehicle, is dropped. With ``noise > 0`` the
  speed the planner is told is the true speed plus a Gaussian error of standard deviation
  ``noise`` (m/s, clipped at 0), drawn anew per obstacle and cycle from
  ``numpy.random.default_rng(seed)``; positions are exact, and ``d_alpha``, ``d_beta`` are the
  scenario's.
* **Vehicle.** A longitudinal point mass with a first-order actuator lag,
  :math:`\dot a = (a_{cmd} - a)/\tau` (``lag`` = :math:`\tau`; 0: the acceleration is the
  command), integrated with a fixed step of at most ``dt`` (1 ms; exact for the lag with the
  command held over the step). The command (:class:`_Plan`) is the plan's acceleration as the
  model holds it (``a_i`` at each segment's midpoint, linear between) where the vehicle will be
  ``preview`` seconds later (default: ``lag``), plus ``speed_gain`` times the plan's speed at
  the vehicle minus the vehicle's, within ``[a_min, a_max]``, its rate within the jerk limits
  (``jerk_limit=True``); from where the plan rests for good on, ``a_min``. Right after a re-plan
  from the measured state the feedback is zero; it matters while the vehicle follows a plan it
  lags behind. The vehicle does not reverse: at rest with a braking command it stays at rest
  (acceleration 0). The plan is applied at the instant it was asked for: solve time is
  measured, not simulated as a delay.
* **Fallback.** When a cycle's plan is not ``solved`` (``infeasible``, ``failed``, ``unsafe``),
  with ``on_failure="lp_soft"`` the same cycle is planned again by ``lp_soft`` (the closest
  profile; the limits it had to exceed, per cycle, are ``soft_v``, ``soft_a``, ``soft_j`` in the
  trace), and followed if that one is ``solved`` (``fallback`` = ``lp_soft``). Otherwise (and
  by default, ``on_failure="last_plan"``) the vehicle keeps following the last solved plan
  (``last_plan``) as long as the rest of it, from where the vehicle is, keeps clear of the
  obstacles as seen now (the verdict of :func:`problems.metrics.clearance`); otherwise it brakes
  at ``a_min`` (``brake``), and also when nothing has been solved yet (``no_plan``). Such a
  cycle is *recovered* when a later cycle solves again; a ``no_plan`` cycle, or a failure that
  lasts to the end of the run, is not (``unrecovered_failures``; the CLI then exits 1). A warm
  LP (its basis kept) is solved by its solver alone; if that one fails, the cycle is solved
  again cold with the formulation's fallback solvers.
* **End.** The run ends when the vehicle passes the end of the path (``arrived``), when it is
  at rest with no acceleration at a cycle (``stopped``: the arc-length model cannot plan a
  start from ``v = a = 0``, see the README's standstill section), or after ``duration``
  seconds (``duration``).

Measurements, over every integration step: the gap to each obstacle that entered the path
ahead of the vehicle (the rule of :func:`problems.metrics.clearance`), while it is on the
path; a collision is a gap below ``-GAP_TOL``. The *experienced jerk* is the finite difference
of the vehicle's acceleration over one step, while it moves at both ends of the step; the
acceleration's drop to 0 the instant the vehicle comes to rest is a jump at a standstill,
counted in ``standstill_accel_jumps`` and left out (as the metrics do for plans). The speed
limit between scenario points is that of the point before (a speed zone starts at its first
point); ``max_v_violation`` is measured against it.
"""

from __future__ import annotations

import bisect
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from problems.errors import JerkplanError
from problems.obstacle_filter import GAP_TOL
from problems.problem import Obstacle, Problem

#: Columns of ``trace.csv``, in order.
TRACE_COLUMNS = ("cycle", "t", "s", "v", "a", "jerk", "gap", "solve_ms", "status", "build_ms", "fallback",
                 "obstacles_seen", "a_cmd", "v_limit", "initial_state", "soft_v", "soft_a", "soft_j")
#: Keys every ``summary.json`` has.
SUMMARY_KEYS = (
    "scenario", "formulation", "solver", "cycles", "statuses", "collisions", "min_gap_m", "obstacle_min_gaps_m",
    "max_abs_jerk", "max_jerk", "min_jerk", "max_jerk_violation", "max_abs_a", "max_a_violation", "max_v_violation",
    "median_solve_ms", "max_solve_ms", "arrival_time_s", "end", "final_s_m", "final_v", "final_gap_m",
    "planner_failures", "unrecovered_failures", "fallbacks", "over_limit_cycles", "stopping_cycles",
    "standstill_accel_jumps", "rate_hz", "lag_s", "speed_gain", "noise_mps", "seed", "horizon_m", "horizon_points",
    "dt_s", "duration_s", "warm_start", "options", "j_min", "j_max", "a_min", "a_max", "d_beta", "failures",
    "initial_state", "replan_deviation_mps", "plan_state_cycles", "on_failure", "max_soft_violation", "preview_s",
    "jerk_limit", "measured_retries",
)
#: Velocity below which the vehicle counts as at rest, m/s (that of :mod:`problems.metrics`).
V_REST = 1e-6
#: Failure messages kept in the summary, at most.
MAX_FAILURES_KEPT = 20
#: LP solvers that keep their basis between solves (``warm_start=True``).
WARM_SOLVERS = ("banded_simplex", "highspy")


class SimulationError(JerkplanError, ValueError):
    """An invalid closed-loop setting (rate, lag, noise, seed, horizon, duration, step)."""


@dataclass(frozen=True)
class Simulation:
    """The outcome of one closed-loop run (:func:`simulate`).

    Attributes
    ----------
    problem : Problem
        The scenario, in its own frame.
    formulation, solver : str
        The planner (the solver that answered the last solved cycle; the requested or default one
        otherwise).
    rows : list of dict
        One per cycle, the columns of :data:`TRACE_COLUMNS` (``None`` where a value does not
        exist: ``gap`` with no obstacle ahead, ``jerk`` while at rest).
    summary : dict
        The keys of :data:`SUMMARY_KEYS` (JSON-ready: ``None`` for inf/NaN).
    fine : dict of ndarray
        The vehicle at every integration step: ``t, s, v, a, a_cmd, jerk`` (``jerk[k]`` over
        ``[t_k, t_k+1]``, NaN at rest, the last NaN), ``gap`` (NaN where no obstacle is ahead)
        and ``v_limit`` (at the vehicle's position).
    """

    problem: Problem
    formulation: str
    solver: str
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    fine: dict[str, np.ndarray] = field(repr=False)

    @property
    def collided(self) -> bool:
        """Whether the vehicle ran into an obstacle."""
        return self.summary["collisions"] > 0

    @property
    def exit_code(self) -> int:
        """The CLI's exit status: 3 a collision, 1 an unrecovered planner failure, else 0."""
        if self.collided:
            return 3
        return 1 if self.summary["unrecovered_failures"] else 0

    def column(self, name: str) -> np.ndarray:
        """One column of the per-cycle trace as floats (NaN for ``None``)."""
        return np.array([np.nan if r[name] is None else r[name] for r in self.rows], dtype=float)

    def write(self, out_dir: str | Path) -> list[Path]:
        """Write ``out_dir/trace.csv`` and ``out_dir/summary.json`` (atomically); returns the paths."""
        from problems.files import atomic_write_text

        from .report import _clean, write_csv

        folder = check_out_dir(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
        trace = write_csv([{k: _cell(r[k]) for k in TRACE_COLUMNS} for r in self.rows], folder / "trace.csv",
                          TRACE_COLUMNS)
        summary = atomic_write_text(folder / "summary.json", json.dumps(_clean(self.summary), indent=2) + "\n")
        return [trace, summary]


def check_out_dir(out_dir: str | Path) -> Path:
    """``out_dir`` as a path; :class:`SimulationError` if it exists and is not a folder."""
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise SimulationError(f"--out {folder}: exists and is not a folder")
    return folder


def _cell(x: Any) -> Any:
    if isinstance(x, float):
        return None if not math.isfinite(x) else repr(x)
    return x


# ----------------------------------------------------------------------------- the road in any frame
class _Road:
    """The scenario's limits as functions of the arc length, in the scenario's own frame."""

    def __init__(self, problem: Problem):
        self.s = np.asarray(problem.s, dtype=float)
        self.v = np.asarray(problem.v_limit, dtype=float)
        self.a_min, self.a_max = np.asarray(problem.a_min), np.asarray(problem.a_max)
        self.j_min, self.j_max = np.asarray(problem.j_min), np.asarray(problem.j_max)
        self.end = float(self.s[-1])
        self._s_list = self.s.tolist()
        self._v_list = self.v.tolist()

    def grid(self, s_e: float, n: int) -> np.ndarray:
        """``n`` points from ``s_e`` (scenario frame): ``s_e``, then the scenario's own points ahead
        (the first one at least a tenth of a spacing away), then, past the end of the path, its last
        spacing. On the scenario's points the limits are exactly the scenario's, and an obstacle's
        stopping point does not move with the vehicle from one cycle to the next."""
        step = float(self.s[-1] - self.s[-2])
        i = int(np.searchsorted(self.s, s_e, side="right"))  # the first scenario point ahead
        if 0 < i < len(self.s) and self.s[i] - s_e < 0.1 * (self.s[i] - self.s[i - 1]):
            i += 1  # too close: a first segment of a tenth of a spacing or less is skipped
        ahead = self.s[i:i + n - 1]
        missing = n - 1 - ahead.size
        if missing > 0:  # beyond the end of the path, on its last spacing
            k0 = max(1, math.ceil((s_e - self.end) / step + 0.1))
            ahead = np.concatenate([ahead, self.end + step * np.arange(k0, k0 + missing)])
        return np.concatenate([[s_e], ahead])

    def horizon(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The limits at the points ``x`` of a horizon grid (scenario frame): those of the scenario
        point at or before each (exactly the scenario's on its points, the last point's beyond the
        end of the path)."""
        i = np.clip(np.searchsorted(self.s, x + 1e-9, side="right") - 1, 0, len(self.s) - 1)
        return {"v_max": self.v[i], "a_min": self.a_min[i], "a_max": self.a_max[i], "j_min": self.j_min[i],
                "j_max": self.j_max[i]}

    def speed_limit_at(self, x: float) -> float:
        """The speed limit where the vehicle is: that of the scenario point at or before ``x``."""
        i = bisect.bisect_right(self._s_list, x) - 1
        return self._v_list[min(max(i, 0), len(self._v_list) - 1)]

    def j_at(self, x: float) -> tuple[float, float]:
        """The jerk limits ``(j_min, j_max)`` at ``x`` (the command's rate limits)."""
        i = min(max(bisect.bisect_right(self._s_list, x) - 1, 0), len(self._s_list) - 1)
        return float(self.j_min[i]), float(self.j_max[i])

    def a_min_at(self, x: float) -> float:
        """The acceleration floor at ``x`` (the emergency brake's command)."""
        i = bisect.bisect_right(self._s_list, x) - 1
        return float(self.a_min[min(max(i, 0), len(self._s_list) - 1)])


class _Plan:
    r"""A solved plan, placed in the scenario frame: the acceleration command at a position.

    The model holds :math:`a_i` over the segment :math:`[s_i, s_{i+1}]`
    (:math:`b_{i+1} = b_i + 2 a_i \Delta s_i`), so the plan's speed is
    :math:`v(x) = \sqrt{b(x)}` with ``b`` linear between grid points. The *feed-forward* is
    :math:`a_i` at each segment's midpoint, linear between midpoints: continuous, its rate in
    s that of the plan's jerk rows, :math:`(a_{i+1} - a_i)/\Delta s`, and over each segment
    about the model's :math:`a_i`, so that a vehicle that follows it keeps the plan's speed (a
    feed-forward linear between grid points brakes too little where the plan's acceleration
    changes fast: ahead of a stop it left 0.35 m/s at the stop point). The command is the
    feed-forward at ``x + v preview`` (where the vehicle will be one actuator lag later: a
    first-order lag follows a ramp ``preview`` late), plus ``gain`` times the plan's speed at
    ``x`` minus the vehicle's (a speed feedback; with 0, re-plans are the only feedback),
    within ``[a_min, a_max]``. Where the plan comes to rest for good (``rest_at``), along its
    last segment the command is blended (linearly in s, so that it stays continuous) towards the
    constant deceleration that stops the vehicle there, ``-v^2 / (2 (rest_at - s))`` (the plan's
    own on that segment when the vehicle is on the plan), where that one brakes harder; from
    ``rest_at`` on it is ``a_min``. A vehicle that lags behind the plan's braking thus stops
    where the plan does if ``a_min`` allows, and brakes if it overran the stop.
    """

    def __init__(self, s0: float, s: np.ndarray, v: np.ndarray, a: np.ndarray, rest_at: float | None,
                 a_min: float, a_max: float, gain: float, preview: float = 0.0):
        s = np.asarray(s, dtype=float) + s0
        a = np.asarray(a, dtype=float)
        self._s = s.tolist()
        self._v = np.asarray(v, dtype=float).tolist()
        self._a = a.tolist()
        self._b = (np.asarray(v, dtype=float) ** 2).tolist()
        self._mid = (0.5 * (s[:-1] + s[1:])).tolist()  # a_i holds at the midpoint of segment i
        self._a_seg = a[:-1].tolist()
        self.end = self._s[-1]
        self.rest_at = math.inf if rest_at is None else s0 + rest_at
        k = bisect.bisect_left(self._s, self.rest_at - 1e-9)  # the grid point where it rests
        self.last_from = self._s[k - 1] if 0 < k <= len(self._s) and math.isfinite(self.rest_at) else math.inf
        self.a_min, self.a_max, self.gain, self.preview = a_min, a_max, gain, preview

    def feed_forward(self, x: float) -> float:
        """The plan's acceleration at ``x``: ``a_i`` at segment midpoints, linear between them."""
        m = self._mid
        k = bisect.bisect_right(m, x)
        if k == 0:
            return self._a_seg[0]
        if k >= len(m):
            return self._a_seg[-1]
        w = (x - m[k - 1]) / (m[k] - m[k - 1])
        return self._a_seg[k - 1] + w * (self._a_seg[k] - self._a_seg[k - 1])

    def _segment(self, x: float) -> tuple[int, float]:
        """The segment ``i`` holding ``x`` (clamped to the plan) and the share ``w`` of it before ``x``."""
        s = self._s
        i = min(max(bisect.bisect_right(s, x) - 1, 0), len(s) - 2)
        return i, min(max((x - s[i]) / (s[i + 1] - s[i]), 0.0), 1.0)

    def speed(self, x: float) -> float:
        """The plan's speed at ``x`` (``b`` linear between grid points, as the model has it)."""
        i, w = self._segment(x)
        return math.sqrt(max(self._b[i] + w * (self._b[i + 1] - self._b[i]), 0.0))

    def state_at(self, x: float) -> tuple[float, float] | None:
        r"""The plan's own state ``(v, a)`` at position ``x``; ``None`` past its end or its stop.

        On the segment :math:`[s_i, s_{i+1}]` holding ``x``, ``a`` is linear between the grid
        points, :math:`a = a_i + w (a_{i+1} - a_i)` (so that it is :math:`a_{i+1}` at
        :math:`s_{i+1}`), and ``v`` the speed from which ``a``, held to :math:`s_{i+1}` as the model
        holds it, reaches the plan's :math:`b_{i+1}`: :math:`v = \sqrt{\max(b_{i+1} - 2 a (s_{i+1}
        - x), 0)}`. A re-plan from ``(x, v, a)`` on a grid through :math:`s_{i+1}` can take the rest
        of this plan: its first jerk row, :math:`(a_{i+1} - a) v / (s_{i+1} - x) = (a_{i+1} - a_i) v /
        \Delta s_i`, is this plan's up to the factor :math:`v / v_i` (below 1 while braking).
        """
        s = self._s
        if x >= self.rest_at - 1e-9 or x > self.end + 1e-9:
            return None
        i, w = self._segment(x)
        a = self._a[i] + w * (self._a[i + 1] - self._a[i])
        b = self._b[i + 1] - 2.0 * a * (s[i + 1] - max(x, s[i]))
        return math.sqrt(max(b, 0.0)), a

    def keeps_clear(self, x: float, v: float, obstacles: Sequence[Obstacle], d_beta: float) -> bool:
        """Whether the rest of the plan, from the vehicle at ``x`` with speed ``v``, keeps a gap
        ``>= 0`` to ``obstacles`` (as seen now, in the frame of ``x`` and the present time),
        judged by :func:`problems.metrics.clearance`; ``False`` with fewer than 3 points left."""
        from problems.metrics import Profile, clearance
        from problems.obstacle_filter import plan_times

        i = bisect.bisect_right(self._s, x + 1e-9)
        s = np.concatenate([[0.0], np.asarray(self._s[i:]) - x])
        if s.size < 3:
            return False
        vs = np.concatenate([[v], self._v[i:]])
        vs[1:][s[1:] + x >= self.rest_at - 1e-9] = 0.0  # at rest from the plan's stop on
        if not obstacles:
            return True
        rest = Problem(s=s, v_max=float(np.max(vs)) + 1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=v,
                       obstacles=tuple(obstacles), d_alpha=d_beta, d_beta=d_beta)
        nan = np.full(s.size, np.nan)
        profile = Profile(s=s, b=vs**2, v=vs, a=nan, jerk=nan, t=plan_times(s, vs))
        return all(clearance(rest, profile, k).safe for k in range(len(obstacles)))

    def command(self, x: float, v: float) -> float | None:
        """The command at position ``x`` and speed ``v``; ``None`` beyond the plan's end."""
        if x >= self.rest_at:
            return self.a_min
        if x > self.end + 1e-9:
            return None
        a = self.feed_forward(min(x + v * self.preview, self.end, self.rest_at))
        if self.gain:
            a += self.gain * (self.speed(x) - v)
        if x >= self.last_from:  # the last segment before the plan's stop, blended in along it
            stop = -v * v / (2.0 * max(self.rest_at - x, 1e-12))
            a += (x - self.last_from) / (self.rest_at - self.last_from) * min(stop - a, 0.0)
        return min(max(a, self.a_min), self.a_max)


class _Hold:
    """A constant acceleration command (the last deceleration to rest)."""

    def __init__(self, a: float):
        self.a = a

    def command(self, x: float, v: float) -> float:
        """The held acceleration, wherever the vehicle is."""
        return self.a


def moving_frame_obstacles(obstacles: Sequence[Obstacle], t: float, s_ego: float,
                           speeds: Sequence[float] | None = None) -> tuple[Obstacle, ...]:
    """The obstacles as the planner sees them at time ``t`` from position ``s_ego``.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        Their true trajectories (scenario frame).
    t, s_ego : float
        The current time and the vehicle's position.
    speeds : sequence of float, optional
        Their measured speeds (default: the true ones).

    Returns
    -------
    tuple of Obstacle
        In the moving frame (time 0 = now, s 0 = the vehicle): an obstacle not yet on the path
        keeps its entry point and time, shifted; one on the path enters at ``t_in = 0`` at its
        current position. Dropped: those that have left the path, and those whose entry point
        or current position is behind the vehicle.
    """
    out = []
    for k, o in enumerate(obstacles):
        v = o.v if speeds is None else max(float(speeds[k]), 0.0)
        t_out = o.t_out - t
        if t_out <= 1e-9:
            continue  # it has left the path
        if t < o.t_in:
            s_in, t_in = o.s_in - s_ego, o.t_in - t
        else:
            s_in, t_in = o.s_in + o.v * (t - o.t_in) - s_ego, 0.0
        if s_in < -GAP_TOL or t_out <= t_in:
            continue  # behind the vehicle (it enters there, or is there now)
        out.append(Obstacle(s_in=max(s_in, 0.0), t_in=t_in, t_out=t_out, v=v))
    return tuple(out)


# ----------------------------------------------------------------------------- validation
def _number(name: str, value: Any, *, lo: float, lo_open: bool, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SimulationError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < lo or (lo_open and value == lo) or value > hi:
        rule = f"{'>' if lo_open else '>='} {lo:g}" + (f" and <= {hi:g}" if math.isfinite(hi) else "")
        raise SimulationError(f"{name}: must be finite and {rule}, got {value!r}")
    return value


def _grid_spacing(problem: Problem) -> float:
    return float(np.min(problem.ds))


# ----------------------------------------------------------------------------- the loop
def simulate(problem: Problem, formulation: str = "lp", solver: str | None = None, *, rate: float = 10.0,
             lag: float = 0.2, speed_gain: float = 1.0, noise: float = 0.0, seed: int = 0, horizon: float | None = None,
             duration: float = 120.0, dt: float = 1e-3, options: Mapping[str, Any] | None = None,
             initial_state: str = "plan", replan_deviation: float = 0.5, on_failure: str = "last_plan",
             preview: float | None = None, jerk_limit: bool = True,
             progress: bool | None = None) -> Simulation:
    """Drive ``problem``'s road in closed loop with a receding-horizon planner (module docstring).

    Parameters
    ----------
    problem : Problem
        The scenario: road, limits, initial state, obstacles and the filter's distances.
    formulation : str
        Any registered formulation (``lp``, ``qp``, ``nlp``, ...).
    solver : str, optional
        A solver the formulation accepts (default: its default, with its fallbacks).
    rate : float
        Planning cycles per second, Hz (``> 0``, at most 1000).
    lag : float
        Time constant of the actuator lag, s (``>= 0``; 0: no lag).
    speed_gain : float
        Gain of the speed feedback added to the plan's acceleration, 1/s (``>= 0``; 0: the
        command is the plan's acceleration alone, re-planning being the only feedback).
    noise : float
        Standard deviation of the obstacles' measured speed, m/s (``>= 0``).
    seed : int
        Seed of the speed noise (``>= 0``): the same seed gives the same run.
    horizon : float, optional
        Planning horizon, m (default: the scenario's length); at least two grid spacings.
    duration : float
        Longest simulated time, s.
    dt : float
        Largest integration step, s (the step is ``1 / rate`` divided evenly).
    options : mapping, optional
        Formulation options (e.g. ``{"obstacle_model": "paper"}``); ``a_end`` is always ``"free"``.
    preview : float, optional
        How far ahead in time the command takes the plan's acceleration, s (``>= 0``; default:
        ``lag``, which a first-order lag delays a ramp by; 0: the plan's acceleration where the
        vehicle is).
    jerk_limit : bool
        Limit the rate of the command that follows a plan to the scenario's jerk limits at the
        vehicle (a first-order lag of such a command keeps them too); the emergency brake
        (``a_min``) is not limited.
    initial_state : {"plan", "measured"}
        Where each re-plan starts: ``"plan"``, the last plan's own speed and acceleration at the
        vehicle's position while the measured speed is within ``replan_deviation`` of it (the
        measured state otherwise, and before the first plan); ``"measured"``, always the
        vehicle's measured speed and acceleration.
    replan_deviation : float
        The largest ``|v_measured - v_plan|``, m/s (``>= 0``), at which ``initial_state="plan"``
        still starts from the plan (a cycle that this start leaves unsolved is planned again from
        the measured state).
    on_failure : {"lp_soft", "last_plan"}
        What a cycle whose plan is not ``solved`` does: ``"lp_soft"`` re-plans the same cycle with
        ``lp_soft`` (the closest profile; its violations per cycle in the trace) and follows that
        plan if it is ``solved``, otherwise, like ``"last_plan"``, the last solved plan while it
        keeps clear, else brakes.
    progress : bool, optional
        A progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    Simulation

    Raises
    ------
    SimulationError
        For an invalid setting; an unknown formulation, solver or option raises the
        formulation's own :class:`~problems.errors.JerkplanError`.
    """
    from formulations import get_formulation, solve

    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem, got {type(problem).__name__}")
    rate = _number("rate", rate, lo=0.0, lo_open=True, hi=1000.0)
    lag = _number("lag", lag, lo=0.0, lo_open=False)
    speed_gain = _number("speed_gain", speed_gain, lo=0.0, lo_open=False)
    noise = _number("noise", noise, lo=0.0, lo_open=False)
    duration = _number("duration", duration, lo=0.0, lo_open=True)
    dt = _number("dt", dt, lo=0.0, lo_open=True)
    replan_deviation = _number("replan_deviation", replan_deviation, lo=0.0, lo_open=False)
    preview = lag if preview is None else _number("preview", preview, lo=0.0, lo_open=False)
    if not isinstance(jerk_limit, (bool, np.bool_)):
        raise SimulationError(f"jerk_limit: must be True or False, got {jerk_limit!r}")
    if initial_state not in ("plan", "measured"):
        raise SimulationError(f"initial_state: must be 'plan' or 'measured', got {initial_state!r}")
    if on_failure not in ("lp_soft", "last_plan"):
        raise SimulationError(f"on_failure: must be 'lp_soft' or 'last_plan', got {on_failure!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimulationError(f"seed: must be an integer >= 0, got {seed!r}")
    ds = _grid_spacing(problem)
    horizon = problem.length if horizon is None else _number("horizon", horizon, lo=2 * ds, lo_open=False)
    n_h = int(math.floor(horizon / ds + 1e-9)) + 1
    options = dict(options or {})
    if "a_end" in options:
        raise SimulationError("options: a_end is always 'free' in the closed loop (the horizon moves)")
    f = get_formulation(formulation)
    spec = f.spec(solver)  # validates the solver name for this formulation
    if "warm_start" in f.defaults and "warm_start" not in options:  # warm where the solver keeps a basis
        options["warm_start"] = spec.name in WARM_SOLVERS
    warm = bool(options.get("warm_start", False))
    from formulations.solvers import LIMIT_OPTIONS, check_limits

    # unknown options fail before the first cycle; time_limit / max_iter bound each cycle's solver call
    check_limits(*(options.get(k) for k in LIMIT_OPTIONS))
    f.check_options({**{k: v for k, v in options.items() if k not in LIMIT_OPTIONS}, "a_end": "free"})
    soft_on_failure = on_failure == "lp_soft" and f.name != "lp_soft"
    soft_f = get_formulation("lp_soft")
    # the options lp_soft shares with the formulation (obstacle model, objective, limits on the solver)
    soft_keys = set(soft_f.check_options({})) | set(LIMIT_OPTIONS)
    soft_options = {k: v for k, v in options.items() if k in soft_keys and k != "a_end"}

    period = 1.0 / rate
    steps = max(1, int(math.ceil(period / dt - 1e-9)))
    h = period / steps
    decay = math.exp(-h / lag) if lag > 0 else 0.0
    road = _Road(problem)
    rng = np.random.default_rng(int(seed))
    obstacles = problem.obstacles

    # vehicle state: position, speed, actuator state (the acceleration while moving)
    s_e, v_e, a_act = float(problem.s[0]), float(problem.v0), float(problem.a0)
    t = 0.0
    entered_ahead: dict[int, bool] = {}
    min_gap = {k: math.inf for k in range(len(obstacles))}
    last_plan: _Plan | None = None
    rows: list[dict[str, Any]] = []
    fine: dict[str, list[float]] = {k: [] for k in ("t", "s", "v", "a", "a_cmd", "v_limit")}
    statuses: dict[str, int] = {}
    fallbacks = {"lp_soft": 0, "last_plan": 0, "brake": 0, "no_plan": 0}
    plan_state_cycles = 0
    measured_retries = 0
    max_soft = {"v": 0.0, "a": 0.0, "j": 0.0}
    failures: list[dict[str, Any]] = []
    solve_ms: list[float] = []
    over_limit = 0
    arrival = None
    end = "duration"
    solver_used = spec.name
    failed_since: int | None = None  # first cycle of the current run of failures
    failed_cycles: list[tuple[int, str]] = []  # (cycle, fallback) of every cycle not solved
    max_cycles = int(math.ceil(duration * rate - 1e-9))

    bar = None
    show = sys.stderr.isatty() if progress is None else bool(progress)
    if show and max_cycles > 20:
        from tqdm import tqdm

        bar = tqdm(total=max_cycles, desc=f"{problem.name} {formulation}", unit="cycle", leave=False, file=sys.stderr)

    def vehicle_acc(v: float, a: float) -> float:
        return a if (v > V_REST or a > 0.0) else 0.0

    def gap_now(t_: float, s_: float) -> float:
        g = math.inf
        for k, o in enumerate(obstacles):
            if entered_ahead.get(k) and o.t_in <= t_ <= o.t_out:
                g = min(g, o.s_in + o.v * (t_ - o.t_in) - s_)
        return g

    prev_cmd: float | None = None  # the last command (the jerk limiter's memory, across cycles)
    try:
        for cycle in range(max_cycles):
            # --- who is ahead: decided when each obstacle enters (the verdict's rule); those that
            # enter during a cycle are decided after it, so only an entry at this instant is left
            for k, o in enumerate(obstacles):
                if k not in entered_ahead and o.t_in <= t:
                    entered_ahead[k] = o.s_in >= s_e - GAP_TOL
            acc = vehicle_acc(v_e, a_act)
            x = road.grid(s_e, n_h)
            limits = road.horizon(x)
            # --- the planner's view
            speeds = [o.v + (rng.normal(0.0, noise) if noise > 0 else 0.0) for o in obstacles]
            seen = moving_frame_obstacles(obstacles, t, s_e, speeds)
            # --- where the plan starts: the last plan's own state where the vehicle is, if the
            # vehicle is within replan_deviation of it (the new plan then continues that one),
            # else the measured state
            v0, a0, start = v_e, acc, "measured"
            if initial_state == "plan" and last_plan is not None:
                state = last_plan.state_at(s_e)
                if state is not None and abs(state[0] - v_e) <= replan_deviation:
                    (v0, a0), start = state, "plan"
            if v_e > limits["v_max"][0] * (1 + 1e-9) + 1e-9:  # the vehicle over its limit (lag, feedback)
                over_limit += 1
            a_lo, a_hi = float(limits["a_min"][0]), float(limits["a_max"][0])
            a0 = min(max(a0, a_lo), a_hi)

            def plan_from(v_start: float, a_start: float):
                """The cycle's problem from ``(v_start, a_start)``, and the formulation's answer.
                A start above the first point's limit is planned from where it is (that limit
                raised to it, as the velocity-limit filter does); a warm LP is solved by its solver
                alone (its fallback solvers keep no basis), and again cold with them if it fails."""
                lim = dict(limits, v_max=limits["v_max"].copy())
                lim["v_max"][0] = max(lim["v_max"][0], v_start)
                pb = Problem(s=x - s_e, v0=v_start, a0=a_start, obstacles=seen, d_alpha=problem.d_alpha,
                             d_beta=problem.d_beta, name=f"{problem.name}@{t:.2f}s", **lim)
                res = solve(pb, formulation, solver=spec.name if warm else solver, a_end="free", **options)
                if warm and solver is None and res.status == "failed":
                    res = solve(pb, formulation, a_end="free", **{**options, "warm_start": False})
                return pb, res

            fallback, ms, build_ms, soft = "", None, None, None
            if v0 > V_REST and v0 * v0 + 2.0 * a0 * (x[1] - x[0]) < 0.0:
                # it comes to rest within one grid spacing at this deceleration, which the
                # arc-length model (a_0 held over the first segment) cannot plan: brake to rest
                # (along the last plan, which ends in this stop, when it started from that plan)
                status = "stopping"
                command = last_plan if start == "plan" else _Hold(a0)
            else:
                t0 = time.perf_counter()
                planned, result = plan_from(v0, a0)
                build = result.build_time
                a_meas = min(max(acc, a_lo), a_hi)
                if not result.solved and start == "plan" and \
                        v_e * v_e + 2.0 * a_meas * (x[1] - x[0]) >= 0.0:
                    # the plan's own state cannot be planned on: the same cycle from the measured one
                    retry_p, retry = plan_from(v_e, a_meas)
                    build += retry.build_time
                    measured_retries += 1
                    if retry.solved:
                        planned, result, start = retry_p, retry, "measured"
                wall = time.perf_counter() - t0
                ms, build_ms = max(wall - build, 0.0) * 1e3, build * 1e3
                status = result.status
                plan = result if result.solved else None
                if plan is None and soft_on_failure:  # the closest profile, its violations reported
                    t0 = time.perf_counter()
                    retry = solve(planned, "lp_soft", a_end="free", **soft_options)
                    wall = time.perf_counter() - t0
                    ms += max(wall - retry.build_time, 0.0) * 1e3
                    build_ms += retry.build_time * 1e3
                    if retry.solved:
                        plan = retry
                        viol = retry.extras.get("violations", {})
                        soft = {k: viol[k]["max"] if k in viol else 0.0 for k in ("v", "a", "j")}
                        for k, x_ in soft.items():
                            max_soft[k] = max(max_soft[k], x_)
                solve_ms.append(ms)
                if plan is not None:
                    last_plan = _Plan(s_e, plan.s, plan.v, plan.a, plan.metrics.stalled_at_s,
                                      float(limits["a_min"][0]), float(limits["a_max"][0]), speed_gain, preview)
                    solver_used = result.solver if plan is result else solver_used
                if result.solved:
                    failed_since = None
                else:
                    if failed_since is None:
                        failed_since = cycle
                    if plan is not None:
                        fallback = "lp_soft"
                    elif last_plan is None:
                        fallback = "no_plan"  # nothing solved yet: brake
                    elif last_plan.keeps_clear(s_e, v_e, seen, problem.d_beta):
                        fallback = "last_plan"
                    else:
                        fallback = "brake"  # the last plan runs into an obstacle as seen now
                    fallbacks[fallback] += 1
                    failed_cycles.append((cycle, fallback))
                    if len(failures) < MAX_FAILURES_KEPT:
                        failures.append({"cycle": cycle, "t": t, "status": status, "message": result.message})
                command = last_plan if fallback in ("", "last_plan", "lp_soft") else None
            statuses[status] = statuses.get(status, 0) + 1
            plan_state_cycles += start == "plan"
            g0 = gap_now(t, s_e)
            row = {"cycle": cycle, "t": t, "s": s_e, "v": v_e, "a": acc, "jerk": None,
                   "gap": g0 if math.isfinite(g0) else None, "solve_ms": ms, "status": status,
                   "build_ms": build_ms, "fallback": fallback, "obstacles_seen": len(seen),
                   "a_cmd": None, "v_limit": road.speed_limit_at(s_e), "initial_state": start,
                   "soft_v": None if soft is None else soft["v"], "soft_a": None if soft is None else soft["a"],
                   "soft_j": None if soft is None else soft["j"]}
            rows.append(row)
            if bar is not None:
                bar.update(1)
            if v_e <= V_REST and acc <= 0.0:
                end = "stopped"
                break
            # --- drive one cycle
            first_cmd = None
            ts, ss, vs, accs, cmds = [t], [s_e], [v_e], [acc], []
            for _ in range(steps):
                cmd = command.command(s_e, v_e) if command is not None else None
                if cmd is None:
                    cmd = road.a_min_at(s_e)  # no plan, past its end or where it rests: brake
                elif jerk_limit and prev_cmd is not None:  # the command's rate within [j_min, j_max]
                    j_lo, j_hi = road.j_at(s_e)
                    cmd = min(max(cmd, prev_cmd + j_lo * h), prev_cmd + j_hi * h)
                prev_cmd = cmd
                if first_cmd is None:
                    first_cmd = cmd
                cmds.append(cmd)
                a_new = cmd + (a_act - cmd) * decay
                acc0 = vehicle_acc(v_e, a_act)
                acc1 = a_new
                v_new = v_e + 0.5 * (acc0 + acc1) * h
                if v_new <= 0.0 and acc1 <= 0.0:  # comes to rest within the step: brakes hold
                    frac = v_e / max(v_e - v_new, 1e-300) if v_e > 0 else 0.0
                    s_e += 0.5 * v_e * frac * h
                    v_e = 0.0
                else:
                    s_e += 0.5 * (v_e + v_new) * h
                    v_e = max(v_new, 0.0)
                a_act = a_new
                t = (cycle * steps + len(ts)) * h  # a multiple of the step: no drift over long runs
                ts.append(t)
                ss.append(s_e)
                vs.append(v_e)
                accs.append(vehicle_acc(v_e, a_act))
                if arrival is None and s_e >= road.end:
                    arrival = t
            row["a_cmd"] = first_cmd
            cmds.append(cmds[-1])
            _append_fine(fine, ts, ss, vs, accs, cmds, road)
            # --- gaps and collisions over the cycle's steps
            ts_a, ss_a = np.asarray(ts), np.asarray(ss)
            for k, o in enumerate(obstacles):
                if k not in entered_ahead and o.t_in <= ts_a[-1]:
                    entered_ahead[k] = o.s_in >= float(np.interp(o.t_in, ts_a, ss_a)) - GAP_TOL
                if not entered_ahead.get(k):
                    continue
                on = (ts_a >= o.t_in) & (ts_a <= o.t_out)
                if on.any():
                    min_gap[k] = min(min_gap[k], float(np.min(o.s_in + o.v * (ts_a[on] - o.t_in) - ss_a[on])))
            if arrival is not None:
                end = "arrived"
                break
    finally:
        if bar is not None:
            bar.close()

    fine_arrays = {k: np.asarray(v, dtype=float) for k, v in fine.items()}
    fine_arrays["gap"] = _gaps(fine_arrays["t"], fine_arrays["s"], obstacles, entered_ahead)
    jerk, jumps = _experienced_jerk(fine_arrays)
    fine_arrays["jerk"] = jerk
    for row in rows:  # each cycle's experienced jerk: its largest in magnitude
        k0 = int(round(row["t"] / h))
        window = jerk[k0:k0 + steps]
        window = window[np.isfinite(window)]
        row["jerk"] = float(window[np.argmax(np.abs(window))]) if window.size else None
    # not recovered: the cycles with no plan at all, and a run of failures that lasts to the end
    unrecovered = sum(1 for c, fb in failed_cycles if fb == "no_plan" or (failed_since is not None and c >= failed_since))
    defined = jerk[np.isfinite(jerk)]
    j_min, j_max = float(np.min(problem.j_min)), float(np.max(problem.j_max))
    gaps = [g for g in min_gap.values() if math.isfinite(g)]
    final_gap = gap_now(float(fine_arrays["t"][-1]), float(fine_arrays["s"][-1]))
    if end == "stopped" and arrival is None and problem.v_limit[-1] == 0.0 and \
            road.end - float(fine_arrays["s"][-1]) <= ds + 1e-9:
        arrival = float(fine_arrays["t"][-1])  # at rest at the stop that ends the path
    summary: dict[str, Any] = {
        "scenario": problem.name, "formulation": formulation, "solver": solver_used, "cycles": len(rows),
        "statuses": statuses,
        "collisions": sum(1 for g in gaps if g < -GAP_TOL),
        "min_gap_m": min(gaps) if gaps else None,
        "obstacle_min_gaps_m": [g if math.isfinite(g) else None for g in min_gap.values()],
        "max_abs_jerk": float(np.max(np.abs(defined))) if defined.size else 0.0,
        "max_jerk": float(np.max(defined)) if defined.size else 0.0,
        "min_jerk": float(np.min(defined)) if defined.size else 0.0,
        "max_jerk_violation": float(max(np.max(defined) - j_max, j_min - np.min(defined), 0.0)) if defined.size else 0.0,
        "max_abs_a": float(np.max(np.abs(fine_arrays["a"]))),
        "max_a_violation": float(max(np.max(fine_arrays["a"]) - float(np.max(problem.a_max)),
                                     float(np.min(problem.a_min)) - np.min(fine_arrays["a"]), 0.0)),
        "max_v_violation": float(max(np.max(fine_arrays["v"] - fine_arrays["v_limit"]), 0.0)),
        "median_solve_ms": float(np.median(solve_ms)) if solve_ms else None,
        "max_solve_ms": float(np.max(solve_ms)) if solve_ms else None,
        "arrival_time_s": arrival, "end": end,
        "final_s_m": float(fine_arrays["s"][-1]), "final_v": float(fine_arrays["v"][-1]),
        "final_gap_m": final_gap if math.isfinite(final_gap) else None,
        "planner_failures": len(failed_cycles),
        "unrecovered_failures": int(unrecovered), "fallbacks": fallbacks,
        "over_limit_cycles": over_limit, "stopping_cycles": statuses.get("stopping", 0), "standstill_accel_jumps": jumps,
        "rate_hz": rate, "lag_s": lag, "speed_gain": speed_gain, "noise_mps": noise, "seed": int(seed), "horizon_m": (n_h - 1) * ds,
        "horizon_points": n_h, "dt_s": h, "duration_s": duration, "warm_start": bool(warm),
        "options": {k: v for k, v in options.items()},
        "j_min": j_min, "j_max": j_max, "a_min": float(np.min(problem.a_min)), "a_max": float(np.max(problem.a_max)),
        "d_beta": problem.d_beta, "failures": failures,
        "initial_state": initial_state, "replan_deviation_mps": replan_deviation, "plan_state_cycles": plan_state_cycles,
        "on_failure": on_failure if soft_on_failure else "last_plan", "max_soft_violation": max_soft,
        "preview_s": preview, "jerk_limit": bool(jerk_limit), "measured_retries": measured_retries,
    }
    return Simulation(problem, formulation, solver_used, rows, summary, fine_arrays)


def _append_fine(fine: dict[str, list], ts, ss, vs, accs, cmds, road: _Road) -> None:
    """Append one cycle's steps (its first point only if it is the run's first)."""
    start = 0 if not fine["t"] else 1
    fine["t"] += ts[start:]
    fine["s"] += ss[start:]
    fine["v"] += vs[start:]
    fine["a"] += accs[start:]
    fine["a_cmd"] += cmds[start:]
    fine["v_limit"] += [road.speed_limit_at(x) for x in ss[start:]]


def _gaps(t: np.ndarray, s: np.ndarray, obstacles: Sequence[Obstacle], ahead: Mapping[int, bool]) -> np.ndarray:
    """Smallest gap to the obstacles that entered ahead, at every step (NaN where none is on the path)."""
    gap = np.full(t.shape, np.inf)
    for k, o in enumerate(obstacles):
        if not ahead.get(k):
            continue
        on = (t >= o.t_in) & (t <= o.t_out)
        gap[on] = np.minimum(gap[on], o.s_in + o.v * (t[on] - o.t_in) - s[on])
    gap[~np.isfinite(gap)] = np.nan
    return gap


def _experienced_jerk(fine: Mapping[str, np.ndarray]) -> tuple[np.ndarray, int]:
    """The finite difference of the acceleration over each step while moving at both ends, and the
    number of acceleration jumps at a standstill (left out, NaN)."""
    t, v, a = fine["t"], fine["v"], fine["a"]
    jerk = np.full(t.shape, np.nan)
    if t.size < 2:
        return jerk, 0
    da = np.diff(a)
    moving = (v[:-1] > V_REST) & (v[1:] > V_REST)
    jerk[:-1] = np.where(moving, da / np.diff(t), np.nan)
    jumps = int(np.count_nonzero(~moving & (np.abs(da) > 1e-6)))
    return jerk, jumps
