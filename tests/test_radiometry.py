"""Radiometry: Planck's law, QE tables, flux standards and the paper's Section III worked numbers.

Where the paper's printed number does not follow from its own inputs, the test pins the corrected value and the
comment gives the derivation (docs/radiometry.md lists the errata).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from startrack.errors import InvalidParameterError
from startrack.radiometry import (
    FLUX_STANDARDS,
    Passband,
    aperture_area_mm2,
    available_qe_tables,
    band_rate_per_mm2_v0,
    liebe_chain_total_w_mm2,
    load_qe,
    parse_qe_table,
    photoelectron_rate_per_mm2,
    photoelectrons,
    photon_energy_j,
    spectral_exitance_w_m2_m,
    temperature_from_b_v,
    temperature_from_spectral_class,
    total_exitance_w_m2,
)
from startrack.radiometry.blackbody import C_M_S, H_J_S, K_B_J_K


# ---- Planck ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("t_k", [3000.0, 5800.0, 10000.0, 30000.0])
def test_planck_integrates_to_stefan_boltzmann(t_k):
    # int_0^inf M(lambda, T) d lambda = sigma T^4; integrate in x = h c / (lambda k T) where it is smooth.
    val, _ = integrate.quad(lambda lam: spectral_exitance_w_m2_m(lam, t_k), 1e-8, 1e-3, limit=400, points=[
        2.898e-3 / t_k, 10 * 2.898e-3 / t_k])
    assert val == pytest.approx(float(total_exitance_w_m2(t_k)), rel=1e-6)


def test_planck_peak_follows_wien_law():
    lam = np.linspace(200e-9, 2000e-9, 180001)
    peak = lam[np.argmax(spectral_exitance_w_m2_m(lam, 5800.0))]
    assert peak == pytest.approx(2.897771955e-3 / 5800.0, abs=0.02e-9)


def test_planck_tails_are_finite_and_nonnegative():
    m = spectral_exitance_w_m2_m(np.array([1e-9, 100e-9, 1.0]), 3000.0)
    assert np.all(np.isfinite(m)) and np.all(m >= 0)
    # Rayleigh-Jeans limit at long wavelength: 2 pi c k T / lambda^4.
    assert m[2] == pytest.approx(2 * math.pi * C_M_S * K_B_J_K * 3000.0 / 1.0**4, rel=1e-6)


def test_photon_energy():
    assert float(photon_energy_j(550e-9)) == pytest.approx(H_J_S * C_M_S / 550e-9, rel=1e-15)
    assert float(photon_energy_j(550e-9)) == pytest.approx(3.612e-19, rel=1e-3)


# ---- QE tables ---------------------------------------------------------------------------------------------------

def test_builtin_qe_tables_load_and_are_physical():
    names = available_qe_tables()
    assert {"kaf0401e", "bsi_cmos"} <= set(names)
    for name in names:
        q = load_qe(name)
        assert np.all(np.diff(q.wavelength_nm) > 0)
        assert np.all((q.qe >= 0) & (q.qe <= 1))
        assert "Source" in q.source  # every table names where its numbers come from
    # A back-illuminated CMOS is more sensitive than a front-illuminated CCD everywhere in 400-800 nm.
    wl = np.arange(400, 801, 10)
    assert np.all(load_qe("bsi_cmos")(wl) > load_qe("kaf0401e")(wl))


def test_qe_is_zero_outside_table_and_interpolates():
    q = parse_qe_table("# s\nwavelength_nm,qe\n400,0.2\n500,0.4\n")
    assert float(q(450)) == pytest.approx(0.3)
    assert float(q(399.9)) == 0.0 and float(q(500.1)) == 0.0


@pytest.mark.parametrize("text, row, words", [
    ("wavelength_nm,qe\n400,0.2\n500,1.2\n", 3, "must be in [0, 1]"),
    ("wavelength_nm,qe\n400,-0.1\n500,0.2\n", 2, "must be in [0, 1]"),
    ("wavelength_nm,qe\n500,0.2\n400,0.3\n", 3, "strictly increasing"),
    ("wavelength_nm,qe\n400,0.2\n400,0.3\n", 3, "strictly increasing"),
    ("wavelength_nm,qe\n400,abc\n500,0.3\n", 2, "numbers"),
    ("lambda,eff\n400,0.2\n", 1, "header"),
])
def test_bad_qe_table_names_file_row_and_range(text, row, words):
    with pytest.raises(InvalidParameterError) as err:
        parse_qe_table(text, "bad.csv")
    msg = str(err.value)
    assert "bad.csv" in msg and f"row {row}" in msg and words in msg


def test_bad_qe_file_on_disk(tmp_path):
    p = tmp_path / "mine.csv"
    p.write_text("# test\nwavelength_nm,qe\n400,0.5\n450,1.5\n")
    with pytest.raises(InvalidParameterError, match=r"mine\.csv, row 4: qe = 1\.5: must be in \[0, 1\]"):
        load_qe(p)
    with pytest.raises(InvalidParameterError, match="must be one of"):
        load_qe("no_such_sensor")


# ---- temperatures ------------------------------------------------------------------------------------------------

def test_temperature_from_b_v_ballesteros():
    # Ballesteros (2012) eq. (14) at the Sun's B-V = 0.65 gives 5778 K; Vega-like B-V = 0 gives ~10,100 K.
    t = temperature_from_b_v([0.65, 0.0, np.nan])
    assert t[0] == pytest.approx(5778.4, abs=1.0)
    assert t[1] == pytest.approx(10125.2, abs=1.0)
    assert t[2] == 5800.0  # NaN colour falls back to G2
    assert np.all(np.diff(temperature_from_b_v(np.linspace(-0.4, 2.0, 50))) < 0)  # redder is cooler


def test_spectral_class_g2_is_the_papers_5800k():
    assert temperature_from_spectral_class("G2") == 5800.0
    assert temperature_from_spectral_class("g2v") == 5800.0
    with pytest.raises(InvalidParameterError, match="spectral_class"):
        temperature_from_spectral_class("X9")


# ---- the paper's chain -------------------------------------------------------------------------------------------

def test_liebe_chain_total_power():
    # Printed: (1.3 kW/m^2 x 1e-6 m^2) / 4.2e10 = 2.96e-14 W. But 1.3e-3 / 2.5**26.7 = 3.08e-14 W: the printed
    # value follows from M_V(Sun) = -26.74 (2.5**26.74 = 4.39e10). With Pogson's 10**0.4 per mag: 2.72e-14 W.
    assert 2.5**26.7 == pytest.approx(4.2e10, rel=0.005)
    assert liebe_chain_total_w_mm2() == pytest.approx(3.083e-14, rel=1e-3)
    assert liebe_chain_total_w_mm2(sun_mag_v=-26.74) == pytest.approx(2.96e-14, rel=2e-3)
    assert liebe_chain_total_w_mm2(magnitude_ratio=10**0.4) == pytest.approx(2.716e-14, rel=1e-3)
    # The liebe2002 standard reproduces the printed 2.96e-14 W/mm^2 total for a V = 0 G2 star.
    std = FLUX_STANDARDS["liebe2002"]
    lam = np.linspace(50e-9, 200e-6, 400001)
    total_w_mm2 = np.trapezoid(std.irradiance_scale(5800.0) * spectral_exitance_w_m2_m(lam, 5800.0), lam) * 1e-6
    assert total_w_mm2 == pytest.approx(2.96e-14, rel=1e-4)


def test_photons_in_400_800_nm_for_mag0_g2():
    # Fig. 8 of the paper integrated: photons/s/mm^2 reaching the focal plane from a V = 0, 5800 K star.
    n = float(band_rate_per_mm2_v0(5800.0, standard="liebe2002", photons=True))
    assert n == pytest.approx(40330.0, rel=1e-3)
    # 19,100 e- (the paper's Fig. 10 sum) therefore implies a photon-weighted mean QE of 0.474.
    assert 19100.0 / n == pytest.approx(0.4736, abs=1e-3)


def test_mag0_g2_with_kaf_qe_is_near_papers_19100():
    # Our approximate KAF-0401E table (+/-0.05 absolute) gives 20,330 e-/s/mm^2 in the paper's chain: 6 % above the
    # printed 19,100. With the physical (Bessell 1998) zero point: 19,280.
    paper = float(band_rate_per_mm2_v0(5800.0, qe="kaf0401e", standard="liebe2002"))
    phys = float(band_rate_per_mm2_v0(5800.0, qe="kaf0401e", standard="bessell1998"))
    assert paper == pytest.approx(20325.0, rel=2e-3)
    assert phys == pytest.approx(19282.0, rel=2e-3)
    assert abs(paper / 19100.0 - 1) < 0.10 and abs(phys / 19100.0 - 1) < 0.10
    bsi = float(band_rate_per_mm2_v0(5800.0, qe="bsi_cmos", standard="bessell1998"))
    assert bsi == pytest.approx(32048.0, rel=2e-3)


def test_bessell_zero_point_is_about_1000_photons_per_cm2_per_angstrom():
    # 3.631e-11 W m^-2 nm^-1 at 545 nm / (h c / 545 nm) = 9.96e7 photons s^-1 m^-2 nm^-1 = 996 s^-1 cm^-2 A^-1.
    std = FLUX_STANDARDS["bessell1998"]
    for t in (4000.0, 5800.0, 10000.0):
        e_lambda = std.irradiance_scale(t) * spectral_exitance_w_m2_m(545e-9, t) * 1e-9  # W m^-2 nm^-1
        assert e_lambda == pytest.approx(3.631e-11, rel=1e-12)
        photons_cm2_a = e_lambda / float(photon_energy_j(545e-9)) * 1e-4 * 0.1
        assert photons_cm2_a == pytest.approx(996.0, rel=2e-3)


def test_eq4_with_corrected_aperture_area():
    # Eq. (4): 19100 e-/s/mm^2 / 2.5**4 x 0.2 s x (area of a 3 cm lens). The area is pi * 15^2 = 706.86 mm^2, not the
    # printed "pi * 15 mm^2" (47.1 mm^2, which would give 4,608 e-). The corrected product is 69,125 e-; the printed
    # 69,235 is within 0.16 % of it, so only the printed area is wrong.
    assert aperture_area_mm2(30.0) == pytest.approx(math.pi * 15.0**2, rel=1e-15)
    corrected = 19100.0 / 2.5**4 * 0.2 * aperture_area_mm2(30.0)
    assert corrected == pytest.approx(69125.0, abs=1.0)
    assert 19100.0 / 2.5**4 * 0.2 * math.pi * 15.0 == pytest.approx(4608.0, abs=1.0)
    # Our chain: the same star through our KAF table, the paper's standard, and the physical one.
    paper = float(photoelectrons(4.0, aperture_diameter_mm=30, exposure_s=0.2, qe="kaf0401e", standard="liebe2002"))
    phys = float(photoelectrons(4.0, aperture_diameter_mm=30, exposure_s=0.2, qe="kaf0401e"))
    assert paper == pytest.approx(20325.4 / 2.5**4 * 0.2 * 706.858, rel=1e-3)  # 73,560 e-
    assert phys == pytest.approx(19282.1 * 10 ** (-1.6) * 0.2 * 706.858, rel=1e-3)  # 68,470 e-


def test_photoelectrons_vectorised_over_a_catalog():
    rng = np.random.default_rng(3)
    mag = rng.uniform(-1, 7, 5000)
    bv = np.round(rng.uniform(-0.3, 1.8, 5000), 3)
    e = photoelectrons(mag, b_v=bv, aperture_diameter_mm=20, exposure_s=0.1)
    assert e.shape == (5000,)
    # Element-wise equal to one star at a time.
    for i in (0, 17, 4999):
        one = float(photoelectrons(mag[i], b_v=bv[i], aperture_diameter_mm=20, exposure_s=0.1))
        assert e[i] == pytest.approx(one, rel=1e-12)
    # Pogson scaling: 5 magnitudes is exactly a factor 100.
    r = photoelectron_rate_per_mm2(np.array([0.0, 5.0]))
    assert r[0] / r[1] == pytest.approx(100.0, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(3000, 30000), st.floats(0.1, 1.0))
def test_rate_scales_with_transmission_and_photons_bound_electrons(t_k, tr):
    full = float(band_rate_per_mm2_v0(t_k))
    part = float(band_rate_per_mm2_v0(t_k, passband=Passband(transmission=tr)))
    photons = float(band_rate_per_mm2_v0(t_k, photons=True))
    assert part == pytest.approx(tr * full, rel=1e-12)
    assert 0 < full < photons


def test_wider_band_collects_more():
    narrow = float(band_rate_per_mm2_v0(5800.0, passband=Passband(400, 800)))
    wide = float(band_rate_per_mm2_v0(5800.0, passband=Passband(350, 1000)))
    assert wide > narrow


@pytest.mark.parametrize("kwargs, field", [
    ({"aperture_diameter_mm": 0.0, "exposure_s": 1.0}, "aperture_diameter_mm"),
    ({"aperture_diameter_mm": -3.0, "exposure_s": 1.0}, "aperture_diameter_mm"),
    ({"aperture_diameter_mm": 30.0, "exposure_s": 0.0}, "exposure_s"),
    ({"aperture_diameter_mm": 30.0, "exposure_s": -0.1}, "exposure_s"),
])
def test_bad_photoelectron_inputs(kwargs, field):
    with pytest.raises(InvalidParameterError, match=rf"invalid {field} = .*: must be finite and > 0"):
        photoelectrons(0.0, **kwargs)


def test_bad_passband():
    with pytest.raises(InvalidParameterError, match="passband hi_nm"):
        Passband(800, 400)
    with pytest.raises(InvalidParameterError, match="passband transmission"):
        Passband(transmission=1.5)
    with pytest.raises(InvalidParameterError, match="passband hi_nm = 1e.20: must be at most 1,000,000 steps"):
        Passband(400, 1e20)  # its integration grid would not fit in memory (hostile suite)
    with pytest.raises(InvalidParameterError, match="flux_standard"):
        band_rate_per_mm2_v0(5800.0, standard="vega")


def test_spectral_influx_stages_integrate_to_the_chain() -> None:
    """Figs. 6-10: the paper's standard puts 2.96e-14 W/mm^2 in the whole black body of a V = 0 G2 star (Fig. 6);
    the photon and photoelectron stages integrate to band_rate_per_mm2_v0; a bad stage is named."""
    from startrack.errors import InvalidParameterError
    from startrack.radiometry import G2_TEMPERATURE_K, band_rate_per_mm2_v0, spectral_influx

    wl = np.linspace(50.0, 100000.0, 400001)
    sky = np.trapezoid(spectral_influx(G2_TEMPERATURE_K, wl, "sky_power", standard="liebe2002"), wl * 1e-9) * 1e-6
    assert abs(sky / 2.96e-14 - 1) < 2e-3
    band = np.linspace(400.0, 800.0, 4001)
    for stage, photons in (("focal_photons", True), ("electrons", False)):
        got = np.trapezoid(spectral_influx(G2_TEMPERATURE_K, band, stage), band * 1e-9) * 1e-6
        want = float(band_rate_per_mm2_v0(G2_TEMPERATURE_K, photons=photons))
        assert abs(got / want - 1) < 1e-3, stage
    with pytest.raises(InvalidParameterError, match="stage"):
        spectral_influx(G2_TEMPERATURE_K, band, "photons")
