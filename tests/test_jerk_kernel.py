"""The jerk filter's C kernel: the same bits as the Python specification and the CasADi passes,
a fallback to CasADi without a compiler, and a compile-once cache."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from problems import jerk_kernel, native
from problems.errors import SolverUnavailableError, UnknownNameError
from problems.obstacle_filter import velocity_limit_filter
from problems.scenario import builtin_scenarios, load_scenario

jf = importlib.import_module("problems.jerk_filter")
# skipped only where nothing can build the kernel (with a compiler, a failure fails here)
NO_KERNEL = pytest.mark.skipif(native.functions("jerk_kernel") is None and native.compiler() is None,
                               reason="no C compiler on this machine")
_pass_reference = jf._pass  # the readable specification


def _both_backends(monkeypatch, call):
    out = {}
    for backend in ("c", "casadi"):
        monkeypatch.setenv("JERKPLAN_JERK_KERNEL", backend)
        out[backend] = call()
    return out


@NO_KERNEL
@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_c_kernel_and_casadi_passes_give_the_same_bits(name, monkeypatch):
    p = load_scenario(name)
    v_lim = velocity_limit_filter(p).v_limit
    out = _both_backends(monkeypatch, lambda: jf.jerk_filter_problem(p, v_lim))
    for field in ("v", "v_forward", "a_forward", "v_backward", "a_backward"):
        np.testing.assert_array_equal(getattr(out["c"], field), getattr(out["casadi"], field), err_msg=field)
    v_fw, a_fw = _pass_reference(p.ds, v_lim, p.v0, p.a0, p.a_max, p.j_max)
    np.testing.assert_array_equal(out["c"].v_forward, v_fw)
    np.testing.assert_array_equal(out["c"].a_forward, a_fw)
    v_bw, a_bw = _backward_reference(p.ds, v_lim, p.a_min, p.j_min)
    np.testing.assert_array_equal(out["c"].v_backward, v_bw)
    np.testing.assert_array_equal(out["c"].a_backward, a_bw)
    np.testing.assert_array_equal(jf.forward_pass_problem(p, v_lim), v_fw)  # the pass alone (earliest_times)


def _backward_reference(ds, v_lim, a_min, j_min):
    """The backward pass as specified: the forward pass on the reversed limit, from its last
    point at zero acceleration, with |a_min| and |j_min|, reversed back (accelerations negated)."""
    v_r, a_r = _pass_reference(ds[::-1], v_lim[::-1], float(v_lim[-1]), 0.0, -a_min[::-1], -j_min[::-1])
    return v_r[::-1], -a_r[::-1]


@NO_KERNEL
def test_c_kernel_random_limits_and_repeated_grids(monkeypatch):
    """Random limits, and the cube roots the kernel keeps between calls on the same grid."""
    rng = np.random.default_rng(1)
    for n in (2, 3, 40, 300):
        s = np.cumsum(rng.uniform(0.05, 0.5, n))
        for _ in range(3):  # same grid: new speed and acceleration limits, then new jerk limits
            v_lim = rng.uniform(0.0, 8.0, n)
            a_min, a_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
            j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
            v0 = float(v_lim[0]) * 0.5
            out = _both_backends(monkeypatch, lambda: jf.jerk_filter(s, v_lim, v0, 0.1, a_min, a_max, j_min, j_max))
            v_fw, a_fw = _pass_reference(np.diff(s), v_lim, v0, 0.1, a_max, j_max)
            np.testing.assert_array_equal(out["c"].v_forward, v_fw, err_msg=f"n={n}")
            np.testing.assert_array_equal(out["c"].a_forward, a_fw, err_msg=f"n={n}")
            v_bw, a_bw = _backward_reference(np.diff(s), v_lim, a_min, j_min)
            np.testing.assert_array_equal(out["c"].v_backward, v_bw, err_msg=f"n={n}")
            np.testing.assert_array_equal(out["c"].a_backward, a_bw, err_msg=f"n={n}")
            for field in ("v", "v_backward", "a_backward"):
                np.testing.assert_array_equal(getattr(out["c"], field), getattr(out["casadi"], field),
                                              err_msg=f"n={n} {field}")


@NO_KERNEL
def test_reference_takes_the_cube_roots_from_numpy_as_the_kernels_do(monkeypatch):
    """From rest and under limits that often stop the pass, the time bound (6 ds / j)^(1/3)
    decides many steps; the reference computes it with numpy's power, as the kernels' callers
    do (numpy's SIMD power and the C library's pow behind Python's ** differ in the last bit
    for some arguments), so the bits agree there too."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = 300
        s = np.cumsum(rng.uniform(0.05, 0.5, n))
        v_lim = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.0, 2.0, n))
        a_min, a_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        j_min, j_max = -rng.uniform(0.3, 2, n), rng.uniform(0.3, 2, n)
        out = _both_backends(monkeypatch, lambda: jf.jerk_filter(s, v_lim, 0.0, 0.0, a_min, a_max, j_min, j_max))
        v_fw, a_fw = _pass_reference(np.diff(s), v_lim, 0.0, 0.0, a_max, j_max)
        v_bw, a_bw = _backward_reference(np.diff(s), v_lim, a_min, j_min)
        for backend in ("c", "casadi"):
            np.testing.assert_array_equal(out[backend].v_forward, v_fw, err_msg=backend)
            np.testing.assert_array_equal(out[backend].a_forward, a_fw, err_msg=backend)
            np.testing.assert_array_equal(out[backend].v_backward, v_bw, err_msg=backend)
            np.testing.assert_array_equal(out[backend].a_backward, a_bw, err_msg=backend)


def test_without_a_compiler_the_filter_runs_on_casadi(monkeypatch, tmp_path):
    monkeypatch.setattr(jerk_kernel, "_loaded", {})
    monkeypatch.setattr(native, "_FUNCTIONS", {})  # load again: the cache directory is new
    monkeypatch.setenv("JERKPLAN_CACHE", str(tmp_path))
    monkeypatch.setenv("JERKPLAN_NATIVE", "runtime")  # as if nothing had been built at install time
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "auto")
    assert jerk_kernel.load() is None
    assert not any(tmp_path.iterdir())  # no half-built library left behind
    p = load_scenario("normal")
    r = jf.jerk_filter_problem(p)
    v_fw, _ = _pass_reference(p.ds, p.v_limit, p.v0, p.a0, p.a_max, p.j_max)
    np.testing.assert_array_equal(r.v_forward, v_fw)
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "c")  # asked for explicitly: a clear error
    with pytest.raises(SolverUnavailableError, match="C jerk kernel could not be compiled or loaded: .*no C compiler"):
        jerk_kernel.load()
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "fortran")
    with pytest.raises(UnknownNameError, match="JERKPLAN_JERK_KERNEL='fortran'"):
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
