r"""The authors' travel-time convention, to compare with their published numbers like for like.

jerkplan's metrics (:mod:`evaluation.metrics`) time each segment exactly for its constant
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

import numpy as np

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
