"""The syntax tree: what the author wrote, as frozen dataclasses that keep their source spans.

Nothing here is resolved: names are names, units are the text written. ``fsmlang.builder``
turns this tree into the validated ``StateGraph``.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Span:
    path: str
    line: int
    column: int
    end_line: int
    end_column: int


# ---- expressions ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Number:
    value: float  # the number as written, before its unit
    unit: str  # "" when plain
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Boolean:
    value: bool
    span: Span


@dataclass(frozen=True, slots=True)
class Name:
    parts: tuple[str, ...]  # ("camera", "sees") for a dotted name
    span: Span

    @property
    def dotted(self) -> str:
        return ".".join(self.parts)


@dataclass(frozen=True, slots=True)
class Argument:
    keyword: str | None
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Call:
    callee: Name
    args: tuple[Argument, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Unary:
    op: str  # "-" | "not"
    operand: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Binary:
    op: str  # + - * / == != < <= > >= and or |
    left: Expr
    right: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Conditional:
    condition: Expr
    then: Expr
    otherwise: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Binding:
    name: str
    name_span: Span
    value: Expr


@dataclass(frozen=True, slots=True)
class Let:
    """``let a = X, b = Y in BODY``: names for values computed once, in BODY."""
    bindings: tuple[Binding, ...]
    body: Expr
    span: Span


Expr = Number | Boolean | Name | Call | Unary | Binary | Conditional | Let


# ---- actions ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Assign:
    target: str
    target_span: Span
    op: str  # "=" | "+=" | "-="
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class If:
    condition: Expr
    then: tuple[Action, ...]
    otherwise: tuple[Action, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class LetAction:
    """``let NAME = EXPR`` in a block: a name for a value, for the rest of the block."""
    name: str
    name_span: Span
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Do:
    """``do NAME`` or ``do NAME(args)``: the actions of an ``action`` block, run here."""
    name: str
    name_span: Span
    args: tuple[Argument, ...] | None  # None: written without parentheses
    span: Span


@dataclass(frozen=True, slots=True)
class WorldAction:
    """``pick_up``, ``pick_up(food)``, ``drop``, ``drop(in: nest)``: an action on the world."""
    name: str  # "pick_up" | "drop"
    args: tuple[Argument, ...]
    span: Span
    name_span: Span


Action = Assign | If | LetAction | Do | WorldAction


# ---- declarations -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Header:
    kind: str  # "behavior" | "fragment"
    name: str
    doc: str
    span: Span


@dataclass(frozen=True, slots=True)
class Include:
    path: str
    span: Span


@dataclass(frozen=True, slots=True)
class ParamDecl:
    name: str
    value: Expr
    doc: str
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class VarDecl:
    name: str
    type_name: str | None
    type_span: Span | None
    value: Expr
    doc: str
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class FieldDecl:
    name: str
    encoding: str  # "u8" | "u16" | "flag" | "enum"
    members: tuple[str, ...]
    unit: str  # "" when the field holds a plain number
    offset: int
    bit: int | None  # a flag packed in one bit of its byte (0 the lowest); None: the whole byte
    doc: str
    span: Span
    name_span: Span
    bit_span: Span | None = None


@dataclass(frozen=True, slots=True)
class MessageDecl:
    name: str
    size: int
    fields: tuple[FieldDecl, ...]
    span: Span
    size_span: Span


@dataclass(frozen=True, slots=True)
class Hook:
    kind: str  # "entry" | "exit" | "tick"
    actions: tuple[Action, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class StateDecl:
    name: str
    markers: tuple[tuple[str, Span], ...]
    doc: str
    leds: tuple[tuple[Expr, Span], ...]
    moves: tuple[tuple[Expr, Span], ...]
    hooks: tuple[Hook, ...]
    span: Span
    name_span: Span
    path_when: Expr | None = None  # `path when COND`: on the path only while COND holds


@dataclass(frozen=True, slots=True)
class TransitionDecl:
    label: str
    doc: str
    sources: tuple[tuple[str, Span], ...]
    target: str
    target_span: Span
    guard: Expr | None
    actions: tuple[Action, ...]
    span: Span
    label_span: Span
    priority: int | None = None  # `priority N`: tried before lower priorities (default 0)
    priority_span: Span | None = None


@dataclass(frozen=True, slots=True)
class Definition:
    """``let NAME = EXPR`` or ``let NAME(a, b) = EXPR`` at the top level: a named formula."""
    name: str
    formals: tuple[tuple[str, Span], ...] | None  # None: written without parentheses
    value: Expr
    doc: str
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class ActionBlock:
    """``action NAME(a, b) "doc" { ... }``: actions that ``do NAME(...)`` runs where it stands."""
    name: str
    formals: tuple[tuple[str, Span], ...] | None
    doc: str
    actions: tuple[Action, ...]
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class EveryTick:
    """``every tick { ... }``: actions every robot runs every tick, whatever its state."""
    hook: str  # as written: "tick" (anything else is an error)
    hook_span: Span
    actions: tuple[Action, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Stop:
    """``stop when COND`` (the run ends once COND holds for every robot) or ``stop never``."""
    condition: Expr | None  # None: `stop never`
    span: Span


@dataclass(frozen=True, slots=True)
class MetricDecl:
    """``metric NAME = EXPR "doc"``: a number about the whole swarm, measured every tick."""
    name: str
    value: Expr
    doc: str
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class RecordDecl:
    """``record a, b "doc"``: variables and message fields each robot's trace keeps."""
    names: tuple[tuple[str, Span], ...]
    doc: str
    span: Span


Declaration = (Include | ParamDecl | VarDecl | MessageDecl | StateDecl | TransitionDecl | Definition
               | ActionBlock | EveryTick | Stop | MetricDecl | RecordDecl)


@dataclass(frozen=True, slots=True)
class Module:
    path: str
    header: Header | None
    declarations: tuple[Declaration, ...] = field(default_factory=tuple)
