"""The velocity-limit filter's C kernel is bit-identical to the per-point loop that is its
reference (``obstacle_filter._reference_loop``), which runs where there is no compiler."""

import dataclasses
import importlib
import warnings

import numpy as np
import pytest

from problems import Obstacle, Problem, load_scenario, native
from problems.errors import ProblemError
from problems import obstacle_filter as of
from problems.obstacle_filter import _reference_filter, reference_times, velocity_limit_filter

from .conftest import BUILTINS

# skipped only where nothing can build the kernel (with a compiler, a failure fails here)
NO_KERNEL = pytest.mark.skipif(of._kernel() is None and native.compiler() is None,
                               reason="no C compiler on this machine")


def assert_identical(problem):
    """The C kernel (what :func:`velocity_limit_filter` runs) against the reference loop."""
    assert of._kernel() is not None, native.ORIGIN.get("obstacle_kernel")
    return _assert_same(velocity_limit_filter(problem), _reference_filter(problem))


def _assert_same(fast, ref):
    """Byte for byte (signed zeros and NaN included), and the events with their types."""
    for field in ("v_hat", "t_ref"):
        x, y = getattr(fast, field), getattr(ref, field)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape, field
        assert x.tobytes() == y.tobytes(), (field, np.flatnonzero(x.view(np.uint64) != y.view(np.uint64))[:5])
    assert fast.v_hat.flags.writeable == ref.v_hat.flags.writeable
    assert [dataclasses.astuple(e) for e in fast.events] == [dataclasses.astuple(e) for e in ref.events]
    assert [type(x) for e in fast.events for x in dataclasses.astuple(e)] == \
        [type(x) for e in ref.events for x in dataclasses.astuple(e)]
    return fast


# ------------------------------------------------------------------------------ random problems
def _grid(rng):
    n = int(rng.integers(3, 400))
    kind = rng.integers(5)
    if kind == 0:
        return np.arange(n) * float(rng.choice([0.05, 0.1, 0.25, 0.5, 1.0]))
    if kind == 1:
        return np.cumsum(np.concatenate(([0.0], rng.uniform(0.01, 1.0, n - 1))))
    if kind == 2:  # offset start, a few very short steps
        steps = rng.choice([0.1, 0.3, 1e-3], n - 1, p=[0.6, 0.3, 0.1])
        return float(rng.uniform(-20, 20)) + np.cumsum(np.concatenate(([0.0], steps)))
    if kind == 3:  # degenerate: steps from 1 nm to 100 m
        steps = rng.choice([1e-9, 1e-6, 0.1, 100.0], n - 1, p=[0.1, 0.1, 0.6, 0.2])
        return np.cumsum(np.concatenate(([0.0], steps)))
    return np.arange(n) * 0.1


def _road(rng, s):
    n = s.size
    v = np.full(n, float(rng.choice([1.0, 2.0, 3.0, 7.0, rng.uniform(0.3, 15.0)])))
    for _ in range(rng.integers(0, 5)):  # speed zones, some of them 0 (consecutive zeros)
        a = int(rng.integers(0, n))
        b = min(n, a + int(rng.integers(1, max(2, n // 4))))
        v[a:b] = np.minimum(v[a:b], rng.choice([0.0, 0.5, 1.0, 2.0, rng.uniform(0, 10)]))
    for _ in range(rng.integers(0, 3)):  # isolated zeros (stop lines)
        v[int(rng.integers(0, n))] = 0.0
    if rng.random() < 0.2:
        v = v * rng.uniform(0.8, 1.2, n)
    return v


def _obstacles(rng, s, v_road):
    t_road = reference_times(s, np.maximum(v_road, 1e-3))
    t_road = np.where(np.isfinite(t_road), t_road, 1e6)
    s0, s1, t_end = float(s[0]), float(s[-1]), float(min(t_road[-1], 200.0))
    out = []
    for _ in range(rng.integers(0, 4)):
        kind = rng.integers(6)
        v = float(rng.choice([0.0, 0.0, 0.5, 1.0, 2.0, float(v_road.max()), rng.uniform(0, 10)]))
        if kind == 0:  # anywhere ahead, any time
            s_in, t_in = rng.uniform(s0, s1 + 5), rng.uniform(0, t_end + 1)
        elif kind == 1:  # there from the start
            s_in, t_in = rng.uniform(s0, s1), 0.0
        elif kind == 2:  # appears right at the ego vehicle (on its reference trajectory)
            i = int(rng.integers(0, s.size))
            s_in, t_in = float(s[i]), float(t_road[i])
        elif kind == 3:  # cuts in behind
            i = int(rng.integers(0, s.size))
            s_in, t_in = rng.uniform(s0 - 5, float(s[i])), float(t_road[i]) + rng.uniform(0, 3)
        elif kind == 4:  # within d_alpha / d_beta of the ego at the start
            s_in, t_in = s0 + rng.uniform(0, 4), 0.0
        else:  # at a grid point, at a reference time
            i = int(rng.integers(0, s.size))
            s_in, t_in = float(s[min(i + int(rng.integers(0, 30)), s.size - 1)]), float(t_road[i])
        t_out = t_in + float(rng.choice([rng.uniform(0.01, 30), rng.uniform(0.01, 1), 1e3]))
        out.append(Obstacle(float(s_in), float(t_in), t_out, v))
    return tuple(out)


def random_problem(seed):
    rng = np.random.default_rng(seed)
    s = _grid(rng)
    v_max = _road(rng, s)
    v0_fraction = float(rng.choice([0.0, 1.0, rng.random()]))
    d_beta = float(rng.choice([1.0, rng.uniform(0.05, 3.0)]))
    d_alpha = float(d_beta * rng.choice([1.0, 3.0, rng.uniform(1.0, 5.0)]))
    kw = {}
    if rng.random() < 0.3:
        kw["v_terminal"] = 0.0
    if rng.random() < 0.2:
        kw.update(kappa=rng.uniform(-0.2, 0.2, s.size), a_lat_max=2.0)
    p = Problem(s=s, v_max=v_max, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=0.0,
                obstacles=_obstacles(rng, s, v_max), d_alpha=d_alpha, d_beta=d_beta, **kw)
    return p.replace(v0=v0_fraction * float(p.v_limit[0]))  # v0 <= v_limit[0]


# ------------------------------------------------------------------------------ tests
@NO_KERNEL
@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_scenarios(name):
    assert_identical(load_scenario(name))


@NO_KERNEL
@pytest.mark.parametrize("block", range(10))
def test_random_problems(block):
    for seed in range(block * 300, (block + 1) * 300):
        problem = random_problem(seed)
        try:
            assert_identical(problem)
        except AssertionError as exc:
            raise AssertionError(f"seed {seed}: {exc}") from None


def test_random_problems_hit_every_case():
    """The random problems exercise stops, alpha/beta phases, ignored obstacles and infinite times."""
    seen = dict(stop=0, alpha=0, beta=0, ignored=0, inf=0, none=0, several=0)
    for seed in range(3000):
        p = random_problem(seed)
        r = _reference_filter(p)
        seen["none"] += not p.obstacles
        seen["several"] += len(p.obstacles) >= 2
        seen["inf"] += bool(np.isinf(r.t_ref).any())
        for e in r.events:
            seen["stop"] += e.stop_at is not None
            seen["alpha"] += e.s_alpha is not None
            seen["beta"] += e.s_beta is not None
            seen["ignored"] += e.ignored
    assert all(v >= 20 for v in seen.values()), seen


@NO_KERNEL
def test_paper_scenario_with_several_obstacles():
    paper = load_scenario("paper")
    for obstacles in [
        (Obstacle(8.0, 2.0, 7.0, 2.0), Obstacle(15.0, 1.0, 9.0, 1.0), Obstacle(20.0, 4.0, 12.0, 0.5)),
        (Obstacle(8.0, 2.0, 7.0, 2.0), Obstacle(18.0, 5.0, 9.0, 1.5), Obstacle(25.0, 0.0, 20.0, 0.0)),
        (Obstacle(0.0, 0.0, 3.0, 0.0),),  # static, right at the ego at the start
        (Obstacle(8.0, 2.0, 7.0, 3.0), Obstacle(8.0, 2.0, 7.0, 3.0)),  # follows at the road limit
    ]:
        assert_identical(paper.replace(obstacles=obstacles))


@NO_KERNEL
def test_following_at_exactly_the_gap():
    # an obstacle at the road speed, starting exactly d_beta / d_alpha ahead: the gap hovers at
    # the threshold and the class may flip from point to point
    for ds in (0.1, 0.3, 1 / 3):
        for v in (1.0, 2.0, 3.0, 0.7):
            for d in (1.0, 3.0):
                p = Problem.uniform(ds, 300, v_max=v, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=v,
                                    obstacles=(Obstacle(d, 0.0, 1e3, v),), d_alpha=3.0, d_beta=1.0)
                assert_identical(p)


@NO_KERNEL
@pytest.mark.parametrize("speed", [5e-324, 2.2e-308, 1e-300, 1e-249])
def test_crawling_speeds_overflow_to_inf_silently(speed):
    """A speed of ~1e-300 m/s makes segment times overflow to inf: the loop's floats do it
    silently, and so does the C kernel (no RuntimeWarning, which the properties treat as an error)."""
    import warnings

    p = load_scenario("paper")
    slow_obstacle = p.replace(obstacles=tuple(dataclasses.replace(o, v=speed) for o in p.obstacles))
    v_max = np.array(p.v_max, dtype=float)
    v_max[100:120] = speed
    slow_road = p.replace(v_max=v_max)
    for q in (slow_obstacle, slow_road):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert_identical(q)


def test_without_the_kernel_the_reference_loop_runs(monkeypatch):
    """No C compiler: velocity_limit_filter is the reference loop itself (with the first-point rule)."""
    calls = []

    def loop(problem):
        calls.append(problem)
        return reference_loop(problem)

    def no_kernel(*args):
        raise AssertionError("the C kernel ran")

    reference_loop = of._reference_loop
    monkeypatch.setattr(of, "_kernel", lambda: None)
    monkeypatch.setattr(of, "_native_filter", no_kernel)
    monkeypatch.setattr(of, "_reference_loop", loop)
    p = load_scenario("normal").replace(v0=0.0)
    fast_start = p.replace(obstacles=(Obstacle(0.5, 0.0, 3.0, 0.0),), v0=0.0)  # stops at once
    for q in (p, fast_start, p.replace(obstacles=())):
        r = velocity_limit_filter(q)
        assert calls[-1] is q
        _assert_same(r, _reference_filter(q))
    assert velocity_limit_filter(fast_start).v_hat[1] == 0.0


# ------------------------------------------------------------------ the safe model's kernels
def _profiles(rng, n):
    """Speed profiles for plan_times: positive, with stops (zeros), crawling (1e-300: segment
    times overflow to inf), a NaN, and (not a speed) negative values."""
    v = 10.0 ** rng.uniform(-3, 1.5, n)
    kind = int(rng.integers(6))
    if kind == 0:
        v[int(rng.integers(0, n)):] = 0.0  # at rest for good
    elif kind == 1:
        v[rng.integers(0, n, 3)] = 0.0  # isolated zeros
    elif kind == 2:
        v[rng.integers(0, n, 2)] = 1e-300
    elif kind == 3:
        v[int(rng.integers(0, n))] = np.nan
    elif kind == 4:
        v[rng.integers(0, n, 2)] = -v[rng.integers(0, n, 2)]
    return v


def _times(rng, p):
    """Reference times for velocity_limit_along: the earliest arrivals, a random plan's (stops:
    inf from there on), and times it never gets from the formulations (decreasing, NaN, -0.0)."""
    kind = int(rng.integers(5))
    if kind == 0:
        return of.earliest_times(p)
    t = of._plan_times_reference(p.s, _profiles(rng, p.n))
    if kind == 3:
        t = t[rng.permutation(p.n)]
    elif kind == 4:
        t = np.where(rng.random(p.n) < 0.1, np.nan, t)
        t[0] = -0.0
    return t


def _assert_along_same(p, t, ceiling, where):
    try:
        fast = of.velocity_limit_along(p, t, ceiling)
        with np.errstate(invalid="ignore"):  # (NaN times: the reference's comparisons)
            ref = of._along_reference(p, t, ceiling)
        _assert_same(fast, ref)
        assert fast.t_ref is ref.t_ref or fast.t_ref.tobytes() == ref.t_ref.tobytes()
        assert not fast.v_hat.flags.writeable
    except AssertionError as exc:
        raise AssertionError(f"{where}: {exc}") from None


@NO_KERNEL
@pytest.mark.parametrize("block", range(4))
def test_plan_times_kernel_matches_its_reference(block):
    """The C loop against numpy's diff / where / cumsum, bit for bit, without a warning."""
    assert of._native_fns() is not None
    for seed in range(block * 500, (block + 1) * 500):
        rng = np.random.default_rng(seed)
        s = _grid(rng)
        v = _profiles(rng, s.size)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            fast = of.plan_times(s, v)
        ref = of._plan_times_reference(s, v)
        assert fast.dtype == ref.dtype and fast.shape == ref.shape, seed
        assert fast.tobytes() == ref.tobytes(), (seed, np.flatnonzero(fast.view(np.uint64) != ref.view(np.uint64))[:5])
    # degenerate inputs are the reference's (its results, or numpy's errors)
    assert of.plan_times([0.0], [1.0]).tolist() == [0.0]
    empty = np.zeros(0)
    assert of.plan_times(empty, empty).tolist() == of._plan_times_reference(empty, empty).tolist()
    with pytest.raises(ValueError):
        of.plan_times(np.arange(3.0), np.ones(4))


@NO_KERNEL
@pytest.mark.parametrize("block", range(4))
def test_safe_model_kernel_matches_its_reference(block):
    """velocity_limit_along's C loop against the numpy rule: lowered limits and events (types
    included), on the random problems along several kinds of times, under the road limit and
    under random ceilings."""
    for seed in range(block * 400, (block + 1) * 400):
        p = random_problem(seed)
        rng = np.random.default_rng(seed + 10**6)
        t = _times(rng, p)
        _assert_along_same(p, t, None, f"seed {seed}")
        ceiling = p.v_limit * rng.uniform(0.2, 1.0, p.n)
        _assert_along_same(p, t, ceiling, f"seed {seed}, ceiling")


def test_safe_model_cases_are_hit():
    """The random problems and times of the test above reach every branch of the rule."""
    seen = dict(ignored=0, alpha=0, beta=0, stop=0, inf_times=0)
    for seed in range(1600):
        p = random_problem(seed)
        t = _times(np.random.default_rng(seed + 10**6), p)
        r = of._along_reference(p, t) if np.isfinite(t).any() else None
        if r is None:
            continue
        seen["inf_times"] += bool(np.isinf(t).any())
        for e in r.events:
            seen["ignored"] += e.ignored
            seen["alpha"] += e.s_alpha is not None
            seen["beta"] += e.s_beta is not None
            seen["stop"] += e.stop_at is not None
    assert all(v >= 10 for v in seen.values()), seen


@NO_KERNEL
def test_safe_model_at_the_cut_out_time_itself():
    """The first point within d_alpha reached exactly at t_out: v_alpha = inf (the obstacle is
    leaving), in both implementations: the limit stays."""
    p = Problem.uniform(1.0, 30, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=1.0)
    t = np.arange(30) * 1.0  # 1 m/s; gaps 3.5, then 2.5 at t = t_out (d_beta 1 < 2.5 <= d_alpha 3)
    for s_in, v_obs in ((12.5, 0.0), (7.6, 0.5)):  # (moving: gaps 3.1, then 2.6)
        q = p.replace(obstacles=(Obstacle(s_in=s_in, t_in=0.0, t_out=10.0, v=v_obs),))
        r = of.velocity_limit_along(q, t)
        _assert_along_same(q, t, None, f"v_obs {v_obs}")
        assert r.events[0].s_alpha == 10.0 and r.events[0].v_alpha == np.inf
        assert r.v_hat.tolist() == [3.0] * 30


@NO_KERNEL
def test_safe_model_on_the_builtins_matches_its_reference():
    from formulations.base import obstacle_limit

    for name in BUILTINS:
        p = load_scenario(name)
        fast = obstacle_limit(p)
        ref = of._along_reference(p, of.plan_times(p.s, np.minimum(of.forward_pass_problem(p), p.v_limit)))
        _assert_same(fast, ref)
        assert of.earliest_times(p).tobytes() == of._plan_times_reference(
            p.s, np.minimum(of.forward_pass_problem(p), p.v_limit)).tobytes()


def test_safe_model_refuses_arrays_of_another_shape():
    p = load_scenario("normal")
    t = of.earliest_times(p)
    with pytest.raises(ProblemError, match=r"^t_ref: must have shape \(300,\)"):
        of.velocity_limit_along(p, t[:-1])
    with pytest.raises(ProblemError, match=r"^ceiling: must have shape \(300,\)"):
        of.velocity_limit_along(p, t, np.ones(7))


def test_safe_model_without_the_kernel_runs_the_reference(monkeypatch):
    p = load_scenario("normal")
    t = of.earliest_times(p)
    fast = of.velocity_limit_along(p, t)
    monkeypatch.setattr(of, "_kernel", lambda: None)
    assert of._native_fns() is None
    _assert_same(of.velocity_limit_along(p, t), fast)
    assert of.earliest_times(p).tobytes() == t.tobytes()


@NO_KERNEL
def test_earliest_arrivals_kernel_matches_its_reference(monkeypatch):
    """jerk_earliest_times (forward pass, np.minimum with the limit and the arrival times in one
    C loop) against the three steps by the references, on the random problems and the built-ins
    (and from a start of -0.0 m/s: which zero the minimum keeps cannot show in the times)."""
    jf = importlib.import_module("problems.jerk_filter")  # (problems.jerk_filter is the function)
    problems = [random_problem(seed) for seed in range(1500)] + [load_scenario(n) for n in BUILTINS]
    problems.append(load_scenario("normal").replace(v0=-0.0))
    fast = [of.earliest_times(p) for p in problems]
    assert jf.earliest_times_problem(problems[0]) is not None  # the kernel ran
    monkeypatch.setenv("JERKPLAN_JERK_KERNEL", "python")
    monkeypatch.setattr(of, "_kernel", lambda: None)
    for k, (p, t) in enumerate(zip(problems, fast)):
        ref = of._plan_times_reference(p.s, np.minimum(jf.forward_pass_problem(p), p.v_limit))
        assert of.earliest_times(p).tobytes() == ref.tobytes(), k
        assert t.tobytes() == ref.tobytes(), (k, np.flatnonzero(t.view(np.uint64) != ref.view(np.uint64))[:5])
