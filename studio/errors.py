"""The project's exception hierarchy: one root, every error names what was wrong and what is allowed."""

from __future__ import annotations

import reprlib


class StudioError(Exception):
    """Root of every error the studio raises on purpose (the CLI turns these into exit code 2)."""


class DesignError(StudioError, ValueError):
    """A design value or file is invalid: names the field, the value and what is allowed."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class GeometryError(StudioError):
    """A part could not be built into a valid solid (names the part)."""


class ObjectError(StudioError):
    """An object name is unknown or a user mesh could not be imported (names the file or object)."""


class SimulationError(StudioError):
    """A physics trial diverged or could not be set up (names the step and the quantity)."""


class GraspError(StudioError):
    """A grasp could not be planned or evaluated."""


class JobCancelledError(StudioError):
    """A long job was cancelled by its caller."""



class SimulationDivergedError(SimulationError):
    """The physics left its valid range (a joint far past its stop, a body out of the world): the trial's
    verdict is `diverged`, with this message as its reason."""


#: How many characters of a bad value an error message quotes.
QUOTE_LIMIT = 40


def quote(value: object, limit: int = QUOTE_LIMIT) -> str:
    """repr() of a bad value for an error message, at most about `limit` characters.

    Safe on any input: a 50 MB list, a 400-digit integer or a list nested 1,000 deep is quoted
    by its first characters, never echoed whole and never recursed into without bound.
    """
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 3, 4, 4, 4, 4
    r.maxstring, r.maxother, r.maxlong = limit, limit, limit
    try:
        text = r.repr(value)
    except Exception:  # a repr that raises: name the type instead
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit + 3 else text[:limit] + "…"
