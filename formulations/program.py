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
the primal point, the multipliers where the solver gives them, objective, iterations and times
(Ipopt's call in :mod:`formulations.nlp` and the paper's baselines return it too).

:func:`certify` decides the feasibility of the same rows with a proof checked here, whichever
solver said what: a HiGHS dual ray verified by :func:`farkas_gap` beyond the solvers' tolerance
and the rounding, or a point verified by :func:`max_violation` (what
:meth:`formulations.base.Formulation._confirm_infeasible` asks before it believes an ``infeasible``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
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
    extras : dict
        What a solver reports beyond these (Gurobi's own ``Runtime``, NLOPT's result code and
        evaluations, the filters' time of a baseline that runs them); empty for most.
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
    extras: dict = field(default_factory=dict)


def finish(x: np.ndarray, objective: float, success: bool, message: str, iterations: int | None, t0: float,
           limits: Limits, build_time: float, lam_x: np.ndarray | None = None,
           lam_g: np.ndarray | None = None, extras: dict | None = None) -> SolverOutput:
    """The :class:`SolverOutput` of a call that started at ``time.perf_counter() == t0``: its
    time measured now, judged against ``limits`` and classified."""
    elapsed = time.perf_counter() - t0
    hit = limits.verdict(success, message, elapsed)
    status = FAILED if hit else classify(success, message, bool(np.all(np.isfinite(x))))
    return SolverOutput(status, message, x, objective, iterations, elapsed, build_time, lam_x, lam_g, success, hit,
                        dict(extras or {}))


def failed(n_x: int, message: str, t0: float, limits: Limits, build_time: float,
           extras: dict | None = None) -> SolverOutput:
    """The output of a call that gave no point (an exception, a refused input): NaN, ``message``."""
    return finish(np.full(n_x, np.nan), float("nan"), False, message, None, t0, limits, build_time, extras=extras)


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


# ---------------------------------------------------------------------------- infeasibility certificates
#: The feasibility tolerance a certificate must beat, per row and per bound (the solvers' own,
#: :mod:`formulations.solvers`: HiGHS and the banded solvers meet rows to 1e-9). A ray proves
#: that no point meets every row and bound within it; a point refutes an ``infeasible`` only if
#: it meets every row and bound within it.
CERTIFICATE_TOL = 1e-9


@dataclass(frozen=True)
class Certificate:
    """The outcome of :func:`certify`: a verified Farkas ray, a verified point, or neither.

    Attributes
    ----------
    verdict : {"infeasible", "feasible", ""}
        ``"infeasible"``: a row combination ``y`` whose range over the rows misses its range over
        the box by ``gap > margin``; ``"feasible"``: a point within :data:`CERTIFICATE_TOL` of
        every row and bound (its largest violation is ``gap``); ``""``: no proof either way.
    text : str
        One line saying which (for the result's message).
    gap, margin : float
        The contradiction (or the violation) and what it had to beat.
    """

    verdict: str
    text: str
    gap: float = float("nan")
    margin: float = float("nan")


def farkas_gap(A: ca.DM, lba: np.ndarray, uba: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
               y: np.ndarray, tol: float = CERTIFICATE_TOL) -> tuple[float, float]:
    r"""How far the row combination ``y`` proves ``lba <= A x <= uba, lbx <= x <= ubx`` empty.

    For every ``x`` of the box, :math:`y^T A x = c^T x` with :math:`c = A^T y`, so it lies in
    :math:`X = [\sum_j \min(c_j l_j, c_j u_j), \sum_j \max(\cdot)]`; for every ``x`` meeting the rows
    it lies in :math:`R = [\sum_i \min(y_i\,lba_i, y_i\,uba_i), \sum_i \max(\cdot)]`. A feasible
    point needs :math:`X \cap R \ne \emptyset`: the gap :math:`\max(R_{lo} - X_{hi}, X_{lo} - R_{hi})`
    is the contradiction (``-inf`` where a nonzero coefficient meets an infinite bound). A point
    within :math:`\delta` of every row and bound moves the two ranges by at most
    :math:`\delta(\|y\|_1 + \|c\|_1)`; floating-point sums of ``k`` terms err by at most
    :math:`\gamma_k = k\epsilon/(1 - k\epsilon)` times the sum of their magnitudes (``c`` itself
    by :math:`\gamma_k |A|^T|y|`, charged at the box's largest ``|x|``). The margin is both: a gap
    beyond it proves that no point meets the constraints within ``tol``, whatever the rounding.

    Returns ``(gap, margin)``; ``gap > margin`` is the proof.
    """
    y = np.asarray(y, dtype=float)
    rows, cols = (np.asarray(v, dtype=np.int64) for v in A.sparsity().get_triplet())
    vals = np.asarray(A.nonzeros(), dtype=float)
    n_x = A.size2()
    c = np.zeros(n_x)
    np.add.at(c, cols, vals * y[rows])
    c_abs = np.zeros(n_x)
    np.add.at(c_abs, cols, np.abs(vals * y[rows]))

    def interval(coef, lo, hi):
        with np.errstate(invalid="ignore"):
            tl, th = coef * lo, coef * hi
        tl[coef == 0.0] = th[coef == 0.0] = 0.0  # 0 * inf: the bound plays no part
        low, high = np.minimum(tl, th), np.maximum(tl, th)  # low in [-inf, .), high in (., inf]
        terms = np.abs(np.concatenate([low, high]))
        return float(np.sum(low)), float(np.sum(high)), float(np.sum(terms[np.isfinite(terms)]))

    r_lo, r_hi, r_mag = interval(y, np.asarray(lba, float), np.asarray(uba, float))
    x_lo, x_hi, x_mag = interval(c, np.asarray(lbx, float), np.asarray(ubx, float))
    gap = max(r_lo - x_hi, x_lo - r_hi)  # -inf where an infinite bound meets a nonzero coefficient
    unbounded = ~(np.isfinite(lbx) & np.isfinite(ubx))
    k = max(A.size1(), n_x) + 2
    eps = np.finfo(float).eps
    gamma = k * eps / (1.0 - k * eps)
    if np.any(unbounded & (c_abs > 0.0) & (np.abs(c) <= gamma * c_abs)):
        gap = -np.inf  # a coefficient of an unbounded column that rounding may have cancelled: no proof
    x_big = np.maximum(np.abs(np.where(np.isfinite(lbx), lbx, 0.0)), np.abs(np.where(np.isfinite(ubx), ubx, 0.0)))
    margin = tol * float(np.sum(np.abs(y)) + np.sum(np.abs(c))) + gamma * (r_mag + x_mag + float(c_abs @ x_big))
    return float(gap), float(margin)


def max_violation(A: ca.DM, g0: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray,
                  ubx: np.ndarray, x: np.ndarray) -> float:
    """The largest amount by which ``x`` leaves a row ``lbg <= A x + g0 <= ubg`` or a bound
    (absolute; ``inf`` for a non-finite ``x``)."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        return float("inf")
    g = np.asarray(A @ ca.DM(x), dtype=float).ravel() + g0
    parts = [lbg - g, g - ubg, lbx - x, x - ubx]
    return float(max(0.0, *(float(np.max(v, initial=0.0)) for v in parts)))


def certify(data: ProgramData, p: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, lbx: np.ndarray,
            ubx: np.ndarray, tol: float = CERTIFICATE_TOL) -> Certificate:
    """Decide the feasibility of the rows and bounds of ``data`` at ``p``, with a proof checked here.

    The feasibility problem (the rows and bounds, zero cost) goes to HiGHS's dual simplex
    (highspy, presolve off so that an infeasible model comes with a dual ray). Its answer is not
    taken on its word: a dual ray is a proof only if :func:`farkas_gap` finds the contradiction
    beyond round-off and ``tol``; a point only if it meets every row and bound within ``tol``
    (:func:`max_violation`). Anything else (highspy missing, a ray too weak, a point off by more)
    is no proof (verdict ``""``).
    """
    try:
        import highspy
    except ImportError:
        return Certificate("", "highspy is not installed: no certificate")
    from .solvers import quiet_output

    mats = data(p)
    A, g0 = mats.A, mats.g0
    lba, uba = np.asarray(lbg, float) - g0, np.asarray(ubg, float) - g0
    with quiet_output():
        h = highspy.Highs()
    inf = h.getInfinity()
    for key, value in (("output_flag", False), ("presolve", "off"), ("solver", "simplex"),
                       ("primal_feasibility_tolerance", tol), ("dual_feasibility_tolerance", tol)):
        h.setOptionValue(key, value)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = data.n_x, data.n_g
    lp.col_cost_ = np.zeros(data.n_x)
    lp.col_lower_ = np.where(np.isfinite(lbx), lbx, -inf)
    lp.col_upper_ = np.where(np.isfinite(ubx), ubx, inf)
    lp.row_lower_ = np.where(np.isfinite(lba), lba, -inf)
    lp.row_upper_ = np.where(np.isfinite(uba), uba, inf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.asarray(data.A_sparsity.colind(), dtype=np.int32)
    lp.a_matrix_.index_ = np.asarray(data.A_sparsity.row(), dtype=np.int32)
    lp.a_matrix_.value_ = mats.a_values
    try:
        h.passModel(lp)
        h.run()
        status = h.getModelStatus()
        if status == highspy.HighsModelStatus.kInfeasible:
            _, has_ray, ray = h.getDualRay()
            if not has_ray:
                return Certificate("", "HiGHS says infeasible but gives no dual ray: no certificate")
            y = np.asarray(ray, dtype=float)
            gap, margin = farkas_gap(A, lba, uba, lbx, ubx, y, tol)
            if not gap > margin:  # HiGHS's ray carries round-off nonzeros on unbounded rows: drop them
                y = np.where(np.abs(y) > 1e-12 * np.max(np.abs(y), initial=0.0), y, 0.0)
                gap, margin = farkas_gap(A, lba, uba, lbx, ubx, y, tol)
            if gap > margin:
                return Certificate("infeasible", f"HiGHS's dual ray, checked: y'Ax misses its bounds by {gap:.3g} "
                                                 f"> {margin:.3g} (tolerance {tol:g} and round-off)", gap, margin)
            return Certificate("", f"HiGHS's dual ray misses by {gap:.3g}, within {margin:.3g} "
                                   f"(tolerance and round-off): no certificate", gap, margin)
        if status == highspy.HighsModelStatus.kOptimal:
            x = np.asarray(h.getSolution().col_value, dtype=float)
            worst = max_violation(A, g0, np.asarray(lbg, float), np.asarray(ubg, float), lbx, ubx, x)
            if worst <= tol:
                return Certificate("feasible", f"HiGHS finds a point within {worst:.1e} of every row and bound "
                                               f"(checked)", worst, tol)
            return Certificate("", f"HiGHS's point leaves a row by {worst:.3g} > {tol:g}: no proof", worst, tol)
        return Certificate("", f"HiGHS on the feasibility problem: {h.modelStatusToString(status)}")
    except Exception as exc:  # a C++ exception through pybind11: no proof, not a traceback
        return Certificate("", f"HiGHS on the feasibility problem: {first_line(exc)}")
