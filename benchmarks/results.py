"""Measured results: run each chosen section's commands and rewrite that section of
docs/results.md, between its `<!-- BEGIN RESULTS: name -->` and `<!-- END RESULTS: name -->`
markers. Other sections are left as they are.

    python benchmarks/results.py                  # the quick sections: main, arenas, check, bench
    python benchmarks/results.py main bench       # only these
    python benchmarks/results.py profile          # the main job's step, part by part
    python benchmarks/results.py speedup --base REV  # the bench, alternating with commit REV's
    python benchmarks/results.py table3 faults    # the sweeps: 240, 80 and 80 trials, long
    python benchmarks/results.py success100       # 160 trials at 100 robots, long
    python benchmarks/results.py allocation       # success100's pairs, from their stored first finds
    python benchmarks/results.py table3 --stored  # what a sweep's folder holds, no new trial
    python benchmarks/results.py library          # the library's controllers, and their pictures

Every section states the date, the exact commands, the machine and the figures. Commands run
from the repository root with the Python running this script (its `fsmlang` script).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import sqlite3
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "results.md"
MAIN_BEHAVIORS = ["behaviors/subgoal.fsm", "behaviors/subgoal_task_allocation.fsm"]
LIBRARIES = ["numpy", "numba", "pymunk", "shapely", "scipy"]

HEADER = """# Measured results

Every figure on this page was written by `python benchmarks/results.py SECTION...`, which runs
the commands shown in each section and rewrites that section only (with no SECTION: main,
arenas, check and bench, a few minutes; `table3`, `success100` and `faults` are long sweeps). Do not edit
between the markers; rerun the section instead. Figures from different machines, or from one
machine at different times, are not comparable (see [performance.md](performance.md)).
"""
TITLES = {
    "main": "The main job: one trial of each shipped controller",
    "arenas": "Arenas: A* and geodesic lengths",
    "check": "`fsmlang check` on a large controller",
    "bench": "Simulator throughput",
    "profile": "Where a controller's time goes",
    "cpu": "Kernels for a generic CPU or for this one",
    "speedup": "This version against an earlier one",
    "table3": "The paper's Table III",
    "success100": "Success at 100 robots: 10 trials per arena",
    "allocation": "How much task allocation could save",
    "faults": "Fault tolerance",
    "library": "The library of controllers",
}
QUICK = ["main", "arenas", "check", "bench"]


# --------------------------------------------------------------------------- running commands


def fsmlang() -> str:
    """The `fsmlang` script of the Python running this file."""
    script = Path(sys.executable).with_name("fsmlang")
    return str(script) if script.exists() else "fsmlang"


def run(argv: list[str], env: dict | None = None, stderr: bool = False,
        cwd: Path = ROOT) -> tuple[str, float]:
    """Run a command from the repository root (or ``cwd``); its stdout (and its stderr after
    it, with ``stderr``: shown here too) and its wall time in seconds."""
    shown = " ".join(["fsmlang" if a == fsmlang() else a for a in argv])
    print(f"$ {shown}" + ("" if cwd == ROOT else f"   (in {cwd})"), file=sys.stderr, flush=True)
    start = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, text=True,
                          stderr=subprocess.PIPE if stderr else None)
    wall = time.perf_counter() - start
    if stderr:
        print(done.stderr, end="", file=sys.stderr)
    if done.returncode not in (0, 1):  # 1: a sweep or simulation that found something
        sys.exit(f"`{shown}` failed with exit status {done.returncode}")
    return done.stdout + (done.stderr if stderr else ""), wall


def machine() -> str:
    versions = ", ".join(f"{name} {_version(name)}" for name in LIBRARIES)
    commit = _git("rev-parse", "--short", "HEAD")
    if commit and subprocess.run(["git", "diff-index", "--quiet", "HEAD", "--"], cwd=ROOT,
                                 capture_output=True).returncode:
        commit += " with local changes"
    load = f", load average {os.getloadavg()[0]:.2f} at the start" if hasattr(os, "getloadavg") else ""
    return (f"{os.cpu_count()} CPUs{load}, {platform.platform()}, Python {platform.python_version()}; "
            f"{versions}; fsmlang {_version('fsmlang')}" + (f", commit {commit}" if commit else ""))


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def _git(*args: str) -> str:
    try:
        done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    except OSError:
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def utc_now() -> str:
    return subprocess.run(["date", "-u"], capture_output=True, text=True).stdout.strip()


def section(commands: list[str], body: str, note: str = "") -> str:
    lines = ["```sh", *commands, "```", ""]
    if note:
        lines += [note, ""]
    return "\n".join(lines) + "\n" + body.strip() + "\n"


def table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join("–" if v is None else str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------- sections


def _cold_run(commands: list[str], argv: list[str], extra: dict | None = None) -> tuple[str, float]:
    """``fsmlang ARGV`` with empty numba and parser caches (as in a fresh checkout), ``extra``
    in its environment; its command line appended to ``commands``; its output and wall time."""
    extra = extra or {}
    with tempfile.TemporaryDirectory() as cold:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{cold}/numba", XDG_CACHE_HOME=f"{cold}/xdg", **extra)
        commands.append("".join(f"{k}={v} " for k, v in extra.items())
                        + f"NUMBA_CACHE_DIR=$(mktemp -d) XDG_CACHE_HOME=$(mktemp -d) fsmlang {' '.join(argv)}")
        return run([fsmlang(), *argv], env)


def main_job() -> str:
    """One trial of each shipped controller, as `fsmlang simulate B --json` runs it; the first
    once more with empty kernel and parser caches, as on a fresh machine."""
    rows, commands = [], []
    for behavior in MAIN_BEHAVIORS:
        argv = [fsmlang(), "simulate", behavior, "--json"]
        commands.append(f"fsmlang simulate {behavior} --json")
        out, wall = run(argv)
        s = json.loads(out)
        rows.append([behavior, s["arena"], s["robots"], s["seed"], "yes" if s["formed"] else "no",
                     s["formation_tick"], _m(s["path_length_m"]), s["ticks"],
                     round(s["active_robot_seconds"]), s["engaged_robots"],
                     f"{s['wall_seconds']:.1f}", f"{wall:.1f}"])
    behavior = MAIN_BEHAVIORS[0]
    out, wall = _cold_run(commands, ["simulate", behavior, "--json"])
    s = json.loads(out)
    _, first_tick = _cold_run(commands, ["simulate", behavior, "--max-ticks", "1", "--json"])  # issue 21
    # the same, compiling every kernel instead of loading the shipped machine code
    _, compiling = _cold_run(commands, ["simulate", behavior, "--max-ticks", "1", "--json"],
                             {"FSMLANG_SHIPPED_KERNELS": "0"})
    headers = ["behaviour", "arena", "robots", "seed", "formed", "formation tick", "path (m)",
               "ticks", "active robot-s", "engaged robots", "simulation (s)", "whole command (s)"]
    body = table(headers, rows)
    body += (f"\n\nWith empty caches (the first run in a fresh checkout: numba loads the "
             f"kernels' shipped machine code, lark builds the parser tables) the first command took "
             f"{wall:.1f} s in all ({s['wall_seconds']:.1f} s of simulation); a run of one tick "
             f"with empty caches, {first_tick:.1f} s (the time to the first tick); and compiling "
             f"every kernel instead (`FSMLANG_SHIPPED_KERNELS=0`: a platform the shipped machine "
             f"code is not for), {compiling:.1f} s.\n")
    note = ("*simulation*: the summary's `wall_seconds` (the ticks); *whole command*: the "
            "process from start to exit, imports included. Ticks are 0.1 s of simulated time.")
    return section(commands, body, note)


def arenas() -> str:
    names = sorted(p.stem for p in (ROOT / "arenas").glob("*.toml"))
    order = {"open": 0, "obstacle": 1, "complex": 2}
    names.sort(key=lambda n: (order.get(n.rstrip("0123456789"), 3), n))
    rows, commands = [], []
    for name in names:
        out, _ = run([fsmlang(), "arena", "path", name, "--json"])
        p = json.loads(out)
        commands.append(f"fsmlang arena path {name} --json")
        if p["astar"] is None:  # no goal: no path to measure
            continue
        rows.append([name, _m(p["astar"]["length_m"]), _m(p["geodesic"]["length_m"]),
                     f"{p['astar']['length_m'] / p['geodesic']['length_m']:.3f}"])
    body = table(["arena", "A* (m)", "geodesic (m)", "A* / geodesic"], rows)
    note = ("A*: 8-connected grid, 5 cm cells, obstacles inflated by the foot-bot's radius, from "
            "the start area's centroid to the goal. Geodesic: the exact shortest path. Arenas "
            "without a goal (the library's) have no path and are left out.")
    return section(commands, body, note)


def check() -> str:
    out, _ = run([sys.executable, "benchmarks/check_bench.py"])
    return section(["python benchmarks/check_bench.py"], "```\n" + out.strip() + "\n```")


def profile() -> str:
    """Where the interpreter's time goes in the main job, part by part of the control step."""
    commands, blocks = [], []
    for behavior in MAIN_BEHAVIORS:
        argv = ["benchmarks/controller_profile.py", behavior, "--ticks", "30000", "--top", "15"]
        out, _ = run([sys.executable, *argv])
        commands.append(" ".join(["python", *argv]))
        blocks.append("```\n" + out.strip() + "\n```")
    note = ("The main job's trials (open1, 100 robots, seed 1, to the tick they stop), the clock "
            "read around each compiled part: see [performance.md](performance.md#where-the-time-goes).")
    return section(commands, "\n\n".join(blocks), note)


def steady(row: dict) -> str:
    """The rate over the last half of a bench row's ticks; a dash where the row has none (too
    few ticks to tell)."""
    rate = row["steady_real_time_factor"]
    return "–" if rate is None else f"{rate:.2f}"


def bench() -> str:
    commands = [["--robots", "100,1000", "--ticks", "600"], ["--robots", "10000,100000", "--ticks", "5"]]
    results = []
    for argv in commands:
        out, _ = run([fsmlang(), "bench", *argv, "--json"])
        results += json.loads(out)
    phases = list(results[0]["ms_per_tick"])
    rows = [[r["robots"], r["ticks"], f"{r['robot_steps_per_second']:,}",
             f"{r['real_time_factor']:.2f}", steady(r),
             *(f"{r['ms_per_tick'][k]:.2f}" for k in phases),
             r["threads"], f"{r['peak_memory_mb']:,.0f}", f"{r['kb_per_robot']:.1f}"]
            for r in results]
    headers = ["robots", "ticks", "robot-steps/s", "× real time", "× real time, last half",
               *(f"{k} (ms/tick)" for k in phases),
               "numba threads", "peak memory (MB)", "KB per robot"]
    note = ("The paper's controller in an open arena at the paper's density; camera 1 m, "
            "range-and-bearing 3 m with line of sight, 10 physics substeps "
            "(see [performance.md](performance.md)). The large swarms run a few ticks only.")
    return section([" ".join(["fsmlang bench", *argv, "--json"]) for argv in commands], table(headers, rows), note)


def cpu() -> str:
    """The kernels compiled for a generic x86-64 (the runtime's default, whose machine code
    ships) against the host's own CPU model: the same bench, alternating, twice each."""
    import llvmlite.binding as ll

    argv = ["bench", "--robots", "100,1000", "--ticks", "300", "--json"]
    host = ll.get_host_cpu_name()
    rows = []
    with tempfile.TemporaryDirectory() as host_cache:
        settings = [("generic", {"NUMBA_CPU_NAME": "generic"}),
                    (f"this machine's ({host})", {"NUMBA_CPU_NAME": host, "NUMBA_CACHE_DIR": host_cache})]
        commands = [f"NUMBA_NUM_THREADS=1 fsmlang {' '.join(argv)}",
                    f"NUMBA_NUM_THREADS=1 NUMBA_CPU_NAME={host} NUMBA_CACHE_DIR=$(mktemp -d) fsmlang {' '.join(argv)}"]
        for attempt in (1, 2):
            for name, extra in settings:
                out, _ = run([fsmlang(), *argv], dict(os.environ, NUMBA_NUM_THREADS="1", **extra))
                for r in json.loads(out):
                    rows.append([name, attempt, r["robots"], f"{r['real_time_factor']:.2f}", steady(r),
                                 f"{r['ms_per_tick']['pairs']:.3f}", f"{r['ms_per_tick']['sensing']:.3f}",
                                 f"{r['ms_per_tick']['physics']:.3f}"])
    headers = ["kernels compiled for", "run", "robots", "× real time", "× real time, last half",
               "pairs (ms/tick)", "sensing (ms/tick)", "physics (ms/tick)"]
    note = ("Physics (pymunk, no numba) shows the machine's own spread between runs; pairs and "
            "sensing are numba's kernels. One numba thread; the host's kernels compile in the "
            "bench's warm-up, which its figures leave out (see [performance.md](performance.md)).")
    return section(commands, table(headers, rows), note)


# --base: the commit the `speedup` section measures this checkout against
BASE = None
SPEEDUP_RUNS = 5
SPEEDUP_BENCH = ["bench", "--robots", "100,1000", "--ticks", "600", "--json"]


def speedup() -> str:
    """The bench of this checkout against the --base commit's, on one numba thread,
    alternating between the two, SPEEDUP_RUNS times each: the machine's swings from minute to
    minute fall on both (a figure measured at another time is not comparable)."""
    import statistics

    if BASE is None:
        sys.exit("the speedup section needs --base REV: the commit to measure this checkout against")
    argv = SPEEDUP_BENCH
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        if subprocess.run(["git", "worktree", "add", "--detach", str(base), BASE], cwd=ROOT,
                          capture_output=True, text=True).returncode:
            sys.exit(f"cannot check out {BASE!r} (git worktree add): is it a commit of this repository?")
        short = _git("rev-parse", "--short", BASE)
        trees = [(f"{short} (--base)", base), ("this checkout", ROOT)]
        figures: dict = {}
        try:
            for _ in range(SPEEDUP_RUNS):
                for name, tree in trees:
                    out, _ = run([fsmlang(), *argv], dict(env, PYTHONPATH=str(tree)), cwd=tree)
                    for r in json.loads(out):
                        ms = r["ms_per_tick"]
                        figures.setdefault((r["robots"], name), []).append(
                            (r["real_time_factor"], ms["interpreter"], ms["physics"]))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)
    rows = []
    for robots in sorted({robots for robots, _ in figures}):
        for name, _ in trees:
            runs = figures[robots, name]
            rate, interp, physics = (statistics.median(x[i] for x in runs) for i in range(3))
            rows.append([robots, name, len(runs), f"{rate:.2f}", f"{interp:.3f}", f"{physics:.3f}",
                         " ".join(f"{x[0]:.1f}" for x in runs)])
    headers = ["robots", "code", "runs", "× real time (median)", "interpreter (ms/tick, median)",
               "physics (ms/tick, median)", "× real time, each run"]
    commands = [f"git worktree add --detach /tmp/base {short}",
                f"NUMBA_NUM_THREADS=1 fsmlang {' '.join(argv)}   # here, and in /tmp/base with "
                f"PYTHONPATH=/tmp/base: alternating, {SPEEDUP_RUNS} times each"]
    note = ("The same bench as the throughput section's, for two versions of the code side by side. "
            "Physics (pymunk) is the same code in both: its spread between runs is the machine's.")
    return section(commands, table(headers, rows), note)


# --stored: the sweep sections report what their folders hold and run no new trial (a sweep
# stopped part way, as it stands; its table says how many trials it has).
STORED = False


def sweep(spec: str, out_dir: str, extra: list[str] | None = None) -> tuple[str, str]:
    """Run (or resume) a sweep into out_dir; its command and its table.md, headings demoted."""
    extra = (extra or []) + (["--limit", "0"] if STORED else [])
    argv = [fsmlang(), "experiment", spec, *extra, "--out", out_dir, "--workers", "2", "--quiet",
            "--resume"]
    out, wall = run(argv, stderr=True)
    # the trials this command ran (not those it found stored: --resume, --stored)
    ran = int(m.group(1)) if (m := re.search(r"^(\d+) trials run", out, re.M)) else 0
    text = (ROOT / out_dir / "table.md").read_text()
    text = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 2) + " ", text, flags=re.M)
    if ran:  # the sweep's speed (issue 21): only when this command ran trials
        text += (f"\nThis command ran {ran} trials in {wall / 60:.1f} min with 2 workers: "
                 f"{ran * 3600 / wall:.0f} trials per hour.\n")
    return " ".join(["fsmlang", *argv[1:]]), text


def table3() -> str:
    # Its 100-robot cells are success100's trials 0-4 (the same seeds, the same keys): a first
    # run takes them from that sweep's store rather than running them again.
    store, shared = ROOT / "out/results-paper/trials.sqlite", ROOT / "out/results-paper100/trials.sqlite"
    if not store.exists() and shared.exists() and not STORED:
        store.parent.mkdir(parents=True, exist_ok=True)
        source, copy = sqlite3.connect(shared), sqlite3.connect(store)
        source.backup(copy)
        source.close()
        copy.close()
    command, text = sweep("experiments/paper.toml", "out/results-paper")
    note = ("Definitions: [experiments.md](experiments.md#table-iii). `--resume` continues a "
            "stopped sweep; trials already stored for the same controllers are not rerun. The "
            "100-robot trials are those of the success100 sweep below with the same seeds "
            "(trials 0-4): where `out/results-paper` holds no store yet, this command starts "
            "from a copy of `out/results-paper100`'s, whose trials of other keys it does not count.")
    return section([command], text, note)


def success100() -> str:
    command, text = sweep("experiments/paper.toml", "out/results-paper100", ["--robots", "100", "--trials", "10"])
    note = ("Issue 20's success targets: both controllers, the eight arenas, 100 robots, 10 trials "
            "per arena (the paper's spec at its largest swarm, with twice its trials). Definitions: "
            "[experiments.md](experiments.md#table-iii).")
    return section([command], text, note)


def allocation() -> str:
    """How much task allocation could save, beside what it saved, on the success100 sweep's
    pairs (benchmarks/allocation_bound.py; run success100 first)."""
    argv = [sys.executable, "benchmarks/allocation_bound.py", "out/results-paper100/trials.sqlite"]
    out, _ = run(argv)
    note = ("Until the first robot finds the goal the two controllers move every robot alike and "
            "every robot is active, so allocation spends at least robots × that tick × 0.1 s: "
            "the largest reduction it could reach. Definitions: "
            "[paper-controller.md](paper-controller.md#choices-where-the-paper-is-vague) (How much allocation can save).")
    return section(["python benchmarks/allocation_bound.py out/results-paper100/trials.sqlite"], out, note)


def faults() -> str:
    c1, t1 = sweep("experiments/fault_tolerance.toml", "out/results-faults")
    c2, t2 = sweep("experiments/packet_loss.toml", "out/results-loss")
    note = ("First: 10% of the robots fail (stop, go dark, fall silent) at random ticks in the first "
            "10,000, and range-and-bearing drops 20% of the messages. Second: 5% of the messages "
            "dropped, no failures, on the swarms of experiments/paper.toml at 100 robots (compare "
            "with the 100-robot rows of the paper's Table III above).")
    return section([c1, c2], t1 + "\n" + t2, note)


# The library's runs, as its pages (docs/library/) show them: controller, arena, robots, seed, tick cap.
LIBRARY_RUNS = [
    ("foraging", "foraging", 20, 123, 6000),
    ("foraging", "foraging_scarce", 20, 123, 6000),
    ("aggregation", "aggregation", 30, 1, 9000),
    ("dispersion", "dispersion", 30, 1, 3000),
    ("flocking", "flocking", 30, 1, 600),
    ("perception", "perception", 30, 1, 6000),
]
LIBRARY_IMAGES = "docs/library/images"


def library() -> str:
    """Each library controller once, as its page runs it: the summary's metrics and items, a
    picture of the last tick (docs/library/images/NAME-ARENA.png) and of its metrics over time
    (NAME-ARENA-metrics.png)."""
    rows, commands = [], []
    (ROOT / LIBRARY_IMAGES).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, arena, robots, seed, ticks in LIBRARY_RUNS:
            picture = f"{LIBRARY_IMAGES}/{name}-{arena}"
            argv = ["simulate", f"behaviors/library/{name}.fsm", "--arena", arena, "--robots", str(robots),
                    "--seed", str(seed), "--max-ticks", str(ticks), "--json", "--quiet",
                    "--replay", f"{picture}.png"]
            trace = f"{tmp}/{name}-{arena}.npz"
            out, wall = run([fsmlang(), *argv, "--trace", trace])
            run([fsmlang(), "plot", trace, "-o", f"{picture}-metrics.png"])
            commands.append(" ".join(["fsmlang", *argv, "--trace", "run.npz"]))
            commands.append(f"fsmlang plot run.npz -o {picture}-metrics.png")
            s = json.loads(out)
            metrics = ", ".join(f"{k} {_figure(v)}" for k, v in s.get("metrics", {}).items())
            items = ", ".join(f"{k}: {v['delivered']} delivered" for k, v in s.get("items", {}).items())
            rows.append([f"`{name}`", arena, robots, seed, s["ticks"], metrics, items or None,
                         f"{s['wall_seconds']:.1f}"])
    headers = ["controller", "arena", "robots", "seed", "ticks", "metrics at the end", "items",
               "simulation (s)"]
    command, text = sweep("experiments/library.toml", "out/results-library")
    declared = text[text.index("#### Declared metrics"):] if "#### Declared metrics" in text else text
    body = (table(headers, rows) + "\n\nForaging over 5 trials per arena (`experiments/library.toml`; "
            "each trial its own seed):\n\n```sh\n" + command + "\n```\n\n" + declared)
    note = ("Each controller's page ([docs/library](library/README.md)) says what its metrics "
            "mean; the run stops by its own `stop` rule or at the tick cap. Ticks are 0.1 s.")
    return section(commands, body, note)


def _figure(v) -> str:
    return "–" if v is None else f"{v:.3f}" if isinstance(v, float) and not float(v).is_integer() else f"{v:g}"


SECTIONS = {"main": main_job, "arenas": arenas, "check": check, "bench": bench, "profile": profile, "cpu": cpu,
            "speedup": speedup,
            "table3": table3, "success100": success100, "allocation": allocation, "faults": faults,
            "library": library}


def _m(v) -> str | None:
    return None if v is None else f"{v:.3f}"


# --------------------------------------------------------------------------- the page


def markers(name: str) -> tuple[str, str]:
    return f"<!-- BEGIN RESULTS: {name} -->", f"<!-- END RESULTS: {name} -->"


def not_generated(name: str) -> str:
    return f"not generated yet: python benchmarks/results.py {name}\n"


def write_section(page: str, name: str, content: str) -> str:
    begin, end = markers(name)
    block = f"{begin}\n{content.rstrip()}\n{end}"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if pattern.search(page):
        return pattern.sub(lambda _: block, page)
    return page.rstrip() + f"\n\n## {TITLES[name]}\n\n{block}\n"


def page_skeleton() -> str:
    """The page with every section present, for a first run."""
    page = HEADER
    for name in SECTIONS:
        page = write_section(page, name, not_generated(name))
    return page


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sections", nargs="*", metavar="SECTION",
                    help=f"any of {', '.join(SECTIONS)} (default: {' '.join(QUICK)})")
    ap.add_argument("--stored", action="store_true",
                    help="sweep sections: report the trials stored so far, run none (--limit 0)")
    ap.add_argument("--base", metavar="REV", help="speedup: the commit to measure this checkout against")
    args = ap.parse_args(argv)
    global STORED, BASE
    STORED, BASE = args.stored, args.base
    chosen = args.sections or QUICK
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        ap.error(f"unknown section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    for name in chosen:
        measured = f"Measured {utc_now()} on {machine()}."  # before the run: its load average
        content = measured + "\n\n" + SECTIONS[name]()
        page = PAGE.read_text() if PAGE.exists() else page_skeleton()
        PAGE.write_text(write_section(page, name, content).rstrip() + "\n")
        print(f"wrote the `{name}` section of {PAGE.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
