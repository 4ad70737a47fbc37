"""Scenario files (TOML): read, validate strictly, write back.

Schema (every key optional unless marked; unknown keys are rejected so typos cannot pass)::

    name = "paper"                    # required
    description = "..."
    [path]                            # required: either ds + points, or s
    ds = 0.1                          # uniform spacing, m
    points = 300                      # number of grid points
    s = [0.0, 0.1, ...]               # or the grid itself (uniform or not)
    [[path.curvature]]                # repeatable: curvature over [s_from, s_to)
    s_from = 5.0
    s_to = 12.0
    kappa = 0.05
    kappa_profile = [...]             # or one value per point (written by dump_scenario)
    [limits]                          # required
    v_max = 3.0                       # m/s, or a list with one value per point
    a_max = 1.0                       # each of a_max, a_min, j_max, j_min: number or list
    a_min = -1.0
    j_max = 0.8
    j_min = -0.8
    a_lat_max = 0.8                   # with curvature
    [[limits.speed_zone]]             # repeatable: lowers v_max over [s_from, s_to)
    s_from = 10.0
    s_to = 20.0
    v_max = 1.5
    [initial]                         # required
    v = 0.5
    a = 0.0
    [terminal]
    v = 0.0                           # velocity at the last point
    [[obstacles]]                     # repeatable
    s_in = 10.0
    t_in = 2.0
    t_out = 7.0
    v = 2.0
    [obstacle_filter]
    d_alpha = 3.0
    d_beta = 1.0

Reading never executes code: it is :mod:`tomllib` plus type checks. Writing goes to a
temporary file that is renamed into place.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import tomli_w

from .errors import JerkplanError, ProblemError, ScenarioError, UnknownNameError
from .files import atomic_write_text
from .memory import check_points
from .problem import Obstacle, Problem, piecewise

_SCHEMA: dict[str, Any] = {
    "name": str,
    "description": str,
    "path": {"ds": float, "points": int, "s": list, "curvature": [{"s_from": float, "s_to": float, "kappa": float}],
             "kappa_profile": list},
    "limits": {
        "v_max": (float, list), "a_max": (float, list), "a_min": (float, list), "j_max": (float, list),
        "j_min": (float, list), "a_lat_max": float,
        "speed_zone": [{"s_from": float, "s_to": float, "v_max": float}],
    },
    "initial": {"v": float, "a": float},
    "terminal": {"v": float},
    "obstacles": [{"s_in": float, "t_in": float, "t_out": float, "v": float}],
    "obstacle_filter": {"d_alpha": float, "d_beta": float},
}
_REQUIRED = {"": ("name", "path", "limits", "initial"), "limits": ("v_max", "a_max", "a_min", "j_max", "j_min"),
             "initial": ("v",), "obstacles": ("s_in", "t_in", "t_out"), "speed_zone": ("s_from", "s_to", "v_max"),
             "curvature": ("s_from", "s_to", "kappa")}

#: Largest scenario file read (bytes): checked before reading, so that a huge file is refused at once.
MAX_FILE_BYTES = 256 * 2**20

_TYPE_NAMES = {float: "a number", int: "an integer", str: "a string", list: "a list"}


def _check_type(where: str, value: Any, expected: Any) -> None:
    types = expected if isinstance(expected, tuple) else (expected,)
    for t in types:
        if t is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return
        if t is int and isinstance(value, int) and not isinstance(value, bool):
            return
        if t in (str, list) and isinstance(value, t):
            if t is list and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
                raise ScenarioError(f"{where}: must be a list of numbers")
            return
    want = " or ".join(_TYPE_NAMES[t] for t in types)
    raise ScenarioError(f"{where}: must be {want}, got {type(value).__name__} {value!r}")


#: Where a :class:`Problem` keyword (or alias) goes in a file: the hint when one is written as a key.
_FILE_PLACE = {
    "v0": "[initial] v", "initial_v": "[initial] v", "a0": "[initial] a", "initial_a": "[initial] a",
    "v_terminal": "[terminal] v", "terminal_v": "[terminal] v", "s": "[path] s", "ds": "[path] ds",
    "points": "[path] points", "kappa": "[path] kappa_profile (or [[path.curvature]] zones)",
    "kappa_profile": "[path] kappa_profile", "curvature": "[[path.curvature]]",
    "speed_zones": "[[limits.speed_zone]]", "speed_zone": "[[limits.speed_zone]]",
    "v_max": "[limits] v_max", "a_max": "[limits] a_max", "a_min": "[limits] a_min", "j_max": "[limits] j_max",
    "j_min": "[limits] j_min", "a_lat_max": "[limits] a_lat_max", "d_alpha": "[obstacle_filter] d_alpha",
    "d_beta": "[obstacle_filter] d_beta", "obstacle": "[[obstacles]]",
}


def _check_table(where: str, data: Mapping[str, Any], schema: Mapping[str, Any], required_key: str) -> None:
    for key in data:
        if key not in schema:
            known = ", ".join(sorted(schema))
            place = _FILE_PLACE.get(key)
            hint = f"; in a scenario file {key} is {place}" if place and not where.startswith("obstacles") else ""
            raise ScenarioError(f"{where + '.' if where else ''}{key}: unknown key (known here: {known}{hint})")
    for key in _REQUIRED.get(required_key, ()):
        if key not in data:
            raise ScenarioError(f"{where + '.' if where else ''}{key}: required key is missing")
    for key, value in data.items():
        spec = schema[key]
        path = f"{where}.{key}" if where else key
        if isinstance(spec, dict):
            if not isinstance(value, dict):
                raise ScenarioError(f"{path}: must be a table [{path}]")
            _check_table(path, value, spec, key)
        elif isinstance(spec, list):
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise ScenarioError(f"{path}: must be an array of tables [[{path}]]")
            for k, item in enumerate(value):
                _check_table(f"{path}[{k}]", item, spec[0], key)
        else:
            _check_type(path, value, spec)


def _zone_mask_check(where: str, s: np.ndarray, s_from: float, s_to: float) -> None:
    end = s[-1] + (s[-1] - s[-2])
    if not (math.isfinite(s_from) and math.isfinite(s_to)):
        raise ScenarioError(f"{where}: s_from and s_to must be finite")
    if s_to <= s_from:
        raise ScenarioError(f"{where}: s_to = {s_to} must be > s_from = {s_from}")
    if s_from < s[0] - 1e-9 or s_to > end + 1e-9:
        raise ScenarioError(f"{where}: [{s_from}, {s_to}) lies outside the road [{s[0]:g}, {end:g}]")
    if not ((s >= s_from - 1e-9) & (s < s_to - 1e-9)).any():
        raise ScenarioError(f"{where}: [{s_from}, {s_to}) covers no grid point")


def problem_from_dict(data: Mapping[str, Any], *, source: str = "scenario") -> Problem:
    """Build a :class:`Problem` from the parsed TOML table ``data`` (see the module docstring)."""
    try:
        _check_table("", data, _SCHEMA, "")
        path, limits, initial = data["path"], data["limits"], data["initial"]
        if "s" in path:
            if "ds" in path or "points" in path:
                raise ScenarioError("path: give either s or ds + points, not both")
            s = np.asarray(path["s"], dtype=float)
        else:
            if "ds" not in path or "points" not in path:
                raise ScenarioError("path: needs ds and points (or an explicit s)")
            if not math.isfinite(path["ds"]) or path["ds"] <= 0:
                raise ScenarioError(f"path.ds: must be a finite number > 0, got {path['ds']}")
            if path["points"] < 3:
                raise ScenarioError(f"path.points: must be >= 3, got {path['points']}")
            check_points("path.points", path["points"])  # before np.arange allocates it
            s = np.arange(path["points"]) * float(path["ds"])
        if s.size < 3 or not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
            Problem(s=s, v_max=1.0, a_min=-1, a_max=1, j_min=-1, j_max=1, v0=0)  # raises the precise error

        v_max = limits["v_max"]
        zones = limits.get("speed_zone", [])
        for k, z in enumerate(zones):
            _zone_mask_check(f"limits.speed_zone[{k}]", s, z["s_from"], z["s_to"])
            if z["v_max"] < 0:
                raise ScenarioError(f"limits.speed_zone[{k}].v_max: must be >= 0, got {z['v_max']}")
        if zones:
            base = np.asarray(v_max, dtype=float)
            if base.ndim == 0:
                v_max = piecewise(s, float(base), [(z["s_from"], z["s_to"], z["v_max"]) for z in zones])
            elif base.shape == s.shape:
                v_max = base.copy()
                for z in zones:
                    mask = (s >= z["s_from"] - 1e-9) & (s < z["s_to"] - 1e-9)
                    v_max[mask] = np.minimum(v_max[mask], z["v_max"])

        kappa = None
        if "kappa_profile" in path and path.get("curvature"):
            raise ScenarioError("path: give either curvature zones or kappa_profile, not both")
        if "kappa_profile" in path:
            kappa = path["kappa_profile"]
        elif path.get("curvature"):
            for k, c in enumerate(path["curvature"]):
                _zone_mask_check(f"path.curvature[{k}]", s, c["s_from"], c["s_to"])
            kappa = piecewise(s, 0.0, [(c["s_from"], c["s_to"], c["kappa"]) for c in path["curvature"]], combine=None)

        obstacles = []
        for k, o in enumerate(data.get("obstacles", [])):
            try:
                obstacles.append(Obstacle(s_in=o["s_in"], t_in=o["t_in"], t_out=o["t_out"], v=o.get("v", 0.0)))
            except ProblemError as exc:  # name the obstacle: obstacles[k].field
                raise ScenarioError(f"obstacles[{k}].{_field_path(exc).split('.', 1)[1]}") from None
        obstacles = tuple(obstacles)
        flt = data.get("obstacle_filter", {})
        return Problem(
            s=s,
            v_max=v_max,
            a_min=limits["a_min"],
            a_max=limits["a_max"],
            j_min=limits["j_min"],
            j_max=limits["j_max"],
            v0=initial["v"],
            a0=initial.get("a", 0.0),
            v_terminal=data.get("terminal", {}).get("v"),
            kappa=kappa,
            a_lat_max=limits.get("a_lat_max"),
            obstacles=obstacles,
            d_alpha=flt.get("d_alpha", 3.0),
            d_beta=flt.get("d_beta", 1.0),
            name=data["name"],
            description=data.get("description", ""),
        )
    except ProblemError as exc:
        raise ScenarioError(f"{source}: {_field_path(exc)}") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _field_path(exc: ProblemError) -> str:
    """Map a Problem field to the TOML key that sets it, for messages about files."""
    mapping = {"v0": "initial.v", "a0": "initial.a", "v_terminal": "terminal.v", "s": "path.s",
               "d_alpha": "obstacle_filter.d_alpha", "d_beta": "obstacle_filter.d_beta",
               "kappa": "path.kappa_profile"}
    head, _, rest = str(exc).partition(": ")
    if head in mapping:
        head = mapping[head]
    elif head in ("v_max", "a_min", "a_max", "j_min", "j_max", "a_lat_max"):
        head = f"limits.{head}"
    elif head.startswith("obstacle."):
        head = "obstacles." + head.split(".", 1)[1]
    return f"{head}: {rest}"


def load_scenario(name_or_path: str | Path) -> Problem:
    """Load a built-in scenario by name, or a scenario file by path.

    Raises
    ------
    UnknownNameError
        If ``name_or_path`` is neither a built-in name nor an existing file.
    ScenarioError
        If the file is not valid TOML or does not follow the schema; the message names the key.
    """
    if not isinstance(name_or_path, (str, Path)):
        raise ScenarioError(f"scenario must be a built-in name or a path, got {type(name_or_path).__name__}")
    if isinstance(name_or_path, str) and not name_or_path.strip():  # Path("") is ".", the working folder
        raise ScenarioError(f"scenario: empty name {name_or_path!r}; give a built-in name (`jerkplan scenarios`) "
                            "or the path of a TOML file")
    text_path = Path(name_or_path)
    builtins = builtin_scenarios()
    if str(name_or_path) in builtins:
        text_path = builtins[str(name_or_path)]
    elif text_path.is_dir():
        raise ScenarioError(f"{text_path}: is a directory, not a scenario file")
    elif text_path.exists() and not text_path.is_file():
        raise ScenarioError(f"{text_path}: not a regular file (a device or a pipe), not a scenario file")
    elif not text_path.is_file() and (text_path.suffix or len(text_path.parts) > 1):  # meant as a path
        raise UnknownNameError(f"{text_path}: no such file (and not a built-in scenario name)")
    elif not text_path.is_file():
        names = ", ".join(sorted(builtins))
        raise UnknownNameError(f"unknown scenario {str(name_or_path)!r}: not a file and not a built-in ({names})")
    try:
        size = text_path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{text_path}: {size} bytes is larger than a scenario file can be "
                                f"({MAX_FILE_BYTES} bytes: an explicit s of a million points takes ~25 MB)")
        raw = text_path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{text_path}: cannot read ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{text_path}: not a UTF-8 text file (byte {exc.start} is 0x{raw[exc.start]:02x})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{text_path}: not valid TOML ({exc})") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ScenarioError(f"{text_path}: not a scenario file (arrays or tables nested too deeply to parse)") from None
    except MemoryError:
        raise ScenarioError(f"{text_path}: not enough memory to parse it") from None
    return problem_from_dict(data, source=str(text_path))


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """The TOML table that :func:`problem_from_dict` reads back into an equal problem.

    Per-point arrays are written explicitly (floats round-trip exactly through TOML).
    """

    def arr(x: np.ndarray) -> Any:
        return float(x[0]) if np.all(x == x[0]) else [float(v) for v in x]

    data: dict[str, Any] = {"name": problem.name, "description": problem.description}
    data["path"] = {"s": [float(v) for v in problem.s]}
    if problem.kappa is not None:
        data["path"]["kappa_profile"] = [float(v) for v in problem.kappa]
    limits: dict[str, Any] = {
        "v_max": arr(problem.v_max), "a_max": arr(problem.a_max), "a_min": arr(problem.a_min),
        "j_max": arr(problem.j_max), "j_min": arr(problem.j_min),
    }
    if problem.a_lat_max is not None:
        limits["a_lat_max"] = problem.a_lat_max
    data["limits"] = limits
    data["initial"] = {"v": problem.v0, "a": problem.a0}
    if problem.v_terminal is not None:
        data["terminal"] = {"v": problem.v_terminal}
    if problem.obstacles:
        data["obstacles"] = [{"s_in": o.s_in, "t_in": o.t_in, "t_out": o.t_out, "v": o.v} for o in problem.obstacles]
    data["obstacle_filter"] = {"d_alpha": problem.d_alpha, "d_beta": problem.d_beta}
    return data


def dump_scenario(problem: Problem, path: str | Path) -> Path:
    """Write ``problem`` as a scenario file (atomically); returns the path."""
    return atomic_write_text(path, tomli_w.dumps(problem_to_dict(problem)))


def builtin_scenarios() -> dict[str, Path]:
    """The built-in scenarios: name -> path of its TOML file."""
    folder = resources.files("problems") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


def describe_builtins() -> list[tuple[str, str]]:
    """``(name, description)`` of every built-in scenario, sorted by name."""
    out = []
    for name, path in sorted(builtin_scenarios().items()):
        try:
            out.append((name, load_scenario(path).description))
        except JerkplanError as exc:  # a broken built-in is a bug; say so instead of hiding it
            out.append((name, f"BROKEN: {exc}"))
    return out
