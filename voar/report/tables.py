"""The tables a run is read by, as rows of text: on the terminal (``voar plan``) and in the report."""

from __future__ import annotations

OBJECTIVE_LABELS = {"thesis": "eq. 3.2", "coverage": "coverage objective", "reconstruction": "reconstruction objective"}


def comparison_rows(summary: dict, objective: str) -> list[tuple[str, str, str]]:
    """(measure, optimised network, standard grid) rows of a run's summary."""
    m, g = summary["metrics"], summary["grid"]["metrics"]
    rows = [
        ("photos", f"{m['photos']}", f"{g['photos']}"),
        ("coverage", f"{100 * m['coverage']:.1f}%", f"{100 * g['coverage']:.1f}%"),
        ("functional coverage", f"{100 * m['functional_coverage']:.1f}%", f"{100 * g['functional_coverage']:.1f}%"),
    ]
    if "wall_functional_coverage" in m:
        rows.append(("walls functional", f"{100 * m['wall_functional_coverage']:.1f}%", f"{100 * g['wall_functional_coverage']:.1f}%"))
    rows.append((f"score ({OBJECTIVE_LABELS[objective]})", f"{m['score']:.0f}", f"{g['score']:.0f}"))
    rows.append(("reconstructability", f"{100 * m['reconstructability']:.1f}%", f"{100 * g['reconstructability']:.1f}%"))
    if "wall_reconstructability" in m:
        rows.append(("walls reconstructable", f"{100 * m['wall_reconstructability']:.1f}%", f"{100 * g['wall_reconstructability']:.1f}%"))
    rows.append(("photos with a stereo partner", f"{100 * m['photos_with_partner']:.0f}%", f"{100 * g['photos_with_partner']:.0f}%"))
    rows.append(("median best GSD", f"{100 * m['median_gsd_m']:.2f} cm", f"{100 * g['median_gsd_m']:.2f} cm"))
    r, gr = summary["route"], summary["grid"]["route"]
    rows.append(("sorties", f"{r['sorties']}", f"{gr['sorties']}"))
    rows.append(("flight time", f"{r['flight_time_s'] / 60:.1f} min", f"{gr['flight_time_s'] / 60:.1f} min"))
    rows.append(("distance", f"{r['distance_m']:.0f} m", f"{gr['distance_m']:.0f} m"))
    rows.append(("min clearance", f"{r['min_clearance_m']:.1f} m", f"{gr['min_clearance_m']:.1f} m"))
    return rows
