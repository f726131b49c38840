"""Design calculations: threshold, brightest-pixel fractions, limiting magnitude, star counts, NEA, the budget.

The paper's examples are pinned where they follow and corrected where they do not (derivations in comments and
in docs/design.md).
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from startrack._core import Camera, Catalog, quaternion_from_pointing
from startrack.catalog.compile import encode_catalog
from startrack.cli.main import main
from startrack.design import SensorDesign, design_budget, sensor_design_from_toml
from startrack.design import nea, star_counts, threshold
from startrack.design.centroid import centroid_crlb_px, centroid_noise_approx_px
from startrack.errors import InvalidParameterError

ARCSEC = math.pi / (180 * 3600)


# ---- threshold ---------------------------------------------------------------------------------------------------

def test_threshold_from_synthetic_dark_frame():
    rng = np.random.default_rng(20020101)
    bias, dark_e, read_e, gain = 100.0, 40.0, 8.0, 2.0
    e = rng.poisson(dark_e, (1024, 1024)) + rng.normal(0.0, read_e, (1024, 1024))
    frame = bias + e / gain
    thr = threshold.threshold_from_dark_frame(frame)
    sigma_true = math.sqrt(dark_e + read_e**2) / gain  # 5.39 DN
    assert thr.mean == pytest.approx(bias + dark_e / gain, abs=0.02)  # DN
    assert thr.sigma == pytest.approx(sigma_true, rel=0.01)
    assert thr.level == pytest.approx(thr.mean + 5 * thr.sigma, abs=1e-12)
    # The frame's own false crossings match n Q(5) in expectation (Poisson sd ~0.5 for 1 Mpx): 0.30 expected.
    assert threshold.expected_false_crossings(frame.size) == pytest.approx(0.3006, abs=1e-3)


def test_background_noise_model_matches_simulated_frame():
    rng = np.random.default_rng(7)
    t = 0.5
    noise = threshold.background_noise(read_noise_e=5.0, dark_current_e_per_s=100.0, exposure_s=t,
                                       dsnu_e_per_s=10.0)
    dark_map = rng.normal(100.0, 10.0, (512, 512)) * t  # DSNU: a fixed pattern of dark rates
    frame = rng.poisson(np.clip(dark_map, 0, None)) + rng.normal(0, 5.0, dark_map.shape)
    assert noise.mean_e == pytest.approx(50.0)
    assert noise.sigma_e == pytest.approx(math.sqrt(25 + 50 + 25), rel=1e-12)
    assert frame.std() == pytest.approx(noise.sigma_e, rel=0.01)


def test_false_crossing_probability():
    assert threshold.false_crossing_probability(5.0) == pytest.approx(2.8665e-7, rel=1e-4)
    assert threshold.expected_false_crossings(512 * 512) == pytest.approx(0.07514, rel=1e-3)
    # Simulated Gaussian frame: the count of crossings at k = 3 agrees with n Q(3) within 5 %.
    rng = np.random.default_rng(1)
    x = rng.standard_normal(4_000_000)
    assert np.count_nonzero(x > 3.0) == pytest.approx(threshold.expected_false_crossings(x.size, 3.0), rel=0.05)


def test_footnotes_6_and_7_brightest_pixel_fractions():
    # Footnote 6 (sigma 0.5 px, centred): erf(0.5 / (sqrt 2 * 0.5))^2 = erf(0.7071)^2 = 0.6827^2 = 46.6 %, not the
    # printed 29.4 %. Footnote 7 (sigma 1 px, on a corner): (erf(1 / sqrt 2) / 2)^2 = 0.3413^2 = 11.65 %, not 12.7 %.
    assert threshold.peak_fraction_max(0.5) == pytest.approx(0.46606, abs=1e-5)
    assert threshold.peak_fraction_min(1.0) == pytest.approx(0.11652, abs=1e-5)
    # Direct 2-D quadrature of the normalised Gaussian over the pixel.
    for s, (x0, y0) in ((0.5, (0.5, 0.5)), (1.0, (0.0, 0.0)), (0.7, (0.2, 0.9))):
        g = lambda y, x: math.exp(-((x - x0) ** 2 + (y - y0) ** 2) / (2 * s * s)) / (2 * math.pi * s * s)  # noqa
        val, _ = integrate.dblquad(g, 0, 1, 0, 1, epsabs=1e-12)
        assert float(threshold.pixel_fraction(s, x0, y0)) == pytest.approx(val, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.2, 3.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_corner_is_the_worst_phase_and_centre_the_best(s, u, v):
    f = float(threshold.pixel_fraction(s, u, v))
    assert threshold.peak_fraction_min(s) - 1e-15 <= f <= threshold.peak_fraction_max(s) + 1e-15


def test_min_detectable_signal_and_limiting_magnitude():
    # Eq. (5) corrected: S f_min >= k sigma  =>  S_min = k sigma / f_min. sigma 10 e-, PSF 1 px: 5*10/0.11652 = 429 e-.
    s_min = threshold.min_detectable_signal_e(10.0, 1.0)
    assert s_min == pytest.approx(50.0 / 0.116516, rel=1e-5)
    assert threshold.limiting_magnitude(s_min, s_min * 100.0) == pytest.approx(5.0, abs=1e-12)
    assert threshold.limiting_magnitude(1.0, 2.5**3, magnitude_ratio=2.5) == pytest.approx(3.0, abs=1e-12)
    with pytest.raises(InvalidParameterError, match="sigma_pixel_e"):
        threshold.min_detectable_signal_e(0.0, 1.0)
    with pytest.raises(InvalidParameterError, match="phase_x"):
        threshold.pixel_fraction(1.0, 1.5, 0.5)


# ---- star counts -------------------------------------------------------------------------------------------------

def test_eq8_example_six_point_two_stars():
    # 6.57 e^(1.08*5) (1 - cos 7.5 deg)/2 = 1454.8 x 0.0042776 = 6.22: the printed 6.2 follows (circular FOV).
    assert star_counts.mean_stars_in_fov(5.0, 15.0) == pytest.approx(6.2223, abs=1e-3)
    # A square 15 x 15 deg FOV (the eq. (13) example's 512 x 512 sensor) holds 7.89 stars.
    sq = float(star_counts.stars_brighter_than(5.0)) * star_counts.sky_fraction_rectangular(15.0, 15.0)
    assert sq == pytest.approx(7.889, abs=2e-3)


def test_sky_fractions():
    assert star_counts.sky_fraction_circular(360.0) == pytest.approx(1.0)
    assert star_counts.sky_fraction_circular(180.0) == pytest.approx(0.5)
    assert star_counts.sky_fraction_rectangular(90.0, 90.0) == pytest.approx(1 / 6, rel=1e-12)  # cube face
    with pytest.raises(InvalidParameterError, match="fov_deg"):
        star_counts.sky_fraction_circular(0.0)


def test_fig11_example_does_not_follow_from_eq8():
    # Fig. 11 text: 10 deg FOV, M_V = 4 -> "more than 1 star 87 % of the time". Eq. (8) gives a mean of 0.94 stars;
    # Poisson P(N >= 2) = 0.24 and P(N >= 1) = 0.61: neither is 87 % (the real sky is less uniform, not more).
    n = star_counts.mean_stars_in_fov(4.0, 10.0)
    assert n == pytest.approx(0.940, abs=2e-3)
    assert star_counts.poisson_coverage(n, 2) == pytest.approx(0.242, abs=2e-3)
    assert star_counts.poisson_coverage(n, 1) == pytest.approx(0.609, abs=2e-3)


def test_fibonacci_grid_is_uniform():
    b = star_counts.fibonacci_sphere(10000)
    assert np.allclose(np.linalg.norm(b, axis=1), 1.0, atol=1e-12)
    assert np.abs(b.mean(axis=0)).max() < 1e-3
    # Fraction of grid points in a 30-deg cap equals the cap's area fraction.
    cap = np.mean(b @ np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]) >= math.cos(math.radians(30)))
    assert cap == pytest.approx(star_counts.sky_fraction_circular(60.0), abs=2e-3)


def _uniform_catalog(n, seed):
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, rng.uniform(0.0, 8.0, n)


def _catalog(v, m, b_v=None):
    """A synthetic onboard catalog (the Rust reader and spatial index) from unit vectors and V magnitudes."""
    n = len(m)
    data = encode_catalog(hip=np.arange(1, n + 1), v_icrs=v, mag_v=m, mag_hp=m,
                          b_v=np.full(n, 0.65) if b_v is None else b_v, v_i=np.zeros(n), mag_limit_v=float(np.max(m)),
                          epoch_jyear=2000.0, source="synthetic uniform", v_transform="none", source_star_count=n)
    return Catalog.from_bytes(data)


def _square_camera(fov_deg, pixels=1024):
    return Camera.from_fov(pixels, pixels, fov_deg)


def test_catalog_statistics_on_uniform_synthetic_catalog():
    # 40,000 stars uniform in V over [0, 8]: ~20,000 brighter than 4 on the whole sky; a 15 x 15 deg field holds
    # 20000 * 4 asin(sin^2 7.5 deg) / 4 pi = 20000 * 0.005432 = 109 on average (all pointings have >= 4 stars).
    v, m = _uniform_catalog(40000, 11)
    cat = _catalog(v, m)
    mag = cat.mag_v  # float32 in the file
    stats = star_counts.catalog_fov_statistics(cat, _square_camera(15.0), detectable=mag <= 4.0, n_pointings=4000)
    expected = np.count_nonzero(mag <= 4.0) * star_counts.sky_fraction_rectangular(15.0, 15.0)
    assert stats.mean == pytest.approx(expected, rel=0.02)
    assert stats.counts.shape == (4000,) and stats.fraction_ge4 == 1.0
    # Sparse case: mean ~2 stars; coverage close to Poisson.
    stats = star_counts.catalog_fov_statistics(cat, _square_camera(10.0), detectable=mag <= 0.5, n_pointings=6000)
    mean_expected = np.count_nonzero(mag <= 0.5) * star_counts.sky_fraction_rectangular(10.0, 10.0)
    assert stats.mean == pytest.approx(mean_expected, rel=0.05)
    for j in (1, 2, 3, 4):
        assert stats.fraction_at_least[j] == pytest.approx(star_counts.poisson_coverage(mean_expected, j), abs=0.03)


def test_catalog_statistics_rectangular_fov_and_every_star():
    v, m = _uniform_catalog(60000, 5)
    cam = Camera.from_fov(2000, 1000, 20.0)  # 20 x 10.1 deg
    stats = star_counts.catalog_fov_statistics(_catalog(v, m), cam, n_pointings=3000)
    expected = 60000 * star_counts.sky_fraction_rectangular(cam.fov_x_deg, cam.fov_y_deg)
    assert stats.mean == pytest.approx(expected, rel=0.02)
    # The count of one pointing is exactly the core's field query.
    b, roll = star_counts.fov_pointings(3000)
    ra, dec = math.degrees(math.atan2(b[7, 1], b[7, 0])), math.degrees(math.asin(b[7, 2]))
    q = quaternion_from_pointing(ra, dec, math.degrees(roll[7]))
    assert stats.counts[7] == len(_catalog(v, m).stars_in_field(cam, q))


def test_catalog_statistics_bad_shapes():
    v, m = _uniform_catalog(100, 1)
    with pytest.raises(InvalidParameterError, match="detectable shape"):
        star_counts.catalog_fov_statistics(_catalog(v, m), _square_camera(10.0), detectable=np.ones(3, bool))


# ---- NEA ---------------------------------------------------------------------------------------------------------

def test_eq14_mean_distance_with_normalisation():
    # (1/N^2) int int sqrt(x^2+y^2) over [-N/2, N/2]^2 = N (sqrt 2 + ln(1 + sqrt 2)) / 6 = 0.382598 N (printed
    # "0.3825 N" without the 1/N^2; the bare integral is 0.3826 N^3).
    n = 512.0
    val, _ = integrate.dblquad(lambda y, x: math.hypot(x, y), -n / 2, n / 2, -n / 2, n / 2, epsabs=1e-6)
    assert val / n**2 == pytest.approx(0.382598 * n, rel=1e-6)
    assert nea.mean_distance_from_centre_px(n) == pytest.approx(val / n**2, rel=1e-9)
    assert nea.eq14_as_printed(n) == pytest.approx(val, rel=1e-9)
    assert nea.MEAN_DISTANCE_SQUARE == pytest.approx(0.3825978582, abs=1e-10)
    # Rectangle closed form vs quadrature, and the rms lever arm N / sqrt 6.
    val, _ = integrate.dblquad(lambda y, x: math.hypot(x, y), -384, 384, -256, 256, epsabs=1e-6)
    assert nea.mean_distance_from_centre_px(768, 512) == pytest.approx(val / (768 * 512), rel=1e-9)
    val2, _ = integrate.dblquad(lambda y, x: x * x + y * y, -n / 2, n / 2, -n / 2, n / 2)
    assert nea.rms_distance_from_centre_px(n) == pytest.approx(math.sqrt(val2 / n**2), rel=1e-9)


def test_eq13_and_eq17_examples():
    # Eq. (13): 15 deg x 0.1 px / (512 px sqrt 20) = 6.55e-4 deg = 2.358 arcsec (printed 2.3, i.e. truncated).
    e12 = nea.nea_cross_boresight_rad(math.radians(15.0), 0.1, 512, 20)
    assert e12 / ARCSEC == pytest.approx(2.3584, abs=1e-3)
    # Eq. (17): atan(0.1 / (0.3826 x 512)) / sqrt 20 = 23.54 arcsec (printed 23, truncated; 0.3825 gives 23.55).
    e16 = nea.nea_roll_rad(0.1, 512, 20)
    assert e16 / ARCSEC == pytest.approx(23.545, abs=2e-3)
    assert math.atan(0.1 / (0.3825 * 512)) / math.sqrt(20) / ARCSEC == pytest.approx(23.551, abs=2e-3)
    # Least-squares lever arm (rms distance N/sqrt 6): 22.07 arcsec. The roll/cross ratio is ~10, inside the
    # paper's "6-16 times".
    lsq = nea.nea_roll_rad(0.1, 512, 20, lever="rms")
    assert lsq / ARCSEC == pytest.approx(22.066, abs=2e-3)
    assert 6 < e16 / e12 < 16


def test_roll_nea_monte_carlo_least_squares():
    # N stars uniform on the plane, tangential errors E px: the least-squares roll estimate's scatter matches
    # E / (r_rms sqrt N) (the "rms" lever), 6 % below eq. (16)'s mean-distance value.
    rng = np.random.default_rng(42)
    n_pix, n_star, e = 512, 20, 0.1
    est = []
    for _ in range(4000):
        p = rng.uniform(-n_pix / 2, n_pix / 2, (n_star, 2))
        d = rng.normal(0.0, e, (n_star, 2))
        r2 = np.sum(p * p, axis=1)
        # small-angle roll from cross product of position and displacement
        est.append(np.sum(p[:, 0] * d[:, 1] - p[:, 1] * d[:, 0]) / np.sum(r2))
    expected = e / math.sqrt(np.mean([1.0]) * n_star) / nea.rms_distance_from_centre_px(n_pix)
    # The average of 1/sum(r^2) is slightly above 1/(n <r^2>): allow 5 %.
    assert np.std(est) == pytest.approx(expected, rel=0.05)


# ---- centroid noise ----------------------------------------------------------------------------------------------

def test_centroid_crlb_photon_limited_matches_closed_form():
    # Photon-only, well-sampled Gaussian: var = (s^2 + 1/12) / N.
    for s in (0.5, 1.0, 2.0):
        assert centroid_crlb_px(1e4, s, 0.0) == pytest.approx(math.sqrt((s * s + 1 / 12) / 1e4), rel=2e-3)
    # Background only increases it, and the closed form is a lower estimate with background.
    assert centroid_crlb_px(1e3, 1.0, 10.0) > centroid_crlb_px(1e3, 1.0, 0.0)
    assert centroid_noise_approx_px(1e3, 1.0, 10.0) < centroid_crlb_px(1e3, 1.0, 10.0)


# ---- budget ------------------------------------------------------------------------------------------------------

def test_budget_papers_nea_example():
    b = design_budget(SensorDesign(fov_deg=15.0, pixels_x=512), centroid_noise_px=0.1, n_stars=20)
    assert b.nea_cross_boresight_arcsec == pytest.approx(2.3584, abs=1e-3)
    assert b.nea_roll_arcsec == pytest.approx(23.545, abs=2e-3)
    assert b.n_stars_source == "given"


def test_budget_consistency():
    s = SensorDesign()
    b = design_budget(s)
    # The limiting magnitude's signal equals k sigma / f_min, and the threshold is mean + k sigma.
    assert b.mag0_signal_e * 10 ** (-0.4 * b.limiting_magnitude) == pytest.approx(b.min_signal_e, rel=1e-9)
    assert b.min_signal_e * b.peak_fraction_min == pytest.approx(5 * b.background_sigma_e, rel=1e-12)
    assert b.threshold_e == pytest.approx(b.background_mean_e + 5 * b.background_sigma_e)
    assert b.mag0_signal_e == pytest.approx(b.mag0_rate_e_per_s_per_mm2 * math.pi * 15**2 * 0.2, rel=1e-12)
    assert b.saturation_magnitude < b.limiting_magnitude
    assert b.centroid_noise_mean_px < b.centroid_noise_limit_px
    # A bigger aperture goes deeper by 5 log10(D2/D1) magnitudes.
    b2 = design_budget(SensorDesign(aperture_diameter_mm=60.0))
    assert b2.limiting_magnitude - b.limiting_magnitude == pytest.approx(5 * math.log10(2), abs=1e-9)


def test_budget_with_synthetic_catalog():
    v, m = _uniform_catalog(30000, 2)
    s = SensorDesign(read_noise_e=200.0)  # a noisy sensor so that the limit falls inside the catalog's range
    cat = _catalog(v, m, b_v=np.full(m.shape, 0.65))  # B-V 0.65: 5778 K, almost the 5800 K reference
    b = design_budget(s, catalog=cat, n_pointings=2000)
    assert b.mean_stars_catalog is not None and b.n_stars_source == "catalog mean"
    assert b.catalog_mag_limit_v == pytest.approx(float(np.float32(m.max())))
    expected = np.count_nonzero(m <= b.limiting_magnitude) * star_counts.sky_fraction_rectangular(15.0, 15.0)
    assert b.mean_stars_catalog == pytest.approx(expected, rel=0.03)
    assert 0.0 <= b.sky_fraction_ge4 <= b.sky_fraction_ge3 <= 1.0
    # With colours: a red star (B-V 1.5) is brighter in this 400-800 nm CCD band than a G2 star of the same V.
    b_red = design_budget(s, catalog=_catalog(v, m, b_v=np.full(m.shape, 1.5)), n_pointings=2000)
    assert b_red.mean_stars_catalog > b.mean_stars_catalog


@pytest.mark.parametrize("field, value, words", [
    ("exposure_s", 0.0, "finite and > 0"),
    ("exposure_s", -1.0, "finite and > 0"),
    ("aperture_diameter_mm", 0.0, "finite and > 0"),
    ("aperture_diameter_mm", -30.0, "finite and > 0"),
    ("pixel_pitch_um", 0.0, "finite and > 0"),
    ("pixel_pitch_um", float("nan"), "finite and > 0"),
    ("psf_sigma_px", 0.0, "must be in (0, 4.83333]"),
    ("psf_sigma_px", 1e20, "must be in (0, 4.83333]"),
    ("adc_bits", 40, "an integer in [1, 32]"),
    ("pixels_x", 0, "an integer in"),
    ("fov_deg", 190.0, "in (0, 180)"),
    ("transmission", 1.2, "in (0, 1]"),
    ("read_noise_e", -1.0, "finite and >= 0"),
    ("qe_table", "nope", "must be one of"),
    ("flux_standard", "vega", "one of"),
])
def test_sensor_design_rejects_bad_fields(field, value, words):
    with pytest.raises(InvalidParameterError) as err:
        SensorDesign(**{field: value})
    assert words in str(err.value)
    assert field in str(err.value) or field == "qe_table"


def test_sensor_design_fov_or_focal_length():
    s = SensorDesign(fov_deg=None, focal_length_mm=50.0, pixels_x=1024, pixel_pitch_um=5.5)
    assert math.degrees(s.fov_x_rad) == pytest.approx(2 * math.degrees(math.atan(1024 * 5.5e-3 / 2 / 50)), rel=1e-12)
    with pytest.raises(InvalidParameterError, match="exactly one"):
        SensorDesign(fov_deg=10.0, focal_length_mm=50.0)


def test_sensor_design_from_toml():
    doc = {
        "sensor": {"width_px": 1280, "height_px": 1024, "pixel_pitch_um": 4.8},
        "optics": {"focal_length_mm": 50.0, "aperture_diameter_mm": 25.0, "passband_nm": [450, 850]},
        "detector": {"read_noise_e": 3.0, "qe_table": "bsi_cmos", "sky_e_per_px_s": 4.0},
        "exposure": {"exposure_s": 0.05},
        "design": {"k_sigma": 6.0},
        "other": {"ignored": True},
    }
    s = sensor_design_from_toml(doc)
    assert (s.pixels_x, s.rows, s.fov_deg, s.focal_length_mm) == (1280, 1024, None, pytest.approx(50.0))
    assert (s.passband_lo_nm, s.passband_hi_nm, s.qe_table, s.k_sigma) == (450, 850, "bsi_cmos", 6.0)
    assert (s.exposure_s, s.read_noise_e, s.sky_e_per_px_per_s) == (0.05, 3.0, 4.0)
    assert sensor_design_from_toml(doc, exposure_s=0.1).exposure_s == 0.1
    bad = {**doc, "exposure": {"exposure_s": 0}}
    with pytest.raises(InvalidParameterError, match=r"\[exposure\] exposure_s: invalid exposure_s = 0"):
        sensor_design_from_toml(bad, source="cam.toml")
    with pytest.raises(InvalidParameterError, match=r"\[optics\] passband_nm"):
        sensor_design_from_toml({**doc, "optics": {**doc["optics"], "passband_nm": [400]}})
    with pytest.raises(InvalidParameterError, match=r"unknown key \[detector\] read_nosie_e"):
        sensor_design_from_toml({**doc, "detector": {"read_nosie_e": 3.0}})


# ---- CLI ---------------------------------------------------------------------------------------------------------

def test_cli_design_table_and_json(capsys, tmp_path):
    assert main(["design", "--centroid-noise-px", "0.1", "--n-stars", "20"]) == 0
    out = capsys.readouterr().out
    assert "NEA cross-boresight, eq. (12)" in out and "2.358" in out and "23.54" in out
    cam = tmp_path / "cam.toml"
    cam.write_text('[sensor]\nwidth_px = 1024\nheight_px = 768\npixel_pitch_um = 5.0\n'
                   '[optics]\nfocal_length_mm = 14.0\naperture_diameter_mm = 20.0\n')
    assert main(["design", "--camera", str(cam), "--exposure-s", "0.1", "--n-pointings", "500", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sensor"]["pixels_x"] == 1024 and d["sensor"]["exposure_s"] == 0.1
    assert d["fov_x_deg"] == pytest.approx(2 * math.degrees(math.atan(512 * 5e-3 / 14.0)))
    assert d["limiting_magnitude"] > 0 and d["mean_stars_catalog"] > 0


def test_cli_design_bad_input_is_one_line(capsys):
    assert main(["design", "--exposure-s", "0"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "startrack: error: invalid exposure_s = 0.0: must be finite and > 0"
