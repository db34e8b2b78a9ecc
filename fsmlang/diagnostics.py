"""Diagnostics are data: a stable code, a severity, a span, a message and a hint.

Checks only append ``Diagnostic`` objects; the reporters at the bottom of this module print them
as text (``path:line:col: CODE message`` with the source line, a caret and a ``help:`` line),
JSON or SARIF 2.1.0. ``CODES`` is the one table of every code, which the README reproduces.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from fsmlang.syntax import Span


@dataclass(frozen=True)
class Code:
    code: str
    severity: str  # "error" | "warning"
    title: str


_TABLE = [
    # syntax and files
    ("E100", "error", "unexpected character"),
    ("E101", "error", "unexpected token"),
    ("E102", "error", "unexpected end of file"),
    ("E103", "error", "file too large"),
    ("E104", "error", "nested too deeply"),
    ("E105", "error", "included file missing or included twice"),
    ("E106", "error", "missing or misplaced `behavior` header"),
    # names
    ("E200", "error", "undefined state"),
    ("E201", "error", "duplicate state"),
    ("E202", "error", "duplicate transition label"),
    ("E203", "error", "duplicate name"),
    ("E204", "error", "undefined name"),
    ("E205", "error", "unknown colour"),
    ("E206", "error", "unknown primitive"),
    ("E207", "error", "unknown or repeated argument"),
    ("E208", "error", "cannot assign to this name"),
    ("E209", "error", "unknown type"),
    ("E210", "error", "more than one message layout"),
    ("E211", "error", "duplicate message field or enum member"),
    ("E212", "error", "state says something twice"),
    ("E213", "error", "definition or action block uses itself"),
    ("E214", "error", "definition or action block expands too far"),
    # graph structure
    ("E300", "error", "no initial state"),
    ("E301", "error", "more than one initial state"),
    ("W302", "warning", "unreachable state"),
    ("E303", "error", "non-terminal state with no way out"),
    ("W304", "warning", "transition shadowed by an earlier unconditional one"),
    ("E305", "error", "terminal state with outgoing transitions"),
    ("E306", "error", "declared twice (`stop`, `every tick`)"),
    # types and units
    ("E400", "error", "operands of incompatible types"),
    ("E401", "error", "comparison of incompatible types"),
    ("E402", "error", "wrong number of arguments"),
    ("E403", "error", "argument of the wrong type"),
    ("E404", "error", "guard is not a boolean"),
    ("E405", "error", "motion is not a vector"),
    ("E406", "error", "LED is not a colour"),
    ("E407", "error", "assigned value of the wrong type"),
    ("E408", "error", "value must be a constant"),
    ("E409", "error", "condition is not a boolean"),
    ("E410", "error", "message value used where it has no meaning"),
    ("E411", "error", "number out of range"),
    ("E412", "error", "a swarm metric and a robot's value mixed"),
    # message layout
    ("E500", "error", "message fields overlap"),
    ("E501", "error", "message field past the layout's size"),
    ("E502", "error", "value does not fit the message field"),
    ("E503", "error", "invalid message layout size"),
    ("W504", "warning", "message field written but never read"),
    ("W505", "warning", "message field read but never written"),
    ("E506", "error", "invalid bit position"),
    # unused and look-alike
    ("W600", "warning", "unused parameter"),
    ("W601", "warning", "unused variable"),
    ("W602", "warning", "two states show the same LED colour"),
    ("W603", "warning", "unused definition or action block"),
]

CODES: dict[str, Code] = {c: Code(c, s, t) for c, s, t in _TABLE}


@dataclass(frozen=True)
class Diagnostic:
    code: str
    message: str
    span: Span
    hint: str = ""

    @property
    def severity(self) -> str:
        return CODES[self.code].severity

    def to_json(self) -> dict:
        s = self.span
        return {
            "path": s.path,
            "line": s.line,
            "column": s.column,
            "end_line": s.end_line,
            "end_column": s.end_column,
            "code": self.code,
            "severity": self.severity,
            "message": self.message,
            "hint": self.hint,
        }


def source_lines(text: str) -> list[str]:
    """The lines as the parser counts them: split at "\n" only (not at "\r", form feeds or U+2028,
    as ``str.splitlines`` would), without a CRLF's "\r"."""
    lines = text.split("\n")
    if len(lines) > 1 and lines[-1] == "":
        lines.pop()
    return [line[:-1] if line.endswith("\r") else line for line in lines]


def has_errors(diagnostics) -> bool:
    return any(d.severity == "error" for d in diagnostics)


# ---- reporters --------------------------------------------------------------------------------


def render_text(diagnostics: list[Diagnostic], sources: dict[str, str], colour: bool = False) -> str:
    out = []
    split: dict[str, list[str]] = {}  # each file's lines, split once however many diagnostics
    for d in diagnostics:
        s = d.span
        out.append(f"{s.path}:{s.line}:{s.column}: {d.code} {d.message}")
        if s.path not in split:
            split[s.path] = source_lines(sources.get(s.path, ""))
        lines = split[s.path]
        if 1 <= s.line <= len(lines):
            text = lines[s.line - 1].expandtabs(1)
            if len(text) > 200:  # a generated one-line file: show the neighbourhood only
                start = max(0, s.column - 60)
                text, shift = text[start : start + 160], start
            else:
                shift = 0
            width = (s.end_column - s.column) if s.end_line == s.line else len(text) - s.column + 1
            width = max(1, min(width, len(text) - (s.column - 1 - shift) if text else 1))
            gutter = f"{s.line:>4} | "
            out.append(gutter + text)
            out.append(" " * (len(gutter) + s.column - 1 - shift) + "^" * width)
        if d.hint:
            out.append(f"  help: {d.hint}")
    errors = sum(d.severity == "error" for d in diagnostics)
    warnings = len(diagnostics) - errors
    if diagnostics:
        out.append(f"{errors} error{'s' * (errors != 1)}, {warnings} warning{'s' * (warnings != 1)}")
    return "\n".join(out)


def render_json(diagnostics: list[Diagnostic]) -> str:
    return json.dumps([d.to_json() for d in diagnostics], indent=2)


def render_sarif(diagnostics: list[Diagnostic], version: str) -> str:
    used = sorted({d.code for d in diagnostics})
    rules = [
        {"id": c, "shortDescription": {"text": CODES[c].title},
         "defaultConfiguration": {"level": CODES[c].severity}}
        for c in used
    ]
    results = []
    for d in diagnostics:
        s = d.span
        results.append({
            "ruleId": d.code,
            "ruleIndex": used.index(d.code),
            "level": d.severity,
            "message": {"text": d.message + (f" (help: {d.hint})" if d.hint else "")},
            "locations": [{"physicalLocation": {
                "artifactLocation": {"uri": s.path},
                "region": {"startLine": s.line, "startColumn": s.column,
                           "endLine": s.end_line, "endColumn": s.end_column},
            }}],
        })
    doc = {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{"tool": {"driver": {"name": "fsmlang", "version": version, "rules": rules}},
                  "results": results}],
    }
    return json.dumps(doc, indent=2)


def _github_escape(text: str, property_: bool = False) -> str:
    text = text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")
    return text.replace(":", "%3A").replace(",", "%2C") if property_ else text


def render_github(diagnostics: list[Diagnostic]) -> str:
    """GitHub Actions workflow commands: one ``::error``/``::warning`` line per diagnostic, which
    the Actions log turns into an annotation on the file and line."""
    lines = []
    for d in diagnostics:
        s = d.span
        where = ",".join(f"{k}={_github_escape(str(v), True)}" for k, v in (
            ("file", s.path), ("line", s.line), ("col", s.column), ("endLine", s.end_line),
            ("endColumn", s.end_column), ("title", f"{d.code} {CODES[d.code].title}")))
        message = d.message + (f" (help: {d.hint})" if d.hint else "")
        lines.append(f"::{'error' if d.severity == 'error' else 'warning'} {where}::{_github_escape(message)}")
    return "\n".join(lines)
