"""Star detection and centroiding through the Python API, image reading, the ``startrack detect`` command, and
the real night-sky frames in ``shared/data/sky-images`` (skipped where absent)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import erf

from startrack import _core
from startrack.cli.main import main
from startrack.errors import ImageFileError, InvalidParameterError, ShapeError
from startrack.io.images import GREY_WEIGHTS, load_image, read_image, to_grey

def _find_sky() -> Path:
    """``shared/data/sky-images`` beside the repository (``parents[2]`` from here), or beside any ancestor (a
    worktree sits one level deeper)."""
    for parent in Path(__file__).resolve().parents[1:]:
        cand = parent / "shared/data/sky-images"
        if cand.is_dir():
            return cand
    return Path(__file__).resolve().parents[2] / "shared/data/sky-images"


SKY = _find_sky()


def _frac(e0: np.ndarray, mu: float, s: float) -> np.ndarray:
    k = 1.0 / (s * np.sqrt(2.0))
    return 0.5 * (erf((e0 + 1.0 - mu) * k) - erf((e0 - mu) * k))


def render(w: int, h: int, bg: float, stars: list[tuple[float, float, float, float]]) -> np.ndarray:
    """Noise-free frame (rows, columns): background + pixel-integrated Gaussians (x, y, flux, sigma)."""
    img = np.full((h, w), bg, dtype=np.float64)
    cols, rows = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    for x, y, f, s in stars:
        img += f * np.outer(_frac(rows, y, s), _frac(cols, x, s))
    return img


def random_field(rng: np.random.Generator, w: int, h: int, n: int, sigma: float = 1.0, margin: float = 10.0):
    stars: list[tuple[float, float, float, float]] = []
    while len(stars) < n:
        x, y = rng.uniform(margin, w - margin), rng.uniform(margin, h - margin)
        if all(np.hypot(x - a, y - b) > 14 for a, b, _, _ in stars):
            stars.append((x, y, float(10 ** rng.uniform(3.5, 5.0)), sigma))
    return stars


def noisy(model: np.ndarray, rng: np.random.Generator, read_noise: float = 3.0) -> np.ndarray:
    return rng.poisson(model).astype(np.float64) + rng.normal(0.0, read_noise, model.shape)


@pytest.fixture(scope="module")
def field():
    rng = np.random.default_rng(1)
    stars = random_field(rng, 256, 200, 20)
    return stars, noisy(render(256, 200, 100.0, stars), rng)


def _match(det, stars, tol=0.5):
    xy = det.xy_px
    out = []
    for x, y, _, _ in stars:
        d = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
        out.append(int((d < tol).sum()))
    return np.array(out)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_every_star_found_once_in_every_dtype(field, dtype):
    stars, img = field
    scale = 255.0 / img.max() if dtype == np.uint8 else 1.0
    a = np.clip(np.round(img * scale), 0, np.iinfo(dtype).max).astype(dtype) if dtype in (np.uint8, np.uint16) else (img * scale).astype(dtype)
    det = _core.detect_stars(a, centroid="fit")
    assert det.status == "ok" and det.usable
    found = _match(det, stars, tol=1.0)
    # 8-bit quantisation loses the faintest; 16-bit/float find all, each once.
    if dtype == np.uint8:
        assert (found <= 1).all() and found.sum() >= 12
    else:
        assert (found == 1).all(), found
        assert len(det) == len(stars)
    assert np.all(np.diff(det.flux_dn) <= 0)
    assert det.x_px.dtype == np.float64 and det.flags.dtype == np.uint32
    assert det.threshold_dn == pytest.approx(det.background_dn + 5.0 * det.sigma_dn)


def test_positions_and_uncertainties_against_truth(field):
    stars, img = field
    det = _core.detect_stars(img, centroid="fit", gain_e_per_dn=1.0)
    xy = det.xy_px
    errs, sig = [], []
    for x, y, _, _ in stars:
        k = int(np.argmin(np.hypot(xy[:, 0] - x, xy[:, 1] - y)))
        errs.append([xy[k, 0] - x, xy[k, 1] - y])
        sig.append(det.sigma_px[k])
    errs, sig = np.array(errs), np.array(sig)
    # Normalised errors have unit scatter when the uncertainties are right.
    z = errs / sig[:, None]
    assert 0.6 < z.std() < 1.5, z.std()
    assert np.abs(errs).max() < 0.1
    assert np.allclose(det.flux_e, det.flux_dn)


def test_noncontiguous_and_offset_input_give_the_same_stars(field):
    _, img = field
    a = _core.detect_stars(img)
    big = np.zeros((img.shape[0], img.shape[1] * 2))
    big[:, ::2] = img
    b = _core.detect_stars(big[:, ::2])
    np.testing.assert_allclose(a.xy_px, b.xy_px, atol=1e-12)
    c = _core.detect_stars(img + 1000.0)
    np.testing.assert_allclose(a.xy_px, c.xy_px, atol=1e-6)


def test_hot_pixel_cosmic_ray_rejected_and_saturated_flagged():
    rng = np.random.default_rng(3)
    stars = [(40.3, 40.6, 5e6, 1.2), (90.5, 30.2, 2e4, 1.0)]
    img = noisy(render(128, 96, 100.0, stars), rng)
    img[70, 20] = 3000.0
    for k in range(6):
        img[80 - k, 100 + k] = 4000.0
    img = np.clip(img, 0, 65535).astype(np.uint16)
    det = _core.detect_stars(img)
    assert len(det) == 2
    assert det.flags[0] & _core.FLAG_SATURATED and not det.flags[1] & _core.FLAG_SATURATED
    assert det.rejected_counts["hot_pixel"] == 1 and det.rejected_counts["cosmic_ray"] == 1
    k = det.rejected_reason.index("hot_pixel")
    assert (det.rejected_x_px[k], det.rejected_y_px[k]) == (20.5, 70.5)


@pytest.mark.parametrize(
    ("image", "status"),
    [
        (np.zeros((1, 1), np.uint16), "too_small"),
        (np.zeros((64, 64), np.uint16), "blank"),
        (np.full((64, 64), 65535, np.uint16), "saturated"),
        (np.full((64, 64), 255, np.uint8), "saturated"),
        (np.full((64, 64), np.nan, np.float32), "non_finite"),
    ],
)
def test_unusable_frames_are_outcomes(image, status):
    det = _core.detect_stars(image)
    assert det.status == status and len(det) == 0 and not det.usable


def test_too_many_crossings_is_an_outcome():
    rng = np.random.default_rng(4)
    img = rng.integers(100, 106, size=(1024, 1024)).astype(np.uint16)
    img[::3, ::3] = 5000  # 116 k single-pixel crossings
    t0 = time.perf_counter()
    det = _core.detect_stars(img)
    assert det.status == "too_many_crossings" and len(det) == 0
    assert time.perf_counter() - t0 < 30.0  # generous: a hang guard, not a benchmark


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(InvalidParameterError, match="dtype"):
        _core.detect_stars(np.zeros((10, 10), np.int32))
    with pytest.raises(InvalidParameterError, match="dtype"):
        _core.detect_stars(np.zeros((10, 10), np.complex64))
    with pytest.raises(ShapeError, match="2-D"):
        _core.detect_stars(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ShapeError, match="empty"):
        _core.detect_stars(np.zeros((0, 5), np.uint16))
    with pytest.raises(InvalidParameterError, match="numpy array"):
        _core.detect_stars([[1, 2], [3, 4]])  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="k_sigma"):
        _core.detect_stars(np.zeros((10, 10), np.uint8), k_sigma=0.0)
    with pytest.raises(InvalidParameterError, match="centroid"):
        _core.detect_stars(np.zeros((10, 10), np.uint8), centroid="peak")
    with pytest.raises(InvalidParameterError, match="roi_px"):
        _core.detect_stars(np.zeros((10, 10), np.uint8), roi_px=4)


def test_windows_read_only_inside(field):
    stars, img = field
    centres = np.array([[x + 0.6, y - 0.7] for x, y, _, _ in stars])
    clean = _core.centroid_windows(img.astype(np.float32), centres, centroid="fit")
    poisoned = np.full_like(img, np.nan, dtype=np.float32)
    for cx, cy in centres:
        i, j = int(np.floor(cx)) - 4, int(np.floor(cy)) - 4
        poisoned[max(j, 0): j + 9, max(i, 0): i + 9] = img[max(j, 0): j + 9, max(i, 0): i + 9]
    p = _core.centroid_windows(poisoned, centres, centroid="fit")
    np.testing.assert_array_equal(clean.x_px, p.x_px)
    np.testing.assert_array_equal(clean.y_px, p.y_px)
    assert all(s == "measured" for s in clean.status)
    truth = np.array([[x, y] for x, y, _, _ in stars])
    assert np.abs(np.c_[clean.x_px, clean.y_px] - truth).max() < 0.1
    rects = np.c_[np.floor(centres) - 4, np.full((len(stars), 2), 9.0)]
    r = _core.centroid_windows(img, rects, centroid="fit")
    np.testing.assert_allclose(r.x_px, clean.x_px, atol=1e-6)
    far = _core.centroid_windows(img, np.array([[5000.0, 5000.0]]))
    assert far.status == ["outside_frame"] and not far.measured[0] and np.isnan(far.x_px[0])
    with pytest.raises(ShapeError):
        _core.centroid_windows(img, np.zeros((3, 3)))


@settings(max_examples=40, deadline=None)
@given(x=st.floats(7.0, 8.0), y=st.floats(7.0, 8.0), sigma=st.floats(0.7, 1.6))
def test_fit_recovers_noise_free_positions(x, y, sigma):
    stamp = _core.render_gaussian_stamp(15, 15, x, y, sigma, 1e5, 10.0)
    # The stamp renderer and this test's own erf agree.
    np.testing.assert_allclose(stamp, render(15, 15, 10.0, [(x, y, 1e5, sigma)]), rtol=1e-9, atol=1e-9)
    r = _core.centroid_stamps(stamp[None], centroid="fit", sigma_dn=1.0, roi_px=11)
    assert abs(r.x_px[0] - x) < 0.01 and abs(r.y_px[0] - y) < 0.01


def _mc_rms(method: str, sigma: float, flux: float, read_noise: float, trials: int, seed: int, **kw) -> float:
    rng = np.random.default_rng(seed)
    n = 15
    xs = 7.0 + rng.uniform(0, 1, trials)
    ys = 7.0 + rng.uniform(0, 1, trials)
    stamps = np.stack([_core.render_gaussian_stamp(n, n, x, y, sigma, flux) for x, y in zip(xs, ys)])
    stamps = rng.poisson(stamps) + rng.normal(0, read_noise, stamps.shape)
    r = _core.centroid_stamps(
        stamps, centroid=method, background_dn=0.0, sigma_dn=max(read_noise, 0.5), gain_e_per_dn=1.0, **kw
    )
    ok = r.measured
    e = np.r_[r.x_px[ok] - xs[ok], r.y_px[ok] - ys[ok]]
    return float(np.sqrt(np.mean(e**2)))


@pytest.mark.parametrize(("sigma", "flux", "read_noise"), [(1.0, 1e4, 0.0), (1.0, 1e5, 100.0), (1.5, 3e4, 10.0), (0.7, 1e4, 0.0)])
def test_fit_is_within_1p2_of_the_cramer_rao_bound(sigma, flux, read_noise):
    rms = _mc_rms("fit", sigma, flux, read_noise, 400, seed=int(flux) + int(10 * sigma), fit_background=False)
    bound = _core.centroid_crlb(sigma, flux, read_noise_e=read_noise, stamp_px=9)
    assert rms < 1.2 * bound, (rms, bound)
    assert rms > 0.85 * bound, (rms, bound)  # nothing beats the bound by much (finite trials)


def test_roi_is_worse_than_fit_with_read_noise():
    # The paper's ROI moments collect the read noise of every interior pixel.
    roi = _mc_rms("roi", 1.0, 1e5, 100.0, 300, seed=5)
    fit = _mc_rms("fit", 1.0, 1e5, 100.0, 300, seed=5, fit_background=False)
    assert roi > 1.5 * fit


def test_crlb_limits():
    # Photon limit ~ sqrt(s^2 + 1/12) / sqrt(N); read-noise limit grows as 1/N.
    b = _core.centroid_crlb(1.5, 1e6, stamp_px=15)
    assert b == pytest.approx(np.sqrt(1.5**2 + 1 / 12) / 1e3, rel=0.05)
    assert _core.centroid_crlb(1.0, 1e3, read_noise_e=100.0) == pytest.approx(
        10 * _core.centroid_crlb(1.0, 1e4, read_noise_e=100.0), rel=0.1
    )
    with pytest.raises(InvalidParameterError):
        _core.centroid_crlb(-1.0, 1e3)


@pytest.mark.parametrize("method", ["roi", "iwc"])
def test_scurve_correction_removes_the_bias_at_half_a_pixel(method):
    sc = _core.SCurve.calibrate_gaussian(0.5, centroid=method, roi_px=9, n_grid=16, harmonics=5)
    xs = 4.0 + (np.arange(37) + 0.37) / 37
    stamps = np.stack([_core.render_gaussian_stamp(9, 9, x, 4.5, 0.5, 1e5) for x in xs])
    r = _core.centroid_stamps(stamps, centroid=method, sigma_dn=1.0, background_dn=0.0)
    raw = r.x_px - xs
    corrected = sc.correct(np.c_[r.x_px, r.y_px])[:, 0] - xs
    assert np.abs(corrected).max() < 0.005, np.abs(corrected).max()
    if method == "iwc":
        assert np.abs(raw).max() > 0.01  # there was a bias to remove
    assert sc.harmonics == 5 and sc.coefficients_x.shape == (11,)


# ---- image files ------------------------------------------------------------------------------------------------


def test_read_formats(tmp_path):
    from astropy.io import fits
    from PIL import Image

    g8 = (np.arange(48 * 32) % 251).reshape(32, 48).astype(np.uint8)
    g16 = (np.arange(48 * 32) * 37 % 65535).reshape(32, 48).astype(np.uint16)
    Image.fromarray(g8).save(tmp_path / "a.png")
    Image.fromarray(g8).save(tmp_path / "a.bmp")
    Image.fromarray(g16).save(tmp_path / "a.tif")
    Image.fromarray(g8).save(tmp_path / "a.jpg", quality=95)
    fits.PrimaryHDU(g16.astype(np.float32)).writeto(tmp_path / "a.fits")
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), g8)
    np.testing.assert_array_equal(read_image(tmp_path / "a.bmp"), g8)
    t = load_image(tmp_path / "a.tif")
    assert t.pixels.dtype == np.uint16 and t.saturation_dn == 65535.0
    np.testing.assert_array_equal(t.pixels, g16)
    j = read_image(tmp_path / "a.jpg")
    assert j.shape == (32, 48) and j.dtype == np.uint8
    f = load_image(tmp_path / "a.fits")
    assert f.pixels.dtype == np.float32 and f.saturation_dn is None and f.pixels.flags.c_contiguous
    np.testing.assert_array_equal(f.pixels, g16.astype(np.float32))
    # Colour to grey with the documented weights.
    rgb = np.zeros((32, 48, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 50
    Image.fromarray(rgb).save(tmp_path / "c.png")
    c = load_image(tmp_path / "c.png")
    assert c.channels == 3 and c.pixels.dtype == np.float32 and c.saturation_dn == 255.0
    assert c.pixels[0, 0] == pytest.approx(200 * GREY_WEIGHTS[0] + 100 * GREY_WEIGHTS[1] + 50 * GREY_WEIGHTS[2], rel=1e-6)
    Image.fromarray(np.dstack([rgb, np.full((32, 48), 255, np.uint8)])).save(tmp_path / "d.png")
    np.testing.assert_allclose(read_image(tmp_path / "d.png"), c.pixels)
    # Big-endian integer FITS comes back native.
    fits.PrimaryHDU(g16.astype(">i4")).writeto(tmp_path / "b.fits")
    b = read_image(tmp_path / "b.fits")
    assert b.dtype == np.uint16 and b.dtype.byteorder in ("=", "|")
    assert _core.detect_stars(b).usable


def test_bad_image_files(tmp_path):
    with pytest.raises(ImageFileError, match="no such file"):
        read_image(tmp_path / "missing.png")
    (tmp_path / "x.gif").write_bytes(b"GIF89a")
    with pytest.raises(ImageFileError, match="unsupported image format"):
        read_image(tmp_path / "x.gif")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(ImageFileError):
        read_image(tmp_path / "bad.png")
    with pytest.raises(ImageFileError, match="channels"):
        to_grey(np.zeros((4, 4, 5)))
    with pytest.raises(ImageFileError, match="dimensions"):
        to_grey(np.zeros((2, 4, 4, 3)))


# ---- command line ------------------------------------------------------------------------------------------------


def test_cli_detect_json_table_and_overlay(tmp_path, capsys, field):
    from PIL import Image

    stars, img = field
    path = tmp_path / "f.tif"
    Image.fromarray(np.clip(img, 0, 65535).astype(np.uint16)).save(path)
    assert main(["detect", str(path), "--json", "--centroid", "fit", "--max-stars", "5"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "ok" and len(out["stars"]) == 5 and out["width_px"] == 256
    brightest = max(stars, key=lambda s: s[2])
    assert np.hypot(out["stars"][0]["x_px"] - brightest[0], out["stars"][0]["y_px"] - brightest[1]) < 0.1
    assert main(["detect", str(path)]) == 0
    table = capsys.readouterr().out
    assert "status ok" in table and "x_px" in table
    ov = tmp_path / "ov.png"
    assert main(["detect", str(path), "--overlay", str(ov)]) == 0
    capsys.readouterr()
    # Enlarged by a whole factor (4) so that the legend and labels fit: the longer side reaches MIN_SIDE_PX.
    from startrack.io.overlay import MIN_SIDE_PX

    assert Image.open(ov).size == (1024, 800) and max(Image.open(ov).size) >= MIN_SIDE_PX
    mtime = ov.stat().st_mtime_ns
    assert main(["detect", str(path), "--overlay", str(ov)]) == 2
    assert "exists" in capsys.readouterr().err and ov.stat().st_mtime_ns == mtime
    assert main(["detect", str(path), "--overlay", str(ov), "--force"]) == 0
    assert main(["detect", str(tmp_path / "nope.png")]) == 2
    assert "no such file" in capsys.readouterr().err


# ---- real frames -------------------------------------------------------------------------------------------------

_REAL = sorted(p for p in SKY.glob("*/*") if p.suffix.lower() in (".tif", ".tiff", ".jpg", ".jpeg")) if SKY.is_dir() else []


@pytest.mark.skipif(not _REAL, reason="shared/data/sky-images not present")
@pytest.mark.parametrize("path", _REAL, ids=[p.name for p in _REAL])
def test_real_frames_give_a_sensible_number_of_stars(path):
    img = load_image(path)
    t0 = time.perf_counter()
    det = _core.detect_stars(img.pixels, saturation_dn=img.saturation_dn, local_background_cell_px=64, max_stars=200)
    assert time.perf_counter() - t0 < 10.0  # hang guard only; speed is in benches/
    assert det.status == "ok"
    assert len(det) >= 15, (path.name, len(det))
    # Real stars are round: most of the brightest 15 are not flagged elongated or at the edge.
    top = det.flags[:15]
    assert np.count_nonzero(top & (_core.FLAG_ELONGATED | _core.FLAG_EDGE)) <= 5


def test_fortran_ordered_and_strided_frames_are_read_as_the_array_says() -> None:
    """A Fortran-ordered array is contiguous but column-major: it is read in the array's own (row, column) order,
    as is a strided view; a view claiming more than 100 Mpx is refused before any copy (no abort)."""
    from startrack import _core
    from startrack.camera import default_camera
    from startrack.errors import InvalidParameterError
    from startrack.simulate import simulate_frame

    img = simulate_frame(default_camera(), np.array([0.1, 0.2, 0.3, 0.9]) / np.linalg.norm([0.1, 0.2, 0.3, 0.9]),
                         seed=3).image
    ref = _core.detect_stars(img)
    assert len(ref.x_px) > 10
    for variant in (np.asfortranarray(img), img[::-1, :][::-1, :], np.ascontiguousarray(img.T).T):
        d = _core.detect_stars(variant)
        assert np.array_equal(d.x_px, ref.x_px) and np.array_equal(d.y_px, ref.y_px)
    t = _core.detect_stars(np.ascontiguousarray(img.T))  # the transposed frame: x and y swap
    swapped = np.column_stack([t.y_px, t.x_px])
    for x, y in zip(ref.x_px[:20], ref.y_px[:20]):
        assert np.min(np.hypot(swapped[:, 0] - x, swapped[:, 1] - y)) < 1e-3
    huge = np.broadcast_to(np.zeros(1, np.uint16), (100_000, 100_000))
    with pytest.raises(InvalidParameterError, match="100 Mpx"):
        _core.detect_stars(huge)


def test_negative_counts_are_typed_errors_naming_the_argument() -> None:
    """A negative count is an InvalidParameterError naming the argument (it was an untyped OverflowError)."""
    from startrack import _core
    from startrack.errors import InvalidParameterError
    from startrack.catalog import load_catalog
    from startrack.solve import default_solver

    img = np.zeros((64, 64), np.uint16)
    s = default_solver()
    cases = [
        ("max_stars", lambda: _core.detect_stars(img, max_stars=-5)),
        ("roi_px", lambda: _core.detect_stars(img, roi_px=-9)),
        ("max_centroids", lambda: s.solve_image(img, max_centroids=-5)),
        ("max_candidates", lambda: s.solve(np.zeros((5, 2)), width_px=10, height_px=10, fov_estimate_deg=10.0,
                                           max_candidates=-1)),
        ("width_px", lambda: s.solve(np.zeros((5, 2)), width_px=-1, height_px=10, fov_estimate_deg=10.0)),
        ("max_stars", lambda: _core.Tracker(load_catalog(), _core.Camera(64, 64, 500.0), max_stars=-1)),
        ("max_coast_frames", lambda: _core.Tracker(load_catalog(), _core.Camera(64, 64, 500.0), max_coast_frames=-2)),
        ("width_px", lambda: _core.Simulator(-1, 10)),
        ("height_px", lambda: _core.render_frame(10, 0, np.ones(1), np.ones(1), np.ones(1))),
    ]
    for name, call in cases:
        with pytest.raises(InvalidParameterError, match=name):
            call()
