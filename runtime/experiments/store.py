"""The sweep's store: one SQLite database of finished trials, and their CSV export.

**Storage.** ``<out>/trials.sqlite`` holds one row per finished trial, written and committed
the moment the trial ends (WAL journal), keyed by a digest of everything that decides its
outcome (behaviour path and the sha256 of its sources including fragments, arena file sha256,
robots, trial index, seed, max_ticks, hold_ticks, params, failures, world). Each run of the
command adds a ``sweeps`` row with the resolved spec (JSON), the fsmlang version and every
behaviour source's sha256; trial rows point to it. ``--resume`` skips trials whose key is
already stored, so a killed sweep continues where it stopped; a spec or controller changed since
gives new keys, and the old rows stay in the database but leave the exports. Without
``--resume`` a database that already holds trials is an error (nothing is overwritten).

Declared metrics (a spec's ``[metrics]``) go into ``metrics_json`` (each metric's value at the
trial's last tick) and become columns of ``trials.csv`` after the fixed ones. A trial in an
arena without a goal has no path: ``formed`` 0, the path columns and ``astar_m`` /
``geodesic_m`` NULL. Databases from before ``path_intact``, ``metrics_json``,
``first_fired_json`` or the nullable reference paths are brought up to date when opened (their
trials keep their keys).
"""

from __future__ import annotations

import csv
import functools
import json
import sqlite3
import time
from pathlib import Path

from runtime.experiments.plan import CSV_COLUMNS, Plan, TrialSpec, _canonical
from runtime.experiments.spec import ExperimentError

DB_NAME, CSV_NAME, TABLE_NAME = "trials.sqlite", "trials.csv", "table.md"


SCHEMA = """
CREATE TABLE IF NOT EXISTS sweeps (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started TEXT NOT NULL,
    version TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    behaviors_json TEXT NOT NULL,
    executor TEXT
);
CREATE TABLE IF NOT EXISTS arenas (
    sha256 TEXT PRIMARY KEY,
    arena TEXT NOT NULL,
    name TEXT NOT NULL,
    file TEXT NOT NULL,
    astar_m REAL NOT NULL,
    geodesic_m REAL NOT NULL,
    astar_points TEXT NOT NULL,
    geodesic_points TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    key TEXT PRIMARY KEY,
    sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
    behavior TEXT NOT NULL,
    behavior_name TEXT NOT NULL,
    behavior_sha256 TEXT NOT NULL,
    arena TEXT NOT NULL,
    arena_name TEXT NOT NULL,
    arena_sha256 TEXT NOT NULL,
    robots INTEGER NOT NULL,
    trial INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    max_ticks INTEGER NOT NULL,
    params_json TEXT NOT NULL,
    failures_json TEXT,
    ticks INTEGER NOT NULL,
    formed INTEGER NOT NULL,
    formation_tick INTEGER,
    path_length_m REAL,
    path_intact INTEGER,
    path_json TEXT NOT NULL,
    active_robot_seconds REAL NOT NULL,
    engaged_robots INTEGER NOT NULL,
    state_counts_json TEXT NOT NULL,
    transition_counts_json TEXT NOT NULL,
    astar_m REAL,
    geodesic_m REAL,
    wall_seconds REAL NOT NULL,
    version TEXT NOT NULL,
    finished TEXT NOT NULL,
    metrics_json TEXT,
    first_fired_json TEXT
);
"""


SWEEP_COLUMNS = ["id", "started", "version", "spec_json", "behaviors_json", "executor"]
ARENA_COLUMNS = ["sha256", "arena", "name", "file", "astar_m", "geodesic_m", "astar_points",
                 "geodesic_points"]
TRIAL_COLUMNS = ["key", "sweep_id", "behavior", "behavior_name", "behavior_sha256", "arena",
                 "arena_name", "arena_sha256", "robots", "trial", "seed", "max_ticks", "params_json",
                 "failures_json", "ticks", "formed", "formation_tick", "path_length_m", "path_intact",
                 "path_json",
                 "active_robot_seconds", "engaged_robots", "state_counts_json",
                 "transition_counts_json", "astar_m", "geodesic_m", "wall_seconds", "version",
                 "finished", "metrics_json", "first_fired_json"]


def connect(path: Path) -> sqlite3.Connection:
    """The store at ``path`` (made if new), its tables checked: a file that is not a trials
    database, or is damaged, is an ExperimentError, not a crash half-way through a sweep."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(str(path), timeout=30)
    except OSError as err:
        raise ExperimentError(f"{path}: cannot open: {err.strerror or err}") from None
    try:
        conn.row_factory = sqlite3.Row
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        if conn.execute("PRAGMA quick_check").fetchone()[0] != "ok":
            raise sqlite3.DatabaseError("damaged (PRAGMA quick_check)")
        conn.executescript(SCHEMA)
        have = {r[1] for r in conn.execute("PRAGMA table_info(trials)")}
        if "path_intact" not in have:  # a database from before the column: its trials say NULL
            conn.execute("ALTER TABLE trials ADD COLUMN path_intact INTEGER")
            have.add("path_intact")
        if "metrics_json" not in have:  # from before declared metrics: its trials declared none
            conn.execute("ALTER TABLE trials ADD COLUMN metrics_json TEXT")
            have.add("metrics_json")
        if "first_fired_json" not in have:  # from before the summary had it: NULL, not known
            conn.execute("ALTER TABLE trials ADD COLUMN first_fired_json TEXT")
            have.add("first_fired_json")
        _nullable_reference_paths(conn)
        for table, columns in (("trials", TRIAL_COLUMNS), ("sweeps", SWEEP_COLUMNS),
                               ("arenas", ARENA_COLUMNS)):
            found = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
            if not set(columns) <= found:
                raise sqlite3.DatabaseError(f"its `{table}` table lacks "
                                            f"{', '.join(sorted(set(columns) - found))}")
        conn.commit()
    except sqlite3.DatabaseError as err:
        conn.close()
        raise ExperimentError(f"{path}: not a usable trials database ({err}); move it away or "
                              "choose another --out") from None
    return conn


def _nullable_reference_paths(conn: sqlite3.Connection) -> None:
    """A database from before goal-less arenas has ``astar_m`` / ``geodesic_m`` NOT NULL in
    ``trials``: SQLite cannot drop a constraint, so the table is rebuilt as SCHEMA has it, every
    row copied as it was, in one transaction."""
    info = {r[1]: r[3] for r in conn.execute("PRAGMA table_info(trials)")}
    if not (info.get("astar_m") or info.get("geodesic_m")):
        return
    create = SCHEMA[SCHEMA.index("CREATE TABLE IF NOT EXISTS trials"):].split(";")[0]
    create = create.replace("CREATE TABLE IF NOT EXISTS trials", "CREATE TABLE trials_migrated", 1)
    columns = ", ".join(c for c in TRIAL_COLUMNS if c in info)
    conn.commit()
    conn.executescript("BEGIN;\n" + create + ";\n"
                       f"INSERT INTO trials_migrated ({columns}) SELECT {columns} FROM trials;\n"
                       "DROP TABLE trials;\nALTER TABLE trials_migrated RENAME TO trials;\nCOMMIT;")


def _reads(fn):
    """A reader of the store whose rows are damaged raises ExperimentError, not what the damage
    made of the row (a JSON, type or key error)."""

    @functools.wraps(fn)
    def read(conn, *args):
        try:
            return fn(conn, *args)
        except (sqlite3.DatabaseError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
            raise ExperimentError(f"the trials database has damaged rows ({type(err).__name__}: "
                                  f"{err}); move it away or choose another --out") from None

    return read


@_reads
def arena_cache(conn: sqlite3.Connection) -> dict:
    out = {}
    for r in conn.execute("SELECT * FROM arenas"):
        out[r["sha256"]] = {"astar_m": r["astar_m"], "geodesic_m": r["geodesic_m"],
                            "astar_points": json.loads(r["astar_points"]),
                            "geodesic_points": json.loads(r["geodesic_points"])}
    return out


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def store_trial(conn, sweep_id: int, plan: Plan, t: TrialSpec, summary: dict) -> None:
    b, a = plan.behavior(t.behavior), plan.arena(t.arena)
    row = {
        "key": t.key, "sweep_id": sweep_id, "behavior": b.id, "behavior_name": summary["behavior"],
        "behavior_sha256": b.sha256, "arena": a.id, "arena_name": summary["arena"],
        "arena_sha256": a.sha256, "robots": t.robots, "trial": t.trial, "seed": t.seed,
        "max_ticks": plan.spec.max_ticks, "params_json": _canonical(b.params),
        "failures_json": _canonical(plan.failures) if plan.failures else None,
        "ticks": summary["ticks"], "formed": int(bool(summary.get("formed"))),
        "formation_tick": summary.get("formation_tick"), "path_length_m": summary.get("path_length_m"),
        "path_intact": None if summary.get("path_intact") is None else int(bool(summary["path_intact"])),
        "path_json": json.dumps(summary.get("path", [])),
        "active_robot_seconds": summary["active_robot_seconds"],
        "engaged_robots": summary["engaged_robots"],
        "state_counts_json": json.dumps(summary["state_counts"]),
        "transition_counts_json": json.dumps(summary["transition_counts"]),
        "astar_m": a.astar_m, "geodesic_m": a.geodesic_m,
        "wall_seconds": summary["wall_seconds"], "version": summary["version"], "finished": _now(),
        "metrics_json": json.dumps(summary["metrics"]) if "metrics" in summary else None,
        "first_fired_json": json.dumps(summary["first_fired"]) if "first_fired" in summary else None,
    }
    conn.execute(f"INSERT OR IGNORE INTO trials ({', '.join(TRIAL_COLUMNS)}) VALUES "
                 f"({', '.join('?' * len(TRIAL_COLUMNS))})", [row[c] for c in TRIAL_COLUMNS])
    conn.commit()


@_reads
def stored_keys(conn) -> set[str]:
    return {r[0] for r in conn.execute("SELECT key FROM trials")}


@_reads
def load_rows(conn, plan: Plan) -> list[dict]:
    """This plan's stored trials, in spec order, as dicts (JSON columns decoded, plus
    ``path_ratio`` = path length / geodesic)."""
    order = {t.key: t.order for t in plan.trials}
    rows = []
    for r in conn.execute("SELECT * FROM trials"):
        if r["key"] not in order:
            continue
        d = dict(r)
        d["formed"] = bool(d["formed"])
        d["path_intact"] = None if d["path_intact"] is None else bool(d["path_intact"])
        for col in ("params_json", "failures_json", "path_json", "state_counts_json",
                    "transition_counts_json", "metrics_json", "first_fired_json"):
            d[col[:-5]] = json.loads(d.pop(col)) if d[col] is not None else None
        d["path_ratio"] = (round(d["path_length_m"] / d["geodesic_m"], 6)
                           if d["path_length_m"] is not None and d["geodesic_m"] else None)
        d["_order"] = order[d["key"]]
        rows.append(d)
    rows.sort(key=lambda d: d["_order"])
    for d in rows:
        del d["_order"]
    return rows




def export_csv(rows: list[dict], path: Path, metrics: list[str] | tuple = ()) -> None:
    """``trials.csv``: ``CSV_COLUMNS``, then one column per declared metric (its value at the
    trial's last tick; empty where undefined)."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*CSV_COLUMNS, *metrics])
        for r in rows:
            out = []
            values = dict(r)
            for name in metrics:
                values[name] = (r.get("metrics") or {}).get(name)
            for c in (*CSV_COLUMNS, *metrics):
                v = values[c]
                if isinstance(v, dict | list):
                    v = _canonical(v)
                elif isinstance(v, bool):
                    v = int(v)
                out.append("" if v is None else v)
            w.writerow(out)


def _record(conn, plan: Plan, executor: str) -> int:
    import fsmlang

    behaviors = {b.id: {"name": b.name, "sha256": b.sha256, "sources": b.sources, "params": b.params}
                 for b in plan.behaviors}
    cur = conn.execute("INSERT INTO sweeps (started, version, spec_json, behaviors_json, executor) "
                       "VALUES (?,?,?,?,?)", (_now(), fsmlang.__version__, json.dumps(plan.resolved()),
                                              json.dumps(behaviors), executor))
    for a in plan.arenas:
        if a.astar_m is None:  # no goal: no reference paths to keep
            continue
        conn.execute("INSERT OR IGNORE INTO arenas VALUES (?,?,?,?,?,?,?,?)",
                     (a.sha256, a.id, a.name, a.file, a.astar_m, a.geodesic_m,
                      json.dumps(a.astar_points), json.dumps(a.geodesic_points)))
    conn.commit()
    return int(cur.lastrowid)
