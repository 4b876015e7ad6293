"""Exception types of the package: every failure a user can cause has one of these."""

from __future__ import annotations


class PatchTreeError(Exception):
    """Base class of every error the package raises on bad input or an impossible request.

    The command line prints ``str(error)`` as its single line on stderr and exits non-zero.
    """


class MeshError(PatchTreeError):
    """A mesh file or mesh arrays that cannot be used (missing, unreadable, empty, NaN, no volume...).

    The message names the file (when there is one) and the problem.
    """

    def __init__(self, problem: str, path: str | None = None):
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path else problem)


class ParameterError(PatchTreeError, ValueError):
    """A parameter out of its domain (a threshold that is not positive, an unknown solid, ...)."""


class HandError(PatchTreeError):
    """The hand model cannot be loaded or a hand request is impossible."""


class SimulationError(PatchTreeError):
    """A simulation scene cannot be built or run."""
