"""The jerk filter's passes as a small C kernel, built at install time (or once per machine).

The jerk filter has two implementations of its passes and of its merge's rollout: the
references, ``jerk_filter._pass`` and ``jerk_filter._first_overrun_reference``, plain Python
loops (1-2 ms for both passes at N = 300), and this kernel, ``jerk_kernel.c``, the same loops
written operation for operation in C (``jerk_passes``: about 6 us of C for both passes at
N = 300; ``jerk_overrun``; ``jerk_braking_envelope``, the pre-check's rollout, 2-4 us of C
where the reference takes 0.25 ms at N = 300; and ``jerk_earliest_times``, the forward pass with
the arrival times of ``obstacle_filter.earliest_times``; tests check that the two agree bit for bit).

:func:`load` loads it through :mod:`problems.native` (built at install time, or at run time into
a verified per-user cache) and returns its ``jerk_passes`` function (:func:`load_once`: both
functions), or ``None`` when it can neither be loaded nor built (no C compiler), or
``JERKPLAN_JERK_KERNEL=python`` asks for the reference: the filter then runs the Python loops,
with the same results.
"""

from __future__ import annotations

import os
from pathlib import Path

from . import native
from .errors import SolverUnavailableError, UnknownNameError

_SOURCE = Path(__file__).with_name("jerk_kernel.c")

_loaded: dict[str, object] = {}


def backend() -> str:
    """``"auto"`` (C if it builds), ``"c"`` (C or an error) or ``"python"`` (the reference loop):
    what ``JERKPLAN_JERK_KERNEL`` asks for."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto").strip().lower()
    if choice not in ("auto", "c", "python"):
        raise UnknownNameError(f"JERKPLAN_JERK_KERNEL={choice!r} is unknown: use 'auto', 'c' or 'python'")
    return choice


def library_path() -> Path:
    """The cached shared library of the kernel."""
    return native.library_path(_SOURCE)


def load():
    """The kernel's ``jerk_passes`` C function, or ``None`` (see the module docstring)."""
    fns, _ = load_once()
    return None if fns is None else fns["jerk_passes"]


def load_once() -> tuple[dict | None, bool]:
    """The kernel's C functions (``jerk_passes``, ``jerk_overrun``, ``jerk_braking_envelope``,
    ``jerk_earliest_times``) or ``None``, as :func:`load` decides, and whether this call loaded
    them (the first for this setting of the variable)."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto")
    fns = _loaded.get(choice, _loaded)  # (the dict itself: not loaded yet)
    if fns is not _loaded:  # one answer per setting of the variable
        return fns, False
    _loaded[choice] = fns = _load() if backend() != "python" else None
    return fns, True


def _load():
    fns = native.functions("jerk_kernel")
    if fns is None and backend() == "c":
        raise SolverUnavailableError("JERKPLAN_JERK_KERNEL=c but the C jerk kernel could not be compiled or loaded: "
                                     + native.ORIGIN.get("jerk_kernel", "unknown reason").splitlines()[0])
    return fns
