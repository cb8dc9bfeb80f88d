"""``run_job(job) -> RunResult``: the whole flow, used by the CLI, the job queue and the tests.

The stages, each a plain function over plain data in the module that owns it:

    load site   voar.inputs.load_inputs         site, camera, privacy, scene, problem
    baseline    voar.grid.baseline              the standard grid and its evaluation
    optimise    voar.optimize.search.optimise   greedy seed, islands (or greedy alone, or fewest photos)
    evaluate    voar.evaluate.evaluate_plan     repeats out, forbid-mode repair, evaluation
    route       voar.route.plan.plan_routes     the network's route and the grid's
    missions    voar.mission.model.build_mission, then voar.privacy.guard_mission (stowing, audit)
    outputs     voar.outputs                    summary, tables, files, report
    record      voar.store.RunStore.record      the run's row, last

Everything that can be wrong with the input is checked before any file is written.  A run
works in ``<store>/.partial-<run_id>/`` (its checkpoint lives there, so a killed run can be
resumed) and is renamed to ``<store>/<run_id>/`` only once every output is written; a stage
that fails after the search records the failure and leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from voar.camera import Camera
from voar.config import Job
from voar.errors import ConfigError, StoreError, VoarError
from voar.outputs import Flight
from voar.site import Site
from voar.versions import VERSIONED, package_versions  # noqa: F401  (re-exported: callers take them from here)

if TYPE_CHECKING:
    from contextlib import AbstractContextManager

    from voar.evaluate import Plan
    from voar.grid import Baseline
    from voar.inputs import Inputs
    from voar.optimize.island import IslandState

PARTIAL_PREFIX = ".partial-"


@dataclass(frozen=True)
class RunResult:
    """What a run produced: its id and directory, the site, the champion and its evaluation."""

    run_id: str
    run_dir: Path
    site: Site
    camera: Camera
    summary: dict
    poses: np.ndarray | None = None
    evaluation: Any = None
    timings_s: dict = field(default_factory=dict)


def run_job(
    job: Job,
    store_root: Path | None = None,
    progress: Callable[[int, int, Sequence[IslandState], float], object] | None = None,
    resume_dir: Path | None = None,
    say: Callable[[str], object] | None = None,
    sweep_id: str | None = None,
    run_id: str | None = None,
) -> RunResult:
    """Run a job end to end (see module docstring); ``resume_dir`` continues an interrupted run.

    ``sweep_id`` tags the run's row with the sweep it belongs to; ``run_id`` fixes its id
    (a sweep names its runs so that a re-run finds them), else a new one is made.
    """
    from voar import outputs
    from voar.evaluate import evaluate_plan
    from voar.grid import baseline
    from voar.inputs import grid_spec_for, load_inputs
    from voar.optimize.search import first_generation_poses, open_backend, optimise
    from voar.optimize.tiles import grid_for as tile_grid_for
    from voar.privacy import route_args
    from voar.report import write_report
    from voar.route.plan import check_reachable
    from voar.store import RunStore

    spec, started = job.spec, datetime.now(UTC)
    timings: dict[str, float] = {}
    clock = _stopwatch(timings)
    with clock("site"):
        inputs = load_inputs(job, say)
    with clock("grid"):
        base = baseline(inputs.site, inputs.camera, inputs.scene, grid_spec_for(job), spec)
    store = RunStore(Path(store_root if store_root is not None else spec.store.path))
    check_reachable(inputs.site, spec.route, spec.network, inputs.camera, route_args(inputs.privacy).get("avoid"))
    tile_grid_for(job, inputs.site, inputs.scene)  # a tile side too narrow is refused before any file is written
    with open_backend(job, inputs.scene, inputs.problem) as backend:
        run_id, work, resuming = _run_dir(job, store.root, resume_dir, run_id)
        search = optimise(
            job,
            inputs.site,
            inputs.camera,
            inputs.scene,
            inputs.problem,
            base.plan,
            grid_spec_for(job),
            backend,
            work,
            resuming,
            _fingerprint(job),
            progress,
            say,
        )
    timings.update(search.timings)
    try:
        with clock("evaluate"):
            plan = evaluate_plan(
                inputs.site,
                inputs.camera,
                inputs.scene,
                spec,
                search.problem.decode(search.result.champion),
                first_generation_poses(search),
                inputs.privacy,
                say,
            )
        flight = _fly(job, inputs, base, plan, run_id, work, clock)
    except VoarError as exc:
        store.record_failure(outputs.run_row(job, run_id, started, sweep_id=sweep_id), str(exc))
        shutil.rmtree(work, ignore_errors=True)
        raise
    summary = outputs.run_summary(job, run_id, started, inputs, base, search, plan, flight, work)
    with clock("outputs"):
        outputs.write_run_files(work, job, inputs, base, search, plan, flight)
    with clock("report"):
        summary["timings_s"] = _rounded(timings)
        write_report(work, None, summary, inputs.site, inputs.camera, job, plan.evaluation)
    summary["timings_s"] = _rounded(timings)
    outputs.write_summary(work, summary)
    run_dir = store.root / run_id
    os.replace(work, run_dir)
    summary["run_dir"] = str(run_dir)
    files = sorted(str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file())
    store.record(
        outputs.run_row(
            job,
            run_id,
            started,
            outputs.run_metrics(summary, search, flight),
            summary["timings_s"],
            files,
            sweep_id,
            stopped=search.result.stopped,
        ),
        outputs.run_tables(inputs, search, plan, flight),
    )
    return RunResult(
        run_id=run_id,
        run_dir=run_dir,
        site=inputs.site,
        camera=inputs.camera,
        summary=summary,
        poses=plan.poses,
        evaluation=plan.evaluation,
        timings_s=timings,
    )


def _fly(
    job: Job,
    inputs: Inputs,
    base: Baseline,
    plan: Plan,
    run_id: str,
    work: Path,
    clock: Callable[[str], AbstractContextManager[None]],
) -> Flight:
    """Route, mission (stowed and audited where there are private zones) and mission files."""
    from voar.mission.export import export_mission
    from voar.mission.model import build_mission
    from voar.privacy import guard_mission, route_args
    from voar.route.plan import plan_routes

    spec = job.spec
    with clock("route"):
        route, grid_route = plan_routes(inputs.site, plan.poses, base.plan.poses, spec, inputs.camera, route_args(inputs.privacy))
    with clock("privacy"):
        mission = build_mission(inputs.site, inputs.camera, plan.poses, route, spec.route, spec.mission, run_id, spec.name)
        mission, audit = guard_mission(inputs.site, inputs.camera, spec, mission, plan.poses, inputs.privacy)
    with clock("missions"):
        files, skipped = export_mission(mission, spec.mission, work / "missions")
    return Flight(route=route, grid_route=grid_route, mission=mission, audit=audit, files=files, skipped=skipped)


def _stopwatch(timings: dict[str, float]) -> Callable[[str], AbstractContextManager[None]]:
    """``with clock(name):`` adds the block's wall time to ``timings[name]``."""

    @contextlib.contextmanager
    def clock(name: str) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            timings[name] = timings.get(name, 0.0) + time.perf_counter() - t

    return clock


def _rounded(timings: dict[str, float]) -> dict[str, float]:
    return {k: round(v, 3) for k, v in timings.items()}


def _fingerprint(job: Job) -> str:
    """What a checkpoint must match to be resumed: the job's settings and VOAR's version."""
    from voar.optimize.archipelago import spec_fingerprint

    return spec_fingerprint(job.spec.model_dump_json(exclude={"store", "name", "description"}), package_versions()["voar"])


def new_run_id(name: str) -> str:
    """Sortable, unique run id: UTC time, job name, random suffix."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in name)[:40] or "job"
    return f"{stamp}-{safe}-{secrets.token_hex(3)}"


def _run_dir(job: Job, root: Path, resume_dir: Path | None, run_id: str | None = None) -> tuple[str, Path, bool]:
    """(run id, working directory, whether it resumes from a checkpoint there)."""
    if resume_dir is None and run_id is not None:
        if (root / run_id).exists():
            raise StoreError(f"Run {run_id} already has a folder in {root}: give another run id, or delete that folder to run it again.")
        partial = root / f"{PARTIAL_PREFIX}{run_id}"
        if (partial / "checkpoint.pkl").is_file():
            resume_dir = partial  # an interrupted attempt of this very run: continue it
        else:
            shutil.rmtree(partial, ignore_errors=True)
    if resume_dir is None:
        run_id = run_id or new_run_id(job.spec.name)
        work = root / f"{PARTIAL_PREFIX}{run_id}"
        work.mkdir(parents=True)
        (work / "job.toml").write_text(job.text, encoding="utf-8")
        (work / "overrides.json").write_text(json.dumps(list(job.overrides)), encoding="utf-8")
        return run_id, work, False
    work = Path(resume_dir)
    if not (work / "checkpoint.pkl").is_file():
        raise ConfigError(f"'{work}' holds no checkpoint to resume: give the .partial-<run id> directory of an interrupted run.")
    return work.name.removeprefix(PARTIAL_PREFIX), work, True
