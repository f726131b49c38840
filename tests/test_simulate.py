"""The Python simulator front end: catalog -> radiometry -> Rust renderer -> files with a truth sidecar.

Truths checked: rendered positions are the catalog projection; a noise-free isolated star's electrons sum to the
radiometry value; a smeared star's length is rate x exposure x focal length; determinism by seed; file round trips
read back with astropy / Pillow / numpy directly; the sidecar; every bad input names its field; the CLI.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from astropy.io import fits
from PIL import Image
from scipy.spatial.transform import Rotation

from startrack import quaternion_from_pointing
from startrack._core import Catalog
from startrack.camera import default_camera, load_camera
from startrack.catalog import load_catalog
from startrack.catalog.compile import encode_catalog
from startrack.cli.main import main
from startrack.errors import AttitudeError, InvalidParameterError, SimulationError
from startrack.io.frame_files import frame_truth_dict, truth_path, write_frame
from startrack.radiometry import photoelectrons
from startrack.sensor import default_sensor, load_sensor
from startrack.simulate import FrameSimulator, simulate_frame

DEFAULT_TOML = (Path(__file__).resolve().parent.parent / "python" / "startrack" / "data" / "default_camera.toml")
Q_ORION = quaternion_from_pointing(83.8, -5.4, 30.0)


@pytest.fixture(scope="module")
def catalog() -> Catalog:
    return load_catalog()


def _ideal(**kw: object):
    """The default sensor with every noise source and defect off, a linear 16-bit ADC and a huge full well."""
    base = dict(read_noise_e=0.0, dark_current_e_per_s=0.0, dsnu_e_per_s=0.0, prnu_rms=0.0, sky_e_per_px_s=0.0,
                hot_pixel_fraction=0.0, cosmic_rate_per_cm2_s=0.0, cosmic_hits_per_frame=0.0, bias_dn=0.0,
                adc_bits=16, gain_e_per_dn=1.0, full_well_e=1e7)
    base.update(kw)
    return dataclasses.replace(default_sensor(), **base)


def _synthetic_catalog(q_xyzw: np.ndarray, pixels_xy: list[tuple[float, float]], mags: list[float],
                       b_v: list[float]) -> Catalog:
    """A catalog whose stars the default camera images at ``pixels_xy`` for the attitude ``q_xyzw``."""
    cam = default_camera().camera
    v_cam = cam.pixel_to_ray(np.asarray(pixels_xy, dtype=float))
    v_icrs = Rotation.from_quat(q_xyzw).inv().apply(v_cam)
    n = len(mags)
    data = encode_catalog(hip=np.arange(1, n + 1) * 10, v_icrs=v_icrs, mag_v=mags, mag_hp=mags, b_v=b_v,
                          v_i=np.zeros(n), mag_limit_v=max(mags), epoch_jyear=2027.0, source="synthetic",
                          v_transform="none", source_star_count=n)
    return Catalog.from_bytes(data)


# ---- truth -----------------------------------------------------------------------------------------------------

def test_truth_positions_are_the_catalog_projection(catalog: Catalog) -> None:
    desc = default_camera()
    f = simulate_frame(desc, Q_ORION, seed=5, catalog=catalog)
    field = catalog.stars_in_field(desc.camera, Q_ORION)
    t = f.truth
    assert len(field) > 20 and t.n_stars >= len(field)
    # Every star imaged on the sensor is rendered, at exactly its projected position.
    pos = {int(h): (x, y) for h, x, y in zip(t.hip, t.x_px, t.y_px, strict=True)}
    for h, xy in zip(field.hip, field.pixel_xy, strict=True):
        assert pos[int(h)] == pytest.approx(tuple(xy), abs=1e-9)
    # ...and independently of the core's field code: R v_icrs through the camera model.
    v_cam = Rotation.from_quat(Q_ORION).apply(catalog.v_icrs[t.catalog_index])
    assert np.allclose(desc.camera.ray_to_pixel(v_cam), np.column_stack((t.x_px, t.y_px)), atol=1e-9, rtol=0)
    # Extra stars come from the margin: centred off the sensor but within the 5-sigma stamp of its edge.
    off = ~((t.x_px >= 0) & (t.x_px < 1024) & (t.y_px >= 0) & (t.y_px < 1024))
    assert np.count_nonzero(off) == t.n_stars - len(field)
    reach = 5.0 * f.sensor.psf_sigma_px + 1.0
    assert np.all((t.x_px[off] > -reach) & (t.x_px[off] < 1024 + reach) & (t.y_px[off] > -reach)
                  & (t.y_px[off] < 1024 + reach))
    # HIP, magnitudes and colours are the catalog's.
    assert np.array_equal(t.hip, catalog.hip[t.catalog_index])
    assert np.array_equal(t.mag_v, catalog.mag_v[t.catalog_index])
    assert f.cam_from_icrs_xyzw[3] >= 0 and (f.ra_deg, f.dec_deg, f.roll_deg) == pytest.approx((83.8, -5.4, 30.0))


def test_star_just_off_the_sensor_still_lights_it() -> None:
    q = quaternion_from_pointing(10.0, 20.0, 0.0)
    cat = _synthetic_catalog(q, [(-1.5, 500.0)], [3.0], [0.65])  # centre 1.5 px left of the sensor
    f = simulate_frame(None, q, seed=1, catalog=cat, sensor=_ideal(), shot_noise=False)
    assert f.truth.n_stars == 1 and f.truth.x_px[0] == pytest.approx(-1.5, abs=1e-9)
    assert f.truth.electrons_in_frame[0] == pytest.approx(f.truth.electrons[0] * 0.0668, rel=0.01)  # Phi(-1.5)
    assert f.image[500, 0] > 0


def test_noise_free_isolated_star_sums_to_the_radiometry_value() -> None:
    q = quaternion_from_pointing(200.0, -40.0, 15.0)
    cat = _synthetic_catalog(q, [(300.3, 700.8), (800.6, 200.2)], [4.0, 6.0], [1.2, -0.1])
    s = _ideal()
    f = simulate_frame(None, q, seed=3, catalog=cat, sensor=s, shot_noise=False, keep_electrons=True)
    assert f.electrons_image is not None
    for k, (x, y) in enumerate([(300.3, 700.8), (800.6, 200.2)]):
        expect = float(photoelectrons(cat.mag_v[k], b_v=cat.b_v[k], aperture_diameter_mm=14.3, exposure_s=0.1,
                                      passband=s.passband(), qe="bsi_cmos"))
        assert f.truth.electrons[k] == pytest.approx(expect, rel=1e-12)
        r, c = int(y), int(x)
        total = float(f.electrons_image[r - 10:r + 11, c - 10:c + 11].sum())
        assert total == pytest.approx(expect, rel=0.01)
        # The DN image is the rounded electrons (gain 1, bias 0).
        assert float(f.image[r - 10:r + 11, c - 10:c + 11].astype(float).sum()) == pytest.approx(expect, rel=0.01)
    # The red star (B-V 1.2) of V 4 gives more electrons in this band than 6.31 x the blue star's of V 6.
    ratio = f.truth.electrons[0] / f.truth.electrons[1]
    assert ratio > 10 ** (0.4 * 2.0)


def test_smeared_star_length_is_rate_times_exposure_times_focal_length() -> None:
    q = quaternion_from_pointing(50.0, 10.0, 0.0)
    cat = _synthetic_catalog(q, [(512.0, 512.0)], [3.0], [0.65])
    s = _ideal(exposure_s=0.2)
    omega = np.radians([0.0, 1.0, 0.0])  # 1 deg/s about +Y: the scene moves along -X
    f = simulate_frame(None, q, seed=2, catalog=cat, sensor=s, rate_cam_rad_s=omega, shot_noise=False,
                       keep_electrons=True)
    focal_px = default_camera().resolved_focal_length_px
    length_expected = 2.0 * focal_px * math.tan(math.radians(1.0) * 0.2 / 2.0)  # = F omega t to 1e-5
    assert length_expected == pytest.approx(focal_px * math.radians(1.0) * 0.2, rel=1e-5)
    start, end = f.truth.start_px[0], f.truth.end_px[0]
    assert np.linalg.norm(end - start) == pytest.approx(length_expected, rel=1e-9)
    assert end[0] < start[0] and abs(end[1] - start[1]) < 1e-9
    assert (f.truth.x_px[0], f.truth.y_px[0]) == pytest.approx((512.0, 512.0), abs=1e-9)
    # In the image: second moments of a uniform segment convolved with the PSF, L = sqrt(12 (var_x - var_y)).
    e = f.electrons_image.astype(np.float64)
    rows, cols = np.mgrid[0:e.shape[0], 0:e.shape[1]]
    w = e.sum()
    mx, my = (e * (cols + 0.5)).sum() / w, (e * (rows + 0.5)).sum() / w
    var_x, var_y = (e * (cols + 0.5 - mx) ** 2).sum() / w, (e * (rows + 0.5 - my) ** 2).sum() / w
    assert math.sqrt(12.0 * (var_x - var_y)) == pytest.approx(length_expected, rel=0.01)
    assert f.margin_px >= math.ceil(5 * s.psf_sigma_px + 1 + length_expected / 2)


def test_frame_simulator_reuses_one_sensor(catalog: Catalog) -> None:
    fs = FrameSimulator(None, catalog=catalog)
    a, b = fs.render(Q_ORION, seed=1), fs.render(quaternion_from_pointing(0, 0, 0), seed=2)
    assert np.array_equal(a.truth.hot_pixels, b.truth.hot_pixels)  # the fixed pattern is shared
    assert a.truth.hot_pixels.shape[0] == round(1e-4 * 1024 * 1024)


# ---- determinism and files -------------------------------------------------------------------------------------

def test_same_seed_same_bytes_different_seed_differs(catalog: Catalog, tmp_path: Path) -> None:
    a = simulate_frame(None, Q_ORION, seed=11, catalog=catalog)
    b = simulate_frame(None, Q_ORION, seed=11, catalog=catalog)
    c = simulate_frame(None, Q_ORION, seed=12, catalog=catalog)
    assert a.image.dtype == np.uint16 and a.image.shape == (1024, 1024)
    assert a.image.tobytes() == b.image.tobytes()
    assert a.image.tobytes() != c.image.tobytes()
    for suffix in (".fits", ".png", ".tiff", ".npy"):
        pa, pb = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
        write_frame(a, pa)
        write_frame(b, pb)
        assert pa.read_bytes() == pb.read_bytes(), suffix
        ta, tb = json.loads(truth_path(pa).read_text()), json.loads(truth_path(pb).read_text())
        ta.pop("image"), tb.pop("image")
        assert ta == tb


@pytest.mark.parametrize("suffix", [".fits", ".png", ".tif", ".tiff", ".npy"])
def test_file_round_trips_are_exact(suffix: str, catalog: Catalog, tmp_path: Path) -> None:
    f = simulate_frame(None, Q_ORION, seed=4, catalog=catalog, rate_cam_rad_s=[0.001, 0.0, 0.002])
    out = tmp_path / f"frame{suffix}"
    w = write_frame(f, out)
    assert w.image_path == out and w.truth_path == tmp_path / f"frame{suffix}.truth.json"
    if suffix == ".fits":
        with fits.open(out) as hdul:
            back = hdul[0].data
            h = hdul[0].header
            assert h["BITPIX"] == 16 and h["BZERO"] == 32768
            assert h["EXPTIME"] == 0.1 and h["SEED"] == 4
            assert [h[k] for k in ("QUAT_X", "QUAT_Y", "QUAT_Z", "QUAT_W")] == pytest.approx(list(f.cam_from_icrs_xyzw))
            assert (h["RA_DEG"], h["DEC_DEG"], h["ROLL_DEG"]) == pytest.approx((f.ra_deg, f.dec_deg, f.roll_deg))
            assert h["CAMERA"] == "default_camera.toml" and h["RATE_Z"] == pytest.approx(0.002)
    elif suffix == ".npy":
        back = np.load(out)
    else:
        with Image.open(out) as img:
            assert img.mode in ("I;16", "I;16B", "I")
            back = np.array(img)
    assert back.shape == f.image.shape
    assert np.array_equal(back.astype(np.int64), f.image.astype(np.int64))
    if suffix == ".npy":
        assert back.dtype == np.uint16


def test_truth_sidecar_content(catalog: Catalog, tmp_path: Path) -> None:
    s = dataclasses.replace(default_sensor(), cosmic_hits_per_frame=4.0)
    f = simulate_frame(None, Q_ORION, seed=9, catalog=catalog, sensor=s)
    write_frame(f, tmp_path / "x.fits")
    d = json.loads((tmp_path / "x.fits.truth.json").read_text())
    assert d["format"] == "startrack-sim-truth" and d["version"] == 1 and d["image"] == "x.fits"
    assert d["attitude"]["cam_from_icrs_xyzw"] == pytest.approx(list(f.cam_from_icrs_xyzw), abs=0)
    assert (d["attitude"]["ra_deg"], d["attitude"]["dec_deg"]) == pytest.approx((83.8, -5.4))
    assert d["attitude"]["roll_deg"] == pytest.approx(30.0)
    assert d["exposure_s"] == 0.1 and d["seed"] == 9 and d["epoch_jyear"] == catalog.epoch_jyear
    assert d["camera"]["width_px"] == 1024 and d["camera"]["focal_length_mm"] == 20.0
    assert d["sensor"]["read_noise_e"] == 5.0 and d["sensor"]["qe_table"] == "bsi_cmos"
    assert d["sensor"]["cosmic_hits_per_frame"] == 4.0
    stars = d["stars"]
    assert [st["hip"] for st in stars] == [int(h) for h in f.truth.hip]
    assert [st["x_px"] for st in stars] == list(f.truth.x_px)
    assert [st["electrons"] for st in stars] == list(f.truth.electrons)
    assert len(d["hot_pixels"]) == f.truth.hot_pixels.shape[0] == 105
    assert [[h["x_px"], h["y_px"]] for h in d["hot_pixels"]] == f.truth.hot_pixels.tolist()
    assert len(d["hits"]) == f.truth.hits.shape[0] >= 1
    assert d["hits"][0]["electrons"] == f.truth.hit_electrons[0]
    assert frame_truth_dict(f, "x.fits") == d


def test_refuses_to_overwrite(catalog: Catalog, tmp_path: Path) -> None:
    f = simulate_frame(None, Q_ORION, seed=1, catalog=catalog)
    out = tmp_path / "f.png"
    write_frame(f, out)
    before = out.read_bytes()
    g = simulate_frame(None, Q_ORION, seed=2, catalog=catalog)
    with pytest.raises(FileExistsError, match="f.png"):
        write_frame(g, out)
    assert out.read_bytes() == before
    # Only the sidecar exists: still refused, and the image is not written.
    out2 = tmp_path / "g.npy"
    truth_path(out2).write_text("{}")
    with pytest.raises(FileExistsError, match="truth.json"):
        write_frame(g, out2)
    assert not out2.exists()
    write_frame(g, out, force=True)
    assert out.read_bytes() != before


# ---- bad input -------------------------------------------------------------------------------------------------

def _camera_file(tmp_path: Path, replace: dict[str, str]) -> Path:
    text = DEFAULT_TOML.read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / "cam.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("old, new, words", [
    ("aperture_diameter_mm = 14.3", "aperture_diameter_mm = 0.0", ["[optics] aperture_diameter_mm", "> 0"]),
    ("pixel_pitch_um = 5.5", "pixel_pitch_um = 0.0", ["[sensor] pixel_pitch_um", "> 0"]),
    ("exposure_s = 0.1", "exposure_s = -0.1", ["[exposure] exposure_s", "> 0"]),
    ("read_noise_e = 5.0", "read_noise_e = -1.0", ["[detector] read_noise_e", ">= 0"]),
    ("prnu_rms = 0.01", "prnu_rms = 1.5", ["[detector] prnu_rms", "< 1"]),
    ("adc_bits = 12", "adc_bits = 20", ["[detector] adc_bits", "1..=16"]),
    ("adc_bits = 12", "adc_bits = 12.0", ["[detector] adc_bits", "integer"]),
    ("adc_bits = 12", "adc_bits = 9223372036854775807", ["[detector] adc_bits", "< 2^32"]),  # was an OverflowError
    ("psf_sigma_px = 1.0", "psf_sigma_px = 0.0", ["[detector] psf_sigma_px", "> 0"]),
    ("transmission = 0.8", "transmission = 1.2", ["[optics] transmission", "(0, 1]"]),
    ("passband_nm = [400.0, 800.0]", "passband_nm = [800.0, 400.0]", ["[optics] passband_nm", "> lo_nm"]),
    ("read_noise_e = 5.0", "read_noize_e = 5.0", ["unknown key [detector] read_noize_e", "allowed keys"]),
    ('qe_table = "bsi_cmos"', 'qe_table = "no_such_table"', ["[detector] qe_table"]),
])
def test_bad_camera_file_fields_are_named(old: str, new: str, words: list[str], tmp_path: Path) -> None:
    path = _camera_file(tmp_path, {old: new})
    with pytest.raises((InvalidParameterError, FileNotFoundError)) as err:
        FrameSimulator(load_camera(path))
    msg = str(err.value)
    assert "cam.toml" in msg or "no_such_table" in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("rows, words", [
    ("400,0.5\n500,1.2\n600,0.5\n", ["qe = 1.2", "[0, 1]", "row 4"]),
    ("400,0.5\n600,0.6\n500,0.5\n", ["wavelength_nm = 500", "strictly increasing"]),
    ("400,-0.1\n600,0.6\n", ["qe = -0.1", "[0, 1]"]),
    ("\udcb8\udcff garbage\n", ["not a UTF-8 text"]),  # was a UnicodeDecodeError traceback (hostile suite)
])
def test_bad_qe_table_is_named(rows: str, words: list[str], tmp_path: Path) -> None:
    (tmp_path / "qe.csv").write_text("# test table\nwavelength_nm,qe\n" + rows, errors="surrogateescape")
    path = _camera_file(tmp_path, {'qe_table = "bsi_cmos"': 'qe_table = "qe.csv"'})  # relative to the file
    with pytest.raises(InvalidParameterError) as err:
        load_sensor(path)
    msg = str(err.value)
    assert "[detector] qe_table" in msg and "qe.csv" in msg
    for w in words:
        assert w in msg, msg


def test_bad_simulate_arguments_are_named(catalog: Catalog) -> None:
    with pytest.raises(InvalidParameterError, match=r"exposure_s = -1.0: must be finite and > 0"):
        FrameSimulator(None, exposure_s=-1.0, catalog=catalog)
    with pytest.raises(InvalidParameterError, match=r"exposure_s = 0.0: must be finite and > 0"):
        simulate_frame(None, Q_ORION, seed=0, exposure_s=0.0, catalog=catalog)
    fs = FrameSimulator(None, catalog=catalog)
    with pytest.raises(AttitudeError, match=r"norm 2, must be 1"):
        fs.render([0.0, 0.0, 0.0, 2.0], seed=0)
    with pytest.raises(InvalidParameterError, match=r"q_xyzw\[0\] = NaN: must be finite"):
        fs.render([np.nan, 0.0, 0.0, 1.0], seed=0)
    with pytest.raises(SimulationError, match=r"windows\[1\].*outside the 1024 x 1024 px frame"):
        fs.render(Q_ORION, seed=0, windows=[(0, 0, 10, 10), (1000, 0, 30, 10)])
    with pytest.raises(InvalidParameterError, match="rate_cam_rad_s"):
        fs.render(Q_ORION, seed=0, rate_cam_rad_s=[0.0, np.inf, 0.0])
    with pytest.raises(InvalidParameterError, match="mag_limit_v"):
        FrameSimulator(None, catalog=catalog, mag_limit_v=float("nan"))


def test_windowed_readout_digitises_only_the_windows(catalog: Catalog) -> None:
    f = simulate_frame(None, Q_ORION, seed=0, catalog=catalog, windows=[(100, 200, 64, 32)])
    inside = np.zeros(f.image.shape, bool)
    inside[200:232, 100:164] = True
    assert np.all(f.image[~inside] == 0) and np.all(f.image[inside] > 0)


# ---- CLI -------------------------------------------------------------------------------------------------------

def test_cli_simulate_writes_files_and_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "frame.fits"
    argv = ["simulate", "--ra-deg", "83.8", "--dec-deg", "-5.4", "--roll-deg", "30", "--seed", "7", "-o", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "stars rendered" in text or "rendered" in text
    assert "brightest" in text and "frame.fits.truth.json" in text and len(text.splitlines()) <= 24
    d = json.loads((tmp_path / "frame.fits.truth.json").read_text())
    f = simulate_frame(None, Q_ORION, seed=7)
    assert fits.getdata(out).tobytes() == f.image.astype(">u2").tobytes() or np.array_equal(fits.getdata(out), f.image)
    assert len(d["stars"]) == f.truth.n_stars
    # Refuses to overwrite: one line, status 2, file unchanged.
    before = out.read_bytes()
    assert main(argv[:-2] + ["--seed", "8", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("startrack: error:") and "\n" not in err and "--force" in err
    assert out.read_bytes() == before
    assert main(argv + ["--force", "--no-hot-pixels", "--no-cosmic-rays"]) == 0
    assert json.loads((tmp_path / "frame.fits.truth.json").read_text())["hot_pixels"] == []


def test_cli_random_attitude_and_rate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.npy"
    assert main(["simulate", "--random", "--seed", "3", "--rate-deg-s", "0", "0.5", "0", "--exposure-s", "0.2",
                 "--mag-limit", "6", "-o", str(out)]) == 0
    d = json.loads((tmp_path / "r.npy.truth.json").read_text())
    q = np.asarray(d["attitude"]["cam_from_icrs_xyzw"])
    assert np.linalg.norm(q) == pytest.approx(1.0) and q[3] >= 0
    assert d["attitude"]["rate_cam_rad_s"] == pytest.approx([0.0, math.radians(0.5), 0.0])
    assert d["exposure_s"] == 0.2 and all(s["mag_v"] <= 6.0 for s in d["stars"])
    lengths = [math.dist(s["start_px"], s["end_px"]) for s in d["stars"]]
    assert min(lengths) == pytest.approx(3636.36 * math.radians(0.5) * 0.2, rel=0.02)
    assert np.load(out).shape == (1024, 1024)


@pytest.mark.parametrize("argv, fragment", [
    (["--ra-deg", "10"], "--dec-deg"),
    (["--random", "--ra-deg", "10"], "--random"),
    (["--ra-deg", "10", "--dec-deg", "95"], "--dec-deg"),
    (["--ra-deg", "nan", "--dec-deg", "0"], "--ra-deg"),
    (["--random", "--exposure-s", "-1"], "--exposure-s"),
    (["--random", "--exposure-s", "0"], "--exposure-s"),
    (["--random", "--rate-deg-s", "0", "inf", "0"], "--rate-deg-s"),
    (["--random", "--camera", "/nonexistent/cam.toml"], "cam.toml"),
    (["--random", "--catalog", "/nonexistent/x.stcat"], "x.stcat"),
    (["--random", "--seed", "-1"], "--seed"),
])
def test_cli_mistakes_are_one_line_and_status_2(argv: list[str], fragment: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", *argv, "-o", str(tmp_path / "x.fits")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("startrack: error:") and "\n" not in err and fragment in err, err
    assert not (tmp_path / "x.fits").exists()


def test_cli_bad_suffix_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--random", "-o", str(tmp_path / "x.jpg")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and ".jpg" in err and ".fits" in err


def test_smear_path_bindings() -> None:
    from startrack._core import smear_path_icrs, smear_path_px

    cam = default_camera().camera
    p = smear_path_px(cam, np.array([[512.0, 512.0], [100.0, 900.0]]), (0.0, 0.01, 0.0), 0.5)
    assert len(p) == 2 and p.start_px.shape == p.end_px.shape == (2, 2)
    expect = 2.0 * cam.focal_length_px * math.tan(0.01 * 0.25)
    assert p.start_px[0, 0] - p.end_px[0, 0] == pytest.approx(expect, abs=1e-9)
    q = quaternion_from_pointing(30.0, 40.0, 5.0)
    v_icrs = Rotation.from_quat(q).inv().apply(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    pi = smear_path_icrs(cam, q, v_icrs, (0.0, 0.01, 0.0), 0.5)
    assert pi.start_px[0] == pytest.approx(p.start_px[0], abs=1e-9)
    assert np.all(np.isnan(pi.start_px[1])) and np.all(np.isnan(pi.end_px[1]))  # behind the camera
    with pytest.raises(SimulationError, match="exposure_s"):
        smear_path_px(cam, np.zeros((0, 2)), (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(SimulationError, match=r"omega_cam_rad_s.y"):
        smear_path_icrs(cam, q, v_icrs, (0.0, float("nan"), 0.0), 0.1)
    with pytest.raises(AttitudeError):
        smear_path_icrs(cam, [0, 0, 0, 3.0], v_icrs, (0.0, 0.0, 0.0), 0.1)
