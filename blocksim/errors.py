"""Errors a user can cause, each carrying the place in the diagram file it comes from."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Location:
    """A place in a diagram file: 1-based line and column, as editors count them."""

    file: str
    line: int = 0
    col: int = 0

    def __str__(self) -> str:
        if self.line:
            return f"{self.file}:{self.line}:{self.col}"
        return self.file


class DiagramError(Exception):
    """A mistake in a diagram (or in values given for it), reported as ``FILE:LINE:COL: error: ...``.

    The CLI prints :meth:`format` and exits with status 2; no traceback is shown.
    """

    def __init__(self, message: str, loc: Location | None = None):
        super().__init__(message)
        self.message = message
        self.loc = loc

    def format(self) -> str:
        where = f"{self.loc}: " if self.loc is not None else ""
        return f"{where}error: {self.message}"

    def __str__(self) -> str:
        return self.format()


class SimulationError(Exception):
    """A run that went wrong at run time (NaN/Inf, bad API use); the message names block, port and time."""
