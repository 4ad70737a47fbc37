r"""The one program type every LP/QP solver adapter takes, and the one output type it returns.

Every adapter (:mod:`~formulations.conic` for CasADi's ``conic`` plugins,
:mod:`~formulations.highs_direct` for highspy, :mod:`~formulations.banded_simplex`,
:mod:`~formulations.banded_ipm`, :mod:`~formulations.proxsuite_direct` and the HPIPM side of
:mod:`~formulations.stagewise`) is handed the same description of

.. math::

    \min_x f(x; p) \quad\text{s.t.}\quad lbg \le g(x; p) \le ubg,\qquad lbx \le x \le ubx,

as CasADi expressions in the decision variables ``x`` and the parameters ``p``, with ``f`` at
most quadratic and ``g`` linear in ``x``. :func:`extract` turns them, once per grid size, into

.. math::

    f(x; p) = \tfrac12 x^T H(p) x + h(p)^T x + \text{const},\qquad g(x; p) = A(p)\,x + g_0(p),

i.e. :math:`H = \nabla^2_x f`, :math:`h = \nabla_x f|_{x=0}`, :math:`A = \partial g / \partial x`,
:math:`g_0 = g|_{x=0}`: a CasADi function ``p -> (H, h, A, g0)`` whose sparsity patterns depend on
the grid only. What is left to an adapter is its solver's own layout (CSC for highspy and ProxQP,
three coefficients per row for the banded solvers, sparsity patterns for CasADi) and quirks.

Each ``solve`` returns a :class:`SolverOutput`: jerkplan's status word, the solver's own message,
the primal point, the multipliers where the solver gives them, objective, iterations and times.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import casadi as ca
import numpy as np

from .result import FAILED
from .solvers import Limits, SolverSpec
from .status import classify


class Matrices(NamedTuple):
    """The numbers of one parameter vector: ``f = x'Hx/2 + h'x + const``, ``g = A x + g0``.

    ``H`` (``n_x x n_x``) and ``A`` (``n_g x n_x``) keep CasADi's sparsity (their patterns are
    :attr:`ProgramData.H_sparsity`, :attr:`ProgramData.A_sparsity`); ``h`` and ``g0`` are dense.
    """

    H: ca.DM
    h: np.ndarray
    A: ca.DM
    g0: np.ndarray

    @property
    def a_values(self) -> np.ndarray:
        """The nonzeros of ``A`` in CasADi's column-major order (that of ``A_sparsity.get_triplet()``)."""
        return np.asarray(self.A.nonzeros(), dtype=float)

    @property
    def h_values(self) -> np.ndarray:
        """The nonzeros of ``H`` in CasADi's column-major order (both triangles)."""
        return np.asarray(self.H.nonzeros(), dtype=float)


class ProgramData:
    """The LP/QP ``min f(x;p) s.t. lbg <= g(x;p) <= ubg`` as matrices of ``p``, built by :func:`extract`.

    Calling it with parameter values gives their :class:`Matrices`; the last ones are kept, so a
    solve with the same parameters (only the bounds change, as in a receding-horizon loop) does
    not evaluate the function again.

    Attributes
    ----------
    function : casadi.Function
        ``p -> (H, h, A, g0)`` (outputs named so).
    H_sparsity, A_sparsity : casadi.Sparsity
        Their patterns, the same for every ``p``. For an LP ``H`` has no structural nonzero.
    n_x, n_g : int
        Columns (decision variables) and rows.
    linear : bool
        Whether the objective is linear in ``x`` (``H`` structurally zero).
    """

    def __init__(self, function: ca.Function, H_sparsity: ca.Sparsity, A_sparsity: ca.Sparsity, linear: bool,
                 source: tuple[ca.SX, ca.SX, ca.SX, ca.SX] | None = None):
        self.function = function
        self._source = source
        self.H_sparsity, self.A_sparsity = H_sparsity, A_sparsity
        self.n_g, self.n_x = A_sparsity.shape
        self.linear = linear
        self._p: np.ndarray | None = None
        self._matrices: Matrices | None = None

    def __call__(self, p: np.ndarray) -> Matrices:
        """The matrices at parameters ``p`` (re-evaluated only when ``p`` changes)."""
        if self._p is None or not np.array_equal(p, self._p):
            H, h, A, g0 = self.function(p)
            self._matrices = Matrices(H, np.asarray(h, dtype=float).ravel(), A, np.asarray(g0, dtype=float).ravel())
            self._p = np.array(p, dtype=float)
        return self._matrices

    def expressions(self) -> ca.Function:
        """The description it was extracted from, ``(x, p) -> (f, g)``: what the matrices are
        checked against (built on request, not at every compile)."""
        if self._source is None:
            raise ValueError("this ProgramData was not built by extract(): it has no expressions")
        x, p, f, g = self._source
        return ca.Function("program", [x, p], [f, g], ["x", "p"], ["f", "g"])


def extract(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, solver: str, linear: bool = False) -> ProgramData:
    """The matrices of ``f`` and ``g`` (module docstring) as a function of ``p``, derived once.

    Parameters
    ----------
    x, p : casadi.SX
        Decision variables and parameters (column vectors).
    f : casadi.SX
        Objective, at most quadratic in ``x`` (linear if ``linear``).
    g : casadi.SX
        Constraint rows, linear in ``x``.
    solver : str
        The adapter's name, for the error message.
    linear : bool
        Whether the solver takes linear programs only.

    Raises
    ------
    ValueError
        ``f`` or ``g`` not of the form the solver takes (a programming error in the formulation
        that built them, not bad user input).
    """
    zero = ca.DM.zeros(x.shape)
    H, grad = ca.hessian(f, x)
    A = ca.jacobian(g, x)
    if linear and ca.depends_on(grad, x):
        raise ValueError(f"{solver} solves linear programs only: the objective is not linear in x")
    if ca.depends_on(H, x):
        raise ValueError(f"{solver} needs an objective at most quadratic in x")
    if ca.depends_on(A, x):
        raise ValueError(f"{solver} needs constraint rows linear in x")
    function = ca.Function("program_data", [p], [H, ca.substitute(grad, x, zero), A, ca.substitute(g, x, zero)],
                           ["p"], ["H", "h", "A", "g0"])
    return ProgramData(function, H.sparsity(), A.sparsity(), linear=H.nnz() == 0, source=(x, p, f, g))


@dataclass
class SolverOutput:
    """What one adapter call returns, whatever the solver.

    Attributes
    ----------
    status : str
        jerkplan's word for it (:func:`formulations.status.classify`): ``"solved"`` only when the
        solver says so and ``x`` is finite, ``"infeasible"`` when its own words say the problem
        has no feasible point, else ``"failed"`` (always ``"failed"`` when ``limit_hit``).
    message : str
        The solver's own status, in its words (HiGHS's model status, CasADi's ``return_status``,
        the banded solvers' certificate, ...).
    x : ndarray
        The primal point in the caller's layout (NaN where the solver gave none).
    objective : float
        The solver's objective at ``x`` (NaN where it gave none).
    iterations : int or None
        The solver's own iterations (pivots, interior-point or ADMM steps); ``None`` if unknown.
    solve_time : float
        Wall-clock seconds of this call, matrices and solver set-up included.
    build_time : float
        Seconds the program's one-off construction took (extraction and solver set-up): the
        same in every output of one program, not part of ``solve_time``.
    lam_x, lam_g : ndarray or None
        Multipliers of the bounds on ``x`` and of the rows ``g``, in CasADi's sign convention,
        where the solver gives them in the caller's layout; else ``None``.
    success : bool
        The solver's own claim of success (before the finiteness and limit checks of ``status``).
    limit_hit : str
        Which of jerkplan's limits (:class:`~formulations.solvers.Limits`) the call hit, ``""`` if none.
    """

    status: str
    message: str
    x: np.ndarray
    objective: float
    iterations: int | None
    solve_time: float
    build_time: float
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    success: bool = False
    limit_hit: str = ""


def finish(x: np.ndarray, objective: float, success: bool, message: str, iterations: int | None, t0: float,
           limits: Limits, build_time: float, lam_x: np.ndarray | None = None,
           lam_g: np.ndarray | None = None) -> SolverOutput:
    """The :class:`SolverOutput` of a call that started at ``time.perf_counter() == t0``: its
    time measured now, judged against ``limits`` and classified."""
    elapsed = time.perf_counter() - t0
    hit = limits.verdict(success, message, elapsed)
    status = FAILED if hit else classify(success, message, bool(np.all(np.isfinite(x))))
    return SolverOutput(status, message, x, objective, iterations, elapsed, build_time, lam_x, lam_g, success, hit)


def failed(n_x: int, message: str, t0: float, limits: Limits, build_time: float) -> SolverOutput:
    """The output of a call that gave no point (an exception, a refused input): NaN, ``message``."""
    return finish(np.full(n_x, np.nan), float("nan"), False, message, None, t0, limits, build_time)


class Adapter(Protocol):
    """The interface of every LP/QP adapter: built as ``Adapter(x, p, f, g, spec, problem_class,
    solver_options)`` (the stage-wise one from the grid size), solved as below."""

    spec: SolverSpec
    problem_class: str
    limits: Limits
    build_time: float
    n_x: int
    n_g: int
    #: whether ``solve(..., warm=True)`` starts from the last optimal basis (else ``warm`` is ignored)
    warm_start: bool

    def solve(self, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              x0: np.ndarray | None = None, warm: bool = False) -> SolverOutput:
        ...


def first_line(exc: BaseException) -> str:
    """An exception in one line: its last non-empty line (CasADi puts the cause last), or its
    type's name (``MemoryError()`` has no text)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = lines[-1] if lines else ""
    return f"{type(exc).__name__}: {text}" if text and not isinstance(exc, RuntimeError) else (text or type(exc).__name__)
