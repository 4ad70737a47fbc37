"""The jerk filter's passes as a small C kernel, built at install time (or once per machine).

The CasADi virtual machine evaluates the compiled passes of :mod:`problems.jerk_filter` in about
40 us at N = 300 (two passes of ~38 scalar instructions per point); the same loop in C takes a
few microseconds. ``jerk_kernel.c`` holds it, written operation for operation like the Python
specification ``jerk_filter._pass`` (tests check bit-identity against it).

:func:`load` loads it through :mod:`problems.native` (built at install time, or at run time into
a verified per-user cache) and returns its ``jerk_passes`` function, or ``None`` when it can
neither be loaded nor built (no C compiler), or ``JERKPLAN_JERK_KERNEL=casadi`` asks for the
CasADi path: the filter then runs on the CasADi virtual machine, with the same results.
"""

from __future__ import annotations

import os
from pathlib import Path

from . import native
from .errors import SolverUnavailableError, UnknownNameError

_SOURCE = Path(__file__).with_name("jerk_kernel.c")

_loaded: dict[str, object] = {}


def backend() -> str:
    """``"c"`` or ``"casadi"``: what ``JERKPLAN_JERK_KERNEL`` asks for (``auto``: C if it builds)."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto").strip().lower()
    if choice not in ("auto", "c", "casadi"):
        raise UnknownNameError(f"JERKPLAN_JERK_KERNEL={choice!r} is unknown: use 'auto', 'c' or 'casadi'")
    return choice


def library_path() -> Path:
    """The cached shared library of the kernel."""
    return native.library_path(_SOURCE)


def load():
    """The kernel's ``jerk_passes`` C function, or ``None`` (see the module docstring)."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto")
    if choice in _loaded:  # one answer per setting of the variable
        return _loaded[choice]
    _loaded[choice] = fn = _load() if backend() != "casadi" else None
    return fn


def _load():
    fns = native.functions("jerk_kernel")
    if fns is None and backend() == "c":
        raise SolverUnavailableError("JERKPLAN_JERK_KERNEL=c but the C jerk kernel could not be compiled or loaded: "
                                     + native.ORIGIN.get("jerk_kernel", "unknown reason").splitlines()[0])
    return None if fns is None else fns["jerk_passes"]
