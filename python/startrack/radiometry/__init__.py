"""Star-light radiometry (paper Section III): Planck spectra, the optics passband, QE curves, photoelectrons.

Modules: :mod:`.blackbody` (eqs. (2)-(3)), :mod:`.passband`, :mod:`.qe` (validated QE tables),
:mod:`.stars` (temperature from colour, V = 0 flux standards, photoelectrons per exposure). See
``docs/radiometry.md`` for the chain with the paper's worked numbers next to ours.
"""

from .blackbody import photon_energy_j, spectral_exitance_w_m2_m, total_exitance_w_m2
from .passband import Passband
from .qe import DEFAULT_QE_TABLE, QECurve, available_qe_tables, load_qe, parse_qe_table
from .stars import (
    DEFAULT_FLUX_STANDARD,
    FLUX_STANDARDS,
    G2_TEMPERATURE_K,
    INFLUX_STAGES,
    SPECTRAL_CLASS_TEMPERATURE_K,
    FluxStandard,
    aperture_area_mm2,
    band_rate_per_mm2_v0,
    flux_standard,
    liebe_chain_total_w_mm2,
    photoelectron_rate_per_mm2,
    photoelectrons,
    spectral_influx,
    temperature_from_b_v,
    temperature_from_spectral_class,
)

__all__ = [
    "DEFAULT_FLUX_STANDARD", "DEFAULT_QE_TABLE", "FLUX_STANDARDS", "G2_TEMPERATURE_K", "INFLUX_STAGES",
    "SPECTRAL_CLASS_TEMPERATURE_K", "FluxStandard", "Passband", "QECurve", "aperture_area_mm2",
    "available_qe_tables", "band_rate_per_mm2_v0", "flux_standard", "liebe_chain_total_w_mm2", "load_qe",
    "parse_qe_table", "photoelectron_rate_per_mm2", "photoelectrons", "photon_energy_j",
    "spectral_exitance_w_m2_m", "spectral_influx", "temperature_from_b_v", "temperature_from_spectral_class", "total_exitance_w_m2",
]
