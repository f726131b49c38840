"""The optics' passband and transmission: which wavelengths reach the focal plane, and what fraction.

Algorithm
---------
A :class:`Passband` is a top-hat between ``lo_nm`` and ``hi_nm`` (the paper assumes 400-800 nm: coatings cut
the blue for chromatic reasons and the red because it diffuses inside the focal plane) times a transmission,
either one number for the whole band or a table ``(wavelength_nm, transmission)`` interpolated linearly.
:meth:`Passband.grid_nm` gives the wavelength grid every band integral in the package uses (trapezoid rule,
``step_nm`` apart, both edges included), so all numbers are integrated the same way.

Caveats
-------
Real filter edges are not vertical; give a transmission table (with zeros outside) for a measured filter. The
transmission includes every optical surface (lens, window, baffle obscuration) but not the detector QE.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ._checks import invalid, require_in_range, require_positive


#: Most integration steps over a band (a million 1-nm steps reach 1 mm, far beyond any star tracker's optics).
MAX_GRID_STEPS = 1_000_000


@dataclass(frozen=True)
class Passband:
    """Optics passband ``[lo_nm, hi_nm]`` and transmission.

    Parameters
    ----------
    lo_nm, hi_nm : float
        Band edges, nm; ``0 < lo_nm < hi_nm``. Default 400-800 nm (the paper's assumption).
    transmission : float
        Optics transmission in the band, in ``(0, 1]``; used when ``table_nm`` is empty. Default 1 (the paper).
    table_nm, table_transmission : tuple of float
        Optional transmission curve (wavelength nm strictly increasing, values in ``[0, 1]``), interpolated
        linearly and multiplied with the top-hat; outside the table the transmission is 0.
    step_nm : float
        Integration step, nm (default 1).
    """

    lo_nm: float = 400.0
    hi_nm: float = 800.0
    transmission: float = 1.0
    table_nm: tuple[float, ...] = field(default=())
    table_transmission: tuple[float, ...] = field(default=())
    step_nm: float = 1.0

    def __post_init__(self) -> None:
        lo = require_positive("passband lo_nm", self.lo_nm)
        hi = require_positive("passband hi_nm", self.hi_nm)
        if hi <= lo:
            raise invalid("passband hi_nm", hi, f"> lo_nm = {lo:g}")
        require_in_range("passband transmission", self.transmission, 0.0, 1.0, lo_open=True)
        step = require_positive("passband step_nm", self.step_nm)
        if (hi - lo) / step > MAX_GRID_STEPS:  # the integration grid would not fit in memory
            raise invalid("passband hi_nm", hi, f"at most {MAX_GRID_STEPS:,} steps of step_nm = {step:g} above lo_nm = "
                                                f"{lo:g} (a band of {MAX_GRID_STEPS * step:g} nm)")
        if len(self.table_nm) != len(self.table_transmission):
            raise invalid("passband table_transmission length", len(self.table_transmission),
                          f"equal to len(table_nm) = {len(self.table_nm)}")
        if self.table_nm:
            wl = np.asarray(self.table_nm, dtype=np.float64)
            tr = np.asarray(self.table_transmission, dtype=np.float64)
            if wl.size < 2 or not np.all(np.isfinite(wl)) or np.any(np.diff(wl) <= 0):
                raise invalid("passband table_nm", list(wl), "at least 2 finite, strictly increasing wavelengths")
            if not np.all(np.isfinite(tr)) or np.any(tr < 0) or np.any(tr > 1):
                raise invalid("passband table_transmission", list(tr), "every value in [0, 1]")

    def grid_nm(self) -> np.ndarray:
        """Wavelength grid over the band, nm, ``step_nm`` apart, both edges included, shape ``(n,)``."""
        n = max(2, int(np.ceil((self.hi_nm - self.lo_nm) / self.step_nm - 1e-9)) + 1)
        return np.linspace(self.lo_nm, self.hi_nm, n)

    def transmission_at(self, wavelength_nm: npt.ArrayLike) -> np.ndarray:
        """Transmission (0..1) at ``wavelength_nm`` (nm, any shape): 0 outside ``[lo_nm, hi_nm]``."""
        wl = np.asarray(wavelength_nm, dtype=np.float64)
        inside = (wl >= self.lo_nm) & (wl <= self.hi_nm)
        if self.table_nm:
            t = np.interp(wl, self.table_nm, self.table_transmission, left=0.0, right=0.0)
        else:
            t = np.full(wl.shape, self.transmission)
        return np.where(inside, t, 0.0)
