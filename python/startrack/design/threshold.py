"""Detection threshold, worst-case brightest-pixel fraction, minimum detectable signal and limiting magnitude.

Algorithm
---------
**Threshold** (paper Section III): a pixel is a star candidate when it exceeds ``A + k sigma``, where ``A`` and
``sigma`` are the mean and standard deviation of a dark frame (:func:`threshold_from_dark_frame`) or are predicted
from the noise sources (:func:`background_noise`): ``sigma^2 = read^2 + dark t + (DSNU t)^2 + sky t + q^2/12``
(read noise, dark-current shot noise, dark-signal non-uniformity, sky shot noise, ADC quantisation with a step of
``q`` electrons), all in electrons; ``A = (dark + sky) t`` above the bias. ``k = 5`` by default.

**Brightest-pixel fraction.** A Gaussian PSF of standard deviation ``s`` (pixels) centred at ``(u, v)`` inside a
pixel (``0..1`` from its left/top edge) puts ``g(u) g(v)`` of its light into that pixel, with
``g(u) = [erf((1 - u) / (sqrt(2) s)) + erf(u / (sqrt(2) s))] / 2`` (separable, exact). That pixel is the brightest
one, and ``g`` is smallest at the pixel edge, so the worst case is a star on a pixel corner:
``f_min = (erf(1 / (sqrt(2) s)) / 2)^2``; the best case is the pixel centre: ``f_max = erf(1 / (2 sqrt(2) s))^2``.

**Minimum detectable signal** (eq. (5) corrected). A star of total signal ``S`` (electrons) is detected when its
brightest pixel's expected signal reaches the threshold above the background, ``S f_peak >= k sigma``; at the worst
pixel phase ``S_min = k sigma / f_min``. At ``S_min`` a corner-phase star is detected half of the time.

**Limiting magnitude.** ``m_lim = -log(S_min / S_0) / log(ratio)``, ``S_0`` the electrons of an M_V = 0 star of
the chosen colour, ``ratio`` the flux standard's brightness ratio per magnitude.

**False crossings.** With Gaussian background noise, each pixel exceeds ``A + k sigma`` with probability
``Q(k) = erfc(k / sqrt 2) / 2`` (2.87e-7 for k = 5), so ``n_pixels Q(k)`` false pixels per frame.

Paper errata (derivations in ``docs/design.md``)
-----------------------------------------------
Footnotes 6-7: sigma = 0.5 px centred gives 46.6 % (not 29.4 %); sigma = 1 px on a corner gives 11.65 % (not 12.7 %).
Eq. (5): the normalisation is ``1/(2 pi sigma^2)`` and the exponent ``-(x^2 + y^2)/(2 sigma^2)`` (printed
``1/(2 pi sigma)`` and ``-x^2 + y^2 / 2 sigma``); and it adds a *total* star signal ``5 sigma / f`` to a *per-pixel*
level ``A_pixel``: the threshold is the pixel level ``A + 5 sigma``, and ``5 sigma / f`` is the star's total signal
above the background at which its brightest pixel reaches that level.

Caveats
-------
Real dark frames have non-Gaussian tails (hot pixels, cosmic rays): count false crossings on a measured frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.special import erf, erfc

from startrack.radiometry._checks import invalid, require_int_in_range, require_nonnegative, require_positive

#: Default threshold in standard deviations (the paper's 5).
DEFAULT_K_SIGMA = 5.0


@dataclass(frozen=True)
class Threshold:
    """A detection threshold.

    Attributes
    ----------
    mean : float
        Background mean ``A`` (DN for a frame, electrons above bias for a noise model).
    sigma : float
        Background standard deviation, same unit.
    k_sigma : float
        Threshold in standard deviations.
    level : float
        The threshold ``mean + k_sigma * sigma``, same unit.
    """

    mean: float
    sigma: float
    k_sigma: float
    level: float


def threshold_from_dark_frame(frame: npt.ArrayLike, k_sigma: float = DEFAULT_K_SIGMA) -> Threshold:
    """Threshold ``mean + k sigma`` from a dark frame's pixel statistics (the paper's procedure).

    Parameters
    ----------
    frame : array_like
        Dark frame, any shape (e.g. ``(rows, cols)``), DN or electrons; at least 2 finite pixels. Non-finite
        pixels are ignored.
    k_sigma : float
        Threshold in standard deviations (> 0, default 5).

    Returns
    -------
    Threshold
        In the frame's unit. ``sigma`` is the sample standard deviation (``ddof = 1``).
    """
    k = require_positive("k_sigma", k_sigma)
    a = np.asarray(frame, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size < 2:
        raise invalid("frame finite pixel count", a.size, ">= 2")
    mean = float(a.mean())
    sigma = float(a.std(ddof=1))
    return Threshold(mean=mean, sigma=sigma, k_sigma=k, level=mean + k * sigma)


@dataclass(frozen=True)
class BackgroundNoise:
    """Predicted background of one pixel in one exposure, electrons.

    Attributes
    ----------
    mean_e : float
        Mean above bias: dark signal plus sky, e-.
    sigma_e : float
        Total standard deviation, e-.
    read_e, dark_shot_e, dsnu_e, sky_shot_e, quantisation_e : float
        The standard deviation of each term, e- (added in quadrature to give ``sigma_e``).
    """

    mean_e: float
    sigma_e: float
    read_e: float
    dark_shot_e: float
    dsnu_e: float
    sky_shot_e: float
    quantisation_e: float


def background_noise(*, read_noise_e: float, dark_current_e_per_s: float, exposure_s: float,
                     dsnu_e_per_s: float = 0.0, sky_e_per_px_per_s: float = 0.0,
                     gain_e_per_dn: float | None = None) -> BackgroundNoise:
    """Background mean and noise of a pixel from read noise, dark current, DSNU, sky and ADC quantisation.

    Parameters
    ----------
    read_noise_e : float
        Read noise, e- rms (>= 0).
    dark_current_e_per_s : float
        Mean dark current, e-/px/s (>= 0); its shot noise is ``sqrt(dark t)``.
    exposure_s : float
        Exposure time, s (> 0).
    dsnu_e_per_s : float
        Dark-signal non-uniformity, the pixel-to-pixel rms of the dark current, e-/px/s (>= 0).
    sky_e_per_px_per_s : float
        Sky (or stray-light) background, e-/px/s (>= 0).
    gain_e_per_dn : float, optional
        ADC step, e-/DN (> 0); adds the quantisation noise ``gain / sqrt(12)``.
    """
    r = require_nonnegative("read_noise_e", read_noise_e)
    d = require_nonnegative("dark_current_e_per_s", dark_current_e_per_s)
    t = require_positive("exposure_s", exposure_s)
    u = require_nonnegative("dsnu_e_per_s", dsnu_e_per_s)
    s = require_nonnegative("sky_e_per_px_per_s", sky_e_per_px_per_s)
    q = 0.0 if gain_e_per_dn is None else require_positive("gain_e_per_dn", gain_e_per_dn) / math.sqrt(12.0)
    terms = (r, math.sqrt(d * t), u * t, math.sqrt(s * t), q)
    return BackgroundNoise(mean_e=(d + s) * t, sigma_e=math.sqrt(sum(x * x for x in terms)), read_e=r,
                           dark_shot_e=terms[1], dsnu_e=terms[2], sky_shot_e=terms[3], quantisation_e=q)


def threshold_from_noise(noise: BackgroundNoise, k_sigma: float = DEFAULT_K_SIGMA) -> Threshold:
    """Threshold ``mean + k sigma`` from a predicted :class:`BackgroundNoise`, electrons above bias."""
    k = require_positive("k_sigma", k_sigma)
    return Threshold(mean=noise.mean_e, sigma=noise.sigma_e, k_sigma=k, level=noise.mean_e + k * noise.sigma_e)


def _pixel_fraction_1d(u: np.ndarray, s: float) -> np.ndarray:
    """The core's Gaussian pixel fraction (:func:`startrack._core.psf_pixel_fraction_1d`) at phases ``u``."""
    from startrack._core import psf_pixel_fraction_1d

    u = np.asarray(u, dtype=np.float64)
    return psf_pixel_fraction_1d(np.ascontiguousarray(u.ravel()), float(s)).reshape(u.shape)


def pixel_fraction(psf_sigma_px: float, phase_x: npt.ArrayLike = 0.5, phase_y: npt.ArrayLike = 0.5) -> np.ndarray:
    """Fraction of a Gaussian PSF's light in the pixel that contains the star's centre (exact, with erf).

    Parameters
    ----------
    psf_sigma_px : float
        PSF standard deviation ("radius" in the paper), pixels (> 0).
    phase_x, phase_y : array_like
        Star centre inside the pixel, from its left/top edge, in ``[0, 1]`` (0.5 = centred, 0 or 1 = on an edge).

    Returns
    -------
    numpy.ndarray
        Fraction in ``(0, 1)``, broadcast shape of the phases. This is the brightest pixel's fraction.
    """
    s = require_positive("psf_sigma_px", psf_sigma_px)
    px = np.asarray(phase_x, dtype=np.float64)
    py = np.asarray(phase_y, dtype=np.float64)
    for name, p in (("phase_x", px), ("phase_y", py)):
        if not np.all((p >= 0.0) & (p <= 1.0)):
            raise invalid(name, p[~((p >= 0.0) & (p <= 1.0))].ravel()[0], "in [0, 1]")
    return _pixel_fraction_1d(px, s) * _pixel_fraction_1d(py, s)


def peak_fraction_min(psf_sigma_px: float) -> float:
    """Worst-case brightest-pixel fraction (star on a pixel corner): ``(erf(1/(sqrt 2 s)) / 2)^2``."""
    return float(pixel_fraction(psf_sigma_px, 0.0, 0.0))


def peak_fraction_max(psf_sigma_px: float) -> float:
    """Best-case brightest-pixel fraction (star on a pixel centre): ``erf(1/(2 sqrt 2 s))^2``."""
    return float(pixel_fraction(psf_sigma_px, 0.5, 0.5))


def min_detectable_signal_e(sigma_pixel_e: float, psf_sigma_px: float, k_sigma: float = DEFAULT_K_SIGMA) -> float:
    """Smallest total star signal detected at the worst pixel phase: ``S_min = k sigma / f_min``, electrons.

    Parameters
    ----------
    sigma_pixel_e : float
        Background standard deviation of one pixel, e- (> 0).
    psf_sigma_px : float
        Gaussian PSF standard deviation, pixels (> 0).
    k_sigma : float
        Threshold in standard deviations (> 0, default 5).
    """
    sig = require_positive("sigma_pixel_e", sigma_pixel_e)
    k = require_positive("k_sigma", k_sigma)
    return k * sig / peak_fraction_min(psf_sigma_px)


def limiting_magnitude(min_signal_e: float, mag0_signal_e: float, magnitude_ratio: float = 10.0**0.4) -> float:
    """Magnitude whose signal equals ``min_signal_e``: ``log(S_0 / S_min) / log(ratio)``.

    Parameters
    ----------
    min_signal_e : float
        Minimum detectable signal, e- (> 0).
    mag0_signal_e : float
        Signal of a magnitude-0 star in the same exposure, e- (> 0).
    magnitude_ratio : float
        Brightness ratio per magnitude (Pogson 10 ** 0.4 by default; the paper's 2.5 for its chain).
    """
    s = require_positive("min_signal_e", min_signal_e)
    s0 = require_positive("mag0_signal_e", mag0_signal_e)
    ratio = require_positive("magnitude_ratio", magnitude_ratio)
    return math.log(s0 / s) / math.log(ratio)


def false_crossing_probability(k_sigma: float = DEFAULT_K_SIGMA) -> float:
    """Probability that one Gaussian background pixel exceeds ``mean + k sigma``: ``erfc(k / sqrt 2) / 2``."""
    k = require_positive("k_sigma", k_sigma)
    return float(0.5 * erfc(k / math.sqrt(2.0)))


def expected_false_crossings(n_pixels: int, k_sigma: float = DEFAULT_K_SIGMA) -> float:
    """Expected number of background pixels above threshold per frame, ``n_pixels * Q(k)`` (Gaussian noise)."""
    n = require_int_in_range("n_pixels", n_pixels, 1, 2**62)
    return n * false_crossing_probability(k_sigma)
