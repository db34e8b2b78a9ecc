"""What the language server knows about .fsm files, without pygls: where every name is declared
and used, what a name under the cursor means, and what may be typed where.

A ``FileIndex`` is built from one file's syntax tree (``fsmlang.parser.parse``). A file that no
longer parses keeps the index of its last good text, so navigation goes on working while the
author types. A ``Project`` ties the files that see each other's names together: a behaviour and
everything it includes, and for a fragment also the behaviours that include it (a fragment reads
names that its includers declare).

Names bound inside a declaration (a definition's or an action block's parameters, ``let ... in``
bindings, a block's ``let``) are resolved as the index is built: their uses point at their
binding (``Use.local``), and each binding knows where it is visible (``Symbol.visible``). Names
declared at the top level (parameters, variables, fields, definitions, action blocks, states)
are resolved when asked, across the files that see each other.

Positions are the parser's: 1-based lines and columns, counted in characters; ``fsmlang.editor
.server`` converts them to LSP positions.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from fsmlang import catalogue, palette, types
from fsmlang import syntax as s
from fsmlang.builder import Compiled, signature
from fsmlang.editor import vocabulary
from fsmlang.parser import parse

# Kinds of declared names, and which of them a use of each kind may mean.
VALUE_KINDS = ("param", "var", "field", "member", "definition", "metric")
LOCAL_KINDS = ("formal", "local")  # bound inside a declaration; a use of one names it (Use.local)
USE_KINDS = {
    "state": ("state",),
    "value": VALUE_KINDS + ("message",),
    "call": ("definition",),  # f(x): a definition with parameters, else the primitive
    "do": ("action",),
    "assign": ("var", "field"),
    "record": ("var", "field"),
    "field": ("field",),
    "include": ("file",),
}
# Uses looked up in tables, not among declarations: references are the uses of the same name.
TABLE_KINDS = ("primitive", "colour", "keyword", "type", "word")
MAX_WORKSPACE_FILES = 500  # .fsm files scanned for the behaviours that include a fragment


@dataclass(frozen=True)
class Symbol:
    """A declaration: a state, transition, parameter, variable, message, field, enum member,
    definition (file-level ``let``) or action block; a name bound inside one (``formal``: a
    parameter of a definition or action block; ``local``: a ``let ... in`` binding or a block's
    ``let``); or the file's ``every tick`` block or ``stop`` rule (named ``every tick``,
    ``stop when``, ``stop never``: for the outline and hover, no use names them)."""

    name: str
    kind: str  # state | transition | param | var | message | field | member | definition | action
    #            | formal | local | every | stop
    span: s.Span  # the name
    decl: object  # the syntax node that declares it (for a formal: its definition or action block)
    path: Path  # the file, resolved
    extent: s.Span | None = None  # the whole declaration (for document symbols)
    visible: s.Span | None = None  # for a formal or local: where its name may be used


@dataclass(frozen=True)
class Use:
    """A name where it is read: ``kind`` says what it may mean (see ``USE_KINDS``); ``primitive``,
    ``colour``, ``keyword``, ``type`` and ``word`` (a keyword of the language: ``let``, ``do``
    ...) are looked up in tables instead. A name bound by a ``let`` or a parameter of the
    definition or action block around it has ``local``: that binding."""

    name: str
    kind: str  # state | value | call | do | assign | field | include | primitive | keyword | colour
    #            | type | word
    span: s.Span
    path: Path
    callee: str = ""  # for a keyword argument: the primitive it belongs to; for a word: where it
    #                   stands (definition | expression | block for `let`)
    target: Path | None = None  # for an include: the file
    local: Symbol | None = field(default=None, compare=False, repr=False)


@dataclass
class FileIndex:
    path: Path
    text: str
    module: s.Module
    symbols: list[Symbol] = field(default_factory=list)
    uses: list[Use] = field(default_factory=list)
    stale: bool = False  # the text no longer parses; this is the index of the last text that did

    @property
    def is_fragment(self) -> bool:
        return self.module.header is not None and self.module.header.kind == "fragment"

    @property
    def includes(self) -> list[Path]:
        return [u.target for u in self.uses if u.kind == "include" and u.target is not None]

    def at(self, line: int, column: int) -> Symbol | Use | None:
        """The declaration or use whose name covers (line, column), 1-based; the innermost one."""
        best = None
        for item in [*self.uses, *self.symbols]:
            sp = item.span
            if (sp.line, sp.column) <= (line, column) <= (sp.end_line, sp.end_column) and (
                    best is None or _size(sp) < _size(best.span)):
                best = item
        return best


def _size(sp: s.Span) -> tuple[int, int]:
    return (sp.end_line - sp.line, sp.end_column - sp.column)


def resolve(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.join(os.getcwd(), os.fspath(path)))).resolve()


# ---- building the index of one file ---------------------------------------------------------


MAX_BLANKED = 5  # lines a broken text may lose for a partial index


def index_text(path: Path, text: str) -> FileIndex | None:
    """The index of ``text``, or None where it does not parse."""
    module, _ = parse(text, str(path))
    if module is None:
        return None
    return _Indexer(path, text, module).run()


def index_partial(path: Path, text: str, editing: int | None = None) -> FileIndex | None:
    """The index of ``text`` less the lines with syntax errors (blanked, so that every other
    position stays where it is), or None when a few such lines do not make it parse. The line
    being edited (1-based ``editing``) goes first; an error at the start of a line is blamed on
    the line before it (``move Data.`` reads the next line's first word as a field)."""
    lines = text.split("\n")
    if editing is not None and 1 <= editing <= len(lines):
        lines[editing - 1] = " " * len(lines[editing - 1])
    for _ in range(MAX_BLANKED):
        module, diags = parse("\n".join(lines), str(path))
        if module is not None:
            index = _Indexer(path, text, module).run()
            index.stale = True
            return index
        row = diags[0].span.line - 1 if diags else -1
        if not 0 <= row < len(lines):
            return None
        if lines[row][: diags[0].span.column - 1].strip() == "":
            above = [i for i in range(row) if lines[i].strip()]
            row = above[-1] if above else row
        if not lines[row].strip():
            return None
        lines[row] = " " * len(lines[row])
    return None


class _Indexer:
    def __init__(self, path: Path, text: str, module: s.Module):
        self.path, self.text, self.module = path, text, module
        self.lines = text.split("\n")
        self.index = FileIndex(path, text, module)

    def run(self) -> FileIndex:
        for decl in self.module.declarations:
            self.declaration(decl)
        return self.index

    def symbol(self, name, kind, span, decl, extent=None, visible=None) -> Symbol:
        sym = Symbol(name, kind, span, decl, self.path, extent, visible)
        self.index.symbols.append(sym)
        return sym

    def use(self, name, kind, span, **extra) -> None:
        self.index.uses.append(Use(name, kind, span, self.path, **extra))

    def word(self, word: str, at: s.Span | None, where: str = "") -> None:
        """The keyword ``word`` of the language at the start of ``at`` (for hover)."""
        if at is not None:
            self.use(word, "word", _span_from(at, len(word)), callee=where)

    def find(self, word: str, within: s.Span, after: int = 0) -> s.Span | None:
        """The span of ``word`` (a whole word) in ``within``, from its ``after``-th character."""
        for number in range(within.line, within.end_line + 1):
            if number > len(self.lines):
                break
            line = self.lines[number - 1]
            start = within.column - 1 + after if number == within.line else 0
            stop = within.end_column - 1 if number == within.end_line else len(line)
            m = re.compile(rf"(?<![\w.]){re.escape(word)}(?!\w)").search(line, start, stop)
            if m:
                return s.Span(within.path, number, m.start() + 1, number, m.end() + 1)
        return None

    def find_before(self, word: str, before: s.Span) -> s.Span | None:
        """The span of the last whole ``word`` before ``before`` (on its line or the ones above)."""
        pattern = re.compile(rf"(?<![\w.]){re.escape(word)}(?!\w)")
        for number in range(min(before.line, len(self.lines)), 0, -1):
            line = self.lines[number - 1]
            stop = before.column - 1 if number == before.line else len(line)
            found = list(pattern.finditer(line, 0, stop))
            if found:
                m = found[-1]
                return s.Span(before.path, number, m.start() + 1, number, m.end() + 1)
        return None

    def declaration(self, d) -> None:
        if isinstance(d, s.Include):
            target = resolve(self.path.parent / d.path)
            string = self.find_string(d.span) or d.span
            self.use(d.path, "include", string, target=target)
        elif isinstance(d, s.ParamDecl):
            self.symbol(d.name, "param", d.name_span, d, d.span)
            self.expr(d.value)
        elif isinstance(d, s.VarDecl):
            self.symbol(d.name, "var", d.name_span, d, d.span)
            if d.type_name and d.type_span:
                self.use(d.type_name, "type", d.type_span)
            self.expr(d.value)
        elif isinstance(d, s.MessageDecl):
            name_span = self.find(d.name, d.span, after=len("message")) or d.span
            self.symbol(d.name, "message", name_span, d, d.span)
            for f in d.fields:
                self.symbol(f.name, "field", f.name_span, f, f.span)
                after = f.name_span.end_column - f.span.column if f.span.line == f.name_span.line else 0
                for member in f.members:
                    span = self.find(member, f.span, after)
                    if span is not None:
                        self.symbol(member, "member", span, f, span)
                        after = span.end_column - f.span.column if span.line == f.span.line else after
        elif isinstance(d, s.StateDecl):
            self.symbol(d.name, "state", d.name_span, d, d.span)
            if d.path_when is not None:
                self.expr(d.path_when)
            for expr, _ in d.leds:
                self.expr(expr, colour=True)
            for expr, _ in d.moves:
                self.expr(expr)
            for hook in d.hooks:
                self.actions(hook.actions, {}, _end(hook.span))
        elif isinstance(d, s.TransitionDecl):
            self.symbol(d.label, "transition", d.label_span, d, d.span)
            for name, span in d.sources:
                self.use(name, "state", span)
            self.use(d.target, "state", d.target_span)
            if d.priority_span is not None:
                self.word("priority", self.find_before("priority", d.priority_span))
            if d.guard is not None:
                self.expr(d.guard)
            self.actions(d.actions, {}, _end(d.span))
        elif isinstance(d, s.Definition):
            self.word("let", d.span, "definition")
            self.symbol(d.name, "definition", d.name_span, d, d.span)
            self.expr(d.value, scope=self.formals(d, d.value.span))
        elif isinstance(d, s.ActionBlock):
            self.word("action", d.span)
            self.symbol(d.name, "action", d.name_span, d, d.span)
            self.actions(d.actions, self.formals(d, d.span), _end(d.span))
        elif isinstance(d, s.EveryTick):
            span = s.Span(d.span.path, d.span.line, d.span.column, d.hook_span.end_line, d.hook_span.end_column)
            self.symbol(f"every {d.hook}", "every", span, d, d.span)
            self.actions(d.actions, {}, _end(d.span))
        elif isinstance(d, s.Stop):
            rule = "when" if d.condition is not None else "never"
            second = self.find(rule, d.span, after=len("stop"))
            span = s.Span(d.span.path, d.span.line, d.span.column, second.end_line, second.end_column) \
                if second is not None else _span_from(d.span, len("stop"))
            self.symbol(f"stop {rule}", "stop", span, d, d.span)
            if d.condition is not None:
                self.expr(d.condition)
        elif isinstance(d, s.MetricDecl):
            self.word("metric", d.span)
            self.symbol(d.name, "metric", d.name_span, d, d.span)
            self.expr(d.value)
        elif isinstance(d, s.RecordDecl):
            self.word("record", d.span)
            for name, span in d.names:
                self.use(name, "record", span)

    def formals(self, d, visible: s.Span) -> dict[str, Symbol]:
        """Symbols for the parameters of a definition or an action block: its scope."""
        return {name: self.symbol(name, "formal", span, d, span, visible) for name, span in d.formals or ()}

    def find_string(self, span: s.Span) -> s.Span | None:
        line = self.lines[span.line - 1] if span.line <= len(self.lines) else ""
        m = re.compile(r'"(?:[^"\\\n]|\\.)*"').search(line, span.column - 1)
        return s.Span(span.path, span.line, m.start() + 1, span.line, m.end() + 1) if m else None

    def actions(self, actions, scope: dict[str, Symbol], end: tuple[int, int]) -> None:
        """A block's actions; ``scope``: the names bound around it; ``end``: where the block ends
        (a ``let`` in it is visible from after it to there)."""
        for a in actions:
            if isinstance(a, s.Assign):
                self.use(a.target, "assign", a.target_span)
                self.expr(a.value, scope=scope)
            elif isinstance(a, s.If):
                self.expr(a.condition, scope=scope)
                then_end = _start(a.otherwise[0].span) if a.otherwise else _end(a.span)
                self.actions(a.then, scope, then_end)
                self.actions(a.otherwise, scope, _end(a.span))
            elif isinstance(a, s.LetAction):
                self.word("let", a.span, "block")
                self.expr(a.value, scope=scope)
                visible = _between(a.span.path, _end(a.span), end)
                sym = self.symbol(a.name, "local", a.name_span, a, a.span, visible)
                scope = {**scope, a.name: sym}
            elif isinstance(a, s.WorldAction):
                self.word(a.name, a.name_span, "world")
                for value, colour in self.arguments(a.name, catalogue.ACTIONS.get(a.name), a.args):
                    self.expr(value, colour, scope)
            elif isinstance(a, s.Do):
                self.word("do", a.span)
                self.use(a.name, "do", a.name_span)
                for value, colour in self.arguments(a.name, None, a.args or ()):
                    self.expr(value, colour, scope)

    def arguments(self, callee: str, spec, args) -> list:
        """Uses of the arguments' keywords; their values, each with whether it is a colour."""
        out = []
        positional = [a for a in args if a.keyword is None]
        for arg in args:
            if arg.keyword is not None:
                span = _span_from(arg.span, len(arg.keyword))
                self.use(arg.keyword, "keyword", span, callee=callee)
            arg_spec = None
            if spec is not None:
                named = [a for a in spec.args if a.name == arg.keyword]
                position = positional.index(arg) if arg.keyword is None else -1
                arg_spec = named[0] if named else spec.args[position] if 0 <= position < len(spec.args) else None
            out.append((arg.value, arg_spec is not None and arg_spec.type == "target"))
        return out

    def expr(self, e, colour: bool = False, scope: dict[str, Symbol] | None = None) -> None:
        stack = [(e, colour, scope or {})]
        while stack:  # no recursion: expressions may nest 200 deep
            e, colour, scope = stack.pop()
            if isinstance(e, s.Name):
                self.name(e, colour, scope)
            elif isinstance(e, s.Call):
                self.name(e.callee, False, scope, call=True)
                callee = e.callee.dotted
                spec = catalogue.PRIMITIVES.get(callee)
                values = self.arguments(callee, spec, e.args)
                stack.extend((value, c, scope) for value, c in reversed(values))
            elif isinstance(e, s.Unary):
                stack.append((e.operand, colour, scope))
            elif isinstance(e, s.Binary):
                stack.extend([(e.right, colour, scope), (e.left, colour, scope)])
            elif isinstance(e, s.Conditional):
                stack.extend([(e.otherwise, colour, scope), (e.then, colour, scope), (e.condition, False, scope)])
            elif isinstance(e, s.Let):
                self.word("let", e.span, "expression")
                if e.bindings:
                    last = e.bindings[-1].value.span
                    self.word("in", self.find("in", _between(last.path, _end(last), _start(e.body.span))),
                              "expression")
                later = []
                for b in e.bindings:  # each binding sees the ones before it
                    later.append((b.value, False, scope))
                    visible = _between(e.span.path, _end(b.value.span), _end(e.span))
                    sym = self.symbol(b.name, "local", b.name_span, b,
                                      _between(e.span.path, _start(b.name_span), _end(b.value.span)), visible)
                    scope = {**scope, b.name: sym}
                later.append((e.body, colour, scope))
                stack.extend(reversed(later))

    def name(self, e: s.Name, colour: bool, scope: dict[str, Symbol], call: bool = False) -> None:
        dotted = e.dotted
        local = scope.get(dotted) if len(e.parts) == 1 and not call else None
        if local is not None:
            self.use(dotted, "value", e.span, local=local)
        elif call and len(e.parts) == 1:
            self.use(dotted, "call", e.span)  # a definition, else the primitive (hover says which)
        elif dotted in catalogue.PRIMITIVES and (len(e.parts) > 1 or catalogue.reserved(dotted) or call):
            self.use(dotted, "primitive", e.span)
        elif call:
            self.use(dotted, "primitive", e.span)  # an unknown primitive: hover says so
        elif len(e.parts) == 2:  # Message.field
            first = s.Span(e.span.path, e.span.line, e.span.column, e.span.line, e.span.column + len(e.parts[0]))
            last = s.Span(e.span.path, e.span.end_line, e.span.end_column - len(e.parts[1]), e.span.end_line,
                          e.span.end_column)
            self.use(e.parts[0], "value", first)
            self.use(e.parts[1], "field", last)
        elif dotted in palette.TARGET_INDEX:
            self.use(dotted, "colour", e.span)
        else:
            self.use(dotted, "value", e.span)  # a declared name (or a primitive's, used bare)


def _start(sp: s.Span) -> tuple[int, int]:
    return sp.line, sp.column


def _end(sp: s.Span) -> tuple[int, int]:
    return sp.end_line, sp.end_column


def _between(path: str, start: tuple[int, int], end: tuple[int, int]) -> s.Span:
    return s.Span(path, start[0], start[1], end[0], end[1])


def _span_from(sp: s.Span, width: int) -> s.Span:
    """The first ``width`` characters of ``sp`` (a keyword at its start)."""
    return s.Span(sp.path, sp.line, sp.column, sp.line, sp.column + width)


def _covers(sp: s.Span | None, line: int, column: int) -> bool:
    return sp is not None and (sp.line, sp.column) <= (line, column) <= (sp.end_line, sp.end_column)


# ---- the files that see each other ----------------------------------------------------------


class Project:
    """Every file the server has indexed, and the behaviours compiled for diagnostics.

    ``read(path)`` gives a file's current text: the editor's buffer for an open file, else the
    file on disk (None if it cannot be read)."""

    def __init__(self, read: Callable[[Path], str | None], roots: Iterable[Path] = ()):
        self.read = read
        self.roots = [Path(r) for r in roots]
        self.files: dict[Path, FileIndex] = {}
        self.compiled: dict[Path, Compiled] = {}  # the last load() of each behaviour

    def index(self, path: Path, editing: int | None = None) -> FileIndex | None:
        """The index of ``path``'s current text, or its last good one while it does not parse
        (``editing``: the line the author is typing on, the first to leave out then)."""
        text = self.read(path)
        known = self.files.get(path)
        if text is None:
            return known
        if known is not None and known.text == text:
            return known
        fresh = index_text(path, text)
        if fresh is not None:
            self.files[path] = fresh
            return fresh
        # While the author types: the text less its broken lines, else the last text that parsed.
        partial = index_partial(path, text, editing)
        if partial is not None:
            return partial
        if known is not None:
            known.stale = True
        return known

    def forget(self, path: Path) -> None:
        self.files.pop(path, None)

    def included(self, path: Path, editing: int | None = None) -> list[FileIndex]:
        """``path`` and every file it includes, each once."""
        out: list[FileIndex] = []
        seen: set[Path] = set()
        todo = [path]
        while todo:
            p = todo.pop(0)
            if p in seen:
                continue
            seen.add(p)
            idx = self.index(p, editing if p == path else None)
            if idx is not None:
                out.append(idx)
                todo.extend(idx.includes)
        return out

    def includers(self, path: Path) -> list[Path]:
        """The behaviours (files with no ``fragment`` header) that include ``path``, directly or
        through other fragments, among the .fsm files under the roots (or beside ``path``)."""
        roots = self.roots or [path.parent.parent if path.parent.parent != path.parent else path.parent]
        candidates: list[Path] = []
        for root in roots:
            for found in sorted(Path(root).rglob("*.fsm")):
                candidates.append(found.resolve())
                if len(candidates) >= MAX_WORKSPACE_FILES:
                    break
        candidates.extend(p for p in self.files if p not in candidates)
        result = []
        for c in candidates:
            if c == path:
                continue
            idx = self.index(c)
            if idx is None or idx.is_fragment:
                continue
            if path in {f.path for f in self.included(c)[1:]}:
                result.append(c)
        return result

    def scope(self, path: Path, editing: int | None = None) -> list[FileIndex]:
        """The files whose names ``path`` sees: its own closure, and for a fragment (or a file
        that some behaviour includes) the closures of the behaviours that include it."""
        files = {f.path: f for f in self.included(path, editing)}
        me = files.get(path)
        if me is None or me.is_fragment or me.module.header is None:
            for behaviour in self.includers(path):
                for f in self.included(behaviour):
                    files.setdefault(f.path, f)
        return list(files.values())

    # ---- questions ------------------------------------------------------------------------------
    def at(self, path: Path, line: int, column: int) -> Symbol | Use | None:
        idx = self.index(path)
        return idx.at(line, column) if idx else None

    def definitions(self, path: Path, line: int, column: int) -> list[Symbol | Path]:
        """Where the name at (line, column) is declared: symbols, or a file for an include."""
        item = self.at(path, line, column)
        if item is None:
            return []
        if isinstance(item, Symbol):
            return [item]
        if item.kind == "include":
            return [item.target] if item.target is not None else []
        return self._declarations(path, item)

    def _declarations(self, path: Path, use: Use) -> list[Symbol]:
        if use.local is not None:
            return [use.local]
        kinds = USE_KINDS.get(use.kind)
        if kinds is None:
            return []
        return [sym for f in self.scope(path) for sym in f.symbols if sym.name == use.name and sym.kind in kinds]

    def references(self, path: Path, line: int, column: int, declaration: bool = True) -> list[Symbol | Use]:
        """Every use of the name at (line, column) in the files that see it (and the
        declarations, with ``declaration``)."""
        item = self.at(path, line, column)
        if item is None:
            return []
        if isinstance(item, Use) and item.kind == "include":
            target = item.target
            return [u for f in self.scope(path) for u in f.uses if u.kind == "include" and u.target == target]
        if isinstance(item, Use) and item.kind in TABLE_KINDS:
            return [u for f in self.scope(path) for u in f.uses if u.kind == item.kind and u.name == item.name]
        targets = [item] if isinstance(item, Symbol) else self._declarations(path, item)
        if not targets:
            if isinstance(item, Use) and item.kind == "call":  # a primitive's calls
                return [u for f in self.scope(path) for u in f.uses
                        if u.kind in ("call", "primitive") and u.name == item.name
                        and not (u.kind == "call" and self._declarations(path, u))]
            return []
        if targets[0].kind in LOCAL_KINDS:  # a name bound in one declaration: its uses there
            target = targets[0]
            uses = [u for f in self.scope(target.path) if f.path == target.path for u in f.uses
                    if u.local is not None and _same(u.local, target)]
            return ([target] if declaration else []) + uses
        kinds = {t.kind for t in targets}
        name = targets[0].name
        scope = self.scope(targets[0].path)
        found: list[Symbol | Use] = []
        if declaration:
            found += [sym for f in scope for sym in f.symbols if sym.name == name and sym.kind in kinds]
        for f in scope:
            for u in f.uses:
                if u.name == name and kinds & set(USE_KINDS.get(u.kind, ())):
                    found.append(u)
        return found

    def hover(self, path: Path, line: int, column: int) -> tuple[str, s.Span] | None:
        """Markdown about the name at (line, column), and the span it is about."""
        item = self.at(path, line, column)
        if item is None:
            return None
        if isinstance(item, Use):
            if item.kind == "primitive":
                return _primitive_text(item.name), item.span
            if item.kind == "keyword":
                return _keyword_text(item.callee, item.name), item.span
            if item.kind == "colour":
                return _colour_text(item.name), item.span
            if item.kind == "type":
                return _type_text(item.name), item.span
            if item.kind == "include":
                idx = self.index(item.target) if item.target else None
                if idx is None:
                    return f"`{item.name}`: {item.target} (not found, or not .fsm text that parses)", item.span
                text = f"`{item.name}`: {item.target}"
                head = idx.module.header
                if head is not None:
                    text += f"\n\n{head.kind} `{head.name}`" + (f": {head.doc}" if head.doc else "")
                return text, item.span
            if item.kind == "word":
                return _word_text(item.name, item.callee), item.span
            targets = self._declarations(path, item)
            if not targets:
                if item.kind == "call" or (item.kind == "value" and item.name in catalogue.PRIMITIVES):
                    return _primitive_text(item.name), item.span
                return None
            return "\n\n---\n\n".join(dict.fromkeys(self._symbol_text(t) for t in targets)), item.span
        return self._symbol_text(item), item.span

    def _compiled_graphs(self, path: Path):
        for p in [path, *self.includers(path)]:
            c = self.compiled.get(p)
            if c is not None and c.graph is not None:
                yield c.graph

    def _symbol_text(self, sym: Symbol) -> str:
        d = sym.decl
        where = f"\n\n*{sym.path.name}:{sym.span.line}*"
        # The text the symbol's spans are in: the file's current one (indexed, or less its broken
        # lines), unless the index is the last one that parsed.
        known = self.files.get(sym.path)
        text = known.text if known is not None and known.stale else self.read(sym.path)
        if text is None:
            text = known.text if known is not None else ""
        if sym.kind == "param":
            typ, default = _param_type(self, sym)
            unit = _unit_of(d.value, typ)
            head = f"```fsm\nparam {d.name} = {_slice(text, d.value.span)}\n```"
            facts = f"parameter · {typ or 'type unknown'}" + (f" · unit {unit}" if unit else "")
            if default is not None:
                facts += f" · default {default}"
            robot = catalogue.ROBOT_PARAMETERS.get(d.name)
            extra = f"\n\nconfigures the robot: {robot[2]}" if robot else ""
            return head + "\n" + facts + (f"\n\n{d.doc}" if d.doc else "") + extra + where
        if sym.kind == "var":
            typ = d.type_name or _var_type(self, sym)
            head = f"```fsm\nvar {d.name}{': ' + d.type_name if d.type_name else ''} = {_slice(text, d.value.span)}\n```"
            unit = _display_unit(typ)
            facts = f"variable · {typ or 'type unknown'}" + (f" · unit {unit}" if unit else "")
            return head + "\n" + facts + (f"\n\n{d.doc}" if d.doc else "") + where
        if sym.kind == "field":
            return _field_text(d) + where
        if sym.kind == "member":
            value = d.members.index(sym.name)
            return f"enum member `{sym.name}` of message field `{d.name}`: value {value}" + where
        if sym.kind == "message":
            total = sum(2 if f.encoding == "u16" else 1 for f in d.fields if f.bit is None)
            return (f"```fsm\nmessage {d.name}[{d.size}]\n```\nthe message every robot broadcasts: "
                    f"{d.size} bytes, {len(d.fields)} fields ({total} whole bytes in use)" + where)
        if sym.kind == "state":
            markers = " ".join(m for m, _ in d.markers)
            head = f"```fsm\nstate {d.name}{' ' + markers if markers else ''}\n```"
            return head + (f"\n{d.doc}" if d.doc else "") + where
        if sym.kind == "transition":
            sources = ", ".join(n for n, _ in d.sources)
            priority = f" priority {d.priority}" if d.priority is not None else ""
            head = f"```fsm\ntransition {d.label}: {sources} -> {d.target}{priority}\n```"
            return head + (f"\n{d.doc}" if d.doc else "") + where
        if sym.kind == "definition":
            source = _source(text, d.span)
            if d.doc:
                source = re.sub(r'\s*"(?:[^"\\\n]|\\.)*"\s*$', "", source)
            facts = ("definition · a formula with parameters, bound to the arguments' values" if d.formals
                     else "definition · a named formula") + ", computed where it is used"
            return f"```fsm\n{source}\n```\n{facts}" + (f"\n\n{d.doc}" if d.doc else "") + where
        if sym.kind == "action":
            facts = f"action block · {_actions_count(d.actions)}, run where `do {d.name}` stands"
            return (f"```fsm\n{_action_source(text, d)}\n```\n{facts}" + (f"\n\n{d.doc}" if d.doc else "")
                    + where)
        if sym.kind == "formal":
            what = "definition" if isinstance(d, s.Definition) else "action block"
            head = f"```fsm\n{_signature(d)}\n```"
            return (head + f"\nparameter `{sym.name}` of {what} `{d.name}`: the argument's value, computed once"
                    + where)
        if sym.kind == "local":
            head = f"```fsm\nlet {d.name} = {_source(text, d.value.span)}\n```"
            facts = ("local value · computed here, for the rest of the block" if isinstance(d, s.LetAction)
                     else "local value (`let ... in`) · computed once, for what follows it")
            return head + "\n" + facts + where
        if sym.kind == "metric":
            head = f"```fsm\nmetric {d.name} = {_source(text, d.value.span)}\n```"
            facts = ("swarm metric · measured over every robot after each control step; in the "
                     "summary, the trace and `fsmlang plot`")
            return head + "\n" + facts + (f"\n\n{d.doc}" if d.doc else "") + where
        if sym.kind == "every":
            return (f"```fsm\nevery {d.hook} {{ … }}\n```\n{_actions_count(d.actions)} every (alive) "
                    "robot runs at the start of every control step, whatever its state, before the "
                    "transitions" + where)
        if sym.kind == "stop":
            if d.condition is None:
                return ("```fsm\nstop never\n```\nthe run goes on until the tick cap "
                        "(no `terminal` state or settled path ends it)" + where)
            return (f"```fsm\nstop when {_source(text, d.condition.span)}\n```\nthe run ends after the step "
                    "in which the condition holds for every robot that has not failed (or at the tick cap)"
                    + where)
        return f"`{sym.name}`"

    # ---- completion -----------------------------------------------------------------------------
    def completions(self, path: Path, text: str, line: int, column: int) -> list[Completion]:
        """What may be typed at (line, column) of ``text`` (the buffer, which may not parse)."""
        lines = text.split("\n")
        current = lines[line - 1] if line <= len(lines) else ""
        before = current[: column - 1]
        scope = self.scope(path, editing=line)
        symbols = [sym for f in scope for sym in f.symbols]
        dotted = re.search(r"([A-Za-z_]\w*)\.(\w*)$", before)
        if dotted:
            head = dotted.group(1)
            items = [Completion(p[len(head) + 1:], "primitive", signature(catalogue.PRIMITIVES[p]),
                                catalogue.PRIMITIVES[p].doc, (_snippet(p) or "")[len(head) + 1:] or None)
                     for p in catalogue.PRIMITIVES if p.startswith(head + ".")]
            messages = [sym for sym in symbols if sym.kind == "message" and sym.name == head]
            items += [Completion(sym.name, "field", _field_text(sym.decl).split("\n")[1], sym.decl.doc)
                      for sym in symbols if messages and sym.kind == "field"]
            return items
        states = [Completion(sym.name, "state", "state", sym.decl.doc)
                  for sym in _unique(sym for sym in symbols if sym.kind == "state")]
        if re.search(r"->\s*\w*$", before) or re.match(r"\s*transition\s+\w+\s*(\"(?:[^\"\\]|\\.)*\")?\s*:[\w\s,]*$",
                                                         before):
            return states
        if re.match(r"\s*on\s+\w*$", before):
            return [Completion(h, "keyword", "hook", "") for h in vocabulary.hooks()]
        if re.search(r"(?<![\w.])do\s+\w*$", before):  # an action block's name
            return [Completion(sym.name, "action", _signature(sym.decl), sym.decl.doc, _call_snippet(sym.decl))
                    for sym in _unique(sym for sym in symbols if sym.kind == "action")]
        if re.match(r"\s*every\s+\w*$", before):
            return [Completion("tick", "keyword", "hook", _word_text("every"))]
        if re.match(r"\s*stop\s+\w*$", before):
            return [Completion(w, "keyword", "keyword", _word_text("stop", w)) for w in ("when", "never")]
        if re.match(r"\s*var\s+\w+\s*:\s*\w*$", before):
            return [Completion(t, "type", "type", "") for t in vocabulary.type_names()]
        if re.match(r"\s*led\b", before) or re.search(r"camera\.\w+\(\s*[\w|\s]*$", before):
            colours = [Completion(c, "colour", palette.hex_colour(c), _colour_text(c)) for c in vocabulary.colours()]
            if re.match(r"\s*led\b", before):
                colours = [c for c in colours if c.label in palette.COLOURS]
            return colours + [Completion(k, "keyword", "keyword", "") for k in ("if", "then", "else")]
        items = [Completion(p, "primitive", signature(spec), spec.doc, _snippet(p))
                 for p, spec in catalogue.PRIMITIVES.items()]
        here = [sym for f in scope if f.path == path for sym in f.symbols
                if sym.kind in LOCAL_KINDS and _covers(sym.visible, line, column)]
        for sym in _unique([*reversed(here), *(sym for sym in symbols if sym.kind in VALUE_KINDS)]):
            snippet = _call_snippet(sym.decl) if sym.kind == "definition" else None
            doc = getattr(sym.decl, "doc", "") if sym.kind not in LOCAL_KINDS else ""
            items.append(Completion(sym.name, sym.kind, _short(self, sym), doc, snippet))
        items += [Completion(k, "keyword", "keyword", "") for k in vocabulary.keywords()]
        items += [Completion(c, "colour", palette.hex_colour(c), "") for c in vocabulary.colours()]
        return items


@dataclass(frozen=True)
class Completion:
    label: str
    kind: str  # primitive | state | param | var | field | member | definition | action | formal | local
    #            | keyword | colour | type
    detail: str
    doc: str
    snippet: str | None = None  # with ${1:arg} placeholders, for clients that take snippets


def _unique(symbols: Iterable[Symbol]) -> Iterator[Symbol]:
    seen = set()
    for sym in symbols:
        if sym.name not in seen:
            seen.add(sym.name)
            yield sym


def _same(a: Symbol, b: Symbol) -> bool:
    """One binding, in two indexes of one text (a broken text is indexed afresh each time)."""
    return a is b or (a.path, a.kind, a.name, a.span) == (b.path, b.kind, b.name, b.span)


def _actions_count(actions) -> str:
    count = len(actions)
    return "no actions" if count == 0 else f"{count} action{'s' * (count != 1)}"


def _signature(d) -> str:
    """``let NAME(a, b)`` or ``action NAME(a, b)``: how a definition or action block is used."""
    keyword = "let" if isinstance(d, s.Definition) else "action"
    formals = "" if d.formals is None else f"({', '.join(n for n, _ in d.formals)})"
    return f"{keyword} {d.name}{formals}"


def _call_snippet(d) -> str | None:
    if not d.formals:
        return None
    return f"{d.name}({', '.join(f'${{{i}:{n}}}' for i, (n, _) in enumerate(d.formals, 1))})"


MAX_SOURCE_LINES = 12  # of a definition's or action block's source in a hover


def _source(text: str, span: s.Span) -> str:
    """The source of ``span`` as written, its later lines less the indentation of its first
    column (so that a formula laid out over several lines keeps its layout), at most
    ``MAX_SOURCE_LINES`` lines."""
    lines = text.split("\n")
    if span.line > len(lines):
        return "…"
    if span.line == span.end_line:
        return lines[span.line - 1][span.column - 1: span.end_column - 1]
    rows = [lines[span.line - 1][span.column - 1:]] + lines[span.line: min(span.end_line, len(lines))]
    if span.end_line <= len(lines):
        rows[-1] = rows[-1][: span.end_column - 1]
    indent = span.column - 1
    for i in range(1, len(rows)):
        strip = min(indent, len(rows[i]) - len(rows[i].lstrip()))
        rows[i] = rows[i][strip:].rstrip()
    if len(rows) > MAX_SOURCE_LINES:
        rows = rows[:MAX_SOURCE_LINES] + ["…"]
    return "\n".join(rows)


def _action_source(text: str, d: s.ActionBlock) -> str:
    """``action NAME(a) { ... }`` with the block's actions as written."""
    head = _signature(d)
    if not d.actions:
        return head + " {}"
    first, last = d.actions[0].span, d.actions[-1].span
    body = _source(text, s.Span(first.path, first.line, first.column, last.end_line, last.end_column))
    if first.line == last.end_line and "\n" not in body:
        return f"{head} {{ {body} }}"
    return head + " {\n" + "\n".join("  " + row for row in body.split("\n")) + "\n}"


def _snippet(name: str) -> str | None:
    spec = catalogue.PRIMITIVES[name]
    required = [a for a in spec.args if not a.optional]
    if not spec.args:
        return None
    parts = [f"${{{i}:{a.name}}}" for i, a in enumerate(required, 1)]
    return f"{name}({', '.join(parts)})"


def _slice(text: str, span: s.Span) -> str:
    """The source of ``span`` (its first line and "…" when it runs over several)."""
    lines = text.split("\n")
    if span.line > len(lines):
        return "…"
    if span.line != span.end_line:
        return lines[span.line - 1][span.column - 1:].strip() + " …"
    return lines[span.line - 1][span.column - 1: span.end_column - 1]


def _param_type(project: Project, sym: Symbol) -> tuple[str | None, str | None]:
    for graph in project._compiled_graphs(sym.path):
        for p in graph.params:
            if p.name == sym.name:
                typ = types.TYPE_NAMES.get(p.type) or _named_type(p.type)
                shown = (types.format_quantity(p.default, typ) if typ and typ.is_quantity and not isinstance(p.default, bool)
                         else str(p.default).lower())
                return p.type, shown
    value = sym.decl.value
    if isinstance(value, s.Number):
        return (types.UNITS[value.unit][0].name if value.unit else "number"), None
    if isinstance(value, s.Boolean):
        return "bool", None
    return None, None


def _var_type(project: Project, sym: Symbol) -> str | None:
    for graph in project._compiled_graphs(sym.path):
        for v in graph.variables:
            if v.name == sym.name:
                return v.type
    value = sym.decl.value
    if isinstance(value, s.Number):
        return types.UNITS[value.unit][0].name if value.unit else "number"
    if isinstance(value, s.Boolean):
        return "bool"
    return None


def _named_type(name: str) -> types.Type | None:
    for dim, named in types.DIM_NAMES.items():
        if named == name:
            return types.quantity(dim)
    return None


def _display_unit(type_name: str | None) -> str:
    typ = types.TYPE_NAMES.get(type_name or "") or _named_type(type_name or "")
    if typ is None or not typ.is_quantity:
        return ""
    return types.DISPLAY_UNIT.get(typ.dim, ("", 1.0))[0]


def _unit_of(value, type_name: str | None) -> str:
    if isinstance(value, s.Number) and value.unit:
        return value.unit
    return _display_unit(type_name)


def _short(project: Project, sym: Symbol) -> str:
    if sym.kind == "param":
        return f"parameter · {_param_type(project, sym)[0] or '?'}"
    if sym.kind == "var":
        return f"variable · {sym.decl.type_name or _var_type(project, sym) or '?'}"
    if sym.kind == "field":
        return f"message field · {sym.decl.encoding}"
    if sym.kind in ("definition", "action"):
        return _signature(sym.decl)
    if sym.kind == "formal":
        return f"parameter of `{sym.decl.name}`"
    if sym.kind == "local":
        return "local value (`let`)"
    return sym.kind


def _field_text(f: s.FieldDecl) -> str:
    size = 2 if f.encoding == "u16" else 1
    encoding = f"enum({', '.join(f.members)})" if f.encoding == "enum" else f.encoding
    head = (f"```fsm\n{f.name}: {encoding}{' in ' + f.unit if f.unit else ''} @ {f.offset}"
            f"{' bit ' + str(f.bit) if f.bit is not None else ''}\n```")
    if f.bit is not None:
        where = f"byte {f.offset}, bit {f.bit} (1 bit)"
    elif size == 2:
        where = f"bytes {f.offset}–{f.offset + 1} (16 bits, high byte first)"
    else:
        where = f"byte {f.offset} (8 bits)"
    facts = f"message field · {where}"
    if f.unit:
        typ, scale = types.UNITS[f.unit]
        facts += f" · unit {f.unit} ({typ.name}; one count = {types.format_quantity(scale, typ)})"
    if f.encoding == "enum":
        facts += " · values " + ", ".join(f"{m} = {i}" for i, m in enumerate(f.members))
    return head + "\n" + facts + (f"\n\n{f.doc}" if f.doc else "")


def _primitive_text(name: str) -> str:
    spec = catalogue.PRIMITIVES.get(name)
    if spec is None:
        return f"`{name}`: no such primitive"
    if spec.kind == "sender":
        what = "the sender of a received message: only inside a message predicate or a per-message argument"
    elif spec.kind == "query":
        what = "function (computed at check time on constants)" if spec.fold is not None else "sensor query"
    else:
        what = "motion primitive (a vector for `move`)"
    return f"```fsm\n{signature(spec)}\n```\n{what}\n\n{spec.doc}"


# What the language's own words do (hover on them; the `let` of each place it may stand).
WORDS = {
    ("let", "definition"): "`let NAME = EXPR` or `let NAME(a, b) = EXPR` at the top level: a **definition**, "
                           "a named formula. Each use stands for the formula as if it were written there: "
                           "typed and computed there, each time; `NAME(x, y)` binds the parameters to the "
                           "arguments' values, each computed once.",
    ("let", "expression"): "`let a = X, b = Y in E`: names for values computed once, for the expression "
                           "after `in` (each binding sees the ones before it).",
    ("in", "expression"): "`let a = X, b = Y in E`: `E`, with `a` and `b` naming values computed once.",
    ("let", "block"): "`let NAME = EXPR` in a block: a name for a value computed here, for the rest of the "
                      "block (and the blocks in it).",
    ("action", ""): "`action NAME { ... }` or `action NAME(a, b) { ... }`: an **action block**, named "
                    "actions that `do NAME` runs where it stands, as if they were written there.",
    ("do", ""): "`do NAME` or `do NAME(a, b)`: run the actions of the action block `NAME` here (its "
                "parameters bound to the arguments' values, each computed once).",
    ("priority", ""): "`priority N`: the transitions leaving a state are tried higher priority first "
                      "(an integer from -1000 to 1000; default 0), among equal priorities in declared "
                      "order (an included file's first).",
    ("every", ""): "`every tick { ... }`: actions every (alive) robot runs at the start of every control "
                   "step, whatever its state, before the transitions; at most one.",
    ("stop", "when"): "`stop when COND`: the run ends after the step in which COND holds for every robot "
                      "that has not failed.",
    ("stop", "never"): "`stop never`: the run goes on until the tick cap (a controller that runs for ever).",
    ("metric", ""): "`metric NAME = EXPR`: a number about the whole swarm (a built-in such as "
                    "`delivered(food)` or `largest_cluster(within: 30cm)`, `sum`/`mean`/`min`/`max`/`count` "
                    "of a robot's value, or arithmetic of them), measured after every control step; in "
                    "the summary, the trace, `fsmlang plot` and `stop when`.",
    ("record", ""): "`record a, b`: variables and message fields that the trace keeps for every robot "
                    "and recorded tick (`extra.NAME` arrays).",
    ("pick_up", "world"): f"`pick_up` or `pick_up(KIND)`: {catalogue.ACTIONS['pick_up'].doc}",
    ("drop", "world"): f"`drop` or `drop(in: nest)`: {catalogue.ACTIONS['drop'].doc}",
}


def _word_text(word: str, where: str = "") -> str:
    return WORDS.get((word, where)) or WORDS.get((word, "")) or f"`{word}`"


def _keyword_text(callee: str, name: str) -> str:
    spec = catalogue.PRIMITIVES.get(callee) or catalogue.ACTIONS.get(callee)
    arg = next((a for a in spec.args if a.name == name), None) if spec else None
    if arg is None:
        return f"`{name}`: `{callee}` has no such argument"
    return (f"argument `{name}: {arg.type}` of `{callee}`" + (" (optional)" if arg.optional else "")
            + f"\n\n```fsm\n{signature(spec)}\n```")


def _colour_text(name: str) -> str:
    if name in palette.COLOURS:
        return f"LED colour `{name}` ({palette.hex_colour(name)})"
    return f"landmark `{name}` ({palette.hex_colour(name)}): the camera sees it; no robot shows it"


def _type_text(name: str) -> str:
    typ = types.TYPE_NAMES.get(name)
    if typ is None:
        return f"`{name}`: unknown type; one of {', '.join(types.TYPE_NAMES)}"
    unit = _display_unit(name)
    return f"type `{name}`" + (f" (shown in {unit})" if unit else "")
