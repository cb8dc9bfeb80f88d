"""Parameter sweeps: one base job, some settings to vary, every run a row of the run store.

A sweep file is TOML with two sections::

    [sweep]
    name = "photos"               # the sweep id (default: the file's name without .toml)
    job = "demo-mill.toml"        # the base job, relative to this file
    mode = "grid"                 # "grid": every combination; "list": the i-th values together
    concurrency = 2               # runs at once (default: the cluster's CPUs / cpus_per_run)
    cpus_per_run = 1              # CPUs each run's Ray task reserves
    set = ["site.cell_m=3"]       # overrides applied to every run, as `voar plan --set`

    [vary]
    network.photos = [40, 60, 80, 100]
    optimizer.seed = [1, 2, 3, 4, 5]
    optimizer.crossover = ["exchange", "blend"]

Expanding a sweep is a pure function of its inputs, so the submitter and the cluster get the
same runs.  A run's id is the sweep id plus a digest of the run's effective job (every setting
after the overrides, except where it is stored and which backend runs it): a re-run of the
sweep finds the runs it already finished in the store and skips them, redoes the failed ones,
and resumes one that was interrupted from its checkpoint (``run_job`` with a fixed run id).
Each run's row carries the sweep id, and its overrides hold the varied values.

Runs are Ray tasks (``run_one`` made remote once), at most ``concurrency`` at a time (a
``ray.wait`` window); inside a task the optimiser uses the in-process backend unless the sweep
sets ``optimizer.backend``, so a task is one CPU's work.  ``run_sweep(..., on_ray=False)`` runs
the same runs one after another in this process.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import os
import re
import shutil
import time
import tomllib
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from voar.config import job_from_text
from voar.errors import ConfigError, SweepError, VoarError
from voar.outputs import run_row

if TYPE_CHECKING:
    from voar.store import RunStore

SWEEP_KEYS = ("name", "job", "mode", "concurrency", "cpus_per_run", "set", "description")
MODES = ("grid", "list")
MAX_RUNS = 10_000
#: The backend inside each run unless the sweep sets one: the task is then one CPU's work.
DEFAULT_BACKEND = 'optimizer.backend="inprocess"'
#: Settings that do not change what a run computes, left out of its id.
_NOT_IDENTITY: dict[str, Any] = {"name": True, "description": True, "store": True, "optimizer": {"backend"}}
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: Metrics shown per run and returned by a task (the full row is in the store).
REPORTED = (
    "functional_coverage",
    "coverage",
    "score",
    "route_flight_time_s",
    "route_sorties",
    "grid_functional_coverage",
    "grid_route_flight_time_s",
)


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its id, the varied values, and every override it is planned with."""

    run_id: str
    values: tuple[tuple[str, Any], ...]
    overrides: tuple[str, ...]

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={_toml_value(v)}" for k, v in self.values) or "(base job)"


@dataclass(frozen=True)
class Sweep:
    """An expanded sweep: plain data, the same wherever it is expanded.

    ``source`` holds the inputs it was expanded from (texts, names, base directory, extra
    overrides) so the cluster can expand it again: the job queue ships ``source``, never runs.
    """

    sweep_id: str
    job_text: str
    job_name: str
    base_dir: str
    fixed: tuple[str, ...]
    keys: tuple[str, ...]
    mode: str
    concurrency: int | None
    cpus_per_run: float
    store_path: str
    runs: tuple[SweepRun, ...]
    source: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------ parsing


def load_sweep(path: str | Path, overrides: tuple[str, ...] | list[str] = (), cwd: Path | None = None) -> Sweep:
    """Read a sweep file and its base job, and expand it; relative store paths resolve in ``cwd``.

    ``overrides`` (``voar sweep --set``) apply to every run after the file's own ``set``.
    """
    path = Path(path)
    text = _read(path, "Sweep file", "give the path of a sweep TOML file (see jobs/sweep-photos.toml)")
    raw = _parse(text, path)
    job_ref = raw.get("sweep", {}).get("job")
    if not isinstance(job_ref, str) or not job_ref:
        raise SweepError(
            f"Sweep file '{path}' names no base job: add job = \"FILE.toml\" (relative to the sweep file) to its [sweep] section."
        )
    job_path = (path.resolve().parent / Path(job_ref).expanduser()).resolve()
    job_text = _read(job_path, f"Base job '{job_ref}' of sweep '{path}'", "check [sweep] job, which is relative to the sweep file")
    sweep = sweep_from_text(text, path.name, job_text, job_path.name, str(job_path.parent), overrides)
    # The store path, like `voar plan`'s, is relative to where the command runs; the runs may
    # run elsewhere (another working directory, another node), so it travels absolute.
    root = Path(sweep.store_path).expanduser()
    if not root.is_absolute():
        absolute = (Path(cwd or Path.cwd()) / root).resolve()
        sweep = sweep_from_text(
            text, path.name, job_text, job_path.name, str(job_path.parent), (*overrides, f"store.path={json.dumps(str(absolute))}")
        )
    return sweep


def sweep_from_text(text: str, name: str, job_text: str, job_name: str, base_dir: str, overrides: Sequence[str] = ()) -> Sweep:
    """Expand a sweep from its file's text and its base job's text (module docstring).

    ``name`` is the sweep file's name (messages, default sweep id), ``job_name`` the base job's;
    ``base_dir`` anchors the base job's relative paths (relative = to the working directory).
    """
    where = Path(name)
    raw = _parse(text, where)
    spec = _sweep_section(raw, where)
    vary = _vary_section(raw, where)
    sweep_id = spec.get("name", where.stem)
    if not isinstance(sweep_id, str) or not _ID.fullmatch(sweep_id) or len(sweep_id) > 80:
        raise SweepError(
            f"Sweep file '{name}': name {sweep_id!r} cannot be a sweep id: use letters, digits, '.', '-' and '_' (at most 80)."
        )
    mode = spec.get("mode", "grid")
    if mode not in MODES:
        raise SweepError(
            f'Sweep file \'{name}\': mode {mode!r} is unknown: use "grid" (every combination) or "list" (the i-th values together).'
        )
    concurrency = spec.get("concurrency")
    if concurrency is not None and (isinstance(concurrency, bool) or not isinstance(concurrency, int) or concurrency < 1):
        raise SweepError(f"Sweep file '{name}': concurrency must be a whole number of at least 1 (got {concurrency!r}).")
    cpus = spec.get("cpus_per_run", 1)
    if isinstance(cpus, bool) or not isinstance(cpus, (int, float)) or not cpus > 0:
        raise SweepError(f"Sweep file '{name}': cpus_per_run must be a number above 0 (got {cpus!r}).")
    sets = spec.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
        raise SweepError(f'Sweep file \'{name}\': set must be a list of "section.key=value" strings, e.g. set = ["site.cell_m=3"].')
    fixed = (DEFAULT_BACKEND, *sets, *overrides)

    keys = tuple(vary)
    if mode == "list":
        lengths = {k: len(v) for k, v in vary.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise SweepError(
                f"Sweep file '{name}': in list mode every [vary] list needs the same length ({shown}): make them equal, or use mode = \"grid\"."
            )
        combos = list(zip(*vary.values()))
    else:
        count = 1
        for values in vary.values():
            count *= len(values)
        if count > MAX_RUNS:
            raise SweepError(f"Sweep file '{name}' expands to {count} runs, more than {MAX_RUNS}: split it into several sweeps.")
        combos = list(itertools.product(*vary.values()))
    if len(combos) > MAX_RUNS:
        raise SweepError(f"Sweep file '{name}' expands to {len(combos)} runs, more than {MAX_RUNS}: split it into several sweeps.")

    runs: list[SweepRun] = []
    seen: dict[str, str] = {}
    store_path = None
    for combo in combos or [()]:
        run_values = tuple(zip(keys, combo))
        varied = tuple(f"{k}={_toml_value(v)}" for k, v in run_values)
        run = SweepRun(run_id="", values=run_values, overrides=(*fixed, *varied))
        try:
            job = job_from_text(job_text, path=Path(job_name), overrides=run.overrides, base_dir=Path(base_dir))
        except ConfigError as exc:
            raise SweepError(f"Sweep '{sweep_id}', run {run.label}: {exc}") from exc
        store_path = job.spec.store.path
        identity = job.spec.model_dump_json(exclude=_NOT_IDENTITY)
        run_id = f"{sweep_id}-{hashlib.sha256(identity.encode()).hexdigest()[:10]}"
        if run_id in seen:
            raise SweepError(
                f"Sweep '{sweep_id}': runs {seen[run_id]} and {run.label} are the same job: remove the repeated value from [vary]."
            )
        seen[run_id] = run.label
        runs.append(SweepRun(run_id=run_id, values=run_values, overrides=run.overrides))
    source = {"text": text, "name": name, "job_text": job_text, "job_name": job_name, "base_dir": base_dir, "overrides": list(overrides)}
    return Sweep(
        sweep_id=sweep_id,
        job_text=job_text,
        job_name=job_name,
        base_dir=base_dir,
        fixed=fixed,
        keys=keys,
        mode=mode,
        concurrency=concurrency,
        cpus_per_run=float(cpus),
        store_path=str(store_path),
        runs=tuple(runs),
        source=source,
    )


def _read(path: Path, what: str, fix: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(f"{what} '{path}' does not exist: {fix}.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{what} '{path}' cannot be read ({exc}): {fix}.") from exc


def _parse(text: str, where: Path) -> dict:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"Sweep file '{where}' is not valid TOML ({exc}): fix the syntax at that line.") from exc
    unknown = sorted(set(raw) - {"sweep", "vary"})
    if unknown:
        raise SweepError(f"Sweep file '{where}' has unknown section '{unknown[0]}': a sweep file has only [sweep] and [vary].")
    return raw


def _sweep_section(raw: dict, where: Path) -> dict:
    spec = raw.get("sweep")
    if not isinstance(spec, dict):
        raise SweepError(f"Sweep file '{where}' has no [sweep] section: add one with at least job = \"FILE.toml\".")
    for key in spec:
        if key not in SWEEP_KEYS:
            close = difflib.get_close_matches(key, SWEEP_KEYS, n=1)
            hint = f"did you mean '{close[0]}'?" if close else "known keys are " + ", ".join(SWEEP_KEYS) + "."
            raise SweepError(f"Sweep file '{where}' has unknown key '{key}' in [sweep]: {hint}")
    return spec


def _vary_section(raw: dict, where: Path) -> dict[str, list]:
    """``[vary]`` flattened to ``{"section.key": [values]}``; ``network.photos = [...]`` is a dotted key."""
    out: dict[str, list] = {}

    def walk(prefix: str, node: dict) -> None:
        for key, value in node.items():
            name = f"{prefix}.{key}" if prefix else key
            if isinstance(value, dict):
                walk(name, value)
                continue
            if not isinstance(value, list) or not value:
                raise SweepError(f"Sweep file '{where}': [vary] {name} must be a non-empty list of values, e.g. {name} = [1, 2, 3].")
            if "." not in name:
                raise SweepError(
                    f"Sweep file '{where}': [vary] {name} names no setting: write section.key, e.g. network.photos = [40, 60]."
                )
            if name.split(".")[0] == "store":
                raise SweepError(
                    f"Sweep file '{where}': [vary] {name} cannot vary, since a sweep's runs share one store: set it in [sweep] set instead."
                )
            for item in value:
                _toml_value(item, name, where)
            out[name] = value

    walk("", raw.get("vary", {}))
    return out


def _toml_value(value: object, key: str = "", where: Path | None = None) -> str:
    """A value as TOML text, for an override string (``network.photos=40``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v, key, where) for v in value) + "]"
    raise SweepError(f"Sweep file '{where}': [vary] {key} holds {value!r}, which is not a number, string, boolean or list of them.")


# ------------------------------------------------------------------------------ running


def run_one(job_text: str, job_name: str, base_dir: str, overrides: list[str], sweep_id: str, run_id: str) -> dict:
    """Plan one run of a sweep and record it in the store; return its status and key metrics.

    Runs wherever it is called: in a Ray task or in this process.  A run's own error (a
    ``VoarError``) is recorded as a failed row and returned, so that one bad combination does not
    stop the sweep; anything else is a bug and propagates.
    """
    from voar.pipeline import run_job
    from voar.store import RunStore

    t0 = time.perf_counter()
    job = job_from_text(job_text, path=Path(job_name), overrides=list(overrides), base_dir=Path(base_dir))
    root = Path(job.spec.store.path)
    store = RunStore(root)
    if store.finished(run_id):
        return {"run_id": run_id, "status": "ok", "skipped": True, "metrics": _metrics(store, run_id), "wall_s": 0.0}
    leftover = root / run_id
    if leftover.is_dir():
        # A run folder without an "ok" row: the process died between renaming the folder and
        # recording the row.  The store does not know the run, so it is redone from scratch.
        shutil.rmtree(leftover)
    started = datetime.now(UTC)
    try:
        run_job(job, store_root=root, sweep_id=sweep_id, run_id=run_id)
    except VoarError as exc:
        if not _recorded_since(store, run_id, started):  # run_job records the failures it meets after optimising
            store.record_failure(run_row(job, run_id, started, sweep_id=sweep_id), str(exc))
        return {"run_id": run_id, "status": "failed", "error": str(exc), "metrics": {}, "wall_s": time.perf_counter() - t0}
    return {"run_id": run_id, "status": "ok", "metrics": _metrics(store, run_id), "wall_s": time.perf_counter() - t0}


def run_sweep(sweep: Sweep, *, on_ray: bool = True, concurrency: int | None = None, say: Callable[[str], object] | None = None) -> dict:
    """Run every run of ``sweep`` not yet finished in its store; return the sweep's report.

    ``on_ray`` runs them as Ray tasks (Ray must be initialised: the job entrypoint does it),
    ``concurrency`` at a time (default: the sweep's, else the cluster's CPUs / cpus_per_run);
    otherwise one after another here.  ``say(line)`` reports each run as it ends.
    """
    from voar.store import RunStore

    say = say or (lambda line: None)
    t0 = time.perf_counter()
    store = RunStore(sweep.store_path)
    done = _finished_ids(store) & {r.run_id for r in sweep.runs}
    todo = [r for r in sweep.runs if r.run_id not in done]
    total = len(sweep.runs)
    say(f"sweep {sweep.sweep_id}: {total} runs, {len(done)} already finished, {len(todo)} to run; store {sweep.store_path}")
    results: dict[str, dict] = {}
    counter = {"n": len(done), "ok": len(done), "failed": 0}

    def finished(run: SweepRun, outcome: dict) -> None:
        results[run.run_id] = outcome
        counter["n"] += 1
        counter["ok" if outcome["status"] == "ok" else "failed"] += 1
        say(_run_line(counter["n"], total, run, outcome))
        say(f"voar-progress: {counter['n']}/{total} runs ({counter['ok']} ok, {counter['failed']} failed)")

    if on_ray:
        window = concurrency or sweep.concurrency or _cluster_slots(sweep.cpus_per_run)
        say(f"running on Ray: {window} at a time, {sweep.cpus_per_run:g} CPU each")
        _run_on_ray(sweep, todo, window, finished)
    else:
        for run in todo:
            finished(run, run_one(sweep.job_text, sweep.job_name, sweep.base_dir, list(run.overrides), sweep.sweep_id, run.run_id))
    wall = time.perf_counter() - t0
    stored = {r["run_id"]: r for r in store.runs().to_pylist()} if done else {}
    rows = []
    for run in sweep.runs:
        outcome = results.get(run.run_id) or {"status": "ok", "metrics": _metrics_of(stored.get(run.run_id, {}))}
        rows.append({"run_id": run.run_id, "values": dict(run.values), **outcome, "skipped": run.run_id in done})
    failed = [r for r in rows if r["status"] != "ok"]
    ran = len(todo)
    return {
        "sweep_id": sweep.sweep_id,
        "store": sweep.store_path,
        "total": total,
        "skipped": len(done),
        "ran": ran,
        "ok": total - len(failed),
        "failed": len(failed),
        "wall_s": wall,
        "runs_per_minute": 60.0 * ran / wall if ran and wall > 0 else None,
        "runs": rows,
    }


_REMOTE_RUN_ONE: Any = None


def _remote_run_one() -> Any:
    """``run_one`` as a Ray remote function, made once per process (not once per call)."""
    global _REMOTE_RUN_ONE
    if _REMOTE_RUN_ONE is None:
        import ray

        _REMOTE_RUN_ONE = ray.remote(run_one)
    return _REMOTE_RUN_ONE


def _cluster_slots(cpus_per_run: float) -> int:
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1) // cpus_per_run))


def _run_on_ray(sweep: Sweep, todo: list[SweepRun], window: int, finished: Callable[[SweepRun, dict], None]) -> None:
    """At most ``window`` tasks in flight; a new one starts as soon as one ends (``ray.wait``)."""
    import ray

    remote = _remote_run_one().options(num_cpus=sweep.cpus_per_run)
    queue = list(todo)
    pending: dict = {}
    while queue or pending:
        while queue and len(pending) < window:
            run = queue.pop(0)
            # A task whose worker dies is retried by Ray (max_retries); the retry resumes the
            # run's checkpoint, since its run id is fixed.
            ref = remote.remote(sweep.job_text, sweep.job_name, sweep.base_dir, list(run.overrides), sweep.sweep_id, run.run_id)
            pending[ref] = run
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            run = pending.pop(ref)
            try:
                outcome = ray.get(ref)
            except ray.exceptions.RayError as exc:
                # A bug inside the run, or a task out of retries: record it and go on with the
                # others; the traceback goes to the sweep's log.
                traceback.print_exception(exc)
                outcome = _record_crash(sweep, run, exc)
            finished(run, outcome)


def _record_crash(sweep: Sweep, run: SweepRun, exc: BaseException) -> dict:
    from voar.store import RunStore

    message = f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
    job = job_from_text(sweep.job_text, path=Path(sweep.job_name), overrides=list(run.overrides), base_dir=Path(sweep.base_dir))
    RunStore(sweep.store_path).record_failure(run_row(job, run.run_id, datetime.now(UTC), sweep_id=sweep.sweep_id), message)
    return {"run_id": run.run_id, "status": "failed", "error": message, "metrics": {}, "wall_s": None}


def _finished_ids(store: RunStore) -> set[str]:
    """Ids of the runs recorded "ok": one pass over the store, not one listing per run."""
    rows = store.runs().select(["run_id", "status"]).to_pylist()
    return {r["run_id"] for r in rows if r["status"] == "ok"}


def _recorded_since(store: RunStore, run_id: str, since: datetime) -> bool:
    """Whether the store holds a row for ``run_id`` written at or after ``since``."""
    from voar.errors import StoreError

    try:
        row = store.run(run_id)
    except StoreError:
        return False
    return row.get("finished") is not None and row["finished"] >= since


def _metrics(store: RunStore, run_id: str) -> dict:
    try:
        return _metrics_of(store.run(run_id))
    except VoarError:
        return {}


def _metrics_of(row: dict) -> dict:
    return {k: row.get(k) for k in REPORTED if row.get(k) is not None}


def _run_line(n: int, total: int, run: SweepRun, outcome: dict) -> str:
    m = outcome.get("metrics") or {}
    if outcome["status"] != "ok":
        return f"[{n}/{total}] {run.run_id} FAILED  {run.label}: {outcome.get('error')}"
    parts = [f"[{n}/{total}] {run.run_id} ok  {run.label}"]
    if "functional_coverage" in m:
        parts.append(f"functional {100 * m['functional_coverage']:.1f}%")
    if "route_flight_time_s" in m:
        parts.append(f"flight {m['route_flight_time_s'] / 60:.1f} min")
    if outcome.get("wall_s"):
        parts.append(f"({outcome['wall_s']:.0f} s)")
    return "  ".join(parts)


def sweep_source_env(sweep: Sweep) -> dict[str, str]:
    """The sweep's inputs as environment variables for the cluster's entrypoint (data, not code)."""
    return {"VOAR_SWEEP": json.dumps(sweep.source)}


def sweep_from_env(environ: Mapping[str, str] | None = None) -> Sweep:
    """The sweep the submitter shipped in ``VOAR_SWEEP`` (see ``sweep_source_env``), expanded again."""
    environ = os.environ if environ is None else environ
    try:
        src = json.loads(environ["VOAR_SWEEP"])
    except (KeyError, json.JSONDecodeError) as exc:
        raise SweepError("This job carries no readable sweep (VOAR_SWEEP): submit sweeps with `voar sweep SWEEP.toml`.") from exc
    return sweep_from_text(src["text"], src["name"], src["job_text"], src["job_name"], src["base_dir"], tuple(src["overrides"]))
