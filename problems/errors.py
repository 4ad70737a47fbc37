"""One exception hierarchy for the whole toolkit.

Every error a user can provoke with bad input derives from :class:`JerkplanError`, carries a
one-line message that names the offending field or cause, and is caught by the CLI, which
prints it and exits with status 2. Solver failures are *not* exceptions: they are a status on
the result (see ``formulations.result.Result``).
"""

from __future__ import annotations


class JerkplanError(Exception):
    """Base class of every error raised on purpose by jerkplan."""


class ProblemError(JerkplanError, ValueError):
    """An invalid problem description: the message names the field and what is wrong."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


class ScenarioError(JerkplanError, ValueError):
    """A scenario file that cannot be read: not TOML, unknown keys, wrong types, ..."""


class UnknownNameError(JerkplanError, KeyError):
    """An unknown formulation, solver or scenario name; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SolverUnavailableError(JerkplanError, RuntimeError):
    """A known solver whose plugin or package is not installed on this machine."""
