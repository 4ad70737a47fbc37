"""banded_simplex.c routine by routine, through its test entry points (``jerkplan_native.h``):
the ratio test's edge cases (the one that indexed d[-1] in issue 11 among them), the banded LU
factorisation with its incremental refactorisation and both solves, and the Farkas check."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from problems import native, native_api

LIB = native.functions("banded_simplex")
pytestmark = pytest.mark.skipif(LIB is None and native.compiler() is None, reason="no C compiler on this machine")
C_LONG = f"i{ctypes.sizeof(ctypes.c_long)}"
L, U, E = native_api.CONSTANTS["JP_SIDE_L"], native_api.CONSTANTS["JP_SIDE_U"], native_api.CONSTANTS["JP_SIDE_E"]
PAD = 4  # entries past n in the solver's column vectors


def _ptr(a):
    return a.ctypes.data


def _longs(values):
    return np.ascontiguousarray(values, dtype=C_LONG)


# ---------------------------------------------------------------------------- the ratio test
def ratio_test(side, rho, y, s, dtol, rlo=0, rhi=None):
    """The C ratio test over rows rlo .. rhi (the basis is the identity map: W[r] = r)."""
    rho, y = np.ascontiguousarray(rho, float), np.ascontiguousarray(y, float)
    rhi = len(rho) - 1 if rhi is None else rhi
    step = np.zeros(1)
    leave = LIB["jp_simplex_ratio_test"](rlo, rhi, _ptr(_longs(range(len(rho)))),
                                         _ptr(np.ascontiguousarray(side, np.int8)), _ptr(rho), _ptr(y), s, dtol,
                                         _ptr(step))
    return leave, float(step[0])


def reference_ratio_test(side, rho, y, s, dtol, rlo, rhi):
    """What the ratio test must do, in Python's own IEEE doubles (Harris's two passes, the first
    from max(dd, -dtol)): the same operations, so the same bits."""
    rmax = 0.0
    for r in range(rlo, rhi + 1):
        if abs(rho[r]) > rmax:
            rmax = abs(rho[r])
    ptol = 1e-9 * (rmax if rmax > 1.0 else 1.0)

    def binding(r):
        if side[r] == E:
            return None
        alpha = s * rho[r] if side[r] == L else -s * rho[r]
        dd = y[r] if side[r] == L else -y[r]
        return (alpha, dd) if alpha > ptol else None

    tmax = math.inf
    for r in range(rlo, rhi + 1):
        if (b := binding(r)) is not None:
            t = ((b[1] if b[1] > -dtol else -dtol) + dtol) / b[0]
            if t < tmax:
                tmax = t
    if not math.isfinite(tmax):
        return -1, 0.0
    leave, best, step = -1, 0.0, 0.0
    for r in range(rlo, rhi + 1):
        if (b := binding(r)) is None:
            continue
        t = (b[1] if b[1] > 0.0 else 0.0) / b[0]
        if t <= tmax and b[0] > best:
            leave, best, step = r, b[0], t
    return leave, step


def test_the_smallest_ratio_leaves():
    assert ratio_test([L, L, L], [1.0, 1.0, 1.0], [3.0, 1.0, 2.0], L, 1e-9) == (1, 1.0)
    # side U: the multiplier is <= 0 and moves the other way
    assert ratio_test([U, U], [-1.0, -2.0], [-3.0, -1.0], L, 1e-9) == (1, 0.5)


def test_harris_prefers_the_larger_pivot_among_near_ties():
    """Two ratios within dtol of each other: the row with the larger |rho| leaves (a better
    conditioned basis), although its ratio is a hair larger."""
    leave, step = ratio_test([L, L], [0.5, 2.0], [0.5, 2.0 + 1e-12], L, 1e-9)
    assert leave == 1 and step == pytest.approx(1.0, abs=1e-12)


def test_no_bounding_multiplier_is_an_unbounded_ray():
    # fixed constraints never bound the ray; tiny or wrong-signed rho do not either
    assert ratio_test([E, E], [1.0, 1.0], [1.0, 1.0], L, 1e-9)[0] == -1
    assert ratio_test([L, L], [-1.0, 1e-12], [1.0, 1.0], L, 1e-9)[0] == -1
    assert ratio_test([L], [float("nan")], [1.0], L, 1e-9)[0] == -1


def test_a_multiplier_beyond_the_tolerance_leaves_at_a_zero_step():
    """Issue 11: a multiplier rounding had pushed below -dtol made pass 1's bound negative and
    left no row for pass 2 (leave = -1, then d[-1]). Now it allows a step of 0 and leaves."""
    dtol = 1e-9
    for y in ([-5e-9, 1.0, 2.0], [-5e-9, -1e-8, -3e-3], [-1e300, 1.0, 1.0]):
        leave, step = ratio_test([L, L, L], [1.0, 1.0, 1.0], y, L, dtol)
        assert 0 <= leave <= 2 and step == 0.0, (y, leave, step)


def test_non_finite_multipliers_still_give_a_row_in_range():
    leave, step = ratio_test([L, L], [1.0, 1.0], [float("nan"), 1.0], L, 1e-9)
    assert leave in (0, 1) and math.isfinite(step)
    leave, _ = ratio_test([L, L], [1.0, 1.0], [float("inf"), 1.0], L, 1e-9)
    assert leave == 1
    assert ratio_test([L], [1.0], [float("inf")], L, 1e-9)[0] == -1  # nothing finite bounds it


def test_only_the_rows_in_range_are_considered():
    side, rho, y = [L, L, L, L], [1.0, 1.0, 1.0, 1.0], [0.1, 5.0, 3.0, 0.2]
    assert ratio_test(side, rho, y, L, 1e-9, rlo=1, rhi=2) == (2, 3.0)


def test_random_cases_match_the_reference_bit_for_bit():
    """Random sides, rays and multipliers (negative beyond dtol, zero, NaN, inf included): the
    same leaving row and step as the reference, and a row in range whenever one is returned."""
    rng = np.random.default_rng(0)
    specials = np.array([0.0, -0.0, 1e-300, -1e-9, -2e-9, np.nan, np.inf, -np.inf, 1e300])
    for _ in range(3000):
        k = int(rng.integers(1, 9))
        side = rng.choice([L, U, E], k)
        rho = rng.normal(size=k) * 10.0 ** rng.integers(-12, 4, k)
        y = rng.normal(size=k) * 10.0 ** rng.integers(-12, 3, k)
        for arr in (rho, y):
            mask = rng.random(k) < 0.15
            arr[mask] = rng.choice(specials, int(mask.sum()))
        s = int(rng.choice([L, U]))
        dtol = float(rng.choice([1e-9, 1e-6, 0.0]))
        rlo = int(rng.integers(0, k))
        rhi = int(rng.integers(rlo, k))
        got = ratio_test(side, rho, y, s, dtol, rlo, rhi)
        want = reference_ratio_test(side, rho, y, s, dtol, rlo, rhi)
        assert got[0] == want[0] and (got[1] == want[1] or (math.isnan(got[1]) and math.isnan(want[1]))), \
            (side, rho, y, s, dtol, rlo, rhi, got, want)
        assert got[0] == -1 or rlo <= got[0] <= rhi


# ---------------------------------------------------------------------------- the factorisation
def banded_lp(rng, n):
    """Rows as the filtered LP has them: first and second differences (windows of three
    columns, starting at most at n - 3), random coefficients."""
    starts, coef = [], []
    for j in range(n - 1):  # a first difference, then a second difference where there is room
        starts.append(min(j, n - 3))
        c = np.zeros(3)
        c[j - starts[-1]], c[j - starts[-1] + 1] = -rng.uniform(0.5, 2), rng.uniform(0.5, 2)
        coef.append(c)
        if j + 2 < n:
            starts.append(j)
            coef.append(rng.uniform(-2, 2, 3))
    return _longs(starts), np.ascontiguousarray(coef, float).reshape(-1, 3)


def first_column(n, start, coef, q):
    if q < n:
        return q
    c = coef[q - n]
    return int(start[q - n]) + next((t for t in range(3) if c[t] != 0.0), 0)


def dense_rows(n, start, coef, W):
    """B: the rows of the constraints W sorted as the solver sorts its basis (first column,
    then number), as a dense matrix."""
    W = sorted(W, key=lambda q: (first_column(n, start, coef, q), q))
    B = np.zeros((n, n))
    for r, q in enumerate(W):
        if q < n:
            B[r, q] = 1.0
        else:
            B[r, start[q - n]:start[q - n] + 3] = coef[q - n][: n - start[q - n]]
    return B


def factor_solve(n, start, coef, W1, W2=None, rhs_v=None, rhs_w=None):
    m = len(start)
    assert len(W1) == n and (W2 is None or len(W2) == n)  # the C code reads n entries
    work = np.zeros(LIB["banded_dual_simplex_work"](n, m))
    iwork = np.zeros(LIB["banded_dual_simplex_iwork"](n, m), dtype=C_LONG)
    v, w = np.zeros(n + PAD), np.zeros(n + PAD)
    if rhs_v is not None:
        v[:n] = rhs_v
    if rhs_w is not None:
        w[:n] = rhs_w
    status = LIB["jp_simplex_factor_solve"](
        n, m, _ptr(start), _ptr(coef), _ptr(_longs(W1)), None if W2 is None else _ptr(_longs(W2)),
        _ptr(v), 0, n - 1 if rhs_v is not None else -1, _ptr(w), 0, n - 1 if rhs_w is not None else -1,
        _ptr(work), _ptr(iwork))
    return status, v[:n], w[:n]


def random_basis(rng, n, m, start, coef, swaps):
    """The bounds' basis with some bounds traded for rows that keep B nonsingular in exact
    arithmetic and reasonably conditioned (checked densely)."""
    W = list(range(n))
    for _ in range(swaps):
        q, out = int(rng.integers(n, n + m)), int(rng.integers(0, n))
        if q in W:
            continue
        trial = [x for x in W if x != W[out]] + [q]
        if np.linalg.cond(dense_rows(n, start, coef, trial)) < 1e8:
            W = trial
    return W


def test_factorisation_solves_agree_with_dense_linear_algebra():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(60):
        n = int(rng.integers(3, 40))
        start, coef = banded_lp(rng, n)
        W = random_basis(rng, n, len(start), start, coef, swaps=int(rng.integers(0, n + 1)))
        B = dense_rows(n, start, coef, W)
        b, c = rng.normal(size=n), rng.normal(size=n)
        status, v, w = factor_solve(n, start, coef, W, rhs_v=b, rhs_w=c)
        assert status == 0, W
        np.testing.assert_allclose(B @ v, b, atol=1e-9 * (1 + np.abs(b).max()) * np.linalg.cond(B))
        np.testing.assert_allclose(B.T @ w, c, atol=1e-9 * (1 + np.abs(c).max()) * np.linalg.cond(B))
        checked += 1
    assert checked == 60


def test_a_unit_right_hand_side_solves_exactly_where_it_is_supported():
    """B v = e_r as the pivots use it (support tracking that stops at exact zeros) against the
    full solve: the same values, and exact zeros outside the support."""
    rng = np.random.default_rng(2)
    n = 30
    start, coef = banded_lp(rng, n)
    W = random_basis(rng, n, len(start), start, coef, swaps=20)
    B = dense_rows(n, start, coef, W)
    for r in range(n):
        e = np.zeros(n)
        e[r] = 1.0
        _, v, w = factor_solve(n, start, coef, W, rhs_v=e, rhs_w=e)
        np.testing.assert_allclose(v, np.linalg.solve(B, e), atol=1e-9 * np.linalg.cond(B))
        np.testing.assert_allclose(w, np.linalg.solve(B.T, e), atol=1e-9 * np.linalg.cond(B))


def test_incremental_refactorisation_equals_a_fresh_one_bit_for_bit():
    """A basis change refactorises only from just before the changed rows and trusts the old
    factors again once the elimination's state matches its snapshot: the solves must be those
    of a factorisation from scratch, bit for bit."""
    rng = np.random.default_rng(3)
    changes = 0
    for _ in range(200):
        n = int(rng.integers(4, 35))
        start, coef = banded_lp(rng, n)
        m = len(start)
        W1 = random_basis(rng, n, m, start, coef, swaps=n // 2)
        W2 = list(W1)
        q, out = int(rng.integers(n, n + m)), int(rng.integers(0, n))  # one constraint traded
        if q in W2:
            continue
        W2[out] = q
        if np.linalg.cond(dense_rows(n, start, coef, W2)) > 1e8:
            continue
        b, c = rng.normal(size=n), rng.normal(size=n)
        status, v_inc, w_inc = factor_solve(n, start, coef, W1, W2, rhs_v=b, rhs_w=c)
        status_full, v_full, w_full = factor_solve(n, start, coef, W2, rhs_v=b, rhs_w=c)
        assert status == status_full == 0
        np.testing.assert_array_equal(v_inc, v_full)
        np.testing.assert_array_equal(w_inc, w_full)
        changes += 1
    assert changes >= 30


def test_singular_bases_and_bad_rows_are_refused():
    singular = native_api.SINGULAR
    n = 5
    start, coef = banded_lp(np.random.default_rng(4), n)
    # rows far from their diagonal position (Hall's condition fails): singular, not an overflow
    assert factor_solve(n, start, coef, [0, 1, 2, 3, 3])[0] == singular  # a bound twice
    first_rows = [n + k for k in range(len(start)) if start[k] == 0]
    assert len(first_rows) == 2  # five constraints within columns 0..2: exactly zero pivots
    assert factor_solve(n, start, coef, first_rows + [0, 1, 2])[0] == singular
    bad = start.copy()
    bad[-1] = n  # a window outside the columns
    assert factor_solve(n, bad, coef, list(range(n)))[0] == native_api.INVALID_INPUT
    assert factor_solve(n, start, coef, [0, 1, 2, 3, n + len(start)])[0] == native_api.INVALID_INPUT
    assert factor_solve(n, start, coef, [0, 1, 2, 3, -1])[0] == native_api.INVALID_INPUT


# ---------------------------------------------------------------------------- the Farkas check
def farkas(n, start, coef, lr, ur, lx, ux, W, q, s, tol=1e-9):
    m = len(start)
    work = np.zeros(LIB["banded_dual_simplex_work"](n, m))
    iwork = np.zeros(LIB["banded_dual_simplex_iwork"](n, m), dtype=C_LONG)
    arrays = [np.ascontiguousarray(a, float) for a in (lr, ur, lx, ux)]
    return LIB["jp_simplex_farkas"](n, m, _ptr(start), _ptr(np.ascontiguousarray(coef, float)),
                                    *(_ptr(a) for a in arrays), _ptr(_longs(W)), q, s, tol, _ptr(work),
                                    _ptr(iwork))


def test_farkas_proves_a_sum_that_the_box_cannot_reach():
    """x in [0, 1]^3 and x0 + x1 + x2 >= lr: infeasible exactly when lr > 3 (+ tol)."""
    start, coef = _longs([0]), np.array([[1.0, 1.0, 1.0]])
    box = dict(lx=[0.0] * 3, ux=[1.0] * 3)
    for lr, proven in ((4.0, 1), (3.0 + 2e-9, 1), (3.0 + 5e-10, 0), (3.0, 0), (2.0, 0)):
        assert farkas(3, start, coef, [lr], [math.inf], W=[0, 1, 2], q=3, s=L, **box) == proven, lr
    # a bound of the basis infinite: the interval sum says nothing
    assert farkas(3, start, coef, [4.0], [math.inf], [0.0] * 3, [1.0, 1.0, math.inf], [0, 1, 2], 3, L) == 0
    # the upper side: x0 + x1 + x2 <= -1 with x >= 0
    assert farkas(3, start, coef, [-math.inf], [-1.0], [0.0] * 3, [1.0] * 3, [0, 1, 2], 3, U) == 1


def test_farkas_through_a_basis_with_rows():
    """x0 - x1 in [0, 0.5] in the basis with x1's bound: x0 + x1 = (x0 - x1) + 2 x1 <= 2.5 in
    interval sums, so >= 3 is proven infeasible; >= 2.4 is infeasible too (the true maximum is
    2) but the interval sums cannot tell, and the check must not claim what it cannot prove."""
    start, coef = _longs([0, 0]), np.array([[1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])
    box = dict(lx=[0.0, 0.0], ux=[1.0, 1.0])
    assert farkas(2, start, coef, [0.0, 3.0], [0.5, math.inf], W=[1, 2], q=3, s=L, **box) == 1
    assert farkas(2, start, coef, [0.0, 2.4], [0.5, math.inf], W=[1, 2], q=3, s=L, **box) == 0


def test_farkas_never_proves_a_feasible_lp_infeasible():
    """Random small LPs and bases: whenever the check proves infeasibility, HiGHS (scipy's
    linprog) finds no feasible point either."""
    from scipy.optimize import linprog

    rng = np.random.default_rng(5)
    proven = 0
    for _ in range(600):
        n = int(rng.integers(3, 8))
        start, coef = banded_lp(rng, n)
        m = len(start)
        lx, ux = -rng.uniform(0, 2, n), rng.uniform(0, 2, n)
        centre = rng.uniform(-2, 2, m)
        lr, ur = centre - rng.uniform(0, 1, m), centre + rng.uniform(0, 1, m)
        W = random_basis(rng, n, m, start, coef, swaps=int(rng.integers(0, n)))
        q = int(rng.choice([k for k in range(n + m) if k not in W]))
        s = int(rng.choice([L, U]))
        verdict = farkas(n, start, coef, lr, ur, lx, ux, W, q, s)
        assert verdict in (0, 1)
        if verdict:
            A = np.zeros((m, n))
            for k in range(m):
                A[k, start[k]:start[k] + 3] = coef[k][: n - start[k]]
            bounds = list(zip(lx, ux))
            res = linprog(np.zeros(n), A_ub=np.vstack([A, -A]), b_ub=np.concatenate([ur, -lr]), bounds=bounds,
                          method="highs")
            assert res.status == 2, (n, W, q, s)  # 2: infeasible
            proven += 1
    assert proven >= 20  # (not vacuous)


def test_the_solver_refuses_rows_outside_the_columns_and_sizes_its_workspace():
    n, m = 4, 1
    start, coef = _longs([3]), np.array([[1.0, 1.0, 0.0]])  # reaches column 4
    work = np.zeros(LIB["banded_dual_simplex_work"](n, m))
    iwork = np.zeros(LIB["banded_dual_simplex_iwork"](n, m), dtype=C_LONG)
    z, one = np.zeros(n), np.ones(n)
    basis, side, flags = _longs([-1] * n), np.zeros(n + m, np.int8), _longs([0, 0])
    x, cert = np.zeros(n), np.zeros(3)
    status = LIB["banded_dual_simplex"](n, m, _ptr(start), _ptr(coef), _ptr(-one), _ptr(np.zeros(m)), _ptr(np.ones(m)),
                                        _ptr(z), _ptr(one), 100, 1e-9, 1e-8, 0.0, _ptr(basis), _ptr(side), _ptr(x),
                                        _ptr(cert), _ptr(work), _ptr(iwork), _ptr(flags))
    assert status == native_api.INVALID_INPUT and np.all(np.isnan(cert))
    for n, m in ((1, 0), (3, 4), (300, 598)):  # what layout() takes: exactly what the arrays need
        blocks = -(-(n + m) // 32)  # the pricing's blocks of 32 constraints
        assert LIB["banded_dual_simplex_work"](n, m) == 24 * (n + PAD) + 10 * (n + m) + blocks + 21
        assert LIB["banded_dual_simplex_iwork"](n, m) == 3 * (n + PAD) + 2 * (n + m) + n + 1 + 2 * blocks
