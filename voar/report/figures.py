"""The report's interactive figures (plotly) and the worst spots of the coverage check.

Figures: the 3D plan, convergence, photos curve, in local metres from the terrain grid's
south-west node, so hover texts stay short.  Only traces of plotly's gl3d bundle are used
(``voar.report.page``); no WebGL trace where an SVG one does, as a headless browser or an old
laptop may have no GPU; the 3D scene is WebGL by nature.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import plotly.graph_objects as go

from voar.kernels.reference import camera_axes
from voar.site.samples import KIND_NAMES

if TYPE_CHECKING:
    import pyarrow as pa

    from voar.camera import Camera
    from voar.site import Site

#: The 3D terrain is strided to at most this many nodes a side (a 300 x 300 DSM is 90 k quads).
SURFACE_NODES = 120
#: Frustum rays are drawn this far, as a share of the camera's height above the ground.
FRUSTUM_REACH = 0.35
#: Worst spots: squares of this side (m) holding samples under ``min_views``.
SPOT_M = 10.0


def plan_3d(
    site: Site, camera: Camera, poses: np.ndarray, paths: list[np.ndarray], home: np.ndarray, sortie_labels: list[str]
) -> go.Figure:
    """Terrain, camera frusta and markers, every sortie's route and home, to turn and zoom."""
    t = site.terrain
    origin = np.array([t.bounds_m[0], t.bounds_m[1], 0.0])
    step = max(1, math.ceil(max(t.shape) / SURFACE_NODES))
    rows = np.unique(np.append(np.arange(0, t.shape[0], step), t.shape[0] - 1))
    cols = np.unique(np.append(np.arange(0, t.shape[1], step), t.shape[1] - 1))
    z = t.heights_m[np.ix_(rows, cols)]
    fig = go.Figure()
    fig.add_trace(
        go.Surface(
            x=t.xs_m[cols] - origin[0],
            y=t.ys_m[rows] - origin[1],
            z=z,
            colorscale="Earth",
            showscale=False,
            name="terrain",
            hovertemplate="%{x:.0f} m E, %{y:.0f} m N, %{z:.1f} m<extra>terrain</extra>",
            lighting={"ambient": 0.7, "diffuse": 0.6},
            opacity=1.0,
        )
    )
    ground = t.height_at(poses[:, 0], poses[:, 1])
    agl = poses[:, 2] - ground
    fig.add_trace(_frusta(camera, poses, agl, origin))
    fig.add_trace(
        go.Scatter3d(
            x=poses[:, 0] - origin[0],
            y=poses[:, 1] - origin[1],
            z=poses[:, 2],
            mode="markers",
            name="cameras",
            marker={"size": 4, "color": agl, "colorscale": "Viridis", "colorbar": {"title": "m above<br>ground", "len": 0.5}},
            text=[f"photo {i}: {a:.1f} m above ground, heading {p[3]:.0f}°, pitch {p[4]:.0f}°" for i, (p, a) in enumerate(zip(poses, agl))],
            hovertemplate="%{text}<extra></extra>",
        )
    )
    for path, label in zip(paths, sortie_labels):
        fig.add_trace(
            go.Scatter3d(
                x=path[:, 0] - origin[0],
                y=path[:, 1] - origin[1],
                z=path[:, 2],
                mode="lines",
                name=label,
                line={"width": 4},
                hoverinfo="name",
            )
        )
    fig.add_trace(
        go.Scatter3d(
            x=[home[0] - origin[0]],
            y=[home[1] - origin[1]],
            z=[home[2]],
            mode="markers",
            name="home",
            marker={"size": 7, "symbol": "diamond", "color": "gold", "line": {"color": "black", "width": 1}},
            hovertemplate="home (take-off and landing)<extra></extra>",
        )
    )
    span = np.array([t.bounds_m[2] - t.bounds_m[0], t.bounds_m[3] - t.bounds_m[1]])
    height = max(float(poses[:, 2].max()) - float(t.heights_m.min()), 1.0)
    # Heights drawn at least a fifth of the site's width, so low relief stays readable.
    ratio = np.array([span[0], span[1], max(height, 0.2 * span.max())]) / span.max()
    fig.update_layout(
        scene={
            "xaxis_title": f"east of {origin[0]:,.0f} (m)",
            "yaxis_title": f"north of {origin[1]:,.0f} (m)",
            "zaxis_title": "height (m)",
            "zaxis": {"range": [float(t.heights_m.min()) - 1.0, float(max(poses[:, 2].max(), t.heights_m.max())) + 2.0]},
            "aspectmode": "manual",
            "aspectratio": dict(zip("xyz", ratio.tolist())),
            "camera": {"eye": {"x": 0.9, "y": -1.2, "z": 0.8}},
        },
        margin={"l": 0, "r": 0, "t": 30, "b": 0},
        height=640,
        legend={"x": 0.01, "y": 0.98},
        title={"text": f"{len(poses)} photos, {len(paths)} sorties: drag to turn, scroll to zoom, hover for details", "font": {"size": 13}},
    )
    return fig


def _frusta(camera: Camera, poses: np.ndarray, agl: np.ndarray, origin: np.ndarray) -> go.Mesh3d:
    """Every photo's view as a see-through pyramid (apex at the camera), one mesh for all.

    A mesh starts faster than the same edges drawn as a line trace (0.6 s against 1.0 s for the
    demo's 80 photos where WebGL runs in software).
    """
    tan_h = math.tan(math.radians(camera.hfov_deg) / 2.0)
    tan_v = math.tan(math.radians(camera.vfov_deg) / 2.0)
    corners = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    vertices: list = []
    faces: list = []
    for pose, height in zip(poses, agl):
        forward, right, up = camera_axes(float(pose[3]), float(pose[4]))
        reach = FRUSTUM_REACH * max(float(height), 2.0)
        apex = len(vertices)
        vertices.append(pose[:3])
        vertices += [pose[:3] + reach * (forward + sx * tan_h * right + sy * tan_v * up) for sx, sy in corners]
        faces += [(apex, apex + 1 + k, apex + 1 + (k + 1) % 4) for k in range(4)]
    v, f = np.array(vertices) - origin, np.array(faces)
    return go.Mesh3d(
        x=v[:, 0],
        y=v[:, 1],
        z=v[:, 2],
        i=f[:, 0],
        j=f[:, 1],
        k=f[:, 2],
        name="views",
        color="rgb(40,40,40)",
        opacity=0.22,
        flatshading=True,
        hoverinfo="skip",
        showlegend=True,
    )


def worst_spots(site: Site, views: np.ndarray, min_views: int, count: int = 10) -> list[dict]:
    """The ``count`` squares of ``SPOT_M`` holding the most under-viewed surface area, worst first."""
    s = site.samples
    weak = np.nonzero(views < min_views)[0]
    if weak.size == 0:
        return []
    key = np.floor(s.xyz[weak, :2] / SPOT_M).astype(np.int64)
    squares, which = np.unique(key, axis=0, return_inverse=True)
    which = which.ravel()
    area = np.bincount(which, weights=s.area_m2[weak], minlength=len(squares))
    spots = []
    for k in np.argsort(-area, kind="stable")[:count]:
        members = weak[which == k]
        x, y = np.average(s.xyz[members, :2], axis=0, weights=s.area_m2[members])
        lon, lat = site.frame.to_lonlat(x, y)
        kinds = np.bincount(s.kind[members], minlength=len(KIND_NAMES))
        spots.append(
            {
                "lat": float(lat),
                "lon": float(lon),
                "area_m2": float(area[k]),
                "samples": int(members.size),
                "fewest_views": int(views[members].min()),
                "kinds": ", ".join(f"{KIND_NAMES[i]} {n}" for i, n in enumerate(kinds) if n),
            }
        )
    return spots


def convergence(history: pa.Table | None, objective: str = "") -> go.Figure | None:
    """The score the search optimised, of every island's best network, per generation
    (``history.parquet``'s ``best``); ``objective`` names it on the axis."""
    if history is None or history.num_rows == 0:
        return None
    data = history.to_pydict()
    fig = go.Figure()
    islands = sorted(set(data["island"]))
    for island in islands:
        at = [i for i, v in enumerate(data["island"]) if v == island]
        fig.add_trace(
            go.Scatter(
                x=[data["generation"][i] for i in at],
                y=[data["best"][i] for i in at],
                mode="lines",
                name=f"island {island}",
            )
        )
    fig.update_layout(
        height=340,
        margin={"l": 10, "r": 10, "t": 30, "b": 10},
        xaxis_title="generation",
        yaxis_title=f"best score ({objective})" if objective else "best score",
        title={"text": "convergence", "font": {"size": 13}},
    )
    return fig


def photos_curve(photos: dict | None) -> go.Figure | None:
    """Functional coverage against photos: every network the search scored (greedy, optimised)
    and the standard grids, with the target."""
    if not photos:
        return None
    fig = go.Figure()
    points = [*photos.get("curve", []), *({**g, "source": "standard grid"} for g in photos.get("grid_curve", []))]
    for source in dict.fromkeys(p["source"] for p in points):
        mine = sorted((p for p in points if p["source"] == source), key=lambda p: p["photos"])
        fig.add_trace(
            go.Scatter(x=[p["photos"] for p in mine], y=[100 * p["functional_coverage"] for p in mine], mode="lines+markers", name=source)
        )
    fig.add_hline(y=100 * photos["target_fc"], line_dash="dot", annotation_text="target")
    fig.update_layout(
        height=340,
        margin={"l": 10, "r": 10, "t": 30, "b": 10},
        xaxis_title="photos",
        yaxis_title="functional coverage (%)",
        title={"text": "functional coverage against photos", "font": {"size": 13}},
    )
    return fig
