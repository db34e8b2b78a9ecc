"""`fsmlang lsp`, driven by a real LSP client (pygls's) over a pair of pipes, in this process.

The server runs in a thread on one end of the pipes (``start_io``, as on stdio); the client
sends ``initialize``, ``didOpen``, ``didChange`` ... and reads the answers and the published
diagnostics on the other end. Timeouts below only keep a broken server from hanging the suite;
nothing asserts how long anything takes.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import os
import sys
import threading
from pathlib import Path

import pytest

lsp = pytest.importorskip("lsprotocol.types")
pytest.importorskip("pygls")

from pygls.io_ import StdinAsyncReader, StdoutWriter, run_async  # noqa: E402
from pygls.lsp.client import LanguageClient  # noqa: E402
from pygls.uris import from_fs_path  # noqa: E402

from fsmlang.editor import server as fsm_server  # noqa: E402
from fsmlang.format import format_text  # noqa: E402

WAIT = 20  # seconds before a missing answer fails the test (never reached when all is well)

MAIN = '''behavior demo "a demo for the language server"

include "lib/parts.fsm"

param gap = 70cm "how far apart robots keep"
var count = 0 "visits so far"

message Data[5] {
  hops: u8 @ 0 "place in the chain"
  tail: flag @ 1 bit 2 "the chain's end"
  wait: u16 in ticks @ 2 "how long to wait"
  side: enum(left, right) @ 4 "which way"
}

state Exploring initial "looks around" {
  led if count > 0 then red_yellow else red
  move diffuse + 0.5 * wander(10deg)
  on entry { count += 1; hops = 0; side = left }
}

transition found "sees the goal 🎯": Exploring -> Resting
  when camera.sees(goal, within: gap) and received.any(hops == 0 and side == left and wait > 1s)
  then { wait = 5s }
'''

PARTS = '''fragment parts "states shared by demos"

state Resting "rests a while" {
  led white
  move hold
  on tick { tail = received.any(tail) }
}

transition wake: Resting -> Exploring
  when time_in_state > 5s and count < 3
'''


# The constructs of reuse: definitions (with parameters), action blocks, `let ... in`, a block's
# `let`, `every tick`, `stop`, `priority`; a definition and an action block from a fragment.
REUSE = '''behavior reuse "definitions, action blocks, every tick and a stop rule"

include "lib/moves.fsm"

param gap = 70cm "how far apart robots keep"
var count = 0 "visits so far"
var near = 0 "neighbours this tick"

message Data[1] {
  hops: u8 @ 0 "place in the chain"
}

let crowded(d) = received.count(within: d) > 3 "too many neighbours within d"
let chain = red | blue "the chain's colours"
let far = if count > 2 then gap
          else 2 * gap "far enough"

action note(digit) "appends a digit to count" {
  let shifted = count * 10
  count = shifted + digit
}

every tick { near = received.count(where: sender.range < gap) }

stop when let k = count in k > 5 or near > 10

state Exploring initial "looks around" {
  led red
  move roam
  on entry { do note(1); do settle; hops = 0 }
}

state Resting terminal "done" {
  led blue
}

transition tired: Exploring -> Resting priority 2
  when crowded(gap) and camera.sees(chain, within: far)
transition busy: Exploring -> Resting
  when let d = received.distance(hops > 0) in d > gap or d < sqrt(pow(gap, 2))
'''

MOVES = '''fragment moves "a motion and an action shared by demos"

let roam = diffuse + 0.5 * wander(10deg) "wanders about"

action settle "counts a visit" {
  count += 1
}
'''

PATH_FORMATION = Path(__file__).resolve().parent.parent / "behaviors" / "common" / "path_formation.fsm"
SUBGOAL = PATH_FORMATION.parent.parent / "subgoal.fsm"


def uri(path: Path) -> str:
    return from_fs_path(str(path))


def utf16(text: str, line: int, word: str, nth: int = 0) -> lsp.Position:
    """The LSP position (UTF-16 columns) of the ``nth`` ``word`` on 0-based ``line``."""
    row = text.split("\n")[line]
    at = -1
    for _ in range(nth + 1):
        at = row.index(word, at + 1)
    return lsp.Position(line=line, character=len(row[:at].encode("utf-16-le")) // 2)


def line_of(text: str, needle: str) -> int:
    return next(i for i, row in enumerate(text.split("\n")) if needle in row)


def line_of_column(text: str, needle: str) -> int:
    """The UTF-16 column just after the first ``needle`` (on the line ``line_of`` finds)."""
    row = text.split("\n")[line_of(text, needle)]
    return len(row[: row.index(needle) + len(needle)].encode("utf-16-le")) // 2


class Session:
    """A server thread and a client, joined by two pipes; the client's event loop runs in a
    thread of its own, so that one session serves every test of the module."""

    def __init__(self, root: Path, loop: asyncio.AbstractEventLoop):
        self.root, self.loop = root, loop
        self.published: list = []
        self.arrived = asyncio.Event()
        self.versions: dict[str, int] = {}

    def run(self, coroutine):
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(WAIT * 2)

    async def start(self) -> None:
        to_server, from_client = os.pipe()
        to_client, from_server = os.pipe()
        self.server = fsm_server.build_server()
        self.thread = threading.Thread(
            target=self.server.start_io,
            args=(os.fdopen(to_server, "rb"), os.fdopen(from_server, "wb")), daemon=True)
        self.thread.start()
        self.client = LanguageClient("test-client", "1")

        @self.client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
        def diagnostics(params):
            self.published.append(params)
            self.arrived.set()

        self.pipe = os.fdopen(from_client, "wb")
        self.client.protocol.set_writer(StdoutWriter(self.pipe))
        reader = StdinAsyncReader(os.fdopen(to_client, "rb"))
        self.reading = asyncio.ensure_future(run_async(self.client._stop_event, reader, self.client.protocol))
        caps = lsp.ClientCapabilities(text_document=lsp.TextDocumentClientCapabilities(
            completion=lsp.CompletionClientCapabilities(
                completion_item=lsp.ClientCompletionItemOptions(snippet_support=True))))
        await asyncio.wait_for(self.client.initialize_async(lsp.InitializeParams(
            capabilities=caps, root_uri=uri(self.root), initialization_options={"debounce": 0.02})), WAIT)
        self.client.initialized(lsp.InitializedParams())

    async def stop(self) -> None:
        try:
            await asyncio.wait_for(self.client.shutdown_async(None), WAIT)
            self.client.exit(None)
        finally:
            self.pipe.close()  # the server's reader sees the end of its input
            self.client._stop_event.set()
            await asyncio.wait_for(self.reading, WAIT)

    async def close_all(self) -> None:
        for u in self.versions:
            self.client.text_document_did_close(lsp.DidCloseTextDocumentParams(
                text_document=lsp.TextDocumentIdentifier(uri=u)))
        self.versions.clear()

    # ---- documents ----------------------------------------------------------------------------
    def open(self, path: Path, text: str | None = None) -> str:
        text = path.read_text(encoding="utf-8") if text is None else text
        u = uri(path)
        self.versions[u] = 1
        self.client.text_document_did_open(lsp.DidOpenTextDocumentParams(
            text_document=lsp.TextDocumentItem(uri=u, language_id="fsm", version=1, text=text)))
        return u

    def change(self, u: str, text: str) -> int:
        self.versions[u] += 1
        self.client.text_document_did_change(lsp.DidChangeTextDocumentParams(
            text_document=lsp.VersionedTextDocumentIdentifier(uri=u, version=self.versions[u]),
            content_changes=[lsp.TextDocumentContentChangeWholeDocument(text=text)]))
        return self.versions[u]

    def save(self, u: str) -> None:
        self.client.text_document_did_save(lsp.DidSaveTextDocumentParams(
            text_document=lsp.TextDocumentIdentifier(uri=u)))

    async def diagnostics(self, u: str, version: int | None = None) -> list[lsp.Diagnostic]:
        """The diagnostics published for ``u`` (for ``version``, when given), waiting for them."""
        async def wait():
            while True:
                for params in reversed(self.published):
                    if params.uri == u and (version is None or params.version == version):
                        return list(params.diagnostics)
                self.arrived.clear()
                await self.arrived.wait()
        return await asyncio.wait_for(wait(), WAIT)

    # ---- requests -----------------------------------------------------------------------------
    async def hover(self, u, pos):
        return await asyncio.wait_for(self.client.text_document_hover_async(lsp.HoverParams(
            text_document=lsp.TextDocumentIdentifier(uri=u), position=pos)), WAIT)

    async def definition(self, u, pos):
        return await asyncio.wait_for(self.client.text_document_definition_async(lsp.DefinitionParams(
            text_document=lsp.TextDocumentIdentifier(uri=u), position=pos)), WAIT)

    async def references(self, u, pos):
        return await asyncio.wait_for(self.client.text_document_references_async(lsp.ReferenceParams(
            text_document=lsp.TextDocumentIdentifier(uri=u), position=pos,
            context=lsp.ReferenceContext(include_declaration=True))), WAIT)

    async def completion(self, u, pos):
        result = await asyncio.wait_for(self.client.text_document_completion_async(lsp.CompletionParams(
            text_document=lsp.TextDocumentIdentifier(uri=u), position=pos)), WAIT)
        return {item.label: item for item in result.items}

    async def symbols(self, u):
        return await asyncio.wait_for(self.client.text_document_document_symbol_async(
            lsp.DocumentSymbolParams(text_document=lsp.TextDocumentIdentifier(uri=u))), WAIT)

    async def formatting(self, u):
        return await asyncio.wait_for(self.client.text_document_formatting_async(lsp.DocumentFormattingParams(
            text_document=lsp.TextDocumentIdentifier(uri=u),
            options=lsp.FormattingOptions(tab_size=2, insert_spaces=True))), WAIT)


@pytest.fixture(scope="module")
def lsp_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("lsp")
    for folder in (root / "demo", root / "other"):
        (folder / "lib").mkdir(parents=True)
        (folder / "main.fsm").write_text(MAIN, encoding="utf-8")
        (folder / "lib" / "parts.fsm").write_text(PARTS, encoding="utf-8")
    (root / "reuse" / "lib").mkdir(parents=True)
    (root / "reuse" / "main.fsm").write_text(REUSE, encoding="utf-8")
    (root / "reuse" / "lib" / "moves.fsm").write_text(MOVES, encoding="utf-8")
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    session = Session(root, loop)
    session.run(session.start())
    try:
        yield session
    finally:
        session.run(session.stop())
        session.thread.join(WAIT)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(WAIT)
        loop.close()


def session_test(fn):
    """Run ``async fn(session, folder)`` on the module's server, in a folder of main.fsm and
    lib/parts.fsm; the documents it opened are closed afterwards."""
    def test(lsp_session):
        lsp_session.published.clear()
        try:
            lsp_session.run(fn(lsp_session, lsp_session.root / "demo"))
        finally:
            lsp_session.run(lsp_session.close_all())
    test.__name__ = fn.__name__
    test.__doc__ = fn.__doc__
    return test


# ---- diagnostics ------------------------------------------------------------------------------


@session_test
async def test_diagnostics_on_open_and_change(session: Session, root: Path):
    main = root / "main.fsm"
    broken = MAIN.replace("within: gap)", "within: gapp)")
    u = session.open(main, broken)
    diags = await session.diagnostics(u, 1)
    assert sorted(d.code for d in diags) == ["E204", "W600"]  # `gap` is no longer read
    unused = next(d for d in diags if d.code == "W600")
    assert unused.severity == lsp.DiagnosticSeverity.Warning and list(unused.tags) == [lsp.DiagnosticTag.Unnecessary]
    d = next(d for d in diags if d.code == "E204")
    row = line_of(broken, "gapp")
    start = utf16(broken, row, "gapp")
    assert d.range.start == start and d.range.end.character == start.character + 4
    assert d.severity == lsp.DiagnosticSeverity.Error and d.source == "fsmlang"
    assert "`gapp` is not defined" in d.message and "help: did you mean `gap`?" in d.message
    # Fixed: the next check publishes no diagnostics for the new version.
    version = session.change(u, MAIN)
    assert await session.diagnostics(u, version) == []
    # A syntax error: reported with the parser's code, at its place.
    version = session.change(u, MAIN.replace("param gap = 70cm", "param gap = 70 cm"))
    diags = await session.diagnostics(u, version)
    assert [d.code for d in diags] == ["E101"] and diags[0].range.start.line == line_of(MAIN, "param gap")


@session_test
async def test_changes_are_checked_once_typing_pauses(session: Session, root: Path):
    main = root / "main.fsm"
    session.server.debounce = 3600  # no check until the pause ends (or a save)
    try:
        u = session.open(main)
        assert await session.diagnostics(u, 1) == []
        for typo in ("gapp", "gappp", "gapq"):
            session.change(u, MAIN.replace("within: gap)", f"within: {typo})"))
        # Requests are answered in order: once the hover is answered, the changes are handled,
        # and every diagnostic sent before the answer has arrived.
        await session.hover(u, lsp.Position(line=0, character=0))
        assert [p.version for p in session.published if p.uri == u and p.version is not None] == [1]
        assert list(session.server.pending) == [u]  # one check waiting, the earlier ones dropped
        session.save(u)
        diags = await session.diagnostics(u, 4)
        assert "`gapq` is not defined" in next(d.message for d in diags if d.code == "E204")
        assert [p.version for p in session.published if p.uri == u and p.version is not None] == [1, 4]
    finally:
        session.server.debounce = 0.02


@session_test
async def test_a_fragment_is_checked_in_the_behaviours_that_include_it(session: Session, root: Path):
    root = root.parent / "other"  # this test changes a file on disk
    parts = root / "lib" / "parts.fsm"
    # `count` is declared by main.fsm: fine in context. `counts` is not.
    bad = PARTS.replace("count < 3", "counts < 3")
    parts.write_text(bad, encoding="utf-8")
    u = session.open(parts)
    diags = await session.diagnostics(u, 1)
    assert [d.code for d in diags] == ["E204"] and "`counts`" in diags[0].message
    assert diags[0].range.start.line == line_of(bad, "counts")
    # The behaviour shows its fragment's problem on the include line, pointing at the place.
    m = session.open(root / "main.fsm")
    (d,) = await session.diagnostics(m, 1)
    assert d.code == "E204" and d.range.start.line == line_of(MAIN, "include")
    assert d.message.startswith(f"parts.fsm:{line_of(bad, 'counts') + 1}:")
    (related,) = d.related_information
    assert related.location.uri == u and related.location.range.start.line == line_of(bad, "counts")


# ---- hover ------------------------------------------------------------------------------------


@session_test
async def test_hover(session: Session, root: Path):
    u = session.open(root / "main.fsm")
    await session.diagnostics(u, 1)
    guard = line_of(MAIN, "when camera.sees")

    text = (await session.hover(u, utf16(MAIN, guard, "gap"))).contents.value
    assert "param gap = 70cm" in text and "length" in text and "unit cm" in text
    assert "how far apart robots keep" in text and "default 70cm" in text

    text = (await session.hover(u, utf16(MAIN, guard, "sees"))).contents.value
    assert "camera.sees(target: target, within: length?) -> bool" in text
    assert "The camera sees a blob" in text

    text = (await session.hover(u, utf16(MAIN, guard, "hops"))).contents.value
    assert "byte 0 (8 bits)" in text and "place in the chain" in text
    text = (await session.hover(u, utf16(MAIN, guard, "wait"))).contents.value
    assert "bytes 2–3 (16 bits" in text and "unit ticks" in text and "one count = 0.1s" in text
    text = (await session.hover(u, utf16(MAIN, line_of(MAIN, "tail:"), "tail"))).contents.value
    assert "byte 1, bit 2 (1 bit)" in text

    text = (await session.hover(u, utf16(MAIN, guard, "within"))).contents.value
    assert "argument `within: length` of `camera.sees` (optional)" in text
    text = (await session.hover(u, utf16(MAIN, line_of(MAIN, "led if"), "count"))).contents.value
    assert "variable · number" in text and "visits so far" in text
    text = (await session.hover(u, utf16(MAIN, guard, "left"))).contents.value
    assert "enum member `left` of message field `side`: value 0" in text
    hover = await session.hover(u, utf16(MAIN, line_of(MAIN, "led if"), "red_yellow"))
    assert "#f06e14" in hover.contents.value
    assert hover.range.start == utf16(MAIN, line_of(MAIN, "led if"), "red_yellow")


# ---- definitions and references --------------------------------------------------------------


@session_test
async def test_definitions_across_includes(session: Session, root: Path):
    main, parts = root / "main.fsm", root / "lib" / "parts.fsm"
    u = session.open(main)
    found = line_of(MAIN, "transition found")
    # After an emoji: the client counts UTF-16 units, the server characters.
    (loc,) = await session.definition(u, utf16(MAIN, found, "Resting"))
    assert loc.uri == uri(parts) and loc.range.start == utf16(PARTS, line_of(PARTS, "state Resting"), "Resting")
    (loc,) = await session.definition(u, utf16(MAIN, line_of(MAIN, "include"), "lib"))
    assert loc.uri == uri(parts) and loc.range.start.line == 0
    # From the fragment, a name its includer declares.
    p = session.open(parts)
    (loc,) = await session.definition(p, utf16(PARTS, line_of(PARTS, "count < 3"), "count"))
    assert loc.uri == u and loc.range.start == utf16(MAIN, line_of(MAIN, "var count"), "count")
    (loc,) = await session.definition(p, utf16(PARTS, line_of(PARTS, "wake:"), "Exploring"))
    assert loc.uri == u and loc.range.start.line == line_of(MAIN, "state Exploring")
    (loc,) = await session.definition(u, utf16(MAIN, line_of(MAIN, "on entry"), "hops"))
    assert loc.range.start == utf16(MAIN, line_of(MAIN, "hops: u8"), "hops")


@session_test
async def test_references(session: Session, root: Path):
    main, parts = root / "main.fsm", root / "lib" / "parts.fsm"
    u = session.open(main)
    refs = await session.references(u, utf16(MAIN, line_of(MAIN, "var count"), "count"))
    where = sorted((r.uri, r.range.start.line) for r in refs)
    assert where == sorted([(u, line_of(MAIN, "var count")), (u, line_of(MAIN, "led if")),
                            (u, line_of(MAIN, "on entry")), (uri(parts), line_of(PARTS, "count < 3"))])
    (ref,) = await session.references(u, utf16(MAIN, line_of(MAIN, "include"), "parts"))
    assert ref.uri == u and ref.range.start == utf16(MAIN, line_of(MAIN, "include"), '"lib')
    refs = await session.references(u, utf16(MAIN, line_of(MAIN, "state Exploring"), "Exploring"))
    assert sorted((r.uri, r.range.start.line) for r in refs) == sorted(
        [(u, line_of(MAIN, "state Exploring")), (u, line_of(MAIN, "transition found")),
         (uri(parts), line_of(PARTS, "wake:"))])


@session_test
async def test_navigation_survives_a_syntax_error(session: Session, root: Path):
    u = session.open(root / "main.fsm")
    await session.diagnostics(u, 1)
    broken = MAIN.replace("  then { wait = 5s }", "  then { wait = }")
    version = session.change(u, broken)
    assert [d.code for d in await session.diagnostics(u, version)] == ["E101"]
    (loc,) = await session.definition(u, utf16(broken, line_of(broken, "within: gap"), "gap"))
    assert loc.range.start == utf16(MAIN, line_of(MAIN, "param gap"), "gap")
    names = [s.name for s in await session.symbols(u)]
    assert "Exploring" in names


# ---- completion, symbols, formatting ---------------------------------------------------------


@session_test
async def test_completion(session: Session, root: Path):
    text = MAIN + "transition back: Resting -> \n"
    u = session.open(root / "main.fsm", text)
    last = len(text.split("\n")) - 2
    items = await session.completion(u, lsp.Position(line=last, character=len("transition back: Resting -> ")))
    assert {"Exploring", "Resting"} <= set(items) and "camera.sees" not in items
    assert items["Resting"].kind == lsp.CompletionItemKind.Class

    led = line_of(text, "led if")
    items = await session.completion(u, lsp.Position(line=led, character=len("  led ")))
    assert {"red", "red_yellow", "dashed_magenta"} <= set(items) and "goal" not in items
    assert items["red"].kind == lsp.CompletionItemKind.Color

    move = line_of(text, "move diffuse")
    items = await session.completion(u, lsp.Position(line=move, character=len("  move ")))
    sees = items["camera.sees"]
    assert sees.detail == "camera.sees(target: target, within: length?) -> bool"
    assert sees.insert_text == "camera.sees(${1:target})"
    assert sees.insert_text_format == lsp.InsertTextFormat.Snippet
    assert {"diffuse", "gap", "count", "hops"} <= set(items)

    typing = text.replace("  move diffuse + 0.5 * wander(10deg)", "  move camera.")
    session.change(u, typing)
    items = await session.completion(u, lsp.Position(line=move, character=len("  move camera.")))
    assert {"sees", "count", "distance", "bearing"} <= set(items) and "diffuse" not in items
    assert items["sees"].insert_text == "sees(${1:target})"
    session.change(u, typing.replace("  move camera.", "  move Data."))
    items = await session.completion(u, lsp.Position(line=move, character=len("  move Data.")))
    assert set(items) == {"hops", "tail", "wait", "side"}


@session_test
async def test_document_symbols(session: Session, root: Path):
    u = session.open(root / "main.fsm")
    symbols = await session.symbols(u)
    kinds = {s.name: s.kind for s in symbols}
    assert kinds["Exploring"] == lsp.SymbolKind.Class
    assert kinds["found: Exploring -> Resting"] == lsp.SymbolKind.Event
    assert kinds["gap"] == lsp.SymbolKind.Constant and kinds["count"] == lsp.SymbolKind.Variable
    data = next(s for s in symbols if s.name == "Data")
    assert [c.name for c in data.children] == ["hops", "tail", "wait", "side"]
    exploring = next(s for s in symbols if s.name == "Exploring")
    assert exploring.selection_range.start == utf16(MAIN, line_of(MAIN, "state Exploring"), "Exploring")
    assert exploring.range.end.line == line_of(MAIN, "on entry") + 1  # the closing brace


@session_test
async def test_formatting(session: Session, root: Path):
    messy = MAIN.replace("param gap = 70cm", "param   gap=70cm").replace("count += 1;", "count+=1 ;")
    u = session.open(root / "main.fsm", messy)
    (edit,) = await session.formatting(u)
    assert edit.new_text == format_text(messy) and "param gap = 70cm" in edit.new_text
    assert edit.range.start == lsp.Position(line=0, character=0)


# ---- definitions, action blocks, `let`, `every tick`, `stop` ----------------------------------


@session_test
async def test_hover_on_the_reuse_constructs(session: Session, root: Path):
    main = root.parent / "reuse" / "main.fsm"
    u = session.open(main)
    assert await session.diagnostics(u, 1) == []
    tired = line_of(REUSE, "when crowded")

    # A definition, at a use: its formula as written (without its doc string) and its doc.
    hover = await session.hover(u, utf16(REUSE, tired, "crowded"))
    text = hover.contents.value
    assert "```fsm\nlet crowded(d) = received.count(within: d) > 3\n```" in text
    assert "definition" in text and "too many neighbours within d" in text and "main.fsm:13" in text
    assert hover.range.start == utf16(REUSE, tired, "crowded")
    text = (await session.hover(u, utf16(REUSE, tired, "far"))).contents.value  # over two lines
    assert "let far = if count > 2 then gap\n          else 2 * gap\n```" in text and "far enough" in text
    text = (await session.hover(u, utf16(REUSE, tired, "chain"))).contents.value
    assert "let chain = red | blue" in text
    # Its parameter, in its body.
    crowded = line_of(REUSE, "let crowded")
    text = (await session.hover(u, utf16(REUSE, crowded, "d)", 1))).contents.value
    assert "parameter `d` of definition `crowded`" in text
    # A definition from the included fragment.
    text = (await session.hover(u, utf16(REUSE, line_of(REUSE, "move roam"), "roam"))).contents.value
    assert "let roam = diffuse + 0.5 * wander(10deg)" in text and "wanders about" in text and "moves.fsm:3" in text

    # An action block, at `do`: its signature, actions and doc; `do` itself.
    entry = line_of(REUSE, "do note(1)")
    text = (await session.hover(u, utf16(REUSE, entry, "note"))).contents.value
    assert "action note(digit) {\n  let shifted = count * 10\n  count = shifted + digit\n}" in text
    assert "action block" in text and "appends a digit to count" in text
    text = (await session.hover(u, utf16(REUSE, entry, "settle"))).contents.value
    assert "action settle { count += 1 }" in text and "counts a visit" in text and "moves.fsm:5" in text
    assert "run the actions of the action block" in (await session.hover(u, utf16(REUSE, entry, "do"))).contents.value

    # Names a `let` binds, and an action block's parameter.
    use = line_of(REUSE, "count = shifted + digit")
    text = (await session.hover(u, utf16(REUSE, use, "shifted"))).contents.value
    assert "let shifted = count * 10" in text and "rest of the block" in text
    text = (await session.hover(u, utf16(REUSE, use, "digit"))).contents.value
    assert "action note(digit)" in text and "parameter `digit` of action block `note`" in text
    stop = line_of(REUSE, "stop when")
    text = (await session.hover(u, utf16(REUSE, stop, "k", 1))).contents.value
    assert "let k = count" in text and "let ... in" in text
    assert "names for values computed once" in (await session.hover(u, utf16(REUSE, stop, "let"))).contents.value

    # The file's `every tick`, its `stop` rule, a priority; the new primitives.
    text = (await session.hover(u, utf16(REUSE, line_of(REUSE, "every tick {"), "every"))).contents.value
    assert "every tick" in text and "whatever its state" in text
    text = (await session.hover(u, utf16(REUSE, stop, "stop"))).contents.value
    assert "stop when let k = count in k > 5 or near > 10" in text and "every robot" in text
    text = (await session.hover(u, utf16(REUSE, line_of(REUSE, "transition tired"), "priority"))).contents.value
    assert "higher priority first" in text
    text = (await session.hover(u, utf16(REUSE, line_of(REUSE, "every tick {"), "range"))).contents.value
    assert "sender.range() -> length" in text and "the sender's range" in text
    busy = line_of(REUSE, "let d = received.distance")
    text = (await session.hover(u, utf16(REUSE, busy, "sqrt"))).contents.value
    assert "sqrt(x: quantity)" in text and "square root" in text


@session_test
async def test_definitions_and_references_of_the_reuse_constructs(session: Session, root: Path):
    main, moves = root.parent / "reuse" / "main.fsm", root.parent / "reuse" / "lib" / "moves.fsm"
    u = session.open(main)
    tired, crowded = line_of(REUSE, "when crowded"), line_of(REUSE, "let crowded")
    (loc,) = await session.definition(u, utf16(REUSE, tired, "crowded"))
    assert loc.uri == u and loc.range.start == utf16(REUSE, crowded, "crowded")
    (loc,) = await session.definition(u, utf16(REUSE, tired, "far"))
    assert loc.range.start == utf16(REUSE, line_of(REUSE, "let far"), "far")
    # A parameter in its definition's body, a `let` in a block, a `let ... in` binding.
    (loc,) = await session.definition(u, utf16(REUSE, crowded, "d)", 1))
    assert loc.uri == u and loc.range.start == utf16(REUSE, crowded, "d)")
    use = line_of(REUSE, "count = shifted + digit")
    (loc,) = await session.definition(u, utf16(REUSE, use, "shifted"))
    assert loc.range.start == utf16(REUSE, line_of(REUSE, "let shifted"), "shifted")
    (loc,) = await session.definition(u, utf16(REUSE, use, "digit"))
    assert loc.range.start == utf16(REUSE, line_of(REUSE, "action note"), "digit")
    busy = line_of(REUSE, "let d = received.distance")
    (loc,) = await session.definition(u, utf16(REUSE, busy, "d <"))
    assert loc.range.start == utf16(REUSE, busy, "d =")
    # Across the include: an action block run by `do`, a definition.
    entry = line_of(REUSE, "do note(1)")
    (loc,) = await session.definition(u, utf16(REUSE, entry, "settle"))
    assert loc.uri == uri(moves) and loc.range.start == utf16(MOVES, line_of(MOVES, "action settle"), "settle")
    (loc,) = await session.definition(u, utf16(REUSE, entry, "note"))
    assert loc.uri == u and loc.range.start == utf16(REUSE, line_of(REUSE, "action note"), "note")
    (loc,) = await session.definition(u, utf16(REUSE, line_of(REUSE, "move roam"), "roam"))
    assert loc.uri == uri(moves) and loc.range.start == utf16(MOVES, line_of(MOVES, "let roam"), "roam")

    refs = await session.references(u, utf16(REUSE, crowded, "crowded"))
    assert sorted((r.range.start.line, r.range.start.character) for r in refs) == sorted(
        [(crowded, utf16(REUSE, crowded, "crowded").character), (tired, utf16(REUSE, tired, "crowded").character)])
    refs = await session.references(u, utf16(REUSE, busy, "d"))  # the binding and its two uses
    assert sorted(r.range.start for r in refs) == sorted(
        [utf16(REUSE, busy, "d ="), utf16(REUSE, busy, "d >"), utf16(REUSE, busy, "d <")])
    refs = await session.references(u, utf16(REUSE, line_of(REUSE, "action note"), "digit"))
    assert sorted(r.range.start.line for r in refs) == [line_of(REUSE, "action note"), use]
    # From the fragment: the action block and the behaviour's `do` that runs it.
    m = session.open(moves)
    refs = await session.references(m, utf16(MOVES, line_of(MOVES, "action settle"), "settle"))
    assert sorted((r.uri, r.range.start.line) for r in refs) == sorted(
        [(m, line_of(MOVES, "action settle")), (u, entry)])
    (loc,) = await session.definition(m, utf16(MOVES, line_of(MOVES, "count += 1"), "count"))
    assert loc.uri == u and loc.range.start.line == line_of(REUSE, "var count")


@session_test
async def test_completion_of_the_reuse_constructs(session: Session, root: Path):
    main = root.parent / "reuse" / "main.fsm"
    u = session.open(main)
    move = line_of(REUSE, "move roam")
    items = await session.completion(u, lsp.Position(line=move, character=len("  move ")))
    assert {"crowded", "chain", "far", "roam", "gap", "camera.sees"} <= set(items)
    assert items["crowded"].insert_text == "crowded(${1:d})" and items["crowded"].detail == "let crowded(d)"
    assert items["crowded"].documentation.value == "too many neighbours within d"
    assert items["roam"].kind == lsp.CompletionItemKind.Value
    assert not {"shifted", "digit", "d", "k", "note", "settle"} & set(items)  # not visible here
    assert {"let", "action", "do", "every", "stop", "never", "priority", "in"} <= set(items)
    # Inside an action block: its parameter and the `let` before; in a `let ... in`, its name.
    use = line_of(REUSE, "count = shifted + digit")
    items = await session.completion(u, lsp.Position(line=use, character=len("  count = ")))
    assert {"shifted", "digit", "count", "crowded"} <= set(items)
    assert items["digit"].kind == lsp.CompletionItemKind.Variable
    stop = line_of(REUSE, "stop when")
    items = await session.completion(u, lsp.Position(line=stop, character=len("stop when let k = count in ")))
    assert "k" in items and "shifted" not in items

    # After `do`: the action blocks, this file's and the fragment's.
    entry = line_of(REUSE, "do note(1)")
    typing = REUSE.replace("  on entry { do note(1); do settle; hops = 0 }", "  on entry { do ")
    session.change(u, typing)
    items = await session.completion(u, lsp.Position(line=entry, character=len("  on entry { do ")))
    assert set(items) == {"note", "settle"}
    assert items["note"].insert_text == "note(${1:digit})" and items["note"].kind == lsp.CompletionItemKind.Method
    assert items["settle"].detail == "action settle" and items["settle"].documentation.value == "counts a visit"
    typing = REUSE + "every \nstop \n"
    session.change(u, typing)
    last = len(typing.split("\n")) - 1
    items = await session.completion(u, lsp.Position(line=last - 2, character=len("every ")))
    assert set(items) == {"tick"}
    items = await session.completion(u, lsp.Position(line=last - 1, character=len("stop ")))
    assert set(items) == {"when", "never"}
    typing = REUSE.replace("sender.range < gap", "sender.")
    session.change(u, typing)
    items = await session.completion(u, lsp.Position(line=line_of(typing, "sender."),
                                                     character=line_of_column(typing, "sender.")))
    assert set(items) == {"range", "bearing"} and items["range"].detail == "sender.range() -> length"


@session_test
async def test_document_symbols_of_the_reuse_constructs(session: Session, root: Path):
    u = session.open(root.parent / "reuse" / "main.fsm")
    symbols = await session.symbols(u)
    by_name = {s.name: s for s in symbols}
    crowded, note = by_name["crowded"], by_name["note"]
    assert crowded.kind == lsp.SymbolKind.Function and crowded.detail == "(d) too many neighbours within d"
    assert [c.name for c in crowded.children] == ["d"]
    assert crowded.selection_range.start == utf16(REUSE, line_of(REUSE, "let crowded"), "crowded")
    assert by_name["far"].kind == lsp.SymbolKind.Function and by_name["far"].range.end.line == line_of(REUSE, "else 2")
    assert note.kind == lsp.SymbolKind.Method and [c.name for c in note.children] == ["digit"]
    assert note.range.end.line == line_of(REUSE, "count = shifted") + 1  # the closing brace
    every = by_name["every tick"]
    assert every.kind == lsp.SymbolKind.Event and every.range.start.line == line_of(REUSE, "every tick {")
    stop = by_name["stop when"]
    assert stop.detail == "let k = count in k > 5 or near > 10"
    assert by_name["tired: Exploring -> Resting"].detail == "Exploring -> Resting priority 2"
    assert not {"shifted", "digit", "d", "k"} & set(by_name)  # names bound inside: not in the outline
    order = [s.name for s in symbols]
    assert order.index("crowded") < order.index("note") < order.index("every tick") < order.index("Exploring")


# The world and the swarm: `metric`, `record`, `pick_up`, `drop`.
WORLD = '''behavior gather "picks food up and brings it home"

var trips = 0 "deliveries made"

message Data[1] {
  busy: flag @ 0 "carries food"
}

metric home = delivered(food) "items in the nest"
metric share = home / swarm_size

record trips, busy

stop when share > 2

state Seeking initial "looks for food" {
  led green
  move diffuse
  on tick { pick_up(food) }
}

state Homing "brings it home" {
  led blue
  move toward_light
  on tick { drop(in: nest); busy = carrying }
}

transition found: Seeking -> Homing when carrying(food)
transition home: Homing -> Seeking when not carrying then { trips += 1 }
'''


@session_test
async def test_the_world_and_metric_constructs(session: Session, root: Path):
    folder = root.parent / "world"
    folder.mkdir(exist_ok=True)
    (folder / "main.fsm").write_text(WORLD, encoding="utf-8")
    u = session.open(folder / "main.fsm")
    assert await session.diagnostics(u, 1) == []
    decl, use = line_of(WORLD, "metric home"), line_of(WORLD, "metric share")
    # A metric, where another uses it: its declaration, its formula and doc on hover.
    (loc,) = await session.definition(u, utf16(WORLD, use, "home"))
    assert loc.range.start == utf16(WORLD, decl, "home")
    text = (await session.hover(u, utf16(WORLD, use, "home"))).contents.value
    assert "metric home = delivered(food)" in text and "items in the nest" in text
    refs = await session.references(u, utf16(WORLD, decl, "home"))
    assert sorted(r.range.start.line for r in refs) == [decl, use]
    # `record` names a variable and a message field.
    record = line_of(WORLD, "record trips")
    (loc,) = await session.definition(u, utf16(WORLD, record, "trips"))
    assert loc.range.start.line == line_of(WORLD, "var trips")
    (loc,) = await session.definition(u, utf16(WORLD, record, "busy"))
    assert loc.range.start.line == line_of(WORLD, "busy: flag")
    # The world's actions and the keywords say what they do.
    text = (await session.hover(u, utf16(WORLD, line_of(WORLD, "pick_up(food)"), "pick_up"))).contents.value
    assert "takes the item under its centre" in text
    text = (await session.hover(u, utf16(WORLD, line_of(WORLD, "drop(in: nest)"), "drop"))).contents.value
    assert "delivered" in text
    text = (await session.hover(u, utf16(WORLD, line_of(WORLD, "drop(in: nest)"), "in"))).contents.value
    assert "argument `in" in text and "drop" in text
    text = (await session.hover(u, utf16(WORLD, decl, "metric"))).contents.value
    assert "whole swarm" in text
    symbols = {s.name: s for s in await session.symbols(u)}
    assert symbols["home"].kind == lsp.SymbolKind.Property and symbols["home"].detail == "items in the nest"


@session_test
async def test_the_shipped_path_formation_fragment(session: Session, root: Path):
    """behaviors/common/path_formation.fsm: its definitions and action blocks, and an action
    block that the behaviour including it declares."""
    text = PATH_FORMATION.read_text(encoding="utf-8")
    session.open(SUBGOAL)  # an including behaviour the server knows of (outside the workspace root)
    u = session.open(PATH_FORMATION)
    use = next(i for i, row in enumerate(text.split("\n")) if "path_robots" in row and "let path_robots" not in row)
    text_of_hover = (await session.hover(u, utf16(text, use, "path_robots"))).contents.value
    assert "let path_robots = " in text_of_hover and "definition" in text_of_hover
    (loc,) = await session.definition(u, utf16(text, use, "path_robots"))
    assert loc.uri == u and loc.range.start == utf16(text, line_of(text, "let path_robots"), "path_robots")
    run = line_of(text, "  do watch_stall")
    (loc,) = await session.definition(u, utf16(text, run, "watch_stall"))
    assert loc.range.start == utf16(text, line_of(text, "action watch_stall"), "watch_stall")
    hover = (await session.hover(u, utf16(text, run, "watch_stall"))).contents.value
    assert "action watch_stall {" in hover and "action block" in hover
    found = await session.definition(u, utf16(text, line_of(text, "do begin_trip"), "begin_trip"))
    assert uri(SUBGOAL) in {loc.uri for loc in found}
    names = {s.name for s in await session.symbols(u)}
    assert {"path_robots", "watch_stall", "Exploring"} <= names


# ---- without pygls ----------------------------------------------------------------------------


def test_without_pygls_the_command_says_what_to_install(monkeypatch, capsys):
    for name in ("pygls", "pygls.lsp", "pygls.lsp.server", "pygls.uris", "lsprotocol", "lsprotocol.types"):
        monkeypatch.setitem(sys.modules, name, None)  # `import pygls` now raises ImportError
    spec = importlib.util.spec_from_file_location("fsmlang_server_without_pygls", fsm_server.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.serve(argparse.Namespace(debounce=0.3, log=None)) == 2
    assert capsys.readouterr().err == "error: fsmlang lsp needs pygls: pip install 'fsmlang[lsp]'\n"
