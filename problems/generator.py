r"""A seeded scenario generator: many different, valid problems, each regenerated from its seed.

Scenario ``index`` of seed ``seed`` is drawn from its own random stream,
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(index,)))``, so it depends on
``(seed, index)`` and :data:`GENERATOR_VERSION` only: not on how many scenarios are drawn, in
which order, or in which process. :func:`generate` returns a validated :class:`Problem` whose
name (``gen-<seed>-<index>``) and description say how to draw it again; ``dump_scenario`` writes
it as TOML and ``load_scenario`` reads back an equal problem.

What is drawn (every choice in :func:`_draw`):

* **road and grid**: length ``L`` in [30, 150] m on ``N`` points, ``N`` from
  :data:`GRID_SIZES` (few sizes, so that each worker compiles a formulation a few times, not once
  per scenario); uniform (60 %) or not (segments ``L w_i / sum w``, ``w_i`` in [0.4, 1.6]);
* **limit set** (:data:`LIMIT_SETS`): the paper's Section IV limits, Section V's on-road
  limits, a sporty set, or each limit drawn at random;
* **speed**: a road limit in [3, 15] m/s, 0-2 speed zones at 30-100 % of it (one in 20 a stop
  zone, ``v_max = 0``), 0-2 curves of radius 10-100 m (``a_lat_max`` in [0.8, 3] m/s^2);
* **obstacles** (0-2, kinds :data:`OBSTACLE_KINDS`): ``static`` (on the path for a while),
  ``lead`` (a slower vehicle ahead from ``t = 0``), ``cutin`` (enters 5-20 m ahead of where the
  ego would be at ``v0``), ``behind`` (enters behind the ego's position at
  ``v0``); ``d_beta`` is Section V's ``min(2 v_obs, 3) + 2`` m with the first obstacle's speed;
* **initial state**: ``v0`` in [5, 100] % of the start's limit, ``a0 = 0`` half of the time,
  else in [0.3 a_min, 0.5 a_max]; **terminal**: free (60 %), a stop (25 %), or a speed below
  the last limit.

Nothing guarantees feasibility: a stop zone close ahead of a fast start is infeasible, and
the sweep records it so.
"""

from __future__ import annotations

import re
from typing import Any, Protocol

import numpy as np

from .errors import JerkplanError
from .problem import Obstacle, Problem, piecewise

#: Bumped whenever a draw changes: a sweep folder records it and refuses to mix versions.
GENERATOR_VERSION = 1
#: Grid sizes N (a compiled formulation is reused per size).
GRID_SIZES = (100, 150, 200, 300)
#: ``name -> (a_min, a_max, j_min, j_max)``; ``"random"`` draws each.
LIMIT_SETS = {
    "paper": (-1.0, 1.0, -0.8, 0.8),      # Section IV
    "onroad": (-0.5, 1.0, -0.5, 1.0),     # Section V
    "sporty": (-3.0, 2.0, -2.0, 2.0),
    "random": None,
}
OBSTACLE_KINDS = ("static", "lead", "cutin", "behind")

_NAME = re.compile(r"^gen-(\d+)-(\d+)$")


def _check_int(field: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise JerkplanError(f"{field}: must be an integer >= 0, got {value!r}")
    return int(value)


def scenario_name(seed: int, index: int) -> str:
    """``gen-<seed>-<index>``: the name :func:`generate` gives, which :func:`parse_name` reads."""
    return f"gen-{_check_int('seed', seed)}-{_check_int('index', index)}"


def parse_name(name: str) -> tuple[int, int]:
    """``(seed, index)`` of a generated scenario's name."""
    m = _NAME.match(str(name))
    if not m:
        raise JerkplanError(f"scenario name: {name!r} is not a generated name gen-<seed>-<index>")
    return int(m.group(1)), int(m.group(2))


def rng_for(seed: int, index: int) -> np.random.Generator:
    """The random stream of scenario ``index`` of ``seed`` (independent of every other index)."""
    return np.random.default_rng(np.random.SeedSequence(_check_int("seed", seed),
                                                        spawn_key=(_check_int("index", index),)))


def generate(seed: int, index: int = 0) -> Problem:
    """Scenario ``index`` of ``seed``: a valid :class:`Problem`, the same on every call and machine.

    Parameters
    ----------
    seed, index : int
        Non-negative integers; the scenario depends on them (and on :data:`GENERATOR_VERSION`)
        only.

    Returns
    -------
    Problem
        Named ``gen-<seed>-<index>``; its description lists the drawn features
        (see :func:`features`).
    """
    return _draw(seed, index)[0]


def features(seed: int, index: int = 0) -> dict[str, Any]:
    """What scenario ``index`` of ``seed`` contains: grid, limit set, zones, curves, obstacle kinds,
    terminal condition (the tags a sweep groups its results by)."""
    return _draw(seed, index)[1]


def generate_with_features(seed: int, index: int = 0) -> tuple[Problem, dict[str, Any]]:
    """``(generate(seed, index), features(seed, index))`` from one draw."""
    return _draw(seed, index)


def feature_tag(f: dict[str, Any]) -> str:
    """One compact string of :func:`features`, e.g. ``N=200 nonuniform paper zones=1 curves=0 obs=lead+cutin end=stop``."""
    obs = "+".join(f["obstacles"]) or "none"
    return (f"N={f['points']} {f['grid']} {f['limits']} zones={f['zones']}{'(stop)' if f['stop_zone'] else ''} "
            f"curves={f['curves']} obs={obs} end={f['terminal']}")


def generate_many(count: int, seed: int = 0, start: int = 0) -> list[Problem]:
    """Scenarios ``start .. start + count - 1`` of ``seed``."""
    count, start = _check_int("count", count), _check_int("start", start)
    return [generate(seed, i) for i in range(start, start + count)]


def _draw(seed: int, index: int) -> tuple[Problem, dict[str, Any]]:
    rng = rng_for(seed, index)
    u = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731

    n = int(rng.choice(GRID_SIZES))
    length = u(30.0, 150.0)
    uniform = rng.random() < 0.6
    if uniform:
        s = np.arange(n) * (length / (n - 1))
    else:
        w = rng.uniform(0.4, 1.6, n - 1)
        s = np.concatenate([[0.0], np.cumsum(w * (length / w.sum()))])
    end = float(s[-1])

    limit_set = str(rng.choice(list(LIMIT_SETS)))
    if LIMIT_SETS[limit_set] is None:
        a_min, a_max, j_min, j_max = -u(0.3, 3.0), u(0.3, 2.5), -u(0.3, 2.5), u(0.3, 2.5)
    else:
        a_min, a_max, j_min, j_max = LIMIT_SETS[limit_set]

    v_road = u(3.0, 15.0)
    zones, stop_zone = [], False
    for _ in range(int(rng.integers(0, 3))):
        z0 = u(0.1, 0.9) * end
        z1 = min(z0 + u(5.0, 40.0), end)
        stop = rng.random() < 0.05
        stop_zone |= stop
        zones.append((z0, z1, 0.0 if stop else u(0.3, 1.0) * v_road))
    v_max = piecewise(s, v_road, zones)

    curves = []
    for _ in range(int(rng.integers(0, 3))):
        c0 = u(0.05, 0.9) * end
        curves.append((c0, min(c0 + u(5.0, 30.0), end), float(rng.choice([-1.0, 1.0])) / u(10.0, 100.0)))
    kappa = piecewise(s, 0.0, curves, combine=None) if curves else None
    a_lat = u(0.8, 3.0) if curves else None

    # the limit at the start decides the initial state (a stop zone or curve may cover s = 0)
    probe = Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=0.0,
                    kappa=kappa, a_lat_max=a_lat)
    v0 = u(0.05, 1.0) * float(probe.v_limit[0])
    a0 = 0.0 if rng.random() < 0.5 else u(0.3 * a_min, 0.5 * a_max)

    r = rng.random()
    terminal_kind = "free" if r < 0.6 else ("stop" if r < 0.85 else "slow")
    v_terminal = None if terminal_kind == "free" else (
        0.0 if terminal_kind == "stop" else u(0.0, 1.0) * float(probe.v_limit[-1]))

    obstacles, kinds = [], []
    for _ in range(int(rng.integers(0, 3))):
        kind = str(rng.choice(OBSTACLE_KINDS))
        if kind == "static":
            t_in = 0.0 if rng.random() < 0.5 else u(0.0, 5.0)
            o = Obstacle(s_in=u(0.3, 0.9) * end, t_in=t_in, t_out=t_in + u(3.0, 30.0), v=0.0)
        elif kind == "lead":
            v_obs = u(0.3, 0.8) * v_road
            o = Obstacle(s_in=min(u(10.0, 40.0), 0.8 * end), t_in=0.0, t_out=u(20.0, 120.0), v=v_obs)
        elif kind == "cutin":
            t_in = u(1.0, 5.0)
            v_obs = u(0.3, 0.9) * v_road
            o = Obstacle(s_in=min(v0 * t_in + u(5.0, 20.0), 0.9 * end), t_in=t_in, t_out=t_in + u(5.0, 30.0),
                         v=v_obs)
        else:  # behind: enters where the ego, at v0, has already passed
            t_in = u(1.0, 4.0)
            o = Obstacle(s_in=u(0.0, 0.5) * v0 * t_in, t_in=t_in, t_out=t_in + u(5.0, 20.0), v=u(0.5, 1.2) * v_road)
        obstacles.append(o)
        kinds.append(kind)
    v_first = obstacles[0].v if obstacles else 0.0
    d_beta = min(2.0 * v_first, 3.0) + 2.0   # Section V: min(v_obs t_safe, d_min) + d_margin
    d_alpha = d_beta + u(0.0, 3.0)

    f = {"seed": int(seed), "index": int(index), "points": n, "length_m": end,
         "grid": "uniform" if uniform else "nonuniform", "limits": limit_set, "zones": len(zones),
         "stop_zone": stop_zone, "curves": len(curves), "obstacles": kinds, "terminal": terminal_kind}
    name = scenario_name(seed, index)
    description = (f"generated: problems.generator.generate(seed={seed}, index={index}), "
                   f"generator v{GENERATOR_VERSION}; {feature_tag(f)}")
    problem = Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=v0, a0=a0,
                      v_terminal=v_terminal, kappa=kappa, a_lat_max=a_lat, obstacles=tuple(obstacles),
                      d_alpha=d_alpha, d_beta=d_beta, name=name, description=description)
    return problem, f


# ---------------------------------------------------------------------------- the property sampler
class Draws(Protocol):
    """Where :func:`property_problem` takes its random choices from: :class:`NumpyDraws` (a
    seeded numpy stream) or the tests' hypothesis adapter (``tests/strategies.py``), which maps
    each call to a hypothesis strategy so that its examples shrink."""

    def integer(self, lo: int, hi: int) -> int:
        """An integer in ``[lo, hi]``."""

    def boolean(self) -> bool:
        """``True`` or ``False``."""

    def uniform(self, lo: float, hi: float) -> float:
        """A finite float in ``[lo, hi]``."""

    def uniforms(self, lo: float, hi: float, size: int) -> np.ndarray:
        """``size`` floats in ``[lo, hi]``."""

    def one_of(self, *options: Any) -> Any:
        """One of ``options``, each ``None``, a number (itself) or ``(lo, hi)`` (a float in it)."""


class NumpyDraws:
    """:class:`Draws` from a numpy generator: uniform over each range, each option of
    :meth:`one_of` equally likely."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))

    def boolean(self) -> bool:
        return bool(self.rng.random() < 0.5)

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def uniforms(self, lo: float, hi: float, size: int) -> np.ndarray:
        return self.rng.uniform(lo, hi, size)

    def one_of(self, *options: Any) -> Any:
        o = options[int(self.rng.integers(len(options)))]
        return self.uniform(*o) if isinstance(o, tuple) else o


def property_problem(draw: Draws, max_points: int = 60) -> Problem:
    """A random valid problem of the kind the property tests draw (``tests/test_properties.py``).

    A grid of 10..``max_points`` points (uniform, or segments of 0.05-1 m), a base limit of
    0.5-10 m/s with up to three zones (a stop, or 1e-3 m/s up to the base), scalar or per-point
    limits (``a`` in [-3, -0.2] x [0.2, 3], ``j`` likewise), curves half of the time, a free, stop
    or slow end, up to two obstacles, and a valid initial state (``v0`` below the start's limit,
    ``a0`` zero or within its limits). Nothing guarantees feasibility.
    """
    n = draw.integer(10, max_points)
    if draw.boolean():
        ds = draw.uniform(0.05, 1.0)
        s = np.arange(n) * ds
    else:
        steps = draw.uniforms(0.05, 1.0, n - 1)
        s = np.concatenate([[0.0], np.cumsum(steps)])
    length = float(s[-1])
    base = draw.uniform(0.5, 10.0)
    zones = []
    for _ in range(draw.integer(0, 3)):
        a = draw.uniform(0.0, length)
        b = draw.uniform(0.0, length)
        lo, hi = min(a, b), max(a, b) + 1e-3
        # a zone stops (0) or slows down to a physical speed (a limit of 1e-308 m/s makes
        # times overflow to inf, which is right but warns)
        zones.append((lo, hi, draw.one_of(0.0, (1e-3, base))))
    v_max = piecewise(s, base, zones)
    scalar_limits = draw.boolean()

    def limit(lo, hi):
        return draw.uniform(lo, hi) if scalar_limits else np.asarray(draw.uniforms(lo, hi, n))

    a_min, a_max = limit(-3.0, -0.2), limit(0.2, 3.0)
    j_min, j_max = limit(-3.0, -0.2), limit(0.2, 3.0)
    kappa, a_lat = None, None
    if draw.boolean():
        curves = []
        for _ in range(draw.integer(1, 2)):
            c0 = draw.uniform(0.0, length)
            curves.append((c0, c0 + draw.uniform(0.5, 20.0), draw.uniform(-0.5, 0.5)))
        kappa = piecewise(s, 0.0, curves, combine=None)
        a_lat = draw.uniform(0.3, 3.0)
    v_terminal = draw.one_of(None, 0.0, (0.0, 1.0))
    obstacles = []
    for _ in range(draw.integer(0, 2)):
        t_in = draw.uniform(0.0, 10.0)
        obstacles.append(Obstacle(s_in=draw.uniform(0.0, length), t_in=t_in, t_out=t_in + draw.uniform(0.5, 10.0),
                                  v=draw.one_of(0.0, (0.0, 5.0))))
    # The initial state must be valid: below the limit at the start, within [a_min, a_max].
    probe = Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=0.0, kappa=kappa,
                    a_lat_max=a_lat)
    v_start = float(probe.v_limit[0])
    if v_terminal is not None:
        v_terminal = min(v_terminal, float(probe.v_limit[-1]))
    v0 = draw.uniform(0.0, 1.0) * v_start
    a0 = draw.one_of(0.0, (float(probe.a_min[0]), float(probe.a_max[0])))
    return Problem(s=s, v_max=v_max, a_min=a_min, a_max=a_max, j_min=j_min, j_max=j_max, v0=v0, a0=a0,
                   v_terminal=v_terminal, kappa=kappa, a_lat_max=a_lat, obstacles=tuple(obstacles),
                   name="fuzz")


def property_problems(count: int, seed: int = 0, max_points: int = 60) -> list[Problem]:
    """``count`` problems of :func:`property_problem`, problem ``i`` from its own stream
    :func:`rng_for` ``(seed, i)`` (so the same on every call, whatever ``count``)."""
    count = _check_int("count", count)
    return [property_problem(NumpyDraws(rng_for(seed, i)), max_points) for i in range(count)]
