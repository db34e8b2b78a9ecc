"""`fsmlang lsp`: a Language Server Protocol server for .fsm files, over stdio (pygls).

* **Diagnostics** — the checker's, as ``fsmlang check`` reports them (code, range, message and
  its ``help:`` hint), on open and save, and on change after a short pause (``debounce``
  seconds, 0.3 by default; ``initializationOptions: {"debounce": S}`` changes it). A
  behaviour's problems inside a file it includes are shown on the ``include`` line, with the
  exact place as related information. A fragment is checked in the behaviours that include it
  (its own syntax errors at once; the rest once it is saved, since the builder reads included
  files from disk).
* **Hover** — a parameter's or variable's type, unit, value and doc; a definition's formula and
  doc; an action block's actions and doc; a ``let`` binding's value, a definition's or action
  block's parameter; a primitive's signature and doc; a message field's bytes, bits, width and
  unit; a colour's RGB; a state's and a transition's doc; what ``every tick``, ``stop``,
  ``let``, ``in``, ``action``, ``do`` and ``priority`` do.
* **Go to definition / find references** — states, transitions, parameters, variables, message
  fields, enum members, definitions and action blocks (``do NAME``), across includes (a name a
  fragment reads resolves into the behaviours that include it); the names ``let`` binds and the
  parameters of definitions and action blocks, where they are visible; an ``include`` goes to
  the included file.
* **Completion** — primitives with their arguments, definitions (with their parameters), the
  ``let`` names and parameters visible there, state names after ``->``, action blocks after
  ``do``, colours after ``led``, hooks after ``on``, ``tick`` after ``every``, ``when`` and
  ``never`` after ``stop``, type names after ``var x:``, fields after ``Message.``.
* **Document symbols** — parameters, variables, the message and its fields, definitions and
  action blocks (their parameters under them), states, transitions, ``every tick`` and the
  ``stop`` rule. **Formatting** — ``fsmlang fmt``'s layout.

The index is built from the syntax tree and survives syntax errors: while a file does not
parse, navigation uses its last good version.
"""

from __future__ import annotations

import argparse
import asyncio
import functools
import logging
import sys
from pathlib import Path

from fsmlang import __version__
from fsmlang import syntax as s
from fsmlang.editor.index import Project, Symbol, Use, resolve

MISSING = "error: fsmlang lsp needs pygls: pip install 'fsmlang[lsp]'"
DEBOUNCE = 0.3  # seconds without typing before a changed document is checked again
UNNECESSARY = {"W302", "W504", "W600", "W601"}  # shown faded by editors that can

# pygls is an optional extra, imported when a server is built (so that `fsmlang --help` and the
# other commands do not pay for it): lsprotocol's types, once ``_pygls()`` has run.
lsp = None
COMPLETION_KIND: dict = {}
SYMBOL_KIND: dict = {}


def _pygls() -> bool:
    """Import pygls; False when it is not installed."""
    global lsp, from_fs_path, to_fs_path
    if lsp is not None:
        return True
    try:
        from lsprotocol import types
        from pygls.uris import from_fs_path, to_fs_path
    except ImportError:
        return False
    lsp = types
    COMPLETION_KIND.update({
        "primitive": lsp.CompletionItemKind.Function, "state": lsp.CompletionItemKind.Class,
        "param": lsp.CompletionItemKind.Constant, "var": lsp.CompletionItemKind.Variable,
        "field": lsp.CompletionItemKind.Field, "member": lsp.CompletionItemKind.EnumMember,
        "keyword": lsp.CompletionItemKind.Keyword, "colour": lsp.CompletionItemKind.Color,
        "type": lsp.CompletionItemKind.TypeParameter, "definition": lsp.CompletionItemKind.Value,
        "action": lsp.CompletionItemKind.Method, "formal": lsp.CompletionItemKind.Variable,
        "local": lsp.CompletionItemKind.Variable, "metric": lsp.CompletionItemKind.Property,
    })
    SYMBOL_KIND.update({
        "state": lsp.SymbolKind.Class, "transition": lsp.SymbolKind.Event, "param": lsp.SymbolKind.Constant,
        "var": lsp.SymbolKind.Variable, "message": lsp.SymbolKind.Struct, "field": lsp.SymbolKind.Field,
        "member": lsp.SymbolKind.EnumMember, "definition": lsp.SymbolKind.Function,
        "action": lsp.SymbolKind.Method, "formal": lsp.SymbolKind.TypeParameter,
        "every": lsp.SymbolKind.Event, "stop": lsp.SymbolKind.Boolean, "metric": lsp.SymbolKind.Property,
    })
    return True


class _Fsm:
    """The server's own work; ``server_class()`` mixes it into pygls's ``LanguageServer``."""

    def __init__(self, debounce: float = DEBOUNCE):
        super().__init__("fsmlang", __version__)
        self.debounce = debounce
        self.project = Project(self._read)
        self.pending: dict[str, asyncio.TimerHandle] = {}
        self.snippets = False

    # ---- files ----------------------------------------------------------------------------------
    def _read(self, path: Path) -> str | None:
        doc = self.workspace.text_documents.get(from_fs_path(str(path))) if self._has_workspace() else None
        if doc is not None:
            return doc.source
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return None

    def _has_workspace(self) -> bool:
        try:
            return self.workspace is not None
        except Exception:  # before `initialize` pygls has no workspace yet
            return False

    def path_of(self, uri: str) -> Path:
        return resolve(to_fs_path(uri) or uri)

    def text_of(self, path: Path) -> str:
        text = self._read(path)
        return text if text is not None else ""

    # ---- positions ------------------------------------------------------------------------------
    def range(self, span: s.Span, text: str) -> lsp.Range:
        lines = text.split("\n")
        codec = self.workspace.position_codec
        start = lsp.Position(line=max(span.line - 1, 0), character=max(span.column - 1, 0))
        end = lsp.Position(line=max(span.end_line - 1, 0), character=max(span.end_column - 1, 0))
        return lsp.Range(start=codec.position_to_client_units(lines, start),
                         end=codec.position_to_client_units(lines, end))

    def location(self, span: s.Span, path: Path) -> lsp.Location:
        return lsp.Location(uri=from_fs_path(str(path)), range=self.range(span, self.text_of(path)))

    def position(self, uri: str, position: lsp.Position) -> tuple[Path, int, int]:
        """The file and 1-based (line, column) of an LSP position."""
        doc = self.workspace.get_text_document(uri)
        server = doc.position_codec.position_from_client_units(doc.lines, position)
        return self.path_of(uri), server.line + 1, server.character + 1

    # ---- diagnostics ----------------------------------------------------------------------------
    def schedule(self, uri: str, delay: float) -> None:
        """Check ``uri`` after ``delay`` seconds, unless it changes again first."""
        old = self.pending.pop(uri, None)
        if old is not None:
            old.cancel()
        loop = asyncio.get_event_loop()
        if delay <= 0:
            self.publish(uri)
        else:
            self.pending[uri] = loop.call_later(delay, self.publish, uri)

    def publish(self, uri: str) -> None:
        self.pending.pop(uri, None)
        doc = self.workspace.text_documents.get(uri)
        if doc is None:
            return
        path = self.path_of(uri)
        try:
            diagnostics = self.diagnostics(path, doc.source)
        except Exception as err:  # a bug of ours must not take the server down
            logging.getLogger(__name__).exception("checking %s failed", path)
            diagnostics = [lsp.Diagnostic(range=lsp.Range(start=lsp.Position(line=0, character=0),
                                                          end=lsp.Position(line=0, character=1)),
                                          message=f"fsmlang: internal error: {type(err).__name__}: {err}",
                                          severity=lsp.DiagnosticSeverity.Error, source="fsmlang")]
        self.text_document_publish_diagnostics(
            lsp.PublishDiagnosticsParams(uri=uri, diagnostics=diagnostics, version=doc.version))

    def diagnostics(self, path: Path, text: str) -> list[lsp.Diagnostic]:
        from fsmlang.builder import load
        from fsmlang.parser import parse

        index = self.project.index(path)
        module, syntax = parse(text, str(path))
        fragment = (index.is_fragment if index is not None else False) or (
            module is not None and module.header is not None and module.header.kind == "fragment")
        if not fragment:
            compiled = load(str(path), text)
            self.project.compiled[path] = compiled
            return self._convert(compiled.diagnostics, path, text)
        found = list(syntax)
        if module is not None and self._saved(path, text):
            seen = set()
            for behaviour in self.project.includers(path):
                compiled = load(str(behaviour), self.text_of(behaviour))
                self.project.compiled[behaviour] = compiled
                for d in compiled.diagnostics:
                    key = (d.code, d.span.line, d.span.column, d.message)
                    if resolve(d.span.path) == path and key not in seen:
                        seen.add(key)
                        found.append(d)
        return self._convert(found, path, text)

    def _saved(self, path: Path, text: str) -> bool:
        try:
            return path.read_text(encoding="utf-8") == text
        except (OSError, UnicodeDecodeError):
            return False

    def _convert(self, diagnostics, path: Path, text: str) -> list[lsp.Diagnostic]:
        index = self.project.index(path)
        out = []
        for d in diagnostics:
            where = resolve(d.span.path)
            severity = lsp.DiagnosticSeverity.Error if d.severity == "error" else lsp.DiagnosticSeverity.Warning
            message = d.message + (f"\nhelp: {d.hint}" if d.hint else "")
            tags = [lsp.DiagnosticTag.Unnecessary] if d.code in UNNECESSARY else None
            if where == path:
                out.append(lsp.Diagnostic(range=self.range(d.span, text), message=message, severity=severity,
                                          code=d.code, source="fsmlang", tags=tags))
                continue
            # A problem in an included file: on the include that brings it in.
            include = self._include_towards(index, where)
            if include is None:
                continue
            shown = where.name
            out.append(lsp.Diagnostic(
                range=self.range(include.span, text),
                message=f"{shown}:{d.span.line}:{d.span.column}: {d.code} {message}",
                severity=severity, code=d.code, source="fsmlang",
                related_information=[lsp.DiagnosticRelatedInformation(
                    location=self.location(d.span, where), message=d.message)]))
        return out

    def _include_towards(self, index, target: Path) -> Use | None:
        if index is None:
            return None
        for use in index.uses:
            if use.kind == "include" and use.target is not None:
                if use.target == target or target in {f.path for f in self.project.included(use.target)}:
                    return use
        return None

    # ---- answers --------------------------------------------------------------------------------
    def symbol_location(self, item: Symbol | Use | Path) -> lsp.Location:
        if isinstance(item, Path):
            zero = lsp.Position(line=0, character=0)
            return lsp.Location(uri=from_fs_path(str(item)), range=lsp.Range(start=zero, end=zero))
        return self.location(item.span, item.path)

    def document_symbols(self, path: Path) -> list[lsp.DocumentSymbol]:
        index = self.project.index(path)
        if index is None:
            return []
        text = index.text
        top: list[lsp.DocumentSymbol] = []
        message: lsp.DocumentSymbol | None = None
        owners: dict[int, lsp.DocumentSymbol] = {}  # definitions and action blocks, by their node
        for sym in index.symbols:
            if sym.kind not in SYMBOL_KIND:  # the names a `let` binds: not in the outline
                continue
            extent = sym.extent or sym.span
            detail = ""
            name = sym.name
            d = sym.decl
            if sym.kind == "transition":
                edge = f"{', '.join(n for n, _ in d.sources)} -> {d.target}"
                name = f"{sym.name}: {edge}"
                detail = edge + (f" priority {d.priority}" if d.priority is not None else "")
            elif sym.kind == "state":
                detail = " ".join(m for m, _ in d.markers) or d.doc
            elif sym.kind in ("param", "var", "field", "metric"):
                detail = d.doc
            elif sym.kind in ("definition", "action"):
                formals = f"({', '.join(n for n, _ in d.formals)})" if d.formals is not None else ""
                detail = " ".join(x for x in (formals, d.doc) if x)
            elif sym.kind == "every":
                detail = f"{len(d.actions)} action{'s' * (len(d.actions) != 1)}"
            elif sym.kind == "stop" and d.condition is not None:
                detail = _first_line(text, d.condition.span)
            entry = lsp.DocumentSymbol(name=name, kind=SYMBOL_KIND[sym.kind], range=self.range(extent, text),
                                       selection_range=self.range(sym.span, text), detail=detail or None,
                                       children=[])
            if sym.kind == "message":
                message = entry
                top.append(entry)
            elif sym.kind in ("field", "member") and message is not None:
                if sym.kind == "field":
                    message.children.append(entry)
            elif sym.kind == "formal":
                owner = owners.get(id(d))
                if owner is not None:
                    owner.children.append(entry)
            else:
                if sym.kind in ("definition", "action"):
                    owners[id(d)] = entry
                top.append(entry)
        return top

    def completion_items(self, path: Path, line: int, column: int) -> list[lsp.CompletionItem]:
        text = self.text_of(path)
        items = []
        for c in self.project.completions(path, text, line, column):
            item = lsp.CompletionItem(label=c.label, kind=COMPLETION_KIND.get(c.kind), detail=c.detail or None,
                                      documentation=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=c.doc)
                                      if c.doc else None)
            if c.snippet and self.snippets:
                item.insert_text = c.snippet
                item.insert_text_format = lsp.InsertTextFormat.Snippet
            items.append(item)
        return items


def _first_line(text: str, span: s.Span) -> str:
    """The source of ``span`` on its first line ("…" after it when it goes on)."""
    lines = text.split("\n")
    if span.line > len(lines):
        return ""
    row = lines[span.line - 1]
    if span.line == span.end_line:
        return row[span.column - 1: span.end_column - 1]
    return row[span.column - 1:].rstrip() + " …"


@functools.cache
def server_class() -> type:
    from pygls.lsp.server import LanguageServer

    return type("FsmServer", (_Fsm, LanguageServer), {})


def build_server(debounce: float = DEBOUNCE):
    """The server with every feature registered (not started)."""
    if not _pygls():
        raise RuntimeError(MISSING)
    server = server_class()(debounce)

    @server.feature(lsp.INITIALIZE)
    def initialize(ls, params: lsp.InitializeParams):
        options = params.initialization_options or {}
        if isinstance(options, dict) and isinstance(options.get("debounce"), (int, float)):
            ls.debounce = max(0.0, float(options["debounce"]))
        roots = [to_fs_path(f.uri) for f in params.workspace_folders or []]
        if not roots and params.root_uri:
            roots = [to_fs_path(params.root_uri)]
        ls.project.roots = [Path(r).resolve() for r in roots if r]
        caps = params.capabilities.text_document
        completion = caps.completion if caps else None
        item = completion.completion_item if completion else None
        ls.snippets = bool(item and item.snippet_support)

    @server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
    def did_open(ls, params: lsp.DidOpenTextDocumentParams):
        ls.schedule(params.text_document.uri, 0)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(ls, params: lsp.DidChangeTextDocumentParams):
        ls.schedule(params.text_document.uri, ls.debounce)

    @server.feature(lsp.TEXT_DOCUMENT_DID_SAVE)
    def did_save(ls, params: lsp.DidSaveTextDocumentParams):
        ls.schedule(params.text_document.uri, 0)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
    def did_close(ls, params: lsp.DidCloseTextDocumentParams):
        uri = params.text_document.uri
        handle = ls.pending.pop(uri, None)
        if handle is not None:
            handle.cancel()
        ls.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(uri=uri, diagnostics=[]))

    @server.feature(lsp.TEXT_DOCUMENT_HOVER)
    def hover(ls, params: lsp.HoverParams):
        path, line, column = ls.position(params.text_document.uri, params.position)
        found = ls.project.hover(path, line, column)
        if found is None:
            return None
        text, span = found
        return lsp.Hover(contents=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=text),
                         range=ls.range(span, ls.text_of(path)))

    @server.feature(lsp.TEXT_DOCUMENT_DEFINITION)
    def definition(ls, params: lsp.DefinitionParams):
        path, line, column = ls.position(params.text_document.uri, params.position)
        return [ls.symbol_location(d) for d in ls.project.definitions(path, line, column)] or None

    @server.feature(lsp.TEXT_DOCUMENT_REFERENCES)
    def references(ls, params: lsp.ReferenceParams):
        path, line, column = ls.position(params.text_document.uri, params.position)
        found = ls.project.references(path, line, column, params.context.include_declaration)
        return [ls.symbol_location(r) for r in found] or None

    @server.feature(lsp.TEXT_DOCUMENT_COMPLETION,
                    lsp.CompletionOptions(trigger_characters=[".", ">", " ", ":"]))
    def completion(ls, params: lsp.CompletionParams):
        path, line, column = ls.position(params.text_document.uri, params.position)
        return lsp.CompletionList(is_incomplete=False, items=ls.completion_items(path, line, column))

    @server.feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    def document_symbol(ls, params: lsp.DocumentSymbolParams):
        return ls.document_symbols(ls.path_of(params.text_document.uri))

    @server.feature(lsp.TEXT_DOCUMENT_FORMATTING)
    def formatting(ls, params: lsp.DocumentFormattingParams):
        from fsmlang.format import FormatError, format_text

        doc = ls.workspace.get_text_document(params.text_document.uri)
        try:
            formatted = format_text(doc.source, str(ls.path_of(doc.uri)))
        except FormatError:
            return None  # the diagnostics already show the syntax error
        if formatted == doc.source:
            return []
        lines = doc.source.split("\n")
        end = lsp.Position(line=len(lines), character=0)
        return [lsp.TextEdit(range=lsp.Range(start=lsp.Position(line=0, character=0), end=end),
                             new_text=formatted)]

    return server


# ---- the command ----------------------------------------------------------------------------


def serve_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--debounce", type=float, default=DEBOUNCE, metavar="SECONDS",
                        help=f"pause after a change before checking again (default {DEBOUNCE})")
    parser.add_argument("--log", metavar="FILE", help="write the server's log to FILE")


def serve(args) -> int:
    if not _pygls():
        print(MISSING, file=sys.stderr)
        return 2
    if getattr(args, "log", None):
        logging.basicConfig(filename=args.log, level=logging.INFO)
    build_server(getattr(args, "debounce", DEBOUNCE)).start_io()
    return 0
