"""ProxQP (the ``proxsuite`` package, its sparse backend) on the LP and the QP, as a solver peer.

The matrices come from :func:`formulations.program.extract`, as for every adapter; the rows and the variable bounds go to ProxQP as one block of
inequalities ``l <= [A; I] x <= u`` (its sparse API has no separate box). Every solve sets the
problem up anew (``init``, no initial guess), so that the same input gives the same answer and
the time is that of a cold solve, like the CasADi plugins'.

ProxQP's infeasibility test (``eps_primal_inf``, default 1e-4) calls the feasible LP of
``normal`` primal infeasible (at N = 300, after 75 iterations); at 1e-12 it solves the LPs of the
built-ins in 140-270 iterations. The adapter sets 1e-12: an infeasible problem then ends at the iteration limit
(``failed``) rather than being called infeasible, which a fallback solver then decides.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import casadi as ca
import numpy as np

from .program import SolverOutput, extract, failed, finish
from .solvers import SolverSpec


class ProxsuiteProgram:
    """An LP/QP ``min f(x;p) s.t. lbg <= g(x;p) <= ubg, lbx <= x <= ubx`` solved by ProxQP.

    Parameters are those of :class:`~formulations.conic.ConicProgram`; ``options`` (over
    ``spec.options``) are ProxQP settings by name (``eps_abs``, ``max_iter``, ...). The
    multipliers of the block ``[A; I]`` come back split into ``lam_g`` and ``lam_x``.
    """

    warm_start = False

    def __init__(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, spec: SolverSpec, problem_class: str,
                 options: Mapping[str, Any] | None = None):
        import proxsuite  # noqa: F401  (fails here, not at the first solve, when missing)

        t0 = time.perf_counter()
        self.data = extract(x, p, f, g, "proxqp")
        self.n_x, self.n_g = self.data.n_x, self.data.n_g
        self.spec, self.problem_class = spec, problem_class
        mapped, self.limits = spec.native_options(problem_class, options)
        self.settings = {**dict(spec.options), **mapped}
        self._last_p: np.ndarray | None = None
        self._mats: tuple | None = None
        self.build_time = time.perf_counter() - t0

    def _matrices(self, p: np.ndarray):
        import scipy.sparse as sp

        if self._last_p is None or not np.array_equal(p, self._last_p):
            H, h, A, g0 = self.data(p)
            C = sp.vstack([_csc(A), sp.identity(self.n_x, format="csc")], format="csc")
            self._mats = (_csc(H), h, C, g0)
            self._last_p = np.array(p, dtype=float)
        return self._mats

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        """Solve for parameter values ``p`` and bounds (``x0``, ``warm``: ignored, every solve is
        set up anew); never raises on solver failure."""
        import proxsuite

        t0 = time.perf_counter()
        H, h, C, g0 = self._matrices(p)
        lo = np.concatenate([lbg - g0, lbx])
        hi = np.concatenate([ubg - g0, ubx])
        big = 1e20  # ProxQP takes infinite bounds as large numbers
        lo, hi = np.clip(lo, -big, big), np.clip(hi, -big, big)
        try:
            qp = proxsuite.proxqp.sparse.QP(self.n_x, 0, C.shape[0])
            qp.settings.verbose = False
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            for key, val in self.settings.items():
                setattr(qp.settings, key, val)
            qp.init(H, h, None, None, C, lo, hi)
            qp.solve()
            info = qp.results.info
            status = str(info.status).rsplit(".", 1)[-1]
            success = status == "PROXQP_SOLVED"
            x = np.array(qp.results.x, dtype=float)
            z = np.array(qp.results.z, dtype=float)
        except (RuntimeError, ValueError) as exc:
            return failed(self.n_x, f"solver error: {exc}".splitlines()[0], t0, self.limits, self.build_time)
        return finish(x, float(info.objValue), success, status, int(info.iter), t0, self.limits, self.build_time,
                      lam_x=z[self.n_g:], lam_g=z[:self.n_g])


def _csc(m: ca.DM):
    import scipy.sparse as sp

    m = ca.DM(m)
    sp_ = m.sparsity()
    return sp.csc_matrix((np.array(m.nonzeros()), sp_.row(), sp_.colind()), shape=m.shape)
