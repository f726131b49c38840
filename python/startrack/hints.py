"""What a user may know of a frame before solving it: a sky hint (:class:`SkyHint`, where the boresight is) and
pixel-scale bounds (:func:`fov_from_scale`, as ``solve-field --scale-low/-high``), validated into the values the
solver takes. Pure arithmetic and validation: no catalog, no solver, no file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from startrack.errors import InvalidParameterError


def check_sky_hint(ra_deg: Any, dec_deg: Any, radius_deg: Any,
                   names: tuple[str, str, str] = ("ra_deg", "dec_deg", "radius_deg")) -> tuple[float, float, float]:
    """Validates a sky hint and returns it as floats; raises :class:`~startrack.errors.InvalidParameterError`
    naming the field (``names``: e.g. the command line's ``--ra-deg``) and its range."""
    out = []
    for name, v, lo, hi, lo_open in ((names[0], ra_deg, 0.0, 360.0, False), (names[1], dec_deg, -90.0, 90.0, False),
                                     (names[2], radius_deg, 0.0, 180.0, True)):
        try:
            f = float(v)
        except (TypeError, ValueError):
            f = math.nan
        if isinstance(v, bool) or not (math.isfinite(f) and (lo < f if lo_open else lo <= f) and f <= hi):
            rng = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
            raise InvalidParameterError(f"invalid {name} = {v!r}: must be a number in {rng} deg")
        out.append(f)
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class SkyHint:
    """Where the boresight (the image centre) is known to be: within ``radius_deg`` of (``ra_deg``, ``dec_deg``),
    ICRS, degrees. :func:`solve_image` then searches only the catalog stars a frame so pointed can hold, and a
    solution farther than ``radius_deg`` from the hint is not reported as solved (``ImageSolution.status``
    ``"outside_hint"``). Validated on construction (``ra_deg`` in [0, 360], ``dec_deg`` in [-90, 90],
    ``radius_deg`` in (0, 180])."""

    ra_deg: float
    dec_deg: float
    radius_deg: float

    def __post_init__(self) -> None:
        ra, dec, r = check_sky_hint(self.ra_deg, self.dec_deg, self.radius_deg)
        object.__setattr__(self, "ra_deg", ra)
        object.__setattr__(self, "dec_deg", dec)
        object.__setattr__(self, "radius_deg", r)

    def separation_deg(self, ra_deg: float, dec_deg: float) -> float:
        """The angle from the hint's centre to (``ra_deg``, ``dec_deg``), degrees."""
        from startrack.catalog import angle_between_deg, v_icrs_from_ra_dec_deg

        return float(angle_between_deg(v_icrs_from_ra_dec_deg(self.ra_deg, self.dec_deg),
                                       v_icrs_from_ra_dec_deg(ra_deg, dec_deg)))

    def to_dict(self) -> dict[str, float]:
        return {"ra_deg": self.ra_deg, "dec_deg": self.dec_deg, "radius_deg": self.radius_deg}


def fov_from_scale(scale_arcsec_per_px: tuple[float, float], width_px: int) -> tuple[float, float]:
    """Pixel-scale bounds (arcsec per pixel at the centre, low and high, as ``solve-field --scale-low/-high``) ->
    the FOV estimate and its largest error, degrees across ``width_px``, for a pinhole
    (``fov = 2 atan(W tan(s) / 2)``)."""
    lo, hi = (float(v) for v in scale_arcsec_per_px)
    for name, v in (("scale_low_arcsec_per_px", lo), ("scale_high_arcsec_per_px", hi)):
        if not (math.isfinite(v) and 0.0 < v <= 3600.0):
            raise InvalidParameterError(f"invalid {name} = {v!r}: must be a number in (0, 3600] arcsec/px")
    if hi < lo:
        raise InvalidParameterError(f"invalid pixel-scale bounds: scale_high_arcsec_per_px ({hi:g}) < "
                                    f"scale_low_arcsec_per_px ({lo:g})")
    fov = [math.degrees(2.0 * math.atan(width_px * math.tan(math.radians(s / 3600.0)) / 2.0)) for s in (lo, hi)]
    return 0.5 * (fov[0] + fov[1]), 0.5 * (fov[1] - fov[0])
