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
from voar.kernels.fitness import OBJECTIVE_COVERAGE, OBJECTIVE_RECONSTRUCTION, SCORE_SCALE, coverage_metrics, fixed_term, sample_score
from voar.kernels.parallax import any_close, close_pairs, component_of, redundant_views
from voar.kernels.reconstruction import camera_sky
from voar.kernels.visibility import camera_axes, camera_views, shared_centre_views
from voar.optimize.problem import AGL, PITCH, YAW, Problem, X, Y
from voar.site.samples import KIND_WALL

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.kernels.evaluator import NetworkState
    from voar.kernels.scene import Scene
    from voar.kernels.visibility import CameraViews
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
    index : int32, sector : int8, dist_m : float64
        Seen samples and azimuth sectors, candidate after candidate; distances only for the
        reconstruction objective (else empty).
    sky : (m,) int32
        Sky rays of each candidate (reconstruction objective; else 0).
    """

    genomes: np.ndarray
    poses: np.ndarray
    indptr: np.ndarray
    index: np.ndarray
    sector: np.ndarray
    dist_m: np.ndarray
    sky: np.ndarray

    @property
    def m(self) -> int:
        return int(self.genomes.shape[0])

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.genomes, self.poses, self.indptr, self.index, self.sector, self.dist_m, self.sky))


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

    def one_spot(ks: npt.NDArray[np.intp]) -> list[tuple[CameraViews, int]]:
        cams = shared_centre_views(scene, poses[ks]) if len(ks) > 1 else [camera_views(scene, poses[ks[0]])]
        return [(cam, camera_sky(scene, poses[k]) if pairs else 0) for k, cam in zip(ks, cams)]

    if threads > 1 and len(members) > 1:
        with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="voar-greedy") as pool:
            by_spot = list(pool.map(one_spot, members))
    else:
        by_spot = [one_spot(ks) for ks in members]
    found: list[Any] = [None] * len(poses)
    for ks, views in zip(members, by_spot):
        for k, item in zip(ks, views):
            found[k] = item
    counts = np.array([cam.n for cam, _ in found], np.int64)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    cat = lambda name, dtype: np.concatenate([getattr(cam, name) for cam, _ in found]).astype(dtype) if found else np.zeros(0, dtype)  # noqa: E731
    # Distances only feed the reconstruction objective's photo depths (kept exact, as the evaluator's).
    dist = cat("dist_m", np.float64) if pairs else np.zeros(0)
    return Candidates(
        genomes=genomes,
        poses=poses,
        indptr=indptr,
        index=cat("index", np.int32),
        sector=cat("sector", np.int8),
        dist_m=dist,
        sky=np.array([s for _, s in found], np.int32),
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
def pair_gain(
    index: npt.NDArray[np.int32],
    dist: npt.NDArray[np.float64],
    sky_c: int,
    c_pos: npt.NDArray[np.float64],
    c_axes: npt.NDArray[np.float64],
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    pair_q: npt.NDArray[np.int64],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    active: npt.NDArray[np.bool_],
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
    """Exact change of the reconstruction objective (``reconstruction.network_score``) if a
    camera at ``c_pos`` seeing ``index`` (distances ``dist``, ``sky_c`` sky rays) were added:
    its pairs' credit on its samples, its own partners and those it gives others, its sky, and
    the photo terms spread over one photo more."""
    n = cam_pos.shape[0]
    shared_c = np.zeros(n, np.int64)
    c_views = 0
    dsum = 0.0
    for k in range(index.shape[0]):
        i = index[k]
        if weight[i] > 0.0:
            c_views += 1
            dsum += dist[k]
            for s in range(views[i]):
                shared_c[slots[i, s]] += 1
    c_depth = dsum / c_views if c_views else 0.0
    pair_w = np.zeros(n)
    axes_w = np.zeros(n)
    for b in range(n):
        if shared_c[b] > 0 and rc.stereo_pair_of(
            c_pos, c_axes, c_views, c_depth, cam_pos[b], cam_axes[b], n_views[b], depth[b], shared_c[b]
        ):
            pair_w[b] = rc.pair_weight(c_pos, c_axes, cam_pos[b], cam_axes[b])
            axes_w[b] = rc.axes_weight(c_axes, cam_axes[b])
    delta = 0.0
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
            if add > 0:
                old = pair_q[i]
                before = rc.sample_value(old / rc.Q_SCALE) if old > 0 else 0.0
                delta += w * (rc.sample_value((old + add) / rc.Q_SCALE) - before)
        elif w < 0.0 and views[i] == 0:
            delta += w
    own = 0
    given = 0
    for b in range(n):
        if not active[b] or shared_c[b] == 0:
            continue
        if own < 2 and rc.is_partner(c_pos, c_axes, c_views, c_depth, cam_pos[b], cam_axes[b], shared_c[b]):
            own += 1
        if partners[b] < 2 and rc.is_partner(cam_pos[b], cam_axes[b], n_views[b], depth[b], c_pos, c_axes, shared_c[b]):
            given += 1
    rays = rc.SKY_RAYS * rc.SKY_RAYS
    before = (rc.PARTNER_WEIGHT * partner_sum / 2.0 - rc.SKY_WEIGHT * sky_sum / rays) * total_w / n_cam if n_cam else 0.0
    after = (rc.PARTNER_WEIGHT * (partner_sum + own + given) / 2.0 - rc.SKY_WEIGHT * (sky_sum + sky_c) / rays) * total_w / (n_cam + 1)
    return delta + after - before


@jit
def touching(
    index: npt.NDArray[np.int32], inv_ptr: npt.NDArray[np.int64], inv_cand: npt.NDArray[np.int32], mark: npt.NDArray[np.int64], stamp: int
) -> None:
    """mark[k] = stamp for every candidate k sharing a sample with ``index``."""
    for t in range(index.shape[0]):
        i = index[t]
        for j in range(inv_ptr[i], inv_ptr[i + 1]):
            mark[inv_cand[j]] = stamp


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

    def on(self, state: NetworkState) -> None:
        """Score gains against ``state`` from now on."""
        self.state = state
        if self.evaluator is not None:
            self.chosen_poses = np.array([np.frombuffer(k, np.float64) for k in state.keys]).reshape(len(state.keys), 5)
        if self.pairs:
            assert state.pairs is not None, "the reconstruction objective's states carry their pairs"
            self.partners = state.pairs.partners()
            self.partner_sum = int(self.partners.sum())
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
                cands.dist_m[lo:hi],
                int(cands.sky[c]),
                cands.poses[c, :3],
                self.axes[c],
                st.views,
                p.slots,
                p.pair_q,
                p.n_views,
                p.depth,
                p.active,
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
            both = np.array([self.of(int(k)) for k in ks]).reshape(len(ks), 2)
            return both[:, 0], both[:, 1]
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
    gains.on(state)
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
        state = ev.derive(state, cands.poses[chosen])
        gains.on(state)
        fc = coverage_metrics(state.views, scene)["functional_coverage"]
        curve.append({"photos": len(chosen), "score": float(state.score), "functional_coverage": fc})
        if target_fc is not None and fc >= target_fc:
            break
        # A candidate's gain changes where it shares samples with the new photo, and may grow
        # there (a partner, a sample's third view): those are scored again now.
        lo, hi = cands.indptr[c], cands.indptr[c + 1]
        touching(cands.index[lo:hi], inv_ptr, inv_cand, mark, len(chosen))
        again = np.flatnonzero(mark == len(chosen))
        again = again[[k not in chosen_set for k in again.tolist()]] if again.size else again
        for item in entries(again):
            heapq.heappush(heap, item)
    ev.close()
    if gains.evaluator is not None:
        gains.evaluator.close()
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
