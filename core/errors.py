"""Error types shared across the core.

One type per kind of failure, so callers (CLI, GUI) can show a clear message
without parsing text.
"""

from __future__ import annotations

from pathlib import Path


class UPGError(Exception):
    """Base class of every error the core raises on purpose."""


class InputFormatError(UPGError, ValueError):
    """A file or stream could not be parsed.

    The message always names the source (file) and, where it applies, the
    1-based line number, so the user can find the problem.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or Path, optional
        The file (or stream name) being read.
    line : int, optional
        1-based line number where the problem was found.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        self.reason = message
        self.path = str(path) if path is not None else None
        self.line = line
        where = ""
        if self.path is not None:
            where = self.path
            if line is not None:
                where += f", line {line}"
            where += ": "
        super().__init__(where + message)


class ProfileError(UPGError, ValueError):
    """A robot profile is invalid; the message names the file and the field."""


class LibraryError(UPGError):
    """A motion library could not be read or written; nothing was changed."""


class ServoBusError(UPGError):
    """The servo bus failed (port lost, servo silent, protocol error)."""


class CancelledError(UPGError):
    """Long work was cancelled by its caller."""
