"""Where the time goes: the parts of the LP's and the NLP's solve on one scenario, each timed alone."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def time_breakdown(runs: int = 30, scenario: str = "normal") -> list[dict[str, Any]]:
    """The parts of the LP's and the NLP's time on ``scenario``, each timed on its own.

    LP (highspy): the two filters, the assembly of the LP's numbers, the HiGHS call from the
    slack basis (with its simplex iterations) and the same call re-solved from its own optimal
    basis (0 iterations: what any HiGHS call costs); their difference over the iterations is
    the cost of one iteration; the same three for ``banded_simplex``. NLP (Ipopt): the LP start,
    the Ipopt call, its iterations and the share of CasADi's function evaluations in it (Ipopt's
    own linear algebra is the rest).
    """
    from formulations import FORMULATIONS, SOLVERS, solve
    from formulations.lp import prefilter
    from problems.scenario import load_scenario

    problem = load_scenario(scenario)
    med = lambda xs: float(np.median(xs) * 1e3)  # noqa: E731
    out: list[dict[str, Any]] = []

    def part(formulation, name, ms, note=""):
        out.append({"formulation": formulation, "part": name, "median_ms": ms, "note": note})

    def simplex(sname, label, start, floor_note):
        """A simplex from its cold basis, the same call from its own optimal basis (0 iterations:
        its fixed cost) and their difference per iteration."""
        lp = FORMULATIONS["lp"]
        program, _ = lp.compiled(problem.n, lp.spec(sname), None)
        _, jf, _ = prefilter(problem)
        pval, lbx, ubx, lbg, ubg = lp.numbers(problem, np.asarray(jf.v_f))
        cold, floor, iters = [], [], []
        for _ in range(runs + 1):
            o = program.solve(pval, lbg, ubg, lbx, ubx)
            cold.append(o.solve_time)
            iters.append(o.iterations)
            floor.append(program.solve(pval, lbg, ubg, lbx, ubx, warm=True).solve_time)
        k = int(np.median(iters))
        part("lp", f"{label}, from {start}", med(cold), f"{k} dual simplex iterations")
        part("lp", f"{label}, from its optimal basis", med(floor), floor_note)
        return k, med(cold), med(floor)

    if SOLVERS["highspy"].available():
        obst, jerk, asm = [], [], []
        for _ in range(runs + 1):
            _, jf, ex = prefilter(problem)
            obst.append(ex["obstacle_filter_time_s"])
            jerk.append(ex["jerk_filter_time_s"])
            t0 = time.perf_counter()
            FORMULATIONS["lp"].numbers(problem, np.asarray(jf.v_f))
            asm.append(time.perf_counter() - t0)
        part("lp", "obstacle filter", med(obst))
        part("lp", "jerk filter", med(jerk))
        part("lp", "assembly (lp.numbers)", med(asm), "bounds and parameters of the LP")
        k, cold, floor = simplex("highspy", "HiGHS", "the slack basis",
                                 "0 iterations: the fixed cost of a HiGHS call (bounds in, factorisation, solution out)")
        if k:
            part("lp", "one simplex iteration", (cold - floor) / k, "(slack basis - optimal basis) / iterations")
    if SOLVERS["banded_simplex"].available():  # the same parts for jerkplan's dual simplex
        k, cold, floor = simplex("banded_simplex", "banded_simplex", "the bounds' basis",
                                 "0 iterations: the fixed cost of a call (bounds in, one factorisation, certificate, "
                                 "solution out)")
        if k:
            part("lp", "one banded_simplex iteration", (cold - floor) / k, "(bounds' basis - optimal basis) / iterations")
    if SOLVERS["ipopt"].available():
        nlp = FORMULATIONS["nlp"]
        program, _ = nlp.compiled(problem.n, nlp.spec("ipopt"), None)
        init, call, iters, evals = [], [], [], []
        for _ in range(max(3, runs // 3)):
            r = solve(problem, "nlp")
            st = program.solver.stats()
            init.append(r.extras.get("init_time_s", 0.0))
            call.append(r.solve_time)
            iters.append(r.iterations or 0)
            evals.append(sum(v for k_, v in st.items() if k_.startswith("t_wall_nlp_")))
        k = int(np.median(iters))
        part("nlp", "LP start (filters + LP)", med(init))
        part("nlp", "Ipopt call", med(call), f"{k} iterations, {med(call) / max(k, 1):.3g} ms each")
        part("nlp", "of which CasADi function evaluations", med(evals),
             "objective, constraints, their derivatives and the Hessian; the rest is Ipopt (MUMPS)")
    return out
