"""The jerk filter's passes as a small C kernel, compiled once per machine and cached.

The CasADi virtual machine evaluates the compiled passes of :mod:`problems.jerk_filter` in about
40 us at N = 300 (two passes of ~38 scalar instructions per point); the same loop in C takes a
few microseconds. ``jerk_kernel.c`` holds it, written operation for operation like the Python
specification ``jerk_filter._pass`` (tests check bit-identity against it).

:func:`load` compiles the source with the system C compiler (``cc`` or ``$CC``) into a per-user
cache (``$JERKPLAN_CACHE``, else ``$XDG_CACHE_HOME/jerkplan`` or ``~/.cache/jerkplan``), keyed by
a hash of the source, the flags and the platform, and loads it with :mod:`ctypes`. It returns
``None`` when there is no compiler, the compilation fails, or ``JERKPLAN_JERK_KERNEL=casadi`` asks
for the CasADi path: the filter then runs on the CasADi virtual machine, with the same results.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from .errors import SolverUnavailableError, UnknownNameError

_SOURCE = Path(__file__).with_name("jerk_kernel.c")
# IEEE semantics as in Python: no fast-math, no fused multiply-add contraction
_FLAGS = ["-O2", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off", "-std=c99"]

_loaded: dict[str, object] = {}


def backend() -> str:
    """``"c"`` or ``"casadi"``: what ``JERKPLAN_JERK_KERNEL`` asks for (``auto``: C if it builds)."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto").strip().lower()
    if choice not in ("auto", "c", "casadi"):
        raise UnknownNameError(f"JERKPLAN_JERK_KERNEL={choice!r} is unknown: use 'auto', 'c' or 'casadi'")
    return choice


def cache_dir() -> Path:
    """Where compiled kernels are kept."""
    if os.environ.get("JERKPLAN_CACHE"):
        return Path(os.environ["JERKPLAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jerkplan"


def _compiler() -> list[str] | None:
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cmd = shlex.split(cc)
    return cmd if cmd and shutil.which(cmd[0]) else None


def library_path() -> Path:
    """The cached shared library for this source, flags and platform."""
    key = hashlib.sha256(_SOURCE.read_bytes() + " ".join(_FLAGS).encode() + sys.platform.encode()
                         + (sysconfig.get_config_var("MULTIARCH") or "").encode()).hexdigest()[:16]
    return cache_dir() / f"jerk_kernel-{key}{'.dll' if sys.platform == 'win32' else '.so'}"


def _build(target: Path) -> bool:
    cc = _compiler()
    if cc is None:
        return False
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".jerk_kernel.", suffix=".so")
        os.close(fd)
        done = subprocess.run([*cc, *_FLAGS, str(_SOURCE), "-o", tmp, "-lm"], capture_output=True, timeout=60)
        if done.returncode != 0:
            return False
        os.replace(tmp, target)  # atomic: a concurrent process sees no file or the whole one
        return True
    except (OSError, subprocess.SubprocessError):  # no writable cache, compiler crashed, ...
        return False
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def load():
    """The kernel's ``jerk_passes`` C function, or ``None`` (see the module docstring)."""
    choice = os.environ.get("JERKPLAN_JERK_KERNEL", "auto")
    if choice in _loaded:  # one answer per setting of the variable
        return _loaded[choice]
    _loaded[choice] = fn = _load() if backend() != "casadi" else None
    return fn


def _load():
    fn = None
    try:
        path = library_path()
        if path.exists() or _build(path):
            lib = ctypes.CDLL(str(path))
            fn = lib.jerk_passes
            p = ctypes.c_void_p
            d = ctypes.c_double
            fn.argtypes = [ctypes.c_long, p, p, d, d, p, p, p, p, p, p, p, p, p, p]
            fn.restype = None
    except OSError:  # unreadable cache, a library for another platform, ...
        fn = None
    if fn is None and backend() == "c":
        raise SolverUnavailableError("JERKPLAN_JERK_KERNEL=c but the C jerk kernel could not be compiled "
                           "(no C compiler found, or it failed)")
    return fn
