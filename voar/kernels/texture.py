"""Band-limited 3D solid noise: the procedural texture ``voar simulate`` paints surfaces with.

The texture is a function of the 3D point only, so a surface point has the same brightness
from every view; what a view changes is only how much fine detail survives band-limiting.

Noise (Perlin's improved gradient noise, SIGGRAPH 2002): every integer lattice point carries
one of 16 gradients (the 12 cube edges plus 4 repeats) picked by an integer hash of
(ix, iy, iz, octave, seed); the noise at a point is the quintic (6t^5 - 15t^4 + 10t^3)
interpolation of the eight corners' gradient dot offsets.  Octave k has wavelength
``base / 2^k``, amplitude ``PERSISTENCE^k`` and its own lattice offset (so the octaves' zero
crossings at lattice points do not line up into a visible grid).

Band-limiting: a pixel whose footprint on the surface is ``f`` metres keeps octave k at full
weight while its wavelength is at least ``4 f``, fades it with a smoothstep to zero at
``2 f`` (the Nyquist wavelength) and drops every finer octave.  The sum is divided by
max(sum of the weights used, 1): while octave 0 is at full weight (``f <= base / 4``) that is
the sum of the weights, so the output stays within about [-1, 1] and its contrast changes
little with range (standard deviation 0.10 at footprints up to 1 cm, 0.12 at 10 cm, 0.19 at
1 m, 0.27 for octave 0 alone); beyond it the texture fades smoothly to flat instead of
aliasing.

Exactness at UTM-sized coordinates (~5e6 m): lattice coordinates are floored to int64 before
the fractional part is taken (no int32 overflow, no float32 anywhere); only the low 32 bits
of a lattice index enter the hash, so the pattern repeats every 2^32 cells of an octave
(>= 134 000 km at the default 8 m base and 9 octaves) and stays continuous across the wrap.
The hash works on 32-bit values held in int64 whose products stay below 2^59, so it is the
same integer in the kernel, in plain Python (``NUMBA_DISABLE_JIT=1``) and in NumPy.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from voar.errors import SimulateError
from voar.kernels._jit import jit

PERSISTENCE = 0.8
"""Amplitude ratio between consecutive octaves.  Between pink (2^-0.5) and the 1/f amplitude
spectrum of natural images (1): at 0.6 the pixel-scale octaves are too faint for SIFT (under
100 keypoints in a 640x480 view from 20 m, against over 2000 at 0.8)."""

MAX_OCTAVES = 30

_M32 = 0xFFFFFFFF
_MIX = 0x45D9F3B

#: Improved-noise gradients: the 12 edge midpoints of a cube, plus 4 repeats to make 16.
GRADIENTS = np.array(
    [
        [1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0],
        [1, 0, 1], [-1, 0, 1], [1, 0, -1], [-1, 0, -1],
        [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1],
        [1, 1, 0], [-1, 1, 0], [0, -1, 1], [0, -1, -1],
    ],
    dtype=np.float64,
)  # fmt: skip


@jit
def _hash32(x: int | np.int64) -> int | np.int64:
    """A bijective 32-bit integer mix (two xorshift-multiply rounds) of 0 <= x < 2^32."""
    x = (((x >> 16) ^ x) * _MIX) & _M32
    x = (((x >> 16) ^ x) * _MIX) & _M32
    return (x >> 16) ^ x


@jit
def _octave_fade(wavelength_m: float, footprint_m: float) -> float:
    """Weight in [0, 1] of an octave: 1 for wavelength >= 4 footprints, 0 at <= 2, smoothstep between.

    Non-decreasing in the wavelength and non-increasing in the footprint.
    """
    if wavelength_m >= 4.0 * footprint_m:
        return 1.0
    if wavelength_m <= 2.0 * footprint_m:
        return 0.0
    t = (wavelength_m - 2.0 * footprint_m) / (2.0 * footprint_m)
    return t * t * (3.0 - 2.0 * t)


@jit
def _quintic(t: float) -> float:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@jit
def _corner(h: int | np.int64, fx: float, fy: float, fz: float) -> float:
    g = h & 15
    return GRADIENTS[g, 0] * fx + GRADIENTS[g, 1] * fy + GRADIENTS[g, 2] * fz


@jit
def _gradient_noise(u: float, v: float, w: float, salt: int | np.int64) -> float:
    """Improved gradient noise of one octave at lattice coordinates (u, v, w)."""
    ix = math.floor(u)
    iy = math.floor(v)
    iz = math.floor(w)
    fx = u - ix
    fy = v - iy
    fz = w - iz
    x0 = ix & _M32
    x1 = (ix + 1) & _M32
    y0 = iy & _M32
    y1 = (iy + 1) & _M32
    z0 = iz & _M32
    z1 = (iz + 1) & _M32
    hx0 = _hash32(salt ^ x0)
    hx1 = _hash32(salt ^ x1)
    h00 = _hash32(hx0 ^ y0)
    h10 = _hash32(hx1 ^ y0)
    h01 = _hash32(hx0 ^ y1)
    h11 = _hash32(hx1 ^ y1)
    n000 = _corner(_hash32(h00 ^ z0), fx, fy, fz)
    n100 = _corner(_hash32(h10 ^ z0), fx - 1.0, fy, fz)
    n010 = _corner(_hash32(h01 ^ z0), fx, fy - 1.0, fz)
    n110 = _corner(_hash32(h11 ^ z0), fx - 1.0, fy - 1.0, fz)
    n001 = _corner(_hash32(h00 ^ z1), fx, fy, fz - 1.0)
    n101 = _corner(_hash32(h10 ^ z1), fx - 1.0, fy, fz - 1.0)
    n011 = _corner(_hash32(h01 ^ z1), fx, fy - 1.0, fz - 1.0)
    n111 = _corner(_hash32(h11 ^ z1), fx - 1.0, fy - 1.0, fz - 1.0)
    sx = _quintic(fx)
    sy = _quintic(fy)
    sz = _quintic(fz)
    a00 = n000 + sx * (n100 - n000)
    a10 = n010 + sx * (n110 - n010)
    a01 = n001 + sx * (n101 - n001)
    a11 = n011 + sx * (n111 - n011)
    b0 = a00 + sy * (a10 - a00)
    b1 = a01 + sy * (a11 - a01)
    return b0 + sz * (b1 - b0)


@jit
def _octave_tables(
    seed: int | np.int64, base_wavelength_m: float, octaves: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Per-octave wavelength, frequency, amplitude, hash salt and lattice offsets (octaves, 3)."""
    s = _hash32(seed & _M32)
    s = _hash32(s ^ ((seed >> 32) & _M32))
    wavelength = np.empty(octaves)
    frequency = np.empty(octaves)
    amplitude = np.empty(octaves)
    salt = np.empty(octaves, np.int64)
    offset = np.empty((octaves, 3))
    scale = 1.0
    amp = 1.0
    for k in range(octaves):
        # running products, not powers: x**k may round differently in numba and in Python
        wavelength[k] = base_wavelength_m / scale
        frequency[k] = scale / base_wavelength_m
        amplitude[k] = amp
        salt[k] = _hash32(s ^ k)
        for a in range(3):
            offset[k, a] = (_hash32(salt[k] ^ (a + 1)) & 0xFFFF) / 65536.0
        scale *= 2.0
        amp *= PERSISTENCE
    return wavelength, frequency, amplitude, salt, offset


@jit
def _solid_noise(
    points: npt.NDArray[np.float64],
    footprint_m: npt.NDArray[np.float64],
    seed: int | np.int64,
    base_wavelength_m: float,
    octaves: int,
    out: npt.NDArray[np.float64],
) -> None:
    """out[i] = band-limited fractal gradient noise at points[i] (see the module docstring).

    points : (n, 3) float64, footprint_m : (n,) float64 >= 0, out : (n,) float64.
    """
    wavelength, frequency, amplitude, salt, offset = _octave_tables(seed, base_wavelength_m, octaves)
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        f = footprint_m[i]
        total = 0.0
        weight_sum = 0.0
        for k in range(octaves):
            fade = _octave_fade(wavelength[k], f)
            if fade == 0.0:
                break  # wavelengths only shrink: every later octave has weight 0 too
            weight = amplitude[k] * fade
            n = _gradient_noise(
                x * frequency[k] + offset[k, 0],
                y * frequency[k] + offset[k, 1],
                z * frequency[k] + offset[k, 2],
                salt[k],
            )
            total += weight * n
            weight_sum += weight
        out[i] = total / max(weight_sum, 1.0)


def solid_noise(
    points: np.ndarray,
    footprint_m: np.ndarray,
    seed: int = 0,
    base_wavelength_m: float = 8.0,
    octaves: int = 9,
) -> np.ndarray:
    """Band-limited fractal 3D gradient noise at surface points.

    Parameters
    ----------
    points : (n, 3) float64
        Points in local metres (any magnitude up to UTM coordinates; nothing is subtracted).
    footprint_m : (n,) float64
        Size of the pixel that sees each point, on the surface, metres (>= 0; 0 keeps every octave).
    seed : int
        Selects the pattern; any int64.
    base_wavelength_m : float
        Wavelength of the coarsest octave.
    octaves : int
        Number of octaves, 1 to ``MAX_OCTAVES``; octave k has wavelength ``base / 2^k``.

    Returns
    -------
    (n,) float64
        Noise in about [-1, 1]; the same point and footprint give the same value bit for bit.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    footprint_m = np.ascontiguousarray(footprint_m, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise SimulateError(f"points must be an (n, 3) array, not shape {points.shape}; pass one x, y, z row per point.")
    if footprint_m.shape != (points.shape[0],):
        raise SimulateError(f"footprint_m must be an ({points.shape[0]},) array, one value per point, not shape {footprint_m.shape}.")
    if not (math.isfinite(base_wavelength_m) and base_wavelength_m > 0.0):
        raise SimulateError(f"base_wavelength_m must be a positive number of metres, not {base_wavelength_m!r}.")
    if int(octaves) != octaves or not 1 <= octaves <= MAX_OCTAVES:
        raise SimulateError(f"octaves must be a whole number from 1 to {MAX_OCTAVES}, not {octaves!r}.")
    if not -(2**63) <= int(seed) < 2**63:
        raise SimulateError(f"seed must fit in a signed 64-bit integer, not {seed!r}.")
    out = np.empty(points.shape[0])
    if points.shape[0] == 0:
        return out
    if not (np.isfinite(footprint_m).all() and footprint_m.min() >= 0.0):
        raise SimulateError("footprint_m must be finite and >= 0 everywhere; a point seen by no pixel has no footprint.")
    reach = float(np.abs(points).max())
    if not math.isfinite(reach):
        raise SimulateError("points must be finite everywhere; drop rays that hit nothing before shading.")
    if reach * 2.0 ** (octaves - 1) / base_wavelength_m >= 2.0**52:
        raise SimulateError(
            f"coordinates up to {reach:.3g} m are too large for {octaves} octaves of a {base_wavelength_m} m base "
            "wavelength; use fewer octaves or a longer base wavelength."
        )
    _solid_noise(points, footprint_m, np.int64(seed), float(base_wavelength_m), int(octaves), out)
    return out
