"""The `fsmlang` command: one table of subcommands, one boundary for errors.

``main(argv) -> int`` is callable from tests. Exit codes: 0 fine, 1 findings or a failed run,
2 bad input (usage, a file that cannot be read, an option out of range), 3 a bug of ours
("internal error"), 130 interrupted. Long work shows progress on stderr; results go to stdout
or files.

Every subcommand is a row of :data:`COMMANDS`: its name, what it does, and the module holding
its two functions, ``NAME_arguments(parser)`` (the options) and ``NAME(args) -> int`` (the
work); ``module:FUNCTION`` names them ``FUNCTION_arguments`` and ``FUNCTION`` instead. Modules are imported when the parser is built, so they import their heavy dependencies
inside ``NAME``: ``fsmlang check`` loads no physics.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from fsmlang import __version__
from fsmlang.errors import FsmlangError

COMMANDS: tuple[tuple[str, str, str], ...] = (
    # the language
    ("check", "lint .fsm files", "fsmlang.commands"),
    ("graph", "draw the state graph (DOT, Mermaid, SVG, PNG)", "fsmlang.commands"),
    ("dump", "print the validated state graph as JSON", "fsmlang.commands"),
    ("schema", "print the JSON Schema of the state graph", "fsmlang.commands"),
    ("codes", "list every diagnostic code", "fsmlang.commands"),
    ("fmt", "lay out .fsm files canonically (--check, --diff)", "fsmlang.format"),
    ("lsp", "the .fsm language server, over stdio (needs fsmlang[lsp])", "fsmlang.editor.server:serve"),
    # the runtime
    ("simulate", "run one trial of a behaviour", "runtime.cli.simulate"),
    ("replay", "draw a trace: an HTML viewer, a GIF, an MP4 or a PNG frame", "runtime.cli.replay"),
    ("plot", "plot robots per state and transitions fired over time", "runtime.cli.replay"),
    ("arena", "arenas: list, show (draw), path (A* and geodesic)", "runtime.cli.arena"),
    ("experiment", "sweeps: behaviours x arenas x robots x trials; Table III", "runtime.cli.experiment"),
    ("bench", "robot-steps per second and real-time factor per swarm size", "runtime.cli.bench"),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fsmlang", description="Swarm-robot controllers as data.")
    parser.add_argument("--version", action="version", version=f"fsmlang {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, help_, where in COMMANDS:
        module_name, _, function = where.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError:  # the runtime's dependencies are missing: the language still works
            continue
        p = sub.add_parser(name, help=help_)
        getattr(module, f"{function or name}_arguments")(p)
        p.set_defaults(run=getattr(module, function or name))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse already printed the usage message
        return 0 if exit_.code == 0 else 2
    return run(args)


def run(args: argparse.Namespace) -> int:
    """Run parsed arguments' command behind the one error boundary: a user's error is its
    one-line report and exit code, a bug is "internal error" and exit 3."""
    try:
        return args.run(args)
    except FsmlangError as err:
        print(err.report(), file=sys.stderr)
        return err.exit_code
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
