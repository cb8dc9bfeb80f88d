"""Analytics over the run store for the notebooks: DuckDB over its Parquet tables, plus settings.

``RunStore.sql`` already makes every table of the store a DuckDB view.  What a sweep varies,
though, is in each run's job text and overrides, not in columns; ``settings`` turns them into a
table (one row per run, one column per setting: ``network_photos``, ``optimizer_islands``,
``optimizer_seed`` ...), and ``connect`` gives a DuckDB connection where it sits beside the
store's own tables, so a notebook can join them in SQL::

    con = connect(store_path())
    con.sql("select s.network_photos, avg(r.functional_coverage) from runs r "
            "join settings s using (run_id) where r.status = 'ok' group by 1 order by 1")

The store's location comes from ``VOAR_STORE`` (default ``../runs``, the store of a checkout
seen from ``notebooks/``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa

from voar.config import job_from_text
from voar.errors import ConfigError

if TYPE_CHECKING:
    import duckdb

    from voar.store import RunStore

DEFAULT_STORE = "../runs"


def store_path(default: str = DEFAULT_STORE) -> Path:
    """The run store the notebooks read: ``$VOAR_STORE``, else ``default``."""
    return Path(os.environ.get("VOAR_STORE") or default)


def settings(store: RunStore | str | os.PathLike) -> pa.Table:
    """Every run's effective job settings, one column per ``section.key`` (as ``section_key``).

    The job text and overrides of each ``runs`` row are read back as the pipeline read them, so
    a default that no file or override named still has its value.  Scalar settings only (lists
    such as ``route.home`` are left out); a run whose job no longer validates (written by
    another VOAR version) gets the values its overrides name and nulls elsewhere.
    """
    from voar.store import RunStore

    store = store if isinstance(store, RunStore) else RunStore(store)
    rows = []
    for run in store.runs().select(["run_id", "job_toml", "overrides"]).to_pylist():
        rows.append({"run_id": run["run_id"], **_run_settings(run["job_toml"] or "", run["overrides"] or [])})
    columns = list(dict.fromkeys(k for row in rows for k in row))
    if not rows:
        return pa.table({"run_id": pa.array([], pa.string())})
    return pa.table({c: _column([row.get(c) for row in rows]) for c in columns})


def _run_settings(job_toml: str, overrides: list[str]) -> dict:
    try:
        spec = job_from_text(job_toml, overrides=overrides).spec
    except ConfigError:
        return {
            item.split("=", 1)[0].strip().replace(".", "_"): item.split("=", 1)[1].strip().strip('"') for item in overrides if "=" in item
        }
    out = {}
    for section, values in spec.model_dump().items():
        if not isinstance(values, dict):
            continue
        for key, value in values.items():
            if isinstance(value, (bool, int, float, str)) or value is None:
                out[f"{section}_{key}"] = value
    return out


def _column(values: list) -> pa.Array:
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} and float in kinds:
        values = [None if v is None else float(v) for v in values]
    elif len(kinds) > 1:
        values = [None if v is None else str(v) for v in values]
    return pa.array(values)


def connect(store: RunStore | str | os.PathLike, tables: Iterable[str] = ("runs", "generations")) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB connection holding ``tables`` of the store and its ``settings``.

    The tables are read once (``RunStore.table``) into Arrow, so queries do not reread Parquet.
    """
    import duckdb

    from voar.store import RunStore

    store = store if isinstance(store, RunStore) else RunStore(store)
    con = duckdb.connect(":memory:")
    for name in tables:
        con.register(name, store.table(name))
    con.register("settings", settings(store))
    return con


def query(con: duckdb.DuckDBPyConnection, sql: str, params: object = None) -> pa.Table:
    """A query's result as an Arrow table (whichever of DuckDB's Arrow methods this version has)."""
    rel = con.sql(sql, params=params)
    fetch = getattr(rel, "to_arrow_table", None) or rel.arrow
    table = fetch()
    return table.read_all() if isinstance(table, pa.RecordBatchReader) else table


def columns(table: pa.Table) -> dict[str, list]:
    """A table as plain lists by column, for plotting."""
    return table.to_pydict()


class Shown:
    """A table that a notebook displays as HTML (and a terminal as text), without pandas."""

    def __init__(self, table: pa.Table, digits: int = 4) -> None:
        self.table, self.digits = table, digits

    def _cell(self, value: object) -> str:
        if value is None:
            return ""
        if isinstance(value, float):
            return f"{value:.{self.digits}g}"
        return str(value)

    def _rows(self) -> list[list[str]]:
        return [[self._cell(v) for v in row.values()] for row in self.table.to_pylist()]

    def _repr_html_(self) -> str:
        from html import escape

        head = "".join(f"<th>{escape(c)}</th>" for c in self.table.column_names)
        body = "".join("<tr>" + "".join(f"<td>{escape(v)}</td>" for v in row) + "</tr>" for row in self._rows())
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

    def __repr__(self) -> str:
        rows = [self.table.column_names, *self._rows()]
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))] if rows[0] else []
        return "\n".join("  ".join(v.rjust(w) for v, w in zip(r, widths)) for r in rows)


def show(table: pa.Table, digits: int = 4) -> Shown:
    """Display an Arrow table in a notebook (numbers to ``digits`` significant digits)."""
    return Shown(table, digits)
