"""A Pygments lexer for .fsm files: ``pygmentize -l fsm FILE`` (registered as an entry point).

Every word list comes from the project's tables (see ``fsmlang.editor.vocabulary``).
"""

from __future__ import annotations

from pygments.lexer import RegexLexer, bygroups
from pygments.token import (
    Comment,
    Error,
    Keyword,
    Name,
    Number,
    Operator,
    Punctuation,
    String,
    Whitespace,
)

from fsmlang.editor import vocabulary as v

TOKEN_OF_CATEGORY = {
    "declaration": Keyword.Declaration,
    "control": Keyword,
    "operator": Operator.Word,
    "constant": Keyword.Constant,
    "marker": Keyword.Pseudo,
    "encoding": Keyword.Type,
}
UNIT = Keyword.Type  # the unit of a number (70cm) or of a message field (in ticks)
COLOUR = Name.Constant
PRIMITIVE = Name.Builtin


def _keyword_rules():
    return [(v.words_pattern(words), TOKEN_OF_CATEGORY[kind])
            for kind, words in v.keywords_by_category().items()]


class FsmLexer(RegexLexer):
    """Swarm-robot controllers in the fsmlang language."""

    name = "fsmlang"
    aliases = ["fsm", "fsmlang"]
    filenames = ["*.fsm"]
    mimetypes = ["text/x-fsm"]

    tokens = {
        "root": [
            (r"[ \t\r\f]+|\n", Whitespace),
            (r"#[^\n]*", Comment.Single),
            (r'"(?:[^"\\\n]|\\.)*"', String.Double),
            (v.number_pattern(), bygroups(Number, UNIT)),
            (rf"({v.unit_prefix()})([ \t]+)({'|'.join(v.field_units())})(?![\w/])",
             bygroups(Keyword, Whitespace, UNIT)),
            (r"(state)([ \t]+)([A-Za-z_]\w*)", bygroups(Keyword.Declaration, Whitespace, Name.Class)),
            (r"(transition)([ \t]+)([A-Za-z_]\w*)", bygroups(Keyword.Declaration, Whitespace, Name.Label)),
            (rf"(on|every)([ \t]+)({'|'.join(v.hooks())})\b", bygroups(Keyword.Declaration, Whitespace, Keyword.Pseudo)),
            (r"(param|var)([ \t]+)([A-Za-z_]\w*)", bygroups(Keyword.Declaration, Whitespace, Name.Variable)),
            *_keyword_rules(),
            (v.words_pattern(v.primitives()), PRIMITIVE),
            (v.words_pattern(v.colours()), COLOUR),
            (v.words_pattern(v.type_names()), Keyword.Type),
            (r"[A-Za-z_]\w*", Name),
            (r"->|==|!=|<=|>=|\+=|-=|[<>=+\-*/%|]", Operator),
            (r"[{}()\[\]:;,.@]", Punctuation),
            (r".", Error),
        ],
    }
