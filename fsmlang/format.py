"""`fsmlang fmt`: one canonical layout for .fsm files.

The formatter works on the lexer's token stream (the parser's own tokens, with the comments and
``;`` that the grammar ignores recovered from the gaps between them) and the brace depth, not on
the syntax tree, so a construct added to the grammar later mostly formats without changes here.
What it needs to know about the grammar (which tokens start a statement, which keywords take a
``(``) it reads from the grammar's rules. The layout:

* **Line breaks are the author's.** A statement or expression written over several lines keeps
  its breaks (long expressions are never re-wrapped); blank lines are kept, at most one in a
  row, none at the start of a block or of the file, none before a ``}``.
* **One statement per line.** Two statements on one line without ``;`` between them are split.
  Statements joined by ``;`` on one line stay on that line (``a = 1; b = 2``: the author's way
  of grouping small assignments); a ``;`` anywhere else (at the end of a line, doubled, before
  ``}``) is dropped.
* **Braces.** A block written on one line stays on one line, ``{ led red }``; any other block
  opens at the end of its header's line (a ``{`` on its own line moves up) and closes with ``}``
  on a line of its own; the ``else`` after such a ``}`` joins it (``} else {``); an empty block
  is ``{}``.
* **Indentation.** Two spaces per block, counted from the statement that opens it (or from its
  ``then {`` line). A continuation
  line (a line of a statement after its first) is indented:
  inside an open ``(`` or ``[``, one column after it (a ``(`` that ends its line: the line's
  indent + 4); a line starting a ``when`` clause or a ``then {`` effect: the statement's indent
  + 2; a line starting an expression's ``then``: under the ``if`` it belongs to on the line
  above; otherwise under the first token after the first ``=``, ``+=``, ``-=``, ``led``,
  ``move``, ``when`` or ``if`` of the statement's first line (or of its ``when`` line); failing
  all that, that line's indent + 2.
* **Spacing.** One space between tokens, around every binary operator (``+ - * / == != < <=
  > >= = += -= -> | @ and or``) and after ``,`` ``:`` ``;``; none inside ``( )`` and ``[ ]``,
  none before ``, : ; ) ]``, none around ``.``, none after a unary ``-``, none between a name
  and its ``(`` or ``[``. ``in  cm`` becomes ``in cm``.
* **Doc strings** ending consecutive one-line statements of the same kind (``param`` after
  ``param``, ``var`` after ``var``, message fields) are aligned two columns after the longest of
  them; a line more than 16 characters longer than the middle one of the group keeps one space.
* **Comments stay where they stand**: an end-of-line comment on its line, two spaces after the
  code; an own-line comment between the same statements, indented as the line after it.

The result is idempotent, and the formatter checks that it changed no token (only whitespace
and redundant ``;``) before it writes anything.
"""

from __future__ import annotations

import argparse
import bisect
import difflib
import functools
import os
import re
import statistics
import sys
import tempfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from lark.exceptions import UnexpectedInput

from fsmlang.builder import ReadError, read_source
from fsmlang.parser import MAX_BYTES, MAX_DEPTH, _parser, parse

COMMENT, SEMI = "COMMENT", "SEMICOLON"
# Tokens after which a statement may end (values, closing brackets).
END_TYPES = frozenset({"NAME", "QUANTITY", "INT", "STRING", "TRUE", "FALSE", "RPAR", "RSQB", "UNIT_NAME"})
# Tokens whose next token begins an expression that continuation lines align with.
INTRODUCERS = frozenset({"=", "+=", "-=", "led", "move", "when", "if"})
DOC_GAP = 2  # spaces between the longest aligned line and its doc string
DOC_OUTLIER = 16
_GAP = re.compile(r"[ \t\f\r\n]+|#[^\n]*|;")


class FormatError(Exception):
    """The text cannot be formatted (a syntax error); the message is one line."""


@dataclass(frozen=True, slots=True)
class Tok:
    type: str
    value: str
    pos: int
    line: int
    end_line: int


# ---- what the grammar says ------------------------------------------------------------------


@dataclass(frozen=True)
class _Grammar:
    statement_first: frozenset[str]  # terminals a statement can start with
    keyword_starts: frozenset[str]  # ... that only ever start a statement
    callable_keywords: frozenset[str]  # keywords directly followed by "(" (enum)


@functools.cache
def grammar() -> _Grammar:
    rules = _parser().rules
    first: dict[str, set[str]] = defaultdict(set)
    nullable: set[str] = set()
    changed = True
    while changed:
        changed = False
        for rule in rules:
            origin = rule.origin.name
            empty = True
            for sym in rule.expansion:
                add = {sym.name} if sym.is_term else first[sym.name]
                if not add <= first[origin]:
                    first[origin] |= add
                    changed = True
                if sym.is_term or sym.name not in nullable:
                    empty = False
                    break
            if empty and origin not in nullable:
                nullable.add(origin)
                changed = True
    # Statements: what `start` is made of, and the elements repeated right inside a `{`.
    repeated = {r.origin.name: r.expansion[0].name for r in rules
                if r.origin.name.startswith("__") and len(r.expansion) == 1 and not r.expansion[0].is_term}
    statements: set[str] = set()
    callable_keywords: set[str] = set()
    for rule in rules:
        exp = rule.expansion
        for i, sym in enumerate(exp):
            if rule.origin.name == "start" and not sym.is_term:
                statements.add(repeated.get(sym.name, sym.name))
            if i and exp[i - 1].name == "LBRACE" and sym.name in repeated:
                statements.add(repeated[sym.name])
            if i and sym.name == "LPAR" and exp[i - 1].is_term and exp[i - 1].name != "NAME":
                callable_keywords.add(exp[i - 1].name)
    stmt_first = set().union(*(first[n] for n in statements))
    expr_first = first["expr"]
    return _Grammar(frozenset(stmt_first), frozenset(stmt_first - expr_first - {"NAME"}),
                    frozenset(callable_keywords))


# ---- tokens ---------------------------------------------------------------------------------


def _check_syntax(text: str, path: str) -> None:
    module, diags = parse(text, path)
    if module is None:
        d = diags[0]
        s = d.span
        raise FormatError(f"{s.path}:{s.line}:{s.column}: {d.code} {d.message}"
                          + (f" (help: {d.hint})" if d.hint else ""))


def tokens(text: str) -> list[Tok]:
    """Every token of ``text`` in order, comments and ``;`` included (the text must parse)."""
    starts = [0] + [m.end() for m in re.finditer("\n", text)]

    def line_of(pos: int) -> int:
        return bisect.bisect_right(starts, pos)

    out: list[Tok] = []

    def gap(start: int, end: int) -> None:
        pos = start
        while pos < end:
            m = _GAP.match(text, pos, end)
            if m is None:  # only whitespace, comments and `;` lie between tokens
                raise FormatError(f"unexpected text at offset {pos}")
            value = m.group()
            if value == ";":
                out.append(Tok(SEMI, ";", pos, line_of(pos), line_of(pos)))
            elif value.startswith("#"):
                out.append(Tok(COMMENT, value.rstrip(), pos, line_of(pos), line_of(pos)))
            pos = m.end()

    pos = 0
    interactive = _parser().parse_interactive(text)
    for tok in interactive.iter_parse():
        gap(pos, tok.start_pos)
        out.append(Tok(tok.type, tok.value, tok.start_pos, tok.line, tok.end_line))
        pos = tok.end_pos
    interactive.feed_eof()  # an unfinished text is a syntax error too
    gap(pos, len(text))
    return out


def _significant(toks: list[Tok]) -> list[tuple[str, str]]:
    """What must not change: the tokens, comments and all, less ``;`` and inner spacing."""
    return [(t.type, " ".join(t.value.split()) if t.type == "UNIT_NAME" else t.value)
            for t in toks if t.type != SEMI]


# ---- layout ---------------------------------------------------------------------------------


@dataclass
class _Line:
    items: list[Tok]
    blank_before: bool = False
    indent: int = 0
    text: str = ""
    cols: list[int] | None = None  # the column of each item once laid out

    @property
    def code(self) -> list[Tok]:
        return [t for t in self.items if t.type not in (COMMENT, SEMI)]

    @property
    def comment_only(self) -> bool:
        return self.items[0].type == COMMENT


def format_text(text: str, path: str = "<text>") -> str:
    """The canonical layout of ``text``. Raises ``FormatError`` when it does not parse."""
    if len(text) > MAX_BYTES or text.count("(") > MAX_DEPTH:
        _check_syntax(text, path)  # the parser's limits first: they refuse before parsing
    try:
        toks = tokens(text)
    except UnexpectedInput:
        _check_syntax(text, path)  # raises, with the diagnostic `fsmlang check` gives
        raise FormatError(f"{path}: syntax error") from None
    out = _Layout(toks).text()
    if _significant(tokens(out)) != _significant(toks):  # a bug here must never reach a file
        raise FormatError("internal error: formatting would change the tokens; the file is left as it is")
    return out


class _Layout:
    def __init__(self, toks: list[Tok]):
        self.g = grammar()
        self.toks = toks
        self.code = [t for t in toks if t.type not in (COMMENT, SEMI)]
        self.index = {id(t): i for i, t in enumerate(self.code)}
        self._statements()
        self._blocks()

    def at(self, t: Tok) -> int | None:
        return self.index.get(id(t))

    def _statements(self) -> None:
        """Which code tokens start a statement, and which follow a `;`."""
        code, g = self.code, self.g
        self.starts = starts = [False] * len(code)
        depth = 0
        for i, t in enumerate(code):
            prev = code[i - 1] if i else None
            if prev is None or (depth == 0 and t.type in g.statement_first and (
                    t.type in g.keyword_starts or prev.type in ("LBRACE", "RBRACE") or prev.type in END_TYPES)):
                starts[i] = True
            if t.type in ("LPAR", "LSQB"):
                depth += 1
            elif t.type in ("RPAR", "RSQB"):
                depth = max(depth - 1, 0)
        self.semi_before = [False] * len(code)
        last = -1
        for t in self.toks:
            if t.type == SEMI and 0 <= last < len(code) - 1:
                self.semi_before[last + 1] = True
            elif t.type not in (COMMENT, SEMI):
                last = self.index[id(t)]

    def juxtaposed(self, i: int) -> bool:
        """A statement on the line of the one before it, with no `;` between them."""
        code = self.code
        return (i > 0 and self.starts[i] and code[i - 1].type != "LBRACE" and not self.semi_before[i]
                and code[i].line == code[i - 1].end_line)

    def _blocks(self) -> None:
        """Brace pairs, and whether each block is laid out over several lines."""
        code = self.code
        comments = [t.pos for t in self.toks if t.type == COMMENT]
        pairs, stack = [], []
        for i, t in enumerate(code):
            if t.type == "LBRACE":
                stack.append(i)
            elif t.type == "RBRACE" and stack:
                pairs.append((stack.pop(), i))
        self.split: dict[int, bool] = {}
        for j, k in pairs:
            commented = any(code[j].pos < p < code[k].pos for p in comments)
            split = commented or (k > j + 1 and (code[j].line != code[k].line
                                                 or any(self.juxtaposed(i) for i in range(j + 1, k))))
            self.split[j] = self.split[k] = split

    # ---- lines ----------------------------------------------------------------------------------
    def _break(self, prev: Tok, t: Tok) -> tuple[bool, bool]:
        """Whether ``t`` starts a new output line, and whether a blank line comes before it."""
        blank = t.line - prev.end_line >= 2
        i, p = self.at(t), self.at(prev)
        if prev.type == COMMENT:
            return True, blank and t.type != "RBRACE"
        if t.type == COMMENT:
            if t.line == prev.end_line:
                return False, False
            return True, blank and prev.type != "LBRACE"
        if prev.type == "LBRACE" and self.split.get(p):
            return True, False
        if t.type == "RBRACE" and self.split.get(i):
            return True, False
        if t.type == "RBRACE" and prev.type == "LBRACE":
            return False, False  # an empty block: {}
        if t.type == "ELSE" and prev.type == "RBRACE" and self.split.get(p):
            return False, False
        if prev.type == "RBRACE" and self.split.get(p):
            return True, blank
        if t.type == "LBRACE":
            return False, False
        if t.line != prev.end_line:
            return True, blank
        return self.juxtaposed(i), False

    def lines(self) -> list[_Line]:
        lines: list[_Line] = []
        prev: Tok | None = None
        semi = False
        for t in self.toks:
            if t.type == SEMI:
                semi = True
                continue
            newline, blank = (True, False) if prev is None else self._break(prev, t)
            if newline:
                lines.append(_Line([t], blank_before=blank))
            else:
                i = self.at(t)
                if semi and i is not None and self.starts[i] and prev.type not in (COMMENT, "LBRACE"):
                    lines[-1].items.append(Tok(SEMI, ";", prev.pos, prev.line, prev.line))
                lines[-1].items.append(t)
            semi, prev = False, t
        return lines

    def spaced(self, a: Tok, b: Tok) -> bool:
        """Whether a space separates tokens ``a`` and ``b`` on one line."""
        if b.value in (",", ")", "]", ":", ".", ";"):
            return False
        if a.value in ("(", "[", "."):
            return False
        if b.value in ("(", "[") and (a.type == "NAME" or a.type in self.g.callable_keywords):
            return False
        if a.value == "-":
            i = self.at(a)
            if i is not None and (i == 0 or self.code[i - 1].type not in END_TYPES):
                return False  # a unary minus
        return not (a.value == "{" and b.value == "}")

    # ---- indentation ----------------------------------------------------------------------------
    def text(self) -> str:
        lines = self.lines()
        self._indent(lines)
        self._align_docs(lines)
        return "".join(("\n" if ln.blank_before else "") + ln.text + "\n" for ln in lines)

    def _indent(self, lines: list[_Line]) -> None:
        blocks: list[int] = []  # the inner indent of each open multi-line block
        outer: list[tuple] = []  # the statement each open block belongs to
        brackets: list[int] = []  # the column continuation lines take inside each open ( or [
        stmt_indent, anchor, previous = 0, None, None
        pending: list[_Line] = []  # own-line comments, indented as the line after them
        for line in lines:
            if line.comment_only:
                pending.append(line)
                continue
            first = line.items[0]
            fi = self.at(first)
            nxt = self.code[fi + 1] if fi + 1 < len(self.code) else None
            comment_indent = None
            if first.type == "RBRACE" and self.split.get(fi):
                indent = blocks[-1] - 2 if blocks else 0
                comment_indent = indent + 2
            elif self.starts[fi]:
                indent = blocks[-1] if blocks else 0
                brackets.clear()
                stmt_indent, anchor = indent, line
            elif brackets:
                indent = brackets[-1]
            elif first.type == "WHEN" or (first.type == "THEN" and nxt is not None and nxt.type == "LBRACE"):
                indent, anchor = stmt_indent + 2, line
            elif first.type == "ELSE" and fi and self.code[fi - 1].type == "RBRACE":
                indent = stmt_indent
            elif first.type == "THEN" and previous is not None and _open_if(previous) is not None:
                indent = _open_if(previous)
            else:
                indent = self._anchor_column(anchor) if anchor is not None else stmt_indent + 2
            for c in pending:
                self._place(c, indent if comment_indent is None else comment_indent)
            pending = []
            self._place(line, indent)
            for t, col in zip(line.items, line.cols):
                ti = self.at(t)
                if ti is None:
                    continue
                if t.type in ("LPAR", "LSQB"):
                    brackets.append(indent + 4 if t is line.code[-1] else col + 1)
                elif t.type in ("RPAR", "RSQB") and brackets:
                    brackets.pop()
                elif t.type == "LBRACE" and self.split.get(ti):
                    blocks.append(anchor.indent + 2 if anchor is not None else indent + 2)
                    outer.append((stmt_indent, anchor))
                elif t.type == "RBRACE" and self.split.get(ti) and blocks:
                    blocks.pop()
                    stmt_indent, anchor = outer.pop()
            previous = line
        for c in pending:
            self._place(c, blocks[-1] if blocks else 0)

    def _place(self, line: _Line, indent: int) -> None:
        """Lay out ``line`` at ``indent``: its text and the column of each item."""
        parts, cols, column = [], [], indent
        for k, t in enumerate(line.items):
            if k:
                sep = "  " if t.type == COMMENT else " " if self.spaced(line.items[k - 1], t) else ""
                parts.append(sep)
                column += len(sep)
            value = " ".join(t.value.split()) if t.type == "UNIT_NAME" else t.value
            cols.append(column)
            parts.append(value)
            column += len(value)
        line.indent, line.cols = indent, cols
        line.text = " " * indent + "".join(parts)

    def _anchor_column(self, anchor: _Line) -> int:
        """Under the first token after the anchor line's first `=`, `led`, `when`, ... ."""
        depth = 0
        items = anchor.items
        for k, t in enumerate(items):
            if t.type in ("LPAR", "LSQB"):
                depth += 1
            elif t.type in ("RPAR", "RSQB"):
                depth -= 1
            elif (depth == 0 and t.type != COMMENT and t.value in INTRODUCERS and k + 1 < len(items)
                  and items[k + 1].type != COMMENT):
                return anchor.cols[k + 1]
        return anchor.indent + 2

    # ---- doc strings ----------------------------------------------------------------------------
    def _align_docs(self, lines: list[_Line]) -> None:
        """Align the doc strings that end consecutive one-line statements of one kind."""
        starts, at = self.starts, self.at

        def ends_here(k: int) -> bool:  # the statement on line k ends on it
            for nxt in lines[k + 1:]:
                if not nxt.comment_only:
                    t = nxt.items[0]
                    return self.starts[at(t)] or t.type == "RBRACE"
            return True

        def kind(k: int):
            line = lines[k]
            if line.comment_only:
                return None
            code = line.code
            if not starts[at(code[0])] or sum(starts[at(t)] for t in code) != 1 or not ends_here(k):
                return None
            head = code[0]
            return line.indent, head.value if head.type != "NAME" or len(code) < 2 else "NAME" + code[1].value

        def doc(line: _Line) -> int | None:
            code = line.code
            if len(code) >= 2 and code[-1].type == "STRING" and code[-2].type in END_TYPES:
                return line.items.index(code[-1])
            return None

        groups: list[list[tuple[_Line, int]]] = []
        group_kind = None
        for k, line in enumerate(lines):
            key = kind(k)
            if key is None or line.blank_before or key != group_kind:
                groups.append([])
                group_kind = key
            if key is not None and (d := doc(line)) is not None:
                groups[-1].append((line, d))
        for group in groups:
            if len(group) < 2:
                continue
            widths = [line.cols[d] - 1 for line, d in group]  # the code before the doc
            limit = statistics.median_low(widths) + DOC_OUTLIER
            column = max(w for w in widths if w <= limit) + DOC_GAP
            for (line, d), width in zip(group, widths):
                if width <= limit:
                    pad = column - width
                    line.text = line.text[:width] + " " * pad + line.text[width + 1:]
                    line.cols = [c + (pad - 1 if j >= d else 0) for j, c in enumerate(line.cols)]


def _open_if(line: _Line) -> int | None:
    """The column of the last ``if`` on ``line`` whose ``then`` is not on it."""
    open_ifs: list[int] = []
    for t, col in zip(line.items, line.cols):
        if t.type == "IF":
            open_ifs.append(col)
        elif t.type == "THEN" and open_ifs:
            open_ifs.pop()
    return open_ifs[-1] if open_ifs else None


# ---- the command ----------------------------------------------------------------------------


def _files(paths: list[str]) -> list[tuple[str, Path | None]]:
    found: list[tuple[str, Path | None]] = []
    for p in paths:
        path = Path(p)
        if p == "-":
            found.append(("-", None))
        elif os.path.isdir(path):  # os.path: a name the OS refuses is no folder (and no file)
            found.extend((str(f), f) for f in sorted(path.rglob("*.fsm")) if f.is_file())
        else:
            found.append((p, path))
    return found


def _write_in_place(path: Path, text: str) -> None:
    """Write beside the file and rename over it: the original stays whole until the rename."""
    mode = path.stat().st_mode & 0o7777
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".fmt", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def fmt_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH",
                        help=".fsm files or folders (every **/*.fsm in them); - formats stdin to stdout")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 and name the files that would change")
    parser.add_argument("--diff", action="store_true",
                        help="change nothing; print a unified diff, exit 1 if any file would change")


def fmt(args) -> int:
    status = 0
    changed: list[str] = []
    for shown, path in _files(args.paths):
        try:
            if path is None:
                text = sys.stdin.read()
            elif not os.path.exists(path):
                raise ReadError(f"{shown}: no such file")
            else:
                text = read_source(shown)
            formatted = format_text(text, "<stdin>" if path is None else shown)
        except (ReadError, FormatError) as err:
            print(f"error: {err}", file=sys.stderr)
            status = 2
            continue
        if path is None and not (args.check or args.diff):
            sys.stdout.write(formatted)
            continue
        if formatted == text:
            continue
        changed.append(shown)
        if args.diff:
            sys.stdout.writelines(difflib.unified_diff(
                text.splitlines(keepends=True), formatted.splitlines(keepends=True),
                f"{shown} (original)", f"{shown} (formatted)"))
        if args.check:
            print(f"would reformat {shown}", file=sys.stderr)
        elif not args.diff:
            try:
                _write_in_place(path, formatted)
            except OSError as err:
                print(f"error: cannot write {shown}: {err.strerror or err}", file=sys.stderr)
                status = 2
                continue
            print(f"reformatted {shown}", file=sys.stderr)
    if status == 0 and changed and (args.check or args.diff):
        status = 1
    return status
