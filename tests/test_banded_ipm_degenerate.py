"""How often ``banded_ipm`` fails on degenerate grids, and that it never answers wrongly there.

The problems are :func:`tests.test_cross_solver.degenerate_problems`' (segments of 1e-5, 1e-4
and 1e-3 m beside metre-long ones, N = 3 .. 21), drawn in a fixed order (hypothesis,
derandomized). For each one PIQP solves the QP and so does ``banded_ipm``; of the problems PIQP
solves, :func:`measure` counts ``banded_ipm``'s failures and checks each of its ``solved``
answers (already judged by the verdict, ``formulations/verdict.py``) against PIQP's objective
within the cross-solver test's tolerance (:func:`tests.test_cross_solver._objective_tolerance`).

The test runs a few dozen examples; ``python -m tests.test_banded_ipm_degenerate [N]`` runs N
(default 1000) and prints the counts and the failures' messages.
"""

from __future__ import annotations

import collections
import sys
import warnings

import pytest
from hypothesis import HealthCheck, Phase, given, settings

from formulations import SOLVERS, solve
from formulations.result import SOLVED, UNSAFE
from tests.test_cross_solver import MAX_ITER, _objective_tolerance, degenerate_problems

#: Segments shorter than this (m) are the generator's "short" (1-5 mm) and "tiny" (1e-5, 1e-4 m) ones.
SHORT = 0.04


def measure(examples: int, formulation: str = "qp", reference: str = "piqp", verbose: bool = False) -> dict:
    """Solve ``examples`` problems of the degenerate generator with ``reference`` and
    ``banded_ipm``; the counts: ``drawn``, ``ref_solved``, ``ipm_solved`` (of those), ``ipm_failed``,
    ``wrong`` (a list: banded_ipm solved with an objective off PIQP's), ``reasons`` (a Counter of
    the failures' messages, digits stripped) and ``short`` (failures on grids with a segment shorter
    than :data:`SHORT`)."""
    out = {"drawn": 0, "ref_solved": 0, "ipm_solved": 0, "ipm_failed": 0, "wrong": [], "short": 0,
           "reasons": collections.Counter()}

    @settings(max_examples=examples, derandomize=True, database=None, deadline=None,
              phases=(Phase.generate,), suppress_health_check=list(HealthCheck))
    @given(degenerate_problems())
    def run(problem):
        out["drawn"] += 1
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = solve(problem, formulation, solver=reference, max_iter=MAX_ITER)
            if ref.status not in (SOLVED, UNSAFE):
                return
            ipm = solve(problem, formulation, solver="banded_ipm")
        out["ref_solved"] += 1
        if ipm.status in (SOLVED, UNSAFE):
            out["ipm_solved"] += 1
            tol = _objective_tolerance(formulation, problem, min((ref, ipm), key=lambda r: r.objective))
            if abs(ipm.objective - ref.objective) > tol:
                out["wrong"].append((problem, ipm.objective, ref.objective, tol, ipm.message))
            return
        out["ipm_failed"] += 1
        out["short"] += bool(min(problem.ds) < SHORT)
        out["reasons"]["".join(ch if not ch.isdigit() else "#" for ch in ipm.message)[:110]] += 1
        if verbose:
            print(f"N={problem.n} min ds={min(problem.ds):.0e}: {ipm.message}")

    run()
    return out


_INSTALLED = pytest.mark.skipif(not all(SOLVERS[s].available() for s in ("banded_ipm", "piqp", "highs")),
                                reason="banded_ipm, PIQP or HiGHS not installed")


@_INSTALLED
def test_degenerate_lps_fail_rarely():
    """The LP, 250 degenerate problems: every banded_ipm answer agrees with HiGHS, and at most
    8 % of those HiGHS solves are failures. Measured: 2 of 107 (13 of 107, 12 %, before hard
    rows were held to their rounding only: row_rounding in banded_ipm.c); on 1000 draws
    (``__main__``, which reach the harder problems hypothesis draws later) 31 of 357 (8.7 %),
    104 of 357 before, all on grids with a segment < 4 cm."""
    r = measure(250, "lp", "highs")
    assert r["ref_solved"] >= 50, r
    assert not r["wrong"], r["wrong"]
    assert r["ipm_failed"] <= 0.08 * r["ref_solved"], r


@_INSTALLED
@pytest.mark.parametrize("formulation, reference", [("qp", "piqp"), ("lp_soft", "highs")])
def test_degenerate_qps_and_soft_lps_are_never_solved_wrongly(formulation, reference):
    """The QP and the soft LP, 60 degenerate problems each: failures are allowed (the QP's
    Hessian in b, ~w / ds^3, loses to rounding what the objective is made of on sub-millimetre
    segments: README "Native code"), a wrong answer is not; and on grids whose segments are all
    >= 4 cm nothing fails (measured on 1000: the QP fails 208 of the 439 PIQP solves, the soft
    LP 127 of the 823 HiGHS solves, all on grids with a segment < 4 cm)."""
    r = measure(60, formulation, reference)
    assert r["ref_solved"] >= 10, r
    assert not r["wrong"], r["wrong"]
    assert r["ipm_failed"] == r["short"], r


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    form = sys.argv[2] if len(sys.argv) > 2 else "qp"
    ref = sys.argv[3] if len(sys.argv) > 3 else ("piqp" if form == "qp" else "highs")
    res = measure(n, form, ref, verbose="-v" in sys.argv)
    print(f"{form}: drawn {res['drawn']}, {ref} solved {res['ref_solved']}, banded_ipm solved {res['ipm_solved']}, "
          f"failed {res['ipm_failed']} ({res['short']} with a segment < {SHORT:g} m), wrong {len(res['wrong'])}")
    for why, k in res["reasons"].most_common():
        print(f"  {k:4d}  {why}")
    for w in res["wrong"]:
        print("WRONG", w[1:], list(w[0].ds))
