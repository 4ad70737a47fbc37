"""How much memory this machine can give a grid: :func:`available_bytes` and the size check
every grid passes (:func:`check_points`) before anything of its size is allocated.

The limit is ``MemAvailable`` of ``/proc/meminfo`` (the kernel's estimate of what can be
allocated without swapping), capped by an address-space limit (``RLIMIT_AS``) if one is set;
where neither can be read (not Linux) it is taken as unlimited and only the hard cap
:data:`MAX_POINTS` applies.
"""

from __future__ import annotations

import resource

from .errors import ProblemError

#: Bytes per grid point of a :class:`~problems.problem.Problem` itself: s, v_max, a_min, a_max,
#: j_min, j_max, v_limit, kappa (float64 each) and the temporaries that build them (about as many).
PROBLEM_BYTES_PER_POINT = 16 * 8
#: No grid is larger than this, whatever the memory: 2^31 - 1 is the solvers' index type (CasADi
#: casadi_int is 64-bit, but HiGHS, PIQP and the ctypes-long sizes of some plugins are not).
MAX_POINTS = 2**31 - 1


def available_bytes() -> float:
    """Bytes this process can still allocate without swapping (``inf`` if unknown)."""
    avail = float("inf")
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024.0
                    break
    except (OSError, ValueError, IndexError):
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        avail = min(avail, float(soft))
    return avail


def gib(nbytes: float) -> str:
    """``nbytes`` for a message: "3.2 GB" (decimal units, as /proc/meminfo readers expect)."""
    return f"{nbytes / 1e9:.3g} GB"


def check_points(field: str, n: int, bytes_per_point: float = PROBLEM_BYTES_PER_POINT) -> None:
    """Refuse a grid of ``n`` points that cannot fit, before allocating it: a
    :class:`~problems.errors.ProblemError` naming ``field`` (``points`` or ``s``), ``n``, the
    estimate and the memory available. Costs a read of /proc/meminfo, nothing of size ``n``."""
    if n > MAX_POINTS:
        raise ProblemError(field, f"{n} points is more than the {MAX_POINTS} any solver here can index")
    need = float(n) * bytes_per_point
    avail = available_bytes()
    if need > avail:
        raise ProblemError(field, f"{n} points need about {gib(need)} for the problem's arrays alone; "
                                  f"{gib(avail)} is available here (MemAvailable)")
