"""Photoelectrons from a star of given V magnitude and colour (paper Section III, Figs. 6-10 and eq. (4)).

Algorithm
---------
1. **Temperature.** From B-V by Ballesteros (2012, EPL 97, 34008), eq. (14):
   ``T = 4600 K (1 / (0.92 (B-V) + 1.7) + 1 / (0.92 (B-V) + 0.62))`` (B-V = 0.65, the Sun, gives 5778 K), or from a
   spectral class (:data:`SPECTRAL_CLASS_TEMPERATURE_K`, G2 = 5800 K as in the paper), or given directly.
2. **Spectrum.** The star's spectral irradiance at the aperture is a black body (eq. (2)) scaled by a V = 0 flux
   standard (:class:`FluxStandard`) and by ``ratio ** -V`` (``ratio = 10 ** 0.4``, Pogson, for the physical
   standard; the paper's 2.5 for its own chain).
3. **Photoelectrons.** Divide by the photon energy (eq. (3)), multiply by the optics passband x transmission and
   the QE curve, integrate over wavelength (trapezoid on the passband grid), multiply by the aperture area and
   the exposure time. Vectorised: the band integral is evaluated once per distinct temperature.

Flux standards
--------------
``bessell1998`` (**default**): the V = 0 spectral irradiance at the V band's effective wavelength 545 nm is
3.631e-9 erg cm^-2 s^-1 A^-1 = 3.631e-11 W m^-2 nm^-1 (Bessell, Castelli & Plez 1998, A&A 333, 231, Table A2),
about 1000 photons s^-1 cm^-2 A^-1; the black body is scaled to pass through it at 545 nm, and magnitudes use
Pogson's ratio 10 ** 0.4. Default because it is a measured photometric zero point that holds for any colour.

``liebe2002``: the paper's chain. Solar constant 1.3 kW/m^2 and M_V(Sun) = -26.7 give, with the paper's ratio 2.5
per magnitude, a *total* (all-wavelength) irradiance of 2.96e-14 W/mm^2 for an M_V = 0 G2 star, spread as a 5800 K
black body. That total is the paper's printed number and is what this standard uses (erratum: the stated inputs
give 1.3e-3 W / 2.5 ** 26.7 = 3.08e-14 W/mm^2; 2.96e-14 follows from M_V(Sun) = -26.74, the modern value the
text rounds to -26.7; with Pogson's ratio they give 2.72e-14). For other temperatures the V = 0 star keeps the
G2 star's irradiance at 545 nm (a total power fixed for every colour would make a red star of V = 0 far too
bright in V). Magnitudes use the paper's ratio 2.5.

Caveats
-------
A black body pinned at one wavelength is a crude V-band model: colour terms for very blue or red stars can be
~10-20 %. B-V is clipped to [-0.4, 2.0] (about 21,700 K to 3,170 K); a NaN B-V falls back to ``temperature_k``
(default 5800 K).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._checks import invalid, require_positive
from .blackbody import C_M_S, H_J_S, spectral_exitance_w_m2_m, total_exitance_w_m2
from .passband import Passband
from .qe import QECurve, load_qe

#: Temperature of the paper's reference star (spectral class G2), K.
G2_TEMPERATURE_K = 5800.0
#: Effective wavelength of the Johnson V band (Bessell et al. 1998), nm.
V_WAVELENGTH_NM = 545.0
#: V = 0 spectral irradiance at 545 nm (Bessell et al. 1998), W m^-2 nm^-1.
BESSELL_V0_W_M2_NM = 3.631e-11
#: The paper's total irradiance of an M_V = 0 G2 star (as printed), W/mm^2.
LIEBE_V0_TOTAL_W_MM2 = 2.96e-14
#: The paper's solar constant, W/m^2, and solar V magnitude.
LIEBE_SOLAR_CONSTANT_W_M2 = 1.3e3
LIEBE_SUN_MAG_V = -26.7
#: The paper's brightness ratio per magnitude (Pogson's is 10 ** 0.4 = 2.512).
LIEBE_MAGNITUDE_RATIO = 2.5
POGSON_RATIO = 10.0**0.4

#: B-V range over which the Ballesteros relation is applied (values outside are clipped).
B_V_RANGE = (-0.4, 2.0)

#: Effective temperature (K) by spectral class: rounded dwarf values of Pecaut & Mamajek (2013, ApJS 208, 9,
#: Table 5), except G2 = 5800 K, the paper's value (P&M give 5770 K).
SPECTRAL_CLASS_TEMPERATURE_K: dict[str, float] = {
    "B0": 31400.0, "B5": 15700.0, "A0": 9700.0, "A5": 8100.0, "F0": 7220.0, "F5": 6510.0, "G0": 5920.0,
    "G2": G2_TEMPERATURE_K, "G5": 5660.0, "K0": 5280.0, "K5": 4440.0, "M0": 3850.0, "M5": 3060.0,
}


def temperature_from_b_v(b_v: npt.ArrayLike, *, fallback_k: float = G2_TEMPERATURE_K) -> np.ndarray:
    """Effective temperature from B-V colour (Ballesteros 2012, EPL 97, 34008), K.

    Parameters
    ----------
    b_v : array_like
        B-V colour index, mag, any shape. Clipped to :data:`B_V_RANGE`; NaN gives ``fallback_k``.
    fallback_k : float
        Temperature for a NaN colour, K (default 5800, the paper's G2).

    Returns
    -------
    numpy.ndarray
        Temperature, K, same shape as ``b_v``.
    """
    bv = np.clip(np.asarray(b_v, dtype=np.float64), *B_V_RANGE)
    t = 4600.0 * (1.0 / (0.92 * bv + 1.7) + 1.0 / (0.92 * bv + 0.62))
    return np.where(np.isnan(bv), require_positive("fallback_k", fallback_k), t)


def temperature_from_spectral_class(spectral_class: str) -> float:
    """Temperature of a spectral class such as ``"G2"`` (or ``"G2V"``), K (:data:`SPECTRAL_CLASS_TEMPERATURE_K`)."""
    key = spectral_class.strip().upper()[:2]
    if key not in SPECTRAL_CLASS_TEMPERATURE_K:
        raise invalid("spectral_class", repr(spectral_class), f"one of {sorted(SPECTRAL_CLASS_TEMPERATURE_K)}")
    return SPECTRAL_CLASS_TEMPERATURE_K[key]


@dataclass(frozen=True)
class FluxStandard:
    """A V = 0 flux standard: how a magnitude becomes a spectral irradiance.

    Attributes
    ----------
    name : str
        ``"bessell1998"`` or ``"liebe2002"``.
    magnitude_ratio : float
        Brightness ratio per magnitude (10 ** 0.4, or the paper's 2.5).
    description : str
        One line on where the numbers come from.
    """

    name: str
    magnitude_ratio: float
    description: str

    def irradiance_scale(self, temperature_k: npt.ArrayLike) -> np.ndarray:
        """Factor turning the black-body exitance ``M(lambda, T)`` into a V = 0 star's spectral irradiance.

        ``E_lambda = scale * M(lambda, T)`` (both per metre of wavelength; ``scale`` is dimensionless).
        """
        t = np.asarray(temperature_k, dtype=np.float64)
        m_v = spectral_exitance_w_m2_m(V_WAVELENGTH_NM * 1e-9, t)
        if self.name == "bessell1998":
            return (BESSELL_V0_W_M2_NM * 1e9) / m_v
        # liebe2002: a 5800 K black body with total irradiance 2.96e-14 W/mm^2, then the same irradiance at
        # 545 nm for other temperatures.
        scale_g2 = (LIEBE_V0_TOTAL_W_MM2 * 1e6) / total_exitance_w_m2(G2_TEMPERATURE_K)
        return scale_g2 * spectral_exitance_w_m2_m(V_WAVELENGTH_NM * 1e-9, G2_TEMPERATURE_K) / m_v

    def flux_factor(self, mag_v: npt.ArrayLike) -> np.ndarray:
        """Brightness relative to a V = 0 star: ``ratio ** -mag_v``."""
        return np.power(self.magnitude_ratio, -np.asarray(mag_v, dtype=np.float64))


#: The two flux standards, by name.
FLUX_STANDARDS: dict[str, FluxStandard] = {
    "bessell1998": FluxStandard(
        "bessell1998", POGSON_RATIO,
        "V=0: 3.631e-11 W m^-2 nm^-1 at 545 nm (Bessell, Castelli & Plez 1998); Pogson ratio 10**0.4"),
    "liebe2002": FluxStandard(
        "liebe2002", LIEBE_MAGNITUDE_RATIO,
        "V=0 G2 (5800 K): 2.96e-14 W/mm^2 total (Liebe 2002, from 1.3 kW/m^2 and M_V(Sun) = -26.7); ratio 2.5"),
}
#: The default flux standard (a measured zero point valid for any colour; see the module doc).
DEFAULT_FLUX_STANDARD = "bessell1998"


def flux_standard(name: str | FluxStandard = DEFAULT_FLUX_STANDARD) -> FluxStandard:
    """The :class:`FluxStandard` called ``name`` (or ``name`` itself if it is one)."""
    if isinstance(name, FluxStandard):
        return name
    if name not in FLUX_STANDARDS:
        raise invalid("flux_standard", repr(name), f"one of {sorted(FLUX_STANDARDS)}")
    return FLUX_STANDARDS[name]


def liebe_chain_total_w_mm2(*, solar_constant_w_m2: float = LIEBE_SOLAR_CONSTANT_W_M2,
                            sun_mag_v: float = LIEBE_SUN_MAG_V,
                            magnitude_ratio: float = LIEBE_MAGNITUDE_RATIO) -> float:
    """The paper's chain computed from its inputs: ``solar_constant * 1 mm^2 / ratio ** -sun_mag_v``, W/mm^2.

    With the paper's inputs this is 3.08e-14 W/mm^2, not the printed 2.96e-14 (see the module doc).
    """
    return float(solar_constant_w_m2 * 1e-6 / magnitude_ratio ** (-sun_mag_v))


def _resolve_qe(qe: QECurve | str | float | None) -> QECurve | float:
    if qe is None:
        return load_qe()
    if isinstance(qe, QECurve):
        return qe
    if isinstance(qe, str):
        return load_qe(qe)
    q = float(qe)
    if not (0.0 < q <= 1.0):
        raise invalid("qe", q, "a QE table, a table name, or a constant in (0, 1]")
    return q


def _temperatures(mag_v: np.ndarray, b_v: npt.ArrayLike | None, temperature_k: npt.ArrayLike | None) -> np.ndarray:
    if b_v is not None:
        fallback = G2_TEMPERATURE_K if temperature_k is None else float(np.asarray(temperature_k).ravel()[0])
        t = temperature_from_b_v(b_v, fallback_k=fallback)
    elif temperature_k is not None:
        t = np.asarray(temperature_k, dtype=np.float64)
    else:
        t = np.asarray(G2_TEMPERATURE_K)
    if not np.all(np.isfinite(t) & (t > 0)):
        raise invalid("temperature_k", t[~(np.isfinite(t) & (t > 0))].ravel()[0], "finite and > 0")
    return np.broadcast_to(t, np.broadcast_shapes(t.shape, mag_v.shape))


def band_rate_per_mm2_v0(temperature_k: npt.ArrayLike, *, passband: Passband | None = None,
                         qe: QECurve | str | float | None = None,
                         standard: str | FluxStandard = DEFAULT_FLUX_STANDARD,
                         photons: bool = False) -> np.ndarray:
    """Photoelectrons (or photons) per second per mm^2 of aperture from a V = 0 star of ``temperature_k``.

    Parameters
    ----------
    temperature_k : array_like
        Star temperature(s), K, any shape.
    passband : Passband, optional
        Optics band and transmission (default 400-800 nm, transmission 1).
    qe : QECurve or str or float, optional
        QE curve, a built-in table name, or a constant (default: ``kaf0401e``). Ignored if ``photons``.
    standard : str or FluxStandard
        V = 0 flux standard (default ``bessell1998``).
    photons : bool
        If true, count photons reaching the focal plane instead of photoelectrons (QE = 1).

    Returns
    -------
    numpy.ndarray
        e- s^-1 mm^-2 (photons s^-1 mm^-2), same shape as ``temperature_k``.
    """
    pb = passband if passband is not None else Passband()
    t = np.asarray(temperature_k, dtype=np.float64)
    wl_nm = pb.grid_nm()
    uniq, inverse = np.unique(t.ravel(), return_inverse=True)
    stage = "focal_photons" if photons else "electrons"
    per_m = spectral_influx(uniq[:, None], wl_nm[None, :], stage, passband=pb, qe=qe, standard=standard)
    rate = np.trapezoid(per_m, wl_nm * 1e-9, axis=1) * 1e-6
    return rate[inverse].reshape(t.shape)


#: What :func:`spectral_influx` returns (the paper's Figs. 6, 7, 8 and 10).
INFLUX_STAGES = ("sky_power", "focal_power", "focal_photons", "electrons")


def spectral_influx(temperature_k: npt.ArrayLike, wavelength_nm: npt.ArrayLike, stage: str, *,
                    passband: Passband | None = None, qe: QECurve | str | float | None = None,
                    standard: str | FluxStandard = DEFAULT_FLUX_STANDARD) -> np.ndarray:
    """The spectral influx of a V = 0 star of ``temperature_k`` per m^2 of aperture and per m of wavelength, at one
    stage of the chain (paper Section III): ``"sky_power"`` W m^-2 m^-1 above the optics (Fig. 6), ``"focal_power"``
    after the optics' passband (Fig. 7), ``"focal_photons"`` photons s^-1 m^-2 m^-1 (Fig. 8, power over ``h c /
    lambda``), ``"electrons"`` photoelectrons s^-1 m^-2 m^-1 (Fig. 10, times the QE of Fig. 9).
    ``temperature_k`` and ``wavelength_nm`` broadcast; defaults as :func:`band_rate_per_mm2_v0`.
    """
    if stage not in INFLUX_STAGES:
        raise invalid("stage", repr(stage), f"one of {INFLUX_STAGES}")
    t = np.asarray(temperature_k, dtype=np.float64)
    wl_nm = np.asarray(wavelength_nm, dtype=np.float64)
    wl_m = wl_nm * 1e-9
    e_lambda = flux_standard(standard).irradiance_scale(t) * spectral_exitance_w_m2_m(wl_m, t)
    if stage == "sky_power":
        return np.asarray(e_lambda)
    pb = passband if passband is not None else Passband()
    response = pb.transmission_at(wl_nm)
    if stage == "electrons":
        q = _resolve_qe(qe)
        response = response * (q(wl_nm) if isinstance(q, QECurve) else q)
    if stage == "focal_power":
        return np.asarray(e_lambda * response)
    # photons s^-1 m^-2 m^-1 = E_lambda / (h c / lambda).
    return np.asarray(e_lambda * wl_m / (H_J_S * C_M_S) * response)


def photoelectron_rate_per_mm2(mag_v: npt.ArrayLike, *, b_v: npt.ArrayLike | None = None,
                               temperature_k: npt.ArrayLike | None = None, passband: Passband | None = None,
                               qe: QECurve | str | float | None = None,
                               standard: str | FluxStandard = DEFAULT_FLUX_STANDARD) -> np.ndarray:
    """Photoelectrons per second per mm^2 of aperture for stars of V magnitude ``mag_v``.

    The paper's unit (its 19,100 e-/s/mm^2 for an M_V = 0 G2 star with the KAF-0401 QE).

    Parameters
    ----------
    mag_v : array_like
        V magnitude(s), any shape (a catalog column, shape ``(N,)``).
    b_v : array_like, optional
        B-V colour(s), broadcast with ``mag_v``; temperatures by :func:`temperature_from_b_v`.
    temperature_k : array_like, optional
        Temperatures, K, used when ``b_v`` is not given (and as the fallback for NaN colours). Default 5800 K.
    passband, qe, standard
        As in :func:`band_rate_per_mm2_v0`.

    Returns
    -------
    numpy.ndarray
        e- s^-1 mm^-2, broadcast shape of ``mag_v`` and the colours.
    """
    m = np.asarray(mag_v, dtype=np.float64)
    if not np.all(np.isfinite(m)):
        raise invalid("mag_v", m[~np.isfinite(m)].ravel()[0], "finite (every element)")
    t = _temperatures(m, b_v, temperature_k)
    std = flux_standard(standard)
    return band_rate_per_mm2_v0(t, passband=passband, qe=qe, standard=std) * std.flux_factor(m)


def aperture_area_mm2(aperture_diameter_mm: float) -> float:
    """Area of a circular aperture of diameter ``aperture_diameter_mm``: ``pi (D/2)^2``, mm^2.

    Paper eq. (4) erratum: a 3 cm lens has area pi * 15^2 = 706.9 mm^2, printed as "pi * 15 mm^2".
    """
    d = require_positive("aperture_diameter_mm", aperture_diameter_mm)
    return float(np.pi * (d / 2.0) ** 2)


def photoelectrons(mag_v: npt.ArrayLike, *, aperture_diameter_mm: float, exposure_s: float,
                   b_v: npt.ArrayLike | None = None, temperature_k: npt.ArrayLike | None = None,
                   passband: Passband | None = None, qe: QECurve | str | float | None = None,
                   standard: str | FluxStandard = DEFAULT_FLUX_STANDARD) -> np.ndarray:
    """Photoelectrons per exposure for stars of V magnitude ``mag_v`` (and colour ``b_v``).

    ``rate_per_mm2 * pi (D/2)^2 * exposure_s`` (paper eq. (4) with its erratum corrected).

    Parameters
    ----------
    mag_v : array_like
        V magnitudes, any shape (e.g. a catalog's ``(N,)``).
    aperture_diameter_mm : float
        Entrance-pupil diameter, mm (> 0).
    exposure_s : float
        Exposure (integration) time, s (> 0).
    b_v, temperature_k, passband, qe, standard
        As in :func:`photoelectron_rate_per_mm2`.

    Returns
    -------
    numpy.ndarray
        Photoelectrons per exposure, the broadcast shape of the inputs.
    """
    area = aperture_area_mm2(aperture_diameter_mm)
    t_exp = require_positive("exposure_s", exposure_s)
    rate = photoelectron_rate_per_mm2(mag_v, b_v=b_v, temperature_k=temperature_k, passband=passband, qe=qe,
                                      standard=standard)
    return rate * area * t_exp
