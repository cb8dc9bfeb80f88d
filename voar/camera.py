"""Camera intrinsics, the sensor catalog, and ground sample distance (thesis eq. 3.1).

Every camera is an ideal pinhole: a sensor of ``sensor_w_mm x sensor_h_mm`` behind a lens of
true focal length ``focal_mm`` (not the 35 mm equivalent), read out as ``image_w_px x
image_h_px`` pixels.  Thesis eq. 3.1, ``h = H f / d``, relates the sensor height ``h`` to the
height ``H`` of the frustum's far plane at distance ``d``; so ``H = h d / f`` and one pixel
covers

    GSD = H / image_h_px = pixel_pitch * d / f

on a plane perpendicular to the optical axis.  The pitch used is the larger of the two pixel
dimensions, so the GSD is never optimistic.  Lens distortion is ignored: for the GoPro's
fisheye lens this is right at the image centre and too narrow towards the edges.

Two checks against the thesis (both in ``tests/test_camera.py``):

- The MATLAB code sets a far plane of 45 m for the wanted 0.5 cm/px.  The Nikon D7100 with its
  35 mm lens reaches 0.5 cm/px at 44.7 m, and the code's own camera (f = 14 mm, 4000 x 3000 px
  on a 1.55 um pixel) gives 5.0 mm/px at 45 m; both agree.
- A stock GoPro Hero3 Black (2.77 mm lens) needs about 9 m for 0.5 cm/px and gives 2.5 cm/px at
  45 m, so for that camera the 45 m far plane does not meet the thesis' own target.  Fig. 3.3's
  ordering (2 MP video coarsest, then 12 MP photo, then the Nikon) holds at every distance.
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from voar.errors import CameraError

__all__ = [
    "CATALOG",
    "PITCH_MAX_LIMIT_DEG",
    "PITCH_MIN_LIMIT_DEG",
    "Camera",
    "custom_camera",
    "get_camera",
    "list_cameras",
]

#: Widest gimbal pitch range VOAR accepts (degrees, 0 = horizon, -90 = nadir).  Past -120 the
#: camera looks back under the aircraft; past +45 it sees mostly sky.
PITCH_MIN_LIMIT_DEG = -120.0
PITCH_MAX_LIMIT_DEG = 45.0

# Diagonal of a 36 x 24 mm frame: 35 mm-equivalent focal lengths scale by diagonals (CIPA DC-004).
_FULL_FRAME_DIAG_MM = math.hypot(36.0, 24.0)

# Real pixels are square; a camera whose sensor and image give pixels more oblong than this was
# given with its sensor and image in different orientations, or the image is a crop of the sensor.
_MAX_PIXEL_ASPECT = 1.5

_NAME_RE = re.compile(r"^[a-z0-9]+(?:-[a-z0-9]+)*$")


def _show(value: object) -> str:
    # NumPy scalars print as e.g. np.float64(0.0); users wrote 0.0.
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return repr(int(value))
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return repr(float(value))
    return repr(value)


def _fail(camera: str, field: str, value: object, requirement: str, fix: str) -> CameraError:
    return CameraError(f"Camera {camera!r}: {field} is {_show(value)}, but {requirement}; {fix}.")


def _positive_mm(camera: str, field: str, value: object, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(camera, field, value, "it must be a number of millimetres", fix)
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise _fail(camera, field, value, "it must be a positive finite number", fix)
    return number


def _pixel_count(camera: str, field: str, value: object) -> int:
    fix = "give the image size in whole pixels, as the camera's spec sheet lists it"
    if isinstance(value, bool):
        raise _fail(camera, field, value, "it must be a whole number", fix)
    if isinstance(value, numbers.Integral):
        count = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
        count = int(float(value))
    else:
        raise _fail(camera, field, value, "it must be a whole number", fix)
    if count < 1:
        raise _fail(camera, field, value, "it must be at least 1", fix)
    return count


def _pitch_deg(camera: str, field: str, value: object) -> float:
    fix = f"give a gimbal pitch within [{PITCH_MIN_LIMIT_DEG:g}, {PITCH_MAX_LIMIT_DEG:g}] degrees (0 = horizon, -90 = nadir)"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(camera, field, value, "it must be a number of degrees", fix)
    pitch = float(value)
    if not (math.isfinite(pitch) and PITCH_MIN_LIMIT_DEG <= pitch <= PITCH_MAX_LIMIT_DEG):
        raise _fail(camera, field, value, "it is outside the range VOAR can plan for", fix)
    return pitch


def _nonnegative_distances(value: object, field: str) -> np.ndarray:
    try:
        distances = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CameraError(f"{field} is {value!r}, which is not a number; give the distance in metres.") from exc
    bad = ~np.isfinite(distances) | (distances < 0.0)
    if bad.any():
        first = float(distances[bad].flat[0])
        raise CameraError(f"{field} is {first!r}, but it must be finite and not negative; give the distance from the camera in metres.")
    return distances


@dataclass(frozen=True)
class Camera:
    """An ideal pinhole camera on a gimbal.

    Parameters
    ----------
    name : str
        Catalog key, lowercase words joined by hyphens, e.g. ``"gopro-hero3-black-12mp"``.
    label : str
        Human name, e.g. ``"GoPro Hero3 Black (12 MP photo)"``.
    sensor_w_mm, sensor_h_mm : float
        Size of the sensor area the image is read from, millimetres.
    focal_mm : float
        True focal length in millimetres (not the 35 mm equivalent).
    image_w_px, image_h_px : int
        Image size in pixels, same orientation as the sensor.
    gimbal_pitch_min_deg, gimbal_pitch_max_deg : float
        Pitch range the aircraft's gimbal allows, degrees, 0 = horizon, -90 = nadir; both
        within [``PITCH_MIN_LIMIT_DEG``, ``PITCH_MAX_LIMIT_DEG``].
    drone : str
        Aircraft the camera is flown on; ``""`` for a hand-held camera.
    source : str
        Where each number comes from and how it was derived.

    Raises
    ------
    CameraError
        If any value is physically impossible; the message names the field and the value.
    """

    name: str
    label: str
    sensor_w_mm: float
    sensor_h_mm: float
    focal_mm: float
    image_w_px: int
    image_h_px: int
    gimbal_pitch_min_deg: float = -90.0
    gimbal_pitch_max_deg: float = 0.0
    drone: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise CameraError(
                f"Camera name {name!r} is not a catalog key; use lowercase letters and digits "
                "joined by single hyphens, e.g. 'my-drone-24mm'."
            )
        for field in ("label", "drone", "source"):
            value = getattr(self, field)
            if not isinstance(value, str):
                raise _fail(name, field, value, "it must be text", f"give {field} as a string")
        if not self.label.strip():
            raise _fail(name, "label", self.label, "it is empty", "give the camera a human name")

        sensor_fix = "give the sensor size in millimetres, e.g. 13.2 x 8.8 for a 1-inch sensor"
        sensor_w = _positive_mm(name, "sensor_w_mm", self.sensor_w_mm, sensor_fix)
        sensor_h = _positive_mm(name, "sensor_h_mm", self.sensor_h_mm, sensor_fix)
        focal = _positive_mm(
            name,
            "focal_mm",
            self.focal_mm,
            "give the true focal length in millimetres, not the 35 mm equivalent",
        )
        image_w = _pixel_count(name, "image_w_px", self.image_w_px)
        image_h = _pixel_count(name, "image_h_px", self.image_h_px)
        pitch_min = _pitch_deg(name, "gimbal_pitch_min_deg", self.gimbal_pitch_min_deg)
        pitch_max = _pitch_deg(name, "gimbal_pitch_max_deg", self.gimbal_pitch_max_deg)
        if pitch_min > pitch_max:
            raise _fail(
                name,
                "gimbal_pitch_min_deg",
                self.gimbal_pitch_min_deg,
                f"it is above gimbal_pitch_max_deg ({self.gimbal_pitch_max_deg!r})",
                "swap the two limits",
            )
        pitch_x_um = 1000.0 * sensor_w / image_w
        pitch_y_um = 1000.0 * sensor_h / image_h
        aspect = max(pitch_x_um, pitch_y_um) / min(pitch_x_um, pitch_y_um)
        if aspect > _MAX_PIXEL_ASPECT:
            raise CameraError(
                f"Camera {name!r}: sensor_w_mm x sensor_h_mm is {sensor_w:g} x {sensor_h:g} mm for "
                f"image_w_px x image_h_px {image_w} x {image_h}, which makes pixels of "
                f"{pitch_x_um:.3g} x {pitch_y_um:.3g} um ({aspect:.2f}:1); give the sensor area "
                "the image covers, in the same orientation as the image."
            )

        # Normalise numeric types (ints, NumPy scalars) so equal cameras compare and hash equal.
        for field, value in (
            ("sensor_w_mm", sensor_w),
            ("sensor_h_mm", sensor_h),
            ("focal_mm", focal),
            ("image_w_px", image_w),
            ("image_h_px", image_h),
            ("gimbal_pitch_min_deg", pitch_min),
            ("gimbal_pitch_max_deg", pitch_max),
        ):
            object.__setattr__(self, field, value)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view, degrees: ``2 atan(sensor_w / 2f)``."""
        return math.degrees(2.0 * math.atan(self.sensor_w_mm / (2.0 * self.focal_mm)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees: ``2 atan(sensor_h / 2f)``."""
        return math.degrees(2.0 * math.atan(self.sensor_h_mm / (2.0 * self.focal_mm)))

    @property
    def dfov_deg(self) -> float:
        """Diagonal field of view, degrees (what most spec sheets call "FOV")."""
        diag_mm = math.hypot(self.sensor_w_mm, self.sensor_h_mm)
        return math.degrees(2.0 * math.atan(diag_mm / (2.0 * self.focal_mm)))

    @property
    def pixel_pitch_mm(self) -> float:
        """Pixel size on the sensor, mm: the larger of sensor_w/image_w and sensor_h/image_h."""
        return max(self.sensor_w_mm / self.image_w_px, self.sensor_h_mm / self.image_h_px)

    def gsd_m(self, distance_m: npt.ArrayLike) -> float | np.ndarray:
        """Ground sample distance at a distance along the optical axis (thesis eq. 3.1).

        ``H = h d / f`` is the far-plane height at distance ``d``; one pixel of it is
        ``GSD = pixel_pitch * d / f``.

        Parameters
        ----------
        distance_m : float or array_like
            Distance from the camera to a plane perpendicular to the optical axis, metres,
            finite and not negative.

        Returns
        -------
        float or ndarray
            Metres per pixel; a float for a scalar input, else an array of the input's shape.

        Raises
        ------
        CameraError
            If a distance is negative, infinite, NaN or not a number.
        """
        distances = _nonnegative_distances(distance_m, "distance_m")
        gsd = distances * (self.pixel_pitch_mm / self.focal_mm)
        return float(gsd) if gsd.ndim == 0 else gsd

    def distance_for_gsd_m(self, gsd_m: npt.ArrayLike) -> float:
        """Distance at which one pixel covers ``gsd_m`` metres: the inverse of :meth:`gsd_m`.

        This is the thesis' far plane: the farthest a camera may be from a surface and still
        resolve it at the wanted ground sample distance.

        Parameters
        ----------
        gsd_m : float or array_like
            Wanted ground sample distance, metres per pixel, positive and finite.

        Returns
        -------
        float or ndarray
            Distance in metres; a float for a scalar input.

        Raises
        ------
        CameraError
            If the GSD is not positive and finite.
        """
        try:
            gsd = np.asarray(gsd_m, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise CameraError(f"gsd_m is {gsd_m!r}, which is not a number; give the GSD in metres per pixel.") from exc
        bad = ~np.isfinite(gsd) | (gsd <= 0.0)
        if bad.any():
            first = float(gsd[bad].flat[0])
            raise CameraError(
                f"gsd_m is {first!r}, but it must be positive and finite; "
                "give the wanted ground sample distance in metres per pixel, e.g. 0.01 for 1 cm/px."
            )
        distance = gsd * (self.focal_mm / self.pixel_pitch_mm)
        return float(distance) if distance.ndim == 0 else distance  # type: ignore[return-value]  # an array for an array

    def footprint_m(self, distance_m: npt.ArrayLike) -> tuple[float, float]:
        """Size of the image on a plane perpendicular to the optical axis at a distance.

        Parameters
        ----------
        distance_m : float or array_like
            Distance from the camera, metres, finite and not negative.

        Returns
        -------
        (width_m, height_m) : tuple of float, or of ndarray for an array input
            ``sensor_w d / f`` and ``sensor_h d / f``.
        """
        distances = _nonnegative_distances(distance_m, "distance_m")
        width = distances * (self.sensor_w_mm / self.focal_mm)
        height = distances * (self.sensor_h_mm / self.focal_mm)
        if width.ndim == 0:
            return float(width), float(height)
        return width, height

    def as_dict(self, *, derived: bool = False) -> dict:
        """The camera's fields as a plain dict; ``custom_camera(**cam.as_dict())`` rebuilds it.

        Parameters
        ----------
        derived : bool
            Also include ``hfov_deg``, ``vfov_deg``, ``dfov_deg`` and ``pixel_pitch_mm`` (for
            listings and JSON output; such a dict no longer round-trips).
        """
        out = asdict(self)
        if derived:
            out.update(
                hfov_deg=self.hfov_deg,
                vfov_deg=self.vfov_deg,
                dfov_deg=self.dfov_deg,
                pixel_pitch_mm=self.pixel_pitch_mm,
            )
        return out


def _true_focal_mm(equivalent_mm: float, sensor_w_mm: float, sensor_h_mm: float) -> float:
    """True focal length from a 35 mm-equivalent one, scaling by the sensor diagonals."""
    return equivalent_mm * math.hypot(sensor_w_mm, sensor_h_mm) / _FULL_FRAME_DIAG_MM


_GOPRO_PIXEL_MM = 0.00155  # Hero3 Black's 1/2.3-type 12 MP sensor has 1.55 um pixels
_ANAFI_PIXEL_MM = 0.00112  # Anafi's 1/2.4-type 21 MP sensor has 1.12 um pixels

_ENTRIES = (
    # --- The thesis' cameras (Rojas 2014, fig. 3.3, ch. 4.3, ch. 5-6) -------------------------
    Camera(
        name="gopro-hero3-black-12mp",
        label="GoPro Hero3 Black (12 MP photo)",
        sensor_w_mm=round(4000 * _GOPRO_PIXEL_MM, 4),
        sensor_h_mm=round(3000 * _GOPRO_PIXEL_MM, 4),
        focal_mm=2.77,
        image_w_px=4000,
        image_h_px=3000,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=0.0,
        drone="DJI Phantom 2",
        source=(
            "Thesis fig. 3.3 and ch. 5 (flown on a DJI Phantom 2 with a 2-axis gimbal, fixed at "
            "nadir). 12 MP wide photo mode, 4000 x 3000 px. Sensor 6.20 x 4.65 mm = 1.55 um "
            "pixels x 4000 x 3000 (1/2.3-type; the nominal type size is 6.17 x 4.55 mm). Focal "
            "2.77 mm is the value the camera writes to EXIF; the lens is a fisheye, so the "
            "pinhole FOV (96 deg horizontal) is narrower than the real one (about 120 deg) and the "
            "GSD is exact only at the image centre. Pitch -90..0 assumed for the 2-axis gimbal "
            "(not verified)."
        ),
    ),
    Camera(
        name="gopro-hero3-black-2mp",
        label="GoPro Hero3 Black (2 MP 1080p video)",
        sensor_w_mm=round(4000 * _GOPRO_PIXEL_MM, 4),
        sensor_h_mm=round(4000 * _GOPRO_PIXEL_MM * 1080 / 1920, 4),
        focal_mm=2.77,
        image_w_px=1920,
        image_h_px=1080,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=0.0,
        drone="DJI Phantom 2",
        source=(
            "Thesis fig. 3.3 ('Go Pro 2 Mp') and ch. 6 (1920 x 1080 video). Modelled as the "
            "16:9 band across the full 6.20 mm width of the 12 MP sensor, read out at 1920 x 1080 "
            "(3.23 um effective pixels), same 2.77 mm lens; derived, not a GoPro figure. The "
            "'narrow' FOV crop used in ch. 6 is not modelled. Pitch -90..0 assumed."
        ),
    ),
    Camera(
        name="gopro-hero3-black-12mp-flat-lens",
        label="GoPro Hero3 Black (12 MP photo, 5.4 mm flat lens)",
        sensor_w_mm=round(4000 * _GOPRO_PIXEL_MM, 4),
        sensor_h_mm=round(3000 * _GOPRO_PIXEL_MM, 4),
        focal_mm=5.4,
        image_w_px=4000,
        image_h_px=3000,
        source=(
            "Thesis ch. 4.3 (lab tests: 'GoPro Hero 3 black edition with a 5.4 mm flat lens', a "
            "third-party rectilinear replacement lens). Sensor as gopro-hero3-black-12mp; focal "
            "5.4 mm as stated in the thesis. Hand-held, so the pitch range is VOAR's default."
        ),
    ),
    Camera(
        name="nikon-d7100-35mm",
        label="Nikon D7100 with 35 mm lens",
        sensor_w_mm=23.5,
        sensor_h_mm=15.6,
        focal_mm=35.0,
        image_w_px=6000,
        image_h_px=4000,
        source=(
            "Thesis fig. 3.3 and ch. 4.3 ('Nikon D7100 DSLR with 35 mm lens'). Nikon spec: DX "
            "CMOS 23.5 x 15.6 mm, 6000 x 4000 px (24.1 MP, 3.9 um pixels). 35 mm is the lens' "
            "true focal length. At 0.5 cm/px its far plane is 44.7 m, matching the thesis' 45 m. "
            "Hand-held, so the pitch range is VOAR's default."
        ),
    ),
    Camera(
        name="panasonic-lumix-zs30",
        label="Panasonic Lumix ZS30 / TZ40 (wide end, 24 mm equivalent)",
        sensor_w_mm=6.17,
        sensor_h_mm=round(6.17 * 3672 / 4896, 4),
        focal_mm=4.3,
        image_w_px=4896,
        image_h_px=3672,
        source=(
            "Thesis ch. 4.3 (used at '24 mm', its 35 mm-equivalent wide end). Panasonic spec: "
            "1/2.3-type 18.1 MP MOS, 4896 x 3672 px (4:3), Leica DC Vario-Elmar 4.3-86 mm "
            "(24-480 mm equivalent), so the true focal length is 4.3 mm. Sensor width 6.17 mm is "
            "the nominal 1/2.3-type width; height 4.63 mm follows from the 4:3 image (square "
            "pixels, 1.26 um). Hand-held, so the pitch range is VOAR's default."
        ),
    ),
    # --- Current survey drones ----------------------------------------------------------------
    Camera(
        name="dji-phantom-4-rtk",
        label="DJI Phantom 4 RTK (FC6310R, 1-inch 20 MP)",
        sensor_w_mm=13.2,
        sensor_h_mm=8.8,
        focal_mm=8.8,
        image_w_px=5472,
        image_h_px=3648,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=30.0,
        drone="DJI Phantom 4 RTK",
        source=(
            "DJI Phantom 4 RTK specs: 1-inch 20 MP CMOS (13.2 x 8.8 mm, 2.41 um pixels), lens FOV "
            "84 deg, 8.8 mm (24 mm equivalent), 3:2 image 5472 x 3648 px, gimbal tilt -90 to "
            "+30 deg. Consistent with DJI's stated GSD of H/36.5 cm/px."
        ),
    ),
    Camera(
        name="dji-mavic-3-enterprise",
        label="DJI Mavic 3 Enterprise (M3E wide camera, 4/3 20 MP)",
        sensor_w_mm=17.3,
        sensor_h_mm=13.0,
        focal_mm=12.29,
        image_w_px=5280,
        image_h_px=3956,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=35.0,
        drone="DJI Mavic 3 Enterprise",
        source=(
            "DJI Mavic 3E specs: wide camera 4/3 CMOS 20 MP, mechanical shutter, 24 mm "
            "equivalent, FOV 84 deg, 5280 x 3956 px, gimbal tilt -90 to +35 deg. Sensor 17.3 x "
            "13.0 mm is the standard Four Thirds size. Focal 12.29 mm is the EXIF value of M3E "
            "images (the 24 mm equivalent alone would give 12.0 mm)."
        ),
    ),
    Camera(
        name="dji-matrice-4e-wide",
        label="DJI Matrice 4E (wide camera, 4/3 20 MP)",
        sensor_w_mm=17.3,
        sensor_h_mm=13.0,
        focal_mm=12.29,
        image_w_px=5280,
        image_h_px=3956,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=35.0,
        drone="DJI Matrice 4E",
        source=(
            "DJI Matrice 4E specs: wide camera 4/3 CMOS 20 MP, mechanical shutter, 24 mm "
            "equivalent, FOV 84 deg, 5280 x 3956 px. Sensor 17.3 x 13.0 mm (Four Thirds). Focal "
            "12.29 mm assumed equal to the M3E wide camera, which has the same published "
            "specification (not verified for the M4E). Gimbal tilt -90 to +35 deg (not verified)."
        ),
    ),
    Camera(
        name="dji-m350-zenmuse-p1-35mm",
        label="DJI Zenmuse P1 with DL 35 mm lens (on Matrice 350 RTK)",
        sensor_w_mm=35.9,
        sensor_h_mm=24.0,
        focal_mm=35.0,
        image_w_px=8192,
        image_h_px=5460,
        gimbal_pitch_min_deg=-120.0,
        gimbal_pitch_max_deg=30.0,
        drone="DJI Matrice 350 RTK",
        source=(
            "DJI Zenmuse P1 specs: full-frame 45 MP CMOS 35.9 x 24 mm, 4.4 um pixels, 3:2 image "
            "8192 x 5460 px; DJI DL 35 mm F2.8 LS ASPH lens (true 35 mm). Gimbal tilt -120 to +30 "
            "deg on the M350 RTK; -120 is also VOAR's lower limit, so nothing was clamped."
        ),
    ),
    Camera(
        name="autel-evo-ii-pro-6k",
        label="Autel EVO II Pro 6K (1-inch 20 MP)",
        sensor_w_mm=13.2,
        sensor_h_mm=8.8,
        focal_mm=round(_true_focal_mm(29.0, 13.2, 8.8), 2),
        image_w_px=5472,
        image_h_px=3648,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=0.0,
        drone="Autel EVO II Pro",
        source=(
            "Autel EVO II Pro (6K) specs: 1-inch 20 MP CMOS (13.2 x 8.8 mm), 3:2 image 5472 x "
            "3648 px, 29 mm equivalent. Focal 10.63 mm derived from 29 mm x 15.86 / 43.27 "
            "(diagonal crop factor 2.73); Autel also quotes an 82 deg FOV, which would imply a "
            "shorter lens, so the focal length is uncertain by a few percent. Controllable "
            "gimbal pitch -90 to 0 deg (mechanical -135 to +45; not verified)."
        ),
    ),
    Camera(
        name="parrot-anafi",
        label="Parrot Anafi (1/2.4-inch 21 MP)",
        sensor_w_mm=round(5344 * _ANAFI_PIXEL_MM, 4),
        sensor_h_mm=round(4016 * _ANAFI_PIXEL_MM, 4),
        focal_mm=round(_true_focal_mm(23.0, 5344 * _ANAFI_PIXEL_MM, 4016 * _ANAFI_PIXEL_MM), 2),
        image_w_px=5344,
        image_h_px=4016,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=PITCH_MAX_LIMIT_DEG,
        drone="Parrot Anafi",
        source=(
            "Parrot Anafi specs: 1/2.4-type 21 MP CMOS, 4:3 image 5344 x 4016 px, 23 mm "
            "equivalent (photo, wide). Sensor 5.99 x 4.50 mm = 1.12 um pixels x 5344 x 4016. "
            "Focal 3.98 mm derived from 23 mm x 7.49 / 43.27 (diagonal crop factor 5.78), not a "
            "Parrot figure. Gimbal tilt is -90 to +90 deg; the upper limit was clamped to VOAR's "
            "+45 deg."
        ),
    ),
)

#: Every known camera by catalog key, in the order ``voar cameras`` lists them.
CATALOG: dict[str, Camera] = {camera.name: camera for camera in _ENTRIES}


def _catalog_key(name: str) -> str:
    return re.sub(r"[\s_]+", "-", name.strip().lower())


def get_camera(name: str) -> Camera:
    """Look a camera up in the catalog.

    Case, surrounding spaces, and spaces or underscores in place of hyphens are forgiven, so
    ``"DJI Phantom 4 RTK"`` finds ``"dji-phantom-4-rtk"``.

    Raises
    ------
    CameraError
        If no camera has that key; the message suggests close matches and ``voar cameras``.
    """
    if not isinstance(name, str):
        raise CameraError(f"Camera name {name!r} is not text; give a catalog key such as 'dji-phantom-4-rtk'.")
    key = _catalog_key(name)
    if key in CATALOG:
        return CATALOG[key]
    suggestions = [known for known in CATALOG if key and key in known]
    for close in difflib.get_close_matches(key, CATALOG, n=3, cutoff=0.6):
        if close not in suggestions:
            suggestions.append(close)
    hint = ""
    if suggestions:
        hint = " (did you mean " + " or ".join(repr(s) for s in suggestions[:3]) + "?)"
    raise CameraError(
        f"Unknown camera {name!r}{hint}; run `voar cameras` to list the catalog, or describe the "
        "camera by its sensor size, focal length and image size as a custom camera."
    )


_REQUIRED_CUSTOM = ("sensor_w_mm", "sensor_h_mm", "focal_mm", "image_w_px", "image_h_px")


def custom_camera(**fields_: Any) -> Camera:
    """Build a camera that is not in the catalog, checking every value.

    Parameters
    ----------
    **fields_
        Any :class:`Camera` fields.  ``sensor_w_mm``, ``sensor_h_mm``, ``focal_mm``,
        ``image_w_px`` and ``image_h_px`` are required; ``name`` defaults to ``"custom"`` and
        ``label`` to ``"Custom camera"``.

    Raises
    ------
    CameraError
        For an unknown or missing field, or an impossible value (the message names the field).
    """
    known = [f.name for f in fields(Camera)]
    unknown = sorted(set(fields_) - set(known))
    if unknown:
        raise CameraError(f"Unknown camera field {unknown[0]!r}; the fields are {', '.join(known)}.")
    missing = [field for field in _REQUIRED_CUSTOM if field not in fields_]
    if missing:
        raise CameraError(
            f"A custom camera needs {', '.join(missing)}; give the true focal length and the "
            "sensor size in millimetres and the image size in pixels."
        )
    fields_.setdefault("name", "custom")
    fields_.setdefault("label", "Custom camera")
    fields_.setdefault("source", "custom camera given by the user")
    return Camera(**fields_)


def list_cameras() -> list[Camera]:
    """All catalog cameras: the thesis' cameras first, then the survey drones."""
    return list(CATALOG.values())
