r"""The problem description: what to solve, validated once, immutable afterwards.

A :class:`Problem` is the discretized velocity-planning problem of the paper (eq. 5) on an
arc-length grid :math:`s_0 < s_1 < \dots < s_{N-1}`:

.. math::

    \min_{b, a}\; -\sum_i b_i \quad\text{s.t.}\quad
    b_{i+1} - b_i = 2 a_i \Delta s_i,\;
    0 \le b_i \le v_{\lim,i}^2,\;
    a_{\min,i} \le a_i \le a_{\max,i},\;
    j_{\min,i} \le \frac{a_{i+1}-a_i}{\Delta s_i}\sqrt{b_i} \le j_{\max,i},

with :math:`b = v^2`, the initial state :math:`(v_0, a_0)`, an optional terminal velocity, and
obstacles moving along the path that the velocity-limit filter turns into a lower speed limit.
The speed limit is :math:`v_{\lim} = \min(v_{\max}, \sqrt{a_{\mathrm{lat}} / |\kappa|})` where a
curvature :math:`\kappa` is given (the paper's Section V).

All per-point quantities are stored as read-only float arrays of shape ``(N,)``; scalars given
to the constructor are broadcast. Invalid input raises :class:`~problems.errors.ProblemError`
naming the field.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field, fields
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

from .errors import JerkplanError, ProblemError
from .memory import check_points

#: Relative slack used when comparing the initial state with the limits (floating point only).
_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class Obstacle:
    r"""An object moving along the ego path at constant speed.

    Its position on the path is :math:`s_{obs}(t) = s_{in} + v (t - t_{in})` for
    :math:`t \in [t_{in}, t_{out}]`; outside that window it is off the path. ``s_in`` is the
    point the ego vehicle must stay behind (subtract any safety margin beforehand).

    Parameters
    ----------
    s_in : float
        Arc length where it cuts in, m.
    t_in, t_out : float
        Cut-in and cut-out times, s, with ``t_out > t_in >= 0``.
    v : float
        Its speed along the path, m/s (0 for a static obstacle).
    """

    s_in: float
    t_in: float
    t_out: float
    v: float = 0.0

    def __post_init__(self) -> None:
        for name in ("s_in", "t_in", "t_out", "v"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ProblemError(f"obstacle.{name}", f"must be a number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ProblemError(f"obstacle.{name}", f"must be finite, got {value}")
            object.__setattr__(self, name, float(value))
        if self.t_in < 0:
            raise ProblemError("obstacle.t_in", f"must be >= 0, got {self.t_in}")
        if self.t_out <= self.t_in:
            raise ProblemError("obstacle.t_out", f"must be > t_in = {self.t_in}, got {self.t_out}")
        if self.v < 0:
            raise ProblemError("obstacle.v", f"must be >= 0 (it moves along the path), got {self.v}")

    @property
    def s_out(self) -> float:
        """Where it leaves the path, m: :math:`s_{in} + v (t_{out} - t_{in})`."""
        return self.s_in + self.v * (self.t_out - self.t_in)

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Its arc length at times ``t`` (NaN where it is not on the path)."""
        t = np.asarray(t, dtype=float)
        inside = (t >= self.t_in) & (t <= self.t_out)
        return np.where(inside, self.s_in + self.v * (t - self.t_in), np.nan)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Obstacle):
            return NotImplemented
        return (self.s_in, self.t_in, self.t_out, self.v) == (other.s_in, other.t_in, other.t_out, other.v)

    def __hash__(self) -> int:
        return hash((self.s_in, self.t_in, self.t_out, self.v))


_OBSTACLE_FIELDS = ("s_in", "t_in", "t_out", "v")
_obstacle_dataclass_init = Obstacle.__init__


def _obstacle_init(self, *args: Any, **kwargs: Any) -> None:
    """:class:`Obstacle`'s constructor: a wrong, missing or repeated keyword is a one-line
    :class:`~problems.errors.JerkplanError` naming it (not a ``TypeError``)."""
    if len(args) > len(_OBSTACLE_FIELDS):
        raise JerkplanError(f"Obstacle takes at most 4 arguments (s_in, t_in, t_out, v), got {len(args)}")
    given = dict(zip(_OBSTACLE_FIELDS, args))
    for key, value in kwargs.items():
        if key not in _OBSTACLE_FIELDS:
            raise JerkplanError(f"Obstacle has no field {key!r}: valid names are {', '.join(_OBSTACLE_FIELDS)}")
        if key in given:
            raise JerkplanError(f"Obstacle: {key!r} given twice")
        given[key] = value
    missing = [n for n in _OBSTACLE_FIELDS[:3] if n not in given]
    if missing:
        raise JerkplanError(f"Obstacle: missing {', '.join(missing)} (required: s_in, t_in, t_out; v defaults to 0)")
    _obstacle_dataclass_init(self, **given)


_obstacle_init.__signature__ = inspect.signature(_obstacle_dataclass_init)  # type: ignore[attr-defined]
_obstacle_init.__doc__ = _obstacle_dataclass_init.__doc__
Obstacle.__init__ = _obstacle_init  # type: ignore[method-assign]


def _obstacles(value: Any) -> tuple[Obstacle, ...]:
    """``Problem.obstacles`` as a tuple of :class:`Obstacle`: each an ``Obstacle`` or a mapping
    with a scenario file's ``[[obstacles]]`` keys (``s_in, t_in, t_out`` and optionally ``v``)."""
    if value is None:
        return ()
    if isinstance(value, (Obstacle, Mapping, str, bytes)) or not isinstance(value, Iterable):
        raise ProblemError("obstacles", f"must be a sequence of Obstacle (one obstacle: (Obstacle(...),)), "
                                        f"got {type(value).__name__}")
    out = []
    for k, obs in enumerate(value):
        if isinstance(obs, Mapping):
            extra = [str(key) for key in obs if key not in _OBSTACLE_FIELDS]
            missing = [n for n in _OBSTACLE_FIELDS[:3] if n not in obs]
            if extra or missing:
                why = f"unknown key {extra[0]!r}" if extra else f"missing {', '.join(missing)}"
                raise ProblemError(f"obstacles[{k}]", f"{why} (keys: s_in, t_in, t_out and optionally v)")
            try:
                obs = Obstacle(**obs)
            except ProblemError as exc:  # obstacle.t_out -> obstacles[k].t_out
                raise ProblemError(f"obstacles[{k}].{exc.field.split('.', 1)[-1]}",
                                   str(exc).partition(": ")[2]) from None
        elif not isinstance(obs, Obstacle):
            raise ProblemError(f"obstacles[{k}]", f"must be an Obstacle or a mapping of its fields, "
                                                  f"got {type(obs).__name__}")
        out.append(obs)
    return tuple(out)


def _as_grid_array(name: str, value: Any, n: int) -> np.ndarray:
    """Broadcast a scalar or check a length-``n`` sequence; always finite floats, read-only."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(name, f"must be a number or a list of {n} numbers") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ProblemError(name, f"must be a scalar or have shape ({n},) like s, got shape {arr.shape}")
    else:
        arr = arr.copy()
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ProblemError(name, f"must be finite, got {arr[i]} at index {i}")
    arr.setflags(write=False)
    return arr


def _as_scalar(name: str, value: Any, *, optional: bool = False) -> Optional[float]:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ProblemError(name, f"must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ProblemError(name, f"must be finite, got {value}")
    return value


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated, immutable velocity-planning problem on an arc-length grid.

    Parameters
    ----------
    s : array_like, shape (N,)
        Arc-length grid, m, strictly increasing, ``N >= 3``. Uniform or not.
    v_max : float or array_like, shape (N,)
        Road speed limit, m/s, ``>= 0`` (speed zones already applied).
    a_min, a_max : float or array_like, shape (N,)
        Acceleration limits, m/s^2, ``a_min < 0 < a_max``.
    j_min, j_max : float or array_like, shape (N,)
        Jerk limits, m/s^3, ``j_min < 0 < j_max``.
    v0, a0 : float
        Initial velocity (``0 <= v0 <= v_limit[0]``) and acceleration
        (``a_min[0] <= a0 <= a_max[0]``).
    v_terminal : float, optional
        Velocity imposed at the last point (e.g. 0 for a stop at the end of the path).
    kappa : float or array_like, shape (N,), optional
        Path curvature, 1/m; lowers the limit to ``sqrt(a_lat_max / |kappa|)``.
    a_lat_max : float, optional
        Lateral-acceleration limit, m/s^2, ``> 0``; required when ``kappa`` is non-zero.
    obstacles : sequence of Obstacle
        Objects moving along the path (turned into a lower limit by the velocity-limit filter).
        An item may also be a mapping with the file's ``[[obstacles]]`` keys
        (``{"s_in": 8, "t_in": 2, "t_out": 7, "v": 2}``); ``None`` is no obstacle. Stored as a
        tuple of :class:`Obstacle`.
    d_alpha, d_beta : float
        Distances of the velocity-limit filter, m, ``d_alpha >= d_beta > 0`` (Section III.A).
    name, description : str
        Labels used in plots, tables and files.
    curvature : sequence of (s_from, s_to, kappa), optional
        Keyword only, not a field: curvature zones over ``[s_from, s_to)`` as a scenario file's
        ``[[path.curvature]]`` (tuples or mappings with those keys); the per-point ``kappa`` is
        built from them (0 elsewhere). Not together with ``kappa``.
    speed_zones : sequence of (s_from, s_to, v_max), optional
        Keyword only, not a field (alias ``speed_zone``, the file's ``[[limits.speed_zone]]``):
        each lowers ``v_max`` to its value over ``[s_from, s_to)``.

    An unknown keyword is a :class:`~problems.errors.JerkplanError` naming it and the valid
    ones. The scenario file's names map to these fields one to one: ``[initial] v, a`` ->
    ``v0, a0``, ``[terminal] v`` -> ``v_terminal``, ``[path] s`` -> ``s`` (``ds`` + ``points``:
    :meth:`uniform`), ``kappa_profile`` -> ``kappa``, ``[obstacle_filter] d_alpha, d_beta`` and
    ``[limits]`` under their own names; ``initial_v``, ``initial_a`` and ``terminal_v`` are
    accepted as aliases.
    """

    s: np.ndarray
    v_max: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    j_min: np.ndarray
    j_max: np.ndarray
    v0: float
    a0: float = 0.0
    v_terminal: Optional[float] = None
    kappa: Optional[np.ndarray] = None
    a_lat_max: Optional[float] = None
    obstacles: tuple[Obstacle, ...] = ()
    d_alpha: float = 3.0
    d_beta: float = 1.0
    name: str = "custom"
    description: str = ""
    # derived, not a constructor argument
    v_limit: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        try:
            s = np.asarray(self.s, dtype=float)
        except (TypeError, ValueError):
            raise ProblemError("s", "must be a list of numbers") from None
        if s.ndim != 1 or s.size < 3:
            raise ProblemError("s", f"must be a 1-D grid of at least 3 points, got shape {s.shape}")
        check_points("s", s.size)  # the copies below: refused by name rather than a MemoryError
        if not np.isfinite(s).all():
            i = int(np.flatnonzero(~np.isfinite(s))[0])
            raise ProblemError("s", f"must be finite, got {s[i]} at index {i}")
        steps = np.diff(s)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ProblemError("s", f"must be strictly increasing, but s[{i + 1}] = {s[i + 1]} <= s[{i}] = {s[i]}")
        s = s.copy()
        s.setflags(write=False)
        set_("s", s)
        n = s.size
        for name in ("v_max", "a_min", "a_max", "j_min", "j_max"):
            set_(name, _as_grid_array(name, getattr(self, name), n))
        if (self.v_max < 0).any():
            i = int(np.flatnonzero(self.v_max < 0)[0])
            raise ProblemError("v_max", f"must be >= 0, got {self.v_max[i]} at s = {s[i]:g} m")
        for name, ok, rule in (
            ("a_max", self.a_max > 0, "> 0"),
            ("a_min", self.a_min < 0, "< 0"),
            ("j_max", self.j_max > 0, "> 0"),
            ("j_min", self.j_min < 0, "< 0"),
        ):
            if not ok.all():
                i = int(np.flatnonzero(~ok)[0])
                raise ProblemError(name, f"must be {rule}, got {getattr(self, name)[i]} at s = {s[i]:g} m")

        set_("v0", _as_scalar("v0", self.v0))
        set_("a0", _as_scalar("a0", self.a0))
        set_("v_terminal", _as_scalar("v_terminal", self.v_terminal, optional=True))
        set_("a_lat_max", _as_scalar("a_lat_max", self.a_lat_max, optional=True))
        set_("d_alpha", _as_scalar("d_alpha", self.d_alpha))
        set_("d_beta", _as_scalar("d_beta", self.d_beta))
        if not isinstance(self.name, str) or not self.name:
            raise ProblemError("name", "must be a non-empty string")
        if not isinstance(self.description, str):
            raise ProblemError("description", "must be a string")

        if self.kappa is not None:
            set_("kappa", _as_grid_array("kappa", self.kappa, n))
            if self.a_lat_max is None and (self.kappa != 0).any():
                raise ProblemError("a_lat_max", "is required when a non-zero curvature kappa is given")
        if self.a_lat_max is not None and self.a_lat_max <= 0:
            raise ProblemError("a_lat_max", f"must be > 0, got {self.a_lat_max}")
        if self.d_beta <= 0:
            raise ProblemError("d_beta", f"must be > 0, got {self.d_beta}")
        if self.d_alpha < self.d_beta:
            raise ProblemError("d_alpha", f"must be >= d_beta = {self.d_beta}, got {self.d_alpha}")

        set_("obstacles", _obstacles(self.obstacles))

        v_limit = self.v_max.copy()
        if self.kappa is not None and self.a_lat_max is not None:
            with np.errstate(divide="ignore", over="ignore"):  # kappa = 0 (or tiny): no curve limit
                v_curve = np.sqrt(self.a_lat_max / np.abs(self.kappa))
            v_limit = np.minimum(v_limit, v_curve)
        if self.v_terminal is not None:
            if self.v_terminal < 0:
                raise ProblemError("v_terminal", f"must be >= 0, got {self.v_terminal}")
            if self.v_terminal > v_limit[-1] * (1 + _TOL) + _TOL:
                raise ProblemError(
                    "v_terminal", f"= {self.v_terminal} exceeds the speed limit {v_limit[-1]:g} at the last point"
                )
            v_limit[-1] = min(v_limit[-1], self.v_terminal)
        v_limit.setflags(write=False)
        set_("v_limit", v_limit)

        if self.v0 < 0:
            raise ProblemError("v0", f"must be >= 0, got {self.v0}")
        if self.v0 > v_limit[0] * (1 + _TOL) + _TOL:
            raise ProblemError("v0", f"= {self.v0} exceeds the speed limit {v_limit[0]:g} m/s at the start")
        if not (self.a_min[0] - _TOL <= self.a0 <= self.a_max[0] + _TOL):
            raise ProblemError(
                "a0", f"= {self.a0} is outside the acceleration limits [{self.a_min[0]:g}, {self.a_max[0]:g}]"
            )

    # ------------------------------------------------------------------ derived quantities
    @property
    def n(self) -> int:
        """Number of grid points N."""
        return int(self.s.size)

    @property
    def ds(self) -> np.ndarray:
        """Segment lengths :math:`\\Delta s_i = s_{i+1} - s_i`, shape (N-1,)."""
        return np.diff(self.s)

    @property
    def length(self) -> float:
        """Length of the path, m."""
        return float(self.s[-1] - self.s[0])

    # ------------------------------------------------------------------ helpers
    def replace(self, **changes: Any) -> "Problem":
        """A copy with some fields changed, validated again.

        The keywords are the constructor's (aliases and zone segments included): ``speed_zones``
        lowers the current ``v_max`` further, ``curvature`` replaces the current ``kappa``. An
        unknown keyword, or the derived ``v_limit``, is a :class:`~problems.errors.JerkplanError`
        naming it.
        """
        given: dict[str, Any] = {}
        for key, value in changes.items():
            name = _keyword(key)
            if name in given:
                raise JerkplanError(f"Problem.replace: {name!r} given twice (once as {key!r})")
            given[name] = value
        current = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        if "curvature" in given and "kappa" not in given:
            current["kappa"] = None  # the segments are the new curvature, not added to the old
        return Problem(**{**current, **given})

    @classmethod
    def uniform(cls, ds: float, points: int, *args: Any, **kwargs: Any) -> "Problem":
        """A problem on the uniform grid ``s_i = i * ds``, ``i = 0 .. points-1`` (a scenario
        file's ``[path] ds, points``); every other field by keyword. A grid too large for this
        machine's memory is refused before it is allocated (``points``:
        :func:`problems.memory.check_points`)."""
        if args:
            raise JerkplanError(f"Problem.uniform takes ds and points, then keywords only (v_max=..., v0=...), "
                                f"got {len(args)} more positional argument(s)")
        if "s" in kwargs:
            raise JerkplanError("Problem.uniform: s is built from ds and points; give s to Problem(s=...) instead")
        ds = _as_scalar("ds", ds)
        if ds <= 0:
            raise ProblemError("ds", f"must be > 0, got {ds}")
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 3:
            raise ProblemError("points", f"must be an integer >= 3, got {points!r}")
        check_points("points", int(points))
        return cls(s=np.arange(int(points)) * ds, **kwargs)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Problem):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]  # mutable-looking arrays: not hashable


#: Keyword aliases of :class:`Problem`: a scenario file's names, flattened.
ALIASES = {"initial_v": "v0", "initial_a": "a0", "terminal_v": "v_terminal", "kappa_profile": "kappa",
           "speed_zone": "speed_zones"}
_SEGMENT_KEYWORDS = ("curvature", "speed_zones")
#: The constructor's field names, in order (positional arguments follow it).
_INIT_NAMES = tuple(f.name for f in fields(Problem) if f.init)
_dataclass_init = Problem.__init__


def _problem_init(self, *args: Any, **kwargs: Any) -> None:
    """:class:`Problem`'s constructor: aliases resolved, unknown keywords refused by name, zone
    segments turned into per-point arrays, then the dataclass's own ``__init__``."""
    names = _INIT_NAMES
    if len(args) > len(names):
        raise JerkplanError(f"Problem takes at most {len(names)} positional arguments ({', '.join(names)}), "
                            f"got {len(args)}")
    given: dict[str, Any] = dict(zip(names, args))
    for key, value in kwargs.items():
        name = _keyword(key)
        if name in given:
            raise JerkplanError(f"Problem: {name!r} given twice (once as {key!r})")
        given[name] = value
    missing = [n for n in ("s", "v_max", "a_min", "a_max", "j_min", "j_max", "v0") if n not in given]
    if missing:
        raise JerkplanError(f"Problem: missing {', '.join(missing)} (required: s, v_max, a_min, a_max, j_min, "
                            f"j_max, v0)")
    curvature, zones = given.pop("curvature", None), given.pop("speed_zones", None)
    if curvature is not None or zones is not None:
        try:
            s = np.asarray(given["s"], dtype=float)
        except (TypeError, ValueError):
            raise ProblemError("s", "must be a list of numbers") from None
        if s.ndim != 1 or s.size < 3:
            raise ProblemError("s", f"must be a 1-D grid of at least 3 points, got shape {s.shape}")
        if curvature is not None:
            if given.get("kappa") is not None:
                raise ProblemError("curvature", "give either curvature segments or a per-point kappa, not both")
            given["kappa"] = piecewise(s, 0.0, _segments("curvature", curvature, "kappa", s), combine=None)
        if zones is not None:
            base = _as_grid_array("v_max", given["v_max"], s.size)
            given["v_max"] = np.minimum(base, piecewise(s, np.inf, _segments("speed_zones", zones, "v_max", s)))
    _dataclass_init(self, **given)


def _keyword(key: str) -> str:
    """The field (or zone keyword) that keyword ``key`` sets: aliases resolved; an unknown name
    or the derived ``v_limit`` is a one-line error naming it and the valid names."""
    names = _INIT_NAMES
    if key == "v_limit":
        raise JerkplanError("Problem: v_limit is derived (min of v_max, the curve limit sqrt(a_lat_max / |kappa|) "
                            "and v_terminal at the last point), not set; change v_max, kappa or v_terminal")
    name = ALIASES.get(key, key)
    if name not in names and name not in _SEGMENT_KEYWORDS:
        valid = ", ".join([*names, *_SEGMENT_KEYWORDS])
        raise JerkplanError(f"Problem has no field {key!r}: valid names are {valid} "
                            f"(aliases: {', '.join(f'{a} = {b}' for a, b in ALIASES.items())})")
    return name


def _segments(field: str, segments: Any, key: str, s: np.ndarray) -> list[tuple[float, float, float]]:
    """``(s_from, s_to, value)`` triples from tuples or mappings (a scenario file's tables),
    each checked as the file's zones are: finite, ``s_to > s_from``, on the road
    ``[s_0, s_{N-1} + (s_{N-1} - s_{N-2})]``, covering a grid point."""
    if isinstance(segments, (str, bytes, dict)) or not isinstance(segments, Iterable):
        raise ProblemError(field, f"must be a list of (s_from, s_to, {key}) segments, got {type(segments).__name__}")
    out = []
    for k, seg in enumerate(segments):
        where = f"{field}[{k}]"
        if isinstance(seg, dict):
            extra = set(seg) - {"s_from", "s_to", key}
            if extra or len(seg) != 3:
                raise ProblemError(where, f"needs exactly the keys s_from, s_to, {key}, got {', '.join(map(str, seg))}")
            seg = (seg["s_from"], seg["s_to"], seg[key])
        if isinstance(seg, (str, bytes)) or not isinstance(seg, Sequence) or len(seg) != 3:
            raise ProblemError(where, f"must be (s_from, s_to, {key}), got {seg!r}")
        s_from, s_to, value = (_as_scalar(f"{where}.{n}", v) for n, v in zip(("s_from", "s_to", key), seg))
        if s_to <= s_from:
            raise ProblemError(where, f"s_to = {s_to:g} must be > s_from = {s_from:g}")
        end = s[-1] + (s[-1] - s[-2])  # the last segment's end, as the file's zones are checked
        if s_from < s[0] - 1e-9 or s_to > end + 1e-9:
            raise ProblemError(where, f"[{s_from:g}, {s_to:g}) lies outside the road [{s[0]:g}, {end:g}]")
        if not ((s >= s_from - 1e-9) & (s < s_to - 1e-9)).any():
            raise ProblemError(where, f"[{s_from:g}, {s_to:g}) covers no grid point")
        if key == "v_max" and value < 0:
            raise ProblemError(f"{where}.v_max", f"must be >= 0, got {value:g}")
        out.append((s_from, s_to, value))
    return out


def _signature():
    """The dataclass's signature plus the zone keywords (what ``help(Problem)`` and IDEs show)."""
    sig = inspect.signature(_dataclass_init)
    extra = [inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=None) for n in _SEGMENT_KEYWORDS]
    return sig.replace(parameters=[*sig.parameters.values(), *extra])


_problem_init.__signature__ = _signature()  # type: ignore[attr-defined]
# help(Problem.uniform) without the *args that is there only to refuse extra positionals by name
_uniform_sig = inspect.signature(Problem.uniform.__func__)
Problem.uniform.__func__.__signature__ = _uniform_sig.replace(  # type: ignore[attr-defined]
    parameters=[q for q in _uniform_sig.parameters.values() if q.kind is not inspect.Parameter.VAR_POSITIONAL])
_problem_init.__doc__ = _dataclass_init.__doc__
Problem.__init__ = _problem_init  # type: ignore[method-assign]


def piecewise(s: np.ndarray, base: float, zones: Iterable[tuple[float, float, float]], *, combine=min) -> np.ndarray:
    """A per-point profile: ``base`` everywhere, combined with each zone's value on [from, to).

    ``zones`` holds ``(s_from, s_to, value)`` triples; ``combine`` merges a zone with what is
    there (``min``: a speed zone lowers the limit; ``None``: the zone's value replaces it).
    """
    out = np.full(len(s), float(base))
    for s_from, s_to, value in zones:
        mask = (s >= s_from - 1e-9) & (s < s_to - 1e-9)
        out[mask] = value if combine is None else np.minimum(out[mask], value)
    return out


def grid_fields() -> Sequence[str]:
    """Names of the per-point array fields of :class:`Problem`."""
    return ("v_max", "a_min", "a_max", "j_min", "j_max")
