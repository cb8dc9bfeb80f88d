"""The reconstruction objective: credit for what structure from motion and stereo can use.

Views alone triangulate nothing: two photos from one spot see a point twice and fix it not
at all, and a dense matcher needs partners it can rectify.  So this objective scores

- per surface sample i, its *reconstructability* h_i: the sum over pairs of cameras (a, b)
  seeing it of

      q = w1(alpha) w3(alpha) w2 min(cos theta_a, cos theta_b) w_rot(kappa) w_base(epsilon) [w_axes(beta)]

  (Smith et al. 2018, "Aerial path planning for urban scene reconstruction": alpha the
  parallax angle at the sample, w1 = 1 / (1 + exp(-k1 (alpha - alpha1))) rising through
  alpha1 = pi/16, w3 = 1 - 1 / (1 + exp(-k3 (alpha - alpha3))) falling through alpha3 = pi/4;
  theta the incidence angles).  Smith's range term is 1 - d / far; here w2 is the pair's
  *accuracy*, 1 - e / e_max with e = max(d_a, d_b) / sin(alpha) (the depth error of a
  triangulation grows with the range times the pixel's angle, over the sine of the parallax)
  and e_max that of the weakest useful pair, at the far limit and alpha1.  So between two pairs
  the heuristic finds equally good, the wider baseline wins: a network flown lower with short
  baselines measures the ground worse than the grid flown higher with long ones.  Last,
  ``rotation_weight`` of kappa, the in-plane rotation between the two images, which costs a
  stereo matcher dearly once it passes 15 degrees, and ``baseline_weight`` of epsilon, the
  angle by which the baseline leaves the image plane: photos taken at different heights must
  be rectified by turning both towards the baseline, and the block matcher finds less in
  the turned images (``benchmarks/stereo_pairs.py`` on synthetic-blocks: of the roof points
  both photos of a pair see, the stereo step left 3-7 % unmatched for pairs within 5 degrees
  of the plane, 36-40 % at 16-25 degrees).  On walls, samples whose normal is within WALL_NZ of the
  horizontal, a pair also takes ``axes_weight`` of beta, the angle between the optical axes:
  a converging pair's rectified images are sheared and the stereo step matches less of a wall
  in them (without it the coverage plans' walls, seen by converging obliques, scored above
  networks whose walls the model reconstructs better).  Only a ``stereo_pair``, two photos a dense
  matcher would rectify and match (axes, baseline and overlap as the stereo step picks its
  partners), earns q at all; and where its rays meet a sample at under ``CROWD_PARALLAX_DEG``
  it *crowds* that sample and takes ``CROWD_CHARGE`` from it instead: the stereo step would
  match it there (it ranks partners by overlap before baseline), and so narrow a parallax
  measures depth several times worse.  A sample earns w_i ``sample_value(h_i)`` (nothing while
  h_i <= 0), concave: the first good pair is worth most, the next few still count.
- per photo, credit for up to two *stereo partners*: photos sharing at least
  ``PARTNER_OVERLAP`` of its samples, optical axes within ``PARTNER_CONVERGENCE_DEG``, in-plane
  rotation within ``PARTNER_ROTATION_DEG`` and baseline / depth in ``PARTNER_BASE_DEPTH``; and
  a charge, as much again, for up to two *crowders*, photos that would be partners but at a
  baseline of ``CROWD_BASE_DEPTH`` of the depth: the stereo step pairs a photo with the
  neighbours it overlaps most, and so short a pair measures depth poorly (the predicted depth
  error, ``voar.kernels.accuracy``, and the judge's error both follow those pairs).
- per photo, a charge for the share of its image that sees nothing of the site (sky, or
  terrain beyond twice the far limit), from a ``SKY_RAYS`` x ``SKY_RAYS`` grid of rays.

Each pair's q is rounded to a multiple of 2**-24 and summed in integers, and partners and
sky rays are counted in integers, so a network's score is the same number however it was
reached: from scratch, or by removing and adding cameras (a changed camera updates only its
own pairs, whose gates depend on the two cameras alone).  ``voar.kernels.reference.reconstruction_score`` is the plain NumPy twin.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit
from voar.kernels.pages import PAGE_SHIFT, SLOT_STEP, PagePool
from voar.kernels.visibility import _bilinear, camera_axes

if TYPE_CHECKING:
    from voar.kernels.scene import Scene
    from voar.kernels.visibility import CameraViews

ALPHA1 = math.pi / 16.0
K1 = 32.0
ALPHA3 = math.pi / 4.0
SIN_ALPHA1 = math.sin(ALPHA1)
K3 = 8.0
#: A sample's credit is FIRST_SHARE (1 - exp(-h / H_FIRST)) + (1 - FIRST_SHARE) (1 - exp(-h /
#: H_REDUNDANT)).  A good pair at half the far limit gives h of about 0.3-0.4, so the first
#: term pays for the first pair or two, which spreads a sparse network over the whole site; the
#: second keeps paying up to five or six, the redundancy a dense matcher needs where it fuses a
#: reference photo with two partners (measured on synthetic-blocks, where the first term alone
#: let the roofs fall 3-7 pp below the grid's, and on the demo, where the second alone left a
#: fifth of the site unseen: benchmarks/reconstruction.py).
H_FIRST = 0.5
H_REDUNDANT = 2.0
FIRST_SHARE = 0.5
#: Fixed point of the pair sums.
Q_SCALE = float(1 << 24)
#: In-plane rotation (deg) a stereo pair takes at no cost, and beyond which it keeps ROT_FLOOR.
ROT_FREE_DEG = 15.0
ROT_ZERO_DEG = 60.0
ROT_FLOOR = 0.25
#: A pair earns credit only where a dense matcher can use it, as the CPU stereo step picks
#: its partners (``voar.simulate.dense``): optical axes within STEREO_AXES_DEG, and from at
#: least one of the two photos, the other at a baseline of STEREO_BASE_DEPTH of its mean depth,
#: not along its optical axis (rectification degenerates there: the baseline's component
#: along the axis at most STEREO_ALONG_AXIS of its length), sharing STEREO_OVERLAP of its
#: samples.  Two photos of a wall from opposite sides, or an orbit's neighbours 45 degrees
#: round, triangulate on paper and give the matcher nothing.
STEREO_AXES_DEG = 30.0
#: ``baseline_weight`` falls from 1 for a baseline in the image plane to 0 where it leaves the
#: plane by BASELINE_ZERO_DEG (the gate above stops at 44 degrees).
BASELINE_ZERO_DEG = 40.0
#: Samples whose normal's vertical component is below WALL_NZ are walls (``axes_weight``).
WALL_NZ = 0.1
#: The stereo step takes partners from a twentieth of the depth; the gate starts lower, at
#: 0.03, because its depth is the mean over the samples a photo sees and the stereo step's the
#: median over its sparse points: a pair the stereo step would take must not slip out of the
#: gate and escape the crowding charge (CROWD_PARALLAX_DEG) by that difference.
STEREO_BASE_DEPTH = (0.03, 1.0)
#: The least baseline / depth the stereo step takes a partner at (``Profile.min_base_ratio``).
STEREO_MIN_BASE_DEPTH = 0.05
STEREO_ALONG_AXIS = 0.7
STEREO_OVERLAP = 0.3
#: Of a reference's possible partners the stereo step takes those sharing most of its view at
#: a baseline nearest this share of its depth (``voar.simulate.dense``; COLMAP's PatchMatch
#: ranks its source images by shared points and triangulation angle alike).
STEREO_BEST_BASE_DEPTH = 0.2
PARTNER_OVERLAP = 0.6
PARTNER_CONVERGENCE_DEG = 30.0
PARTNER_ROTATION_DEG = 15.0
PARTNER_BASE_DEPTH = (0.15, 0.7)
#: A photo that shares as much with another whose baseline is 0.05-0.15 of its depth has a
#: *crowder*: the stereo step would take it as a partner (it ranks overlap first), and a pair
#: that short measures depth three to ten times worse than one at a fifth of the depth.  Each
#: crowder counts against the photo's partners (``partner_value``).
CROWD_BASE_DEPTH = (0.05, 0.15)
#: A photo's partner count, partners less crowders, is held within [-PARTNER_CAP, PARTNER_CAP].
PARTNER_CAP = 2
#: Where a stereo pair's rays meet a sample at under CROWD_PARALLAX_DEG (a baseline of about
#: 0.15 of the distance) the pair crowds it, and takes CROWD_CHARGE times its incidence and
#: geometry weights from the sample's reconstructability: the stereo step ranks partners by
#: overlap before baseline, so it would match such a pair before a wider one, and measure the
#: sample three to ten times worse (on synthetic-blocks, a reference photo whose nearer partner
#: was under 0.15 of the depth gave a median error of 8.8 cm, one at 0.35-0.5 gave 2.9 cm).
#: The charge is heavier than a good pair's credit (about 0.3): a near-duplicate of a photo
#: with many partners would otherwise still pay for itself in redundancy.
CROWD_PARALLAX_DEG = 8.5
CROWD_CHARGE = 1.0
COS_CROWD = math.cos(math.radians(CROWD_PARALLAX_DEG))
#: Weight of the partner term and of the sky charge, as shares of the surface's total weight
#: spread over the photos: every photo with two partners adds PARTNER_WEIGHT / n_cam of it.
PARTNER_WEIGHT = 0.05
SKY_WEIGHT = 0.2
SKY_RAYS = 5


@jit
def in_plane_rotation(a_axes: npt.NDArray[np.float64], b_axes: npt.NDArray[np.float64]) -> float:
    """Rotation (rad, [0, pi/2]) of image b's rows about image a's optical axis: the angle
    between a's right axis and b's right axis projected on a's image plane, folded so that a
    half turn counts as none (it maps image rows onto rows, which rectification undoes
    exactly: a serpentine grid's neighbouring lines face opposite ways and match well)."""
    fx, fy, fz = a_axes[0], a_axes[1], a_axes[2]
    rx, ry, rz = b_axes[3], b_axes[4], b_axes[5]
    along = rx * fx + ry * fy + rz * fz
    px, py, pz = rx - along * fx, ry - along * fy, rz - along * fz
    x = px * a_axes[3] + py * a_axes[4] + pz * a_axes[5]
    y = px * a_axes[6] + py * a_axes[7] + pz * a_axes[8]
    k = abs(math.atan2(y, x))
    return min(k, math.pi - k)


@jit
def ramp(deg: float, free: float, zero: float, floor: float) -> float:
    """1 up to ``free`` degrees, falling linearly to ``floor`` at ``zero`` and beyond."""
    if deg <= free:
        return 1.0
    if deg >= zero:
        return floor
    return 1.0 - (1.0 - floor) * (deg - free) / (zero - free)


@jit
def rotation_weight(kappa: float) -> float:
    """1 up to ROT_FREE_DEG, falling linearly to ROT_FLOOR at ROT_ZERO_DEG and beyond."""
    return ramp(math.degrees(kappa), ROT_FREE_DEG, ROT_ZERO_DEG, ROT_FLOOR)


@jit
def pair_rotation_weight(a_axes: npt.NDArray[np.float64], b_axes: npt.NDArray[np.float64]) -> float:
    """``rotation_weight`` of the in-plane rotation between two images, the same both ways round."""
    kappa = 0.5 * (in_plane_rotation(a_axes, b_axes) + in_plane_rotation(b_axes, a_axes))
    return rotation_weight(kappa)


@jit
def axes_weight(a_axes: npt.NDArray[np.float64], b_axes: npt.NDArray[np.float64]) -> float:
    """1 for parallel optical axes, falling linearly to 0 where they part by STEREO_AXES_DEG."""
    c = min(max(a_axes[0] * b_axes[0] + a_axes[1] * b_axes[1] + a_axes[2] * b_axes[2], -1.0), 1.0)
    return ramp(math.degrees(math.acos(c)), 0.0, STEREO_AXES_DEG, 0.0)


@jit
def baseline_weight(
    a_pos: npt.NDArray[np.float64], a_axes: npt.NDArray[np.float64], b_pos: npt.NDArray[np.float64], b_axes: npt.NDArray[np.float64]
) -> float:
    """1 for a baseline in the two photos' mean image plane, falling linearly to 0 where it
    leaves that plane by BASELINE_ZERO_DEG."""
    fx, fy, fz = a_axes[0] + b_axes[0], a_axes[1] + b_axes[1], a_axes[2] + b_axes[2]
    dx, dy, dz = b_pos[0] - a_pos[0], b_pos[1] - a_pos[1], b_pos[2] - a_pos[2]
    norm = math.sqrt(fx * fx + fy * fy + fz * fz) * math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm <= 0.0:
        return 0.0
    along = min(abs(dx * fx + dy * fy + dz * fz) / norm, 1.0)
    return ramp(math.degrees(math.asin(along)), 0.0, BASELINE_ZERO_DEG, 0.0)


@jit
def pair_weight(
    a_pos: npt.NDArray[np.float64], a_axes: npt.NDArray[np.float64], b_pos: npt.NDArray[np.float64], b_axes: npt.NDArray[np.float64]
) -> float:
    """What a stereo pair's geometry leaves of its credit on any sample: ``pair_rotation_weight``
    times ``baseline_weight``."""
    return pair_rotation_weight(a_axes, b_axes) * baseline_weight(a_pos, a_axes, b_pos, b_axes)


@jit
def stereo_from(
    r_pos: npt.NDArray[np.float64],
    r_axes: npt.NDArray[np.float64],
    r_views: int,
    r_depth: float,
    o_pos: npt.NDArray[np.float64],
    shared: int,
) -> bool:
    """Whether photo r (position, axes, samples seen, mean depth), as the stereo step's
    reference, can take the photo at ``o_pos`` as a partner, sharing ``shared`` samples."""
    if r_views == 0 or shared < STEREO_OVERLAP * r_views:
        return False
    dx, dy, dz = o_pos[0] - r_pos[0], o_pos[1] - r_pos[1], o_pos[2] - r_pos[2]
    base = math.sqrt(dx * dx + dy * dy + dz * dz)
    lo, hi = STEREO_BASE_DEPTH
    if base < lo * r_depth or base > hi * r_depth:
        return False
    return abs(dx * r_axes[0] + dy * r_axes[1] + dz * r_axes[2]) <= STEREO_ALONG_AXIS * base


@jit
def stereo_pair_of(
    a_pos: npt.NDArray[np.float64],
    a_axes: npt.NDArray[np.float64],
    a_views: int,
    a_depth: float,
    b_pos: npt.NDArray[np.float64],
    b_axes: npt.NDArray[np.float64],
    b_views: int,
    b_depth: float,
    shared: int,
) -> bool:
    """Whether two photos sharing ``shared`` samples make a stereo pair the dense step can use
    (see STEREO_AXES_DEG)."""
    if a_axes[0] * b_axes[0] + a_axes[1] * b_axes[1] + a_axes[2] * b_axes[2] < math.cos(math.radians(STEREO_AXES_DEG)):
        return False
    return stereo_from(a_pos, a_axes, a_views, a_depth, b_pos, shared) or stereo_from(b_pos, b_axes, b_views, b_depth, a_pos, shared)


@jit
def stereo_pair(
    a: int,
    b: int,
    shared_ab: int,
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
) -> bool:
    """``stereo_pair_of`` cameras a and b of the per-camera tables."""
    return stereo_pair_of(cam_pos[a], cam_axes[a], n_views[a], depth[a], cam_pos[b], cam_axes[b], n_views[b], depth[b], shared_ab)


#: w1 w3 tabulated over sin(alpha / 2) = sqrt((1 - cos alpha) / 2) in [0, 1], which is
#: nearly even in alpha, linearly interpolated (error below 1e-4): the acos and two
#: exponentials were most of a pair's cost.
PARALLAX_TABLE_SIZE = 4096


def parallax_table() -> np.ndarray:
    """(PARALLAX_TABLE_SIZE + 1,) w1(alpha) w3(alpha) at sin(alpha / 2) = k / PARALLAX_TABLE_SIZE."""
    alpha = 2.0 * np.arcsin(np.linspace(0.0, 1.0, PARALLAX_TABLE_SIZE + 1))
    w1 = 1.0 / (1.0 + np.exp(-K1 * (alpha - ALPHA1)))
    w3 = 1.0 - 1.0 / (1.0 + np.exp(-K3 * (alpha - ALPHA3)))
    return np.ascontiguousarray(w1 * w3)


PARALLAX = parallax_table()


@jit
def parallax_weight(cos_alpha: float, table: npt.NDArray[np.float64]) -> float:
    """w1 w3 of the parallax angle, from the table."""
    t = math.sqrt(0.5 * (1.0 - min(max(cos_alpha, -1.0), 1.0))) * PARALLAX_TABLE_SIZE
    k = min(int(math.floor(t)), PARALLAX_TABLE_SIZE - 1)
    f = t - k
    return table[k] * (1.0 - f) + table[k + 1] * f


@jit
def pair_credit(
    px: float,
    py: float,
    pz: float,
    nx: float,
    ny: float,
    nz: float,
    a_pos: npt.NDArray[np.float64],
    b_pos: npt.NDArray[np.float64],
    pair_w: float,
    axes_w: float,
    far: float,
    table: npt.NDArray[np.float64],
) -> int:
    """q of one pair of cameras for one sample (see the module docstring), as a fixed-point int;
    ``pair_w`` is the pair's ``pair_weight``, ``axes_w`` its ``axes_weight`` (taken on walls
    only), ``table`` the ``PARALLAX`` table."""
    ax, ay, az = a_pos[0] - px, a_pos[1] - py, a_pos[2] - pz
    bx, by, bz = b_pos[0] - px, b_pos[1] - py, b_pos[2] - pz
    da = math.sqrt(ax * ax + ay * ay + az * az)
    db = math.sqrt(bx * bx + by * by + bz * bz)
    if da <= 0.0 or db <= 0.0:
        return 0
    cos_alpha = (ax * bx + ay * by + az * bz) / (da * db)
    cos_a = (nx * ax + ny * ay + nz * az) / da
    cos_b = (nx * bx + ny * by + nz * bz) / db
    cos_t = max(min(cos_a, cos_b), 0.0)
    if cos_alpha > COS_CROWD:
        q = -CROWD_CHARGE * cos_t * pair_w
    else:
        w13 = parallax_weight(cos_alpha, table)
        sin_alpha = math.sqrt(max(1.0 - cos_alpha * cos_alpha, 1e-12))
        w2 = 1.0 - min(max(da, db) * SIN_ALPHA1 / (far * sin_alpha), 1.0)
        q = w13 * w2 * cos_t * pair_w
        if abs(nz) < WALL_NZ:
            q *= axes_w
    return int(math.floor(q * Q_SCALE + 0.5))


@jit
def add_pairs(
    index: npt.NDArray[np.int32],
    handle: int,
    sign: int,
    views: npt.NDArray[np.int32],
    slot_pages: npt.NDArray[np.int16],
    sum_pages: npt.NDArray[np.int64],
    page_of: npt.NDArray[np.int64],
    shift: int,
    shared: npt.NDArray[np.int32],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
) -> None:
    """Add (sign 1) or remove (sign -1) camera ``handle``'s pairs on the samples it sees.

    Sample i's row of the tables (``voar.kernels.pages``: page ``page_of[i >> shift]``) holds
    in slots[:views[i]] the handles of the cameras seeing it and in its sum pair_q[i];
    ``views`` counted before this change (the caller updates it after, makes room for an
    addition and owns the pages written).  Adding
    appends ``handle``; removing takes it out and moves the last handle into its place.
    shared[handle, b] counts the surface samples (positive ``weight``; privacy samples count
    toward no overlap) the two cameras share; for every other camera b that makes a
    ``stereo_pair`` with ``handle`` (decided on their whole overlap, so an addition counts it
    first, and a removal decides before it uncounts), pair_q[i] changes by ``sign`` q.
    """
    n = cam_pos.shape[0]
    mask = (1 << shift) - 1
    if sign > 0:
        for k in range(index.shape[0]):
            i = index[k]
            if weight[i] > 0.0:
                slots = slot_pages[page_of[i >> shift], i & mask]
                for s in range(views[i]):
                    b = slots[s]
                    shared[handle, b] += 1
                    shared[b, handle] += 1
    # The pair's gate and weights depend on the two cameras only: once per other camera.
    pair_w = np.zeros(n)
    axes_w = np.zeros(n)
    for b in range(n):
        if b != handle and shared[handle, b] > 0 and stereo_pair(handle, b, shared[handle, b], n_views, depth, cam_pos, cam_axes):
            pair_w[b] = pair_weight(cam_pos[handle], cam_axes[handle], cam_pos[b], cam_axes[b])
            axes_w[b] = axes_weight(cam_axes[handle], cam_axes[b])
    for k in range(index.shape[0]):
        i = index[k]
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        count = views[i]
        page, row = page_of[i >> shift], i & mask
        slots = slot_pages[page, row]
        own = -1
        for s in range(count):
            b = slots[s]
            if b == handle and own < 0 and sign < 0:
                own = s
                continue
            if pair_w[b] > 0.0:
                sum_pages[page, row] += sign * pair_credit(
                    px, py, pz, nx, ny, nz, cam_pos[handle], cam_pos[b], pair_w[b], axes_w[b], far, table
                )
            if sign < 0 and weight[i] > 0.0:
                shared[handle, b] -= 1
                shared[b, handle] -= 1
        if sign > 0:
            slots[count] = handle
        else:
            slots[own] = slots[count - 1]
            slots[count - 1] = -1


@jit
def sample_value(h: float) -> float:
    """A sample's credit in [0, 1) for its reconstructability ``h`` (see H_FIRST)."""
    return FIRST_SHARE * (1.0 - math.exp(-h / H_FIRST)) + (1.0 - FIRST_SHARE) * (1.0 - math.exp(-h / H_REDUNDANT))


@jit
def sample_values(pair_q: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """``sample_value`` of every sample's fixed-point pair sum (0 where it has no pair)."""
    out = np.zeros(pair_q.shape[0])
    for i in range(pair_q.shape[0]):
        if pair_q[i] > 0:
            out[i] = sample_value(pair_q[i] / Q_SCALE)
    return out


#: Fixed point of a sample's credit (w ``sample_value(h)``, or a seen privacy sample's w), so
#: that the sum over samples is the same integer whether a network was scored from scratch or
#: changed from another by the samples its changed cameras see (``pair_delta``).
CREDIT_SCALE = float(1 << 28)


@jit
def credit_of(w: float, q: int, v: int) -> int:
    """One sample's fixed-point credit: weight ``w``, pair sum ``q``, ``v`` cameras seeing it."""
    if w > 0.0:
        if q > 0:
            return int(math.floor(w * sample_value(q / Q_SCALE) * CREDIT_SCALE + 0.5))
        return 0
    if w < 0.0 and v >= 1:
        return int(math.floor(w * CREDIT_SCALE + 0.5))
    return 0


@jit
def sample_credit_fixed(views: npt.NDArray[np.int32], pair_q: npt.NDArray[np.int64], weight: npt.NDArray[np.float64]) -> int:
    """Sum of ``credit_of`` over every sample."""
    total = 0
    for i in range(views.shape[0]):
        total += credit_of(weight[i], pair_q[i], views[i])
    return total


@jit
def surface_credits(pair_q: npt.NDArray[np.int64], weight: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Each surface sample's ``credit_of`` (0 for privacy samples, whose credit depends on views)."""
    out = np.zeros(pair_q.shape[0], np.int64)
    for i in range(pair_q.shape[0]):
        if weight[i] > 0.0:
            out[i] = credit_of(weight[i], pair_q[i], 1)
    return out


@jit
def partner_value(
    a_pos: npt.NDArray[np.float64],
    a_axes: npt.NDArray[np.float64],
    a_views: int,
    a_depth: float,
    b_pos: npt.NDArray[np.float64],
    b_axes: npt.NDArray[np.float64],
    shared: int,
) -> int:
    """What the photo at ``b_pos`` adds to photo a's partner count (module docstring), the two
    sharing ``shared`` samples: 1 for a stereo partner, -1 for a crowder, else 0."""
    if a_views == 0 or shared < PARTNER_OVERLAP * a_views:
        return 0
    if a_axes[0] * b_axes[0] + a_axes[1] * b_axes[1] + a_axes[2] * b_axes[2] < math.cos(math.radians(PARTNER_CONVERGENCE_DEG)):
        return 0
    if in_plane_rotation(a_axes, b_axes) > math.radians(PARTNER_ROTATION_DEG):
        return 0
    dx, dy, dz = b_pos[0] - a_pos[0], b_pos[1] - a_pos[1], b_pos[2] - a_pos[2]
    ratio = math.sqrt(dx * dx + dy * dy + dz * dz) / max(a_depth, 1e-9)
    lo, hi = PARTNER_BASE_DEPTH
    if lo <= ratio <= hi:
        return 1
    if CROWD_BASE_DEPTH[0] <= ratio < CROWD_BASE_DEPTH[1]:
        return -1
    return 0


@jit
def partner_credit(count: int) -> int:
    """A photo's partner term from its count of partners less crowders."""
    return max(min(count, PARTNER_CAP), -PARTNER_CAP)


@jit
def partner_totals(
    active: npt.NDArray[np.bool_],
    shared: npt.NDArray[np.int32],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    handles: npt.NDArray[np.int64],
    out: npt.NDArray[np.int64],
) -> None:
    """out[h] = camera h's stereo partners less its crowders, uncapped, for the ``handles``
    listed (the partner term holds each within PARTNER_CAP; ``pair_delta`` needs the count
    behind the cap)."""
    n = active.shape[0]
    for t in range(handles.shape[0]):
        a = handles[t]
        out[a] = 0
        if not active[a] or n_views[a] == 0:
            continue
        found = 0
        for b in range(n):
            if b != a and active[b] and shared[a, b] > 0:
                found += partner_value(cam_pos[a], cam_axes[a], n_views[a], depth[a], cam_pos[b], cam_axes[b], shared[a, b])
        out[a] = found


@jit
def pair_delta(
    views: npt.NDArray[np.int32],
    slot_pages: npt.NDArray[np.int16],
    sum_pages: npt.NDArray[np.int64],
    page_of: npt.NDArray[np.int64],
    shift: int,
    shared: npt.NDArray[np.int32],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
    active: npt.NDArray[np.bool_],
    pcount: npt.NDArray[np.int64],
    rem: npt.NDArray[np.int64],
    rem_index: npt.NDArray[np.int32],
    rem_ptr: npt.NDArray[np.int64],
    add_pos: npt.NDArray[np.float64],
    add_axes: npt.NDArray[np.float64],
    add_views: npt.NDArray[np.int64],
    add_depth: npt.NDArray[np.float64],
    add_index: npt.NDArray[np.int32],
    add_ptr: npt.NDArray[np.int64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    far: float,
    table: npt.NDArray[np.float64],
    stamp: npt.NDArray[np.int64],
    loc: npt.NDArray[np.int64],
    mark: int,
) -> tuple[int, int]:
    """(change of the summed ``credit_of``, change of the capped partner sum) if the cameras
    at handles ``rem`` (their samples ``rem_index[rem_ptr[j]:rem_ptr[j + 1]]``) left a network
    and cameras at ``add_pos`` (axes, surface views, mean depth, samples) joined it, read from
    the network's tables without changing them.

    Pairs of two unchanged cameras keep their gate and their q (a gate depends on the two
    cameras alone), so only the changed cameras' pairs on the samples they see are counted:
    the cost follows the change, not the site.  ``stamp`` and ``loc`` are (n,) scratch, and
    ``mark`` a value ``stamp`` does not yet hold.
    """
    n_h = cam_pos.shape[0]
    mask = (1 << shift) - 1
    kr, ka = rem.shape[0], add_pos.shape[0]
    rem_j = np.full(n_h, -1, np.int64)
    for j in range(kr):
        rem_j[rem[j]] = j
    refs = rem_ptr[kr] + add_ptr[ka]
    touched = np.empty(refs, np.int64)
    n_t = 0
    for k in range(rem_ptr[kr]):
        i = rem_index[k]
        if stamp[i] != mark:
            stamp[i], loc[i], touched[n_t] = mark, n_t, i
            n_t += 1
    for k in range(add_ptr[ka]):
        i = add_index[k]
        if stamp[i] != mark:
            stamp[i], loc[i], touched[n_t] = mark, n_t, i
            n_t += 1
    n_rem = np.zeros(n_t, np.int64)
    for k in range(rem_ptr[kr]):
        n_rem[loc[rem_index[k]]] += 1
    # The added cameras seeing each touched sample, in CSR over the touched samples.
    a_ptr = np.zeros(n_t + 1, np.int64)
    for k in range(add_ptr[ka]):
        a_ptr[loc[add_index[k]] + 1] += 1
    for t in range(n_t):
        a_ptr[t + 1] += a_ptr[t]
    a_list = np.empty(add_ptr[ka], np.int64)
    fill = a_ptr[:n_t].copy()
    for a in range(ka):
        for k in range(add_ptr[a], add_ptr[a + 1]):
            t = loc[add_index[k]]
            a_list[fill[t]] = a
            fill[t] += 1
    # Overlaps of each added camera with the cameras staying (columns < n_h) and with the
    # other added ones (n_h + a), over surface samples as ``add_pairs`` counts them.
    sh = np.zeros((ka, n_h + ka), np.int64)
    for a in range(ka):
        for k in range(add_ptr[a], add_ptr[a + 1]):
            i = add_index[k]
            if weight[i] > 0.0:
                slots = slot_pages[page_of[i >> shift], i & mask]
                for s in range(views[i]):
                    b = slots[s]
                    if rem_j[b] < 0:
                        sh[a, b] += 1
                t = loc[i]
                for u in range(a_ptr[t], a_ptr[t + 1]):
                    if a_list[u] != a:
                        sh[a, n_h + a_list[u]] += 1
    pw_add = np.zeros((ka, n_h + ka))
    aw_add = np.zeros((ka, n_h + ka))
    for a in range(ka):
        for b in range(n_h):
            if sh[a, b] > 0 and stereo_pair_of(
                add_pos[a], add_axes[a], add_views[a], add_depth[a], cam_pos[b], cam_axes[b], n_views[b], depth[b], sh[a, b]
            ):
                pw_add[a, b] = pair_weight(add_pos[a], add_axes[a], cam_pos[b], cam_axes[b])
                aw_add[a, b] = axes_weight(add_axes[a], cam_axes[b])
        for c in range(ka):
            if (
                c != a
                and sh[a, n_h + c] > 0
                and stereo_pair_of(
                    add_pos[a], add_axes[a], add_views[a], add_depth[a], add_pos[c], add_axes[c], add_views[c], add_depth[c], sh[a, n_h + c]
                )
            ):
                pw_add[a, n_h + c] = pair_weight(add_pos[a], add_axes[a], add_pos[c], add_axes[c])
                aw_add[a, n_h + c] = axes_weight(add_axes[a], add_axes[c])
    pw_rem = np.zeros((kr, n_h))
    aw_rem = np.zeros((kr, n_h))
    for j in range(kr):
        r = rem[j]
        for b in range(n_h):
            if b != r and active[b] and shared[r, b] > 0 and stereo_pair(r, b, shared[r, b], n_views, depth, cam_pos, cam_axes):
                pw_rem[j, b] = pair_weight(cam_pos[r], cam_axes[r], cam_pos[b], cam_axes[b])
                aw_rem[j, b] = axes_weight(cam_axes[r], cam_axes[b])
    d_credit = 0
    for t in range(n_t):
        i = touched[t]
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        v = views[i]
        page, row = page_of[i >> shift], i & mask
        slots = slot_pages[page, row]
        pair_q = sum_pages[page, row]
        gone = 0
        for s in range(v):
            r = slots[s]
            j = rem_j[r]
            if j < 0:
                continue
            for s2 in range(v):
                b = slots[s2]
                # A pair of two leaving cameras is counted once, from the first of them.
                if b == r or (rem_j[b] >= 0 and rem_j[b] < j):
                    continue
                if pw_rem[j, b] > 0.0:
                    gone += pair_credit(px, py, pz, nx, ny, nz, cam_pos[r], cam_pos[b], pw_rem[j, b], aw_rem[j, b], far, table)
        came = 0
        for u in range(a_ptr[t], a_ptr[t + 1]):
            a = a_list[u]
            for s in range(v):
                b = slots[s]
                if rem_j[b] < 0 and pw_add[a, b] > 0.0:
                    came += pair_credit(px, py, pz, nx, ny, nz, add_pos[a], cam_pos[b], pw_add[a, b], aw_add[a, b], far, table)
            for u2 in range(u + 1, a_ptr[t + 1]):
                c = a_list[u2]
                if pw_add[a, n_h + c] > 0.0:
                    came += pair_credit(px, py, pz, nx, ny, nz, add_pos[a], add_pos[c], pw_add[a, n_h + c], aw_add[a, n_h + c], far, table)
        w = weight[i]
        after_v = v - n_rem[t] + (a_ptr[t + 1] - a_ptr[t])
        d_credit += credit_of(w, pair_q - gone + came, after_v) - credit_of(w, pair_q, v)
    # Partners: the changed cameras' own, and the counts of the cameras they share samples with.
    d_count = np.zeros(n_h, np.int64)
    d_partners = 0
    for j in range(kr):
        r = rem[j]
        d_partners -= partner_credit(pcount[r])
        for b in range(n_h):
            if rem_j[b] < 0 and active[b] and shared[r, b] > 0:
                d_count[b] -= partner_value(cam_pos[b], cam_axes[b], n_views[b], depth[b], cam_pos[r], cam_axes[r], shared[b, r])
    for a in range(ka):
        own = 0
        for b in range(n_h):
            if sh[a, b] > 0:
                if add_views[a] > 0:
                    own += partner_value(add_pos[a], add_axes[a], add_views[a], add_depth[a], cam_pos[b], cam_axes[b], sh[a, b])
                if n_views[b] > 0:
                    d_count[b] += partner_value(cam_pos[b], cam_axes[b], n_views[b], depth[b], add_pos[a], add_axes[a], sh[a, b])
        for c in range(ka):
            if c != a and sh[a, n_h + c] > 0 and add_views[a] > 0:
                own += partner_value(add_pos[a], add_axes[a], add_views[a], add_depth[a], add_pos[c], add_axes[c], sh[a, n_h + c])
        d_partners += partner_credit(own)
    for b in range(n_h):
        if d_count[b] != 0:
            d_partners += partner_credit(pcount[b] + d_count[b]) - partner_credit(pcount[b])
    return d_credit, d_partners


@jit
def overlap_rotations(
    active: npt.NDArray[np.bool_], shared: npt.NDArray[np.int32], n_views: npt.NDArray[np.int64], cam_axes: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """In-plane rotation (deg) of every pair of active cameras sharing at least PARTNER_OVERLAP
    of the smaller one's samples (the report's ``overlap_rotation_deg``)."""
    n = active.shape[0]
    # Counted first: an array for every possible pair would take gigabytes on a large grid.
    count = 0
    for a in range(n):
        for b in range(a + 1, n):
            if active[a] and active[b] and shared[a, b] >= PARTNER_OVERLAP * max(min(n_views[a], n_views[b]), 1):
                count += 1
    out = np.empty(count)
    k = 0
    for a in range(n):
        for b in range(a + 1, n):
            if active[a] and active[b] and shared[a, b] >= PARTNER_OVERLAP * max(min(n_views[a], n_views[b]), 1):
                out[k] = math.degrees(in_plane_rotation(cam_axes[a], cam_axes[b]))
                k += 1
    return out


@jit
def sky_rays(
    pose: npt.NDArray[np.float64],
    heights: npt.NDArray[np.float64],
    gx0: float,
    gy0: float,
    cell: float,
    tan_h: float,
    tan_v: float,
    reach: float,
    step: float,
) -> int:
    """How many of a SKY_RAYS x SKY_RAYS grid of image rays meet no terrain within ``reach``."""
    f = camera_axes(pose[3], pose[4])
    ny, nx = heights.shape
    x_lo, x_hi = gx0, gx0 + (nx - 1) * cell
    y_lo, y_hi = gy0 - (ny - 1) * cell, gy0
    misses = 0
    for i in range(SKY_RAYS):
        for j in range(SKY_RAYS):
            sx = (2.0 * (i + 0.5) / SKY_RAYS - 1.0) * tan_h
            sy = (2.0 * (j + 0.5) / SKY_RAYS - 1.0) * tan_v
            dx = f[0] + sx * f[3] + sy * f[6]
            dy = f[1] + sx * f[4] + sy * f[7]
            dz = f[2] + sx * f[5] + sy * f[8]
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / norm, dy / norm, dz / norm
            hit = False
            for k in range(1, int(reach / step) + 1):
                t = k * step
                x, y, z = pose[0] + t * dx, pose[1] + t * dy, pose[2] + t * dz
                if x < x_lo or x > x_hi or y < y_lo or y > y_hi:
                    break
                if z <= _bilinear(heights, gx0, gy0, cell, x, y):
                    hit = True
                    break
            if not hit:
                misses += 1
    return misses


class PairState:
    """The reconstruction objective's per-network counts, changed in place while a network is
    built, then frozen in its ``NetworkState``.

    Cameras live in *handles*, rows of the small per-camera tables; ``handles`` maps each
    camera's pose bytes to the handles holding it (a pose may appear twice).  The per-sample
    rows (camera slots, pair sums) live in ``pool``'s pages (``voar.kernels.pages``), shared
    with the networks this one was copied from until it writes them.
    """

    SLOT_STEP = SLOT_STEP

    def __init__(self, n_samples: int, n_handles: int, pool: PagePool | None = None) -> None:
        self.pool = pool if pool is not None else PagePool(n_samples)
        self.page_of = self.pool.table()
        self.shared = np.zeros((n_handles, n_handles), np.int32)
        self.cam_pos = np.zeros((n_handles, 3))
        self.cam_axes = np.zeros((n_handles, 9))
        self.n_views = np.zeros(n_handles, np.int64)
        self.depth = np.zeros(n_handles)
        self.sky = np.zeros(n_handles, np.int64)
        self.active = np.zeros(n_handles, np.bool_)
        #: Every stereo partner of each camera, uncapped (``refresh_partners`` keeps it).
        self.pcount = np.zeros(n_handles, np.int64)
        self.handles: dict[bytes, tuple[int, ...]] = {}
        self._rows: tuple[np.ndarray, np.ndarray] | None = None

    def __del__(self) -> None:
        page_of = getattr(self, "page_of", None)
        if page_of is not None:
            self.pool.release(page_of)

    @property
    def slots(self) -> np.ndarray:
        """(samples, width) int16: the handles of the cameras seeing each sample, -1 after."""
        return self._plain()[0]

    @property
    def pair_q(self) -> np.ndarray:
        """(samples,) int64: each sample's summed pair quality, in units of 2**-24."""
        return self._plain()[1]

    def _plain(self) -> tuple[np.ndarray, np.ndarray]:
        if self._rows is None:
            self._rows = self.pool.gather(self.page_of)
        return self._rows

    def copy(self) -> PairState:
        out = PairState.__new__(PairState)
        for name in ("shared", "cam_pos", "cam_axes", "n_views", "depth", "sky", "active", "pcount"):
            setattr(out, name, getattr(self, name).copy())
        out.pool = self.pool
        out.page_of = self.pool.share(self.page_of)
        out.handles = dict(self.handles)
        out._rows = None
        return out

    def _free_handle(self) -> int:
        free = np.flatnonzero(~self.active)
        if free.size:
            return int(free[0])
        n = self.active.shape[0]
        grow = max(8, n // 2)
        self.shared = np.pad(self.shared, ((0, grow), (0, grow)))
        self.cam_pos = np.pad(self.cam_pos, ((0, grow), (0, 0)))
        self.cam_axes = np.pad(self.cam_axes, ((0, grow), (0, 0)))
        for name in ("n_views", "depth", "sky", "active", "pcount"):
            setattr(self, name, np.pad(getattr(self, name), (0, grow)))
        return n

    def add(self, key: bytes, pose: npt.NDArray[np.float64], cam: CameraViews, views: npt.NDArray[np.int32], scene: Scene) -> None:
        """Add one camera (its ``CameraViews`` ``cam``) before its views are counted in ``views``."""
        h = self._free_handle()
        if h >= np.iinfo(np.int16).max:
            raise ValueError("too many cameras for the reconstruction objective's slot table")
        pose = np.asarray(pose, dtype=np.float64)
        self.cam_pos[h] = pose[:3]
        self.cam_axes[h] = camera_axes(float(pose[3]), float(pose[4]))
        surface = scene.weight[cam.index] > 0
        self.n_views[h] = int(surface.sum())
        self.depth[h] = float(cam.dist_m[surface].mean()) if surface.any() else 0.0
        self.sky[h] = cam.sky
        self.active[h] = True
        if cam.n:
            self.pool.widen(int(views[cam.index].max()) + 1)
        self._pairs(cam, h, 1, views, scene)
        self.handles[key] = self.handles.get(key, ()) + (h,)

    def _pairs(self, cam: CameraViews, h: int, sign: int, views: npt.NDArray[np.int32], scene: Scene) -> None:
        """``add_pairs`` of camera handle ``h`` on this state's tables."""
        pool = self.pool
        self._rows = None
        with pool.lock:
            pool.own(self.page_of, cam.index)
            add_pairs(
                cam.index,
                h,
                sign,
                views,
                pool.slot_pages,
                pool.sum_pages,
                self.page_of,
                PAGE_SHIFT,
                self.shared,
                self.n_views,
                self.depth,
                scene.xyz,
                scene.normal,
                scene.weight,
                self.cam_pos,
                self.cam_axes,
                scene.far_m,
                PARALLAX,
            )

    def remove(self, key: bytes, cam: CameraViews, views: npt.NDArray[np.int32], scene: Scene) -> None:
        """Remove one camera holding pose ``key``, before its views leave ``views``."""
        *rest, h = self.handles[key]
        if rest:
            self.handles[key] = tuple(rest)
        else:
            del self.handles[key]
        self._pairs(cam, h, -1, views, scene)
        self.active[h] = False
        self.n_views[h] = 0
        self.sky[h] = 0

    def refresh_partners(self, handles: npt.NDArray[np.int64] | None = None) -> None:
        """Count again the partners (``pcount``) of ``handles`` (default: every camera)."""
        which = np.flatnonzero(self.active) if handles is None else np.asarray(handles, np.int64)
        partner_totals(self.active, self.shared, self.n_views, self.depth, self.cam_pos, self.cam_axes, which, self.pcount)

    def partner_sum(self) -> int:
        """The partner term's count: each active camera's partners less crowders, within PARTNER_CAP."""
        return int(np.clip(self.pcount[self.active], -PARTNER_CAP, PARTNER_CAP).sum())

    def partner_counts(self) -> np.ndarray:
        """(handles,) each camera's stereo partners less its crowders, uncapped (0 for free handles)."""
        out = np.zeros(self.active.shape[0], np.int64)
        partner_totals(self.active, self.shared, self.n_views, self.depth, self.cam_pos, self.cam_axes, np.flatnonzero(self.active), out)
        return out

    def partners(self) -> np.ndarray:
        """(handles,) each camera's stereo partners less its crowders, within PARTNER_CAP."""
        return np.clip(self.partner_counts(), -PARTNER_CAP, PARTNER_CAP)


def total_weight(scene: Scene) -> float:
    """Sum of the surface samples' (positive) weights, the scale of the photo terms."""
    cached = scene.__dict__.get("_total_weight")
    if cached is None:
        cached = float(scene.weight[scene.weight > 0].sum())
        scene.__dict__["_total_weight"] = cached
    return cached


#: A network's score in integers: (summed ``credit_of``, capped partner sum, sky rays).
ScoreParts = tuple[int, int, int]


def score_parts(views: npt.NDArray[np.int32], pairs: PairState, scene: Scene) -> ScoreParts:
    """The integers ``score_of`` makes a network's score of (``pairs.pcount`` up to date)."""
    return int(sample_credit_fixed(views, pairs.pair_q, scene.weight)), pairs.partner_sum(), int(pairs.sky[pairs.active].sum())


def score_of(parts: ScoreParts, scene: Scene, n_cam: int) -> float:
    """Samples' reconstructability, plus the photos' partners, minus their sky."""
    credit, partners, sky = parts
    value = credit / CREDIT_SCALE
    if n_cam:
        per_photo = total_weight(scene) / n_cam
        value += PARTNER_WEIGHT * per_photo * partners / 2.0
        value -= SKY_WEIGHT * per_photo * sky / (SKY_RAYS * SKY_RAYS)
    return value


def camera_sky(scene: Scene, pose: npt.NDArray[np.float64]) -> int:
    """Rays of the SKY_RAYS x SKY_RAYS grid from ``pose`` that see nothing of the site."""
    return int(
        sky_rays(
            np.ascontiguousarray(pose, dtype=np.float64),
            scene.heights,
            scene.gx0,
            scene.gy0,
            scene.cell,
            scene.tan_half_h,
            scene.tan_half_v,
            2.0 * scene.far_m,
            scene.cell,
        )
    )
