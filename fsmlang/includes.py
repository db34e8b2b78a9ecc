"""The files a behaviour is made of: the entry file, and every file it includes, in place.

``include "common/path_formation.fsm"`` splices that file's declarations where the line
stands; the path is relative to the including file. Each file is parsed once (a second
include of it is E105) and read as UTF-8.

What may be included is bounded, so that a file cannot make ``fsmlang check`` read what its
author did not write: only regular files (no devices, FIFOs or folders), at most
:data:`MAX_BYTES` each (read no further), inside the behaviour's project — the folder of the
entry file, or the nearest folder above it that holds a ``.git`` or a ``pyproject.toml`` —
and at most :data:`MAX_INCLUDE_DEPTH` includes deep. An absolute path, or one that leaves the
project (by ``..`` or a link), is E105, and nothing of that file is read or shown. An include
not read (refused, missing, or with a syntax error) ends the check there: the names it declares
are unknown, and every use of them would be one more error.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

from fsmlang import syntax as s
from fsmlang.diagnostics import Diagnostic
from fsmlang.errors import ReadError
from fsmlang.files import NotReadable, read_bytes
from fsmlang.parser import MAX_BYTES, parse

MAX_INCLUDE_DEPTH = 32


class TooLarge(ReadError):
    """A file over :data:`MAX_BYTES` (E103 for the entry file, E105 for an include)."""


def read_source(path: str) -> str:
    """The text of a regular file of at most MAX_BYTES bytes; ReadError otherwise. A FIFO or
    a device is refused before it is opened for reading (opening a FIFO would wait)."""
    try:
        data = read_bytes(path, MAX_BYTES)
    except NotReadable as err:
        if err.strerror.startswith("larger"):
            raise TooLarge(f"{path}: larger than {MAX_BYTES:,} bytes, the limit for a controller "
                           "(split it with `include`)") from None
        raise ReadError(f"{path}: {err.strerror}") from None
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the path
        raise ReadError(f"cannot read {path}: {getattr(err, 'strerror', None) or err}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ReadError(f"{path}:{line}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})") from None


def project_root(entry: str) -> Path:
    """The folder a behaviour's includes must stay in (see the module docstring)."""
    here = Path(os.path.abspath(entry)).parent.resolve()
    for folder in (here, *here.parents):
        if (folder / ".git").exists() or (folder / "pyproject.toml").is_file():
            return folder
    return here


def _shown(p: Path) -> str:
    """A path as diagnostics name it: relative to the working folder when inside it."""
    try:
        return str(p.relative_to(Path.cwd().resolve()))
    except ValueError:
        return os.path.normpath(p)


def _nearest(path: Path) -> str:
    """A hint naming the file beside ``path`` whose name is nearest to its (a typo), if any."""
    try:
        names = [p.name for p in path.parent.iterdir() if p.suffix == ".fsm" and p.is_file()]
    except OSError:
        return ""
    close = difflib.get_close_matches(path.name, names, n=1, cutoff=0.6)
    return f"did you mean `{close[0]}` (in {_shown(path.parent)})?" if close else ""


class Includes:
    """Collects the declarations of a behaviour's files; ``sources`` maps each file read to its
    text, ``diags`` gathers the problems found on the way."""

    def __init__(self, diags: list[Diagnostic], sources: dict[str, str]):
        self.diags = diags
        self.sources = sources
        self.included: set[Path] = set()  # every file read so far, resolved
        self.root: Path | None = None
        # includes not read (refused, missing, unparsable): the names they declare are unknown,
        # so the behaviour is not checked further (every use of them would be one more error)
        self.unread = 0

    def error(self, code: str, message: str, span: s.Span, hint: str = "") -> None:
        self.diags.append(Diagnostic(code, message, span, hint))

    def unreadable(self, message: str, span: s.Span, hint: str) -> None:
        """An include not read: E105, and the behaviour is checked no further."""
        self.unread += 1
        self.error("E105", message, span, hint)

    def collect(self, path: str, text: str) -> tuple[s.Module | None, list]:
        """Parse the entry file ``path`` and return its module and its declarations with the
        includes expanded in place."""
        self.root = project_root(path)
        module, decls = self._file(path, text)
        if module is None:
            return None, []
        out = []
        # expanded without recursion: a stack of (declarations left, depth), the file's first
        stack = [(iter(decls), 0)]
        while stack:
            items, depth = stack[-1]
            decl = next(items, None)
            if decl is None:
                stack.pop()
            elif not isinstance(decl, s.Include):
                out.append(decl)
            elif depth >= MAX_INCLUDE_DEPTH:
                self.unreadable(f"includes nested more than {MAX_INCLUDE_DEPTH} deep", decl.span,
                                "include the fragments from one file instead of in a chain")
            else:
                included = self._include(decl)
                if included:
                    stack.append((iter(included), depth + 1))
        return module, out

    def _file(self, path: str, text: str) -> tuple[s.Module | None, list]:
        """One file parsed: its module and its own declarations (includes not expanded)."""
        self.sources[path] = text
        self.included.add(Path(os.path.abspath(path)).resolve())
        module, diags = parse(text, path)
        self.diags.extend(diags)
        if module is None:
            return None, []
        decls = []
        for decl in module.declarations:
            if isinstance(decl, s.Header):
                self.error("E106", "a `behavior` or `fragment` header must be the first line", decl.span,
                           "move it to the top of the file")
            else:
                decls.append(decl)
        return module, decls

    def _include(self, decl: s.Include) -> list | None:
        """The declarations of the file ``decl`` names, or None with an E105 said."""
        if "\x00" in decl.path or not decl.path.strip():
            self.unreadable("not a file name", decl.span, 'write a path like "common/part.fsm"')
            return None
        if os.path.isabs(decl.path):
            self.unreadable(f"`{decl.path}` is an absolute path", decl.span,
                            "include paths are relative to this file, inside its project")
            return None
        joined = Path(os.path.abspath(decl.span.path)).parent / decl.path
        try:
            resolved = joined.resolve()
        except (OSError, RuntimeError) as err:  # a loop of links
            self.unreadable(f"cannot follow `{decl.path}`: {err}", decl.span, "")
            return None
        if not resolved.is_relative_to(self.root):
            self.unreadable(f"`{decl.path}` is outside this behaviour's project ({_shown(self.root)})",
                            decl.span, "include only files inside the project folder")
            return None
        target = _shown(resolved)
        if resolved in self.included or target in self.sources:
            self.error("E105", f"`{decl.path}` is already included", decl.span,
                       "include each file once; remove this line")
            return None
        try:
            text = read_source(target)
        except ReadError as err:
            self.unreadable(str(err), decl.span, _nearest(joined) or "the path is relative to this file")
            return None
        module, decls = self._file(target, text)
        if module is None:
            self.unread += 1  # its syntax errors are said
            return None
        return decls
