"""The star detector's options, one set for every command that detects (``startrack detect``, ``startrack solve``).

:class:`DetectOptions` holds what a user may choose (threshold, centroid estimator, background cells, PSF width,
how many stars); its defaults are those of the core's image solver (``Solver.solve_image``: one global background,
5 sigma, the intensity-weighted centroid, the 100 brightest), so ``startrack detect FRAME`` lists the stars
``startrack solve FRAME`` starts from. :func:`detect` runs :func:`startrack._core.detect_stars` with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy.typing as npt

from startrack import _core
from startrack.errors import InvalidParameterError

#: Centroid estimators of the detector.
CENTROIDS = ("roi", "iwc", "fit")


@dataclass(frozen=True)
class DetectOptions:
    """Detection options (the core's ``DetectConfig``; defaults = the image solver's primary detection).

    Attributes
    ----------
    max_stars : int
        Brightest stars kept (1..=1000000).
    k_sigma : float
        Threshold above the background, in noise sigmas (> 0).
    centroid : str
        ``"roi"``, ``"iwc"`` or ``"fit"``.
    local_background_cell_px : int
        0 for one global background and noise, else the cell size of a local map (8..=1048576 px).
    psf_sigma_px : float or None
        The PSF's Gaussian sigma, pixels, when known.
    """

    max_stars: int = 100
    k_sigma: float = 5.0
    centroid: str = "iwc"
    local_background_cell_px: int = 0
    psf_sigma_px: float | None = None

    def __post_init__(self) -> None:
        for name, v, lo, hi in (("max_stars", self.max_stars, 1, 1_000_000),):
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise InvalidParameterError(f"invalid {name} = {v!r}: must be an integer in {lo}..={hi}")
        c = self.local_background_cell_px
        if isinstance(c, bool) or not isinstance(c, int) or not (c == 0 or 8 <= c <= 1 << 20):
            raise InvalidParameterError(f"invalid local_background_cell_px = {c!r}: must be 0 (one global "
                                        "background) or a cell of 8..=1048576 px")
        if not (math.isfinite(self.k_sigma) and self.k_sigma > 0):
            raise InvalidParameterError(f"invalid k_sigma = {self.k_sigma!r}: must be a finite number > 0")
        if self.centroid not in CENTROIDS:
            raise InvalidParameterError(f"invalid centroid = {self.centroid!r}: must be one of {', '.join(CENTROIDS)}")
        p = self.psf_sigma_px
        if p is not None and not (math.isfinite(p) and p > 0):
            raise InvalidParameterError(f"invalid psf_sigma_px = {p!r}: must be a finite number > 0 (pixels)")

    @property
    def is_default(self) -> bool:
        """Whether these are the image solver's own options apart from ``max_stars`` (it then detects itself, with
        its retries: a local background when fewer than 8 stars, the isolated stars when nothing matches)."""
        d = DetectOptions()
        return (self.k_sigma, self.centroid, self.local_background_cell_px, self.psf_sigma_px) == (
            d.k_sigma, d.centroid, d.local_background_cell_px, d.psf_sigma_px)

    def to_dict(self) -> dict[str, Any]:
        """The options as a JSON-friendly dict (the keys of the JSON schema's ``detection`` object)."""
        return {"max_stars": self.max_stars, "k_sigma": self.k_sigma, "centroid": self.centroid,
                "local_background_cell_px": self.local_background_cell_px, "psf_sigma_px": self.psf_sigma_px}


def detect(pixels: npt.NDArray[Any], options: DetectOptions | None = None, *, gain_e_per_dn: float | None = None,
           saturation_dn: float | None = None) -> _core.Detections:
    """The stars of ``pixels`` (``image[row, col]``, 2-D) with ``options`` (default :class:`DetectOptions`),
    brightest first."""
    o = DetectOptions() if options is None else options
    return _core.detect_stars(
        pixels,
        k_sigma=o.k_sigma,
        max_stars=o.max_stars,
        centroid=o.centroid,
        local_background_cell_px=o.local_background_cell_px or None,
        psf_sigma_px=o.psf_sigma_px,
        gain_e_per_dn=gain_e_per_dn,
        saturation_dn=saturation_dn,
    )


__all__ = ["CENTROIDS", "DetectOptions", "detect"]
