"""The words of the language, from the project's own tables, for highlighters and completion.

Keywords are the grammar's own (every identifier-like literal in ``grammar.lark``, and the
alternatives of its ``HOOK`` terminal); units come from ``fsmlang.types.UNITS``, colours and
landmarks from ``fsmlang.palette``, primitives from ``fsmlang.catalogue``, type names from
``fsmlang.types.TYPE_NAMES``. A keyword added to the grammar is highlighted without a change
here (as a plain keyword until ``_CATEGORY`` names a better kind for it).
"""

from __future__ import annotations

import functools
import re

from fsmlang import catalogue, palette, types
from fsmlang.parser import _parser

# How each kind of keyword is shown; a keyword not named here is "control".
_CATEGORY = {
    "and": "operator", "or": "operator", "not": "operator",
    "true": "constant", "false": "constant",
    "initial": "marker", "terminal": "marker", "path": "marker", "idle": "marker", "priority": "marker",
    "let": "declaration", "do": "control", "never": "constant",
    "u8": "encoding", "u16": "encoding", "flag": "encoding", "enum": "encoding", "bit": "encoding",
}


@functools.cache
def _terminal_words() -> tuple[tuple[str, ...], tuple[str, ...], str]:
    keywords, hooks, unit_prefix = set(), [], "in"
    for term in _parser().terminals:
        value = term.pattern.value
        if term.pattern.type == "str" and value.isidentifier():
            keywords.add(value)
        elif term.name == "HOOK":
            hooks = re.fullmatch(r"\(\?:([\w|]+)\)", value).group(1).split("|")
        elif term.name == "UNIT_NAME":
            unit_prefix = re.match(r"[A-Za-z]+", value).group()
    return tuple(sorted(keywords)), tuple(hooks), unit_prefix


def keywords() -> tuple[str, ...]:
    """Every keyword of the grammar (hooks and the ``in`` of ``in UNIT`` aside)."""
    return _terminal_words()[0]


def hooks() -> tuple[str, ...]:
    """The words after ``on``: entry, exit, tick."""
    return _terminal_words()[1]


def unit_prefix() -> str:
    """The word before a message field's unit: ``in`` (``u16 in ticks``)."""
    return _terminal_words()[2]


def category(word: str) -> str:
    """declaration | control | operator | constant | marker | encoding."""
    from fsmlang.format import grammar

    if word in _CATEGORY:
        return _CATEGORY[word]
    starts = {_parser().get_terminal(t).pattern.value for t in grammar().keyword_starts}
    return "declaration" if word in starts else "control"


def keywords_by_category() -> dict[str, tuple[str, ...]]:
    found: dict[str, list[str]] = {}
    for word in keywords():
        found.setdefault(category(word), []).append(word)
    return {k: tuple(v) for k, v in sorted(found.items())}


def units() -> tuple[str, ...]:
    """Every unit, longest first (so that ``cm/s`` is tried before ``cm`` and ``ms`` before ``m``)."""
    return tuple(sorted(types.UNITS, key=lambda u: (-len(u), u)))


def field_units() -> tuple[str, ...]:
    """The units a message field may be given (``in UNIT``): the word-like ones."""
    return tuple(u for u in units() if re.fullmatch(r"[A-Za-z/]+", u))


def colours() -> tuple[str, ...]:
    """LED colours, then the landmarks the camera also sees."""
    return tuple(palette.COLOURS) + tuple(palette.LANDMARKS)


def primitives() -> tuple[str, ...]:
    return tuple(catalogue.PRIMITIVES)


def type_names() -> tuple[str, ...]:
    return tuple(types.TYPE_NAMES)


def words_pattern(words) -> str:
    """A regex alternation of ``words``, longest first, each a whole word."""
    alternation = "|".join(re.escape(w) for w in sorted(words, key=lambda w: (-len(w), w)))
    return rf"(?<![\w.])(?:{alternation})(?![\w])"


# A number and its unit: the grammar's QUANTITY, with the unit as its own group.
def number_pattern() -> str:
    unit = "|".join(re.escape(u) for u in units())
    return rf"(?<![\w.])((?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)({unit})?(?![\w])"
