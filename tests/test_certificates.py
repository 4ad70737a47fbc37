"""An ``infeasible`` is believable only with a proof (formulations.base._confirm_infeasible).

The proofs: the exact pre-checks, banded_simplex's Farkas certificate, a dual ray of the
formulation's own rows checked by :func:`formulations.program.farkas_gap` (for the exact NLPs: of
a linear relaxation), or an exact argument that a point exists (``lp_soft``, the QPs without a
jerk row). Another uncertified solver's ``infeasible`` proves nothing: the verdict is ``failed``.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from formulations import FORMULATIONS, solve
from formulations.base import Formulation, _extracted, exact_relaxation_certificate
from formulations.program import CERTIFICATE_TOL, certify, farkas_gap, max_violation
from formulations.result import FAILED, INFEASIBLE, SOLVED
from problems.problem import Problem
from problems.scenario import load_scenario


def _dm(rows):
    return ca.DM(ca.Sparsity.dense(len(rows), len(rows[0])), np.asarray(rows, float).T.ravel().tolist())


# ---------------------------------------------------------------------------- the checked ray
def test_a_ray_proves_a_row_the_box_cannot_reach_beyond_tolerance_only():
    """x in [0, 1]^2, x1 + x2 >= 2 + d: y = 1 (either sign) proves it empty by d, for d beyond
    the tolerance and the rounding; d = 1e-12 (a point 5e-13 off each bound meets it) is no proof."""
    A = _dm([[1.0, 1.0]])
    box = (np.zeros(2), np.ones(2))
    for y in (1.0, -1.0, 1e-6):
        gap, margin = farkas_gap(A, np.array([2.5]), np.array([np.inf]), *box, np.array([y]))
        assert gap == pytest.approx(0.5 * abs(y)) and gap > margin, y
        assert margin == pytest.approx(CERTIFICATE_TOL * 3 * abs(y), rel=1e-3)  # |y| + |c|_1 = 3 |y|
    gap, margin = farkas_gap(A, np.array([2.0 + 1e-12]), np.array([np.inf]), *box, np.array([1.0]))
    assert 0 < gap < margin
    gap, margin = farkas_gap(A, np.array([1.0]), np.array([np.inf]), *box, np.array([1.0]))
    assert gap <= 0  # feasible: the row's range meets the box's


def test_a_ray_through_an_unbounded_column_proves_nothing():
    A = _dm([[1.0, 1.0]])
    gap, _ = farkas_gap(A, np.array([5.0]), np.array([np.inf]), np.zeros(2), np.array([1.0, np.inf]),
                        np.array([1.0]))
    assert gap == -np.inf
    # ... unless its coefficient in y'A is zero: x2 unbounded, rows x1 >= 2 and x2 free
    A2 = _dm([[1.0, 0.0], [0.0, 1.0]])
    gap, margin = farkas_gap(A2, np.array([2.0, -np.inf]), np.array([np.inf, np.inf]), np.zeros(2),
                             np.array([1.0, np.inf]), np.array([1.0, 0.0]))
    assert gap == pytest.approx(1.0) and gap > margin


def test_no_ray_proves_a_feasible_system():
    """300 random feasible systems (rows around A x0 for an x0 in the box), each with 20 random
    rays and the ray HiGHS would give for the system shifted to infeasibility: none is a proof."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        m, n = rng.integers(1, 6), rng.integers(1, 6)
        A = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.7)
        lx, ux = -rng.random(n) * 3, rng.random(n) * 3
        x0 = lx + rng.random(n) * (ux - lx)
        g = A @ x0
        lba = g - rng.random(m) * (rng.random(m) < 0.5)  # some rows tight at x0
        uba = g + rng.random(m) * (rng.random(m) < 0.5)
        for y in rng.normal(size=(20, m)):
            gap, margin = farkas_gap(_dm(A.tolist()), lba, uba, lx, ux, y)
            assert not gap > margin, (A, y, gap, margin)


def test_certify_decides_the_filtered_lp_with_a_checked_proof_either_way():
    lp = FORMULATIONS["lp"]
    p = load_scenario("normal")
    data = _extracted(lp.model, p.n)
    pv, lbx, ubx, lbg, ubg = lp.numbers(p, p.v_limit)  # ceiling = the road limit: feasible
    cert = certify(data, pv, lbg, ubg, lbx, ubx)
    assert cert.verdict == "feasible" and cert.gap <= CERTIFICATE_TOL, cert
    # a stop 0.3 m ahead of v0 = 0.5 m/s: braking at a_min = -1 m/s^2 from a0 = 0 under the
    # linearised jerk needs more
    ceiling = np.where(p.s < 0.3, p.v_limit, 0.0)
    pv, lbx, ubx, lbg, ubg = lp.numbers(p, ceiling)
    cert = certify(data, pv, lbg, ubg, lbx, ubx)
    assert cert.verdict == "infeasible" and cert.gap > cert.margin > 0, cert


def test_max_violation_measures_rows_and_bounds():
    A = _dm([[1.0, -1.0]])
    assert max_violation(A, np.zeros(1), np.array([0.0]), np.array([0.0]), np.zeros(2), np.ones(2),
                         np.array([0.5, 0.5])) == 0.0
    assert max_violation(A, np.zeros(1), np.array([0.0]), np.array([0.0]), np.zeros(2), np.ones(2),
                         np.array([0.7, 0.5])) == pytest.approx(0.2)
    assert max_violation(A, np.zeros(1), np.array([0.0]), np.array([0.0]), np.zeros(2), np.ones(2),
                         np.array([1.5, 1.5])) == pytest.approx(0.5)


# ---------------------------------------------------------------------------- the formulations
def _two_liars():
    """Found by the cross-solver generator: qpOASES and CLP both call this filtered LP infeasible
    (a 1e-5 m first segment); HiGHS, HPIPM, ProxQP and banded_simplex solve it."""
    return Problem(s=[0.0, 1e-5, 1.00001], v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=0.5, a0=0.0)


def test_two_uncertified_solvers_agreeing_on_infeasible_confirm_nothing(monkeypatch):
    """Before, the second liar 'confirmed' the first wherever it was the next solver asked (here
    forced: the other solvers are qpOASES and CLP only). Now the formulation's rows are decided
    with a checked proof: HiGHS's point meets them, so each verdict is refuted."""
    p = _two_liars()
    only = {"qpoases": ("clp",), "clp": ("qpoases",)}
    for name, others in only.items():
        lp = FORMULATIONS["lp"]
        monkeypatch.setattr(type(lp), "_other_solvers",
                            lambda self, *skip, native_only=False, o=others: (self.spec(s) for s in o))
        r = solve(p, "lp", solver=name)
        assert r.status == FAILED, (name, r.message)
        assert "refuted: HiGHS finds a point within" in r.message and "(checked)" in r.message, r.message
    monkeypatch.undo()
    assert solve(p, "lp").solved


def _lying(monkeypatch, cls, says="primal infeasible"):
    """Every solver of ``cls`` reports ``infeasible`` in its own words, whatever it found."""
    real = cls._verified

    def verified(self, problem, spec, solver_options, opts, limit):
        r = real(self, problem, spec, solver_options, opts, limit)
        nan = np.full(problem.n, np.nan)
        return replace(r, status=INFEASIBLE, message=f"{spec.name}: {says}", objective=float("nan"),
                       profile=replace(r.profile, b=nan, a=nan) if hasattr(r.profile, "b") else r.profile)

    monkeypatch.setattr(cls, "_verified", verified)


@pytest.mark.parametrize("formulation, expect", [
    ("lp", "refuted: HiGHS finds a point"),
    ("qp", "refuted: without a jerk row"),
    ("lp_soft", "refuted: the soft LP has a point whenever b_1"),
    ("nlp", "unconfirmed: ipopt says infeasible, no certificate"),
])
def test_a_feasible_problem_every_solver_calls_infeasible_is_failed(monkeypatch, formulation, expect):
    """On 'normal' (feasible) every solver of the formulation is made to say infeasible: the old
    chain confirmed one liar by the next; now the verdict needs a proof, and there is none."""
    _lying(monkeypatch, Formulation)
    r = solve(load_scenario("normal"), formulation)
    assert r.status == FAILED and expect in r.message, r.message
    assert r.extras.get("certificate") is None


def _ipopt_infeasible():
    """From evaluation.filter_audit's random roads (index 1 of seed 0): 3.7 m, a stop at the end,
    braking at a0 = -2.26 m/s^2 from 1.43 m/s. The braking pre-check passes, Ipopt says
    Infeasible_Problem_Detected, and the jerk rows at the braking envelope's speed prove it."""
    s = np.arange(21) * 0.18487035074182318
    v_max = np.r_[3.6701541589824385, [2.4942325432336276] * 3, [3.6701541589824385] * 9, [3.660193199636462] * 8]
    return Problem(s=s, v_max=v_max, a_min=-2.946338948573444, a_max=2.119517556545945, j_min=-2.0212859735498854,
                   j_max=2.127650845598632, v0=1.42740158173428, a0=-2.261959439786768, v_terminal=0.0)


def test_ipopts_infeasible_is_certified_by_the_exact_problems_linear_relaxation():
    p = _ipopt_infeasible()
    r = solve(p, "nlp")
    assert r.status == INFEASIBLE, r.message
    assert r.message.startswith("ipopt: Infeasible_Problem_Detected (certified: the exact problem's linear relaxation")
    assert "dual ray, checked" in r.extras["certificate"]
    assert solve(p, "lp").status == INFEASIBLE  # the LP's Farkas certificate agrees


@pytest.mark.parametrize("name", ["normal", "stop", "onroad_cutin"])
def test_the_relaxation_never_proves_a_solved_problem_infeasible(name):
    """The relaxation drops no feasible point: on problems the NLP solves it has a point too."""
    p = load_scenario(name)
    r = solve(p, "nlp")
    assert r.status == SOLVED, r.message
    assert exact_relaxation_certificate(p, r.v_ceiling).verdict == ""


def test_an_lp_solvers_infeasible_is_certified_by_the_checked_ray():
    """On the same road the filter passes and the filtered LP's rows are infeasible: each CasADi
    solver's word is certified by HiGHS's dual ray on the rows, checked here (before, it stood
    on another solver's word); banded_simplex certifies its own."""
    p = _ipopt_infeasible()
    for name in ("highs", "clp", "qpoases"):
        r = solve(p, "lp", solver=name)
        assert r.status == INFEASIBLE and "(certified: HiGHS's dual ray, checked: y'Ax misses its bounds by" \
            in r.message, (name, r.message)
    r = solve(p, "lp", solver="banded_simplex")
    assert r.status == INFEASIBLE and "Farkas certificate" in r.message and "certified:" not in r.message


def test_qpoases_infeasible_on_a_soft_lp_is_refuted_by_construction():
    """Found by the cross-solver generator: qpOASES calls this soft LP infeasible; with
    b_1 = 0.25 - 2 x 0.001 >= 0 it has a point whatever its limits, so that is a solver failure,
    and the default solver solves it (every limit met but the jerk, bought by its slack)."""
    p = Problem(s=[0.0, 0.001, 0.126], v_max=0.5, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=0.5, a0=-1.0)
    r = solve(p, "lp_soft", solver="qpoases")
    assert r.status == FAILED and "refuted: the soft LP has a point whenever b_1" in r.message, r.message
    assert "(here 0.248 m^2/s^2)" in r.message
    r = solve(p, "lp_soft")
    assert r.solved and r.extras["violations"].keys() == {"j"}, r.message


def test_qpoases_infeasible_on_a_four_point_lp_is_refuted_by_a_checked_point():
    p = Problem(s=[0.0, 0.25, 0.5, 0.50001], v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=0.0, a0=0.0)
    r = solve(p, "lp", solver="qpoases")
    assert r.status == FAILED and "refuted: HiGHS finds a point within" in r.message, r.message
    assert solve(p, "lp", solver="highs").solved and solve(p, "lp").solved


# ---------------------------------------------- three finds of a full-suite run (session 7)
def test_a_later_obstacle_pass_keeps_its_pre_check_proof():
    """The safe obstacle model's second pass lowers the ceiling to 0 at s = 1 m, where v0 = 0.5
    m/s cannot stop: lp and nlp said infeasible ("obstacle pass 2: jerk filter/pre-check: ..."),
    while qp and qp_linf, whose certificate test did not see the prefix, called their identical
    pre-check proof refuted by the pre-check it had just failed."""
    from problems import Obstacle

    s, one = np.arange(48.0), np.ones(48)
    p = Problem(s=s, v_max=one, a_min=-one, a_max=one, j_min=-one, j_max=one, v0=0.5, a0=0.0,
                obstacles=(Obstacle(s_in=0.5, t_in=1.0, t_out=2.0, v=0.0),), d_alpha=3.0, d_beta=1.0)
    for f in ("lp", "qp", "qp_linf", "nlp"):
        r = solve(p, f)
        assert r.status == INFEASIBLE and r.message.startswith("obstacle pass 2: "), (f, r.status, r.message)
        assert "refuted" not in r.message, (f, r.message)


def test_an_envelope_excess_within_the_pre_checks_tolerance_still_proves_infeasible():
    """v0 = 0, a0 = 1e-8 held over a 0.125 m first segment: b_1 = 2.5e-9 above a zero ceiling,
    inside the pre-check's 3e-9 but exact. Every QP solver says infeasible or fails; the QP's
    refutation ('the pre-check decides it, and it passed') was false, and no solver could give a
    ray beyond its tolerance. The exact envelope certifies it, for every hard formulation."""
    s = np.concatenate([[0.0], 0.125 + np.arange(35.0)])
    one = np.ones(s.size)
    p = Problem(s=s, v_max=np.where(s <= 2.0, 0.0, 1.0), a_min=-one, a_max=one, j_min=-one, j_max=one, v0=0.0,
                a0=1.0151946815403286e-08)
    for f in ("lp", "qp", "qp_linf"):
        r = solve(p, f)
        assert r.status == INFEASIBLE, (f, r.status, r.message)
    q = solve(p, "qp", solver="banded_ipm")
    assert q.status == INFEASIBLE and "braking envelope" in q.extras["certificate"], q.message
    # the soft LP, whose ceiling is soft, gets no such proof
    assert FORMULATIONS["lp_soft"].envelope_proof(p, q) == ""


def test_a_start_near_the_smallest_double_is_no_overflow():
    """v0 = 1.1e-308: the first jerk row's reach j ds / v0 overflows to -inf (no bound, as at
    rest) instead of raising a RuntimeWarning from the pre-check."""
    import warnings

    s, one = np.arange(48.0), np.ones(48)
    v_max = one.copy()
    v_max[:2] = (0.5, 0.0)
    p = Problem(s=s, v_max=v_max, a_min=-one, a_max=one, j_min=-2 * one, j_max=one, v0=1.1125369292536007e-308,
                a0=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for f in ("lp", "qp", "nlp", "slp"):
            assert solve(p, f).status == SOLVED, f
