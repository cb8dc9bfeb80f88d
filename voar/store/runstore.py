"""The run store: every run VOAR has made, as a Parquet dataset that DuckDB can query.

API
---
``RunStore(root)``
    A store at ``root`` (the job's ``store.path``).  Nothing is created until the first write;
    a root that does not exist reads as an empty store; a root that is a file is a `StoreError`.
``record(run, tables={})``
    Store a completed run: one ``runs`` row built from the ``run`` dict (keys below) and one file
    per detail table (``generations``, ``cameras``, ``waypoints``, ``coverage`` or any other
    lower-case name), each given as a ``pyarrow.Table`` or a dict of columns; a ``run_id``
    column is added.  Atomic: every file is written under a temporary name first, then renamed,
    the ``runs`` row last, so a run is visible only once all of it is on disk.  Recording a
    ``run_id`` again replaces that run's files (a re-run after a failure): afterwards the run's
    rows are exactly those the latest call wrote.
``record_failure(run, error)``
    Store a ``runs`` row with ``status = "failed"`` and the error text; other runs are untouched.
``runs() -> pa.Table``
    All ``runs`` rows, schemas unified (a metric missing from a run is null), sorted by
    ``started`` then ``run_id``.
``run(run_id) -> dict``
    One run's row; the JSON text columns (``versions``, ``timings``, ``files``) come back
    decoded, timestamps as aware UTC datetimes, and only the metrics that run recorded.
    `StoreError` naming close ids if the id is unknown.
``table(name, run_id=None) -> pa.Table``
    A detail table, for one run or for all of them (in ``runs()`` order), schemas unified.
``sql(query) -> pa.Table``
    DuckDB over the store: every table is a view of the same name
    (``read_parquet([...], union_by_name = true)``).  A failing query is a `StoreError` carrying
    DuckDB's message.
``update_files(run_id, files)``
    Replace a recorded run's ``files`` list, atomically (the mission files were rewritten).
``finished(run_id) -> bool``
    True when the run has been recorded with status ``"ok"`` (a failed run is there to be re-run).
``table_names()``, ``run_dir(run_id)``
    The tables present (the standard ones always), and ``<root>/<run_id>/``, where the caller
    writes the run's mission and plot files.

The ``run`` dict: ``run_id`` (required; letters, digits, ``.``, ``-``, ``_``), ``sweep_id``,
``status`` (``"ok"`` by default in ``record``), ``error``, ``job_name``, ``job_toml`` (the job
file's text), ``overrides`` (list of str, or JSON text of one), ``seed``, ``versions``, ``host``,
``started``, ``finished`` (aware datetimes or ISO 8601 text; naive means UTC; ``finished``
defaults to now), ``metrics`` (dict of name -> number, one float column each), ``timings`` and
``files`` (dicts or lists, stored as JSON text; ``files`` should hold paths relative to
``run_dir(run_id)``).  Unknown keys are a `ValueError`: the caller has a bug.

On disk
-------
::

    <root>/tables/runs/<run_id>.parquet          one row
    <root>/tables/<table>/<run_id>.parquet       that run's rows of <table>, with a run_id column
    <root>/<run_id>/                             the run's files (written by the caller)

One file per run per table, so a write never touches another run's data and two processes can
record different runs at once.  Readers take only ``*.parquet`` files whose run has a ``runs``
row, so a temporary file (``.<name>.*.tmp``) or a detail file left by a killed process is
never seen.  The ``runs`` column types are fixed (`RUNS_SCHEMA`, metrics ``float64``); detail
tables keep the caller's types, and differing types across runs are promoted when read.
"""

from __future__ import annotations

import contextlib
import difflib
import json
import numbers
import os
import re
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from voar.errors import StoreError
from voar.fileio import atomic_path

__all__ = ["RunStore", "RUNS_SCHEMA", "RUN_COLUMNS", "STANDARD_TABLES", "JSON_COLUMNS"]

TIMESTAMP = pa.timestamp("us", tz="UTC")

#: Fixed columns of the ``runs`` table, in order; metric columns follow them.
RUNS_SCHEMA = pa.schema(
    [
        ("run_id", pa.string()),
        ("sweep_id", pa.string()),
        ("status", pa.string()),
        ("error", pa.string()),
        ("job_name", pa.string()),
        ("seed", pa.int64()),
        ("started", TIMESTAMP),
        ("finished", TIMESTAMP),
        ("host", pa.string()),
        ("overrides", pa.list_(pa.string())),
        ("versions", pa.string()),
        ("timings", pa.string()),
        ("files", pa.string()),
        ("job_toml", pa.string()),
        # Why the search ended ("generations", "stall", "time budget", "greedy"); null for a
        # failed run or one recorded before the column existed.
        ("stopped", pa.string()),
    ]
)
RUN_COLUMNS = tuple(RUNS_SCHEMA.names)
JSON_COLUMNS = ("versions", "timings", "files")
STANDARD_TABLES = ("generations", "cameras", "waypoints", "coverage")
STATUSES = ("ok", "failed")

_RUN_KEYS = frozenset(RUN_COLUMNS) | {"metrics"}
_RUN_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_TABLE_NAME = re.compile(r"[a-z][a-z0-9_]*")
_TABLES_DIR = "tables"


class RunStore:
    """The Parquet run store at ``root``; see the module docstring for the API and the layout."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(
                f"The run store path '{self.root}' is a file, not a folder: set store.path to a folder (it is created if missing)."
            )
        tables = self.root / _TABLES_DIR
        if tables.exists() and not tables.is_dir():
            raise StoreError(
                f"'{tables}' is a file, so '{self.root}' is not a run store: move that file away or choose another store.path."
            )

    def __repr__(self) -> str:
        return f"RunStore({str(self.root)!r})"

    # ------------------------------------------------------------------ writing

    def record(self, run: dict, tables: dict | None = None) -> None:
        """Store a completed run and its detail tables, atomically (module docstring)."""
        row = dict(run)
        row.setdefault("status", "ok")
        run_id, runs_row = _runs_row(row)
        detail = {}
        for name, data in (tables or {}).items():
            detail[_check_table_name(name)] = _with_run_id(name, data, run_id)
        self._write(run_id, runs_row, detail)

    def record_failure(self, run: dict, error: str) -> None:
        """Store a failed run: a ``runs`` row with ``status = "failed"`` and ``error``."""
        row = dict(run)
        row["status"] = "failed"
        row["error"] = str(error)
        run_id, runs_row = _runs_row(row)
        self._write(run_id, runs_row, {})

    def update_files(self, run_id: str, files: list[str]) -> None:
        """Replace the ``files`` list of a recorded run (after ``voar export`` rewrote its missions)."""
        path = self._run_files().get(run_id)
        if path is None:
            raise self._unknown_run(run_id)
        table = self._read(path)
        column = table.schema.get_field_index("files")
        table = table.set_column(column, "files", pa.array([json.dumps(sorted(files))], pa.string()))
        try:
            with atomic_path(path) as staged:
                pq.write_table(table, staged)
        except OSError as exc:
            raise StoreError(
                f"Cannot update run '{run_id}' in the run store '{self.root}' ({exc.strerror or exc}): check that the folder is writable."
            ) from exc

    def add_table(self, run_id: str, name: str, data: pa.Table | Mapping[str, Any]) -> None:
        """Add (or replace) one detail table of a recorded run, e.g. ``simulate`` after the plan."""
        self._known(run_id)
        table = _with_run_id(_check_table_name(name), data, run_id)
        try:
            with atomic_path(self._file(name, run_id)) as staged:
                pq.write_table(table, staged)
        except OSError as exc:
            raise StoreError(
                f"Cannot write table '{name}' of run '{run_id}' to the run store '{self.root}' ({exc.strerror or exc}): check that the folder is writable and the disk has room."
            ) from exc

    def _write(self, run_id: str, runs_row: pa.Table, detail: dict[str, pa.Table]) -> None:
        runs_file = self._file("runs", run_id)
        try:
            # ExitStack unwinds last-in first-out: the detail files are renamed into place first
            # and the runs row, entered first, last.  On any error every temporary file is deleted
            # and nothing is renamed.
            with contextlib.ExitStack() as stack:
                staged_runs = stack.enter_context(atomic_path(runs_file))
                for name, table in detail.items():
                    pq.write_table(table, stack.enter_context(atomic_path(self._file(name, run_id))))
                pq.write_table(runs_row, staged_runs)
                self._retire(run_id, keep=set(detail))
        except OSError as exc:
            if isinstance(exc, StoreError):
                raise
            raise StoreError(
                f"Cannot write run '{run_id}' to the run store '{self.root}' ({exc.strerror or exc}): check that the folder is writable and the disk has room."
            ) from exc

    def _retire(self, run_id: str, keep: set[str]) -> None:
        """Hide an earlier record of ``run_id`` (its runs row first), and drop its stale tables."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._file("runs", run_id))
        for name in self._table_dirs():
            if name not in keep:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self._file(name, run_id))

    # ------------------------------------------------------------------ reading

    def runs(self) -> pa.Table:
        """Every ``runs`` row, schemas unified, sorted by ``started`` then ``run_id``."""
        files = self._run_files()
        if not files:
            return RUNS_SCHEMA.empty_table()
        table = _concat("runs", [self._read(path) for path in files.values()])
        return table.sort_by([("started", "ascending"), ("run_id", "ascending")])

    def run(self, run_id: str) -> dict:
        """One run's row as a dict (JSON columns decoded); `StoreError` if ``run_id`` is unknown."""
        path = self._run_files().get(run_id)
        if path is None:
            raise self._unknown_run(run_id)
        rows = self._read(path).to_pylist()
        if len(rows) != 1:
            raise StoreError(
                f"The run store file '{path}' holds {len(rows)} rows instead of one: delete it and record run '{run_id}' again."
            )
        row = rows[0]
        for key in JSON_COLUMNS:
            if row.get(key) is not None:
                try:
                    row[key] = json.loads(row[key])
                except json.JSONDecodeError as exc:
                    raise StoreError(f"Column '{key}' of run '{run_id}' in '{path}' is not valid JSON: record the run again.") from exc
        return row

    def finished(self, run_id: str) -> bool:
        """True when ``run_id`` has been recorded with status ``"ok"``."""
        path = self._run_files().get(run_id)
        if path is None:
            return False
        status = self._read(path, columns=["status"]).column("status").to_pylist()
        return status == ["ok"]

    def table(self, name: str, run_id: str | None = None) -> pa.Table:
        """Detail table ``name`` for one run or all runs (in ``runs()`` order), schemas unified."""
        names = self.table_names()
        if name == "runs":
            table = self.runs()
            return table if run_id is None else table.filter(pc.equal(table["run_id"], self._known(run_id)))
        if name not in names:
            raise StoreError(f"The run store has no table '{name}': choose one of {', '.join(names)}.")
        files = self._table_files(name)
        if run_id is not None:
            self._known(run_id)
            return self._read(files[run_id]) if run_id in files else self._empty(name)
        if not files:
            return self._empty(name)
        order = {rid: i for i, rid in enumerate(self.runs()["run_id"].to_pylist())}
        ordered = sorted(files, key=lambda rid: (order.get(rid, len(order)), rid))
        return _concat(name, [self._read(files[rid]) for rid in ordered])

    def table_names(self) -> list[str]:
        """``runs``, the standard detail tables, then any other table found on disk."""
        extra = sorted(set(self._table_dirs()) - set(STANDARD_TABLES) - {"runs"})
        return ["runs", *STANDARD_TABLES, *extra]

    def run_dir(self, run_id: str) -> Path:
        """``<root>/<run_id>/``: where the caller writes the run's mission and plot files."""
        return self.root / _check_run_id(run_id, ValueError)

    # ------------------------------------------------------------------ SQL

    def sql(self, query: str) -> pa.Table:
        """Run a DuckDB query in which every table of the store is a view of the same name."""
        try:
            import duckdb
        except ImportError as exc:
            raise StoreError("Querying the run store needs DuckDB, which is not installed: pip install duckdb.") from exc
        run_files = self._run_files()
        con = duckdb.connect(":memory:")
        try:
            for name in self.table_names():
                if name == "runs":
                    paths = list(run_files.values())
                else:
                    paths = list(self._table_files(name, run_files).values())
                if paths:
                    listed = ", ".join(_sql_text(str(p)) for p in paths)
                    con.execute(f'CREATE VIEW "{name}" AS SELECT * FROM read_parquet([{listed}], union_by_name = true)')
                else:
                    con.register(name, RUNS_SCHEMA.empty_table() if name == "runs" else self._empty(name))
            try:
                rel = con.sql(query)
                if rel is None:
                    return pa.table({})
                to_arrow = getattr(rel, "to_arrow_table", None) or rel.arrow
                return to_arrow()
            except duckdb.Error as exc:
                message = next((line.strip() for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
                raise StoreError(f"The SQL query failed: {message} (the store's tables are {', '.join(self.table_names())}).") from exc
        finally:
            con.close()

    # ------------------------------------------------------------------ files

    def _file(self, table: str, run_id: str) -> Path:
        return self.root / _TABLES_DIR / table / f"{run_id}.parquet"

    def _listdir(self, path: Path) -> list[os.DirEntry]:
        try:
            with os.scandir(path) as it:
                return list(it)
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise StoreError(
                f"Cannot read the run store folder '{path}' ({exc.strerror or exc}): check that it is a readable folder."
            ) from exc

    def _table_dirs(self) -> list[str]:
        return sorted(e.name for e in self._listdir(self.root / _TABLES_DIR) if e.is_dir() and _TABLE_NAME.fullmatch(e.name))

    def _parquet_files(self, table: str) -> dict[str, Path]:
        out = {}
        for entry in self._listdir(self.root / _TABLES_DIR / table):
            if entry.name.endswith(".parquet") and not entry.name.startswith(".") and entry.is_file():
                out[entry.name[: -len(".parquet")]] = Path(entry.path)
        return dict(sorted(out.items()))

    def _run_files(self) -> dict[str, Path]:
        return self._parquet_files("runs")

    def _table_files(self, name: str, run_files: dict | None = None) -> dict[str, Path]:
        """Files of table ``name`` whose run is visible (has a runs row)."""
        visible = self._run_files() if run_files is None else run_files
        return {rid: p for rid, p in self._parquet_files(name).items() if rid in visible}

    def _read(self, path: Path, columns: list[str] | None = None) -> pa.Table:
        try:
            return pq.read_table(path, columns=columns)
        except (pa.ArrowException, OSError) as exc:
            raise StoreError(
                f"The run store file '{path}' is unreadable or corrupt ({_first_line(exc)}): delete it and record that run again."
            ) from exc

    def _empty(self, name: str) -> pa.Table:
        """An empty table with the unified schema of ``name`` across runs (or just ``run_id``)."""
        schemas = []
        for path in self._table_files(name).values():
            try:
                schemas.append(pq.read_schema(path))
            except (pa.ArrowException, OSError) as exc:
                raise StoreError(
                    f"The run store file '{path}' is unreadable or corrupt ({_first_line(exc)}): delete it and record that run again."
                ) from exc
        if not schemas:
            return pa.schema([("run_id", pa.string())]).empty_table()
        try:
            return pa.unify_schemas(schemas, promote_options="permissive").empty_table()
        except (pa.ArrowException, TypeError, ValueError) as exc:
            raise StoreError(
                f"Table '{name}' has columns whose types differ between runs and cannot be merged ({_first_line(exc)}): re-record the odd runs with matching types."
            ) from exc

    def _known(self, run_id: str) -> str:
        if run_id not in self._run_files():
            raise self._unknown_run(run_id)
        return run_id

    def _unknown_run(self, run_id: str) -> StoreError:
        ids = list(self._run_files())
        if not ids:
            return StoreError(f"No run '{run_id}' in the run store '{self.root}', which holds no runs yet: check store.path.")
        near = [i for i in ids if run_id and (i.startswith(run_id) or run_id in i)]
        near += [i for i in difflib.get_close_matches(run_id, ids, n=3, cutoff=0.6) if i not in near]
        near = near[:3]
        if near:
            hint = "did you mean " + " or ".join(f"'{i}'" for i in near) + "?"
        else:
            hint = f"it holds {len(ids)} other run{'s' if len(ids) != 1 else ''}."
        return StoreError(f"No run '{run_id}' in the run store '{self.root}': {hint}")


# ---------------------------------------------------------------------- helpers


def _runs_row(run: dict) -> tuple[str, pa.Table]:
    """Validate a run dict and turn it into a one-row table: fixed columns, then metrics."""
    unknown = sorted(set(run) - _RUN_KEYS)
    if unknown:
        raise ValueError(f"Unknown run field(s) {', '.join(map(repr, unknown))}: the runs table takes {', '.join(sorted(_RUN_KEYS))}.")
    if "run_id" not in run:
        raise ValueError("A run needs a 'run_id'.")
    run_id = _check_run_id(run["run_id"], ValueError)
    status = run.get("status")
    if status not in STATUSES:
        raise ValueError(f"Run status {status!r} is not one of {STATUSES}.")
    values = {
        "run_id": run_id,
        "sweep_id": _opt_str(run.get("sweep_id")),
        "status": status,
        "error": _opt_str(run.get("error")),
        "job_name": _opt_str(run.get("job_name")),
        "seed": None if run.get("seed") is None else int(run["seed"]),
        "started": _timestamp("started", run.get("started")),
        "finished": _timestamp("finished", run.get("finished", datetime.now(UTC))),
        "host": _opt_str(run.get("host")),
        "overrides": _overrides(run.get("overrides")),
        "versions": _json_text("versions", run.get("versions")),
        "timings": _json_text("timings", run.get("timings")),
        "files": _json_text("files", run.get("files")),
        "job_toml": _opt_str(run.get("job_toml")),
        "stopped": _opt_str(run.get("stopped")),
    }
    columns = {name: pa.array([values[name]], type=RUNS_SCHEMA.field(name).type) for name in RUN_COLUMNS}
    metrics = run.get("metrics") or {}
    if not isinstance(metrics, dict):
        raise TypeError(f"Run metrics must be a dict of name -> number, not {type(metrics).__name__}.")
    for name, value in metrics.items():
        name = str(name)
        if name in RUN_COLUMNS:
            raise ValueError(f"Metric {name!r} has the name of a fixed runs column: rename it.")
        columns[name] = pa.array([_metric(name, value)], type=pa.float64())
    return run_id, pa.table(columns)


def _with_run_id(name: str, data: pa.Table | Mapping[str, Any], run_id: str) -> pa.Table:
    """``data`` as an Arrow table with a leading string ``run_id`` column."""
    try:
        table = data if isinstance(data, pa.Table) else pa.table(data)
    except (pa.ArrowException, TypeError, ValueError) as exc:
        raise ValueError(f"Table '{name}' of run '{run_id}' cannot be converted to Arrow: {exc}") from exc
    if "run_id" in table.column_names:
        given = set(table.column("run_id").to_pylist())
        if given - {run_id}:
            raise ValueError(
                f"Table '{name}' has a run_id column with {sorted(map(str, given - {run_id}))[:3]} for run '{run_id}': drop the column; the store adds it."
            )
        table = table.drop_columns(["run_id"])
    return table.add_column(0, pa.field("run_id", pa.string(), nullable=False), pa.array([run_id] * table.num_rows, pa.string()))


def _check_run_id(run_id: object, error: type[Exception] = StoreError) -> str:
    if not isinstance(run_id, str) or not _RUN_ID.fullmatch(run_id) or run_id == _TABLES_DIR:
        raise error(
            f"Run id {run_id!r} is not usable as a file name: use letters, digits, '.', '-' and '_', starting with a letter or digit (and not '{_TABLES_DIR}')."
        )
    return run_id


def _check_table_name(name: object) -> str:
    if not isinstance(name, str) or not _TABLE_NAME.fullmatch(name) or name == "runs":
        raise ValueError(
            f"Table name {name!r} is not allowed: use lower-case letters, digits and '_' (e.g. {', '.join(STANDARD_TABLES)}); 'runs' is built from the run dict."
        )
    return name


def _opt_str(value: object) -> str | None:
    return None if value is None else str(value)


def _timestamp(key: str, value: object) -> datetime | None:
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value)
        except ValueError as exc:
            raise ValueError(f"Run field '{key}' = {value!r} is not an ISO 8601 time.") from exc
    if not isinstance(value, datetime):
        raise TypeError(f"Run field '{key}' must be a datetime or ISO 8601 text, not {type(value).__name__}.")
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC)


def _overrides(value: object) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError as exc:
            raise ValueError(f"Run field 'overrides' is text but not JSON: {value!r}.") from exc
    if not isinstance(value, (list, tuple)):
        raise TypeError(f"Run field 'overrides' must be a list of str, not {type(value).__name__}.")
    return [str(v) for v in value]


def _json_text(key: str, value: object) -> str | None:
    if value is None:
        return None
    if isinstance(value, str):
        try:
            json.loads(value)
        except json.JSONDecodeError as exc:
            raise ValueError(f"Run field '{key}' is text but not JSON: {value[:80]!r}.") from exc
        return value
    return json.dumps(value, sort_keys=True, default=_json_default)


def _json_default(value: object) -> str | int | float:
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, datetime):
        return value.isoformat()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _metric(name: str, value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, numbers.Real):
        return float(value)
    raise TypeError(f"Metric {name!r} = {value!r} is not a number: the runs table holds numeric metrics only.")


def _concat(name: str, tables: list[pa.Table]) -> pa.Table:
    """Stack per-run tables: missing columns become null, numeric types widen."""
    try:
        return pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowException, TypeError, ValueError) as exc:
        raise StoreError(
            f"Table '{name}' has columns whose types differ between runs and cannot be merged ({_first_line(exc)}): re-record the odd runs with matching types."
        ) from exc


def _sql_text(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
