"""The tables a run is read by, as rows of text: on the terminal (``voar plan``) and in the report."""

from __future__ import annotations

OBJECTIVE_LABELS = {"thesis": "eq. 3.2", "coverage": "coverage objective", "reconstruction": "reconstruction objective"}


#: How a run's first line names the objective it optimised.
OBJECTIVE_NAMES = {
    "thesis": "the thesis objective (eq. 3.2)",
    "coverage": "the coverage objective",
    "reconstruction": "the reconstruction objective",
}
#: The reconstruction objective's surface classes: metric prefix, label.
SURFACE_CLASSES = (("ground", "ground"), ("roof", "roofs"), ("wall", "walls"))


def _pct(v: float) -> str:
    return f"{100 * v:.1f}%"


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f} cm"


def objective_line(summary: dict, objective: str) -> str:
    """The sentence a run leads with: the objective it optimised and what that gives, beside
    functional coverage: under the reconstruction objective, the surface it predicts a model
    holds, per class (ground, roofs, walls)."""
    m = summary["metrics"]
    said = f"{OBJECTIVE_NAMES[objective]}, score {m['score']:.0f} (grid {summary['grid']['metrics']['score']:.0f})"
    if objective == "reconstruction":
        parts = [f"{label} {_pct(m[f'{key}_reconstructability'])}" for key, label in SURFACE_CLASSES if f"{key}_reconstructability" in m]
        said += ": predicted reconstructable " + ", ".join(parts)
    return f"{said}; functional coverage {_pct(m['functional_coverage'])}"


def stop_phrase(optimizer: dict) -> str:
    """Why the search ended, in words (``summary["optimizer"]``)."""
    stopped = optimizer["stopped"]
    if stopped == "stall" and "stall_tolerance" in optimizer:
        return f"stopped: the score gained at most {100 * optimizer['stall_tolerance']:g}% in {optimizer['stall_generations']} generations"
    if stopped == "stall":
        return "stopped: the score stopped gaining"
    if stopped == "time budget" and "time_budget_s" in optimizer:
        return f"stopped at the time budget of {optimizer['time_budget_s']:g} s"
    if stopped == "generations":
        return "ran to the generation cap"
    return stopped


def objective_rows(summary: dict, objective: str) -> list[tuple[str, str, str]]:
    """(measure, optimised network, standard grid): the objective's score and what it predicts
    (per surface class under the reconstruction objective), then functional coverage."""
    m, g = summary["metrics"], summary["grid"]["metrics"]
    rows = [(f"score ({OBJECTIVE_LABELS[objective]})", f"{m['score']:.0f}", f"{g['score']:.0f}")]
    if objective == "reconstruction":
        for key, label in SURFACE_CLASSES:
            name = f"{key}_reconstructability"
            if name in m:
                rows.append((f"{label} reconstructable", _pct(m[name]), _pct(g[name])))
            name = f"{key}_predicted_error_m"
            if name in m:
                rows.append((f"{label} predicted error, median", _cm(m.get(name)), _cm(g.get(name))))
    rows.append(("functional coverage", _pct(m["functional_coverage"]), _pct(g["functional_coverage"])))
    return rows


def comparison_rows(summary: dict, objective: str) -> list[tuple[str, str, str]]:
    """(measure, optimised network, standard grid) rows of a run's summary, led by the
    objective the run optimised (``objective_rows``)."""
    m, g = summary["metrics"], summary["grid"]["metrics"]
    rows = objective_rows(summary, objective)
    rows.append(("photos", f"{m['photos']}", f"{g['photos']}"))
    rows.append(("coverage", _pct(m["coverage"]), _pct(g["coverage"])))
    if "wall_functional_coverage" in m:
        rows.append(("walls functional", _pct(m["wall_functional_coverage"]), _pct(g["wall_functional_coverage"])))
    rows.append(("reconstructability", _pct(m["reconstructability"]), _pct(g["reconstructability"])))
    if objective != "reconstruction" and "wall_reconstructability" in m:
        rows.append(("walls reconstructable", _pct(m["wall_reconstructability"]), _pct(g["wall_reconstructability"])))
    rows.append(("photos with a stereo partner", f"{100 * m['photos_with_partner']:.0f}%", f"{100 * g['photos_with_partner']:.0f}%"))
    rows.append(("median best GSD", f"{100 * m['median_gsd_m']:.2f} cm", f"{100 * g['median_gsd_m']:.2f} cm"))
    for key, label in SURFACE_CLASSES:
        name = f"{key}_median_gsd_m"
        if name in m and name in g:
            rows.append((f"  {label}", f"{100 * m[name]:.2f} cm", f"{100 * g[name]:.2f} cm"))
    r, gr = summary["route"], summary["grid"]["route"]
    rows.append(("sorties", f"{r['sorties']}", f"{gr['sorties']}"))
    rows.append(("flight time", f"{r['flight_time_s'] / 60:.1f} min", f"{gr['flight_time_s'] / 60:.1f} min"))
    rows.append(("distance", f"{r['distance_m']:.0f} m", f"{gr['distance_m']:.0f} m"))
    rows.append(("min clearance", f"{r['min_clearance_m']:.1f} m", f"{gr['min_clearance_m']:.1f} m"))
    return rows
