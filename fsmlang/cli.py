"""The `fsmlang` command: check, graph, dump, schema, and the runtime's commands.

``main(argv) -> int`` is callable from tests. Exit codes: 0 fine, 1 findings or failure,
2 usage or I/O problems. Long work shows progress on stderr; results go to stdout or files.
The runtime is imported only by the commands that simulate, so ``check`` needs no physics.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from fsmlang import __version__
from fsmlang.builder import Compiled, ReadError, load
from fsmlang.diagnostics import CODES, has_errors, render_json, render_sarif, render_text


class UsageError(Exception):
    """Bad command-line input: exit 2 with the message."""


def _read_compiled(path: str) -> Compiled:
    if path == "-":
        return load("<stdin>", sys.stdin.read())
    if not Path(path).exists():
        raise ReadError(f"{path}: no such file")
    if Path(path).is_dir():
        raise ReadError(f"{path}: is a directory; give .fsm files (e.g. {path}/*.fsm)")
    return load(path)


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


def cmd_check(args) -> int:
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
    elif diagnostics:
        print(render_text(diagnostics, sources))
    return 1 if has_errors(diagnostics) else 0


def load_graph(path: str):
    """The StateGraph of ``path``, or print its errors and return None."""
    compiled = _read_compiled(path)
    if compiled.fragment:
        raise UsageError(f"{path} is a fragment; give the behaviour that includes it")
    if not compiled.ok:
        errors = [d for d in compiled.diagnostics if d.severity == "error"]
        print(render_text(errors, compiled.sources), file=sys.stderr)
        return None
    return compiled.graph


def cmd_graph(args) -> int:
    from fsmlang.export import dot, mermaid

    graph = load_graph(args.path)
    if graph is None:
        return 1
    fmt = args.format or (Path(args.output).suffix.lstrip(".") if args.output else "dot")
    if fmt not in ("dot", "mermaid", "mmd", "svg", "png"):
        raise UsageError(f"unknown graph format `{fmt}`; choose dot, mermaid, svg or png")
    if fmt in ("mermaid", "mmd"):
        return _write(args.output, mermaid.to_mermaid(graph, args.guards))
    text = dot.to_dot(graph, args.guards)
    if fmt == "dot":
        return _write(args.output, text)
    try:
        data = dot.render(text, fmt)
    except dot.GraphvizError as err:
        fallback = Path(args.output).with_suffix(".dot") if args.output else None
        if fallback:
            fallback.write_text(text)
            print(f"error: {err}\nThe DOT is written to {fallback}.", file=sys.stderr)
        else:
            sys.stdout.write(text)
            print(f"error: {err}\nThe DOT is on stdout.", file=sys.stderr)
        return 1
    if not args.output:
        raise UsageError(f"--format {fmt} needs -o FILE")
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


def cmd_dump(args) -> int:
    graph = load_graph(args.path)
    if graph is None:
        return 1
    print(graph.model_dump_json(indent=2))
    return 0


def cmd_schema(args) -> int:
    from fsmlang.model import StateGraph

    print(json.dumps(StateGraph.model_json_schema(), indent=2))
    return 0


def cmd_codes(args) -> int:
    for code in CODES.values():
        print(f"{code.code}  {code.severity:<7}  {code.title}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fsmlang", description="Swarm-robot controllers as data.")
    parser.add_argument("--version", action="version", version=f"fsmlang {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="lint .fsm files")
    p.add_argument("paths", nargs="+", metavar="PATH", help=".fsm files (- for stdin)")
    p.add_argument("--format", choices=["text", "json", "sarif"], default="text")
    p.add_argument("--select", metavar="CODES", help="only these codes or prefixes, e.g. E4,W602")
    p.add_argument("--ignore", metavar="CODES", help="drop these codes or prefixes")
    p.set_defaults(run=cmd_check)

    p = sub.add_parser("graph", help="draw the state graph (DOT, Mermaid, SVG, PNG)")
    p.add_argument("path", metavar="PATH")
    p.add_argument("-o", "--output", metavar="OUT")
    p.add_argument("--format", choices=["dot", "mermaid", "svg", "png"])
    p.add_argument("--guards", action="store_true", help="write each transition's guard on its edge")
    p.set_defaults(run=cmd_graph)

    p = sub.add_parser("dump", help="print the validated state graph as JSON")
    p.add_argument("path", metavar="PATH")
    p.set_defaults(run=cmd_dump)

    p = sub.add_parser("schema", help="print the JSON Schema of the state graph")
    p.set_defaults(run=cmd_schema)

    p = sub.add_parser("codes", help="list every diagnostic code")
    p.set_defaults(run=cmd_codes)

    try:
        from runtime.cli import simulate as commands
    except ImportError:  # the runtime's dependencies are missing: the language still works
        commands = None
    if commands is not None:
        commands.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse already printed the usage message
        return 0 if exit_.code == 0 else 2
    try:
        return args.run(args)
    except (ReadError, UsageError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as err:  # a bug of ours: say so plainly, no traceback (FSMLANG_DEBUG=1 shows it)
        if os.environ.get("FSMLANG_DEBUG"):
            raise
        print(f"fsmlang: internal error: {type(err).__name__}: {err}\n"
              "This is a bug in fsmlang; rerun with FSMLANG_DEBUG=1 for the traceback and report it.",
              file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
