"""The report page: one HTML file with everything inside (plotly.js, figures, pictures, tables).

It makes no network request: plotly.js is embedded once, pictures are ``data:`` URIs, and no
font, map tile or MathJax is fetched.  The plotly.js is plotly's own gl3d bundle (scatter,
scatter3d, surface; MIT, ``plotly-gl3d.LICENSE``), the version the ``plotly`` package writes
figures for, at a third of the full bundle's 4.8 MB: the browser reads it in a third of the time.

Figures are drawn after the page has loaded, the 3D view last, so the text, tables and
pictures show at once; ``<body data-figures="drawn">`` says when every figure is drawn.
Sections carry ``id``s (``SECTIONS``) so a reader can link to them and the test can find them.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from importlib import resources
from typing import IO, TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import plotly.graph_objects as go

#: (id, title) of every section, in page order; a run without privacy zones omits "privacy", an
#: untiled one "tiles", one not simulated (``voar simulate``) "simulation".
SECTIONS = (
    ("summary", "Summary"),
    ("site", "Site"),
    ("plan3d", "3D plan"),
    ("qa", "Coverage check before flight"),
    ("comparison", "Optimised network and standard grid"),
    ("simulation", "The model a virtual survey gives, beside the baselines"),
    ("tiles", "Tiles and seams"),
    ("sorties", "Sorties"),
    ("privacy", "Privacy"),
    ("missions", "Mission files"),
    ("reproduce", "Reproducibility"),
)

#: What the aircraft must be set to for the MAVLink files (``voar.mission.mavlink``).
AIRCRAFT_SETTINGS = {
    "ardupilot": [
        ("WP_YAW_BEHAVIOR", "0", "never change yaw: otherwise the nose turns to each waypoint and undoes the planned heading"),
        ("MNT1_TYPE", "the gimbal's driver (e.g. 1 = Servo)", "with MNT1_PITCH_MIN / MNT1_PITCH_MAX covering the planned pitches"),
        ("CAM1_TYPE", "the camera trigger (e.g. 1 = Servo, 2 = Relay)", "so IMAGE_START_CAPTURE / DO_DIGICAM_CONTROL fire the shutter"),
        ("TERRAIN_ENABLE", "1", 'only for mission.frame = "terrain", with terrain data for the whole area on board'),
        ("take-off point", "the planned home", "relative altitudes and the landing point are measured from it"),
    ],
    "px4": [
        ("MIS_YAWMODE", "0", "each waypoint's heading is flown (otherwise the nose points at the next waypoint)"),
        ("MNT_MODE_IN", "4 (gimbal protocol v2), or 3 for mount-control", "and MNT_MODE_OUT for the gimbal hardware"),
        ("TRIG_*", "camera triggering set up", "so the mission's camera commands fire it"),
        ("take-off point", "the planned home", "relative altitudes and the landing point are measured from it"),
    ],
}

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d2530;background:#f4f6f8}
header{background:#1d3557;color:#fff;padding:18px 28px}header h1{margin:0 0 4px;font-size:22px}
header p{margin:2px 0;opacity:.85}nav{background:#fff;border-bottom:1px solid #d8dee4;padding:8px 28px;position:sticky;top:0;z-index:5}
nav a{margin-right:16px;color:#1d3557;text-decoration:none;font-size:14px}main{padding:8px 28px 40px;max-width:1400px}
section{background:#fff;border:1px solid #d8dee4;border-radius:6px;margin:18px 0;padding:14px 20px}
h2{font-size:18px;margin:4px 0 12px;color:#1d3557}table{border-collapse:collapse;font-size:14px;margin:6px 0 12px}
th,td{border-bottom:1px solid #e4e8ec;padding:4px 12px 4px 0;text-align:left;vertical-align:top}td.n{text-align:right;font-variant-numeric:tabular-nums}
th{color:#52606d;font-weight:600}img{max-width:100%;height:auto}pre{background:#f4f6f8;padding:10px;overflow:auto;font-size:12px}
.cards{display:flex;flex-wrap:wrap;gap:12px}.card{border:1px solid #e4e8ec;border-radius:6px;padding:8px 14px;min-width:150px}
.card b{display:block;font-size:20px;color:#1d3557}.note{color:#52606d;font-size:13px}.two{display:flex;flex-wrap:wrap;gap:16px}
.two>div{flex:1 1 480px}.figure{width:100%}
"""

#: Draws every ``.figure`` from its JSON once the page has loaded, the 3D ones last.
DRAW_FIGURES = """
window.addEventListener("load", () => setTimeout(async () => {
  const divs = [...document.querySelectorAll("div.figure")].sort((a, b) => a.dataset.order - b.dataset.order);
  for (const div of divs) {
    const spec = JSON.parse(document.getElementById(div.id + "-json").textContent);
    await Plotly.newPlot(div, spec.data, spec.layout, {displaylogo: false, responsive: true});
  }
  document.body.dataset.figures = "drawn";
}, 0));
"""


def plotly_js() -> str:
    return (resources.files("voar.report") / "plotly-gl3d.min.js").read_text(encoding="utf-8")


@dataclass
class Page:
    """Sections of the report as HTML fragments, in the order added."""

    title: str
    subtitle: list[str]
    sections: dict[str, str] = field(default_factory=dict)
    #: (id, title) of the sections this page may hold (a run's report: ``SECTIONS``).
    known: tuple = SECTIONS

    def add(self, section_id: str, body: str) -> None:
        self.sections[section_id] = body

    def html(self) -> str:
        titles = dict(self.known)
        nav = "".join(f'<a href="#{sid}">{html.escape(titles[sid])}</a>' for sid in self.sections)
        body = "".join(
            f'<section id="{sid}"><h2>{html.escape(titles[sid])}</h2>{fragment}</section>' for sid, fragment in self.sections.items()
        )
        subtitle = "".join(f"<p>{html.escape(line)}</p>" for line in self.subtitle)
        return (
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1"><title>{html.escape(self.title)}</title>'
            f"<style>{CSS}</style><script>{plotly_js()}</script></head><body>"
            f"<header><h1>{html.escape(self.title)}</h1>{subtitle}</header><nav>{nav}</nav><main>{body}</main>"
            f"<script>{DRAW_FIGURES}</script></body></html>"
        )


class _Savable(Protocol):
    """What ``figure_png`` needs of a matplotlib figure (this module does not import matplotlib)."""

    def savefig(self, fname: IO[bytes], *, format: str) -> None: ...


def figure(fig: go.Figure | None, div_id: str, order: int = 0) -> str:
    """A plotly figure as an empty ``div`` and its JSON, drawn by ``DRAW_FIGURES`` in ``order``."""
    if fig is None:
        return ""
    # "</" would end the script element early.
    spec = fig.to_json().replace("</", "<\\/")
    height = fig.layout.height or 450
    return (
        f'<div id="{div_id}" class="figure" data-order="{order}" style="height:{height}px"></div>'
        f'<script type="application/json" id="{div_id}-json">{spec}</script>'
    )


def picture(png: bytes | None, alt: str) -> str:
    """A PNG as an ``<img>`` with a ``data:`` URI (nothing fetched)."""
    if not png:
        return ""
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def figure_png(fig: _Savable) -> bytes:
    """A matplotlib figure as PNG bytes."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def table(header: list[str], rows: list[list], numeric: set[int] | frozenset[int] = frozenset()) -> str:
    """An HTML table; cells are escaped, columns in ``numeric`` right-aligned."""
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="n">{html.escape(str(c))}</td>' if k in numeric else f"<td>{html.escape(str(c))}</td>" for k, c in enumerate(row)
        )
        + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def cards(items: list[tuple[str, str]]) -> str:
    return '<div class="cards">' + "".join(f'<div class="card"><b>{html.escape(v)}</b>{html.escape(k)}</div>' for k, v in items) + "</div>"


def paragraph(text: str, css: str = "") -> str:
    return f'<p class="{css}">{html.escape(text)}</p>' if css else f"<p>{html.escape(text)}</p>"


def preformatted(text: str) -> str:
    return f"<pre>{html.escape(text)}</pre>"
