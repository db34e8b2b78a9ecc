"""Highlighting: the Pygments lexer (``pygmentize -l fsm``) and the TextMate grammar of the VS
Code extension, checked against the parser's own tokens on every shipped controller.

Every keyword, unit, colour, primitive and comment the parser sees must get its class (Pygments)
or scope (TextMate), and Pygments must produce no Error token. The TextMate grammar is run with
a small matcher over Python's ``re`` (its patterns are one-line matches, which Oniguruma and
``re`` read alike).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

pygments = pytest.importorskip("pygments")
from pygments.token import Comment, Error, Keyword, Name, Number, Operator  # noqa: E402

from fsmlang import catalogue, palette, types  # noqa: E402
from fsmlang.editor import textmate  # noqa: E402
from fsmlang.editor import vocabulary as v  # noqa: E402
from fsmlang.editor.lexer import FsmLexer  # noqa: E402
from fsmlang.format import tokens  # noqa: E402
from fsmlang.parser import _parser  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "behaviors").rglob("*.fsm")) + sorted((ROOT / "tests" / "golden" / "dot").glob("*.fsm"))
VSCODE = ROOT / "editors" / "vscode"
KEYWORD_TERMINALS = {t.name for t in _parser().terminals if t.pattern.type == "str" and t.pattern.value.isidentifier()}


def _classes(text: str):
    """What each character of ``text`` should be, from the parser's tokens:
    (start, end, what, word) with what in comment | keyword | hook | unit | number | colour | primitive."""
    found = []
    toks = tokens(text)
    i = 0
    while i < len(toks):
        t = toks[i]
        end = t.pos + len(t.value)
        if t.type == "COMMENT":
            found.append((t.pos, end, "comment", t.value))
        elif t.type in KEYWORD_TERMINALS:
            found.append((t.pos, end, "keyword", t.value))
        elif t.type == "HOOK":
            found.append((t.pos, end, "hook", t.value))
        elif t.type == "UNIT_NAME":
            unit = t.value.split()[-1]
            found.append((end - len(unit), end, "unit", unit))
        elif t.type == "QUANTITY":
            unit = re.search(r"[A-Za-z%/]*$", t.value).group()
            found.append((t.pos, end - len(unit), "number", t.value))
            if unit:
                found.append((end - len(unit), end, "unit", unit))
        elif t.type == "NAME":
            # the longest dotted name from here that is a primitive
            j, dotted, stop = i, t.value, end
            best = (i, end) if t.value in catalogue.PRIMITIVES else None
            while j + 2 < len(toks) and toks[j + 1].type == "DOT" and toks[j + 2].type == "NAME":
                j += 2
                dotted += "." + toks[j].value
                stop = toks[j].pos + len(toks[j].value)
                if dotted in catalogue.PRIMITIVES and text[t.pos:stop] == dotted:
                    best = (j, stop)
            if best is not None:
                found.append((t.pos, best[1], "primitive", text[t.pos:best[1]]))
                i = best[0] + 1
                continue
            if t.value in palette.TARGET_INDEX:
                found.append((t.pos, end, "colour", t.value))
        i += 1
    return found


def test_the_shipped_files_have_every_kind_of_word():
    kinds = {what for path in SHIPPED for _, _, what, _ in _classes(path.read_text(encoding="utf-8"))}
    assert kinds == {"comment", "keyword", "hook", "unit", "number", "colour", "primitive"}


# ---- Pygments ---------------------------------------------------------------------------------

EXPECTED_TOKEN = {
    "comment": lambda tt, w: tt in Comment,
    "keyword": lambda tt, w: tt in (Operator.Word if w in ("and", "or", "not") else Keyword),
    "hook": lambda tt, w: tt in Keyword,
    "unit": lambda tt, w: tt is Keyword.Type,
    "number": lambda tt, w: tt in Number,
    "colour": lambda tt, w: tt is Name.Constant,
    "primitive": lambda tt, w: tt is Name.Builtin,
}


def _pygments_types(text: str) -> list:
    per_char = []
    for _, ttype, value in FsmLexer().get_tokens_unprocessed(text):
        per_char.extend([ttype] * len(value))
    return per_char


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_pygments_classifies_every_word(path: Path):
    text = path.read_text(encoding="utf-8")
    types_ = _pygments_types(text)
    assert len(types_) == len(text)
    assert Error not in types_, [text[i - 10:i + 10] for i, tt in enumerate(types_) if tt is Error][:3]
    for start, end, what, word in _classes(text):
        for i in range(start, end):
            assert EXPECTED_TOKEN[what](types_[i], word), (what, word, types_[i], text[start:end])


def test_pygmentize_finds_the_lexer_by_name_and_file_name():
    from pygments.lexers import get_lexer_by_name, get_lexer_for_filename

    assert isinstance(get_lexer_by_name("fsm"), FsmLexer)
    assert isinstance(get_lexer_for_filename("controller.fsm"), FsmLexer)


def test_pygments_lists_come_from_the_project_tables():
    text = "state S { led " + " ".join(palette.COLOURS) + " }\nparam p = 1" + " + 1".join(types.UNITS) + "\n"
    types_ = _pygments_types(text)
    for colour in palette.COLOURS:
        at = text.index(f" {colour} ") + 1
        assert types_[at] is Name.Constant, colour
    for unit in types.UNITS:
        assert re.search(rf"1{re.escape(unit)}(?![\w/])", text)
    units = [text[i] for i, tt in enumerate(types_) if tt is Keyword.Type]
    assert "".join(units) == "".join(types.UNITS)
    # A word that is no keyword is a plain name.
    assert _pygments_types("statex")[0] is Name


# ---- TextMate ---------------------------------------------------------------------------------


def _tm_scopes(grammar: dict, text: str) -> list:
    """The scope of each character, by the TextMate rule for one-line patterns: at each
    position the pattern that matches earliest wins (the first listed, on a tie); its name
    covers the match, its captures' names their groups."""
    compiled = [(re.compile(p["match"]), p) for p in grammar["patterns"]]
    scopes: list = [None] * len(text)
    offset = 0
    for line in text.split("\n"):
        pos = 0
        while pos < len(line):
            best = None
            for regex, pattern in compiled:
                m = regex.search(line, pos)
                if m and m.end() > m.start() and (best is None or m.start() < best[0].start()):
                    best = (m, pattern)
            if best is None:
                break
            m, pattern = best
            for i in range(m.start(), m.end()):
                scopes[offset + i] = pattern.get("name")
            for group, capture in pattern.get("captures", {}).items():
                if m.group(int(group)) is not None:
                    for i in range(m.start(int(group)), m.end(int(group))):
                        scopes[offset + i] = capture["name"]
            pos = m.end()
        offset += len(line) + 1
    return scopes


EXPECTED_SCOPE = {
    "comment": lambda sc, w: sc == textmate.COMMENT_SCOPE,
    "keyword": lambda sc, w: sc == ("keyword.operator.logical.fsm" if w in ("and", "or", "not")
                                    else "constant.language.fsm" if w in ("true", "false") else sc)
    and sc.split(".")[0] in ("storage", "keyword", "constant", "support"),
    "hook": lambda sc, w: sc == "keyword.other.hook.fsm",
    "unit": lambda sc, w: sc == textmate.UNIT_SCOPE,
    "number": lambda sc, w: sc == "constant.numeric.fsm",
    "colour": lambda sc, w: sc == textmate.COLOUR_SCOPE,
    "primitive": lambda sc, w: sc == textmate.PRIMITIVE_SCOPE,
}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_textmate_scopes_every_word(path: Path):
    text = path.read_text(encoding="utf-8")
    scopes = _tm_scopes(json.loads((VSCODE / "syntaxes" / "fsm.tmLanguage.json").read_text()), text)
    for start, end, what, word in _classes(text):
        for i in range(start, end):
            assert scopes[i] is not None and EXPECTED_SCOPE[what](scopes[i], word), (what, word, scopes[i])
    # strings are strings, even with a `#` inside
    for m in re.finditer(r'"(?:[^"\\\n]|\\.)*"', text):
        line_start = text.rfind("\n", 0, m.start()) + 1
        if "#" not in text[line_start:m.start()]:
            assert scopes[m.start()] == "string.quoted.double.fsm"


def test_the_committed_textmate_grammar_is_current():
    committed = (VSCODE / "syntaxes" / "fsm.tmLanguage.json").read_text(encoding="utf-8")
    assert committed == textmate.text(), "regenerate: python -m fsmlang.editor.textmate --write"


def test_the_grammar_follows_the_tables():
    patterns = json.dumps(textmate.grammar())
    for word in (*v.keywords(), *v.hooks(), *palette.COLOURS, *palette.LANDMARKS, *catalogue.PRIMITIVES):
        assert re.escape(word).replace("\\", "\\\\") in patterns, word
    for unit in types.UNITS:
        assert re.escape(unit).replace("\\", "\\\\") in patterns, unit


def test_the_vscode_extension_is_wired():
    package = json.loads((VSCODE / "package.json").read_text())
    (language,) = package["contributes"]["languages"]
    (grammar,) = package["contributes"]["grammars"]
    assert language["extensions"] == [".fsm"] and grammar["language"] == language["id"]
    assert grammar["scopeName"] == textmate.grammar()["scopeName"]
    assert (VSCODE / grammar["path"]).is_file() and (VSCODE / language["configuration"]).is_file()
    json.loads((VSCODE / language["configuration"]).read_text())
    assert "vscode-languageclient" in package["dependencies"]
    script = (VSCODE / package["main"]).read_text()
    assert '"fsmlang", "lsp"' in script and "LanguageClient" in script
