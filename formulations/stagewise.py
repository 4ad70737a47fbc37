r"""The LP and the QP posed stage by stage, for the optimal-control QP solvers HPIPM and FATROP.

HPIPM (CasADi's ``conic`` plugin) and FATROP (CasADi's ``nlpsol`` plugin: its ``conic`` twin
fails here in its restoration phase, an assertion in CasADi 3.8's interface) exploit the structure of an
optimal control problem: unknowns ordered ``[x_0, u_0, x_1, u_1, ..., x_{K}]`` and rows ordered
``[gap_0, gap_1, ...]`` with ``gap_k = A_k x_k + B_k u_k - x_{k+1}``. Their Riccati recursion
then costs O(K) per iteration. Handed the LP's ``[b]`` or the QP's ``[b; a]`` form (unknowns
stacked, not interleaved), HPIPM refuses it at construction and FATROP's structure detection
fails, so they get this form instead, which has the same feasible set and objective:

.. math::

    x_k = (b_k, a_k),\quad u_k = \frac{a_{k+1} - a_k}{\Delta s_k}\ \text{(the pseudo-jerk)},\quad
    b_{k+1} = b_k + 2 \Delta s_k a_k,\quad a_{k+1} = a_k + \Delta s_k u_k,

``k = 0 .. N-2`` (``K = N - 1`` stages, ``nx = 2``, ``nu = 1``, no other rows: every limit is a
bound). The objective is ``-sum w_i b_i`` (LP) plus ``w_smooth sum ds_k u_k^2`` (the QP's
``w_smooth sum (a_{k+1}-a_k)^2 / ds_k``).

:class:`StagewiseProgram` takes the bounds in the layout of the formulation that calls it
(the LP: ``x = b`` with rows ``[a_0 .. a_{N-2}, pseudo-jerk_0 .. pseudo-jerk_{N-2}]``, ``a_{N-1} = 0``;
the QP: ``x = [b, a]`` with the dynamics rows) and returns ``x`` in that layout, so that the
LP and the QP use it as they use :class:`~formulations.conic.ConicProgram`.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from .conic import iterations_of
from .program import SolverOutput, extract, failed, finish, first_line
from .solvers import SolverSpec, quiet_output, split_limits

#: CasADi plugins that need the stage-wise form
STAGEWISE_PLUGINS = ("hpipm", "fatrop")


class StagewiseProgram:
    """The LP (``problem_class="lp"``) or the QP (``"qp"``) on ``n`` points as a ``K = n - 1`` stage OCP.

    Parameters
    ----------
    n : int
        Grid points.
    spec : SolverSpec
        A solver in :data:`STAGEWISE_PLUGINS`.
    problem_class : {"lp", "qp"}
    options : mapping, optional
        Extra CasADi options for the solver.

    Notes
    -----
    Unknowns ``z`` (length ``3n - 1``): ``z[3k] = b_k``, ``z[3k+1] = a_k``, ``z[3k+2] = u_k``
    (``k < n - 1``). The parameters are the formulation's own (``[ds, w]`` for the LP,
    ``[ds, w, w_smooth]`` for the QP). A ``conic`` plugin (HPIPM) gets the matrices, evaluated
    once per parameter vector; an ``nlpsol`` plugin (FATROP) the expressions, with ``p`` as its
    parameter and its structure detected from them (``structure_detection="auto"``).

    ``x`` comes back in the caller's layout; the multipliers are those of the stage-wise form,
    whose rows are the gaps, not the caller's rows: not returned (``lam_x``, ``lam_g`` are ``None``).
    """

    warm_start = False

    def __init__(self, n: int, spec: SolverSpec, problem_class: str, options: Mapping[str, Any] | None = None):
        if problem_class not in ("lp", "qp"):
            raise ValueError("StagewiseProgram poses the LP or the QP")
        t0 = time.perf_counter()
        self.n, self.spec, self.problem_class = n, spec, problem_class
        K = n - 1
        z = ca.SX.sym("z", 3 * n - 1)
        b, a, u = z[0::3], z[1::3], z[2::3]
        ds, w = ca.SX.sym("ds", K), ca.SX.sym("w", n)
        p = [ds, w]
        f = -ca.dot(w, b)
        if problem_class == "qp":
            ws = ca.SX.sym("w_smooth")
            p.append(ws)
            f += ws * ca.sum1(ds * u**2)
        # gap_k = A_k x_k + B_k u_k - x_{k+1}, stage after stage (the order HPIPM/FATROP read);
        # FATROP's structure detection wants the opposite sign (+x_{k+1}: it raises otherwise)
        self.nlp = spec.interface == "nlpsol"
        sign = -1.0 if self.nlp else 1.0
        gaps = [sign * ca.vertcat(b[k] + 2 * ds[k] * a[k] - b[k + 1], a[k] + ds[k] * u[k] - a[k + 1])
                for k in range(K)]
        g = ca.vertcat(*gaps)
        p = ca.vertcat(*p)
        opts = spec.build_options(problem_class, options)
        self.limits = split_limits(options)[1]  # time_limit: neither solver has one, judged after the call
        if self.nlp:  # every row is a gap (an equality): FATROP needs to know which rows are
            opts.setdefault("equality", [True] * (2 * K))
            opts.setdefault("structure_detection", "auto")
            with quiet_output(spec.noisy):
                self.solver = ca.nlpsol("solver", spec.plugin, {"x": z, "p": p, "f": f, "g": g}, opts)
        else:
            # the gaps have no constant term (g0 = 0): their bounds are zero as they are
            self.data = extract(z, p, f, g, spec.name)
            # HPIPM's stage dimensions (nu and ng of length K + 1: the last stage has no control)
            for key, val in {"N": K, "nx": [2] * n, "nu": [1] * K + [0], "ng": [0] * n}.items():
                opts.setdefault(key, val)
            with quiet_output(spec.noisy):
                self.solver = ca.conic("solver", spec.plugin,
                                       {"h": self.data.H_sparsity, "a": self.data.A_sparsity}, opts)
        if problem_class == "lp":  # where the LP's rows a_k and u_k are, from its blocks (not assumed)
            from problems.model import ACCELERATION, LINEARISED_JERK

            from .lp import MODEL as LP_MODEL

            t = LP_MODEL.transcribe(n)
            self._a_rows, self._u_rows = t.rows_of(ACCELERATION.name), t.rows_of(LINEARISED_JERK.name)
            if self._a_rows.size != K or self._u_rows.size != K or t.g.shape[0] != 2 * K:
                raise ValueError("the stage-wise LP needs the LP's rows to be a_0 .. a_{N-2} and its N-1 jerk rows")
        self.n_g = 2 * K  # (rows of the stage-wise form)
        self.n_x = n if problem_class == "lp" else 2 * n  # (columns of the caller's layout)
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------------ layouts
    def _bounds(self, lbg, ubg, lbx, ubx):
        """The formulation's bounds -> bounds on ``z``."""
        n = self.n
        lbz, ubz = np.full(3 * n - 1, -np.inf), np.full(3 * n - 1, np.inf)
        if self.problem_class == "lp":  # x = b; rows: the acceleration a_0..a_{N-2}, the pseudo-jerk rows
            lbz[0::3], ubz[0::3] = lbx, ubx
            lbz[1:3 * n - 3:3], ubz[1:3 * n - 3:3] = lbg[self._a_rows], ubg[self._a_rows]
            lbz[3 * n - 2] = ubz[3 * n - 2] = 0.0  # a_{N-1} = 0, as accel_of_b's last row
            lbz[2::3], ubz[2::3] = lbg[self._u_rows], ubg[self._u_rows]
        else:  # x = [b, a]; the rows are the dynamics (equalities, in the gaps here)
            lbz[0::3], ubz[0::3] = lbx[:n], ubx[:n]
            lbz[1::3], ubz[1::3] = lbx[n:], ubx[n:]
        return lbz, ubz

    def _x_of_z(self, z: np.ndarray) -> np.ndarray:
        return z[0::3] if self.problem_class == "lp" else np.concatenate([z[0::3], z[1::3]])

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve with the formulation's parameters and bounds (its own layout; ``x0``, ``warm``:
        ignored); never raises on solver failure."""
        t0 = time.perf_counter()
        lbz, ubz = self._bounds(np.asarray(lbg, float), np.asarray(ubg, float), np.asarray(lbx, float),
                                np.asarray(ubx, float))
        zeros = np.zeros(self.n_g)
        if self.nlp:
            args = dict(p=p, lbg=zeros, ubg=zeros, lbx=lbz, ubx=ubz)
        else:
            H, h, A, _ = self.data(p)
            args = dict(h=H, g=h, a=A, lba=zeros, uba=zeros, lbx=lbz, ubx=ubz)
        try:
            with quiet_output(self.spec.noisy):
                out = self.solver(**args)
            stats = self.solver.stats()
            success = bool(stats.get("success", False))
            status = _status_text(self.spec.name, stats)
        except RuntimeError as exc:
            return failed(self.n_x, f"solver error: {first_line(exc)}", t0, self.limits, self.build_time)
        z = np.asarray(out["x"]).ravel()
        return finish(self._x_of_z(z), float(out["f" if self.nlp else "cost"]), success, status, iterations_of(stats),
                      t0, self.limits, self.build_time)


#: HPIPM's return codes (hpipm_common.h) and FATROP's return flags, as words: CasADi gives numbers.
_CODES = {"hpipm": {0: "success", 1: "maximum number of iterations reached", 2: "minimum step length reached",
                    3: "NaN in the solution", 4: "inconsistent equality constraints"},
          "fatrop": {0: "success", 1: "maximum number of iterations reached"}}


def _status_text(name: str, stats: Mapping[str, Any]) -> str:
    """The solver's return status in words (``"<code>: <meaning>"`` where the code is known)."""
    code = (stats.get("fatrop") or {}).get("return_flag") if name == "fatrop" else stats.get("return_status")
    words = _CODES.get(name, {}).get(code) if isinstance(code, int) else None
    return f"{code}: {words}" if words else str(code if code is not None else "unknown")
