"""Source text -> syntax tree, with friendly syntax errors.

The grammar (``grammar.lark``, LALR) is loaded once. Lark's exceptions become ``Diagnostic``s
that name what was expected in the author's words; the parse tree becomes the frozen syntax tree
of ``fsmlang.syntax`` through a non-recursive transformer, so deeply nested input cannot exhaust
Python's stack.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import stat
import sys
from pathlib import Path

import lark
from lark import Lark, Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from fsmlang import syntax as s
from fsmlang.diagnostics import Diagnostic, source_lines

MAX_BYTES = 2_000_000  # a controller this big is not hand-written; refuse before parsing
MAX_DEPTH = 200  # nesting of the parse tree; real controllers stay under 30. The StateGraph's JSON
# (pydantic-core) refuses to nest deeper than 255, so this stays well below that.


def _private(path: Path, kind=stat.S_ISDIR, owners: tuple[int, ...] = ()) -> bool:
    """Whether ``path`` is a real directory (or file) that only this user can write: no symlink,
    owned by this user (or one of ``owners``), writable by neither group nor others."""
    try:
        info = os.lstat(path)
    except OSError:
        return False
    return (kind(info.st_mode) and info.st_uid in (os.getuid(), *owners)
            and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


def cache_file() -> Path | None:
    """Where the LALR tables are kept between processes, or None to build them afresh.

    Lark unpickles its cache before it checks it, so whoever can write the file can run code in
    the next process that loads it. Lark's own default is a predictable name in the shared
    temporary directory; ours is a directory of this user's (``$XDG_CACHE_HOME/fsmlang`` or
    ``~/.cache/fsmlang``), made with mode 0700, used only while it and the file in it are owned by
    this user and writable by no one else. Anything else turns the cache off (0.1 s a start).
    """
    if not hasattr(os, "getuid"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    if not os.path.isabs(base):
        return None
    base, folder = Path(base), Path(base) / "fsmlang"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    # The folder above must be as safe, or whoever writes there could swap the folder itself.
    if not (_private(base, owners=(0,)) and _private(folder)):
        return None
    grammar = (Path(__file__).parent / "grammar.lark").read_bytes()
    key = hashlib.sha256(grammar + lark.__version__.encode()).hexdigest()[:16]
    path = folder / f"grammar-{key}-py{sys.version_info[0]}{sys.version_info[1]}.lark"
    if not os.path.lexists(path):
        return path  # Lark writes it; only this user can write into the folder
    return path if _private(path, kind=stat.S_ISREG) else None


@functools.cache
def _parser() -> Lark:
    cache = cache_file()  # the tables kept between processes: a new process starts 0.1 s sooner
    return Lark.open("grammar.lark", rel_to=__file__, parser="lalr", propagate_positions=True,
                     maybe_placeholders=False, cache=str(cache) if cache else False)


# How a terminal reads in "expected ..." messages.
_TERMINAL_WORDS = {
    "NAME": "a name", "QUANTITY": "a number", "INT": "an integer", "SIGNED_INT": "an integer",
    "STRING": 'a "string"',
    "UNIT_NAME": "`in UNIT`", "COMPARE": "a comparison", "ADD_OP": "`+` or `-`", "MUL_OP": "`*` or `/`",
    "ASSIGN_OP": "`=`, `+=` or `-=`", "HOOK": "`entry`, `exit` or `tick`", "TRUE": "`true`",
    "FALSE": "`false`", "BEHAVIOR": "`behavior`", "FRAGMENT": "`fragment`", "INITIAL": "`initial`",
    "TERMINAL": "`terminal`", "PATH": "`path`", "IDLE": "`idle`", "$END": "the end of the file",
}


def _word(terminal: str) -> str:
    if terminal in _TERMINAL_WORDS:
        return _TERMINAL_WORDS[terminal]
    pattern = _parser().get_terminal(terminal).pattern
    return f"`{pattern.value}`" if pattern.type == "str" else terminal.lower()


def _expected(names) -> str:
    words = sorted({_word(n) for n in names if not n.startswith("__")})
    if len(words) > 8:
        words = words[:8] + ["..."]
    return ", ".join(words)


def _span_at(path: str, line: int, column: int, width: int = 1) -> s.Span:
    return s.Span(path, max(line, 1), max(column, 1), max(line, 1), max(column, 1) + width)


def _syntax_diagnostic(err: UnexpectedInput, path: str, text: str) -> Diagnostic:
    if isinstance(err, UnexpectedCharacters):
        ch = text[err.pos_in_stream] if err.pos_in_stream < len(text) else ""
        shown = repr(ch)[1:-1] if ch.isprintable() and ch else f"U+{ord(ch):04X}" if ch else "?"
        hint = "remove it" if not ch.isprintable() else f"expected {_expected(err.allowed)}"
        if ch.isdigit() or ch == ".":
            hint = "units are written right after the number: 70cm, 10cm/s, 90deg, 5s, 3ticks"
        elif ch in _FOREIGN:
            hint = _FOREIGN[ch]
        elif ch.isprintable() and not ch.isspace() and ch not in _LANGUAGE_CHARACTERS:
            hint = f"`{ch}` is not part of the .fsm language; remove it"
        return Diagnostic("E100", f"unexpected character `{shown}`", _span_at(path, err.line, err.column), hint)
    if isinstance(err, UnexpectedToken) and err.token.type != "$END":
        tok = err.token
        span = s.Span(path, tok.line, tok.column, tok.end_line or tok.line,
                      tok.end_column or tok.column + len(tok.value))
        if tok.type in ("BEHAVIOR", "FRAGMENT"):
            return Diagnostic("E106", f"a `{tok.value}` header must be the first line of the file", span,
                              "a file has one header, at the top; remove this one or move it up")
        hint = f"expected {_expected(err.expected)}"
        start = tok.start_pos or 0
        number = re.search(r"[0-9.]+[ \t]+$", text[max(0, start - 40) : start])
        unit = _UNIT_AHEAD.match(text, start) if tok.type == "NAME" else None
        previous = text[max(0, start - 1) : start]
        if tok.value == "=" and "COLON" in err.expected:
            hint = "keyword arguments are written with a colon: camera.sees(red, within: 30cm)"
        elif tok.value == "=" and "COMPARE" in err.expected:
            hint = "use `==` to compare; `=` assigns, inside `then { ... }` or `on ... { ... }`"
        elif tok.value == "|" and previous == "|":
            hint = "write `or` (and `and`, `not`); a single `|` joins camera targets: red | blue"
        elif tok.type == "COMPARE":
            hint = "comparisons do not chain: write `1s < time_in_state and time_in_state < 2s`"
        elif tok.value == "then" and "LBRACE" in err.expected:
            hint = "an `if` action takes no `then`: if COND { ... } else { ... }"
        elif number and unit:
            hint = f"write the unit right after the number, without a space: {number.group().strip()}{unit.group()}"
        elif tok.value in _TOP_LEVEL and "RBRACE" in err.expected:
            hint = f"expected {_expected(err.expected)}; is the `}}` closing the block above missing?"
        elif tok.value.isidentifier() and tok.type != "NAME" and "NAME" in err.expected:
            hint = f"`{tok.value}` is a reserved word; choose another name"
        return Diagnostic("E101", f"unexpected `{tok.value}`", span, hint)
    lines = source_lines(text) or [""]
    expected = err.expected if isinstance(err, UnexpectedEOF) else getattr(err, "expected", [])
    hint = f"expected {_expected(expected)}"
    if text.count("{") > text.count("}"):
        hint += "; is a `}` missing?"
    elif text.count("(") > text.count(")"):
        hint += "; is a `)` missing?"
    return Diagnostic("E102", "unexpected end of file", _span_at(path, len(lines), len(lines[-1]) + 1), hint)


_UNIT_AHEAD = re.compile(r"(cm/s|mm/s|m/s|deg/s|rad/s|mm|cm|ms|m|s|ticks|tick|deg|rad)(?![A-Za-z_0-9])")
_SIMPLIFY = "simplify it, or compute part of it in an action: on tick { part = ... }"
_TOP_LEVEL = ("state", "transition", "param", "var", "message", "include", "action", "every", "stop",
              "metric", "record")
_LANGUAGE_CHARACTERS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_{}()[]:;,.@|=<>!+-*/#\"%")
_FOREIGN = {
    "&": "write `and` (and `or`, `not`)",
    "!": "write `not` for negation; `!=` compares",
    "'": 'strings are written in double quotes, "like this"; colours and other names need no quotes',
}
# The pre-scan's tokens: strings and comments (skipped), numbers (with their unit), words,
# brackets and the operators; enough to follow what nests, far less than the parser's work.
_SCAN = re.compile(r'"(?:[^"\\\n]|\\.)*"|#[^\n]*|(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?[A-Za-z/%]*'
                   r'|[A-Za-z_][A-Za-z_0-9]*|[+\-]=|[=!<>]=|->|[()\[\]{},=]|[^\sA-Za-z_0-9]')
_STATEMENT_WORDS = frozenset({"when", "led", "move", "on", "state", "transition", "param", "var", "message",
                              "include", "action", "every", "stop", "do", "priority", "path", "behavior",
                              "fragment", "metric", "record", "pick_up", "drop"})
_EXPRESSION_WORDS = frozenset({"then", "else", "and", "or", "not", "in", "if", "let"})
_OPENS = {"(": "parentheses", "[": "brackets", "{": "blocks"}
_CLOSES = {")": "(", "]": "[", "}": "{"}
_WHAT = {"then": "`if` expressions", "else": "`else if` chains", "let": "`let`s", "not": "`not`s"}


def _ends_value(token: str) -> bool:
    """Whether ``token`` can end a value (so that a word after it starts a new statement)."""
    first = token[0]
    return (first.isdigit() or first == "." or first == '"' or token in (")", "]")
            or ((first.isalpha() or first == "_") and token not in _EXPRESSION_WORDS
                and token not in _STATEMENT_WORDS))


def _too_many_brackets(text: str, path: str) -> Diagnostic | None:
    """Nesting past MAX_DEPTH, found before parsing: a 100,000-deep ``((((1))))``, ``if c { if c {
    ...``, ``if a then if b then ...`` or ``let a = 1 in let b = ...`` would otherwise take the
    parser seconds. Brackets and braces count one level each, and so do an ``if`` expression's
    ``then``, each ``else if`` of a chain, an expression's ``let`` and ``not``, until the statement,
    argument or bracket they stand in ends: an upper bound of the syntax tree's depth for these
    constructs (long chains of binary operators are measured on the tree, after parsing)."""
    if sum(text.count(w) for w in ("(", "[", "{", "then", "else", "let", "not")) <= MAX_DEPTH:
        return None
    stack: list[str] = []  # open brackets, and "x" for each expression opened in the current one
    previous = "{"

    def close_expressions(keep_lets: bool = False) -> None:
        while stack and (stack[-1] == "x" or (stack[-1] == "let" and not keep_lets)):
            stack.pop()

    for match in _SCAN.finditer(text):
        token = match.group()
        if token[0] == "#":
            continue
        if token[0] == '"':
            previous = token
            continue
        opened = None
        statement = token in _STATEMENT_WORDS or (
            (token[0].isalpha() or token[0] == "_") and token not in ("then", "else", "and", "or", "in")
            and (previous in ("{", "}") or _ends_value(previous)))
        if token in _OPENS:
            stack.append(token)
            opened = _OPENS[token]
        elif token in _CLOSES:
            close_expressions()
            if stack:
                stack.pop()
        elif statement:
            close_expressions()  # a statement ends what the one before opened
        elif token in ("=", "+=", "-=", ","):
            close_expressions(keep_lets=True)  # an assignment, a binding or an argument begins
        if token == "then" and text[match.end():match.end() + 40].lstrip()[:1] != "{":
            stack.append("x")
            opened = _WHAT[token]
        elif token == "else" and previous == "}" and re.match(r"\s*if\b", text[match.end():match.end() + 40]):
            stack.append("x")
            opened = _WHAT[token]
        elif token in ("let", "not") and not statement:
            stack.append("let" if token == "let" else "x")
            opened = _WHAT[token]
        if opened and len(stack) > MAX_DEPTH:
            line = text.count("\n", 0, match.start()) + 1
            column = match.start() - text.rfind("\n", 0, match.start())
            return Diagnostic("E104", f"{opened} nested more than {MAX_DEPTH} levels deep",
                              _span_at(path, line, column, len(token)), _SIMPLIFY)
        previous = token
    return None


def _too_deep(tree: Tree, path: str) -> Diagnostic | None:
    stack = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            m = node.meta
            return Diagnostic("E104", f"expression nested more than {MAX_DEPTH} levels deep",
                              _span_at(path, getattr(m, "line", 1), getattr(m, "column", 1)),
                              _SIMPLIFY)
        stack.extend((c, depth + 1) for c in node.children if isinstance(c, Tree))
    return None


def parse(text: str, path: str) -> tuple[s.Module | None, list[Diagnostic]]:
    """Parse one file. On a syntax error return ``None`` and the diagnostic."""
    if len(text) > MAX_BYTES:
        return None, [Diagnostic("E103", f"file is {len(text):,} characters; the limit is {MAX_BYTES:,}",
                                 _span_at(path, 1, 1), "split the controller with `include`")]
    deep = _too_many_brackets(text, path)
    if deep:
        return None, [deep]
    try:
        tree = _parser().parse(text)
    except UnexpectedInput as err:
        return None, [_syntax_diagnostic(err, path, text)]
    deep = _too_deep(tree, path)
    if deep:
        return None, [deep]
    return _Build(path).transform(tree), []


INT_CAP = 10**12  # integers as written are read up to this (a layout offset, a priority): beyond it,
# they are this (the checker reports them out of range), never Python's int of thousands of digits


def _int(token: Token) -> int:
    text = token.value.lstrip("+-")
    value = int(text) if len(text) <= 12 else INT_CAP
    return -value if token.value.startswith("-") else value


def _unquote(token: Token) -> str:
    body = token.value[1:-1]
    return body.replace('\\"', '"').replace("\\n", "\n").replace("\\\\", "\\")


@v_args(meta=True)
class _Build(Transformer_NonRecursive):
    """Parse tree -> ``fsmlang.syntax`` objects."""

    def __init__(self, path: str):
        super().__init__()
        self.path = path

    def _span(self, meta) -> s.Span:
        if getattr(meta, "empty", True):
            return s.Span(self.path, 1, 1, 1, 1)
        return s.Span(self.path, meta.line, meta.column, meta.end_line, meta.end_column)

    def _tok(self, tok: Token) -> s.Span:
        return s.Span(self.path, tok.line, tok.column, tok.end_line, tok.end_column)

    # ---- file ---------------------------------------------------------------------------------
    def start(self, meta, items):
        header = items[0] if items and isinstance(items[0], s.Header) else None
        decls = tuple(i for i in items if not isinstance(i, s.Header))
        misplaced = [i for i in items[1:] if isinstance(i, s.Header)]
        return s.Module(self.path, header, decls) if not misplaced else s.Module(
            self.path, header, decls + tuple(misplaced))

    def behavior_header(self, meta, c):
        return s.Header("behavior", str(c[1]), _unquote(c[2]) if len(c) > 2 else "", self._span(meta))

    def fragment_header(self, meta, c):
        return s.Header("fragment", str(c[1]), _unquote(c[2]) if len(c) > 2 else "", self._span(meta))

    def include(self, meta, c):
        return s.Include(_unquote(c[0]), self._span(meta))

    def param(self, meta, c):
        doc = _unquote(c[2]) if len(c) > 2 else ""
        return s.ParamDecl(str(c[0]), c[1], doc, self._span(meta), self._tok(c[0]))

    def var(self, meta, c):
        name = c[0]
        if len(c) >= 3 and isinstance(c[1], Token) and c[1].type == "NAME":
            type_tok, value, rest = c[1], c[2], c[3:]
        else:
            type_tok, value, rest = None, c[1], c[2:]
        doc = _unquote(rest[0]) if rest else ""
        return s.VarDecl(str(name), str(type_tok) if type_tok else None,
                         self._tok(type_tok) if type_tok else None, value, doc, self._span(meta), self._tok(name))

    def message(self, meta, c):
        return s.MessageDecl(str(c[0]), _int(c[1]), tuple(c[2:]), self._span(meta), self._tok(c[1]))

    def field(self, meta, c):
        name, (encoding, members), rest = c[0], c[1], list(c[2:])
        unit = ""
        if rest and rest[0].type == "UNIT_NAME":
            unit = rest.pop(0).value[2:].strip()
        offset = _int(rest.pop(0))
        bit, bit_span = rest.pop(0) if rest and isinstance(rest[0], tuple) else (None, None)
        doc = _unquote(rest[0]) if rest else ""
        return s.FieldDecl(str(name), encoding, members, unit, offset, bit, doc, self._span(meta),
                           self._tok(name), bit_span)

    def bit(self, meta, c):
        return _int(c[0]), self._tok(c[0])

    def enc_u8(self, meta, c):
        return ("u8", ())

    def enc_u16(self, meta, c):
        return ("u16", ())

    def enc_flag(self, meta, c):
        return ("flag", ())

    def enc_enum(self, meta, c):
        return ("enum", tuple(str(x) for x in c))

    def state(self, meta, c):
        name, rest = c[0], c[1:]
        markers, doc, leds, moves, hooks, path_when = [], "", [], [], [], None
        for item in rest:
            if isinstance(item, Token) and item.type == "STRING":
                doc = _unquote(item)
            elif isinstance(item, tuple) and item[0] == "marker":
                markers.append((item[1], item[2]))
                if len(item) > 3:
                    path_when = item[3]
            elif isinstance(item, tuple) and item[0] == "led":
                leds.append(item[1:])
            elif isinstance(item, tuple) and item[0] == "move":
                moves.append(item[1:])
            elif isinstance(item, s.Hook):
                hooks.append(item)
        return s.StateDecl(str(name), tuple(markers), doc, tuple(leds), tuple(moves), tuple(hooks),
                           self._span(meta), self._tok(name), path_when)

    def marker(self, meta, c):
        return ("marker", str(c[0]), self._tok(c[0]))

    def path_when(self, meta, c):
        return ("marker", "path", self._tok(c[0]), c[1])

    def led(self, meta, c):
        return ("led", c[0], self._span(meta))

    def move(self, meta, c):
        return ("move", c[0], self._span(meta))

    def hook(self, meta, c):
        return s.Hook(str(c[0]), c[1], self._span(meta))

    def transition(self, meta, c):
        label, rest = c[0], list(c[1:])
        doc = _unquote(rest.pop(0)) if isinstance(rest[0], Token) and rest[0].type == "STRING" else ""
        sources, target = rest.pop(0), rest.pop(0)
        guard, actions, priority, priority_span = None, (), None, None
        for item in rest:
            if isinstance(item, tuple) and item and item[0] == "guard":
                guard = item[1]
            elif isinstance(item, tuple) and item and item[0] == "priority":
                priority, priority_span = item[1], item[2]
            else:
                actions = item[1]
        return s.TransitionDecl(str(label), doc, sources, str(target), self._tok(target), guard,
                                actions, self._span(meta), self._tok(label), priority, priority_span)

    def priority(self, meta, c):
        return ("priority", _int(c[0]), self._tok(c[0]))

    def definition(self, meta, c):
        name, rest = c[0], list(c[1:])
        formals = rest.pop(0) if rest and isinstance(rest[0], list) else None
        value = rest.pop(0)
        doc = _unquote(rest[0]) if rest else ""
        return s.Definition(str(name), None if formals is None else tuple(formals), value, doc,
                            self._span(meta), self._tok(name))

    def formals(self, meta, c):
        return [(str(t), self._tok(t)) for t in c if t is not None]

    def action_block(self, meta, c):
        name, rest = c[0], list(c[1:])
        formals = rest.pop(0) if rest and isinstance(rest[0], list) else None
        doc = _unquote(rest.pop(0)) if rest and isinstance(rest[0], Token) else ""
        return s.ActionBlock(str(name), None if formals is None else tuple(formals), doc, rest[0],
                             self._span(meta), self._tok(name))

    def every_tick(self, meta, c):
        return s.EveryTick(str(c[0]), self._tok(c[0]), c[1], self._span(meta))

    def stop_when(self, meta, c):
        return s.Stop(c[0], self._span(meta))

    def stop_never(self, meta, c):
        return s.Stop(None, self._span(meta))

    def metric(self, meta, c):
        doc = _unquote(c[2]) if len(c) > 2 else ""
        return s.MetricDecl(str(c[0]), c[1], doc, self._span(meta), self._tok(c[0]))

    def record(self, meta, c):
        names = tuple((str(t), self._tok(t)) for t in c if t.type == "NAME")
        doc = next((_unquote(t) for t in c if t.type == "STRING"), "")
        return s.RecordDecl(names, doc, self._span(meta))

    def _world_action(self, name, meta, c):
        span = self._span(meta)
        name_span = s.Span(self.path, span.line, span.column, span.line, span.column + len(name))
        args = tuple(c[0]) if c and c[0] is not None else ()
        return s.WorldAction(name, args, span, name_span)

    def pick_up(self, meta, c):
        return self._world_action("pick_up", meta, c)

    def drop(self, meta, c):
        return self._world_action("drop", meta, c)

    def let_action(self, meta, c):
        return s.LetAction(str(c[0]), self._tok(c[0]), c[1], self._span(meta))

    def do_action(self, meta, c):
        args = None
        if len(c) > 1:
            args = tuple(c[1]) if c[1] is not None else ()
        return s.Do(str(c[0]), self._tok(c[0]), args, self._span(meta))

    def let_(self, meta, c):
        return s.Let(tuple(c[:-1]), c[-1], self._span(meta))

    def binding(self, meta, c):
        return s.Binding(str(c[0]), self._tok(c[0]), c[1])

    def sources(self, meta, c):
        return tuple((str(t), self._tok(t)) for t in c)

    def guard(self, meta, c):
        return ("guard", c[0])

    def effect(self, meta, c):
        return ("effect", c[0])

    def block(self, meta, c):
        return tuple(c)

    def assign(self, meta, c):
        return s.Assign(str(c[0]), self._tok(c[0]), str(c[1]), c[2], self._span(meta))

    def if_action(self, meta, c):
        otherwise = ()
        if len(c) > 2:
            otherwise = c[2] if isinstance(c[2], tuple) else (c[2],)
        return s.If(c[0], c[1], otherwise, self._span(meta))

    # ---- expressions --------------------------------------------------------------------------
    def cond(self, meta, c):
        return s.Conditional(c[0], c[1], c[2], self._span(meta))

    def or_(self, meta, c):
        return s.Binary("or", c[0], c[1], self._span(meta))

    def and_(self, meta, c):
        return s.Binary("and", c[0], c[1], self._span(meta))

    def union_(self, meta, c):
        return s.Binary("|", c[0], c[1], self._span(meta))

    def not_(self, meta, c):
        return s.Unary("not", c[0], self._span(meta))

    def neg(self, meta, c):
        return s.Unary("-", c[0], self._span(meta))

    def compare(self, meta, c):
        return s.Binary(str(c[1]), c[0], c[2], self._span(meta))

    def binary(self, meta, c):
        return s.Binary(str(c[1]), c[0], c[2], self._span(meta))

    def call(self, meta, c):
        args = c[1] if len(c) > 1 else ()
        return s.Call(c[0], tuple(args), self._span(meta))

    def arguments(self, meta, c):
        return tuple(c)

    def positional(self, meta, c):
        return s.Argument(None, c[0], self._span(meta))

    def keyword(self, meta, c):
        return s.Argument(str(c[0]), c[1], self._span(meta))

    def quantity(self, meta, c):
        text = c[0].value
        i = len(text)
        while i and not (text[i - 1].isdigit() or text[i - 1] == "."):
            i -= 1
        return s.Number(float(text[:i]), text[i:], text, self._tok(c[0]))

    def true(self, meta, c):
        return s.Boolean(True, self._tok(c[0]))

    def false(self, meta, c):
        return s.Boolean(False, self._tok(c[0]))

    def name(self, meta, c):
        return c[0]

    def dotted(self, meta, c):
        return s.Name(tuple(str(t) for t in c), self._span(meta))
