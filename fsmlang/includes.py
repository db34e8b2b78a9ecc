"""The files a behaviour is made of: the entry file, and every file it includes, in place.

``include "common/path_formation.fsm"`` splices that file's declarations where the line
stands; the path is relative to the including file. Each file is parsed once (a second
include of it is E105) and read as UTF-8.
"""

from __future__ import annotations

import os
from pathlib import Path

from fsmlang import syntax as s
from fsmlang.diagnostics import Diagnostic
from fsmlang.errors import ReadError
from fsmlang.parser import parse


def read_source(path: str) -> str:
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ReadError(f"cannot read {path}: {err.strerror or err}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ReadError(f"{path}:{line}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})") from None



def _inside_cwd(p: Path) -> bool:
    try:
        p.resolve().relative_to(Path.cwd().resolve())
        return True
    except ValueError:
        return False



class Includes:
    """Collects the declarations of a behaviour's files; ``sources`` maps each file read to its
    text, ``diags`` gathers the problems found on the way."""

    def __init__(self, diags: list[Diagnostic], sources: dict[str, str]):
        self.diags = diags
        self.sources = sources
        self.included: set[Path] = set()  # every file read so far, resolved

    def error(self, code: str, message: str, span: s.Span, hint: str = "") -> None:
        self.diags.append(Diagnostic(code, message, span, hint))

    def collect(self, path: str, text: str, seen: tuple[str, ...]) -> tuple[s.Module | None, list]:
        """Parse ``path`` and return its module and its declarations with includes expanded."""
        self.sources[path] = text
        self.included.add(Path(path).resolve())
        module, diags = parse(text, path)
        self.diags.extend(diags)
        if module is None:
            return None, []
        decls = []
        for decl in module.declarations:
            if isinstance(decl, s.Header):
                self.error("E106", "a `behavior` or `fragment` header must be the first line", decl.span,
                           "move it to the top of the file")
            elif isinstance(decl, s.Include):
                joined = Path(path).parent / decl.path
                target = str(joined.resolve().relative_to(Path.cwd().resolve())) \
                    if _inside_cwd(joined) else os.path.normpath(joined)
                # compared resolved: `../x/a.fsm` from x/a.fsm is a.fsm itself, wherever the cwd is
                if target in seen or target in self.sources or joined.resolve() in self.included:
                    self.error("E105", f"`{decl.path}` is already included", decl.span,
                               "include each file once; remove this line")
                    continue
                try:
                    sub_text = read_source(target)
                except ReadError as err:
                    self.error("E105", str(err), decl.span, "the path is relative to this file")
                    continue
                _, sub = self.collect(target, sub_text, seen + (path,))
                decls.extend(sub)
            else:
                decls.append(decl)
        return module, decls
