r"""Problem families with a size parameter, and the small change of a receding-horizon re-plan.

The benchmark times the formulations on these, the largest-N script grows them, and the
tests solve them at N = 1000-10 000; they live here, below the formulations, so that
each of those imports them from the model and not from one another.

* :func:`scaling_problem` -- obstacle-free speed zones ``v_max = 3, 5, 4`` m/s on the thirds
  of the road, ``v0 = 0.5`` m/s, ``a0 = 0``, a stop at the end (``v_N = 0``), the paper's
  Section IV limits ``a in [-1, 1]`` m/s^2 and ``j in [-0.8, 0.8]`` m/s^3, on ``n`` points:

  - ``"fixed_road"``: a 30 m road, ``ds = 30 / (n - 1)`` (the grid refines);
  - ``"fixed_ds"``: ``ds = 0.1`` m, the road ``0.1 (n - 1)`` m long (the horizon grows).

* :func:`perturbed` -- the next plan of a receding horizon: the ego has moved on a little
  (``v0 + 0.05`` m/s, ``a0 + 0.02`` m/s^2) and the limits changed a little (``v_max`` and
  ``v_terminal`` by -1 %).
"""

from __future__ import annotations

import numpy as np

from .errors import JerkplanError
from .problem import Problem

#: The two ways :func:`scaling_problem` grows with ``n``.
SCALING_FAMILIES = ("fixed_road", "fixed_ds")


def scaling_problem(n: int, family: str) -> Problem:
    """The speed-zone problem on ``n`` grid points of a family in :data:`SCALING_FAMILIES`.

    Parameters
    ----------
    n : int
        Grid points, ``n >= 2``.
    family : {"fixed_road", "fixed_ds"}
        ``"fixed_road"``: ``s = linspace(0, 30, n)``; ``"fixed_ds"``: ``s_i = 0.1 i``.

    Returns
    -------
    Problem
        Named ``scaling_<family>``; ``v_max(s) = 3`` for ``s < L/3``, ``5`` for ``s < 2L/3``,
        else ``4`` m/s, ``L`` the road's length.
    """
    if family not in SCALING_FAMILIES:
        raise JerkplanError(f"family: {family!r} is unknown: choose one of {', '.join(SCALING_FAMILIES)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise JerkplanError(f"n: must be an integer >= 2, got {n!r}")
    length = 30.0 if family == "fixed_road" else 0.1 * (n - 1)
    s = np.linspace(0.0, length, n)
    v_max = np.where(s < length / 3, 3.0, np.where(s < 2 * length / 3, 5.0, 4.0))
    return Problem(s=s, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.5, a0=0.0,
                   v_terminal=0.0, name=f"scaling_{family}")


def perturbed(problem: Problem) -> Problem:
    """A receding-horizon re-plan of ``problem``: initial state and limits changed a little.

    ``v_max`` and ``v_terminal`` are scaled by 0.99; ``v0`` becomes
    ``min(v0 + 0.05, 0.99 v_limit_0)`` (below the lowered limit at the start, which the
    new ``a0 = min(a0 + 0.02, a_max_0) > 0`` needs).
    """
    lowered = problem.replace(v0=0.0, v_max=problem.v_max * 0.99,
                              v_terminal=None if problem.v_terminal is None else problem.v_terminal * 0.99)
    v0 = min(problem.v0 + 0.05, 0.99 * float(lowered.v_limit[0]))
    return lowered.replace(v0=v0, a0=min(problem.a0 + 0.02, float(problem.a_max[0])))
