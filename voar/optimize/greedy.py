"""Lazy greedy construction of a camera network over a lattice of candidate poses.

The textbook baseline for coverage problems: start from no photo and add, one at a time, the
candidate whose addition raises the job's objective most (its exact marginal gain, from the
same kernels the optimiser scores with).  Gains are kept in a priority queue (the lazy greedy,
"CELF" in Leskovec et al. 2007).  None of VOAR's objectives is submodular (a sample's third
view earns more than its second; a photo's first partner makes pairs), so a stale gain is no
upper bound: every candidate sharing samples with the photo just chosen is scored again before
the next choice.  The others keep their gains exactly under the count-based objectives (so the
lazy greedy chooses as the plain one does); under the reconstruction objective the photo
terms, spread over one photo more, move every gain a little, and a gain is scored again when
it reaches the top of the queue stale.

The lattice (``candidate_lattice``): height levels within the job's bounds, a factor
``LEVEL_RATIO`` apart; at each level positions over the AOI and its margin at ``NADIR_STEP``
(obliques ``OBLIQUE_STEP``) of the footprint's short side; nadir photos, and where the gimbal may tilt, obliques at
``OBLIQUE_PITCHES`` on ``YAWS`` headings plus the AOI's edge directions; and for sites with
walls, photos looking at wall samples along their normals.  Candidate visibility is computed
once by the visibility kernel (threads: it releases the GIL) and kept as one CSR table.

Survey scale: every step costs what the chosen photo touches, not what the network holds.
The network grows in place (``GrowingNetwork``: no copy of the site's counts per photo, no
table of every pair of photos, partner counts kept as photos are added), a gain walks only the
photos sharing samples with its candidate, the candidates to score again come from the
inverse table, and the finished network is scored once.  Measured on the tiled Minnesota
terrain (``benchmarks/terrain.py``), the gains scored per photo stay about constant from 64 to
1,000 photos.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.grid import longest_edge_angle_deg
from voar.kernels import reconstruction as rc
from voar.kernels._jit import jit
from voar.kernels.evaluator import Evaluator
from voar.kernels.fitness import (
    OBJECTIVE_COVERAGE,
    OBJECTIVE_RECONSTRUCTION,
    SCORE_SCALE,
    add_views,
    coverage_metrics,
    fixed_term,
    sample_score,
)
from voar.kernels.parallax import any_close, close_pairs, component_of, redundant_views
from voar.kernels.reconstruction import camera_sky
from voar.kernels.visibility import camera_axes, camera_views, shared_centre_views
from voar.optimize.problem import AGL, PITCH, YAW, Problem, X, Y
from voar.site.samples import KIND_WALL

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.kernels.evaluator import NetworkState
    from voar.kernels.scene import Scene
    from voar.site import Site

#: A queue entry of ``greedy``: (-gain, -coverage gain, candidate, round scored, version).
_Entry = tuple[float, float, int, int, np.int64]

#: Height levels from the ceiling down, each this factor lower, while within the bounds.
LEVEL_RATIO = 1.5
#: Positions at each level these shares of the nadir footprint's short side apart: nadir
#: neighbours overlap by 65 %, so each has stereo partners at its own height (the
#: reconstruction objective's greedy reached 60 % of the GA's score from a lattice as coarse
#: as the obliques' and 98 % from this one, on the demo).
NADIR_STEP = 0.35
OBLIQUE_STEP = 0.7
OBLIQUE_PITCHES = (-60.0, -45.0)
#: Oblique headings (a multiple of 4 keeps the AOI's edge directions among them).
YAWS = 8
#: Wall candidates: one per this many metres of wall (thinned on a grid), per height level.
WALL_SPACING_M = 6.0
#: Most candidates a lattice holds (their visibility and the queue stay within memory and seconds).
MAX_CANDIDATES = 60_000
WALL_PITCH_DEG = -30.0


@dataclass(frozen=True)
class Candidates:
    """Candidate poses and what each sees, as a CSR table.

    Attributes
    ----------
    genomes : (m, 5) float64
        Candidates in genome form (x, y, height above ground, yaw, pitch).
    poses : (m, 5) float64
        The same decoded (absolute height, the site heading where the job fixes one).
    indptr : (m + 1,) int64
        Candidate c sees samples ``index[indptr[c]:indptr[c + 1]]``.
    index : int32, sector : int8
        Seen samples and azimuth sectors, candidate after candidate.
    surface_views : (m,) int64, depth_m : (m,) float64
        Surface samples (positive weight) each candidate sees and their mean distance, as
        the reconstruction objective's photo tables hold them (else 0).  A candidate's
        distances enter that objective only through this mean, so they are not kept.
    sky : (m,) int32
        Sky rays of each candidate (reconstruction objective; else 0).
    """

    genomes: np.ndarray
    poses: np.ndarray
    indptr: np.ndarray
    index: np.ndarray
    sector: np.ndarray
    surface_views: np.ndarray
    depth_m: np.ndarray
    sky: np.ndarray

    @property
    def m(self) -> int:
        return int(self.genomes.shape[0])

    @property
    def nbytes(self) -> int:
        arrays = (self.genomes, self.poses, self.indptr, self.index, self.sector, self.surface_views, self.depth_m, self.sky)
        return sum(a.nbytes for a in arrays)


def height_levels(problem: Problem) -> npt.NDArray[np.float64]:
    """Heights above ground from the ceiling down, LEVEL_RATIO apart, within the bounds."""
    lo, hi = float(problem.lower[AGL]), float(problem.upper[AGL])
    levels = [hi]
    while levels[-1] / LEVEL_RATIO >= lo:
        levels.append(levels[-1] / LEVEL_RATIO)
    if lo < hi and len(levels) == 1:
        levels.append(lo)
    return np.array(levels)


def candidate_lattice(site: Site, camera: Camera, problem: Problem, max_candidates: int = MAX_CANDIDATES) -> npt.NDArray[np.float64]:
    """(m, 5) candidate genomes: the lattice of the module docstring, inside the bounds.

    On a site too large for the lattice's spacing (jacksboro-srtm's 8 km square would take 11
    million), the positions are spread further apart, all by one factor, until at most
    ``max_candidates`` remain; wall photos take at most a quarter of them.
    """
    pitch_lo, pitch_hi = float(problem.lower[PITCH]), float(problem.upper[PITCH])
    pitches = [p for p in (-90.0, *OBLIQUE_PITCHES) if pitch_lo <= p <= pitch_hi] or [pitch_hi]
    edge = longest_edge_angle_deg(site.aoi_local)
    # Oblique headings start at the AOI's longest edge, so they hold its four edge directions.
    yaws = np.mod(edge + np.arange(YAWS) * 360.0 / YAWS, 360.0)
    # A nadir footprint repeats every half turn: along the edge and across it (one heading
    # where the job fixes the nadir photos' yaw).
    nadir_yaws = [edge] if not problem.free[YAW] else np.mod([edge, edge + 90.0], 360.0)
    tan_short = math.tan(math.radians(min(camera.hfov_deg, camera.vfov_deg)) / 2.0)
    walls = np.zeros((0, 5))
    if pitch_lo <= WALL_PITCH_DEG <= pitch_hi or pitch_hi > -80.0:
        walls = _wall_candidates(site, problem, max(min(WALL_PITCH_DEG, pitch_hi), pitch_lo))
        quota = max(max_candidates // 4, 1)
        if walls.shape[0] > quota:
            walls = walls[:: math.ceil(walls.shape[0] / quota)]
    scale = 1.0
    while True:
        out = []
        for h in height_levels(problem):
            for p in pitches:
                step = scale * max((NADIR_STEP if p <= -80.0 else OBLIQUE_STEP) * 2.0 * h * tan_short, 1.0)
                gx, gy = (
                    a.ravel()
                    for a in np.meshgrid(_axis(problem.lower[X], problem.upper[X], step), _axis(problem.lower[Y], problem.upper[Y], step))
                )
                for yaw in nadir_yaws if p <= -80.0 else yaws:
                    out.append(np.column_stack([gx, gy, np.full(gx.size, h), np.full(gx.size, yaw), np.full(gx.size, p)]))
        out.append(walls)
        total = sum(g.shape[0] for g in out)
        if total <= max_candidates:
            break
        # Positions go as 1 / step^2.
        scale *= 1.02 * math.sqrt((total - walls.shape[0]) / max(max_candidates - walls.shape[0], 1))
    genomes = np.concatenate([g for g in out if g.size]) if total else np.zeros((0, 5))
    # Cameras stand only over terrain the raster knows.
    inside = np.all((genomes >= problem.lower) & (genomes <= problem.upper), axis=1) & problem.over_known(genomes)
    return np.ascontiguousarray(genomes[inside])


def _axis(lo: float, hi: float, step: float) -> npt.NDArray[np.float64]:
    """Positions from lo to hi about ``step`` apart, centred."""
    n = max(int(math.floor((hi - lo) / step)) + 1, 1)
    return np.linspace(lo, hi, n + 1)[:-1] + (hi - lo) / (2 * n) if n > 1 else np.array([(lo + hi) / 2.0])


def _wall_candidates(site: Site, problem: Problem, pitch: float) -> npt.NDArray[np.float64]:
    """Photos facing wall samples along their normals, from each height level that frames them."""
    s = site.samples
    wall = np.flatnonzero(s.kind == KIND_WALL)
    if wall.size == 0:
        return np.zeros((0, 5))
    xyz, normal = s.xyz[wall], s.normal[wall]
    # One sample per WALL_SPACING_M cell and facing (quarter of the compass), the first found.
    facing = np.floor(np.mod(np.degrees(np.arctan2(normal[:, 0], normal[:, 1])) + 45.0, 360.0) / 90.0).astype(int)
    cell = np.floor(xyz[:, :2] / WALL_SPACING_M).astype(np.int64)
    _, keep = np.unique(np.column_stack([cell, facing]), axis=0, return_index=True)
    xyz, normal = xyz[keep], normal[keep]
    out = []
    t = site.terrain
    for h in height_levels(problem):
        # The camera stands out along the normal so that it looks down at ``pitch`` onto the sample.
        ground = t.height_at(xyz[:, 0], xyz[:, 1])
        rise = np.maximum(ground + h - xyz[:, 2], 1.0)
        run = rise / math.tan(math.radians(-pitch))
        cx, cy = xyz[:, 0] + normal[:, 0] * run, xyz[:, 1] + normal[:, 1] * run
        yaw = np.mod(np.degrees(np.arctan2(-normal[:, 0], -normal[:, 1])), 360.0)
        inside = (cx >= problem.lower[X]) & (cx <= problem.upper[X]) & (cy >= problem.lower[Y]) & (cy <= problem.upper[Y])
        if not inside.any():
            continue
        agl = xyz[inside, 2] + rise[inside] - t.height_at(cx[inside], cy[inside])
        out.append(np.column_stack([cx[inside], cy[inside], agl, yaw[inside], np.full(inside.sum(), pitch)]))
    return np.concatenate(out) if out else np.zeros((0, 5))


def candidate_views(scene: Scene, problem: Problem, genomes: npt.NDArray[np.float64], threads: int = 1) -> Candidates:
    """Every candidate's visibility, computed once (threads: the kernel releases the GIL).

    Genomes that decode to one pose (a nadir photo's yaw where the job fixes the heading) are
    kept once, so no network of candidates holds a photo twice.
    """
    poses = problem.decode(genomes) if genomes.size else np.zeros((0, 5))
    _, first = np.unique(poses, axis=0, return_index=True)
    keep = np.sort(first)
    genomes, poses = np.ascontiguousarray(genomes[keep]), np.ascontiguousarray(poses[keep])
    pairs = scene.objective == OBJECTIVE_RECONSTRUCTION
    # Candidates at one spot (a lattice position's headings and pitches) share their lines of
    # sight: each spot's are walked once.
    _, spot, per_spot = np.unique(poses[:, :3], axis=0, return_inverse=True, return_counts=True)
    spot = spot.ravel()
    members = np.split(np.argsort(spot, kind="stable"), np.cumsum(per_spot)[:-1]) if len(poses) else []

    weight = scene.weight

    def one_spot(ks: npt.NDArray[np.intp]) -> list[tuple[npt.NDArray[np.int32], npt.NDArray[np.int8], int, float, int]]:
        cams = shared_centre_views(scene, poses[ks]) if len(ks) > 1 else [camera_views(scene, poses[ks[0]])]
        out = []
        for k, cam in zip(ks, cams):
            n_surface, depth = 0, 0.0
            if pairs:
                # As the objective's photo tables take them (``PairState.add``), bit for bit.
                surface = weight[cam.index] > 0
                n_surface = int(surface.sum())
                depth = float(cam.dist_m[surface].mean()) if n_surface else 0.0
            # Only what the table keeps outlives the spot: the distances are dropped here.
            out.append((cam.index, cam.sector, n_surface, depth, camera_sky(scene, poses[k]) if pairs else 0))
        return out

    if threads > 1 and len(members) > 1:
        with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="voar-greedy") as pool:
            by_spot = list(pool.map(one_spot, members))
    else:
        by_spot = [one_spot(ks) for ks in members]
    found: list[Any] = [None] * len(poses)
    for ks, views in zip(members, by_spot):
        for k, item in zip(ks, views):
            found[k] = item
    del by_spot
    counts = np.array([item[0].shape[0] for item in found], np.int64)
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    index = np.empty(int(indptr[-1]), np.int32)
    sector = np.empty(int(indptr[-1]), np.int8)
    # Filled in place, each spot's arrays released as they are copied, so the table and
    # the per-camera arrays are not all held at once.
    for k in range(len(found)):
        index[indptr[k] : indptr[k + 1]] = found[k][0]
        sector[indptr[k] : indptr[k + 1]] = found[k][1]
        found[k] = found[k][2:]
    return Candidates(
        genomes=genomes,
        poses=poses,
        indptr=indptr,
        index=index,
        sector=sector,
        surface_views=np.array([item[0] for item in found], np.int64),
        depth_m=np.array([item[1] for item in found], np.float64),
        sky=np.array([item[2] for item in found], np.int32),
    )


@jit
def _gain_fixed(
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    more_redundant: npt.NDArray[np.int32],
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
) -> np.int64:
    """Change of ``score_fixed`` if one camera seeing ``index`` were added; where
    ``more_redundant`` is non-empty its view of sample i adds 1 - more_redundant[i] effective
    views (0, or less where it joins two groups of alike views), else 1."""
    gain = np.int64(0)
    counted = more_redundant.shape[0] > 0
    for k in range(index.shape[0]):
        i = index[k]
        w = weight[i]
        if w == 0.0:
            continue
        v = views[i]
        occ = occupied[i]
        grown = occ + 1 if sector_counts[i, sector[k]] == 0 else occ
        added = 1 - more_redundant[i] if counted else 1
        gain += fixed_term(sample_score(w, v + added, grown, min_views, views_cap, objective, n_sectors))
        gain -= fixed_term(sample_score(w, v, occ, min_views, views_cap, objective, n_sectors))
    return gain


@jit
def view_gain(
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
) -> float:
    """Exact change of a count-based objective (``fitness.score``, its rounded terms) if one camera were added."""
    every_view_counts = np.zeros(0, np.int32)
    return (
        _gain_fixed(index, sector, every_view_counts, views, sector_counts, occupied, weight, min_views, views_cap, objective, n_sectors)
        / SCORE_SCALE
    )


@jit
def view_gain_adding(
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    more_redundant: npt.NDArray[np.int32],
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
) -> float:
    """``view_gain`` of a camera some of whose views add no parallax (``_gain_fixed``)."""
    return (
        _gain_fixed(index, sector, more_redundant, views, sector_counts, occupied, weight, min_views, views_cap, objective, n_sectors)
        / SCORE_SCALE
    )


@jit
def view_gains(
    ks: npt.NDArray[np.integer],
    indptr: npt.NDArray[np.int64],
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
    cand_pos: npt.NDArray[np.float64],
    chosen_pos: npt.NDArray[np.float64],
    radius: float,
    gain: npt.NDArray[np.float64],
    cover: npt.NDArray[np.float64],
    near: npt.NDArray[np.int8],
) -> None:
    """``view_gain`` of candidates ``ks`` under the objective and the coverage objective, into
    gain[t] and cover[t]; near[t] = 1 (gains left unset) where a candidate lies closer than
    ``radius`` to a chosen photo (``chosen_pos``), whose views it may repeat."""
    r2 = radius * radius
    every_view_counts = np.zeros(0, np.int32)
    for t in range(ks.shape[0]):
        k = ks[t]
        near[t] = 0
        for q in range(chosen_pos.shape[0]):
            dx = cand_pos[k, 0] - chosen_pos[q, 0]
            dy = cand_pos[k, 1] - chosen_pos[q, 1]
            dz = cand_pos[k, 2] - chosen_pos[q, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                near[t] = 1
                break
        if near[t]:
            continue
        seen, sectors = index[indptr[k] : indptr[k + 1]], sector[indptr[k] : indptr[k + 1]]
        cover[t] = (
            _gain_fixed(
                seen,
                sectors,
                every_view_counts,
                views,
                sector_counts,
                occupied,
                weight,
                min_views,
                views_cap,
                OBJECTIVE_COVERAGE,
                n_sectors,
            )
            / SCORE_SCALE
        )
        if objective == OBJECTIVE_COVERAGE:
            gain[t] = cover[t]
        else:
            gain[t] = (
                _gain_fixed(
                    seen, sectors, every_view_counts, views, sector_counts, occupied, weight, min_views, views_cap, objective, n_sectors
                )
                / SCORE_SCALE
            )


@jit
def _pair_gain_core(
    index: npt.NDArray[np.int32],
    c_views: int,
    c_depth: float,
    sky_c: int,
    c_pos: npt.NDArray[np.float64],
    c_axes: npt.NDArray[np.float64],
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    pair_q: npt.NDArray[np.int64],
    value: npt.NDArray[np.int64],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    partners: npt.NDArray[np.int64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
    total_w: float,
    n_cam: int,
    partner_sum: int,
    sky_sum: int,
    shared_c: npt.NDArray[np.int64],
    touched: npt.NDArray[np.int64],
    pair_w: npt.NDArray[np.float64],
    axes_w: npt.NDArray[np.float64],
) -> float:
    """``pair_gain`` with scratch (per camera handle, zero on entry and left zero): its work
    follows the cameras sharing samples with the candidate, not all the network's."""
    m = 0
    for k in range(index.shape[0]):
        i = index[k]
        if weight[i] > 0.0:
            for s in range(views[i]):
                b = slots[i, s]
                if shared_c[b] == 0:
                    touched[m] = b
                    m += 1
                shared_c[b] += 1
    for t in range(m):
        b = touched[t]
        if rc.stereo_pair_of(c_pos, c_axes, c_views, c_depth, cam_pos[b], cam_axes[b], n_views[b], depth[b], shared_c[b]):
            pair_w[b] = rc.pair_weight(c_pos, c_axes, cam_pos[b], cam_axes[b])
            axes_w[b] = rc.axes_weight(c_axes, cam_axes[b])
    delta = 0
    for k in range(index.shape[0]):
        i = index[k]
        w = weight[i]
        if w > 0.0:
            add = 0
            for s in range(views[i]):
                b = slots[i, s]
                if pair_w[b] > 0.0:
                    add += rc.pair_credit(
                        xyz[i, 0],
                        xyz[i, 1],
                        xyz[i, 2],
                        normal[i, 0],
                        normal[i, 1],
                        normal[i, 2],
                        c_pos,
                        cam_pos[b],
                        pair_w[b],
                        axes_w[b],
                        far,
                        table,
                    )
            if add != 0:
                delta += rc.credit_of(w, pair_q[i] + add, 1) - value[i]
        elif w < 0.0 and views[i] == 0:
            delta += rc.credit_of(w, 0, 1)
    # Counts are summed before they are capped, so the order the cameras are met in does not matter.
    own = 0
    given = 0
    for t in range(m):
        b = touched[t]
        own += rc.partner_value(c_pos, c_axes, c_views, c_depth, cam_pos[b], cam_axes[b], shared_c[b])
        v = rc.partner_value(cam_pos[b], cam_axes[b], n_views[b], depth[b], c_pos, c_axes, shared_c[b])
        if v != 0:
            given += rc.partner_credit(partners[b] + v) - rc.partner_credit(partners[b])
        shared_c[b] = 0
        pair_w[b] = 0.0
        axes_w[b] = 0.0
    rays = rc.SKY_RAYS * rc.SKY_RAYS
    before = (rc.PARTNER_WEIGHT * partner_sum / 2.0 - rc.SKY_WEIGHT * sky_sum / rays) * total_w / n_cam if n_cam else 0.0
    after = (
        (rc.PARTNER_WEIGHT * (partner_sum + rc.partner_credit(own) + given) / 2.0 - rc.SKY_WEIGHT * (sky_sum + sky_c) / rays)
        * total_w
        / (n_cam + 1)
    )
    return delta / rc.CREDIT_SCALE + after - before


@jit
def pair_gain(
    index: npt.NDArray[np.int32],
    c_views: int,
    c_depth: float,
    sky_c: int,
    c_pos: npt.NDArray[np.float64],
    c_axes: npt.NDArray[np.float64],
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    pair_q: npt.NDArray[np.int64],
    value: npt.NDArray[np.int64],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    partners: npt.NDArray[np.int64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
    total_w: float,
    n_cam: int,
    partner_sum: int,
    sky_sum: int,
) -> float:
    """Exact change of the reconstruction objective (``reconstruction.score_of``) if a
    camera at ``c_pos`` seeing ``index`` (``c_views`` surface samples at mean distance
    ``c_depth``, ``sky_c`` sky rays) were added: its pairs' credit on its samples, its own
    partners and those it gives others, its sky, and the photo terms spread over one photo
    more.  The per-camera tables (``cam_pos`` ...) are indexed by the handles in ``slots``;
    ``value`` holds each surface sample's ``reconstruction.surface_credits`` of ``pair_q``, so that a
    gain evaluates the concave credit only at the sums it would reach."""
    n = cam_pos.shape[0]
    return _pair_gain_core(
        index,
        c_views,
        c_depth,
        sky_c,
        c_pos,
        c_axes,
        views,
        slots,
        pair_q,
        value,
        n_views,
        depth,
        partners,
        cam_pos,
        cam_axes,
        xyz,
        normal,
        weight,
        far,
        table,
        total_w,
        n_cam,
        partner_sum,
        sky_sum,
        np.zeros(n, np.int64),
        np.empty(n, np.int64),
        np.zeros(n),
        np.zeros(n),
    )


@jit
def pair_gains(
    ks: npt.NDArray[np.integer],
    indptr: npt.NDArray[np.int64],
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    surface_views: npt.NDArray[np.int64],
    depth_m: npt.NDArray[np.float64],
    sky: npt.NDArray[np.int32],
    cand_pos: npt.NDArray[np.float64],
    cand_axes: npt.NDArray[np.float64],
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    slots: npt.NDArray[np.int16],
    pair_q: npt.NDArray[np.int64],
    value: npt.NDArray[np.int64],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    partners: npt.NDArray[np.int64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
    total_w: float,
    n_cam: int,
    partner_sum: int,
    sky_sum: int,
    min_views: int,
    views_cap: int,
    n_sectors: int,
    gain: npt.NDArray[np.float64],
    cover: npt.NDArray[np.float64],
) -> None:
    """``pair_gain`` of candidates ``ks`` into gain[t], and their coverage-objective gain
    (``view_gain``) into cover[t]."""
    n = cam_pos.shape[0]
    shared_c = np.zeros(n, np.int64)
    touched = np.empty(n, np.int64)
    pair_w = np.zeros(n)
    axes_w = np.zeros(n)
    every_view_counts = np.zeros(0, np.int32)
    for t in range(ks.shape[0]):
        k = ks[t]
        seen = index[indptr[k] : indptr[k + 1]]
        gain[t] = _pair_gain_core(
            seen,
            surface_views[k],
            depth_m[k],
            sky[k],
            cand_pos[k],
            cand_axes[k],
            views,
            slots,
            pair_q,
            value,
            n_views,
            depth,
            partners,
            cam_pos,
            cam_axes,
            xyz,
            normal,
            weight,
            far,
            table,
            total_w,
            n_cam,
            partner_sum,
            sky_sum,
            shared_c,
            touched,
            pair_w,
            axes_w,
        )
        cover[t] = (
            _gain_fixed(
                seen,
                sector[indptr[k] : indptr[k + 1]],
                every_view_counts,
                views,
                sector_counts,
                occupied,
                weight,
                min_views,
                views_cap,
                OBJECTIVE_COVERAGE,
                n_sectors,
            )
            / SCORE_SCALE
        )


@jit
def _grow_pairs(
    index: npt.NDArray[np.int32],
    h: int,
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    pair_q: npt.NDArray[np.int64],
    value: npt.NDArray[np.int64],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    partners: npt.NDArray[np.int64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
    shared_c: npt.NDArray[np.int64],
    touched: npt.NDArray[np.int64],
    pair_w: npt.NDArray[np.float64],
    axes_w: npt.NDArray[np.float64],
) -> int:
    """Add camera handle ``h`` (its row of the per-camera tables filled) to the pair sums,
    the slots and the partner counts (uncapped), as ``reconstruction.add_pairs`` and
    ``reconstruction.PairState.partner_counts`` would leave them, without a matrix of every pair's
    overlap: only the cameras sharing samples with it change.  Returns the change of the
    partner term's (capped) sum.  ``views`` are counted before this camera (the caller adds it after);
    ``value`` follows ``pair_q`` (``pair_gain``)."""
    m = 0
    for k in range(index.shape[0]):
        i = index[k]
        if weight[i] > 0.0:
            for s in range(views[i]):
                b = slots[i, s]
                if shared_c[b] == 0:
                    touched[m] = b
                    m += 1
                shared_c[b] += 1
    for t in range(m):
        b = touched[t]
        if rc.stereo_pair(h, b, shared_c[b], n_views, depth, cam_pos, cam_axes):
            pair_w[b] = rc.pair_weight(cam_pos[h], cam_axes[h], cam_pos[b], cam_axes[b])
            axes_w[b] = rc.axes_weight(cam_axes[h], cam_axes[b])
    for k in range(index.shape[0]):
        i = index[k]
        count = views[i]
        old = pair_q[i]
        for s in range(count):
            b = slots[i, s]
            if pair_w[b] > 0.0:
                pair_q[i] += rc.pair_credit(
                    xyz[i, 0],
                    xyz[i, 1],
                    xyz[i, 2],
                    normal[i, 0],
                    normal[i, 1],
                    normal[i, 2],
                    cam_pos[h],
                    cam_pos[b],
                    pair_w[b],
                    axes_w[b],
                    far,
                    table,
                )
        if pair_q[i] != old:
            value[i] = rc.credit_of(weight[i], pair_q[i], 1) if weight[i] > 0.0 else 0
        slots[i, count] = h
    own = 0
    given = 0
    for t in range(m):
        b = touched[t]
        own += rc.partner_value(cam_pos[h], cam_axes[h], n_views[h], depth[h], cam_pos[b], cam_axes[b], shared_c[b])
        v = rc.partner_value(cam_pos[b], cam_axes[b], n_views[b], depth[b], cam_pos[h], cam_axes[h], shared_c[b])
        if v != 0:
            given += rc.partner_credit(partners[b] + v) - rc.partner_credit(partners[b])
            partners[b] += v
        shared_c[b] = 0
        pair_w[b] = 0.0
        axes_w[b] = 0.0
    partners[h] = own
    return rc.partner_credit(own) + given


@jit
def touched_candidates(
    index: npt.NDArray[np.int32], inv_ptr: npt.NDArray[np.int64], inv_cand: npt.NDArray[np.int32], mark: npt.NDArray[np.int64], stamp: int
) -> npt.NDArray[np.int64]:
    """The candidates sharing a sample with ``index``, ascending (``mark`` holds, per
    candidate, the last stamp it was found with: pass a new stamp each call)."""
    out = np.empty(mark.shape[0], np.int64)
    m = 0
    for t in range(index.shape[0]):
        i = index[t]
        for j in range(inv_ptr[i], inv_ptr[i + 1]):
            k = inv_cand[j]
            if mark[k] != stamp:
                mark[k] = stamp
                out[m] = k
                m += 1
    return np.sort(out[:m])


class GrowingNetwork:
    """The greedy's network, grown in place one candidate at a time.

    The counts the gains read (views, sectors, and under the reconstruction objective the
    pair sums, slots and per-photo tables, the partner counts and their sums) as the
    evaluator's ``NetworkState`` holds them for the same photos, each addition costing what
    the photo sees: no copy of the site's arrays and no table of every pair of photos.
    Its score is not kept; the greedy scores the finished network once.
    """

    def __init__(self, scene: Scene, capacity: int) -> None:
        n, cap = scene.n, max(int(capacity), 1)
        self.scene = scene
        self.views = np.zeros(n, np.int32)
        self.sector_counts = np.zeros((n, scene.sectors), np.int16)
        self.occupied = np.zeros(n, np.int8)
        self.keys: list[bytes] = []
        self.pairs = self if scene.objective == OBJECTIVE_RECONSTRUCTION else None
        self.slots = np.full((n if self.pairs is not None else 0, rc.PairState.SLOT_STEP), -1, np.int16)
        self.pair_q = np.zeros(n if self.pairs is not None else 0, np.int64)
        self.value = np.zeros(self.pair_q.shape[0], np.int64)
        self.cam_pos = np.zeros((cap, 3))
        self.cam_axes = np.zeros((cap, 9))
        self.n_views = np.zeros(cap, np.int64)
        self.depth = np.zeros(cap)
        self.sky = np.zeros(cap, np.int64)
        self.active = np.zeros(cap, np.bool_)
        self.partner_counts = np.zeros(cap, np.int64)
        self.partner_sum = 0
        self.sky_sum = 0
        self._scratch = (np.zeros(cap, np.int64), np.empty(cap, np.int64), np.zeros(cap), np.zeros(cap))

    def partners(self) -> npt.NDArray[np.int64]:
        """(capacity,) each photo's partners less crowders, capped (``PairState.partners``)."""
        return np.clip(self.partner_counts, -rc.PARTNER_CAP, rc.PARTNER_CAP)

    def add(self, cands: Candidates, c: int, axes: npt.NDArray[np.float64]) -> None:
        """Add candidate ``c`` (its camera axes ``axes``)."""
        lo, hi = cands.indptr[c], cands.indptr[c + 1]
        index, sector = cands.index[lo:hi], cands.sector[lo:hi]
        h = len(self.keys)
        if h >= self.active.shape[0]:
            raise ValueError(f"the greedy's network holds at most {self.active.shape[0]} photos")
        if self.pairs is not None:
            if h >= np.iinfo(np.int16).max:
                raise ValueError("too many cameras for the reconstruction objective's slot table")
            if hi > lo:
                need = int(self.views[index].max()) + 1
                if need > self.slots.shape[1]:
                    extra = -(-(need - self.slots.shape[1]) // rc.PairState.SLOT_STEP) * rc.PairState.SLOT_STEP
                    self.slots = np.pad(self.slots, ((0, 0), (0, extra)), constant_values=-1)
            s = self.scene
            self.cam_pos[h] = cands.poses[c, :3]
            self.cam_axes[h] = axes
            self.n_views[h] = cands.surface_views[c]
            self.depth[h] = cands.depth_m[c]
            self.sky[h] = cands.sky[c]
            self.active[h] = True
            self.partner_sum += int(
                _grow_pairs(
                    index,
                    h,
                    self.views,
                    self.slots,
                    self.pair_q,
                    self.value,
                    self.n_views,
                    self.depth,
                    self.partner_counts,
                    self.cam_pos,
                    self.cam_axes,
                    s.xyz,
                    s.normal,
                    s.weight,
                    s.far_m,
                    rc.PARALLAX,
                    *self._scratch,
                )
            )
            self.sky_sum += int(cands.sky[c])
        add_views(index, sector, 1, self.views, self.sector_counts, self.occupied)
        self.keys.append(cands.poses[c].tobytes())


@dataclass(frozen=True)
class GreedyResult:
    genomes: np.ndarray
    poses: np.ndarray
    score: float
    chosen: np.ndarray
    candidates: int
    candidate_bytes: int
    gain_evaluations: int
    curve: list
    timings: dict
    #: The candidates it chose from, for the islands' local-search move.
    lattice: Candidates | None = None


class Gains:
    """Exact marginal gains of candidates on one network state (the job's objective, and the
    coverage objective's beside it to break ties where the objective's is zero)."""

    def __init__(self, scene: Scene, cands: Candidates) -> None:
        self.scene = scene
        self.cands = cands
        self.pairs = scene.objective == OBJECTIVE_RECONSTRUCTION
        self.axes = np.array([camera_axes(float(p[3]), float(p[4])) for p in cands.poses]) if cands.m else np.zeros((0, 9))
        self.total_w = rc.total_weight(scene)
        self.evaluations = 0
        self.state: Any = None  # the NetworkState gains are scored against (``on``)
        # Under the parallax rule a candidate close to a chosen photo may see samples that
        # photo already sees from (nearly) the same direction; its gain is then the
        # evaluator's own difference of scores, exact but slower.
        self.evaluator = Evaluator(scene) if scene.parallax_radius_m > 0.0 and not self.pairs else None
        self.cand_xyz = np.ascontiguousarray(cands.poses[:, :3])

    def on(self, state: NetworkState | GrowingNetwork) -> None:
        """Score gains against ``state`` from now on."""
        self.state = state
        if self.evaluator is not None:
            self.chosen_poses = np.array([np.frombuffer(k, np.float64) for k in state.keys]).reshape(len(state.keys), 5)
        if self.pairs:
            assert state.pairs is not None, "the reconstruction objective's states carry their pairs"
            if isinstance(state, GrowingNetwork):
                # Kept as photos are added: reading them costs nothing per photo.
                self.partners, self.partner_sum, self.sky_sum = state.partner_counts, state.partner_sum, state.sky_sum
                self.values = state.value
            else:
                self.values = rc.surface_credits(state.pairs.pair_q, self.scene.weight)
                self.partners = state.pairs.partner_counts()
                self.partner_sum = int(np.clip(self.partners, -rc.PARTNER_CAP, rc.PARTNER_CAP).sum())
                self.sky_sum = int(state.pairs.sky.sum())

    def of(self, c: int) -> tuple[float, float]:
        """(objective gain, coverage-objective gain) of adding candidate c."""
        self.evaluations += 1
        s, st, cands = self.scene, self.state, self.cands
        lo, hi = cands.indptr[c], cands.indptr[c + 1]
        index, sector = cands.index[lo:hi], cands.sector[lo:hi]
        if self.evaluator is not None and self._near_chosen(c):
            return self._near_gain(c, index, sector)
        cover = self._cover(index, sector)
        if self.pairs:
            p = st.pairs
            gain = pair_gain(
                index,
                int(cands.surface_views[c]),
                float(cands.depth_m[c]),
                int(cands.sky[c]),
                cands.poses[c, :3],
                self.axes[c],
                st.views,
                p.slots,
                p.pair_q,
                self.values,
                p.n_views,
                p.depth,
                self.partners,
                p.cam_pos,
                p.cam_axes,
                s.xyz,
                s.normal,
                s.weight,
                s.far_m,
                rc.PARALLAX,
                self.total_w,
                len(st.keys),
                self.partner_sum,
                self.sky_sum,
            )
        elif s.objective == OBJECTIVE_COVERAGE:
            gain = cover
        else:
            gain = view_gain(
                index, sector, st.views, st.sector_counts, st.occupied, s.weight, s.min_views, s.views_cap, s.objective, s.sectors
            )
        return gain, cover

    def many(self, ks: npt.NDArray[np.integer], threads: int = 1) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(objective gains, coverage-objective gains) of candidates ``ks``: under the
        count-based objectives in compiled batches (on ``threads``), else one by one."""
        if self.pairs:
            return self._many_pairs(np.ascontiguousarray(ks, np.int64), threads)
        s, st, cands = self.scene, self.state, self.cands
        self.evaluations += len(ks)
        gain, cover, near = np.empty(len(ks)), np.empty(len(ks)), np.empty(len(ks), np.int8)
        radius = s.parallax_radius_m if self.evaluator is not None else 0.0
        chosen = np.ascontiguousarray(self.chosen_poses[:, :3]) if self.evaluator is not None else np.zeros((0, 3))
        views, sector_counts, occupied = st.views, st.sector_counts, st.occupied

        def run(part: slice) -> None:
            view_gains(
                ks[part],
                cands.indptr,
                cands.index,
                cands.sector,
                views,
                sector_counts,
                occupied,
                s.weight,
                s.min_views,
                s.views_cap,
                s.objective,
                s.sectors,
                self.cand_xyz,
                chosen,
                radius,
                gain[part],
                cover[part],
                near[part],
            )

        if threads > 1 and len(ks) >= 4096:  # the first scoring of every candidate
            bounds = np.linspace(0, len(ks), threads + 1).astype(int)
            with ThreadPoolExecutor(max_workers=threads) as pool:
                list(pool.map(run, [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]))
        else:
            run(slice(0, len(ks)))
        for t in np.flatnonzero(near):
            k = int(ks[t])
            lo, hi = cands.indptr[k], cands.indptr[k + 1]
            gain[t], cover[t] = self._near_gain(k, cands.index[lo:hi], cands.sector[lo:hi])
        return gain, cover

    def _many_pairs(self, ks: npt.NDArray[np.int64], threads: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """``many`` under the reconstruction objective: each gain is independent of the
        others, so threads split ``ks`` into runs and the gains are the same on any count."""
        s, st, cands = self.scene, self.state, self.cands
        p = st.pairs
        self.evaluations += len(ks)
        gain, cover = np.empty(len(ks)), np.empty(len(ks))
        n_cam = len(st.keys)

        def run(part: slice) -> None:
            pair_gains(
                ks[part],
                cands.indptr,
                cands.index,
                cands.sector,
                cands.surface_views,
                cands.depth_m,
                cands.sky,
                self.cand_xyz,
                self.axes,
                st.views,
                st.sector_counts,
                st.occupied,
                p.slots,
                p.pair_q,
                self.values,
                p.n_views,
                p.depth,
                self.partners,
                p.cam_pos,
                p.cam_axes,
                s.xyz,
                s.normal,
                s.weight,
                s.far_m,
                rc.PARALLAX,
                self.total_w,
                n_cam,
                self.partner_sum,
                self.sky_sum,
                s.min_views,
                s.views_cap,
                s.sectors,
                gain[part],
                cover[part],
            )

        # A gain here costs about a footprint's samples times their views: a few dozen are
        # worth a thread's start.
        if threads > 1 and len(ks) >= 32:
            bounds = np.linspace(0, len(ks), threads + 1).astype(int)
            list(self._pool(threads).map(run, [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]))
        else:
            run(slice(0, len(ks)))
        return gain, cover

    def _pool(self, threads: int) -> ThreadPoolExecutor:
        pool = self.__dict__.get("_threads")
        if pool is None:
            pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="voar-gains")
            self.__dict__["_threads"] = pool
        return pool

    def close(self) -> None:
        """Release the threads and the evaluator this object holds."""
        pool = self.__dict__.pop("_threads", None)
        if pool is not None:
            pool.shutdown()
        if self.evaluator is not None:
            self.evaluator.close()

    def _cover(self, index: npt.NDArray[np.int32], sector: npt.NDArray[np.int8]) -> float:
        s, st = self.scene, self.state
        return view_gain(
            index, sector, st.views, st.sector_counts, st.occupied, s.weight, s.min_views, s.views_cap, OBJECTIVE_COVERAGE, s.sectors
        )

    def _near_chosen(self, c: int) -> bool:
        if not len(self.chosen_poses):
            return False
        return bool(
            any_close(
                self.cands.poses[c, :3][None],
                np.ascontiguousarray(self.chosen_poses[:, :3]),
                np.array([-1], np.int64),
                self.scene.parallax_radius_m,
            )
        )

    def _near_gain(self, c: int, index: npt.NDArray[np.int32], sector: npt.NDArray[np.int8]) -> tuple[float, float]:
        """Gains of a candidate close to a chosen photo, exact under the parallax rule.

        Only samples the candidate sees change, and there only through the chosen photos
        linked to it by close steps (its component): their redundancy is counted with and
        without it, and the candidate's views counted at what they add."""
        s, st = self.scene, self.state
        positions = np.ascontiguousarray(np.vstack([self.cands.poses[c, :3][None], self.chosen_poses[:, :3]]))
        members = component_of(0, positions, s.parallax_radius_m)
        near = members[1:] - 1
        assert self.evaluator is not None  # only under the parallax rule
        cams = self.evaluator.cameras(np.ascontiguousarray(self.chosen_poses[near]))
        ptr = np.zeros(len(cams) + 2, np.int64)
        np.cumsum([len(index)] + [cam.n for cam in cams], out=ptr[1:])
        all_index = np.concatenate([index.astype(np.int32)] + [cam.index for cam in cams])
        local = np.ascontiguousarray(positions[members])
        with_c = np.zeros(s.n, np.int32)
        without = np.zeros(s.n, np.int32)
        stamp = np.full(s.n, -1, np.int64)
        redundant_views(local, close_pairs(local, s.parallax_radius_m), all_index, ptr, s.xyz, s.min_parallax_cos, stamp, with_c)
        rest = close_pairs(local[1:], s.parallax_radius_m)
        redundant_views(local[1:], rest, all_index[ptr[1] :], ptr[1:] - ptr[1], s.xyz, s.min_parallax_cos, stamp, without)
        gain = view_gain_adding(
            index,
            sector,
            with_c - without,
            st.views,
            st.sector_counts,
            st.occupied,
            s.weight,
            s.min_views,
            s.views_cap,
            s.objective,
            s.sectors,
        )
        cover = (
            gain
            if s.objective == OBJECTIVE_COVERAGE
            else view_gain_adding(
                index,
                sector,
                with_c - without,
                st.views,
                st.sector_counts,
                st.occupied,
                s.weight,
                s.min_views,
                s.views_cap,
                OBJECTIVE_COVERAGE,
                s.sectors,
            )
        )
        return gain, cover


def greedy(
    scene: Scene,
    problem: Problem,
    site: Site,
    camera: Camera,
    n_photos: int | None = None,
    threads: int = 1,
    target_fc: float | None = None,
    say: Callable[[str], object] = lambda msg: None,
    candidates: Candidates | None = None,
) -> GreedyResult:
    """Lazy greedy network of up to ``n_photos`` (default ``problem.n_cam``) distinct candidates.

    Stops early once ``target_fc`` functional coverage holds, or when no candidate adds
    anything.  Where the objective's gain is zero for every candidate (the thesis' eq. 3.2
    before a sample's third view, the reconstruction objective before a photo's first
    partner), the coverage objective's gain decides.  ``curve`` holds, after each photo, the
    score and functional coverage.
    """
    t0 = time.perf_counter()
    n_photos = problem.n_cam if n_photos is None else int(n_photos)
    cands = candidates if candidates is not None else candidate_views(scene, problem, candidate_lattice(site, camera, problem), threads)
    t_views = time.perf_counter() - t0
    say(f"greedy: {cands.m:,} candidates, their visibility {cands.nbytes / 1e6:.0f} MB, in {t_views:.1f} s")
    ev = Evaluator(scene)
    state = ev.state(np.zeros((0, 5)))
    gains = Gains(scene, cands)
    # Under the parallax rule a photo's views count only where they add parallax to its
    # neighbours', which the evaluator alone tracks; otherwise the network grows in place.
    growing = GrowingNetwork(scene, n_photos) if gains.evaluator is None else None
    gains.on(growing if growing is not None else state)
    score = float(state.score)
    chosen: list[int] = []
    chosen_set: set[int] = set()
    inv_ptr, inv_cand = candidate_inverse(cands, scene.n)
    mark = np.full(cands.m, -1, np.int64)
    # Entries are (-gain, -coverage gain, candidate, round scored, version); scoring a candidate
    # again pushes a new entry and retires the old one (its version no longer the candidate's).
    version = np.zeros(cands.m, np.int64)

    def entry(k: int) -> _Entry:
        g, cover = gains.of(k)
        version[k] += 1
        return (-g, -cover, k, len(chosen), version[k])

    def entries(ks: npt.NDArray[np.integer]) -> list[_Entry]:
        g, cover = gains.many(ks, threads)
        version[ks] += 1
        return [(-a, -b, int(k), len(chosen), version[k]) for a, b, k in zip(g.tolist(), cover.tolist(), ks)]

    heap = entries(np.arange(cands.m))
    heapq.heapify(heap)
    curve = []
    while heap and len(chosen) < n_photos:
        neg, neg_cover, c, scored, v = heapq.heappop(heap)
        if v != version[c]:
            continue
        # Under the count-based objectives an untouched gain is exact; under the reconstruction
        # objective it went stale when the photo terms were spread over one photo more.
        if gains.pairs and scored != len(chosen):
            heapq.heappush(heap, entry(c))
            continue
        if neg >= 0.0 and neg_cover >= 0.0:
            break
        version[c] += 1  # chosen: no entry of it is live any more
        chosen.append(c)
        chosen_set.add(c)
        if growing is not None:
            growing.add(cands, c, gains.axes[c])
            gains.on(growing)
            score -= neg
            views = growing.views
        else:
            state = ev.derive(state, cands.poses[chosen])
            gains.on(state)
            score = float(state.score)
            views = state.views
        fc = coverage_metrics(views, scene)["functional_coverage"]
        curve.append({"photos": len(chosen), "score": score, "functional_coverage": fc})
        if target_fc is not None and fc >= target_fc:
            break
        # A candidate's gain changes where it shares samples with the new photo, and may grow
        # there (a partner, a sample's third view): those are scored again now.
        lo, hi = cands.indptr[c], cands.indptr[c + 1]
        again = touched_candidates(cands.index[lo:hi], inv_ptr, inv_cand, mark, len(chosen))
        again = again[[k not in chosen_set for k in again.tolist()]] if again.size else again
        for item in entries(again):
            heapq.heappush(heap, item)
    if growing is not None and chosen:
        # The gains summed are the score up to rounding: the network is scored once, exactly.
        state = ev.state(cands.poses[chosen])
        curve[-1]["score"] = float(state.score)
    ev.close()
    gains.close()
    return GreedyResult(
        genomes=cands.genomes[chosen],
        poses=cands.poses[chosen],
        score=float(state.score),
        chosen=np.array(chosen, np.int64),
        candidates=cands.m,
        candidate_bytes=cands.nbytes,
        gain_evaluations=gains.evaluations,
        curve=curve,
        timings={"views_s": t_views, "greedy_s": time.perf_counter() - t0 - t_views},
        lattice=cands,
    )


def candidate_inverse(cands: Candidates, n_samples: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """(inv_ptr, inv_cand): the candidates seeing sample i are inv_cand[inv_ptr[i]:inv_ptr[i + 1]]."""
    inv_ptr = np.concatenate([[0], np.cumsum(np.bincount(cands.index, minlength=n_samples))]).astype(np.int64)
    return inv_ptr, _fill_inverse(cands.indptr, cands.index, inv_ptr)


@jit
def _fill_inverse(indptr: npt.NDArray[np.int64], index: npt.NDArray[np.int32], inv_ptr: npt.NDArray[np.int64]) -> npt.NDArray[np.int32]:
    """The candidates of each sample, in candidate order (a counting sort)."""
    out = np.empty(index.shape[0], np.int32)
    cursor = inv_ptr[:-1].copy()
    for k in range(indptr.shape[0] - 1):
        for j in range(indptr[k], indptr[k + 1]):
            i = index[j]
            out[cursor[i]] = k
            cursor[i] += 1
    return out
