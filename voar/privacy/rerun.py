"""``voar audit RUN_ID``: a recorded run's flight audited again against its own private zones."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from voar.errors import PrivacyError, StoreError
from voar.privacy import audit_mission, privacy_setup

if TYPE_CHECKING:
    from voar.store.runstore import RunStore


def audit_run(store: RunStore, run_id: str) -> tuple[dict, Path]:
    """Audit a recorded run again from its job, network and mission; rewrite its privacy files.

    Returns (audit summary dict, privacy folder).  The zones are the run's own (its job text and
    ``--set`` overrides); a run planned without zones is a ``PrivacyError``.
    """
    from voar.config import job_from_text
    from voar.fileio import temp_dir
    from voar.inputs import camera_for, site_for
    from voar.mission.export import MISSION_JSON
    from voar.mission.model import Mission, local_footprints, sortie_paths
    from voar.poses import read_poses
    from voar.privacy.report import write_audit

    row = store.run(run_id)
    if row["status"] != "ok":
        raise StoreError(f"Run {run_id} failed ({row.get('error')}), so there is no flight to audit: plan the job again.")
    run_dir = store.run_dir(run_id)
    summary_path = run_dir / "summary.json"
    mission_path = run_dir / "missions" / MISSION_JSON
    if not summary_path.is_file() or not mission_path.is_file():
        raise StoreError(f"Run {run_id} has no summary.json or missions/{MISSION_JSON} in {run_dir}: plan the job again.")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    job = job_from_text(row["job_toml"], overrides=row.get("overrides") or [], base_dir=Path(summary.get("job_dir", run_dir)))
    if not job.spec.privacy.zones:
        raise PrivacyError(f"Run {run_id} was planned without privacy zones: add [[privacy.zones]] to the job and plan it again.")
    site = site_for(job)
    camera = camera_for(job)
    privacy = privacy_setup(job, site, camera)
    mission = Mission.load(mission_path)
    poses = read_poses(run_dir / "network.parquet", site.frame)
    audit = audit_mission(site, camera, job.spec, mission, poses, privacy.samples, privacy.zones, privacy.scene)
    paths = sortie_paths(mission, site.frame)
    target = run_dir / "privacy"
    tmp = temp_dir(".privacy.", run_dir)
    try:
        write_audit(tmp, site, audit, privacy.zones, paths, local_footprints(mission, site.frame), site.name)
        old = run_dir / ".privacy.old"
        if target.exists():
            target.rename(old)
        tmp.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return audit.summary(), target
