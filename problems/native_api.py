"""jerkplan's C API for Python: the constants and prototypes of ``jerkplan_native.h``.

One place on the Python side for what the header declares: the solvers' status codes, the
simplex's constraint sides, and every C function's prototype by library, in C spelling
(:data:`LIBRARIES`), turned into ctypes signatures by :func:`ctypes_signature`.
``tests/test_native_api.py`` parses the header and checks that all of it matches, and that
each built library exports exactly these functions. No imports from the package: ``setup.py``
loads this module (through :mod:`problems.native`) before anything is installed.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import NamedTuple

#: The header this module mirrors.
HEADER = Path(__file__).with_name("jerkplan_native.h")

#: ``JP_API_VERSION``: bumped with every change of a prototype, a code or a workspace size.
API_VERSION = 6

# Status codes (a solver's return value >= 0 is its iteration count on success).
ITERATION_LIMIT = -1
INFEASIBLE = -2
SINGULAR = -3
INVALID_INPUT = -4
NO_COLD_START = -5
GAP_NOT_CERTIFIED = -6
RAY_NOT_PROVEN = -7
NO_DIRECTION = -8
TIME_LIMIT = -9

#: Every ``JP_*`` integer constant of the header by its C name.
CONSTANTS = {
    "JP_API_VERSION": API_VERSION,
    "JP_ITERATION_LIMIT": ITERATION_LIMIT,
    "JP_INFEASIBLE": INFEASIBLE,
    "JP_SINGULAR": SINGULAR,
    "JP_INVALID_INPUT": INVALID_INPUT,
    "JP_NO_COLD_START": NO_COLD_START,
    "JP_GAP_NOT_CERTIFIED": GAP_NOT_CERTIFIED,
    "JP_RAY_NOT_PROVEN": RAY_NOT_PROVEN,
    "JP_NO_DIRECTION": NO_DIRECTION,
    "JP_TIME_LIMIT": TIME_LIMIT,
    "JP_SIDE_NONE": 0,
    "JP_SIDE_L": 1,
    "JP_SIDE_U": -1,
    "JP_SIDE_E": 2,
}


class Library(NamedTuple):
    """One shared library: its C source (relative to the directory holding ``problems/``) and
    the prototypes it exports, ``name: (return type, [parameter types])`` in C spelling."""

    source: str
    functions: dict[str, tuple[str, list[str]]]


_L, _D, _CL, _CD = "long", "double", "const long *", "const double *"
_PD, _PL = "double *", "long *"

#: Every library of jerkplan's native code and its functions, as the header declares them.
LIBRARIES: dict[str, Library] = {
    "jerk_kernel": Library("problems/jerk_kernel.c", {
        "jerk_passes": ("void", [_L, _CD, _CD, _D, _D, _CD, _CD, _CD, _CD, _CD, _CD, _PD, _PD, _PD, _PD]),
        "jerk_overrun": (_L, [_L, _CD, _CD, _CD, _CD, _L, _D, _D, _D, _PD]),
        "jerk_braking_envelope": ("void", [_L, _CD, _D, _D, _CD, _CD, _L, _PD, _PD]),
        "jerk_earliest_times": ("void", [_L, _CD, _CD, _D, _D, _CD, _CD, _CD, _PD]),
    }),
    "obstacle_kernel": Library("problems/obstacle_kernel.c", {
        "obstacle_filter": ("void", [_L, _CD, _CD, _L, _CD, _CD, _CD, _CD, _CD, _D, _D, _PD, _PD, _PL, _PD]),
        "plan_times": ("void", [_L, _CD, _CD, _PD]),
        "obstacle_along": ("void", [_L, _CD, _CD, _L, _CD, _CD, _CD, _CD, _CD, _CD, _D, _D, _PD, _PD]),
    }),
    "banded_simplex": Library("formulations/banded_simplex.c", {
        "banded_dual_simplex_work": (_L, [_L, _L]),
        "banded_dual_simplex_iwork": (_L, [_L, _L]),
        "banded_dual_simplex": (_L, [_L, _L, _CL, _CD, _CD, _CD, _CD, _CD, _CD, _L, _D, _D, _D, _PL, "signed char *",
                                     _PD, _PD, _PD, _PL, _PL]),
        "jp_simplex_ratio_test": (_L, [_L, _L, _CL, "const signed char *", _CD, _CD, _L, _D, _PD]),
        "jp_simplex_factor_solve": (_L, [_L, _L, _CL, _CD, _CL, _CL, _PD, _L, _L, _PD, _L, _L, _PD, _PL]),
        "jp_simplex_farkas": (_L, [_L, _L, _CL, _CD, _CD, _CD, _CD, _CD, _CL, _L, _L, _D, _PD, _PL]),
        "jp_slp_setup": ("void", [_L, _CD, _CD, _CD, _CD, _CD, _CD, _CD, _CD, _L, _PD, _PD, _PD, _PD, _PD, _PD]),
        "jp_slp_tangents": ("void", [_L, _CD, _CD, _D, _L, _D, _D, _CL, _CD, _PD, _CD, _PD, _CD, _PD]),
        "jp_slp_iterate": (_D, [_L, _CD, _CD, _CD, _CD, _D, _D, _L, _D, _D, _PD, _PD]),
    }),
    "banded_ipm": Library("formulations/banded_ipm.c", {
        "banded_lp_ipm_work": (_L, [_L, _L]),
        "banded_lp_ipm_flags": (_L, [_L, _L]),
        "banded_lp_ipm": (_L, [_L, _L, _CL, _CD, _CD, _CD, _CD, _CD, _CD, _CD, _L, _CD, _CD, _CD, _CD, _L, _D, _D, _D,
                               _PD, _PD, _PD, _PD, "unsigned char *"]),
        "jp_ipm_normal_solve": (_L, [_L, _L, _CL, _CD, _CD, _CD, _CD, "const unsigned char *", _CD, _CD, _CD, _PD, _L]),
    }),
}

_SCALARS = {"long": ctypes.c_long, "double": ctypes.c_double, "void": None}


def ctypes_type(c_type: str):
    """The ctypes type of a C parameter or return type: pointers are addresses (``c_void_p``:
    numpy arrays pass their ``.ctypes.data``), ``long`` and ``double`` as such, ``void`` None."""
    if c_type.endswith("*"):
        return ctypes.c_void_p
    return _SCALARS[c_type]


def ctypes_signature(prototype: tuple[str, list[str]]) -> tuple[list, object]:
    """``(argtypes, restype)`` of a prototype of :data:`LIBRARIES`."""
    restype, params = prototype
    return [ctypes_type(p) for p in params], ctypes_type(restype)


def library_of(source: Path | str) -> str:
    """The name of the library built from ``source`` (a path ending in its ``.c`` file)."""
    stem = Path(source).stem
    if stem not in LIBRARIES or Path(LIBRARIES[stem].source).name != Path(source).name:
        raise KeyError(f"{source} is not a source of jerkplan's native code")
    return stem
