"""The job-queue commands of ``voar``: submit, jobs, logs, wait, cancel, sweep, tradeoff.

They are registered on the ``voar`` group (``voar.cli``) from ``COMMANDS``; user errors are
``VoarError`` subclasses, which the ``voar`` entry point prints as one line with exit code 2.
Exit codes of ``wait`` and ``sweep``: 0 when the job (every run) succeeded, 1 when it ran and
failed or was stopped.  Logs and progress go to stderr, results to stdout.
"""

from __future__ import annotations

import json
import sys
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

import click

from voar.cli_options import json_option, set_option

if TYPE_CHECKING:
    from ray.job_submission import JobSubmissionClient

address_option = click.option(
    "--address",
    metavar="ADDR",
    help="The Ray head's dashboard, e.g. http://HEAD:8265 (default: RAY_ADDRESS, else the local head http://127.0.0.1:8265).",
)
runtime_env_option = click.option(
    "--runtime-env",
    "runtime_env_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="A Ray runtime environment (YAML) for the job, e.g. cluster/runtime-env.yaml to install VOAR on the workers.",
)


def _err(msg: str) -> None:
    click.echo(msg, err=True)


def _print_json(data: object) -> None:
    click.echo(json.dumps(data, indent=2, default=str))


def _runtime_env(path: Path | None) -> dict | None:
    from voar.jobs.queue import load_runtime_env

    return None if path is None else load_runtime_env(path)


@click.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@address_option
@runtime_env_option
@click.option(
    "--working-dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Upload this folder with the job (it must hold the job file and its inputs).",
)
@click.option("--resume", "resume_run", metavar="RUN_ID", help="Continue an interrupted run of this job from its checkpoint in the store.")
@set_option
@json_option
def submit(
    job_path: Path,
    address: str | None,
    runtime_env_path: Path | None,
    working_dir: Path | None,
    resume_run: str | None,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Submit `voar plan JOB.toml` to a Ray cluster (islands as Ray actors); print the job id."""
    from voar.jobs import queue

    request = queue.plan_request(
        job_path, overrides, working_dir=working_dir, runtime_env=_runtime_env(runtime_env_path), resume=resume_run
    )
    client = queue.connect(address)
    job_id = queue.submit(client, request)
    meta = request["metadata"]
    if as_json:
        _print_json({"job_id": job_id, "run_id": meta["voar_run_id"], "store": meta["voar_store"], "address": client.get_address()})
        return
    click.echo(job_id)
    _err(f"submitted run {meta['voar_run_id']} to {client.get_address()}; follow it with: voar logs {job_id} --follow")


@click.command("jobs")
@address_option
@json_option
def jobs_command(address: str | None, as_json: bool) -> None:
    """List the cluster's jobs: status, run or sweep id, progress."""
    from voar.jobs import queue

    rows = queue.list_jobs(queue.connect(address))
    if as_json:
        _print_json(rows)
        return
    click.echo(f"{'job id':<24} {'kind':<6} {'status':<10} {'run / sweep':<48} {'progress':<18} started")
    for r in rows:
        target = r["run_id"] or (f"sweep {r['sweep_id']}" if r["sweep_id"] else "")
        started = datetime.fromtimestamp(r["started"]).strftime("%Y-%m-%d %H:%M:%S") if r["started"] else ""
        click.echo(f"{r['job_id']:<24} {r['kind']:<6} {r['status']:<10} {target:<48} {r['progress'] or '':<18} {started}")


@click.command()
@click.argument("job_id")
@click.option("--follow", "-f", is_flag=True, help="Keep printing until the job ends.")
@address_option
def logs(job_id: str, follow: bool, address: str | None) -> None:
    """Print a job's log (its driver's output: progress, errors, result)."""
    from voar.jobs import queue

    client = queue.connect(address)
    if follow:
        queue.follow_logs(client, job_id, lambda text: click.echo(text, nl=False))
    else:
        click.echo(queue.job_logs(client, job_id), nl=False)


@click.command()
@click.argument("job_id")
@click.option("--timeout", "timeout_s", type=float, help="Give up waiting after this many seconds (exit 1).")
@address_option
@json_option
def wait(job_id: str, timeout_s: float | None, address: str | None, as_json: bool) -> None:
    """Wait for a job to end; print its result (exit 0 if it succeeded, 1 if not)."""
    from voar.jobs import queue

    client = queue.connect(address)
    row = queue.wait(client, job_id, timeout_s=timeout_s)
    sys.exit(_report(client, row, as_json))


@click.command()
@click.argument("job_id")
@address_option
def cancel(job_id: str, address: str | None) -> None:
    """Stop a job (a stopped plan can be continued with voar submit --resume RUN_ID)."""
    from voar.jobs import queue

    client = queue.connect(address)
    if queue.cancel(client, job_id):
        _err(f"job {job_id}: stop requested")
    else:
        _err(f"job {job_id} had already ended ({queue.job_info(client, job_id)['status']})")


@click.command()
@click.argument("sweep_path", metavar="SWEEP.toml", type=click.Path(dir_okay=False, path_type=Path))
@address_option
@runtime_env_option
@click.option("--concurrency", type=click.IntRange(min=1), help="Runs at once (default: the sweep file's, else the cluster's CPUs).")
@click.option("--detach", is_flag=True, help="Print the sweep's job id and return; the sweep goes on on the cluster.")
@click.option("--in-process", "in_process", is_flag=True, help="Run the sweep here, one run after another, without a cluster.")
@set_option
@json_option
def sweep(
    sweep_path: Path,
    address: str | None,
    runtime_env_path: Path | None,
    concurrency: int | None,
    detach: bool,
    in_process: bool,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Run a parameter sweep (a base job, settings to vary) as Ray tasks; skip runs already finished."""
    from voar.jobs import queue
    from voar.jobs.sweep import load_sweep, run_sweep

    spec = load_sweep(sweep_path, overrides)
    if in_process:
        report = run_sweep(spec, on_ray=False, say=_err)
        _print_report(report, as_json)
        sys.exit(1 if report["failed"] else 0)
    request = queue.sweep_request(spec, runtime_env=_runtime_env(runtime_env_path), concurrency=concurrency)
    client = queue.connect(address)
    job_id = queue.submit(client, request)
    if detach:
        if as_json:
            _print_json({"job_id": job_id, "sweep_id": spec.sweep_id, "runs": len(spec.runs), "store": spec.store_path})
        else:
            click.echo(job_id)
            _err(f"submitted sweep {spec.sweep_id} ({len(spec.runs)} runs); follow it with: voar logs {job_id} --follow")
        return
    _err(f"sweep {spec.sweep_id}: job {job_id} on {client.get_address()} (Ctrl-C leaves it running)")
    try:
        queue.follow_logs(client, job_id, lambda text: click.echo(text, nl=False, err=True))
    except KeyboardInterrupt:
        _err(f"voar: the sweep goes on as job {job_id}: voar logs {job_id} --follow, voar cancel {job_id}")
        raise
    row = queue.wait(client, job_id)
    sys.exit(_report(client, row, as_json))


def _report(client: JobSubmissionClient, row: dict, as_json: bool) -> int:
    """Print a finished job's result; its exit code (0 succeeded, 1 failed, stopped or unfinished)."""
    from voar.jobs import queue

    logs = queue.job_logs(client, row["job_id"])
    result = queue.result_of(logs)
    if as_json:
        _print_json({**row, "result": result})
    elif row["kind"] == "sweep" and result is not None:
        _print_report(result, False)
    elif row["kind"] == "plan" and result is not None:
        m, r = result["metrics"], result["route"]
        click.echo(
            f"run {result['run_id']}: functional coverage {100 * m['functional_coverage']:.1f}%, "
            f"{r['sorties']} sorties, {r['flight_time_s'] / 60:.1f} min -> {result.get('run_dir')}"
        )
    if row["status"] != "SUCCEEDED":
        # Ray's message for a failed entrypoint quotes its whole log: its first line is enough.
        message_lines = (row.get("message") or "").strip().splitlines()
        reason = queue.last_error(logs) or (message_lines[0] if message_lines else "")
        _err(f"job {row['job_id']} {row['status'].lower()}: {reason} (voar logs {row['job_id']})")
        return 1
    return 1 if row["kind"] == "sweep" and result and result.get("failed") else 0


def _print_report(report: dict, as_json: bool) -> None:
    if as_json:
        _print_json(report)
        return
    keys = list(dict.fromkeys(k for r in report["runs"] for k in r["values"]))
    head = "  ".join(f"{k.split('.')[-1]:>12}" for k in keys)
    click.echo(f"{'run id':<40} {'status':<7}{'':1}{head}  {'functional':>10} {'grid':>7} {'flight':>9}")
    for r in report["runs"]:
        m = r.get("metrics") or {}
        values = "  ".join(f"{str(r['values'].get(k, '')):>12}" for k in keys)
        func = m.get("functional_coverage")
        grid = m.get("grid_functional_coverage")
        flight = m.get("route_flight_time_s")
        status = r["status"] + ("*" if r.get("skipped") else "")
        click.echo(
            f"{r['run_id']:<40} {status:<7}{'':1}{values}  {'' if func is None else f'{100 * func:.1f}%':>10} "
            f"{'' if grid is None else f'{100 * grid:.1f}%':>7} {'' if flight is None else f'{flight / 60:.1f} min':>9}"
        )
    rate = report.get("runs_per_minute")
    click.echo(
        f"sweep {report['sweep_id']}: {report['ok']} of {report['total']} ok, {report['failed']} failed; "
        f"ran {report['ran']}, skipped {report['skipped']} already finished (*) in {report['wall_s']:.0f} s"
        + (f" ({rate:.1f} runs/min)" if rate else "")
        + f"; store {report['store']}"
    )


@click.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--points",
    type=click.IntRange(min=2, max=40),
    default=6,
    show_default=True,
    help="Flight weights tried: 0 (coverage alone) and POINTS - 1 more, evenly spaced on a log scale from 0.01 to 1.",
)
@click.option(
    "--photos", "photos_text", metavar="N,N,...", help="Photo counts to try with each weight (default: the job's network.photos)."
)
@address_option
@runtime_env_option
@click.option("--concurrency", type=click.IntRange(min=1), help="Runs at once (default: the cluster's CPUs).")
@click.option("--in-process", "in_process", is_flag=True, help="Run the sweep here, one run after another, without a cluster.")
@set_option
@json_option
def tradeoff(
    job_path: Path,
    points: int,
    photos_text: str | None,
    address: str | None,
    runtime_env_path: Path | None,
    concurrency: int | None,
    in_process: bool,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Coverage against flight time: sweep fitness.flight_weight (and the photo count), keep the non-dominated plans."""
    from voar.errors import SweepError
    from voar.jobs import queue
    from voar.jobs.sweep import run_sweep
    from voar.jobs.tradeoff import points_of, tradeoff_sweep, write_tradeoff
    from voar.store import RunStore

    photos = None
    if photos_text is not None:
        try:
            photos = [int(p) for p in photos_text.split(",") if p.strip()]
        except ValueError:
            raise SweepError(f"--photos {photos_text!r} is not a list of whole numbers: write e.g. --photos 40,60,80.") from None
    spec = tradeoff_sweep(job_path, points, photos, overrides)
    if in_process:
        report = run_sweep(spec, on_ray=False, say=_err)
    else:
        client = queue.connect(address)
        job_id = queue.submit(client, queue.sweep_request(spec, runtime_env=_runtime_env(runtime_env_path), concurrency=concurrency))
        _err(f"trade-off {spec.sweep_id}: {len(spec.runs)} runs as job {job_id} on {client.get_address()}")
        queue.follow_logs(client, job_id, lambda text: click.echo(text, nl=False, err=True))
        row = queue.wait(client, job_id)
        report = queue.result_of(queue.job_logs(client, job_id)) or {"failed": len(spec.runs)}
        if row["status"] != "SUCCEEDED":
            _err(f"job {job_id} {row['status'].lower()} (voar logs {job_id})")
    found = points_of(RunStore(spec.store_path), spec)
    if not found:
        _err(f"trade-off {spec.sweep_id}: no run finished, so there is no front to draw (see the runs' errors above)")
        sys.exit(1)
    out = Path(spec.store_path) / spec.sweep_id
    summary = write_tradeoff(out, spec, found, Path(job_path).stem)
    if as_json:
        _print_json({**summary, "files": [str(out / f) for f in ("tradeoff.png", "tradeoff.csv", "tradeoff.html", "tradeoff.json")]})
    else:
        click.echo(f"{'flight (min)':>12} {'functional':>10} {'photos':>6} {'sorties':>7} {'weight':>7}  run")
        for p in summary["front"]:
            click.echo(
                f"{p['flight_min']:>12.2f} {100 * p['functional_coverage']:>9.1f}% {p['photos']:>6d} {p['sorties']:>7d} {p['flight_weight']:>7g}  {p['run_id']}"
            )
        for g in summary["grids"]:
            click.echo(f"{g['flight_min']:>12.2f} {100 * g['functional_coverage']:>9.1f}% {g['photos']:>6d} {'':>7} {'grid':>7}")
        click.echo(f"{len(summary['front'])} non-dominated of {len(found)} runs -> {out}/tradeoff.html, tradeoff.png, tradeoff.csv")
    sys.exit(1 if report.get("failed") else 0)


COMMANDS = [submit, jobs_command, logs, wait, cancel, sweep, tradeoff]
