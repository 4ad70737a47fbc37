"""Solver specs: jerkplan's solver names -> the plugin or package behind each, its defaults and limits.

Each :class:`SolverSpec` says which problem classes the solver accepts, what runs it (a CasADi
``conic``/``nlpsol`` plugin, a Python package, or jerkplan's own C code), and the options that
make it quiet, accurate and non-throwing (``error_on_fail = False``: a failure is a status on the
result, not an exception). Availability is checked at the first use (:func:`casadi.has_conic` /
:func:`casadi.has_nlpsol`, the package's import spec, or the C library's build). The adapters
that run a spec on an LP/QP (:mod:`formulations.program`: one program type in, one
:class:`~formulations.program.SolverOutput` out) live in their own modules.

Two names for HiGHS: ``highs`` is CasADi's ``conic`` plugin (LP and QP, a new model per call),
``highspy`` the HiGHS Python package (LP only, its model kept between calls for warm starts).
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import casadi as ca

from problems.errors import JerkplanError, SolverUnavailableError, UnknownNameError

#: jerkplan's solver-independent solver options, translated by every adapter (see :class:`Limits`).
LIMIT_OPTIONS = ("time_limit", "max_iter")


@dataclass(frozen=True)
class Limits:
    """A wall-clock and an iteration limit on one solver call, whatever the solver.

    ``time_limit`` (seconds, wall clock) and ``max_iter`` (the solver's own iterations: simplex
    pivots, interior-point or active-set iterations, ADMM steps) are given as
    ``solver_options={"time_limit": 2.0, "max_iter": 500}`` or as ``solve(p, "qp",
    time_limit=2.0)``; :meth:`SolverSpec.build_options` maps them to each solver's option
    (:data:`_LIMIT_MAP`). A call that hits either is ``failed`` with a message naming the limit
    (:meth:`verdict`); so is one that returns after ``time_limit`` even with an answer
    (PIQP, OSQP and qpOASES through CasADi cannot be interrupted: for them the limit is
    checked after the call). ``None``: the solver's default.
    """

    time_limit: float | None = None
    max_iter: int | None = None

    def __bool__(self) -> bool:
        return self.time_limit is not None or self.max_iter is not None

    def verdict(self, success: bool, text: str, elapsed: float) -> str:
        """Which limit a call that took ``elapsed`` s and ended with ``text`` hit ("" if none)."""
        low = text.lower()
        if self.time_limit is not None and (elapsed > self.time_limit or (not success and any(
                w in low for w in ("time limit", "walltime", "cputime", "time_limit", "seconds")))):
            return f"time limit {self.time_limit:g} s reached (the call took {elapsed:.3g} s)"
        if self.max_iter is not None and not success and any(
                w in low for w in ("iteration", "iter", "nwsr", "working set")):
            return f"iteration limit {self.max_iter} reached"
        return ""


def check_limits(time_limit: Any = None, max_iter: Any = None) -> Limits:
    """Validated :class:`Limits`: ``time_limit`` a positive finite number of seconds, ``max_iter``
    a positive integer (or ``None``); anything else is a one-line error naming the field."""
    if time_limit is not None:
        if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) \
                or not math.isfinite(time_limit) or time_limit <= 0:
            raise JerkplanError(f"time_limit must be a positive finite number of seconds, got {time_limit!r}")
        time_limit = float(time_limit)
    if max_iter is not None:
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, float)) or not math.isfinite(max_iter) \
                or max_iter != int(max_iter) or max_iter < 1 or max_iter > 2**31 - 1:
            raise JerkplanError(f"max_iter must be a positive integer (at most 2^31 - 1), got {max_iter!r}")
        max_iter = int(max_iter)
    return Limits(time_limit, max_iter)


def split_limits(options: Mapping[str, Any] | None) -> tuple[dict[str, Any], Limits]:
    """``options`` without jerkplan's generic limits, and those limits, validated."""
    rest = dict(options or {})
    limits = check_limits(*(rest.pop(k, None) for k in LIMIT_OPTIONS))
    return rest, limits


def limit_keywords(options: Mapping[str, Any] | None, keys: tuple[str, ...] = ("time_limit",)) -> dict[str, Any]:
    """The generic limits ``keys`` present in ``options``, as keywords for a nested
    :func:`formulations.solve` (the NLP's LP start: its wall clock, not its iteration count,
    is the NLP's; a pivot is not an Ipopt iteration)."""
    return {k: v for k, v in dict(options or {}).items() if k in keys and v is not None}


def _limit_map(name: str, limits: Limits) -> dict[str, Any]:
    """Solver ``name``'s own options for ``limits`` (CasADi option dictionaries)."""
    t, k = limits.time_limit, limits.max_iter
    if name == "ipopt":
        return {"ipopt": {**({"max_wall_time": t} if t else {}), **({"max_iter": k} if k else {})}}
    if name == "highs":
        return {"highs": {**({"time_limit": t} if t else {}),
                          **({"simplex_iteration_limit": k, "ipm_iteration_limit": k, "qp_iteration_limit": k}
                             if k else {})}}
    if name == "highspy":  # flat HiGHS options (formulations.highs_direct)
        return {**({"time_limit": t} if t else {}), **({"simplex_iteration_limit": k} if k else {})}
    if name == "clp":  # ClpMaxWallSeconds, ClpMaxNumIteration (ClpParameters.hpp)
        return {"clp": {**({"MaxWallSeconds": t} if t else {}), **({"MaxNumIteration": k} if k else {})}}
    if name == "qpoases":  # CPUtime (CPU seconds): passed, but the sparse solver did not stop on it here
        return {**({"CPUtime": t} if t else {}), **({"nWSR": k} if k else {})}
    if name == "piqp":  # no time option: checked after the call
        return {"piqp": {"max_iter": k}} if k else {}
    if name == "osqp":  # CasADi's OSQP is built without its time_limit: checked after the call
        return {"osqp": {"max_iter": k}} if k else {}
    if name == "hpipm":  # no time option: checked after the call
        return {"hpipm": {"iter_max": k}} if k else {}
    if name == "fatrop":  # no time option through CasADi: checked after the call
        return {"fatrop": {"max_iter": k}} if k else {}
    if name == "proxqp":  # ProxQP settings by name (formulations.proxsuite_direct); no time option
        return {"max_iter": k} if k else {}
    if name in ("banded_ipm", "banded_simplex"):  # the C solvers' own cap and deadline
        return {**({"time_limit": t} if t else {}), **({"max_iter": k} if k else {})}
    raise AssertionError(f"no limit mapping for solver {name!r}")


@dataclass(frozen=True)
class SolverSpec:
    """How to run one solver: what runs it, on which problem classes, with which defaults.

    Attributes
    ----------
    name : str
        jerkplan's name for it (CLI ``--solver``).
    plugin : str
        The CasADi plugin (``conic`` or ``nlpsol``), the Python package (``python``) or the
        module of jerkplan's C solver (``native``).
    interface : str
        ``"conic"`` (a CasADi LP/QP plugin), ``"nlpsol"`` (a CasADi NLP plugin), ``"python"``
        (a solver with its own Python package, e.g. highspy; ``plugin`` is the package name) or
        ``"native"`` (jerkplan's own C solver, compiled on first use).
    classes : frozenset of str
        Problem classes it accepts: ``"lp"``, ``"qp"``, ``"nlp"``.
    options : dict
        Default CasADi options; ``lp_options`` are added for linear programs.
    """

    name: str
    plugin: str
    interface: str
    classes: frozenset
    options: Mapping[str, Any] = field(default_factory=dict)
    lp_options: Mapping[str, Any] = field(default_factory=dict)
    noisy: bool = False  # prints banners/logs that no option turns off: muted around its calls
    note: str = ""

    @property
    def install(self) -> str:
        """How to get this solver where it is missing (``jerkplan solvers``)."""
        if self.interface == "python":
            return f"pip install {self.plugin} (a dependency of jerkplan: pip install -e . installs it)"
        if self.interface == "native":
            return "needs a C compiler (cc, or $CC): e.g. apt-get install gcc, then make native"
        return "bundled with CasADi: pip install --force-reinstall 'casadi>=3.6.5'"

    def available(self) -> bool:
        """Whether the plugin, package or C library loads on this machine."""
        return _has_plugin(self.interface, self.plugin)

    def build_options(self, problem_class: str, user: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Options for a problem of class ``problem_class``, user options last (they win); jerkplan's
        generic ``time_limit`` and ``max_iter`` (:class:`Limits`) become the solver's own."""
        user, limits = split_limits(user)
        opts: dict[str, Any] = {"error_on_fail": False}
        opts.update(_deep_copy(self.options))
        if problem_class == "lp":
            _merge(opts, self.lp_options)
        if limits:
            _merge(opts, _limit_map(self.name, limits))
        if user:
            _merge(opts, user)
        return opts

    def native_options(self, problem_class: str, user: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], Limits]:
        """For adapters that take flat options of their own (highspy, the C solvers): the user's
        options with the limits mapped in (user options win), and the limits."""
        user, limits = split_limits(user)
        return {**_limit_map(self.name, limits), **user}, limits


def _deep_copy(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (_deep_copy(v) if isinstance(v, Mapping) else v) for k, v in d.items()}


def _merge(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = _deep_copy(v) if isinstance(v, Mapping) else v


_AVAILABLE: dict[tuple[str, str], bool] = {}


@contextlib.contextmanager
def quiet_output(enabled: bool = True):
    """Mute a solver that prints on its own: CasADi's Python stream and file descriptors 1, 2."""
    if not enabled:
        yield
        return
    import io
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = []
    with open(os.devnull, "w") as null, contextlib.redirect_stdout(io.StringIO()):
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(null.fileno(), fd)
            except OSError:
                pass
        try:
            yield
        finally:
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


def _has_plugin(interface: str, plugin: str) -> bool:
    key = (interface, plugin)
    if key not in _AVAILABLE:
        if interface == "python":  # a solver with its own Python package, not a CasADi plugin
            import importlib.util

            _AVAILABLE[key] = importlib.util.find_spec(plugin) is not None
        elif interface == "native":  # jerkplan's own C code (module formulations.<plugin>): where it compiles
            import importlib

            _AVAILABLE[key] = importlib.import_module(f"{__package__}.{plugin}").available()
        else:
            with quiet_output():
                _AVAILABLE[key] = bool(ca.has_conic(plugin) if interface == "conic" else ca.has_nlpsol(plugin))
    return _AVAILABLE[key]


_QUIET_IPOPT = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}}

SOLVERS: dict[str, SolverSpec] = {
    spec.name: spec
    for spec in (
        SolverSpec(
            "highs", "highs", "conic", frozenset({"lp", "qp"}),
            {"highs": {"output_flag": False, "primal_feasibility_tolerance": 1e-9,
                       "dual_feasibility_tolerance": 1e-9}},
            note="HiGHS simplex (LP) / active set (QP), bundled with CasADi",
        ),
        SolverSpec(
            "highspy", "highspy", "python", frozenset({"lp"}),
            {}, note="HiGHS dual simplex through highspy, model kept alive between solves (warm starts)",
        ),
        SolverSpec(
            "banded_ipm", "banded_ipm", "native", frozenset({"lp", "qp"}),
            {}, note="jerkplan's Mehrotra interior point on the LP's and QP's banded structure (C, compiled once here)",
        ),
        SolverSpec(
            "banded_simplex", "banded_simplex", "native", frozenset({"lp"}),
            {}, note="jerkplan's dual simplex on the LP's banded bases (C); re-solves warm from its last basis",
        ),
        SolverSpec(
            "piqp", "piqp", "conic", frozenset({"lp", "qp"}),
            {"piqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-10,
                      "max_iter": 1000}},
            note="PIQP proximal interior point, bundled with CasADi",
        ),
        SolverSpec(
            "clp", "clp", "conic", frozenset({"lp"}),
            # CLP's default 1e-7 on scaled rows leaves the exact jerk 3e-4 m/s^3 over its limit on
            # the paper's road (the verdict then fails it); 1e-10 meets it to 2e-13
            {"clp": {"PrimalTolerance": 1e-10, "DualTolerance": 1e-10}}, noisy=True,
            note="COIN-OR CLP simplex (LP only), bundled with CasADi",
        ),
        SolverSpec(
            "qpoases", "qpoases", "conic", frozenset({"lp", "qp"}),
            {"printLevel": "none", "sparse": True, "schur": False, "max_schur": 100,
             "nWSR": 100000, "error_on_fail": False},
            lp_options={"hessian_type": "zero"}, noisy=True,
            note="qpOASES online active set (sparse), bundled with CasADi",
        ),
        SolverSpec(
            "osqp", "osqp", "conic", frozenset({"qp"}),
            {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 200000,
                      "polish": True}, "warm_start_primal": True},
            note="OSQP first-order ADMM (QP only: it does not converge on the LP)",
        ),
        # solver peers (issue 14): structure-exploiting OCP solvers and ProxQP, on the LP and the QP
        SolverSpec(
            "hpipm", "hpipm", "conic", frozenset({"lp", "qp"}),
            # HPIPM's own defaults stop at residuals 1e-6 (LP objective 3e-8 off); at 1e-8 the LP
            # is within 1e-9 of HiGHS in 34 iterations; 1e-10 is not reached in 200
            {"hpipm": {"mode": "robust", "iter_max": 200, "res_g_max": 1e-8, "res_b_max": 1e-8,
                       "res_d_max": 1e-8, "res_m_max": 1e-8}},
            note="HPIPM Riccati-based interior point on the stage-wise form (formulations/stagewise.py), "
                 "bundled with CasADi",
        ),
        SolverSpec(
            "fatrop", "fatrop", "nlpsol", frozenset({"lp", "qp"}),
            {"print_time": False, "fatrop": {"print_level": 0, "tol": 1e-10}},
            noisy=True,  # prints its structure detection and banner on stdout
            note="FATROP structure-exploiting interior point (an NLP solver) on the stage-wise form, "
                 "bundled with CasADi",
        ),
        SolverSpec(
            "proxqp", "proxsuite", "python", frozenset({"lp", "qp"}),
            {"eps_abs": 1e-9, "eps_rel": 0.0, "eps_primal_inf": 1e-12, "eps_dual_inf": 1e-12, "max_iter": 10000},
            note="ProxQP proximal augmented Lagrangian, sparse backend (pip proxsuite; extra 'peers')",
        ),
        SolverSpec(
            "ipopt", "ipopt", "nlpsol", frozenset({"nlp"}),
            {**_QUIET_IPOPT, "ipopt": {**_QUIET_IPOPT["ipopt"], "tol": 1e-10, "constr_viol_tol": 1e-10,
                                         "max_iter": 3000, "mu_strategy": "adaptive", "mu_oracle": "probing",
                                         # Ipopt's default (1) spends an extra MUMPS back-solve and residual
                                         # on every linear solve; with 0 it refines only when the residual
                                         # check asks for it. Same iterations and optima (six scenarios, and
                                         # within 1e-12 on ~3700 random problems); nlp on "normal", N = 300:
                                         # Ipopt call 20.7 -> 18.5 ms (35.0 -> 29.9 ms on the [b, a, v] form).
                                         "min_refinement_steps": 0}},
            noisy=True,  # warns on stderr about fixed variables at a stop ("overconstrained")
            note="Ipopt interior point with exact Hessian from CasADi, bundled with CasADi",
        ),
    )
}


def solver_spec(name: str, problem_class: str) -> SolverSpec:
    """The spec of solver ``name`` for a problem of class ``problem_class`` (``"lp"``, ``"qp"``, ``"nlp"``).

    Raises
    ------
    UnknownNameError
        Unknown name, or a solver that does not accept ``problem_class``; the message lists valid ones.
    SolverUnavailableError
        The plugin is not installed on this machine.
    """
    valid = [n for n, s in SOLVERS.items() if problem_class in s.classes]
    spec = SOLVERS.get(name)
    if spec is None or problem_class not in spec.classes:
        what = "unknown solver" if spec is None else f"solver {name!r} does not accept {problem_class.upper()} problems;"
        raise UnknownNameError(
            f"{what} {name!r} for a {problem_class.upper()}: choose one of {', '.join(valid)}"
            if spec is None else f"{what} choose one of {', '.join(valid)}"
        )
    if not spec.available():
        need = {
            "python": f"solver {name!r} needs the Python package {spec.plugin!r}: pip install {spec.plugin}, or choose "
                      f"one of ",
            "native": f"solver {name!r} is compiled on first use and needs a C compiler (cc, or $CC), which was not "
                      f"found or failed; install one or choose one of ",
        }.get(spec.interface, f"solver {name!r} needs the CasADi plugin {spec.plugin!r}, which does not load here; "
                              f"reinstall casadi (pip install --force-reinstall casadi) or choose one of ")
        raise SolverUnavailableError(need + ", ".join(n for n in valid if SOLVERS[n].available()))
    return spec
