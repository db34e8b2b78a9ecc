"""Draw docs/images/editor.png: a .fsm file as an editor shows it with `fsmlang lsp`.

The hover text and the diagnostics are real: the script starts the language server in this
process, opens the example through an LSP client over a pipe, asks for a hover and waits for the
published diagnostics, then draws an editor-like picture of them with Pillow (colours from the
Pygments lexer). Run it from the repository root:

    python editors/screenshot.py            # writes docs/images/editor.png
"""

from __future__ import annotations

import asyncio
import os
import re
import sys
import tempfile
import textwrap
import threading
from pathlib import Path

from lsprotocol import types as lsp
from PIL import Image, ImageDraw, ImageFont
from pygls.io_ import StdinAsyncReader, StdoutWriter, run_async
from pygls.lsp.client import LanguageClient
from pygls.uris import from_fs_path
from pygments.token import Comment, Keyword, Name, Number, Operator, String

from fsmlang.editor.lexer import FsmLexer
from fsmlang.editor.server import build_server

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images" / "editor.png"
EXAMPLE = '''behavior chain "Robots follow the chain of beacons to the goal"

param visual_range = 100cm "the camera's range"
param gap = 70cm "a beacon stands this far from the one before it"

state Exploring initial "looks for a beacon" {
  led black
  move diffuse + 0.5 * wander(25deg)
}

transition found "sees a beacon": Exploring -> Beacon
  when camera.sees(red, within: visual_rnage)

state Beacon path terminal "keeps its place in the chain" {
  led red
  move keep(red, gap)   # stay a gap away from the last beacon
}
'''
HOVER_AT = ("move keep(red, gap)", "gap")  # the line, and the word hovered

FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf"
SANS = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
BG, GUTTER, TEXT, DIM = (30, 30, 30), (133, 133, 133), (212, 212, 212), (110, 110, 110)
COLOURS = [  # Pygments token -> colour, in the spirit of VS Code's Dark+ theme
    (Comment, (106, 153, 85)), (String, (206, 145, 120)), (Keyword.Type, (78, 201, 176)),
    (Keyword.Declaration, (197, 134, 192)), (Keyword.Pseudo, (86, 156, 214)), (Keyword, (86, 156, 214)),
    (Operator.Word, (86, 156, 214)), (Number, (181, 206, 168)), (Name.Builtin, (220, 220, 170)),
    (Name.Constant, (215, 186, 125)), (Name.Class, (78, 201, 176)), (Name.Label, (220, 220, 170)),
    (Name, (156, 220, 254)),
]


def colour_of(ttype):
    for kind, rgb in COLOURS:
        if ttype in kind:
            return rgb
    return TEXT


async def ask(path: Path) -> tuple[str, list[lsp.Diagnostic]]:
    """Open ``path`` in a fresh server; the hover text at HOVER_AT and the diagnostics."""
    to_server, from_client = os.pipe()
    to_client, from_server = os.pipe()
    server = build_server()
    thread = threading.Thread(target=server.start_io,
                              args=(os.fdopen(to_server, "rb"), os.fdopen(from_server, "wb")), daemon=True)
    thread.start()
    client = LanguageClient("screenshot", "1")
    published: asyncio.Queue = asyncio.Queue()
    client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)(lambda params: published.put_nowait(params))
    pipe = os.fdopen(from_client, "wb")
    client.protocol.set_writer(StdoutWriter(pipe))
    reading = asyncio.ensure_future(run_async(client._stop_event, StdinAsyncReader(os.fdopen(to_client, "rb")),
                                              client.protocol))
    uri = from_fs_path(str(path))
    await client.initialize_async(lsp.InitializeParams(capabilities=lsp.ClientCapabilities(),
                                                       root_uri=from_fs_path(str(path.parent))))
    client.initialized(lsp.InitializedParams())
    client.text_document_did_open(lsp.DidOpenTextDocumentParams(
        text_document=lsp.TextDocumentItem(uri=uri, language_id="fsm", version=1, text=EXAMPLE)))
    diagnostics = (await asyncio.wait_for(published.get(), 30)).diagnostics
    line = next(i for i, row in enumerate(EXAMPLE.split("\n")) if HOVER_AT[0] in row)
    column = EXAMPLE.split("\n")[line].index(HOVER_AT[1], EXAMPLE.split("\n")[line].index(HOVER_AT[0]) + 10)
    hover = await client.text_document_hover_async(lsp.HoverParams(
        text_document=lsp.TextDocumentIdentifier(uri=uri), position=lsp.Position(line=line, character=column)))
    await client.shutdown_async(None)
    client.exit(None)
    pipe.close()
    client._stop_event.set()
    await reading
    thread.join(10)
    return hover.contents.value, list(diagnostics), (line, column)


def draw(hover: str, diagnostics: list[lsp.Diagnostic], hovered: tuple[int, int]) -> Image.Image:
    mono, small = ImageFont.truetype(FONT, 17), ImageFont.truetype(FONT, 15)
    sans, bold = ImageFont.truetype(SANS, 15), ImageFont.truetype(SANS.replace("Sans.", "Sans-Bold."), 15)
    cw = mono.getlength("M")
    lh = 26
    lines = EXAMPLE.rstrip("\n").split("\n")
    gutter = 56
    top = 44
    width = 1180
    panel_top = top + lh * (len(lines) + 5) + 12  # room below the code for the hover box
    height = panel_top + 30 + 52 * len(diagnostics) + 20
    img = Image.new("RGB", (width, height), BG)
    d = ImageDraw.Draw(img)
    # title bar and tab
    d.rectangle([0, 0, width, 32], fill=(37, 37, 38))
    d.rectangle([0, 0, 190, 32], fill=BG)
    d.text((14, 8), "chain.fsm", font=sans, fill=TEXT)
    d.text((width - 300, 8), "fsmlang lsp · Pygments colours", font=sans, fill=DIM)
    # the code, coloured by the lexer
    x0 = gutter + 16
    for n in range(len(lines)):
        y = top + n * lh
        d.text((gutter - 8 - mono.getlength(str(n + 1)), y), str(n + 1), font=mono, fill=GUTTER)
    col, row = 0, 0
    for _, ttype, value in FsmLexer().get_tokens_unprocessed(EXAMPLE):
        for k, part in enumerate(value.split("\n")):
            if k:
                row, col = row + 1, 0
            if part and row < len(lines):
                d.text((x0 + col * cw, top + row * lh), part, font=mono, fill=colour_of(ttype))
                col += len(part)
    # squiggles under the diagnostics
    for diag in diagnostics:
        r = diag.range
        colour = (244, 71, 71) if diag.severity == lsp.DiagnosticSeverity.Error else (205, 173, 0)
        y = top + r.start.line * lh + 21
        xa, xb = x0 + r.start.character * cw, x0 + max(r.end.character, r.start.character + 1) * cw
        points = [(xa + i, y + (2 if (i // 3) % 2 else 0)) for i in range(int(xb - xa) + 1)]
        d.line(points, fill=colour, width=2)
    # the hover box, under the hovered word
    line, column = hovered
    code, prose = _hover_parts(hover)
    box_x = x0 + column * cw - 20
    box_y = top + (line + 1) * lh + 4
    wrapped = [w for p in prose for w in (textwrap.wrap(p, 62) or [""])]
    box_w = 600
    box_h = 16 + 24 * len(code) + 12 + 22 * len(wrapped) + 8
    d.rectangle([box_x + 4, box_y + 4, box_x + box_w + 4, box_y + box_h + 4], fill=(18, 18, 18))
    d.rectangle([box_x, box_y, box_x + box_w, box_y + box_h], fill=(37, 37, 38), outline=(69, 69, 69))
    y = box_y + 10
    for c in code:
        cx = box_x + 12
        for _, ttype, value in FsmLexer().get_tokens_unprocessed(c):
            d.text((cx, y), value.rstrip("\n"), font=small, fill=colour_of(ttype))
            cx += small.getlength(value.rstrip("\n"))
        y += 24
    d.line([box_x + 8, y + 2, box_x + box_w - 8, y + 2], fill=(69, 69, 69))
    y += 10
    for w in wrapped:
        d.text((box_x + 12, y), w, font=sans, fill=TEXT)
        y += 22
    # the problems panel
    d.rectangle([0, panel_top, width, height], fill=(24, 24, 24))
    d.line([0, panel_top, width, panel_top], fill=(69, 69, 69))
    d.text((16, panel_top + 8), "PROBLEMS", font=bold, fill=TEXT)
    y = panel_top + 36
    for diag in diagnostics:
        error = diag.severity == lsp.DiagnosticSeverity.Error
        first, *rest = diag.message.split("\n")
        d.ellipse([18, y + 3, 30, y + 15], fill=(244, 71, 71) if error else (205, 173, 0))
        d.text((40, y), f"{diag.code}  {first}", font=sans, fill=TEXT)
        d.text((width - 190, y), f"chain.fsm [{diag.range.start.line + 1}, {diag.range.start.character + 1}]",
               font=sans, fill=DIM)
        if rest:
            d.text((40, y + 21), rest[0], font=sans, fill=(150, 190, 255))
        y += 52
    return img


def _hover_parts(markdown: str) -> tuple[list[str], list[str]]:
    """The hover's fenced code lines, and its other paragraphs as plain text."""
    code, prose, fenced = [], [], False
    for row in markdown.split("\n"):
        if row.startswith("```"):
            fenced = not fenced
        elif fenced:
            code.append(row)
        elif row.strip():
            prose.append(re.sub(r"[`*]", "", row))
    return code, prose


def main() -> int:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "chain.fsm"
        path.write_text(EXAMPLE, encoding="utf-8")
        hover, diagnostics, hovered = asyncio.run(ask(path))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    draw(hover, diagnostics, hovered).save(OUT)
    print(f"wrote {OUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
