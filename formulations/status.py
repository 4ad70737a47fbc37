"""Map each solver's own status to jerkplan's three: solved, infeasible, failed.

A profile is reported as solved only when the solver itself says so; its own text is kept as
the message so nothing is hidden.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .result import FAILED, INFEASIBLE, SOLVED
from .solvers import SolverSpec

if TYPE_CHECKING:  # (program.py classifies with this module's classify)
    from .program import SolverOutput

# Words in a solver's status text that mean "the problem has no feasible point".
_INFEASIBLE_WORDS = ("infeasible", "infeas")
# ... except these, which are about the dual (i.e. an unbounded primal) or a local stall.
_NOT_PRIMAL_INFEASIBLE = ("dual infeasible", "dual_infeasible", "unbounded", "locally_infeasible_point")


def classify(success: bool, text: str, finite: bool) -> str:
    """jerkplan status from a solver's success flag, status text and finiteness of x."""
    low = text.lower()
    if success and finite:
        return SOLVED
    if any(w in low for w in _INFEASIBLE_WORDS) and not any(w in low for w in _NOT_PRIMAL_INFEASIBLE[:3]):
        return INFEASIBLE
    return FAILED


def conic_status(spec: SolverSpec, out: SolverOutput) -> tuple[str, str]:
    """Status and message of an LP/QP adapter's solve (any :class:`~formulations.program.SolverOutput`):
    its status (:func:`classify`, done by the adapter), and its message after the solver's name,
    with the limit named first where one was hit (then ``failed``, whatever the solver returned)."""
    if out.limit_hit:
        return FAILED, f"{spec.name}: {out.limit_hit} ({out.message})"
    return out.status, f"{spec.name}: {out.message}"


