"""The jerk filter's two implementations: the C kernel gives the same bits as the reference loop
(``jerk_filter._pass``), the reference runs without a compiler, and the kernel is compiled once."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from problems import jerk_kernel, native
from problems.errors import ProblemError, SolverUnavailableError, UnknownNameError
from problems.obstacle_filter import velocity_limit_filter
from problems.scenario import builtin_scenarios, load_scenario

from .test_obstacle_filter_fast import random_problem

jf = importlib.import_module("problems.jerk_filter")
# skipped only where nothing can build the kernel (with a compiler, a failure fails here)
NO_KERNEL = pytest.mark.skipif(native.functions("jerk_kernel") is None and native.compiler() is None,
                               reason="no C compiler on this machine")
FIELDS = ("v_f", "v_forward", "a_forward", "v_backward", "a_backward")


def _both_backends(monkeypatch, call):
    """``call()`` through the C kernel and through the reference loop."""
    out = {}
    for backend in ("c", "python"):
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
        out[backend] = call()
    return out


def assert_same_bits(fast, ref, where=""):
    """Every array byte for byte (signed zeros and NaN included), the verdict word for word."""
    for field in FIELDS:
        x, y = getattr(fast, field), getattr(ref, field)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape, (where, field)
        if x.tobytes() != y.tobytes():
            i = int(np.flatnonzero(x.view(np.uint64) != y.view(np.uint64))[0])
            raise AssertionError(f"{where} {field}[{i}]: C {x[i]!r} != reference {y[i]!r}")
    assert (fast.feasible, fast.diagnosis) == (ref.feasible, ref.diagnosis), where


def _backward_reference(ds, v_lim, a_min, j_min):
    """The backward pass as specified: the forward pass on the reversed limit, from its last
    point at zero acceleration, with |a_min| and |j_min|, reversed back (accelerations negated)."""
    v_r, a_r = jf._pass(ds[::-1], v_lim[::-1], float(v_lim[-1]), 0.0, -a_min[::-1], -j_min[::-1])
    return v_r[::-1], -a_r[::-1]


def test_the_backend_setting_chooses_the_implementation(monkeypatch):
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
    assert jf._program(300) == (None, False) and jf.ensure_compiled(300) == 0.0
    p = load_scenario("normal")
    r = jf.jerk_filter_problem(p)
    v_fw, a_fw = jf._pass(p.ds, p.v_limit, p.v0, p.a0, p.a_max, p.j_max)
    v_bw, a_bw = _backward_reference(p.ds, p.v_limit, p.a_min, p.j_min)
    for got, want in ((r.v_forward, v_fw), (r.a_forward, a_fw), (r.v_backward, v_bw), (r.a_backward, a_bw)):
        assert got.tobytes() == want.tobytes()


@NO_KERNEL
@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_c_kernel_and_reference_give_the_same_bits_on_the_builtins(name, monkeypatch):
    p = load_scenario(name)
    for v_lim in (p.v_limit, velocity_limit_filter(p).v_hat):
        out = _both_backends(monkeypatch, lambda: jf.jerk_filter_problem(p, v_lim))
        assert_same_bits(out["c"], out["python"], name)
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")
        assert jf._program(p.n)[0] is not None  # the C kernel did run
        # the forward pass alone (earliest_times)
        assert jf.forward_pass_problem(p, v_lim).tobytes() == out["python"].v_forward.tobytes()


# ------------------------------------------------------------------------------ random problems
def _grid(rng):
    n = int(rng.choice([2, 3, 4, int(rng.integers(5, 400))]))
    kind = int(rng.integers(5))
    if kind == 0:  # uniform, from 1 nm to 1 km
        steps = np.full(n - 1, float(rng.choice([1e-9, 1e-3, 0.1, 1.0, 1e3])))
    elif kind == 1:
        steps = rng.uniform(0.01, 1.0, n - 1)
    elif kind == 2:  # mostly 0.1 m, some very short and some very long steps
        steps = rng.choice([0.1, 1e-9, 1e-4, 50.0], n - 1, p=[0.7, 0.1, 0.1, 0.1])
    elif kind == 3:  # steps over many orders of magnitude
        steps = 10.0 ** rng.uniform(-6, 2, n - 1)
    else:
        steps = np.full(n - 1, 0.1)
    return float(rng.choice([0.0, rng.uniform(-100, 100)])) + np.cumsum(np.concatenate(([0.0], steps)))


def _limit(rng, n, lo, hi):
    """A positive limit, constant or per point, from ``lo`` to ``hi`` (log-uniform)."""
    if rng.random() < 0.5:
        return np.full(n, 10.0 ** rng.uniform(np.log10(lo), np.log10(hi)))
    return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), n)


def random_limits(seed):
    """Arguments of :func:`jerk_filter`: degenerate grids, zero speed limits (zones, isolated
    stop lines, a zero limit everywhere), tiny and huge acceleration and jerk limits, and an
    initial state anywhere within them (braking hard into a stop included)."""
    rng = np.random.default_rng(seed)
    s = _grid(rng)
    n = s.size
    v_lim = np.full(n, float(rng.choice([0.0, 0.5, 3.0, 30.0, rng.uniform(0.0, 10.0)])))
    for _ in range(int(rng.integers(0, 4))):  # zones, some of them at 0
        a = int(rng.integers(0, n))
        v_lim[a: a + int(rng.integers(1, max(2, n // 3)))] = rng.choice([0.0, 0.3, 1.0, rng.uniform(0, 10)])
    for _ in range(int(rng.integers(0, 3))):  # isolated zeros
        v_lim[int(rng.integers(0, n))] = 0.0
    if rng.random() < 0.2:
        v_lim = v_lim * rng.uniform(0.5, 1.5, n)
    a_max, a_min = _limit(rng, n, 1e-6, 1e3), -_limit(rng, n, 1e-6, 1e3)
    j_max, j_min = _limit(rng, n, 1e-6, 1e4), -_limit(rng, n, 1e-6, 1e4)
    v0 = float(rng.choice([0.0, 1.0, rng.random()])) * float(v_lim[0])
    a0 = float(rng.choice([a_min[0], a_max[0], 0.0, rng.uniform(a_min[0], a_max[0])]))
    return s, v_lim, v0, a0, a_min, a_max, j_min, j_max


@NO_KERNEL
@pytest.mark.parametrize("block", range(4))
def test_c_kernel_and_reference_give_the_same_bits_on_random_limits(block, monkeypatch):
    for seed in range(block * 400, (block + 1) * 400):
        args = random_limits(seed)
        out = _both_backends(monkeypatch, lambda: jf.jerk_filter(*args))
        assert_same_bits(out["c"], out["python"], f"seed {seed}")


@NO_KERNEL
@pytest.mark.parametrize("block", range(2))
def test_c_kernel_and_reference_give_the_same_bits_behind_obstacles(block, monkeypatch):
    """The obstacle-filtered limits of the obstacle filter's random problems (stops, v_alpha
    and v_beta phases), from the problems' own initial states."""
    for seed in range(block * 500, (block + 1) * 500):
        p = random_problem(seed)
        v_lim = velocity_limit_filter(p).v_hat
        out = _both_backends(monkeypatch, lambda: jf.jerk_filter_problem(p, v_lim))
        assert_same_bits(out["c"], out["python"], f"seed {seed}")


@NO_KERNEL
def test_steps_too_short_to_time_give_the_same_bits(monkeypatch):
    """Steps of 5e-324 m: ds / v underflows to a zero dt, where the C division gives +-inf or
    NaN and Python's would raise; the reference follows IEEE there (no exception, same bits), also
    from a NaN acceleration (input no Problem would accept)."""
    s = np.array([0.0, 5e-324, 1e-323, 1.5e-323, 1.0, 1.0 + 5e-16])
    n = s.size
    cases = ((2.0, 0.0, 0.5), (2.0, 0.5, 0.25), (2.0, -0.5, 0.5), (0.0, 0.0, 0.5), (2.0, 0.5, 0.5), (2.0, np.nan, 0.5))
    for v0, a0, a_max in cases:
        args = (s, np.full(n, 3.0), v0, a0, -np.ones(n), np.full(n, a_max), -np.ones(n), np.ones(n))
        out = _both_backends(monkeypatch, lambda: jf.jerk_filter(*args))
        assert_same_bits(out["c"], out["python"], f"v0={v0} a0={a0} a_max={a_max}")


def test_random_limits_hit_every_case(monkeypatch):
    """The random arguments exercise infeasible starts, the merge with the braking envelope,
    stops within a pass, the time bound from rest and profiles clipped at the limit."""
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
    seen = dict(infeasible=0, envelope=0, stopped=0, clipped=0, rest_bound=0, tiny_steps=0, two_points=0)
    for seed in range(1600):
        s, v_lim, v0, a0, a_min, a_max, j_min, j_max = random_limits(seed)
        r = jf.jerk_filter(s, v_lim, v0, a0, a_min, a_max, j_min, j_max)
        plain = np.minimum(r.v_forward, r.v_backward)
        plain[0] = v0
        np.minimum(plain[1:], v_lim[1:], out=plain[1:])
        ds = np.diff(s)
        seen["infeasible"] += not r.feasible
        seen["envelope"] += r.feasible and not np.array_equal(r.v_f, plain)
        seen["stopped"] += bool(np.any((r.v_forward[1:] == 0.0) & (v_lim[1:] > 0.0)))
        seen["clipped"] += bool(np.any((r.v_forward[1:] == v_lim[1:]) & (v_lim[1:] > 0.0)))
        rest = (6 * ds / j_max[:-1]) ** (1 / 3)
        seen["rest_bound"] += bool(np.any(rest < ds / np.maximum(r.v_forward[:-1], 1e-6)))
        seen["tiny_steps"] += bool(ds.min() < 1e-6)
        seen["two_points"] += s.size == 2
    assert all(v >= 20 for v in seen.values()), seen


@NO_KERNEL
def test_c_kernel_keeps_its_cube_roots_only_for_the_same_grid_and_jerk_limits(monkeypatch):
    """The kernel's caller keeps the cube roots (6 ds / j)^(1/3) between calls on the same
    grid: new speed and acceleration limits keep them, new jerk limits or a new grid do not."""
    rng = np.random.default_rng(1)
    for n in (2, 3, 40, 300):
        s = np.cumsum(rng.uniform(0.05, 0.5, n))
        j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        for k in range(4):
            if k == 2:
                j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
            if k == 3:
                s = s * 1.5
            v_lim = rng.uniform(0.0, 8.0, n)
            a_min, a_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
            v0 = float(v_lim[0]) * 0.5
            out = _both_backends(monkeypatch, lambda: jf.jerk_filter(s, v_lim, v0, 0.1, a_min, a_max, j_min, j_max))
            assert_same_bits(out["c"], out["python"], f"n={n} call {k}")


# ------------------------------------------------------------------------------ loading
def test_without_a_compiler_the_filter_runs_the_reference(monkeypatch, tmp_path):
    monkeypatch.setattr(jerk_kernel, "_loaded", {})
    monkeypatch.setattr(native, "_FUNCTIONS", {})  # load again: the cache directory is new
    monkeypatch.setenv("JERKPLAN_CACHE", str(tmp_path))
    monkeypatch.setenv("JERKPLAN_NATIVE", "runtime")  # as if nothing had been built at install time
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "auto")
    assert jerk_kernel.load() is None
    assert not any(tmp_path.iterdir())  # no half-built library left behind
    p = load_scenario("normal")
    assert jf._program(p.n) == (None, False)
    r = jf.jerk_filter_problem(p)
    v_fw, _ = jf._pass(p.ds, p.v_limit, p.v0, p.a0, p.a_max, p.j_max)
    assert r.v_forward.tobytes() == v_fw.tobytes()
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")  # asked for explicitly: a clear error
    with pytest.raises(SolverUnavailableError, match="C jerk kernel could not be compiled or loaded: .*no C compiler"):
        jerk_kernel.load()
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "casadi")  # the CasADi passes are gone: named, not ignored
    with pytest.raises(UnknownNameError, match="JERKPLAN_JERK_KERNEL='casadi' is unknown: use 'auto', 'c' or 'python'"):
        jerk_kernel.load()


@pytest.mark.skipif(native.compiler() is None, reason="no C compiler on this machine")
def test_kernel_is_compiled_once_into_the_cache(monkeypatch, tmp_path):
    """Without the install-time library, the run-time fallback: one library and its checksum."""
    monkeypatch.setattr(jerk_kernel, "_loaded", {})
    monkeypatch.setattr(native, "_FUNCTIONS", {})  # load again: the cache directory is new
    monkeypatch.setenv("JERKPLAN_CACHE", str(tmp_path))
    monkeypatch.setenv("JERKPLAN_NATIVE", "runtime")
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "auto")
    assert jerk_kernel.load() is not None
    name = jerk_kernel.library_path().name
    assert sorted(f.name for f in tmp_path.iterdir()) == [name, name + ".sha256"]


# ------------------------------------------------------------------------------ constants per problem
def test_constants_are_kept_per_problem_and_only_for_it(monkeypatch):
    """The grid's constants (ds, cube roots, tolerance) are computed once per problem, never
    taken for another one (a replaced jerk limit, a new grid), and the filter on them is the
    filter on the raw arrays; the number kept is bounded."""
    p = load_scenario("normal")
    g = jf._grid_of(p)
    assert jf._grid_of(p) is g
    for q in (p.replace(j_max=0.5), p.replace(j_min=-0.3), p.replace(s=p.s * 1.5)):
        assert jf._grid_of(q) is not g
        v_lim = velocity_limit_filter(q).v_hat
        for backend in ("c", "python"):
            monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
            assert_same_bits(jf.jerk_filter_problem(q, v_lim),
                             jf.jerk_filter(q.s, v_lim, q.v0, q.a0, q.a_min, q.a_max, q.j_min, q.j_max), backend)
    for k in range(jf._GRIDS_KEPT + 8):
        jf.jerk_filter_problem(p.replace(v0=0.01 * k))
    assert len(jf._GRIDS) <= jf._GRIDS_KEPT


def test_arrays_of_another_shape_are_refused_by_name():
    p = load_scenario("normal")
    args = [p.s, p.v_limit, p.v0, p.a0, p.a_min, p.a_max, p.j_min, p.j_max]
    for k, name in ((1, "v_limit"), (4, "a_min"), (7, "j_max")):
        bad = list(args)
        bad[k] = args[k][:-1]
        with pytest.raises(ProblemError, match=rf"^{name}: must have shape \(300,\) like s, got shape \(299,\)"):
            jf.jerk_filter(*bad)
    with pytest.raises(ProblemError, match=r"^s: must be a 1-D grid of at least 2 points"):
        jf.jerk_filter(p.s[:1], p.v_limit[:1], 0.0, 0.0, p.a_min[:1], p.a_max[:1], p.j_min[:1], p.j_max[:1])
    with pytest.raises(ProblemError, match=r"^v_limit: must have shape \(300,\)"):
        jf.jerk_filter_problem(p, np.ones(5))


@NO_KERNEL
def test_calls_from_several_threads_share_no_buffer(monkeypatch):
    """Each call has its own kernel buffer: the same problem filtered from 4 threads at once
    gives what one thread gives."""
    import threading

    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")
    p = load_scenario("normal")
    limits = [p.v_limit * f for f in np.linspace(0.3, 1.0, 8)]
    expect = [jf.jerk_filter_problem(p, v).v_f.tobytes() for v in limits]
    bad = []

    def work():
        for _ in range(30):
            for v, e in zip(limits, expect):
                if jf.jerk_filter_problem(p, v).v_f.tobytes() != e:
                    bad.append(1)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not bad
