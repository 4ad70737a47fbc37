"""banded_ipm.c's banded Cholesky of the normal equations, through its test entry point
(``jp_ipm_normal_solve``): against dense linear algebra, in double and in the extended precision
the solver switches to near the optimum, with fixed columns and directions without curvature;
and the solver's refusal of rows outside the columns."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from problems import native, native_api

LIB = native.functions("banded_ipm")
pytestmark = pytest.mark.skipif(LIB is None and native.compiler() is None, reason="no C compiler on this machine")
C_LONG = f"i{ctypes.sizeof(ctypes.c_long)}"


def _ptr(a):
    return a.ctypes.data


def random_system(rng, n, with_hessian=True):
    """Rows of first and second differences (as the LP's), positive barrier weights, and a
    pentadiagonal PSD Hessian (the QP's pseudo-jerk penalty: D2' W D2)."""
    starts, coef = [], []
    for j in range(n - 1):
        starts.append(j)
        coef.append([-1.0, 1.0, 0.0] if j + 1 < n else [1.0, 0.0, 0.0])
        if j + 2 < n:
            starts.append(j)
            coef.append(list(rng.uniform(-3, 3, 3)))
    start, coef = np.array(starts, dtype=C_LONG), np.ascontiguousarray(coef, float)
    sx = 10.0 ** rng.uniform(-6, 6, n)
    ss = 10.0 ** rng.uniform(-6, 6, len(starts))
    H = np.zeros((n, n))
    if with_hessian:
        for j in range(n - 2):
            d = np.zeros(n)
            d[j:j + 3] = [1.0, -2.0, 1.0]
            H += rng.uniform(0, 10) * np.outer(d, d)
    return start, coef, sx, ss, H


def dense_normal_matrix(n, start, coef, sx, ss, H, fixed, border=None):
    M = np.zeros((len(start), n))
    for k, j in enumerate(start):
        width = min(3, n - j)
        M[k, j:j + width] = coef[k, :width]
    if border is not None:
        M[:, n - 1] += border
    N = H + np.diag(sx) + M.T @ np.diag(ss) @ M
    for j in np.flatnonzero(fixed):  # identity rows: a fixed column does not move
        N[j, :] = N[:, j] = 0.0
        N[j, j] = 1.0
    return N


def normal_solve(n, start, coef, sx, ss, H, fixed, r, extended, border=None):
    h0, h1, h2 = np.diag(H).copy(), np.zeros(n), np.zeros(n)
    h1[1:], h2[2:] = np.diag(H, -1), np.diag(H, -2)
    out = np.ascontiguousarray(r, float).copy()
    border = None if border is None else np.ascontiguousarray(border, float)
    status = LIB["jp_ipm_normal_solve"](n, len(start), _ptr(start), _ptr(coef),
                                        None if border is None else _ptr(border), _ptr(sx), _ptr(ss),
                                        _ptr(np.ascontiguousarray(fixed, np.uint8)), _ptr(h0), _ptr(h1), _ptr(h2),
                                        _ptr(out), int(extended))
    return status, out


@pytest.mark.parametrize("extended", [False, True])
def test_banded_cholesky_solves_the_normal_equations(extended):
    rng = np.random.default_rng(11 + extended)
    for trial in range(40):
        n = int(rng.integers(3, 60))
        start, coef, sx, ss, H = random_system(rng, n, with_hessian=trial % 2 == 0)
        fixed = rng.random(n) < 0.1
        N = dense_normal_matrix(n, start, coef, sx, ss, H, fixed)
        r = rng.normal(size=n)
        r[fixed] = 0.0  # as the solver's right-hand side
        status, x = normal_solve(n, start, coef, sx, ss, H, fixed, r, extended)
        assert status == 0
        ref = np.linalg.solve(N, r)
        # backward stable: the residual is of the order of the rounding of N's entries
        assert np.max(np.abs(N @ x - r)) <= 1e-10 * np.abs(N).max() * max(1.0, np.abs(x).max()), trial
        assert np.all(x[fixed] == 0.0)
        np.testing.assert_allclose(x, ref, rtol=1e-6, atol=1e-13 * np.linalg.cond(N) * np.abs(ref).max())


@pytest.mark.parametrize("extended", [False, True])
def test_bordered_cholesky_solves_the_arrowhead_system(extended):
    """A border column (qp_linf's psi: a coefficient in every row on the last column, the band in
    the columns before it): the normal equations are pentadiagonal plus a dense last row and
    column, with H coupling the border to its two neighbours too; solved like the dense matrix,
    with fixed columns (the border among them in some trials) as identity rows."""
    rng = np.random.default_rng(21 + extended)
    for trial in range(60):
        n = int(rng.integers(4, 60))
        start, coef, sx, ss, H = random_system(rng, n - 1, with_hessian=trial % 2 == 0)
        sx = np.append(sx, 10.0 ** rng.uniform(-6, 6))
        Hb = np.zeros((n, n))
        Hb[:n - 1, :n - 1] = H
        if trial % 3 == 0:  # H's coupling of the border with columns n-3, n-2 (a PSD rank one term)
            d = np.zeros(n)
            d[n - 3:] = rng.uniform(-2, 2, 3)
            Hb += rng.uniform(0, 10) * np.outer(d, d)
        border = rng.choice([-1.0, 1.0], len(start)) * (rng.random(len(start)) < 0.8)
        fixed = rng.random(n) < 0.1
        fixed[-1] = trial % 5 == 0
        N = dense_normal_matrix(n, start, coef, sx, ss, Hb, fixed, border)
        r = rng.normal(size=n)
        r[fixed] = 0.0
        status, x = normal_solve(n, start, coef, sx, ss, Hb, fixed, r, extended, border)
        assert status == 0
        assert np.max(np.abs(N @ x - r)) <= 1e-10 * np.abs(N).max() * max(1.0, np.abs(x).max()), trial
        assert np.all(x[fixed] == 0.0)
        ref = np.linalg.solve(N, r)
        np.testing.assert_allclose(x, ref, rtol=1e-6, atol=1e-13 * np.linalg.cond(N) * np.abs(ref).max())


def test_a_band_reaching_the_border_column_is_invalid_input():
    """With a border the band must end before column n - 1 (the factor keeps them apart)."""
    n = 4
    start = np.array([0, 1], dtype=C_LONG)
    coef = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, 1.0]])  # row 1 reaches column 3, the border
    ones = np.ones(n)
    status, _ = normal_solve(n, start, coef, ones, np.ones(2), np.zeros((n, n)), np.zeros(n, bool), ones, False,
                             border=np.ones(2))
    assert status == native_api.INVALID_INPUT
    status, _ = normal_solve(n, start, coef, ones, np.ones(2), np.zeros((n, n)), np.zeros(n, bool), ones, False)
    assert status == 0  # the same rows without a border are valid


def test_extended_precision_is_at_least_as_accurate_on_ill_conditioned_systems():
    """Barrier weights spanning 1e-8 .. 1e12, as near an optimum: the extended solve's residual
    is no larger than the double one's (it is what lets the dual bound close on fine grids)."""
    rng = np.random.default_rng(13)
    worse = 0
    for _ in range(10):
        n = 200
        start, coef, sx, ss, H = random_system(rng, n)
        sx = 10.0 ** rng.uniform(-8, 12, n)
        ss = 10.0 ** rng.uniform(-8, 12, len(start))
        fixed = np.zeros(n, bool)
        N = dense_normal_matrix(n, start, coef, sx, ss, H, fixed)
        r = rng.normal(size=n)
        res = {}
        for ext in (False, True):
            status, x = normal_solve(n, start, coef, sx, ss, H, fixed, r, ext)
            assert status == 0 and np.all(np.isfinite(x))
            res[ext] = np.max(np.abs(N @ x - r))
        worse += res[True] > 2.0 * res[False]
    assert worse <= 1  # (the dense residual itself is computed in double)


def test_a_direction_without_curvature_is_skipped_not_divided_by():
    """A column no row, weight or Hessian touches has a zero pivot: the factorisation skips it
    (a tiny inverse pivot) instead of dividing by zero, and the rest is still solved."""
    n = 6
    start = np.array([0, 1], dtype=C_LONG)
    coef = np.array([[1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])
    sx = np.array([1.0, 1.0, 1.0, 0.0, 1.0, 1.0])  # column 3: nothing at all
    ss = np.array([2.0, 3.0])
    for ext in (False, True):
        status, x = normal_solve(n, start, coef, sx, ss, np.zeros((n, n)), np.zeros(n, bool), np.ones(n), ext)
        assert status == 0 and np.all(np.isfinite(x))
        assert abs(x[3]) < 1e-100
        keep = [0, 1, 2, 4, 5]
        N = dense_normal_matrix(n, start, coef, sx, ss, np.zeros((n, n)), np.zeros(n, bool))[np.ix_(keep, keep)]
        np.testing.assert_allclose(x[keep], np.linalg.solve(N, np.ones(5)), rtol=1e-12)


def test_rows_outside_the_columns_are_invalid_input():
    n = 4
    start = np.array([0, 3], dtype=C_LONG)
    coef = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])  # row 1 reaches column 4
    ones = np.ones(n)
    status, _ = normal_solve(n, start, coef, ones, np.ones(2), np.zeros((n, n)), np.zeros(n, bool), ones, False)
    assert status == native_api.INVALID_INPUT
    work = np.zeros(LIB["banded_lp_ipm_work"](n, 2))
    flags = np.zeros(LIB["banded_lp_ipm_flags"](n, 2), np.uint8)
    x, y, cert = np.zeros(n), np.zeros(2), np.zeros(3)
    z, inf = np.zeros(n), np.full(2, np.inf)
    status = LIB["banded_lp_ipm"](n, 2, _ptr(start), _ptr(coef), None, _ptr(ones), _ptr(z), _ptr(z), _ptr(z), None, 0,
                                  _ptr(-inf), _ptr(inf), _ptr(z), _ptr(ones), 50, 1e-10, 1e-8, 0.0, _ptr(x), _ptr(y),
                                  _ptr(cert), _ptr(work), _ptr(flags))
    assert status == native_api.INVALID_INPUT and np.all(np.isnan(cert))


def test_workspace_sizes_are_those_of_the_layout():
    """The size queries count with the solver's own layout: 21 n + 41 m doubles (the border's
    row of the factor is the 21st n) and 3 n + 5 m flag bytes."""
    for n, m in ((1, 0), (3, 4), (300, 598)):
        assert LIB["banded_lp_ipm_work"](n, m) == 21 * n + 41 * m
        assert LIB["banded_lp_ipm_flags"](n, m) == 3 * n + 5 * m


@pytest.mark.parametrize("scale", [5e3, 5e7, 5e9])
def test_a_row_is_held_to_its_rounding_not_below_it(scale):
    """The convergence test's row residual (row_rounding): max x0 + x1 on [0, 24.6439] x [0, 30]
    under |scale (x0 - x1)| <= 0.577..., a jerk row's coefficients on segments of 1e-2 .. 1e-5 m.
    At scale 5e7 the row's terms are ~2.5e9 and its value carries ~5e-7 of rounding (8 ulps:
    4.4e-6), which no step reduces: asked to hold to tol * scale_b = 3e-9 the solver ended with
    "no direction" at 5e7 and 5e9. Counted beyond its rounding only, it converges, to the
    optimum x1 = x0 + r / scale with the certified gap, and the row holds to its rounding."""
    n, m, r = 2, 1, 0.5774858820
    start = np.array([0], dtype=C_LONG)
    coef = np.array([[scale, -scale, 0.0]])
    c, z = np.array([-1.0, -1.0]), np.zeros(n)
    lr, ur, lx, ux = np.array([-r]), np.array([r]), np.zeros(n), np.array([24.6439, 30.0])
    work = np.zeros(LIB["banded_lp_ipm_work"](n, m))
    flags = np.zeros(LIB["banded_lp_ipm_flags"](n, m), np.uint8)
    x, y, cert = np.zeros(n), np.zeros(m), np.zeros(3)
    status = LIB["banded_lp_ipm"](n, m, _ptr(start), _ptr(coef), None, _ptr(c), _ptr(z), _ptr(z), _ptr(z), None, 0,
                                  _ptr(lr), _ptr(ur), _ptr(lx), _ptr(ux), 200, 1e-10, 1e-8, 0.0, _ptr(x), _ptr(y),
                                  _ptr(cert), _ptr(work), _ptr(flags))
    assert status >= 0, status
    optimum = -(2 * 24.6439 + r / scale)
    assert 0.0 <= cert[0] <= 1e-8 * cert[1]  # the certified gap, relative to the objective's size
    assert abs(-(x[0] + x[1]) - optimum) <= 1e-8 * (1.0 + abs(optimum))
    assert np.all(x >= lx) and np.all(x <= ux)
    rounding = 8 * np.finfo(float).eps * scale * (abs(x[0]) + abs(x[1]))
    assert -r - rounding <= scale * x[0] - scale * x[1] <= r + rounding
