"""The results store: one SQLite file in the output folder, one row per finished run.

Every finished run is committed at once (one transaction per run) in WAL mode, so a killed
campaign loses at most the runs that were still in flight, and several processes may read
and write the same file (SQLite serialises writers; ``busy_timeout`` makes them wait instead
of failing; https://www.sqlite.org/wal.html). Rows are keyed by the run's hash
(``spec.run_key``) and written with ``INSERT OR IGNORE``: a run is stored once.
"""
from __future__ import annotations

import json
import math
import os
import sqlite3
import time
from pathlib import Path

from .spec import RunSpec

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    test TEXT NOT NULL,
    spec TEXT NOT NULL,
    result TEXT NOT NULL,
    status TEXT NOT NULL,          -- 'ok' or 'failed'
    error TEXT,
    wall_s REAL,
    finished_at REAL,
    pid INTEGER,
    session TEXT
);
"""


def _dumps(obj) -> str:
    def fix(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if hasattr(v, "item") and not isinstance(v, (str, bytes)) and getattr(v, "ndim", 0) == 0:
            return fix(v.item())
        if hasattr(v, "tolist"):
            return v.tolist()
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [fix(x) for x in v]
        return v
    return json.dumps(fix(obj))


class ResultStore:
    """SQLite store of finished runs. Open one per process (connections are not shared)."""

    def __init__(self, path: str | os.PathLike, session: str = ""):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.session = session
        self._con = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        self._con.execute("PRAGMA journal_mode=WAL")
        self._con.execute("PRAGMA synchronous=NORMAL")   # durable across process kills in WAL
        self._con.execute("PRAGMA busy_timeout=60000")
        self._con.executescript(_SCHEMA)

    def close(self) -> None:
        self._con.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def put(self, key: str, spec: RunSpec, result: dict | None, *, status: str = "ok",
            error: str | None = None, wall_s: float = math.nan) -> bool:
        """Store one finished run (committed before returning). False if it was already there."""
        cur = self._con.execute(
            "INSERT OR IGNORE INTO runs (key, test, spec, result, status, error, wall_s,"
            " finished_at, pid, session) VALUES (?,?,?,?,?,?,?,?,?,?)",
            (key, spec.test, _dumps(spec.to_dict()), _dumps(result or {}), status, error,
             None if not math.isfinite(wall_s) else float(wall_s), time.time(), os.getpid(),
             self.session))
        return cur.rowcount == 1

    def delete(self, keys) -> None:
        """Forget runs (to run them again, e.g. failed ones)."""
        self._con.executemany("DELETE FROM runs WHERE key=?", [(k,) for k in keys])

    def get(self, key: str) -> dict | None:
        row = self._con.execute("SELECT result, status, error FROM runs WHERE key=?",
                                (key,)).fetchone()
        if row is None:
            return None
        return _decode(row)

    def get_many(self, keys) -> dict[str, dict]:
        keys = list(dict.fromkeys(keys))
        out: dict[str, dict] = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            q = "SELECT key, result, status, error FROM runs WHERE key IN (%s)" % ",".join(
                "?" * len(chunk))
            for k, *row in self._con.execute(q, chunk):
                out[k] = _decode(row)
        return out

    def count(self, status: str | None = None) -> int:
        if status is None:
            return self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        return self._con.execute("SELECT COUNT(*) FROM runs WHERE status=?",
                                 (status,)).fetchone()[0]

    def mean_wall_s(self) -> dict[str, float]:
        """Mean wall time of the finished runs of each test ({test: seconds}; the runner
        orders its queue by it)."""
        return {t: float(w) for t, w in self._con.execute(
            "SELECT test, AVG(wall_s) FROM runs WHERE status='ok' AND wall_s IS NOT NULL"
            " GROUP BY test")}

    def keys(self) -> set[str]:
        return {k for (k,) in self._con.execute("SELECT key FROM runs")}

    def table(self):
        """All runs as a DataFrame (spec fields and result values flattened), ordered by test
        and run key (not by the time they finished, which depends on the machine)."""
        import pandas as pd
        rows = []
        for key, spec, result, status, error, wall_s, fin, session in self._con.execute(
                "SELECT key, spec, result, status, error, wall_s, finished_at, session"
                " FROM runs ORDER BY test, key"):     # not by time: the same table everywhere
            s = json.loads(spec)
            row = {"key": key, "test": s["test"], "seed": s["seed"], "status": status,
                   "error": error, "wall_s": wall_s, "finished_at": fin, "session": session}
            row.update({f"cond.{k}": v for k, v in s["conditions"].items()})
            row.update({f"param.{k}": v for k, v in s["params"].items()})
            row.update({k: v for k, v in json.loads(result).items()
                        if not isinstance(v, (list, dict))})
            rows.append(row)
        return pd.DataFrame(rows)


def _decode(row) -> dict:
    result, status, error = row
    d = {k: (math.nan if v is None else v) for k, v in json.loads(result).items()}
    d["_status"] = status
    if error:
        d["_error"] = error
    return d
