r"""The one symbolic problem description every formulation is compiled from.

CasADi expressions over an N-point arc-length grid. Decision variables:

* :math:`b \in \mathbb{R}^N`, :math:`b_i = v_i^2` (squared velocity);
* :math:`a \in \mathbb{R}^N`, acceleration;
* :math:`\psi`, a bound on every :math:`|a_{i+1}-a_i|/\Delta s_i` (the L-infinity pseudo-jerk's);
* :math:`\sigma^v, \sigma^a \in \mathbb{R}^N`, :math:`\sigma^j \in \mathbb{R}^{N-1}` (``sv``, ``sa``,
  ``sj``): the slacks of softened speed, acceleration and jerk limits (weights ``w_slack_*``);
* :math:`v \in \mathbb{R}^N`, velocity, :math:`v_i = \sqrt{b_i} \ge 0` (the exact
  formulation's unknown, with :math:`b = v^2` substituted by :meth:`SymbolicGrid.in_velocity`:
  it writes the exact jerk :math:`(a_{i+1}-a_i)\sqrt{b_i}/\Delta s_i` as the smooth bilinear
  term :math:`(a_{i+1}-a_i) v_i / \Delta s_i`, which stays differentiable at :math:`b = 0`,
  where :math:`\sqrt{b}` is not).

Parameters (numbers given at solve time, so that a compiled formulation is reused):

* :math:`\Delta s \in \mathbb{R}^{N-1}`: segment lengths;
* :math:`v_f \in \mathbb{R}^N`: the jerk-filtered velocity, the reference velocity of the
  linearised jerk (``SymbolicGrid.v_f``);
* :math:`w \in \mathbb{R}^N`: weights of the progress objective :math:`-\sum_i w_i b_i`;
* :math:`w_{smooth}`: weight of the pseudo-jerk penalty.

Jerk rows are written multiplied by :math:`\Delta s_i` (bounds :math:`j\,\Delta s_i`) so that no
row divides by a parameter; :meth:`SymbolicGrid.jerk_exact` etc. give the true quantities.
"""

from __future__ import annotations

import casadi as ca


class SymbolicGrid:
    """Symbols and expressions of the velocity-planning problem on ``n`` grid points.

    Parameters
    ----------
    n : int
        Number of grid points (``>= 3``).
    """

    def __init__(self, n: int):
        if n < 3:
            raise ValueError("a grid needs at least 3 points")
        self.n = n
        self.b = ca.SX.sym("b", n)
        self.a = ca.SX.sym("a", n)
        self.v = ca.SX.sym("v", n)
        self.ds = ca.SX.sym("ds", n - 1)
        self.v_f = ca.SX.sym("v_f", n)
        self.w = ca.SX.sym("w", n)
        self.w_smooth = ca.SX.sym("w_smooth")
        self.psi = ca.SX.sym("psi")  # a bound on every |pseudo-jerk| (the L-infinity form's unknown)
        # slacks of the soft limits (speed in b, acceleration, linearised jerk) and their weights
        self.sv, self.sa, self.sj = ca.SX.sym("sv", n), ca.SX.sym("sa", n), ca.SX.sym("sj", n - 1)
        self.w_slack_v, self.w_slack_a, self.w_slack_j = (ca.SX.sym(k) for k in ("wv", "wa", "wj"))

    # ---------------------------------------------------------------- building blocks
    @property
    def da(self) -> ca.SX:
        """Acceleration increments :math:`a_{i+1} - a_i`, shape (N-1,)."""
        return self.a[1:] - self.a[:-1]

    def dynamics(self) -> ca.SX:
        """:math:`b_{i+1} - b_i - 2 a_i \\Delta s_i` (= 0), shape (N-1,): :math:`db/ds = 2a`."""
        return self.b[1:] - self.b[:-1] - 2 * self.a[:-1] * self.ds

    def accel_of_b(self) -> ca.SX:
        r"""Acceleration implied by ``b`` through the dynamics, shape (N,).

        :math:`a_i = (b_{i+1} - b_i) / (2 \Delta s_i)` for :math:`i < N-1` and :math:`a_{N-1} = 0`
        (the plan ends without acceleration): substituting it for ``a`` eliminates the
        dynamics rows and half of the unknowns.
        """
        return ca.vertcat((self.b[1:] - self.b[:-1]) / (2 * self.ds), 0)

    def in_velocity(self, expr: ca.SX) -> ca.SX:
        """``expr`` with :math:`b = v^2` substituted: the same expression over ``v`` and ``a``.

        The exact NLP's unknowns are ``v`` and ``a``; ``b`` is eliminated this way.
        """
        return ca.substitute(expr, self.b, self.v**2)

    def velocity_link(self) -> ca.SX:
        """:math:`v_i^2 - b_i` (= 0), shape (N,)."""
        return self.v**2 - self.b

    def jerk_exact(self) -> ca.SX:
        """Exact jerk :math:`(a_{i+1}-a_i) v_i / \\Delta s_i`, shape (N-1,)."""
        return self.da * self.v[:-1] / self.ds

    def jerk_exact_rows(self) -> ca.SX:
        """Exact jerk times :math:`\\Delta s_i`: bounded by :math:`[j_{\\min}, j_{\\max}] \\Delta s_i`."""
        return self.da * self.v[:-1]

    def pseudo_jerk(self) -> ca.SX:
        """Pseudo-jerk :math:`(a_{i+1}-a_i)/\\Delta s_i = j_i / v_i` (eq. 8), shape (N-1,)."""
        return self.da / self.ds

    def jerk_linearized(self) -> ca.SX:
        """Linearised jerk :math:`(a_{i+1}-a_i) v_{f,i} / \\Delta s_i` (eq. 15), shape (N-1,)."""
        return self.da * self.v_f[:-1] / self.ds

    def jerk_linearized_rows(self) -> ca.SX:
        """Linearised jerk times :math:`\\Delta s_i` (linear in ``a``)."""
        return self.da * self.v_f[:-1]

    def passing_time(self) -> ca.SX:
        """Arrival time at each point, shape (N,): segments take :math:`2\\Delta s/(v_i+v_{i+1})`.

        Exact for constant acceleration over a segment; infinite where both ends are at rest.
        """
        seg = 2 * self.ds / (self.v[:-1] + self.v[1:])
        return ca.vertcat(0, ca.cumsum(seg))

    def progress(self) -> ca.SX:
        """Progress objective :math:`-\\sum_i w_i b_i` (the paper's :math:`-\\sum b` for w = 1)."""
        return -ca.dot(self.w, self.b)

    def smoothness(self) -> ca.SX:
        """Pseudo-jerk penalty :math:`w_{smooth} \\sum_i (a_{i+1}-a_i)^2 / \\Delta s_i`.

        Equals :math:`w_{smooth}\\,\\Delta s \\sum_i (j^{pseudo}_i)^2`, the authors' code's
        :math:`(w_{smooth}/\\Delta s)\\sum (a_{i+1}-a_i)^2` on a uniform grid (a Riemann sum of
        :math:`\\int (da/ds)^2 ds`, so the weight means the same on any grid).
        """
        return self.w_smooth * ca.sum1(self.da**2 / self.ds)
