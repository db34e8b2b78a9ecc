"""The language's commands: ``check``, ``graph``, ``dump``, ``schema``, ``codes``.

Each command is a pair of functions, ``NAME_arguments(parser)`` and ``NAME(args) -> int``, listed
in :data:`fsmlang.cli.COMMANDS`. None of them needs the runtime.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from fsmlang import __version__, load
from fsmlang.builder import Compiled
from fsmlang.builder import load as build
from fsmlang.diagnostics import (
    CODES,
    has_errors,
    render_github,
    render_json,
    render_sarif,
    render_text,
)
from fsmlang.errors import ReadError, UsageError
from fsmlang.options import output_file
from fsmlang.parser import MAX_BYTES


def _read_compiled(path: str) -> Compiled:
    if path == "-":
        return build("<stdin>", sys.stdin.read(MAX_BYTES + 1))  # read no further than E103's limit
    if not os.path.exists(path):  # os.path: a name the OS refuses (too long, NUL) is no file either
        raise ReadError(f"{path}: no such file")
    if os.path.isdir(path):
        raise ReadError(f"{path}: is a directory; give .fsm files (e.g. {path}/*.fsm)")
    return build(path)


def _codes(text: str | None) -> set[str] | None:
    if not text:
        return None
    chosen = {c.strip().upper() for c in text.split(",") if c.strip()}
    unknown = sorted(c for c in chosen if not any(code.startswith(c) for code in CODES))
    if unknown:
        raise UsageError(f"unknown diagnostic code {', '.join(unknown)}; see `fsmlang codes`")
    return chosen


def _matches(code: str, chosen: set[str]) -> bool:
    return any(code.startswith(c) for c in chosen)


def check_arguments(p) -> None:
    p.add_argument("paths", nargs="+", metavar="PATH", help=".fsm files (- for stdin)")
    p.add_argument("--format", choices=["text", "json", "sarif", "github"], default="text",
                   help="github: GitHub Actions annotations (::error file=...::message)")
    p.add_argument("--select", metavar="CODES", help="only these codes or prefixes, e.g. E4,W602")
    p.add_argument("--ignore", metavar="CODES", help="drop these codes or prefixes")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary line")


def check(args) -> int:
    select, ignore = _codes(args.select), _codes(args.ignore)
    diagnostics, sources = [], {}
    for path in args.paths:
        compiled = _read_compiled(path)
        sources.update(compiled.sources)
        diagnostics.extend(compiled.diagnostics)
    if select:
        diagnostics = [d for d in diagnostics if _matches(d.code, select)]
    if ignore:
        diagnostics = [d for d in diagnostics if not _matches(d.code, ignore)]
    if args.format == "json":
        print(render_json(diagnostics))
    elif args.format == "sarif":
        print(render_sarif(diagnostics, __version__))
    elif args.format == "github":
        if diagnostics:
            print(render_github(diagnostics))
        if not args.quiet:  # the annotations alone on stdout
            print(_summary(len(args.paths), diagnostics), file=sys.stderr)
    elif diagnostics:
        print(render_text(diagnostics, sources))  # ends with its own count
    elif not args.quiet:
        print(_summary(len(args.paths), diagnostics))
    return 1 if has_errors(diagnostics) else 0


def _summary(files: int, diagnostics) -> str:
    """``3 files, no problems`` or ``2 files: 1 error, 2 warnings``."""
    head = f"{files} file{'s' * (files != 1)}"
    errors = sum(d.severity == "error" for d in diagnostics)
    warnings = len(diagnostics) - errors
    if not diagnostics:
        return f"{head}, no problems"
    parts = [f"{n} {word}{'s' * (n != 1)}" for n, word in ((errors, "error"), (warnings, "warning")) if n]
    return f"{head}: {', '.join(parts)}"


def graph_arguments(p) -> None:
    p.add_argument("path", metavar="PATH")
    p.add_argument("-o", "--output", metavar="OUT", type=output_file)
    p.add_argument("--format", choices=["dot", "mermaid", "svg", "png"])
    p.add_argument("--guards", action="store_true", help="write each transition's guard on its edge")


def graph(args) -> int:
    from fsmlang.export import dot, mermaid

    state_graph = load(Path(args.path))
    fmt = args.format or (Path(args.output).suffix.lstrip(".") if args.output else "dot")
    if fmt not in ("dot", "mermaid", "mmd", "svg", "png"):
        raise UsageError(f"unknown graph format `{fmt}`; choose dot, mermaid, svg or png")
    if fmt in ("mermaid", "mmd"):
        return _write(args.output, mermaid.to_mermaid(state_graph, args.guards))
    text = dot.to_dot(state_graph, args.guards)
    if fmt == "dot":
        return _write(args.output, text)
    if not args.output:
        raise UsageError(f"--format {fmt} needs -o FILE")
    try:
        data = dot.render(text, fmt)
    except dot.GraphvizError as err:
        fallback = Path(args.output).with_suffix(".dot")
        fallback.write_text(text)
        print(f"error: {err}\nThe DOT is written to {fallback}.", file=sys.stderr)
        return 1
    Path(args.output).write_bytes(data)
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def _write(output: str | None, text: str) -> int:
    if output:
        Path(output).write_text(text)
        print(f"wrote {output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def dump_arguments(p) -> None:
    p.add_argument("path", metavar="PATH")


def dump(args) -> int:
    print(load(Path(args.path)).model_dump_json(indent=2))
    return 0


def schema_arguments(p) -> None:
    pass


def schema(args) -> int:
    from fsmlang.model import StateGraph

    print(json.dumps(StateGraph.model_json_schema(), indent=2))
    return 0


def codes_arguments(p) -> None:
    pass


def codes(args) -> int:
    for code in CODES.values():
        print(f"{code.code}  {code.severity:<7}  {code.title}")
    return 0
