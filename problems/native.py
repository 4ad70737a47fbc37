"""Small C sources of jerkplan, compiled once per machine and loaded with :mod:`ctypes`.

:func:`functions` returns the named C functions of a source with their signatures set (once
per process); :func:`load_library` compiles a source file with the system C compiler (``$CC``, else Python's
own ``CC``, else ``cc``) into a per-user cache (``$JERKPLAN_CACHE``, else
``$XDG_CACHE_HOME/jerkplan`` or ``~/.cache/jerkplan``), keyed by a hash of the source, the flags
and the platform, and returns the loaded library, or ``None`` when there is no compiler or the
compilation fails: every user of it keeps a pure-Python/CasADi path for that case.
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

# IEEE semantics as in Python: no fast-math, no fused multiply-add contraction
FLAGS = ("-O2", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off", "-std=c99")


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    if os.environ.get("JERKPLAN_CACHE"):
        return Path(os.environ["JERKPLAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jerkplan"


def compiler() -> list[str] | None:
    """The C compiler command, or ``None`` if none is on the PATH."""
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cmd = shlex.split(cc)
    return cmd if cmd and shutil.which(cmd[0]) else None


def library_path(source: Path) -> Path:
    """The cached shared library for ``source``, the flags and this platform."""
    key = hashlib.sha256(source.read_bytes() + " ".join(FLAGS).encode() + sys.platform.encode()
                         + (sysconfig.get_config_var("MULTIARCH") or "").encode()).hexdigest()[:16]
    return cache_dir() / f"{source.stem}-{key}{'.dll' if sys.platform == 'win32' else '.so'}"


def _build(source: Path, target: Path) -> bool:
    cc = compiler()
    if cc is None:
        return False
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{source.stem}.", suffix=".so")
        os.close(fd)
        done = subprocess.run([*cc, *FLAGS, str(source), "-o", tmp, "-lm"], capture_output=True, timeout=60)
        if done.returncode != 0:
            return False
        os.replace(tmp, target)  # atomic: a concurrent process sees no file or the whole one
        return True
    except (OSError, subprocess.SubprocessError):  # no writable cache, compiler crashed, ...
        return False
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def load_library(source: Path) -> ctypes.CDLL | None:
    """``source`` compiled (once, then from the cache) and loaded; ``None`` if that fails."""
    try:
        path = library_path(source)
        if path.exists() or _build(source, path):
            return ctypes.CDLL(str(path))
    except OSError:  # unreadable cache, a library for another platform, ...
        pass
    return None


_FUNCTIONS: dict[tuple[Path, tuple], dict | None] = {}


def functions(source: Path, signatures: dict[str, tuple[list, object]]) -> dict | None:
    """The functions of ``source`` named in ``signatures`` (``name: (argtypes, restype)``) with
    their ctypes signatures set, or ``None`` when the library cannot be built or loaded. One
    load per source and process."""
    key = (Path(source), tuple(signatures))
    if key not in _FUNCTIONS:
        lib = load_library(Path(source))
        found = None
        if lib is not None:
            found = {}
            for name, (argtypes, restype) in signatures.items():
                fn = getattr(lib, name)
                fn.argtypes, fn.restype = argtypes, restype
                found[name] = fn
        _FUNCTIONS[key] = found
    return _FUNCTIONS[key]
