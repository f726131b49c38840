"""The design budget: from a camera-and-sensor description to the paper's Section III and V numbers.

Algorithm
---------
:func:`design_budget` chains the pieces of :mod:`startrack.radiometry` and :mod:`startrack.design`:

1. electrons of an M_V = 0 star (temperature ``star_temperature_k``, default G2 = 5800 K) per exposure:
   rate per mm^2 (passband x transmission x QE) x aperture area x exposure;
2. the background mean and noise per pixel (read, dark shot, DSNU, sky, ADC quantisation) and the threshold
   ``mean + k sigma``;
3. the minimum detectable signal at the worst pixel phase ``k sigma / f_min`` and the limiting magnitude;
   the brightest star that does not saturate (best phase, full well or ADC ceiling, whichever is lower);
4. the expected false threshold crossings per frame;
5. the mean number of stars in the FOV: eq. (8) (a circle ``fov_x`` wide, as the paper), eq. (7) times the true
   rectangular solid angle, and, if a catalog is given, the mean over a Fibonacci grid of pointings (one Rust
   ``Catalog.stars_in_field`` query each) with the fraction of the sky having at least 3 and 4 detectable stars,
   a star being detectable when its own sensor-band electrons reach the minimum detectable signal (otherwise a
   Poisson estimate from eq. (7));
6. the centroid noise: the Cramer-Rao bound (:mod:`.centroid`) at the detection limit, and its rms over the
   detected stars weighted by the eq. (7) magnitude distribution ``dN/dM ~ exp(1.08 M)``;
7. the NEA cross-boresight (eq. (12)) and roll (eq. (16), and the least-squares variant).

Caveats
-------
The centroid noise is a lower bound (a fitting centroider approaches it; centre-of-mass is worse). Override it,
and the star count, with ``centroid_noise_px`` / ``n_stars`` to evaluate the paper's own examples.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from startrack._core import focal_length_px_from_fov, fov_from_focal_length_px
from startrack.radiometry import stars as _stars
from startrack.radiometry._checks import (
    invalid,
    require_in_range,
    require_int_in_range,
    require_nonnegative,
    require_positive,
)
from startrack.radiometry.passband import Passband
from startrack.radiometry.qe import DEFAULT_QE_TABLE, load_qe
from startrack.sensor import SensorDescription, sensor_from_dict

from . import nea, star_counts, threshold
from .centroid import MAX_PSF_SIGMA_PX, centroid_crlb_px

if TYPE_CHECKING:
    from startrack._core import Camera, Catalog

ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi


@dataclass(frozen=True)
class SensorDesign:
    """A star-tracker camera and sensor, as the design calculator needs it. Every field is validated.

    Give the FOV either as ``fov_deg`` (full angle across the columns) or as ``focal_length_mm`` (then set
    ``fov_deg=None``); the other follows from ``pixels_x * pixel_pitch_um``. Defaults: the paper's example
    tracker (15 deg, 512 x 512 px, 3 cm aperture, 0.2 s) on a KAF-0401E-like CCD (9 um pixels, 85 ke- full well)
    with assumed noise figures (read 10 e-, dark 10 e-/s, DSNU 1 e-/s) and a 1 px PSF.

    Attributes
    ----------
    fov_deg : float or None
        FOV across the columns, deg, in (0, 180).
    focal_length_mm : float or None
        Focal length, mm (> 0), if ``fov_deg`` is None.
    pixels_x, pixels_y : int
        Columns and rows (``pixels_y`` None: square).
    pixel_pitch_um : float
        Pixel pitch, um (> 0).
    aperture_diameter_mm : float
        Entrance-pupil diameter, mm (> 0).
    exposure_s : float
        Exposure time, s (> 0).
    passband_lo_nm, passband_hi_nm, transmission : float
        Optics band, nm, and its transmission in (0, 1].
    qe_table : str
        Built-in QE table name or a CSV path.
    read_noise_e : float
        Read noise, e- rms (>= 0).
    dark_current_e_per_s, dsnu_e_per_s : float
        Mean dark current and its pixel-to-pixel rms, e-/px/s (>= 0).
    psf_sigma_px : float
        Gaussian PSF standard deviation, px (> 0 and at most ``centroid.MAX_PSF_SIGMA_PX``, 4.83 px: the widest
        PSF the core's Cramer-Rao bound takes).
    full_well_e : float
        Full-well capacity, e- (> 0).
    gain_e_per_dn : float
        Conversion gain, e-/DN (> 0).
    adc_bits : int
        ADC bit depth, 1-32.
    sky_e_per_px_per_s : float
        Sky / stray-light background, e-/px/s (>= 0).
    k_sigma : float
        Detection threshold in background standard deviations (> 0, default 5).
    star_temperature_k : float
        Temperature of the reference star, K (default 5800, G2).
    flux_standard : str
        ``"bessell1998"`` (default) or ``"liebe2002"``.
    """

    fov_deg: float | None = 15.0
    focal_length_mm: float | None = None
    pixels_x: int = 512
    pixels_y: int | None = None
    pixel_pitch_um: float = 9.0
    aperture_diameter_mm: float = 30.0
    exposure_s: float = 0.2
    passband_lo_nm: float = 400.0
    passband_hi_nm: float = 800.0
    transmission: float = 1.0
    qe_table: str = DEFAULT_QE_TABLE
    read_noise_e: float = 10.0
    dark_current_e_per_s: float = 10.0
    dsnu_e_per_s: float = 1.0
    psf_sigma_px: float = 1.0
    full_well_e: float = 85000.0
    gain_e_per_dn: float = 2.0
    adc_bits: int = 16
    sky_e_per_px_per_s: float = 0.0
    k_sigma: float = threshold.DEFAULT_K_SIGMA
    star_temperature_k: float = _stars.G2_TEMPERATURE_K
    flux_standard: str = _stars.DEFAULT_FLUX_STANDARD

    def __post_init__(self) -> None:
        if (self.fov_deg is None) == (self.focal_length_mm is None):
            raise invalid("fov_deg / focal_length_mm", f"{self.fov_deg} / {self.focal_length_mm}",
                          "exactly one of the two given")
        if self.fov_deg is not None:
            require_in_range("fov_deg", self.fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
        else:
            require_positive("focal_length_mm", self.focal_length_mm)
        require_int_in_range("pixels_x", self.pixels_x, 1, 1 << 20)
        if self.pixels_y is not None:
            require_int_in_range("pixels_y", self.pixels_y, 1, 1 << 20)
        require_positive("pixel_pitch_um", self.pixel_pitch_um)
        require_positive("aperture_diameter_mm", self.aperture_diameter_mm)
        require_positive("exposure_s", self.exposure_s)
        self.passband()  # validates the band and the transmission
        load_qe(self.qe_table)  # validates the table name or file
        require_nonnegative("read_noise_e", self.read_noise_e)
        require_nonnegative("dark_current_e_per_s", self.dark_current_e_per_s)
        require_nonnegative("dsnu_e_per_s", self.dsnu_e_per_s)
        require_in_range("psf_sigma_px", self.psf_sigma_px, 0.0, MAX_PSF_SIGMA_PX, lo_open=True)
        require_positive("full_well_e", self.full_well_e)
        require_positive("gain_e_per_dn", self.gain_e_per_dn)
        require_int_in_range("adc_bits", self.adc_bits, 1, 32)
        require_nonnegative("sky_e_per_px_per_s", self.sky_e_per_px_per_s)
        require_positive("k_sigma", self.k_sigma)
        require_positive("star_temperature_k", self.star_temperature_k)
        _stars.flux_standard(self.flux_standard)

    # ---- derived geometry ------------------------------------------------------------------------------------
    @property
    def rows(self) -> int:
        """Rows (``pixels_y``, or ``pixels_x`` for a square sensor)."""
        return int(self.pixels_x if self.pixels_y is None else self.pixels_y)

    @property
    def n_pixels(self) -> int:
        """Pixel count."""
        return int(self.pixels_x) * self.rows

    @property
    def focal_length_px(self) -> float:
        """Focal length in pixels."""
        if self.focal_length_mm is not None:
            return float(self.focal_length_mm) * 1e3 / float(self.pixel_pitch_um)
        return focal_length_px_from_fov(math.radians(float(self.fov_deg)), float(self.pixels_x))  # type: ignore[arg-type]

    @property
    def fov_x_rad(self) -> float:
        """FOV across the columns, rad."""
        return fov_from_focal_length_px(self.focal_length_px, float(self.pixels_x))

    @property
    def fov_y_rad(self) -> float:
        """FOV across the rows, rad."""
        return fov_from_focal_length_px(self.focal_length_px, float(self.rows))

    def passband(self) -> Passband:
        """The optics :class:`~startrack.radiometry.passband.Passband`."""
        return Passband(lo_nm=self.passband_lo_nm, hi_nm=self.passband_hi_nm, transmission=self.transmission)

    @classmethod
    def from_sensor(cls, sensor: SensorDescription, **overrides: Any) -> SensorDesign:
        """The design calculator's :class:`SensorDesign` of a :class:`~startrack.sensor.SensorDescription`
        (``overrides``: field names of :class:`SensorDesign`, e.g. ``exposure_s=0.2``, win over the description)."""
        kw: dict[str, Any] = {
            "fov_deg": None,
            "focal_length_mm": sensor.focal_length_px * sensor.pixel_pitch_um * 1e-3,
            "pixels_x": sensor.width_px,
            "pixels_y": sensor.height_px,
            "pixel_pitch_um": sensor.pixel_pitch_um,
            "aperture_diameter_mm": sensor.aperture_diameter_mm,
            "exposure_s": sensor.exposure_s,
            "passband_lo_nm": sensor.passband_lo_nm,
            "passband_hi_nm": sensor.passband_hi_nm,
            "transmission": sensor.transmission,
            "qe_table": sensor.qe_table,
            "read_noise_e": sensor.read_noise_e,
            "dark_current_e_per_s": sensor.dark_current_e_per_s,
            "dsnu_e_per_s": sensor.dsnu_e_per_s,
            "psf_sigma_px": sensor.psf_sigma_px,
            "full_well_e": sensor.full_well_e,
            "gain_e_per_dn": sensor.gain_e_per_dn,
            "adc_bits": sensor.adc_bits,
            "sky_e_per_px_per_s": sensor.sky_e_per_px_s,
            "k_sigma": sensor.k_sigma,
            "star_temperature_k": sensor.star_temperature_k,
            "flux_standard": sensor.flux_standard,
        }
        if overrides.get("fov_deg") is not None:
            kw["focal_length_mm"] = None
        kw.update(overrides)
        return cls(**kw)


def sensor_design_from_toml(doc: Mapping[str, Any], source: str | None = None, **overrides: Any) -> SensorDesign:
    """A :class:`SensorDesign` from a parsed camera TOML document (``tomllib.load`` of a camera file), plus
    keyword overrides (field names of :class:`SensorDesign`, which win over the file).

    The document is parsed by :func:`startrack.sensor.sensor_from_dict` (the one parser of ``[sensor]``,
    ``[optics]``, ``[detector]``, ``[exposure]`` and ``[design]``, shared with ``startrack simulate``; format in
    ``docs/camera.md``), then :meth:`SensorDesign.from_sensor`. ``source`` names the document in messages.
    """
    return SensorDesign.from_sensor(sensor_from_dict(doc, source=source), **overrides)


@dataclass(frozen=True)
class DesignBudget:
    """The design budget of a :class:`SensorDesign` (see :func:`design_budget`). Angles in rad.

    Attributes
    ----------
    sensor : SensorDesign
    mag0_rate_e_per_s_per_mm2 : float
        Photoelectrons per second per mm^2 of aperture from an M_V = 0 reference star (the paper's 19,100).
    mag0_signal_e : float
        Photoelectrons per exposure from an M_V = 0 reference star.
    background_mean_e, background_sigma_e : float
        Background per pixel above bias, e-, and its noise, e- rms.
    threshold_e, threshold_dn : float
        Threshold above bias, e- and DN.
    peak_fraction_min, peak_fraction_max : float
        Brightest-pixel fraction at the worst (corner) and best (centre) phase.
    min_signal_e : float
        Minimum detectable star signal at the worst phase, e- (at the limiting magnitude).
    limiting_magnitude : float
        V magnitude of the reference star at ``min_signal_e``.
    saturation_magnitude : float
        Brightest reference star whose best-phase peak pixel stays below full well and the ADC ceiling.
    false_crossings_per_frame : float
        Expected background pixels above threshold per frame (Gaussian noise).
    mean_stars_eq8 : float
        Eq. (8): circular FOV ``fov_x`` wide, limiting magnitude.
    mean_stars_eq7_fov : float
        Eq. (7) density times the rectangular FOV's solid angle.
    mean_stars_catalog : float or None
        Mean over a uniform grid of pointings from the catalog (None without a catalog).
    sky_fraction_ge3, sky_fraction_ge4 : float
        Fraction of the sky with >= 3 / >= 4 detectable stars: from the catalog if given, else Poisson from
        ``mean_stars_eq7_fov``; ``coverage_source`` says which.
    coverage_source : str
    centroid_noise_limit_px : float
        Cramer-Rao centroid noise (per axis) of a star at the detection limit, px.
    centroid_noise_mean_px : float
        Its rms over the detected stars (eq. (7) magnitude distribution), px.
    centroid_noise_used_px : float
        The value used for the NEA (``centroid_noise_mean_px`` unless overridden).
    n_stars_used : float
        The star count used for the NEA; ``n_stars_source`` says where it comes from.
    n_stars_source : str
    nea_cross_boresight_rad : float
        Eq. (12), one axis.
    nea_roll_rad : float
        Eq. (16) (mean lever arm 0.3826 N).
    nea_roll_lsq_rad : float
        Least-squares roll NEA (rms lever arm N / sqrt 6).
    catalog_mag_limit_v : float or None
        Magnitude limit of the catalog used (its counts miss stars fainter than this even when detectable).
    """

    sensor: SensorDesign
    mag0_rate_e_per_s_per_mm2: float
    mag0_signal_e: float
    background_mean_e: float
    background_sigma_e: float
    threshold_e: float
    threshold_dn: float
    peak_fraction_min: float
    peak_fraction_max: float
    min_signal_e: float
    limiting_magnitude: float
    saturation_magnitude: float
    false_crossings_per_frame: float
    mean_stars_eq8: float
    mean_stars_eq7_fov: float
    mean_stars_catalog: float | None
    sky_fraction_ge3: float
    sky_fraction_ge4: float
    coverage_source: str
    centroid_noise_limit_px: float
    centroid_noise_mean_px: float
    centroid_noise_used_px: float
    n_stars_used: float
    n_stars_source: str
    nea_cross_boresight_rad: float
    nea_roll_rad: float
    nea_roll_lsq_rad: float
    catalog_mag_limit_v: float | None = None

    @property
    def nea_cross_boresight_arcsec(self) -> float:
        """Eq. (12), arcsec."""
        return self.nea_cross_boresight_rad * ARCSEC_PER_RAD

    @property
    def nea_roll_arcsec(self) -> float:
        """Eq. (16), arcsec."""
        return self.nea_roll_rad * ARCSEC_PER_RAD

    @property
    def nea_roll_lsq_arcsec(self) -> float:
        """Least-squares roll NEA, arcsec."""
        return self.nea_roll_lsq_rad * ARCSEC_PER_RAD

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): every field, the sensor as a dict, and the arcsec values."""
        d = asdict(self)
        d["nea_cross_boresight_arcsec"] = self.nea_cross_boresight_arcsec
        d["nea_roll_arcsec"] = self.nea_roll_arcsec
        d["nea_roll_lsq_arcsec"] = self.nea_roll_lsq_arcsec
        d["fov_x_deg"] = math.degrees(self.sensor.fov_x_rad)
        d["fov_y_deg"] = math.degrees(self.sensor.fov_y_rad)
        return d


def _centroid_mean_px(sensor: SensorDesign, s0: float, m_lim: float, m_sat: float, sigma_bg: float) -> float:
    lo = max(m_sat, m_lim - 8.0)
    if lo >= m_lim:
        return centroid_crlb_px(s0 * 10 ** (-0.4 * m_lim), sensor.psf_sigma_px, sigma_bg)
    ratio = _stars.flux_standard(sensor.flux_standard).magnitude_ratio
    m = np.linspace(lo, m_lim, 33)
    var = np.array([centroid_crlb_px(s0 * ratio ** (-mi), sensor.psf_sigma_px, sigma_bg, n_phases=4) ** 2
                    for mi in m])
    w = np.exp(star_counts.EQ7_EXPONENT * m)
    return float(math.sqrt(np.trapezoid(var * w, m) / np.trapezoid(w, m)))


def design_budget(sensor: SensorDesign, *, catalog: Catalog | None = None, camera: Camera | None = None,
                  centroid_noise_px: float | None = None, n_stars: float | None = None,
                  n_pointings: int = 20000) -> DesignBudget:
    """Compute the :class:`DesignBudget` of ``sensor``.

    Parameters
    ----------
    sensor : SensorDesign
    catalog : startrack._core.Catalog, optional
        The onboard catalog (:func:`startrack.catalog.load_catalog`). Enables the catalog star count and sky
        coverage: a star is detectable when its own sensor-band electrons (V and B-V through the passband, QE,
        aperture and exposure) reach the minimum detectable signal.
    camera : startrack._core.Camera, optional
        The camera model of the field queries (default: a pinhole camera of the sensor's size and focal length).
    centroid_noise_px : float, optional
        Override the per-axis centroid noise used in the NEA, px (e.g. the paper's 0.1).
    n_stars : float, optional
        Override the mean number of stars used in the NEA (e.g. the paper's 20).
    n_pointings : int
        Grid pointings for the catalog statistics.
    """
    std = _stars.flux_standard(sensor.flux_standard)
    qe = load_qe(sensor.qe_table)
    pb = sensor.passband()
    area = _stars.aperture_area_mm2(sensor.aperture_diameter_mm)
    rate0 = float(_stars.band_rate_per_mm2_v0(sensor.star_temperature_k, passband=pb, qe=qe, standard=std))
    s0 = rate0 * area * sensor.exposure_s
    noise = threshold.background_noise(read_noise_e=sensor.read_noise_e,
                                       dark_current_e_per_s=sensor.dark_current_e_per_s,
                                       exposure_s=sensor.exposure_s, dsnu_e_per_s=sensor.dsnu_e_per_s,
                                       sky_e_per_px_per_s=sensor.sky_e_per_px_per_s,
                                       gain_e_per_dn=sensor.gain_e_per_dn)
    thr = threshold.threshold_from_noise(noise, sensor.k_sigma)
    f_min = threshold.peak_fraction_min(sensor.psf_sigma_px)
    f_max = threshold.peak_fraction_max(sensor.psf_sigma_px)
    s_min = threshold.min_detectable_signal_e(noise.sigma_e, sensor.psf_sigma_px, sensor.k_sigma)
    m_lim = threshold.limiting_magnitude(s_min, s0, std.magnitude_ratio)
    ceiling = min(sensor.full_well_e, (2 ** sensor.adc_bits - 1) * sensor.gain_e_per_dn) - noise.mean_e
    m_sat = threshold.limiting_magnitude(max(ceiling, 1e-9) / f_max, s0, std.magnitude_ratio)
    false_x = threshold.expected_false_crossings(sensor.n_pixels, sensor.k_sigma)

    fov_x_deg, fov_y_deg = math.degrees(sensor.fov_x_rad), math.degrees(sensor.fov_y_rad)
    n_eq8 = star_counts.mean_stars_in_fov(m_lim, fov_x_deg)
    n_eq7 = float(star_counts.stars_brighter_than(m_lim)) * star_counts.sky_fraction_rectangular(fov_x_deg, fov_y_deg)
    n_cat: float | None = None
    cat_lim: float | None = None
    if catalog is not None:
        from startrack._core import Camera as _Camera

        cam = camera if camera is not None else _Camera(int(sensor.pixels_x), sensor.rows, sensor.focal_length_px)
        mags = catalog.mag_v
        ok = np.isfinite(mags)
        e = np.zeros_like(mags)
        # Each star's own colour through the sensor band (NaN B-V: the reference temperature).
        e[ok] = _stars.photoelectrons(mags[ok], b_v=catalog.b_v[ok], temperature_k=sensor.star_temperature_k,
                                      aperture_diameter_mm=sensor.aperture_diameter_mm, exposure_s=sensor.exposure_s,
                                      passband=pb, qe=qe, standard=std)
        stats = star_counts.catalog_fov_statistics(catalog, cam, detectable=ok & (e >= s_min),
                                                   n_pointings=n_pointings)
        n_cat = stats.mean
        cat_lim = float(catalog.mag_limit_v)
        ge3, ge4 = stats.fraction_ge3, stats.fraction_ge4
        cov_src = f"catalog V <= {cat_lim:g}, {n_pointings} pointings"
    else:
        ge3 = star_counts.poisson_coverage(n_eq7, 3)
        ge4 = star_counts.poisson_coverage(n_eq7, 4)
        cov_src = "Poisson from eq. (7) (no catalog given)"

    if n_stars is not None:
        n_used, n_src = require_positive("n_stars", n_stars), "given"
    elif n_cat is not None:
        n_used, n_src = n_cat, "catalog mean"
    else:
        n_used, n_src = n_eq7, "eq. (7) x FOV solid angle"
    c_lim = centroid_crlb_px(s_min, sensor.psf_sigma_px, noise.sigma_e)
    c_mean = _centroid_mean_px(sensor, s0, m_lim, m_sat, noise.sigma_e)
    c_used = c_mean if centroid_noise_px is None else require_nonnegative("centroid_noise_px", centroid_noise_px)
    n_for_nea = max(n_used, 1e-12)
    return DesignBudget(
        sensor=sensor, mag0_rate_e_per_s_per_mm2=rate0, mag0_signal_e=s0, background_mean_e=noise.mean_e,
        background_sigma_e=noise.sigma_e, threshold_e=thr.level, threshold_dn=thr.level / sensor.gain_e_per_dn,
        peak_fraction_min=f_min, peak_fraction_max=f_max, min_signal_e=s_min, limiting_magnitude=m_lim,
        saturation_magnitude=m_sat, false_crossings_per_frame=false_x, mean_stars_eq8=n_eq8,
        mean_stars_eq7_fov=n_eq7, mean_stars_catalog=n_cat, sky_fraction_ge3=ge3, sky_fraction_ge4=ge4,
        coverage_source=cov_src, centroid_noise_limit_px=c_lim, centroid_noise_mean_px=c_mean,
        centroid_noise_used_px=c_used, n_stars_used=n_used, n_stars_source=n_src,
        nea_cross_boresight_rad=nea.nea_cross_boresight_rad(sensor.fov_x_rad, c_used, sensor.pixels_x, n_for_nea),
        nea_roll_rad=nea.nea_roll_rad(c_used, sensor.pixels_x, n_for_nea),
        nea_roll_lsq_rad=c_used / (nea.rms_distance_from_centre_px(sensor.pixels_x, sensor.rows)
                                   * math.sqrt(n_for_nea)),
        catalog_mag_limit_v=cat_lim,
    )
