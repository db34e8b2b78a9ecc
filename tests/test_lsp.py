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


# ---- without pygls ----------------------------------------------------------------------------


def test_without_pygls_the_command_says_what_to_install(monkeypatch, capsys):
    for name in ("pygls", "pygls.lsp", "pygls.lsp.server", "pygls.uris", "lsprotocol", "lsprotocol.types"):
        monkeypatch.setitem(sys.modules, name, None)  # `import pygls` now raises ImportError
    spec = importlib.util.spec_from_file_location("fsmlang_server_without_pygls", fsm_server.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.serve(argparse.Namespace(debounce=0.3, log=None)) == 2
    assert capsys.readouterr().err == "error: fsmlang lsp needs pygls: pip install 'fsmlang[lsp]'\n"
