"""The errors a user can cause, one type per stage, all caught at the command line's boundary.

Every error here is about the user's input (a file, an option, an environment that lacks an
extra), never a bug of ours: ``fsmlang`` prints :meth:`FsmlangError.report` and exits with
``exit_code`` (1 a behaviour with errors or a failed run, 2 bad input). Anything else that
escapes a command is a bug and exits 3 ("internal error").
"""

from __future__ import annotations


class FsmlangError(Exception):
    """A problem with what the user gave: ``error: <message>``, exit ``exit_code``."""

    exit_code = 2

    def report(self) -> str:
        return f"error: {self}"


class UsageError(FsmlangError):
    """Bad command-line input (an option, a value, an output path)."""


class LoadError(FsmlangError):
    """A behaviour that does not load: its error diagnostics (``diagnostics``, with the source
    texts in ``sources``), or why it cannot be used (a fragment). ``str()`` is the rendered text."""

    exit_code = 1

    def __init__(self, message: str, diagnostics: list | None = None, sources: dict | None = None,
                 exit_code: int | None = None):
        super().__init__(message)
        self.diagnostics = list(diagnostics or [])
        self.sources = dict(sources or {})
        if exit_code is not None:
            self.exit_code = exit_code

    def __str__(self) -> str:
        if not self.diagnostics:
            return super().__str__()
        from fsmlang.diagnostics import render_text

        return render_text(self.diagnostics, self.sources)

    def report(self) -> str:
        if not self.diagnostics:
            return f"error: {self}"
        return f"{self}\nerror: {self.args[0]}"


class ReadError(LoadError):
    """A file that cannot be read or decoded (exit 2, not a diagnostic)."""

    exit_code = 2


__all__ = ["FsmlangError", "LoadError", "ReadError", "UsageError"]
