"""Predicted centroid noise of a star: the Cramer-Rao bound for a pixel-integrated Gaussian PSF.

Algorithm
---------
The bound itself is computed once, in Rust (``startrack._core.centroid_crlb``; derivation in
``docs/centroid-study.md``): the expected signal of pixel ``k`` for a star of ``N`` electrons at ``(x0, y0)`` is
``mu_k = N gx_k(x0) gy_k(y0) + b`` with exact pixel integration of the Gaussian; Poisson noise plus Gaussian read
noise; unknowns position and flux; :func:`centroid_crlb_px` returns the per-axis bound, rms over a grid of
sub-pixel phases.

For comparison, :func:`centroid_noise_approx_px` is the closed form of Thompson, Larson & Webb (2002, Biophys. J.
82, 2775) for a well-sampled Gaussian and 1-px pixels, ``sigma_x^2 ~ (s^2 + 1/12) / N + 8 pi s^4 sigma_bg^2 / N^2``
(photon term plus background term), to compare the bound with.

Caveats
-------
This is a lower bound: the paper's centre-of-mass centroid in a 9 x 9 ROI is noisier (it weights the noisy
wings), so treat the number as what a good (fitting) centroider approaches, not what eqs. (9)-(11) give.
"""

from __future__ import annotations

import math

from startrack.radiometry._checks import (
    require_in_range,
    require_int_in_range,
    require_nonnegative,
    require_positive,
)


#: Largest stamp the core's bound takes, px, and so the widest PSF sigma the bound is computed for: a stamp of
#: ``2 ceil(6 s) + 5`` px holds every PSF of sigma up to (63 - 5) / 12 = 4.83 px.
MAX_STAMP_PX = 63
MAX_PSF_SIGMA_PX = (MAX_STAMP_PX - 5) / 12


def centroid_crlb_px(signal_e: float, psf_sigma_px: float, background_sigma_e: float = 0.0, *,
                     n_phases: int = 8) -> float:
    """Cramer-Rao bound on the per-axis centroid error, rms over sub-pixel phases, px.

    A thin front to the one implementation of the bound, :func:`startrack._core.centroid_crlb` (Rust,
    ``crates/startrack/src/detect/centroid/crlb.rs``), with the background noise given as Gaussian read noise and
    a stamp wide enough (``2 ceil(6 s) + 5`` px) that no light is lost.

    Parameters
    ----------
    signal_e : float
        Total star signal, e- (> 0).
    psf_sigma_px : float
        Gaussian PSF standard deviation, px (> 0).
    background_sigma_e : float
        Background noise per pixel (read, dark, sky), e- rms (>= 0).
    n_phases : int
        Sub-pixel phases per axis averaged over (``n_phases^2`` in all; default 8).
    """
    from startrack._core import centroid_crlb

    n_e = require_positive("signal_e", signal_e)
    s = require_in_range("psf_sigma_px", psf_sigma_px, 0.0, MAX_PSF_SIGMA_PX, lo_open=True)
    bg = require_nonnegative("background_sigma_e", background_sigma_e)
    m = require_int_in_range("n_phases", n_phases, 1, 256)
    stamp_px = 2 * int(math.ceil(6.0 * s)) + 5
    return float(centroid_crlb(s, n_e, read_noise_e=bg, stamp_px=stamp_px, n_phase=m))


def centroid_noise_approx_px(signal_e: float, psf_sigma_px: float, background_sigma_e: float = 0.0) -> float:
    """Closed-form estimate ``sqrt((s^2 + 1/12) / N + 8 pi s^4 sigma_bg^2 / N^2)`` (Thompson et al. 2002), px."""
    n_e = require_positive("signal_e", signal_e)
    s = require_in_range("psf_sigma_px", psf_sigma_px, 0.0, MAX_PSF_SIGMA_PX, lo_open=True)
    bg = require_nonnegative("background_sigma_e", background_sigma_e)
    return math.sqrt((s * s + 1.0 / 12.0) / n_e + 8.0 * math.pi * s**4 * bg * bg / n_e**2)
