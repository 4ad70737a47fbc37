"""Solver adapters: jerkplan's solver names -> CasADi plugins, with their quirks and defaults.

Each entry says which problem classes the solver accepts, the CasADi plugin behind it, and the
options that make it quiet, accurate and non-throwing (``error_on_fail = False``: a failure is
a status on the result, not an exception). Availability is checked with
:func:`casadi.has_conic` / :func:`casadi.has_nlpsol` at the first use.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import casadi as ca

from problems.errors import SolverUnavailableError, UnknownNameError


@dataclass(frozen=True)
class SolverSpec:
    """How to run one solver through CasADi.

    Attributes
    ----------
    name : str
        jerkplan's name for it (CLI ``--solver``).
    plugin : str
        The CasADi plugin (``conic`` or ``nlpsol``).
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

    def available(self) -> bool:
        """Whether the CasADi plugin loads on this machine."""
        return _has_plugin(self.interface, self.plugin)

    def build_options(self, klass: str, user: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Options for a problem of class ``klass``, user options last (they win)."""
        opts: dict[str, Any] = {"error_on_fail": False}
        opts.update(_deep_copy(self.options))
        if klass == "lp":
            _merge(opts, self.lp_options)
        if user:
            _merge(opts, user)
        return opts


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
            {}, noisy=True,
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


def solver_spec(name: str, klass: str) -> SolverSpec:
    """The adapter for solver ``name`` on a problem of class ``klass``.

    Raises
    ------
    UnknownNameError
        Unknown name, or a solver that does not accept ``klass``; the message lists valid ones.
    SolverUnavailableError
        The plugin is not installed on this machine.
    """
    valid = [n for n, s in SOLVERS.items() if klass in s.classes]
    spec = SOLVERS.get(name)
    if spec is None or klass not in spec.classes:
        what = "unknown solver" if spec is None else f"solver {name!r} does not accept {klass.upper()} problems;"
        raise UnknownNameError(
            f"{what} {name!r} for a {klass.upper()}: choose one of {', '.join(valid)}"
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
