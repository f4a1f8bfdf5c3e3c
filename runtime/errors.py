"""Errors a user can act on. Each carries where it happened and the exit code the commands use."""
from __future__ import annotations

EXIT_INVALID = 1  # the input was read, but a target or path fails validation
EXIT_USAGE = 2  # unreadable input or bad arguments


class UserError(Exception):
    """A problem with the user's input: printed as one line, never as a traceback."""

    def __init__(self, message: str, file: str | None = None, line: int | None = None,
                 col: int | None = None, exit_code: int = EXIT_USAGE):
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.col = col
        self.exit_code = exit_code

    def __str__(self) -> str:
        where = ":".join(str(p) for p in (self.file, self.line, self.col) if p is not None)
        return f"{where}: error: {self.message}" if where else f"error: {self.message}"
