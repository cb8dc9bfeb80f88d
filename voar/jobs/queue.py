"""The job queue: VOAR plans and sweeps as Ray jobs, through the Ray Jobs API.

Ray keeps the queue: ``JobSubmissionClient`` talks to the head's dashboard (``--address``, else
``RAY_ADDRESS``, else the local head of ``cluster/start-local.sh`` at ``http://127.0.0.1:8265``);
a job runs on the cluster whether or not the process that submitted it is still there.

A job is data.  Its entrypoint is one of two fixed commands (``ENTRYPOINTS``); the job file's
text, its ``--set`` overrides, the directory its relative paths are relative to and its run id
travel as environment variables of the job's runtime environment and are parsed on the cluster
as any job file is (TOML, then validation): nothing in them is ever executed.  The submitter
validates the job first, so a bad job fails here, not on the cluster.

Paths: inputs (AOI, DEM) resolve against the job file's directory, which must be readable where
the job's driver runs (the head): for a local head it is the same disk; for a cluster, a shared
folder, URLs, or ``--working-dir DIR`` (uploaded by Ray; inputs inside DIR then resolve inside
the uploaded copy).  The store path is made absolute here (relative means: to where you run
``voar submit``, as for ``voar plan``) and must be one all nodes share.

The job's log carries two kinds of marker lines for the commands here: ``voar-progress: 40/100
generations ...`` (the latest is what ``voar jobs`` shows) and, at the end, ``voar-result:
{json}`` (what ``voar wait`` reports).
"""

from __future__ import annotations

import asyncio
import contextlib
import difflib
import json
import logging
import os
import re
import secrets
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from voar.config import load_job
from voar.errors import ClusterUnreachable, ConfigError, UnknownJob

if TYPE_CHECKING:
    from ray.job_submission import JobDetails, JobStatus, JobSubmissionClient

    from voar.jobs.sweep import Sweep

DEFAULT_ADDRESS = "http://127.0.0.1:8265"
#: The only commands a VOAR job ever runs on the cluster.
ENTRYPOINTS = {"plan": "python -m voar.jobs.entry plan", "sweep": "python -m voar.jobs.entry sweep"}
#: Plans on the cluster run their islands as Ray actors.
RAY_BACKEND = 'optimizer.backend="ray"'
#: Linux refuses a single environment string above 128 KiB.
MAX_ENV_BYTES = 100_000
TERMINAL = ("SUCCEEDED", "FAILED", "STOPPED")
PROGRESS = re.compile(r"^voar-progress: (\d+)/(\d+) (\w+)(.*)$", re.M)
RESULT = "voar-result: "
_ADDRESS_VARS = ("RAY_ADDRESS", "RAY_API_SERVER_ADDRESS")


# ------------------------------------------------------------------------------ the cluster


def resolve_address(address: str | None = None) -> str:
    """The dashboard URL to use: ``address``, else ``RAY_ADDRESS``, else the local head."""
    address = address or os.environ.get("RAY_ADDRESS") or DEFAULT_ADDRESS
    if "://" not in address:
        address = f"http://{address}"
    return address.rstrip("/")


def connect(address: str | None = None) -> JobSubmissionClient:
    """A ``JobSubmissionClient`` for the cluster at ``address`` (see ``resolve_address``)."""
    from ray.job_submission import JobSubmissionClient

    url = resolve_address(address)
    if url.startswith("ray://"):
        raise ConfigError(f"'{url}' is a Ray Client address: give the head's dashboard address instead, e.g. --address http://HEAD:8265.")
    try:
        # Ray lets RAY_ADDRESS override the address it is given; here --address must win.
        with _without_env(*_ADDRESS_VARS):
            return JobSubmissionClient(url)
    except ConnectionError as exc:
        raise ClusterUnreachable(
            f"No Ray cluster answers at {url}: start a local one with cluster/start-local.sh, or give the head's dashboard address with --address (or RAY_ADDRESS)."
        ) from exc


@contextlib.contextmanager
def _without_env(*names: str) -> Iterator[None]:
    saved = {n: os.environ.pop(n) for n in names if n in os.environ}
    try:
        yield
    finally:
        os.environ.update(saved)


def _call(client: JobSubmissionClient, method: str, *args: Any, job_id: str | None = None, **kwargs: Any) -> Any:
    """Call the Jobs API; a lost connection or an unknown id becomes one plain error."""
    import requests

    try:
        return getattr(client, method)(*args, **kwargs)
    except requests.exceptions.ConnectionError as exc:
        raise ClusterUnreachable(
            f"The Ray cluster at {client.get_address()} stopped answering: check that its head still runs (cluster/start-local.sh starts a local one)."
        ) from exc
    except RuntimeError as exc:
        # The SDK reports HTTP errors as RuntimeError with the status in the text.
        if job_id is not None and ("404" in str(exc) or "does not exist" in str(exc)):
            raise _unknown(client, job_id) from None
        raise


def _unknown(client: JobSubmissionClient, job_id: str) -> UnknownJob:
    ids = [j.submission_id for j in client.list_jobs() if j.submission_id]
    close = difflib.get_close_matches(job_id, ids, n=1, cutoff=0.5)
    hint = f"did you mean '{close[0]}'?" if close else "`voar jobs` lists the jobs it knows."
    return UnknownJob(f"The cluster at {client.get_address()} has no job '{job_id}': {hint}")


# ------------------------------------------------------------------------------ submitting


def plan_request(
    job_path: str | Path,
    overrides: tuple[str, ...] | list[str] = (),
    *,
    working_dir: str | Path | None = None,
    runtime_env: dict | None = None,
    resume: str | None = None,
    cwd: Path | None = None,
) -> dict:
    """What to submit for ``voar plan JOB`` on the cluster: entrypoint, runtime env, metadata, id.

    The job is loaded and validated here.  ``resume`` reuses a run id, so the run continues from
    its ``.partial-<run id>`` checkpoint in the store.
    """
    from voar.pipeline import new_run_id

    job_path = Path(job_path)
    job = load_job(job_path, overrides)
    extra = [*overrides, RAY_BACKEND]
    store = _absolute(job.spec.store.path, cwd)
    extra.append(f"store.path={json.dumps(store)}")
    job = load_job(job_path, extra)  # validates what the cluster will run, store path included
    base_dir = str(job_path.resolve().parent)
    env = runtime_env_from(runtime_env)
    if working_dir is not None:
        wd = Path(working_dir).resolve()
        if not wd.is_dir():
            raise ConfigError(f"--working-dir '{working_dir}' is not a folder: give the folder to upload with the job's inputs.")
        try:
            # Relative: the job's inputs resolve inside the copy Ray unpacks on the cluster.
            base_dir = str(Path(base_dir).relative_to(wd)) or "."
        except ValueError:
            raise ConfigError(
                f"Job file '{job_path}' is not inside --working-dir '{working_dir}': put it (and its inputs) in that folder."
            ) from None
        env["working_dir"] = str(wd)
    run_id = resume or new_run_id(job.spec.name)
    env_vars = {
        "VOAR_JOB_TEXT": job.text,
        "VOAR_JOB_NAME": job_path.name,
        "VOAR_JOB_OVERRIDES": json.dumps(extra),
        "VOAR_JOB_BASE_DIR": base_dir,
        "VOAR_RUN_ID": run_id,
    }
    _check_size(env_vars, f"Job file '{job_path}'")
    env.setdefault("env_vars", {}).update(env_vars)
    metadata = {"voar": "plan", "voar_run_id": run_id, "voar_job": job.spec.name, "voar_store": store}
    return {"entrypoint": ENTRYPOINTS["plan"], "runtime_env": env, "metadata": metadata, "submission_id": _job_id("plan")}


def sweep_request(sweep: Sweep, *, runtime_env: dict | None = None, concurrency: int | None = None) -> dict:
    """What to submit for a sweep (``voar.jobs.sweep.Sweep``, already expanded and validated)."""
    from voar.jobs.sweep import sweep_source_env

    env = runtime_env_from(runtime_env)
    env_vars = sweep_source_env(sweep)
    if concurrency is not None:
        env_vars["VOAR_SWEEP_CONCURRENCY"] = str(int(concurrency))
    _check_size(env_vars, f"Sweep '{sweep.sweep_id}'")
    env.setdefault("env_vars", {}).update(env_vars)
    metadata = {"voar": "sweep", "voar_sweep_id": sweep.sweep_id, "voar_runs": str(len(sweep.runs)), "voar_store": sweep.store_path}
    return {"entrypoint": ENTRYPOINTS["sweep"], "runtime_env": env, "metadata": metadata, "submission_id": _job_id("sweep")}


def submit(client: JobSubmissionClient, request: dict) -> str:
    """Submit a request made by ``plan_request`` or ``sweep_request``; return the job id."""
    return _call(client, "submit_job", **request)


def load_runtime_env(path: str | Path) -> dict:
    """A runtime environment file (YAML or JSON, as Ray's own ``--runtime-env``): e.g. cluster/runtime-env.yaml."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(
            f"Runtime environment file '{path}' does not exist: check the path (cluster/runtime-env.yaml is an example)."
        ) from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(
            f"Runtime environment file '{path}' cannot be read ({exc}): give a YAML mapping like cluster/runtime-env.yaml."
        ) from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"Runtime environment file '{path}' is not a mapping: give keys like pip, env_vars, working_dir (see cluster/runtime-env.yaml)."
        )
    return data


def runtime_env_from(base: dict | None) -> dict:
    env = json.loads(json.dumps(base or {}))  # a deep copy: the caller's dict stays as it was
    if "env_vars" in env and not isinstance(env["env_vars"], dict):
        raise ConfigError("The runtime environment's env_vars must be a mapping of names to strings.")
    return env


def _check_size(env_vars: dict, what: str) -> None:
    size = sum(len(k) + len(v.encode()) for k, v in env_vars.items())
    if size > MAX_ENV_BYTES:
        raise ConfigError(
            f"{what} is {size // 1000} kB as a job, more than the {MAX_ENV_BYTES // 1000} kB a job's environment can carry: shorten it, or split the sweep."
        )


def _absolute(path: str, cwd: Path | None) -> str:
    p = Path(path).expanduser()
    return str(p if p.is_absolute() else (Path(cwd or Path.cwd()) / p).resolve())


def _job_id(kind: str) -> str:
    return f"voar-{kind}-{secrets.token_hex(4)}"


# ------------------------------------------------------------------------------ watching


def job_row(client: JobSubmissionClient, details: JobDetails, with_progress: bool = True) -> dict:
    """One job as a plain dict: id, kind, status, run or sweep id, progress, times, message."""
    meta = details.metadata or {}
    status = _status(details.status)
    row: dict[str, Any] = {
        "job_id": details.submission_id or details.job_id,
        "kind": meta.get("voar", "-"),
        "status": status,
        "run_id": meta.get("voar_run_id"),
        "sweep_id": meta.get("voar_sweep_id"),
        "job": meta.get("voar_job"),
        "store": meta.get("voar_store"),
        "progress": None,
        "started": details.start_time / 1000 if details.start_time else None,
        "ended": details.end_time / 1000 if details.end_time else None,
        "message": details.message,
    }
    if status == "SUCCEEDED":
        row["progress"] = "done"
    elif with_progress and status == "RUNNING" and row["kind"] != "-":
        row["progress"] = last_progress(_call(client, "get_job_logs", row["job_id"], job_id=row["job_id"]))
    return row


def _status(status: JobStatus | str) -> str:
    return str(getattr(status, "value", status))


def list_jobs(client: JobSubmissionClient) -> list[dict]:
    """Every job the cluster knows, oldest first, with the progress of the running ones."""
    jobs = _call(client, "list_jobs")
    jobs = [j for j in jobs if j.submission_id]  # drivers that were not submitted as jobs
    jobs.sort(key=lambda j: (j.start_time or 0, j.submission_id))
    return [job_row(client, j) for j in jobs]


def job_info(client: JobSubmissionClient, job_id: str) -> dict:
    return job_row(client, _call(client, "get_job_info", job_id, job_id=job_id))


def job_logs(client: JobSubmissionClient, job_id: str) -> str:
    return _call(client, "get_job_logs", job_id, job_id=job_id)


def follow_logs(client: JobSubmissionClient, job_id: str, write: Callable[[str], object]) -> None:
    """Stream the job's log to ``write(text)`` until the job ends."""
    _call(client, "get_job_info", job_id, job_id=job_id)  # an unknown id fails before streaming

    async def tail() -> None:
        async for chunk in client.tail_job_logs(job_id):
            write(chunk)

    # The SDK logs "WebSocket closed" at INFO and warns about its own aiohttp call: neither is
    # the user's business.
    sdk_log = logging.getLogger("ray.dashboard.modules.job.sdk")
    level = sdk_log.level
    sdk_log.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            asyncio.run(tail())
    finally:
        sdk_log.setLevel(level)


def wait(client: JobSubmissionClient, job_id: str, timeout_s: float | None = None, poll_s: float = 0.5) -> dict:
    """Block until the job ends (or ``timeout_s`` passes); return its row (``job_row``)."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        status = _status(_call(client, "get_job_status", job_id, job_id=job_id))
        if status in TERMINAL or (deadline is not None and time.monotonic() >= deadline):
            return job_info(client, job_id)
        time.sleep(poll_s)


def cancel(client: JobSubmissionClient, job_id: str) -> bool:
    """Ask the cluster to stop the job; False if it had already ended."""
    return bool(_call(client, "stop_job", job_id, job_id=job_id))


def last_progress(logs: str) -> str | None:
    """The latest ``voar-progress`` line of a log, short: ``40/100 generations``."""
    found = PROGRESS.findall(logs or "")
    if not found:
        return None
    done, total, unit, _ = found[-1]
    return f"{done}/{total} {unit}"


def result_of(logs: str) -> dict | None:
    """The ``voar-result`` a finished job printed last (a plan's summary, a sweep's report)."""
    for line in reversed((logs or "").splitlines()):
        if line.startswith(RESULT):
            try:
                return json.loads(line[len(RESULT) :])
            except json.JSONDecodeError:
                return None
    return None


def last_error(logs: str) -> str | None:
    """The job's own ``voar: error: ...`` line, if it printed one."""
    for line in reversed((logs or "").splitlines()):
        if line.startswith("voar: error: "):
            return line.removeprefix("voar: error: ")
    return None
