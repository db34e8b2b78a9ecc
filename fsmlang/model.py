"""The validated state graph: resolved, typed, JSON-serialisable, frozen.

Everything the runtime needs and nothing it must re-derive: parameter defaults in SI units,
message fields with byte offsets and scales, states with LED colour, motion and hooks,
transitions in evaluation order with typed guards and actions. Expressions are trees of
``Const``/``Ref``/``Call``/``Unary``/``Binary``/``Cond``/``Let`` whose ``type`` is the checked
type name (see ``fsmlang.types``); a ``metric`` declaration's expression may also hold
``Measure`` (a swarm built-in) and ``Aggregate`` (sum ... count of a value of each robot), and
read other metrics (``Ref`` of scope ``metric``), as ``stop when`` may.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field


class Node(BaseModel):
    # Infinite constants (1/0, 1e999) are written as JSON's `Infinity` so that dumps round-trip.
    model_config = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="constants", defer_build=True)


class Location(Node):
    path: str
    line: int
    column: int
    end_line: int
    end_column: int


# ---- expressions ------------------------------------------------------------------------------


class Const(Node):
    kind: Literal["const"] = "const"
    type: str
    value: float | bool | None = None  # SI units for quantities
    targets: tuple[str, ...] = ()  # for colours and camera targets: palette / landmark names


class Ref(Node):
    kind: Literal["ref"] = "ref"
    type: str
    # received: the sender's field value; local: a value bound by `let` (the Let or Bind of `slot`);
    # metric: a declared metric's value this tick (the same for every robot; in `stop when` and
    # in metrics only)
    scope: Literal["param", "var", "field", "received", "local", "metric"]
    name: str
    slot: int = 0  # for locals: the binding's slot, unique in the graph


class Call(Node):
    kind: Literal["call"] = "call"
    type: str
    name: str  # a fsmlang.catalogue primitive
    args: dict[str, Expr] = {}
    site: int = 0  # call-site key (builder._site): randomness streams and per-call state key on it


class Unary(Node):
    kind: Literal["unary"] = "unary"
    type: str
    op: Literal["-", "not"]
    operand: Expr


class Binary(Node):
    kind: Literal["binary"] = "binary"
    type: str
    op: Literal["+", "-", "*", "/", "%", "==", "!=", "<", "<=", ">", ">=", "and", "or", "|"]
    left: Expr
    right: Expr


class Cond(Node):
    kind: Literal["cond"] = "cond"
    type: str
    condition: Expr
    then: Expr
    otherwise: Expr


class Let(Node):
    """``let NAME = value in body``: value computed once, read in body as Ref(scope="local", slot)."""
    kind: Literal["let"] = "let"
    type: str  # the body's
    name: str
    slot: int
    value: Expr
    body: Expr


class Measure(Node):
    """A swarm metric's built-in (``fsmlang.catalogue.METRICS``, ``runtime.sim.swarm_metrics``),
    in a ``metric`` declaration. Its arguments are constants: numbers and lengths in SI, item
    kinds and state names as ``Const`` of type ``item`` / ``state`` with the name in ``targets``."""
    kind: Literal["measure"] = "measure"
    type: str
    name: str
    args: dict[str, Expr] = {}


class Aggregate(Node):
    """``sum(x)``, ``mean(x)``, ``min(x)``, ``max(x)``, ``count(c)`` over the alive robots, in a
    ``metric`` declaration: ``of`` is a value of each robot (typed as the robot's own)."""
    kind: Literal["aggregate"] = "aggregate"
    type: str
    how: Literal["sum", "mean", "min", "max", "count"]
    of: Expr


Expr = Annotated[Const | Ref | Call | Unary | Binary | Cond | Let | Measure | Aggregate,
                 Field(discriminator="kind")]


# ---- actions ----------------------------------------------------------------------------------


class Assign(Node):
    kind: Literal["assign"] = "assign"
    scope: Literal["var", "field"]
    target: str
    op: Literal["=", "+=", "-="]
    value: Expr


class If(Node):
    kind: Literal["if"] = "if"
    condition: Expr
    then: tuple[Action, ...] = ()
    otherwise: tuple[Action, ...] = ()


class Bind(Node):
    """``let NAME = value`` in a block: read by the actions after it as Ref(scope="local", slot)."""
    kind: Literal["let"] = "let"
    name: str
    slot: int
    value: Expr


class Act(Node):
    """An action on the world (``fsmlang.catalogue.ACTIONS``): ``pick_up`` (``kind``: an item
    kind, ``Const`` of type ``item``) or ``drop`` (``in``: ``Const`` of type ``place``,
    ``nest`` or ``anywhere``). The robots that run it in a tick act together after the control
    step."""
    kind: Literal["act"] = "act"
    name: Literal["pick_up", "drop"]
    args: dict[str, Expr] = {}


Action = Annotated[Assign | If | Bind | Act, Field(discriminator="kind")]


# ---- declarations -----------------------------------------------------------------------------


class Param(Node):
    name: str
    type: str
    default: float | bool  # SI units
    written: str  # the default as the author wrote it, e.g. "70cm"
    # the default's expression when it reads earlier parameters (None: a literal): an override of
    # those (`--set`) reaches this parameter through it
    expr: Expr | None = None
    doc: str = ""
    location: Location


class Variable(Node):
    name: str
    type: str
    initial: Expr  # evaluated for each robot at the start, in declaration order
    doc: str = ""
    location: Location


class MessageField(Node):
    name: str
    encoding: Literal["u8", "u16", "flag", "enum"]
    offset: int  # first byte
    size: int  # bytes: 1 or 2 (u16 is big-endian: high byte at `offset`)
    bit: int | None = None  # a flag in one bit of its byte (0 the lowest); None: the whole byte
    type: str  # the value's type: number, bool, or the quantity of its unit
    scale: float = 1.0  # SI value of one count (a u16 in ticks: 0.1 s)
    members: tuple[str, ...] = ()  # enum member names, valued 0, 1, ...
    doc: str = ""
    location: Location

    @property
    def max_count(self) -> int:
        return {"u8": 255, "u16": 65535, "flag": 1, "enum": max(len(self.members) - 1, 0)}[self.encoding]


class Message(Node):
    name: str
    size: int
    fields: tuple[MessageField, ...]
    location: Location


class State(Node):
    name: str
    doc: str = ""
    led: Expr  # a colour; may be conditional
    motion: Expr | None = None  # a vector; None = hold still
    initial: bool = False
    terminal: bool = False
    path: bool = False  # part of the formed path (for path metrics)
    idle: bool = False  # not active: resting robots cost no resources (for resource metrics)
    path_when: Expr | None = None  # `path when COND`: a robot is on the path while COND holds
    on_entry: tuple[Action, ...] = ()
    on_exit: tuple[Action, ...] = ()
    on_tick: tuple[Action, ...] = ()
    location: Location


class Transition(Node):
    label: str
    doc: str = ""
    sources: tuple[str, ...]
    target: str
    guard: Expr | None = None  # None: always
    actions: tuple[Action, ...] = ()
    priority: int = 0  # `priority N`: tried before the transitions of lower priority
    location: Location


class Stop(Node):
    """When a run ends (besides the tick cap): once ``when`` holds for every robot; never when None."""
    when: Expr | None = None
    location: Location


class Metric(Node):
    """``metric NAME = EXPR``: a number about the whole swarm, evaluated after every control step
    (in declared order, so a metric may read the ones before it), reported in the run's summary
    and trace and readable in ``stop when``."""
    name: str
    type: str
    expr: Expr
    doc: str = ""
    location: Location


class StateGraph(Node):
    name: str
    doc: str = ""
    files: tuple[str, ...]  # the entry file first, then included files
    params: tuple[Param, ...] = ()
    variables: tuple[Variable, ...] = ()
    message: Message | None = None
    states: tuple[State, ...]
    # in evaluation order: by priority (higher first), then as declared, an included file's
    # transitions before those of the file that includes it
    transitions: tuple[Transition, ...]
    every_tick: tuple[Action, ...] = ()  # `every tick { ... }`: every robot, before its transitions
    stop: Stop | None = None  # None: the default rule (every robot terminal, or the path settled)
    metrics: tuple[Metric, ...] = ()  # `metric NAME = ...`, in declared order
    record: tuple[str, ...] = ()  # `record a, b`: variables and message fields the trace keeps

    def state(self, name: str) -> State:
        return next(s for s in self.states if s.name == name)

    @property
    def initial_state(self) -> State:
        return next(s for s in self.states if s.initial)


for _model in (Call, Unary, Binary, Cond, Let, Measure, Aggregate, If, Assign, Bind, Act, Param, Variable,
               State, Transition, Stop, Metric, StateGraph):
    _model.model_rebuild()
