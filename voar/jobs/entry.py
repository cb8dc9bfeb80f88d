"""The fixed entrypoint of every VOAR job on a Ray cluster: ``python -m voar.jobs.entry plan|sweep``.

The submitter (``voar.jobs.queue``) puts the job in the job's environment as data:

``plan``
    ``VOAR_JOB_TEXT`` (the job file's text), ``VOAR_JOB_NAME`` (its file name, for messages),
    ``VOAR_JOB_OVERRIDES`` (JSON list of ``section.key=value``), ``VOAR_JOB_BASE_DIR`` (where
    its relative paths point; relative = inside the job's working directory), ``VOAR_RUN_ID``.
``sweep``
    ``VOAR_SWEEP`` (JSON: the sweep file's and its base job's texts, names, base directory and
    overrides), ``VOAR_SWEEP_CONCURRENCY`` (optional).

Both are parsed and validated exactly as files on disk are; nothing in them is executed.  The
plan's islands run as Ray actors of this job (``optimizer.backend = "ray"``, connected through
the ``RAY_ADDRESS`` Ray gives every job); the sweep's runs are Ray tasks.  Progress lines
(``voar-progress: ...``) go to stderr, the result (``voar-result: {json}``) to stdout, a user
error to stderr as ``voar: error: ...`` with exit code 2.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from voar.errors import ConfigError, IslandFailed, VoarError
from voar.jobs.queue import RESULT

if TYPE_CHECKING:
    from voar.config import Job


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _env(name: str) -> str:
    try:
        return os.environ[name]
    except KeyError:
        raise ConfigError(
            f"This Ray job carries no {name}: submit VOAR jobs with `voar submit JOB.toml` or `voar sweep SWEEP.toml`."
        ) from None


def plan_job() -> Job:
    """The job the submitter shipped (see module docstring), validated."""
    from voar.config import job_from_text

    try:
        overrides = json.loads(_env("VOAR_JOB_OVERRIDES"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"This Ray job's VOAR_JOB_OVERRIDES is not JSON ({exc}): submit it again with `voar submit`.") from exc
    base = Path(_env("VOAR_JOB_BASE_DIR"))
    return job_from_text(
        _env("VOAR_JOB_TEXT"),
        path=Path(_env("VOAR_JOB_NAME")),
        overrides=overrides,
        base_dir=base if base.is_absolute() else Path.cwd() / base,
    )


def run_plan() -> dict:
    from voar.pipeline import run_job
    from voar.progress import ProgressLines

    job = plan_job()
    run_id = _env("VOAR_RUN_ID")
    _say(f"voar: run {run_id} of job {job.spec.name}, store {job.spec.store.path}")

    result = run_job(job, progress=ProgressLines(_say).update, say=_say, run_id=run_id)
    summary = dict(result.summary)
    summary["run_dir"] = str(result.run_dir)
    return summary


def run_sweep_job() -> dict:
    import ray

    from voar.jobs.sweep import run_sweep, sweep_from_env

    sweep = sweep_from_env()
    concurrency = os.environ.get("VOAR_SWEEP_CONCURRENCY")
    # Ray gives every job's driver RAY_ADDRESS; the runs' output stays in their own logs.
    ray.init(log_to_driver=False)
    try:
        return run_sweep(sweep, on_ray=True, concurrency=int(concurrency) if concurrency else None, say=_say)
    finally:
        ray.shutdown()


def main(argv: Sequence[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    kind = argv[0] if argv else ""
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    runners = {"plan": run_plan, "sweep": run_sweep_job}
    if kind not in runners:
        _say(f"voar: error: the entrypoint takes 'plan' or 'sweep', not {kind!r}: submit with voar submit or voar sweep.")
        sys.exit(2)
    try:
        result = runners[kind]()
    except IslandFailed:
        traceback.print_exc()  # a failure inside the optimiser is a bug: keep its traceback
        sys.exit(1)
    except VoarError as exc:
        _say(f"voar: error: {exc}")
        sys.exit(2)
    # A sweep whose runs partly failed still ran to its end: the report says which failed.
    print(RESULT + json.dumps(result, default=str), flush=True)


if __name__ == "__main__":
    main()
