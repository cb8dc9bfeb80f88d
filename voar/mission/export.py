"""Writing a mission in every requested format: one writer module per format.

A writer is ``write(mission, spec, out_dir) -> list[Path]``: it writes its files (one per
sortie where the format wants it) into ``out_dir`` and returns their paths, or raises
``MissionError`` when the format or autopilot cannot express the request.

Formats asked for by name (``mission.formats`` or ``--format``) must all succeed.  With none
asked for, every format is tried and one that cannot express the mission (DJI WPML for a
GoPro on a Phantom 2, Litchi in the AMSL frame) is skipped and its reason kept, so a plan
always gets every file that can be made for it.  ``export_mission`` builds everything in a
temporary folder and only then swaps it in, so a failed export leaves the previous
``missions/`` folder as it was.
"""

from __future__ import annotations

import importlib
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from voar.errors import MissionError
from voar.fileio import temp_dir

if TYPE_CHECKING:
    from voar.config import MissionSpec
    from voar.mission.model import Mission

#: Format -> (module, function).  The keys are ``mission.formats``' values.
SUFFIXES = {
    "waypoints": ".waypoints",
    "plan": ".plan",
    "wpml": ".kmz",
    "litchi": ".csv",
    "awm": ".awm",
    "kml": ".kml",
    "geojson": ".geojson",
}
WRITERS = {
    "waypoints": ("voar.mission.mavlink", "write_waypoints"),
    "plan": ("voar.mission.qgc_plan", "write_plan"),
    "wpml": ("voar.mission.wpml", "write_wpml"),
    "litchi": ("voar.mission.litchi", "write_litchi"),
    "awm": ("voar.mission.awm", "write_awm"),
    "kml": ("voar.mission.kml", "write_kml"),
    "geojson": ("voar.mission.kml", "write_geojson"),
}

MISSION_JSON = "mission.json"
#: Written beside the files when formats were skipped: which, and why.
SKIPPED_TXT = "SKIPPED.txt"


def write_formats(
    mission: Mission, spec: MissionSpec, out_dir: Path, formats: Sequence[str] | None = None
) -> tuple[list[Path], dict[str, str]]:
    """Write the formats into ``out_dir``; return the files written and ``{skipped format: reason}``.

    ``formats`` overrides ``spec.formats``; when both are None every format is tried and those
    that cannot express the mission are skipped.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    asked = spec.formats if formats is None else list(formats)
    names, strict = (list(WRITERS), False) if asked is None else (asked, True)
    written, skipped = [], {}
    for name in names:
        if name not in WRITERS:
            raise MissionError(f"Unknown mission format {name!r}: use one of {', '.join(WRITERS)}.")
        module, function = WRITERS[name]
        writer = getattr(importlib.import_module(module), function)
        # Each format is written apart first, so a writer that fails halfway leaves nothing.
        staging = temp_dir(f".{name}.", out_dir)
        try:
            files = writer(mission, spec, staging)
            for f in files:
                os.replace(f, out_dir / f.name)
            written += [out_dir / f.name for f in files]
        except MissionError as exc:
            if strict:
                raise
            skipped[name] = str(exc)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return written, skipped


def export_mission(
    mission: Mission, spec: MissionSpec, missions_dir: Path, formats: Sequence[str] | None = None
) -> tuple[list[Path], dict[str, str]]:
    """Replace ``missions_dir`` with ``mission.json`` plus the formats, atomically.

    With ``formats`` given, the files of the other formats already there are kept.  Returns the
    final paths of the files written and the skipped formats with their reasons.
    """
    missions_dir = Path(missions_dir)
    missions_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_dir(f".{missions_dir.name}.", missions_dir.parent)
    old = missions_dir.parent / f".{missions_dir.name}.old"
    try:
        if formats is not None and missions_dir.is_dir():
            # Rewriting some formats keeps the files of the others.
            redone = {SUFFIXES[f] for f in formats if f in SUFFIXES}
            for old_file in missions_dir.iterdir():
                if old_file.is_file() and old_file.suffix not in redone and old_file.name not in (MISSION_JSON, SKIPPED_TXT):
                    shutil.copy2(old_file, tmp / old_file.name)
        (tmp / MISSION_JSON).write_text(mission.to_json(), encoding="utf-8")
        files, skipped = write_formats(mission, spec, tmp, formats)
        written = [tmp / MISSION_JSON, *files]
        if skipped:
            lines = [f"{name}: {reason}" for name, reason in skipped.items()]
            (tmp / SKIPPED_TXT).write_text("Formats not written for this mission:\n" + "\n".join(lines) + "\n", encoding="utf-8")
            written.append(tmp / SKIPPED_TXT)
        if missions_dir.exists():
            os.replace(missions_dir, old)
        os.replace(tmp, missions_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return [missions_dir / p.relative_to(tmp) for p in written], skipped
