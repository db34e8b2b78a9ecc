"""How long `fsmlang check` takes on a large controller.

Generates a valid, warning-free controller of about 5,000 lines (states with conditional LEDs,
weighted motions and hooks, guarded transitions with several sources, parameters with units,
variables and a message layout that is both sent and read), then times

* ``fsmlang check FILE`` in a subprocess (the installed console script; best of 5), and
* ``fsmlang.builder.load(FILE)`` in this process (best of 5, after one warm-up).

Run:  python benchmarks/check_bench.py [--lines 5000] [--profile]
The target is under 1 s for the subprocess figure.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COLOURS = ["black", "white", "red", "green", "blue", "cyan", "magenta", "yellow", "orange",
           "red_yellow", "dashed_magenta", "intense_magenta"]
FIELDS = 24  # flags at bytes 0..23, plus u16 fields after them


def generate(lines: int = 5000) -> str:
    """A valid controller of about ``lines`` lines, with no errors and no warnings."""
    per_state = 24  # lines one state contributes (state, transitions, params, vars)
    n = max(2, lines // per_state)
    out = ['behavior bench "generated for benchmarks/check_bench.py"', ""]
    out.append(f"message Data[{FIELDS + 6}] {{")
    for f in range(FIELDS):
        out.append(f"  flag_{f}: flag @ {f}")
    out.append(f"  trip: u16 in ticks @ {FIELDS}      \"exploring time\"")
    out.append(f"  sender: u16 @ {FIELDS + 2}         \"robot id\"")
    out.append(f"  spacing: u8 in cm @ {FIELDS + 4}   \"distance kept\"")
    out.append("}")
    out.append("")
    out.append("param max_speed = 10cm/s")
    out.append("param spread = 20deg")
    out.append("var trip_time: duration = 0s \"measured exploring time\"")
    out.append("")
    for i in range(n):
        nxt, prev = (i + 1) % n, (i - 1) % n
        f = i % FIELDS
        led = (f"led {COLOURS[i]}" if i < len(COLOURS)
               else f"led if busy_{i} then {COLOURS[i % 12]} else {COLOURS[(i + 5) % 12]}")
        out += [
            f"param wait_{i} = {1 + i % 7}s        \"time spent in S{i}\"",
            f"param range_{i} = {20 + i % 50}cm     \"how far S{i} looks\"",
            f"param weight_{i} = 0.{1 + i % 9}",
            f"var busy_{i}: bool = false",
            f"var visits_{i} = 0 \"entries into S{i}\"",
            "",
            f"state S{i}{' initial' if i == 0 else ''}{' path' if i % 5 == 3 else ''} \"state number {i}\" {{",
            f"  {led}",
            f"  move away_from_light + diffuse + weight_{i} * repel(magenta | red, within: range_{i})"
            f" + 0.2 * wander(spread)",
            f"  on entry {{ visits_{i} += 1; flag_{f} = true; sender = id }}",
            "  on tick {",
            f"    if time_in_state > wait_{i} and camera.sees(red | goal, within: range_{i}) {{",
            f"      busy_{i} = not busy_{i}",
            "    } else { trip = trip_time; spacing = 30cm }",
            "  }",
            f"  on exit {{ flag_{f} = false }}",
            "}",
            "",
            f"transition t{i}a \"onward\": S{i} -> S{nxt}",
            f"  when time_in_state > wait_{i} and (busy_{i} or visits_{i} > 3) and not on_nest",
            "  then { trip_time = time_in_state }",
            f"transition t{i}b \"heard\": S{i}, S{prev} -> S{(i + n // 2) % n}",
            f"  when received.any(flag_{f} and sender != id and trip > wait_{i})"
            f" or received.distance(spacing > range_{i}) < range_{i}",
            "",
        ]
    return "\n".join(out) + "\n"


def best(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="print the top of a cProfile of load()")
    args = ap.parse_args(argv)

    from fsmlang.builder import load

    text = generate(args.lines)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.fsm"
        path.write_text(text)
        compiled = load(str(path))
        if compiled.diagnostics:
            print("the generated controller is not clean:", file=sys.stderr)
            for d in compiled.diagnostics[:10]:
                print(f"  {d.span.line}:{d.span.column} {d.code} {d.message}", file=sys.stderr)
            return 1
        graph = compiled.graph
        print(f"controller: {text.count(chr(10)):,} lines, {len(text):,} characters, "
              f"{len(graph.states)} states, {len(graph.transitions)} transitions, "
              f"{len(graph.params)} params, {len(graph.variables)} vars, "
              f"{len(graph.message.fields)} message fields")

        exe = shutil.which("fsmlang")
        command = [exe, "check", str(path)] if exe else [sys.executable, "-m", "fsmlang.cli", "check", str(path)]

        def run_cli():
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode != 0:
                raise SystemExit(f"fsmlang check failed ({done.returncode}):\n{done.stdout}{done.stderr}")

        startup = best(lambda: subprocess.run([sys.executable, "-c", "import fsmlang.builder"], check=True),
                       args.repeat)
        cli = best(run_cli, args.repeat)
        inproc = best(lambda: load(str(path)), args.repeat)
        print(f"fsmlang check (subprocess, best of {args.repeat}): {cli:.3f} s"
              f"   [python + imports alone: {startup:.3f} s]")
        print(f"load() in-process (best of {args.repeat}):          {inproc:.3f} s")
        print(f"target < 1 s: {'met' if cli < 1.0 else 'NOT met'}")
        if args.profile:
            prof = cProfile.Profile()
            prof.runcall(load, str(path))
            pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
    return 0


if __name__ == "__main__":
    sys.exit(main())
