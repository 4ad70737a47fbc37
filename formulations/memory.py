"""The memory guard: refuse, before building anything, a grid that cannot fit in memory.

A formulation's memory grows with the grid size N: CasADi's symbolic expressions and the
compiled function of one grid size (linear in N), the solver's own matrices (linear for the
sparse and banded solvers; qpOASES keeps dense factors of its working set, so quadratic), and
the Result's profiles. :func:`estimate_bytes` is that model, fitted to peak resident memory
measured on this machine (peak resident memory above the process's start, N = 2000 and 8000,
the fixed-ds scaling problem of ``python -m evaluation.largest_n``, which reports it too) with a
25 % margin; :func:`check_memory` compares it with
:func:`problems.memory.available_bytes` (``MemAvailable``) and raises a
:class:`~problems.errors.JerkplanError` naming N, the estimate and what is available.
"""

from __future__ import annotations

from problems.errors import JerkplanError
from problems.memory import available_bytes, gib

#: Peak bytes per grid point (build + solve) measured at N = 8000 per formulation and solver
#: (N = 2000 for OSQP, which takes minutes at 8000). Grids larger than that spread fixed costs
#: over more points (issue 11's 3-million-point LP peaked at 6.3 GB, 2.1 KB a point), so these
#: overestimate large grids a little.
BYTES_PER_POINT = {
    ("lp", "banded_simplex"): 3.2e3, ("lp", "banded_ipm"): 3.7e3, ("lp", "highspy"): 4.7e3,
    ("lp", "highs"): 5.2e3, ("lp", "piqp"): 4.1e3, ("lp", "clp"): 4.1e3, ("lp", "qpoases"): 4.1e3,
    ("qp", "piqp"): 3.6e3, ("qp", "banded_ipm"): 4.6e3, ("qp", "highs"): 7.6e3, ("qp", "osqp"): 3.5e3,
    ("qp", "qpoases"): 3.6e3, ("lp_soft", "banded_ipm"): 4.5e3, ("nlp", "ipopt"): 12.2e3,
}
#: Pairs not measured: the largest figure of a formulation of their kind. qp_linf and
#: autoware_qp have one or two more columns a point than lp_soft; nlp_time has 3N unknowns and
#: about 6N rows against the nlp's 2N and 2N (taken as 3 x nlp).
FALLBACK_BYTES_PER_POINT = {"lp": 5.2e3, "lp_soft": 7.6e3, "qp": 7.6e3, "qp_linf": 7.6e3, "autoware_qp": 7.6e3,
                            "nlp": 12.2e3, "nlp_time": 36.6e3}
#: qpOASES's dense working-set factors: bytes per N^2 (188 MB at N = 2000, 3.1 GB at 8000).
QPOASES_BYTES_PER_POINT_SQUARED = 48.0
#: The estimate is the measured figure times this (peaks vary with the problem's numbers).
SAFETY = 1.25


def estimate_bytes(n: int, formulation: str, solver: str) -> float:
    """Peak bytes to build and solve a grid of ``n`` points (see the module docstring)."""
    per_point = BYTES_PER_POINT.get((formulation, solver),
                                    FALLBACK_BYTES_PER_POINT.get(formulation, max(FALLBACK_BYTES_PER_POINT.values())))
    need = per_point * n
    if solver == "qpoases":
        need += QPOASES_BYTES_PER_POINT_SQUARED * float(n) ** 2
    return SAFETY * need


def check_memory(problem, formulation, solver: str | None) -> None:
    """Raise :class:`~problems.errors.JerkplanError` if ``problem``'s grid cannot fit for
    ``formulation`` (an instance) and ``solver`` (``None``: its default) on this machine."""
    name = solver if isinstance(solver, str) else formulation.default_solver
    need = estimate_bytes(problem.n, formulation.name, name)
    avail = available_bytes()
    if need > avail:
        raise JerkplanError(
            f"N = {problem.n} points: {formulation.name} with {name} needs about {gib(need)} of memory "
            f"(estimate, see formulations/memory.py); {gib(avail)} is available here: use fewer points"
            + (" or another solver (qpOASES grows with N^2)" if name == "qpoases" else ""))
