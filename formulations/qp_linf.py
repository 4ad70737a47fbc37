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
"""

from __future__ import annotations

from problems.model import (ACCELERATION, INITIAL_ACCELERATION, LINF_BOUND, LINF_PSEUDO_JERK, TERMINAL_ACCELERATION,
                            Model, dynamics, initial_speed, speed_ceiling)

from .base import register
from .generic import ModelFormulation

#: The L-infinity pseudo-jerk LP as blocks: unknowns [b, a, psi]; rows: the dynamics (= 0), then
#: pj - psi (<= 0) and pj + psi (>= 0); the rest are bounds.
MODEL = Model(unknowns=("b", "a", "psi"), params=("ds", "w", "w_smooth"), blocks=(
    dynamics(), speed_ceiling("b"), ACCELERATION, initial_speed("b"), INITIAL_ACCELERATION,
    TERMINAL_ACCELERATION, LINF_PSEUDO_JERK, LINF_BOUND))


@register
class LinfPseudoJerk(ModelFormulation):
    name = "qp_linf"
    description = "L-infinity pseudo-jerk (Autoware's LinfPseudoJerkSmoother): one bound psi on |da/ds|, weighted"
    problem_class = "lp"
    solvers = ("highs", "piqp", "clp", "qpoases")
    defaults = {"objective": "sum_b", "w_smooth": 200.0}
    precheck_decides = True  # no jerk row: the braking pre-check (jerk=False) is exact
    model = MODEL
    hard = MODEL.hard  # no jerk row, as the QP
