"""The sensor (detector + radiometric optics + exposure) description shared by ``design`` and ``simulate``.

One parser for the radiometric part of a camera TOML file (``docs/camera.md``, section "Detector, radiometry and
exposure"): the geometry comes from :func:`startrack.camera.load_camera` (``[sensor]``, ``[optics]``); this module
reads ``[optics] aperture_diameter_mm / passband_nm / transmission`` and the sections ``[detector]``,
``[exposure]`` and ``[design]`` into one frozen, validated :class:`SensorDescription`. From it come

- the simulator's :class:`startrack._core.SensorParams` (:meth:`SensorDescription.sensor_params`), and
- the design calculator's :class:`startrack.design.SensorDesign` (:meth:`startrack.design.SensorDesign.from_sensor`;
  :func:`startrack.design.sensor_design_from_toml` is this parser too; the design package imports this module,
  never the reverse),

so the two can never disagree about a sensor.

Algorithm
---------
Every key is optional except the ones the models need (``[sensor] pixel_pitch_um``, ``[optics]
aperture_diameter_mm``). A missing detector key takes the Rust simulator's default (``SensorParams()``, a typical
star-tracker CMOS sensor, read from the extension so the number lives in one place); the radiometric keys default
to the radiometry defaults (400-800 nm, transmission 1, QE table ``kaf0401e``), ``psf_sigma_px`` to 1 px,
``[design]`` to the design defaults (k = 5, 5800 K, ``bessell1998``). Range checks are the Rust simulator's own
(``SensorParams(...)`` validates) plus the radiometry's (``Passband``, ``load_qe``); their messages are re-raised
prefixed with the file and the key, e.g. ``cam.toml: [detector] read_noise_e: invalid read_noise_e = -1: must be
finite and >= 0``.

Caveats
-------
``qe_table`` is a built-in table name or a CSV path; a relative path is taken relative to the camera file.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from startrack._core import SensorParams, SimulationError
from startrack.camera import CameraDescription, default_camera, description_from_dict, load_camera
from startrack.errors import InvalidParameterError
from startrack.radiometry import stars as _stars
from startrack.radiometry.passband import Passband
from startrack.radiometry.qe import DEFAULT_QE_TABLE, QECurve, available_qe_tables, load_qe

__all__ = [
    "DESIGN_KEYS",
    "DETECTOR_KEYS",
    "EXPOSURE_KEYS",
    "SensorDescription",
    "default_sensor",
    "load_sensor",
    "sensor_from_camera",
    "sensor_from_dict",
]

#: Keys of ``[detector]`` that go to the simulator's ``SensorParams`` unchanged (same names, same units).
SIM_DETECTOR_KEYS = (
    "read_noise_e",
    "dark_current_e_per_s",
    "dsnu_e_per_s",
    "prnu_rms",
    "full_well_e",
    "gain_e_per_dn",
    "bias_dn",
    "adc_bits",
    "sky_e_per_px_s",
    "hot_pixel_fraction",
    "hot_pixel_dark_e_per_s",
    "cosmic_rate_per_cm2_s",
    "cosmic_hits_per_frame",
    "cosmic_mean_e",
    "cosmic_max_track_px",
)
#: Every key allowed in ``[detector]``.
DETECTOR_KEYS = (*SIM_DETECTOR_KEYS, "qe_table", "psf_sigma_px", "name")
#: Keys of ``[exposure]``.
EXPOSURE_KEYS = ("exposure_s",)
#: Keys of ``[design]`` (design-calculator settings, not properties of the sensor).
DESIGN_KEYS = ("k_sigma", "star_temperature_k", "flux_standard")
#: Radiometric keys of ``[optics]`` (the geometric ones are read by :mod:`startrack.camera`).
OPTICS_RADIOMETRY_KEYS = ("aperture_diameter_mm", "passband_nm", "transmission")

DEFAULT_PSF_SIGMA_PX = 1.0
DEFAULT_K_SIGMA = 5.0

_SECTION = {
    **{k: "detector" for k in DETECTOR_KEYS},
    **{k: "exposure" for k in EXPOSURE_KEYS},
    **{k: "design" for k in DESIGN_KEYS},
    "aperture_diameter_mm": "optics",
    "passband_lo_nm": "optics",
    "passband_hi_nm": "optics",
    "transmission": "optics",
    "pixel_pitch_um": "sensor",
    "width_px": "sensor",
    "height_px": "sensor",
    "focal_length_px": "optics",
}


def _key_name(name: str) -> str:
    if name in ("passband_lo_nm", "passband_hi_nm"):
        return "[optics] passband_nm"
    return f"[{_SECTION.get(name, 'detector')}] {name}"


@dataclass(frozen=True)
class SensorDescription:
    """Detector, radiometric optics and exposure of a camera: what ``design`` and ``simulate`` both use.

    Construct with :func:`load_sensor`, :func:`sensor_from_camera`, :func:`default_sensor`, or with keywords
    (validated at construction; ``dataclasses.replace(s, exposure_s=0.2)`` re-validates). Units in the names.

    Attributes
    ----------
    width_px, height_px : int
        Sensor size, pixels.
    pixel_pitch_um : float
        Pixel pitch, um (> 0).
    focal_length_px : float
        Focal length, pixels (> 0).
    aperture_diameter_mm : float
        Entrance-pupil diameter, mm (> 0).
    passband_lo_nm, passband_hi_nm : float
        Optics passband, nm (``0 < lo < hi``).
    transmission : float
        Optics transmission in the band, (0, 1].
    qe_table : str
        Built-in QE table name or a CSV path.
    read_noise_e, dark_current_e_per_s, dsnu_e_per_s, prnu_rms, full_well_e, gain_e_per_dn, bias_dn, adc_bits,
    sky_e_per_px_s, hot_pixel_fraction, hot_pixel_dark_e_per_s, cosmic_rate_per_cm2_s, cosmic_hits_per_frame,
    cosmic_mean_e, cosmic_max_track_px
        As :class:`startrack._core.SensorParams` (same names, units and ranges; ``docs/simulator.md``).
    psf_sigma_px : float
        Gaussian PSF standard deviation per axis, px (> 0).
    exposure_s : float
        Exposure time, s (> 0).
    k_sigma, star_temperature_k, flux_standard
        Design settings: threshold in background sigmas, reference-star temperature (K), V = 0 flux standard.
    name : str or None
        Optional free-text name of the detector.
    source : str or None
        The file it was read from (messages only; not compared).
    """

    width_px: int
    height_px: int
    pixel_pitch_um: float
    focal_length_px: float
    aperture_diameter_mm: float
    passband_lo_nm: float = 400.0
    passband_hi_nm: float = 800.0
    transmission: float = 1.0
    qe_table: str = DEFAULT_QE_TABLE
    read_noise_e: float = field(default_factory=lambda: SensorParams().read_noise_e)
    dark_current_e_per_s: float = field(default_factory=lambda: SensorParams().dark_current_e_per_s)
    dsnu_e_per_s: float = field(default_factory=lambda: SensorParams().dsnu_e_per_s)
    prnu_rms: float = field(default_factory=lambda: SensorParams().prnu_rms)
    full_well_e: float = field(default_factory=lambda: SensorParams().full_well_e)
    gain_e_per_dn: float = field(default_factory=lambda: SensorParams().gain_e_per_dn)
    bias_dn: float = field(default_factory=lambda: SensorParams().bias_dn)
    adc_bits: int = field(default_factory=lambda: SensorParams().adc_bits)
    sky_e_per_px_s: float = field(default_factory=lambda: SensorParams().sky_e_per_px_s)
    hot_pixel_fraction: float = field(default_factory=lambda: SensorParams().hot_pixel_fraction)
    hot_pixel_dark_e_per_s: float = field(default_factory=lambda: SensorParams().hot_pixel_dark_e_per_s)
    cosmic_rate_per_cm2_s: float = field(default_factory=lambda: SensorParams().cosmic_rate_per_cm2_s)
    cosmic_hits_per_frame: float = field(default_factory=lambda: SensorParams().cosmic_hits_per_frame)
    cosmic_mean_e: float = field(default_factory=lambda: SensorParams().cosmic_mean_e)
    cosmic_max_track_px: float = field(default_factory=lambda: SensorParams().cosmic_max_track_px)
    psf_sigma_px: float = DEFAULT_PSF_SIGMA_PX
    exposure_s: float = field(default_factory=lambda: SensorParams().exposure_s)
    k_sigma: float = DEFAULT_K_SIGMA
    star_temperature_k: float = _stars.G2_TEMPERATURE_K
    flux_standard: str = _stars.DEFAULT_FLUX_STANDARD
    name: str | None = None
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        where = self.source if self.source is not None else "sensor description"

        def fail(key: str, msg: str) -> InvalidParameterError:
            return InvalidParameterError(f"{where}: {_key_name(key)}: {msg}")

        # Types first (TOML gives ints, floats, strings, bools: a bool or a string where a number belongs is a typo).
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("qe_table", "flux_standard"):
                if not isinstance(v, str):
                    raise fail(f.name, f"invalid {f.name} = {v!r}: must be a string")
            elif f.name in ("name", "source"):
                if v is not None and not isinstance(v, str):
                    raise fail(f.name, f"invalid {f.name} = {v!r}: must be a string")
            elif f.name in ("width_px", "height_px", "adc_bits"):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise fail(f.name, f"invalid {f.name} = {v!r}: must be an integer")
                if not 0 < v < 2**32:  # the simulator's range (adc_bits: 1..=16); bigger would not even convert
                    raise fail(f.name, f"invalid {f.name} = {v!r}: must be an integer > 0 and < 2^32")
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise fail(f.name, f"invalid {f.name} = {v!r}: must be a number")
                object.__setattr__(self, f.name, float(v))
        for key in ("pixel_pitch_um", "focal_length_px", "aperture_diameter_mm", "psf_sigma_px", "k_sigma",
                    "star_temperature_k"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise fail(key, f"invalid {key} = {v!r}: must be finite and > 0")
        for key in ("width_px", "height_px"):
            if getattr(self, key) <= 0:
                raise fail(key, f"invalid {key} = {getattr(self, key)}: must be an integer > 0")
        try:
            self.passband()
        except InvalidParameterError as e:
            key = "transmission" if "transmission" in str(e) else "passband_lo_nm"
            raise fail(key, str(e)) from None
        try:
            self.qe()
        except InvalidParameterError as e:
            raise fail("qe_table", str(e)) from None
        except FileNotFoundError as e:
            raise fail("qe_table", f"QE table not found: {e}") from None
        try:
            _stars.flux_standard(self.flux_standard)
        except InvalidParameterError as e:
            raise fail("flux_standard", str(e)) from None
        try:
            self.sensor_params()
        except SimulationError as e:
            m = re.match(r"invalid (\S+) =", str(e))
            raise fail(m.group(1) if m else "detector", str(e)) from None

    # ---- the two consumers --------------------------------------------------------------------------------------
    def sensor_params(self, *, exposure_s: float | None = None, hot_pixels: bool = True,
                      cosmic_rays: bool = True) -> SensorParams:
        """The simulator's :class:`~startrack._core.SensorParams` of this sensor.

        ``exposure_s`` overrides the exposure; ``hot_pixels=False`` / ``cosmic_rays=False`` switch those sources
        off. Raises ``SimulationError`` (naming the field) for a bad override.
        """
        kw: dict[str, Any] = {k: getattr(self, k) for k in SIM_DETECTOR_KEYS}
        kw["pixel_pitch_um"] = self.pixel_pitch_um
        kw["exposure_s"] = self.exposure_s if exposure_s is None else exposure_s
        if not hot_pixels:
            kw["hot_pixel_fraction"] = 0.0
        if not cosmic_rays:
            kw["cosmic_rate_per_cm2_s"] = 0.0
            kw["cosmic_hits_per_frame"] = 0.0
        return SensorParams(**kw)

    # ---- radiometry -------------------------------------------------------------------------------------------
    def passband(self) -> Passband:
        """The optics :class:`~startrack.radiometry.passband.Passband`."""
        return Passband(lo_nm=self.passband_lo_nm, hi_nm=self.passband_hi_nm, transmission=self.transmission)

    def qe(self) -> QECurve:
        """The QE curve (built-in name or file)."""
        return load_qe(self.qe_table)

    @property
    def aperture_area_mm2(self) -> float:
        """Aperture area ``pi (D/2)^2``, mm^2 (paper eq. (4), corrected)."""
        return _stars.aperture_area_mm2(self.aperture_diameter_mm)

    def to_dict(self) -> dict[str, Any]:
        """Every field as a plain dict (JSON-ready), without ``source``."""
        d = dataclasses.asdict(self)
        d.pop("source")
        return d


# ---- parsing --------------------------------------------------------------------------------------------------

def _table(doc: Mapping[str, Any], name: str, where: str) -> Mapping[str, Any]:
    t = doc.get(name, {})
    if not isinstance(t, Mapping):
        raise InvalidParameterError(f"{where}: [{name}] must be a table, got {t!r}")
    return t


def sensor_from_camera(desc: CameraDescription) -> SensorDescription:
    """The :class:`SensorDescription` of a camera description (its ``[optics]`` radiometric keys and its
    ``extra`` sections ``[detector]``, ``[exposure]``, ``[design]``).

    Raises
    ------
    InvalidParameterError
        A missing required key (``[sensor] pixel_pitch_um``, ``[optics] aperture_diameter_mm``), an unknown key in
        ``[detector]`` / ``[exposure]`` / ``[design]`` (a typo), a wrong type or an out-of-range value; the message
        names the file and the key.
    """
    where = desc.source if desc.source is not None else "camera description"
    kw: dict[str, Any] = {}
    for name, allowed in (("detector", DETECTOR_KEYS), ("exposure", EXPOSURE_KEYS), ("design", DESIGN_KEYS)):
        table = _table(desc.extra, name, where)
        for key, value in table.items():
            if key not in allowed:
                raise InvalidParameterError(
                    f"{where}: unknown key [{name}] {key} (allowed keys: {', '.join(allowed)})"
                )
            kw[key] = value
    if desc.pixel_pitch_um is None:
        raise InvalidParameterError(f"{where}: missing key [sensor] pixel_pitch_um (required for the detector model)")
    if desc.aperture_diameter_mm is None:
        raise InvalidParameterError(f"{where}: missing key [optics] aperture_diameter_mm (required for radiometry)")
    if desc.passband_nm is not None:
        kw["passband_lo_nm"], kw["passband_hi_nm"] = desc.passband_nm
    if desc.transmission is not None:
        kw["transmission"] = desc.transmission
    qe = kw.get("qe_table")
    if isinstance(qe, str) and qe not in available_qe_tables() and desc.source is not None:
        p = Path(qe)
        if not p.is_absolute():
            kw["qe_table"] = os.fspath(Path(desc.source).parent / p)
    return SensorDescription(
        width_px=desc.width_px,
        height_px=desc.height_px,
        pixel_pitch_um=desc.pixel_pitch_um,
        focal_length_px=desc.resolved_focal_length_px,
        aperture_diameter_mm=desc.aperture_diameter_mm,
        source=desc.source,
        **kw,
    )


def sensor_from_dict(doc: Mapping[str, Any], source: str | None = None) -> SensorDescription:
    """:func:`sensor_from_camera` of a parsed camera TOML document (``tomllib`` dict)."""
    return sensor_from_camera(description_from_dict(doc, source=source))


def load_sensor(path: str | os.PathLike[str]) -> SensorDescription:
    """The :class:`SensorDescription` of a camera TOML file (``docs/camera.md``)."""
    return sensor_from_camera(load_camera(path))


def default_sensor() -> SensorDescription:
    """The sensor of the shipped default camera (``startrack/data/default_camera.toml``)."""
    return sensor_from_camera(default_camera())
