"""Shared fixtures: built-in scenarios and small hand-made problems."""

import numpy as np
import pytest

from problems import Problem, builtin_scenarios, load_scenario

#: The paper's Section V on-road scenarios (their own grids and limits).
ONROAD = sorted(n for n in builtin_scenarios() if n.startswith("onroad_"))
#: The authors' five public scenarios and the paper's Section IV one (N = 300, ds = 0.1 m).
BUILTINS = sorted(n for n in builtin_scenarios() if n not in ONROAD)


def bits(x) -> np.ndarray:
    """The IEEE bits of ``x`` as float64 (what "bit for bit" compares: signed zeros, NaNs, infinities)."""
    return np.ascontiguousarray(np.asarray(x, dtype=float)).view(np.uint64)


def assert_same_bits(mine, ref, what):
    """Each array of ``mine`` equal to the one of ``ref`` at its place, bit for bit and of the same shape."""
    for k, (m, r) in enumerate(zip(mine, ref)):
        m, r = np.asarray(m, dtype=float), np.asarray(r, dtype=float)
        assert m.shape == r.shape, (what, k)
        assert np.array_equal(bits(m), bits(r)), (what, k, np.flatnonzero(bits(m) != bits(r))[:5])


@pytest.fixture(scope="session")
def scenarios():
    return {name: load_scenario(name) for name in BUILTINS + ONROAD}


def straight_road(v_max=5.0, length=100.0, ds=0.25, v0=0.5, a0=0.0, **kw):
    """A long straight road with a constant limit and no obstacle."""
    n = int(round(length / ds)) + 1
    return Problem.uniform(ds, n, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=v0, a0=a0,
                           name="straight", **kw)


def lp_program(problem, solver):
    """The filtered LP of ``problem`` compiled for ``solver`` and its numbers: ``(program, (p, lbg,
    ubg, lbx, ubx))``, for tests that call a solver adapter directly."""
    from formulations import FORMULATIONS
    from formulations.lp import prefilter

    lp = FORMULATIONS["lp"]
    program, _ = lp.compiled(problem.n, lp.spec(solver), None)
    _, jf, _ = prefilter(problem)
    pval, lbx, ubx, lbg, ubg = lp.numbers(problem, np.asarray(jf.v_f))
    return program, (pval, lbg, ubg, lbx, ubx)
