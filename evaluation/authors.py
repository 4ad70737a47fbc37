r"""The authors' problem as their code poses it, and their travel-time convention.

**Their problem** (:data:`AUTHORS_OPTIONS`, :func:`solve_as_authors`): the scenario ``normal``
(or any other) is unchanged; what differs is how each formulation poses it, which a scenario
file does not describe, so the preset is a set of formulation options:

* ``obstacle_model="authors"``: their obstacle filter (:mod:`problems.obstacle_authors`);
* ``objective="normalized_ref"``: :math:`-\sum_i b_i / \max(v_{ref,i}, 0.1)^2` with the
  jerk-filtered limit as :math:`v_{ref}` for the LP, the obstacle-filtered limit for the QP and
  the NLP;
* ``w_smooth=20`` for the QP (their latest code; the paper has 500);
* ``a_end="zero"``: the last acceleration fixed to 0 (every method of theirs);
* ``init="paper"`` for the NLP: their start, ``b`` = the obstacle-filtered limit squared, ``a = 0``.

On the command line: ``jerkplan solve normal -f qp -o obstacle_model=authors
-o objective=normalized_ref -o w_smooth=20``.

**Their travel times** (:func:`authors_arrival_times`).

jerkplan's metrics (:mod:`problems.metrics`) time each segment exactly for its constant
acceleration, :math:`2\Delta s_i / (v_i + v_{i+1})`, and a segment at rest at both ends takes
forever. The authors' code (``Optimizer::computeTime`` in pflab-ut/jerk_optimal_velocity_planning)
times each segment with the speed at its *end* and charges a fixed 0.1 s for every point at rest:

.. math::

    t_0 = 0,\qquad
    t_i = t_{i-1} + \begin{cases} \Delta s_{i-1} / v_i & v_i \ge 10^{-6}\\ 0.1 & v_i < 10^{-6}\end{cases}

(their grid is uniform, :math:`\Delta s = 0.1` m; here :math:`\Delta s_{i-1} = s_i - s_{i-1}`).
Their committed ``normal`` run gives 15.51 s (LP), 18.90 s (QP) and 21.71 s (NLP) this way; the
same LP profile takes 16.16 s with the exact segment times. Use this only to compare with their
numbers: it is not the time of the profile (it undercounts accelerating segments, overcounts
decelerating ones, and makes a stop cost 0.1 s per point).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The options that pose each formulation's problem as the authors' code does (module docstring).
AUTHORS_OPTIONS: dict[str, dict[str, Any]] = {
    "lp": {"obstacle_model": "authors", "objective": "normalized_ref", "a_end": "zero"},
    "qp": {"obstacle_model": "authors", "objective": "normalized_ref", "a_end": "zero", "w_smooth": 20.0},
    "nlp": {"obstacle_model": "authors", "objective": "normalized_ref", "a_end": "zero", "init": "paper"},
}

#: Below this speed (m/s) a point counts as at rest (their threshold).
V_REST = 1e-6
#: Time charged per point at rest, s (their constant).
REST_STEP = 0.1


def authors_arrival_times(s, v) -> np.ndarray:
    r"""Arrival times in the authors' convention (module docstring): end-of-segment speed, 0.1 s per rest point.

    Parameters
    ----------
    s : array_like, shape (N,)
        Arc-length grid, m (strictly increasing).
    v : array_like, shape (N,)
        Speed at the grid points, m/s (their ``sqrt(max(b, 0))``).

    Returns
    -------
    ndarray, shape (N,)
        :math:`t_i`, s, with :math:`t_0 = 0`; always finite for finite input. The travel time in
        their sense is the last entry.

    Examples
    --------
    >>> authors_arrival_times([0.0, 0.1, 0.2, 0.3], [0.5, 1.0, 0.0, 2.0]).round(6).tolist()
    [0.0, 0.1, 0.2, 0.25]
    """
    s = np.asarray(s, dtype=float)
    v = np.asarray(v, dtype=float)
    if s.shape != v.shape or s.ndim != 1:
        raise ValueError(f"s and v must be 1-D arrays of the same length, got shapes {s.shape} and {v.shape}")
    t = np.zeros(s.shape)
    if s.size < 2:
        return t
    v_end = v[1:]
    moving = ~(v_end < V_REST)
    dt = np.full(v_end.shape, REST_STEP)
    np.divide(np.diff(s), v_end, out=dt, where=moving)
    np.add.accumulate(dt, out=t[1:])  # sequential sums, as their loop
    return t


def authors_travel_time(s, v) -> float:
    """Travel time in the authors' convention: the last of :func:`authors_arrival_times`, s."""
    return float(authors_arrival_times(s, v)[-1])


def authors_options(formulation: str) -> dict[str, Any]:
    """A copy of :data:`AUTHORS_OPTIONS` for ``"lp"``, ``"qp"`` or ``"nlp"`` (their three methods)."""
    try:
        return dict(AUTHORS_OPTIONS[formulation])
    except KeyError:
        known = ", ".join(AUTHORS_OPTIONS)
        raise ValueError(f"the authors' code has no {formulation!r}: choose one of {known}") from None


def solve_as_authors(problem, formulation: str, solver: str | None = None, **overrides: Any):
    """:func:`formulations.solve` with :func:`authors_options` (``overrides`` win)."""
    from formulations import solve

    return solve(problem, formulation, solver=solver, **{**authors_options(formulation), **overrides})


def authors_objective(b, v_ref) -> float:
    r"""Their objective :math:`-\sum_i b_i / \max(v_{ref,i}, 0.1)^2` at ``b`` (to score a profile of theirs)."""
    b = np.asarray(b, dtype=float)
    return float(-np.sum(b / np.maximum(np.asarray(v_ref, dtype=float), 0.1) ** 2))
