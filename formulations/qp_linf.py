r"""``qp_linf``: the L-infinity pseudo-jerk variant (Autoware's ``LinfPseudoJerkSmoother``).

One bound :math:`\psi` on every pseudo-jerk, penalised linearly, instead of the QP's sum of
squares:

.. math::

    \min_{b, a, \psi} -\sum_i w_i b_i + w_{smooth}\, \psi \quad\text{s.t.}\quad
    b_{i+1} - b_i = 2 a_i \Delta s_i,\;
    -\psi \le \frac{a_{i+1} - a_i}{\Delta s_i} \le \psi,\;
    0 \le b_i \le \hat v_{\max,i}^2,\; a_{\min,i} \le a_i \le a_{\max,i},

with the obstacle-filtered ceiling :math:`\hat v_{\max}`, :math:`b_0 = v_0^2`, :math:`a_0 = a_0` and
the last acceleration as ``a_end`` says. It is a linear program (so the LP solvers take it).
Like the QP it has no jerk constraint: the exact jerk, the pseudo-jerk times :math:`\sqrt{b}`,
is within :math:`[-\psi \sqrt{b}, \psi \sqrt{b}]` and so within its limits only where
:math:`\psi \sqrt{b} \le j`. ``w_smooth`` defaults to
Autoware's 200 (its ``pseudo_jerk_weight`` for this smoother); Autoware's version also
softens v and a with slacks (``over_v`` 1e5, ``over_a`` 5000), which ``lp_soft`` and
``autoware_qp`` show for the other forms, so this one keeps them hard, as ``qp`` does.

With ``solver="banded_ipm"`` the same LP is solved in ``[b, a_{N-1}, psi]``
(:func:`formulations.banded_ipm.linf_eliminated`: ``a_0 .. a_{N-2}`` from the dynamics): every
row is within three consecutive ``b`` plus :math:`\psi`, which couples all of them, so the
normal equations are a pentadiagonal matrix bordered by one dense row and column (an
arrowhead), factored in O(N) with :math:`\psi` last. PIQP, the default before it, needs ~N^0.4
interior-point iterations (16 at N = 100, 100 at N = 10 000 on a 30 m road; ~0.08 and 5.4 ms
each, linear in N) and HiGHS's simplex ~N pivots of growing cost.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from problems.model import (ACCELERATION, INITIAL_ACCELERATION, LINF_BOUND, LINF_PSEUDO_JERK, TERMINAL_ACCELERATION,
                            Model, dynamics, initial_speed, speed_ceiling)

from .banded_ipm import BandedIPMProgram, linf_eliminated
from .base import clip_to_bounds, register
from .generic import ModelFormulation
from .program import SolverOutput
from .solvers import SolverSpec

#: The L-infinity pseudo-jerk LP as blocks: unknowns [b, a, psi]; rows: the dynamics (= 0), then
#: pj - psi (<= 0) and pj + psi (>= 0); the rest are bounds.
MODEL = Model(unknowns=("b", "a", "psi"), params=("ds", "w", "w_smooth"), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, LINF_PSEUDO_JERK, LINF_BOUND))


class BorderedProgram:
    """``banded_ipm`` on :func:`~formulations.banded_ipm.linf_eliminated`'s form, called with
    and answering in the model's layout ``[b, a, psi]`` (bounds and rows of
    :meth:`problems.model.Model.numbers`), as every other solver of this formulation is."""

    warm_start = False

    def __init__(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any] | None):
        t = MODEL.transcribe(n)
        self.form = linf_eliminated(t)
        self.program = BandedIPMProgram(self.form.x, self.form.p, self.form.f, self.form.g, spec, "lp",
                                        solver_options, border=True)
        self.spec, self.problem_class, self.limits = spec, "lp", self.program.limits
        self.build_time = self.program.build_time
        self.n_x, self.n_g = t.nx, t.ng

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve with the model's bounds (``x0``, ``warm``: ignored, as by :class:`BandedIPMProgram`)."""
        out = self.program.solve(p, *self.form.bounds(lbx, ubx, lbg, ubg))
        self._p = np.asarray(p, dtype=float)
        out.x = self.form.model_x(out.x, p) if np.all(np.isfinite(out.x)) else np.full(self.n_x, np.nan)
        return out

    def clip(self, x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray:
        """The last point's round-off projected onto the model's bounds as this form has it: ``b``,
        :math:`a_{N-1}` and ``psi`` clipped, :math:`a_0 .. a_{N-2}` again from the clipped ``b``
        (their bounds were rows here, met to the solver's tolerance: clipped apart from ``b`` they
        would break the dynamics, by ~sqrt(1e-9) m/s next to a standstill). :math:`a_0` is the
        given one (its row fixed :math:`b_1`)."""
        n = self.form.n
        x = clip_to_bounds(x, lbx, ubx)
        own = self.form.model_x(np.concatenate([x[:n], x[2 * n - 1:]]), self._p)
        own[n] = x[n]
        return own


@register
class LinfPseudoJerk(ModelFormulation):
    name = "qp_linf"
    description = "L-infinity pseudo-jerk (Autoware's LinfPseudoJerkSmoother): one bound psi on |da/ds|, weighted"
    problem_class = "lp"
    solvers = ("highs", "piqp", "clp", "qpoases", "banded_ipm")
    defaults = {"objective": "sum_b", "w_smooth": 200.0}
    precheck_decides = True  # no jerk row: the braking pre-check (jerk=False) is exact
    model = MODEL
    hard = MODEL.hard  # no jerk row, as the QP

    def _compile(self, n: int, spec: SolverSpec, solver_options: Mapping[str, Any], a_end: str):
        if spec.interface == "native":  # banded_ipm, psi its border column
            return BorderedProgram(n, spec, solver_options)
        return super()._compile(n, spec, solver_options, a_end)
