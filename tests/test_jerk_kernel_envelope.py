"""The braking envelope of the pre-check in C (``jerk_braking_envelope``): the same bits as its
reference loop (``jerk_filter._braking_envelope_reference``) on the built-ins and on thousands of
random and degenerate cases, the right numbers on a hand-computed one, and the reference where
the kernel cannot read the arguments as they are (or ``JERKPLAN_JERK_KERNEL=python``).

Run sanitized by ``make sanitize`` and by the short sanitized run of ``make test``
(``tests/test_sanitize.py``)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from formulations.base import braking_check
from problems import native
from problems.scenario import builtin_scenarios, load_scenario

from .test_jerk_kernel import NO_KERNEL, random_limits

jf = importlib.import_module("problems.jerk_filter")


def _kernel(monkeypatch):
    """The C kernel's functions, asked for explicitly (an error, not a silent fallback, if it
    does not load)."""
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")
    fns = jf._program(2)[0]
    assert fns is not None and "jerk_braking_envelope" in fns
    return fns


def _same_bits(got, want, where):
    """``(b, a)`` byte for byte: signed zeros and NaN included."""
    for name, x, y in zip("ba", got, want):
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape, (where, name)
        if x.tobytes() != y.tobytes():
            i = int(np.flatnonzero(x.view(np.uint64) != y.view(np.uint64))[0])
            raise AssertionError(f"{where} {name}[{i}]: C {x[i]!r} != reference {y[i]!r}")


def _check(args, where):
    """The kernel against the reference on ``(ds, v0, a0, a_min, j_min)``, with and without jerk;
    the reference's ``(b, a)`` with jerk."""
    for jerk in (False, True):
        with np.errstate(all="ignore"):  # (numpy scalars warn on inf and NaN; the C loop does not)
            want = jf._braking_envelope_reference(*args, jerk=jerk)
        _same_bits(jf.braking_envelope(*args, jerk=jerk), want, f"{where} jerk={jerk}")
    return want


# ------------------------------------------------------------------------------ the routine itself
@NO_KERNEL
def test_the_routine_computes_the_recursion(monkeypatch):
    """By hand: v0 = 2, a0 = 0, ds = 0.5, a_min = -1, j_min = -1. With jerk, a_1 = -0.5 / 2 =
    -0.25, b_1 = 4; a_2 = -0.25 - 0.25 = -0.5, b_2 = 4 - 0.25 = 3.75; a_3 = -0.5 - 0.5 / sqrt(3.75)
    (= -0.758), b_3 = 3.75 - 0.5 = 3.25. Without it a = a_min after the first point: b = 4, 3, 2."""
    fn = _kernel(monkeypatch)["jerk_braking_envelope"]
    ds, a_min, j_min = np.full(3, 0.5), -np.ones(4), -np.ones(4)
    for jerk, b_want, a_want in ((1, [4.0, 4.0, 3.75, 3.25], [0.0, -0.25, -0.5, -0.5 - 0.5 / np.sqrt(3.75)]),
                                 (0, [4.0, 4.0, 3.0, 2.0], [0.0, -1.0, -1.0, -1.0])):
        b, a = np.full(4, np.nan), np.full(4, np.nan)
        fn(4, ds.ctypes.data, 4.0, 0.0, a_min.ctypes.data, j_min.ctypes.data, jerk, b.ctypes.data, a.ctypes.data)
        np.testing.assert_allclose(b, b_want, rtol=1e-15)
        np.testing.assert_allclose(a, a_want, rtol=1e-15)


@NO_KERNEL
def test_the_routine_clips_b_at_zero_and_drops_the_jerk_term_at_rest(monkeypatch):
    """From 1 m/s at -1 m/s^2 over 1 m steps b = 1 - 2 < 0 clips to 0 (+0.0, Python's max(-1.0, 0.0)),
    after which the speed is 0: no jerk term (no division by 0), a = a_min."""
    fn = _kernel(monkeypatch)["jerk_braking_envelope"]
    ds, a_min, j_min = np.ones(3), np.full(4, -2.0), np.full(4, -1.0)
    b, a = np.empty(4), np.empty(4)
    fn(4, ds.ctypes.data, 1.0, -1.0, a_min.ctypes.data, j_min.ctypes.data, 1, b.ctypes.data, a.ctypes.data)
    assert b.tolist() == [1.0, 0.0, 0.0, 0.0] and not np.signbit(b).any()
    assert a.tolist() == [-1.0, -2.0, -2.0, -2.0]  # a_1 = max(-2, -1 - 1/1) = -2; then at rest


@NO_KERNEL
def test_one_point_writes_the_initial_state_only_and_none_writes_nothing(monkeypatch):
    fn = _kernel(monkeypatch)["jerk_braking_envelope"]
    one = np.zeros(1)
    b, a = np.full(2, 7.0), np.full(2, 7.0)
    fn(1, one.ctypes.data, 9.0, -3.0, one.ctypes.data, one.ctypes.data, 1, b.ctypes.data, a.ctypes.data)
    assert b.tolist() == [9.0, 7.0] and a.tolist() == [-3.0, 7.0]
    for n in (0, -5):
        fn(n, one.ctypes.data, 1.0, 1.0, one.ctypes.data, one.ctypes.data, 1, b.ctypes.data, a.ctypes.data)
        assert b.tolist() == [9.0, 7.0] and a.tolist() == [-3.0, 7.0]


# ------------------------------------------------------------------------------ same bits
@NO_KERNEL
@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_same_bits_on_the_builtins(name, monkeypatch):
    """Both entry points (arrays, and the problem's constants that braking_check reads), and
    braking_check's verdict word for word against the reference backend."""
    p = load_scenario(name)
    _kernel(monkeypatch)
    for jerk in (True, False):
        want = jf._braking_envelope_reference(p.ds, p.v0, p.a0, p.a_min, p.j_min, jerk=jerk)
        _same_bits(jf.braking_envelope(p.ds, p.v0, p.a0, p.a_min, p.j_min, jerk=jerk), want, name)
        _same_bits(jf.braking_envelope_problem(p, jerk=jerk), want, f"{name} (problem)")
    checks = {}
    for backend in ("c", "python"):
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
        checks[backend] = [braking_check(p, p.v_limit * f, jerk=j) for f in (1.0, 0.5, 0.1) for j in (True, False)]
    assert checks["c"] == checks["python"], name


def _degenerate(rng, ds, a_min, j_min):
    """An initial state for the grid ``ds``: at rest, braking so hard that a0 reverses the vehicle
    on the first segment, subnormal, signed zeros, or anywhere."""
    k = int(rng.integers(7))
    if k == 0:
        return 0.0, float(rng.choice([0.0, -0.0, a_min[0], 1.0]))
    if k == 1:  # v0^2 + 2 a0 ds_0 < 0
        v0 = float(rng.uniform(0.0, 3.0))
        return v0, -(v0 * v0 / (2.0 * ds[0])) * float(rng.uniform(1.0, 10.0)) - 1e-300
    if k == 2:
        return 5e-324 * float(rng.integers(1, 1000)), float(rng.choice([-1e-300, 0.0, -0.0]))
    if k == 3:  # brakes to b = 0 exactly within a few steps: b_1 = v0^2 + 2 a0 ds_0 = 0
        v0 = float(rng.uniform(0.1, 10.0))
        return v0, -v0 * v0 / (2.0 * ds[0])
    return float(rng.uniform(0.0, 30.0)), float(rng.uniform(-5.0, 5.0))


@NO_KERNEL
@pytest.mark.parametrize("block", range(4))
def test_same_bits_on_random_limits(block, monkeypatch):
    """1000 cases a block: the jerk filter's random grids and limits (steps from 1 nm to 1 km,
    limits from 1e-6 to 1e4, two points), from their own initial state and from degenerate
    ones."""
    _kernel(monkeypatch)
    rng = np.random.default_rng(block)
    for seed in range(block * 500, (block + 1) * 500):
        s, _, v0, a0, a_min, _, j_min, _ = random_limits(seed)
        ds = np.diff(s)
        _check((ds, v0, a0, a_min, j_min), f"seed {seed}")
        v0, a0 = _degenerate(rng, ds, a_min, j_min)
        _check((ds, v0, a0, a_min, j_min), f"seed {seed} v0={v0!r} a0={a0!r}")


@NO_KERNEL
def test_same_bits_on_non_finite_and_signed_zero_input(monkeypatch):
    """Input no Problem accepts but jerk_filter() does: NaN and +-inf in the limits, the steps and
    the initial state, -0.0 limits, huge and tiny numbers (overflow to inf, underflow to 0)."""
    _kernel(monkeypatch)
    rng = np.random.default_rng(7)
    specials = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 5e-324, -5e-324, 1e308, -1e308, 1e-300])
    seen = dict(nan=0, inf=0, negative_zero=0)
    for case in range(1500):
        n = int(rng.choice([2, 3, 5, 40]))
        ds = rng.choice([0.1, 1e-9, 50.0], n - 1)
        a_min, j_min = -rng.uniform(0.1, 3.0, n), -rng.uniform(0.1, 3.0, n)
        for arr in (ds, a_min, j_min)[: int(rng.integers(1, 4))]:
            k = int(rng.integers(1, n))
            arr[rng.integers(0, arr.size, k)] = rng.choice(specials, k)
        v0 = float(rng.choice([*specials[:6], 1e154, 2.0]))
        a0 = float(rng.choice([*specials, -1.0, 1.0]))
        if v0 < 0.0 or v0 != v0 or v0 == np.inf:
            v0 = float(rng.choice([v0, 3.0]))  # (v0 ** 2 of any float: the caller computes it)
        b, a = _check((ds, v0, a0, a_min, j_min), f"case {case} ds={ds.tolist()} v0={v0!r} a0={a0!r} "
                                                  f"a_min={a_min.tolist()} j_min={j_min.tolist()}")
        out = np.concatenate([b[1:], a[1:]])
        seen["nan"] += bool(np.isnan(out).any())
        seen["inf"] += bool(np.isinf(out).any())
        seen["negative_zero"] += bool(np.any((out == 0.0) & np.signbit(out)))
    assert all(v >= 50 for v in seen.values()), seen  # the cases do reach the output


def test_random_cases_hit_every_degenerate_case(monkeypatch):
    """The random cases above exercise: a start at rest, a0 that reverses the vehicle on the first
    segment, b clipped to 0 later on, the jerk term deciding a, two points, and NaN in the output."""
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
    seen = dict(rest=0, reverses=0, clipped=0, jerk_decides=0, two_points=0)
    rng = np.random.default_rng(0)
    for seed in range(500):
        s, _, v0, a0, a_min, _, j_min, _ = random_limits(seed)
        ds = np.diff(s)
        for v0, a0 in ((v0, a0), _degenerate(rng, ds, a_min, j_min)):
            b, a = jf._braking_envelope_reference(ds, v0, a0, a_min, j_min)
            seen["rest"] += v0 == 0.0
            seen["reverses"] += v0 * v0 + 2.0 * a0 * ds[0] < 0.0
            seen["clipped"] += bool(np.any((b[2:] == 0.0) & (b[1:-1] > 0.0)))
            seen["jerk_decides"] += bool(np.any(a[1:] > a_min[1:]))
            seen["two_points"] += s.size == 2
    assert all(v >= 20 for v in seen.values()), seen


# ------------------------------------------------------------------------------ which implementation
@NO_KERNEL
def test_arguments_the_kernel_cannot_read_as_they_are_go_to_the_reference(monkeypatch):
    """Lists, float32 or strided arrays, an int v0: the reference loop, whose arithmetic on them
    (float32 scalars, Python ints) the kernel's float64 would not reproduce; the C kernel is not
    called."""
    p = load_scenario("normal")
    _kernel(monkeypatch)
    calls = []
    real = jf._envelope_in_c
    monkeypatch.setattr(jf, "_envelope_in_c", lambda *a: calls.append(1) or real(*a))
    jf.braking_envelope(p.ds, p.v0, p.a0, p.a_min, p.j_min)
    assert calls == [1]  # (the spy sees the kernel's calls)
    wide = np.repeat(p.a_min, 2)[::2]  # the same numbers, not contiguous
    for args in ((list(p.ds), p.v0, p.a0, p.a_min, p.j_min), (p.ds.astype(np.float32), p.v0, p.a0, p.a_min, p.j_min),
                 (p.ds, 1, p.a0, p.a_min, p.j_min), (p.ds, p.v0, 0, p.a_min, p.j_min),
                 (p.ds, p.v0, p.a0, wide, p.j_min)):
        got = jf.braking_envelope(*args)
        _same_bits(got, jf._braking_envelope_reference(*args), type(args[0]).__name__)
    assert calls == [1]
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
    jf.braking_envelope(p.ds, p.v0, p.a0, p.a_min, p.j_min)
    jf.braking_envelope_problem(p)
    assert calls == [1]


def test_short_limits_fail_as_the_reference_does(monkeypatch):
    p = load_scenario("normal")
    for backend in ("auto", "python"):
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
        with pytest.raises(IndexError):
            jf.braking_envelope(p.ds, p.v0, p.a0, p.a_min[:-1], p.j_min)


@NO_KERNEL
def test_each_call_returns_new_arrays(monkeypatch):
    """Callers own what they get (writable, shared with no other call)."""
    p = load_scenario("normal")
    _kernel(monkeypatch)
    b1, a1 = jf.braking_envelope_problem(p)
    b2, _ = jf.braking_envelope_problem(p)
    b1[:] = -1.0
    assert b2[0] == p.v0**2 and a1[0] == p.a0 and native.functions("jerk_kernel") is not None
