"""Fuzzing the Python edge with hypothesis (issue 12): the frame readers, the centroid CSV, the camera TOML and the
command line's options, in-process.

Every test throws arbitrary or mutated input at one entry point and accepts only two outcomes: success, or a
:class:`startrack.errors.StartrackError` (for the command line: exit status 0, 1 or 2, and on status 2 one
``startrack: error: ...`` line, or argparse's usage and its one error line). Any other exception is a traceback a
user would see. Budgets are small (``max_examples``, no deadline) so the module runs in about a minute; the
Rust core has its own fuzz targets (``fuzz/``, ``docs/fuzzing.md``).
"""

from __future__ import annotations

import gzip
import io
import os
import re
import tempfile
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from startrack.camera import CameraDescription, load_camera
from startrack.camera import _value as toml_value  # the package's TOML value writer, to spell the drawn values
from startrack.cli.main import main
from startrack.errors import StartrackError
from startrack.io.frame_files import write_image
from startrack.io.images import LoadedImage, load_image
from startrack.solve import CentroidList, read_centroids_csv

#: Examples per test: modest for CI; ``STARTRACK_FUZZ_SCALE=20`` multiplies them for a long run (docs/fuzzing.md).
_SCALE = int(os.environ.get("STARTRACK_FUZZ_SCALE", "1"))
FUZZ = settings(max_examples=60 * _SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CLI_FUZZ = settings(max_examples=40 * _SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ---- seed files: small valid ones, which the strategies truncate and mutate -------------------------------------


def _small_frame() -> np.ndarray:
    img = np.full((12, 16), 100, dtype=np.uint16)
    img[5:8, 6:9] = [[300, 900, 300], [900, 4000, 900], [300, 900, 300]]
    return img


def _seed_bytes() -> dict[str, bytes]:
    from PIL import Image

    out: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as d:
        for suffix in (".fits", ".png", ".tif", ".npy"):
            p = Path(d) / f"seed{suffix}"
            write_image(_small_frame(), p)
            out[suffix] = p.read_bytes()
        grey8 = Image.fromarray((_small_frame() // 16).astype(np.uint8))
        for suffix, fmt in ((".jpg", "JPEG"), (".bmp", "BMP")):
            buf = io.BytesIO()
            grey8.save(buf, format=fmt)
            out[suffix] = buf.getvalue()
    out[".fits.gz"] = gzip.compress(out[".fits"])
    return out


SEEDS = _seed_bytes()
IMAGE_SUFFIXES = (".fits", ".fits.gz", ".png", ".tif", ".jpg", ".bmp")


def _edit(seed: bytes, edits: list[tuple[int, int]]) -> bytes:
    b = bytearray(seed)
    for pos, value in edits:
        b[pos % len(b)] = value
    return bytes(b)


def mutations(seed: bytes) -> st.SearchStrategy[bytes]:
    """Random bytes, a truncation of ``seed``, ``seed`` with a few bytes replaced, or ``seed`` cut and spliced."""
    return st.one_of(
        st.binary(max_size=600),
        st.integers(0, len(seed)).map(lambda n: seed[:n]),
        st.lists(st.tuples(st.integers(0, len(seed) - 1), st.integers(0, 255)), min_size=1, max_size=12).map(
            lambda e: _edit(seed, e)
        ),
        st.tuples(st.integers(0, len(seed)), st.binary(max_size=64)).map(lambda c: seed[: c[0]] + c[1] + seed[c[0]:]),
    )


def fits_headers() -> st.SearchStrategy[bytes]:
    """A FITS primary header of hostile cards (sizes, pixel types, scaling) followed by a few data bytes."""
    value = st.one_of(
        st.integers(-3, 40),
        st.sampled_from([100000, 2**31 - 1, 2**31, -(2**31), 10**12, 0, 7, -1]),
        st.floats(allow_nan=True, allow_infinity=True).map(lambda f: f"{f!r}".upper()),
        st.sampled_from(["T", "F", "'abc'", "''", "1E999", "-", "'", "NAN"]),
    )
    key = st.sampled_from(["BITPIX", "NAXIS", "NAXIS1", "NAXIS2", "NAXIS3", "BZERO", "BSCALE", "BLANK", "EXTEND",
                           "PCOUNT", "GCOUNT", "XTENSION", "SIMPLE", "END"])
    cards = st.lists(st.tuples(key, value), max_size=10)

    def build(args: tuple[list[tuple[str, Any]], int, int, int, bytes]) -> bytes:
        extra, bitpix, n1, n2, data = args
        lines = ["SIMPLE  = T", f"BITPIX  = {bitpix}", "NAXIS   = 2", f"NAXIS1  = {n1}", f"NAXIS2  = {n2}"]
        lines += [f"{k:<8}= {v}" for k, v in extra]
        text = "".join(f"{line:<80.80}" for line in [*lines, "END"])
        header = text.encode("ascii", "replace")
        header += b" " * (-len(header) % 2880)
        return header + data

    return st.tuples(
        cards,
        st.sampled_from([8, 16, 32, 64, -32, -64, 0, 12, -16]),
        st.sampled_from([0, 1, 3, 16, -5, 100000, 2**31 + 1]),
        st.sampled_from([0, 1, 12, -1, 100000, 2**40]),
        st.binary(max_size=400),
    ).map(build)


def _write(directory: Path, name: str, data: bytes) -> Path:
    p = directory / name
    p.write_bytes(data)
    return p


# ---- the readers --------------------------------------------------------------------------------------------------


def _expect_loaded_or_typed(read: Callable[[], Any]) -> Any:
    try:
        return read()
    except StartrackError:
        return None


@FUZZ
@given(suffix=st.sampled_from(IMAGE_SUFFIXES), data=st.data())
@example(suffix=".fits", data=None)  # gzip magic in a .fits file: zlib.error from astropy (see the test body)
def test_image_readers_give_a_frame_or_a_typed_error(suffix: str, data: st.DataObject) -> None:
    """PNG, TIFF, JPEG, BMP, FITS and gzipped FITS: random, truncated and mutated bytes."""
    blob = b"\x1f\x8b\x08" + bytes(12) if data is None else data.draw(mutations(SEEDS[suffix]), label="file bytes")
    with tempfile.TemporaryDirectory() as d:
        img = _expect_loaded_or_typed(lambda: load_image(_write(Path(d), f"frame{suffix}", blob)))
    if img is not None:
        assert isinstance(img, LoadedImage)
        assert img.pixels.ndim == 2 and img.pixels.dtype in (np.uint8, np.uint16, np.float32, np.float64)


@FUZZ
@given(blob=fits_headers())
@example(blob=b"".join(f"{c:<80}".encode() for c in ["SIMPLE  = T", "BITPIX  = 8", "NAXIS   = 2147483647", "END"]))
@example(blob=b"".join(f"{c:<80}".encode() for c in ["SIMPLE  = T", "BITPIX  = 0", "NAXIS   = 2", "NAXIS1  = 1",
                                                     "NAXIS2  = 1", "END"]))
def test_fits_reader_survives_hostile_headers(blob: bytes) -> None:
    """FITS headers claiming odd pixel types, negative, zero or huge sizes, and broken scaling cards."""
    with tempfile.TemporaryDirectory() as d:
        img = _expect_loaded_or_typed(lambda: load_image(_write(Path(d), "frame.fits", blob)))
    if img is not None:
        assert img.pixels.ndim == 2


CSV_NAMES = st.sampled_from(["x_px", "y_px", "flux_dn", "flux", "sigma_px", "", " x_px", "X_PX", "note", "#x"])
CSV_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-2000, 2000).map(repr),
    st.integers().map(str),
    st.sampled_from(["", "nan", "inf", "-inf", "1e999", "abc", "0x10", "1,5", '"3"', " 4 ", "\x00", "1_0"]),
    st.text(max_size=6),
)


@st.composite
def centroid_csvs(draw: st.DrawFn) -> bytes:
    header = draw(st.lists(CSV_NAMES, min_size=0, max_size=6))
    width = len(header) if header else 2
    row_width = st.sampled_from([width, width, width, max(width - 1, 0), width + 1])
    rows = draw(st.lists(row_width.flatmap(lambda n: st.lists(CSV_CELLS, min_size=n, max_size=n)), max_size=6))
    lines = [",".join(header)] + [",".join(r) for r in rows]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), "# a comment")
    text = "\n".join(lines)
    encoding = draw(st.sampled_from(["utf-8", "utf-16", "latin-1"]))
    return text.encode(encoding, "replace")


@FUZZ
@given(blob=st.one_of(centroid_csvs(), st.binary(max_size=300)))
@example(blob=b"x_px,x_px,y_px\n1,2,3\n")  # a repeated column was a numpy ValueError (a traceback in the CLI)
def test_centroid_csv_gives_centroids_or_a_typed_error(blob: bytes) -> None:
    """Headers with missing, repeated or odd column names, ragged rows, non-numbers, other encodings, bytes."""
    with tempfile.TemporaryDirectory() as d:
        cl = _expect_loaded_or_typed(lambda: read_centroids_csv(_write(Path(d), "c.csv", blob)))
    if cl is not None:
        assert isinstance(cl, CentroidList)
        n = cl.xy_px.shape[0]
        assert cl.xy_px.shape == (n, 2)
        assert cl.flux is None or cl.flux.shape == (n,)
        assert cl.sigma_px is None or cl.sigma_px.shape == (n,)


TOML_SCALARS = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
)
TOML_VALUES = st.recursive(TOML_SCALARS, lambda inner: st.lists(inner, max_size=3), max_leaves=6)
SENSOR_KEYS = ["width_px", "height_px", "pixel_pitch_um", "gain"]
OPTICS_KEYS = ["focal_length_mm", "focal_length_px", "aperture_diameter_mm", "principal_point_px", "passband_nm",
               "transmission", "k1", "k2", "k3", "p1", "p2", "tilt_x_deg", "tilt_y_deg", "fov_deg"]


@st.composite
def camera_tomls(draw: st.DrawFn) -> bytes:
    lines: list[str] = []
    for section, keys in (("sensor", SENSOR_KEYS), ("optics", OPTICS_KEYS), ("detector", ["gain_e_per_dn"])):
        if draw(st.integers(0, 5)) == 0:
            continue
        lines.append(f"[{section}]")
        good = {"width_px": 64, "height_px": 48, "pixel_pitch_um": 5.5, "focal_length_mm": 20.0,
                "aperture_diameter_mm": 10.0, "gain_e_per_dn": 1.0}
        for k in draw(st.lists(st.sampled_from(keys), unique=True, max_size=len(keys))):
            v = good[k] if k in good and draw(st.booleans()) else draw(TOML_VALUES)
            lines.append(f"{k} = {toml_value(v)}")
    if draw(st.booleans()):
        depth = draw(st.sampled_from([1, 50, 5000]))
        lines.append("deep = " + "[" * depth + "]" * depth)
    return "\n".join(lines).encode("utf-8")


VALID_TOML = b"[sensor]\nwidth_px = 64\nheight_px = 48\npixel_pitch_um = 5.5\n[optics]\nfocal_length_mm = 20.0\n"


@FUZZ
@given(blob=st.one_of(camera_tomls(), mutations(VALID_TOML)))
def test_camera_toml_gives_a_camera_or_a_typed_error(blob: bytes) -> None:
    """Camera files with missing, unknown, mistyped, non-finite or out-of-range keys, deep nesting, bytes."""
    with tempfile.TemporaryDirectory() as d:
        desc = _expect_loaded_or_typed(lambda: load_camera(_write(Path(d), "cam.toml", blob)))
    if desc is not None:
        assert isinstance(desc, CameraDescription)
        assert desc.camera.width_px >= 1 and desc.camera.height_px >= 1


# ---- the command line ---------------------------------------------------------------------------------------------

#: The error line the CLI prints for a user mistake, and argparse's.
_ERROR_LINE = re.compile(r"^startrack( [a-z]+)?: error: \S")
#: The progress bar ``track`` draws on stderr.
_PROGRESS = re.compile(r"^\[[#.]*\] \d+/\d+$")

OPTION_VALUES = st.one_of(
    st.sampled_from(["0", "1", "-1", "5", "2.5", "-5", "1e20", "1e13", "-1e300", "nan", "inf", "-inf", "abc", "",
                     "0x10", "9" * 30, "1e999", "3,4,5", "1,2", "2027-01-01T00:00:00", "not-a-date", "é"]),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.floats().map(repr),
    st.text(max_size=6).filter(lambda s: not s.startswith("-")),
)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Inputs the CLI strategies point at: valid small files, garbage, a folder, a missing path, a unicode name."""
    d = tmp_path_factory.mktemp("cli")
    out = {f"image{s}": _write(d, f"image{s}", SEEDS[s]) for s in (".png", ".fits")}
    out["garbage.png"] = _write(d, "garbage.png", b"\x89PNG\r\n\x1a\nnot really")
    out["garbage.fits"] = _write(d, "garbage.fits", b"SIMPLE  = T" + b" " * 100)
    out["unicode"] = _write(d, "étoile ✦.png", SEEDS[".png"])
    out["csv"] = _write(d, "c.csv", b"x_px,y_px,flux_dn\n10,20,300\n100,50,200\n300,400,100\n500,90,50\n")
    out["bad.csv"] = _write(d, "bad.csv", b"\xff\xfe\x00garbage")
    out["camera"] = _write(d, "cam.toml", VALID_TOML)
    out["bad.toml"] = _write(d, "bad.toml", b"[sensor\nwidth_px = ")
    out["catalog"] = _write(d, "bad.stcat", b"\x89STCAT\r\n\x01\x00\x00\x00")
    frames = d / "frames"
    frames.mkdir()
    np.save(frames / "a.npy", _small_frame())
    _write(frames, "b.npy", SEEDS[".npy"][: len(SEEDS[".npy"]) // 2])
    _write(frames, "c.npy", b"\x93NUMPY garbage")
    out["frames"] = frames
    (d / "empty").mkdir()
    out["empty"] = d / "empty"
    out["missing"] = d / "missing.png"
    out["out_dir"] = d / "out"
    out["out_dir"].mkdir()
    return out


def _path_choice(files: dict[str, Path], keys: list[str]) -> st.SearchStrategy[str]:
    return st.sampled_from([str(files[k]) for k in keys])


def _options(spec: dict[str, st.SearchStrategy[str] | None]) -> st.SearchStrategy[list[str]]:
    """A few options of ``spec`` (name -> value strategy, ``None`` for a flag), each at most once."""

    @st.composite
    def draw_options(draw: st.DrawFn) -> list[str]:
        names = draw(st.lists(st.sampled_from(sorted(spec)), unique=True, max_size=5))
        argv: list[str] = []
        for name in names:
            argv.append(name)
            value = spec[name]
            if value is not None:
                argv.append(draw(value))
        return argv

    return draw_options()


def _outputs(files: dict[str, Path], suffixes: list[str]) -> st.SearchStrategy[str]:
    existing = [str(files["image.png"]), str(files["csv"])]
    fresh = st.builds(lambda n, s: str(files["out_dir"] / f"{n}{s}"), st.integers(0, 10**9), st.sampled_from(suffixes))
    return st.one_of(fresh, st.sampled_from(existing))


def _run_cli(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse: a usage error (2) or --help (0)
            code = e.code if isinstance(e.code, int) else 2
    return code, err.getvalue()


def _check_cli(argv: list[str]) -> None:
    code, err = _run_cli(argv)
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and not _PROGRESS.match(ln.strip())]
    assert code in (0, 1, 2), f"exit status {code} for {argv}: {err}"
    if code == 2:
        assert lines and _ERROR_LINE.match(lines[-1]), f"{argv}: no error line: {err!r}"
        if lines[-1].startswith("startrack: error:"):
            assert len(lines) == 1, f"{argv}: more than one line on stderr: {err!r}"
        else:  # argparse: its usage lines, then one error line
            assert lines[0].startswith("usage:"), f"{argv}: {err!r}"


@CLI_FUZZ
@given(data=st.data())
def test_cli_detect_options(files: dict[str, Path], data: st.DataObject) -> None:
    image = data.draw(_path_choice(files, ["image.png", "image.fits", "garbage.png", "garbage.fits", "unicode",
                                           "missing", "empty"]))
    spec: dict[str, st.SearchStrategy[str] | None] = {
        "--json": None, "--force": None, "--max-stars": OPTION_VALUES, "--k-sigma": OPTION_VALUES,
        "--centroid": st.sampled_from(["roi", "iwc", "fit", "bogus"]), "--local-background": OPTION_VALUES,
        "--psf-sigma-px": OPTION_VALUES, "--gain": OPTION_VALUES, "--overlay": _outputs(files, [".png", ".txt"]),
        "--camera": _path_choice(files, ["camera", "bad.toml", "missing", "csv"]),
    }
    _check_cli(["detect", image, *data.draw(_options(spec))])


@CLI_FUZZ
@given(data=st.data())
def test_cli_solve_options(files: dict[str, Path], data: st.DataObject) -> None:
    inputs = data.draw(st.lists(_path_choice(files, ["image.png", "image.fits", "garbage.fits", "missing"]),
                                max_size=2))
    spec: dict[str, st.SearchStrategy[str] | None] = {
        "--centroids": _path_choice(files, ["csv", "bad.csv", "image.png", "missing"]),
        "--fov-deg": OPTION_VALUES, "--fov-max-error-deg": OPTION_VALUES, "--width-px": OPTION_VALUES,
        "--height-px": OPTION_VALUES, "--timeout-s": st.sampled_from(["0", "0.2", "-1", "nan", "inf", "abc"]),
        "--max-centroids": OPTION_VALUES, "--json": None, "--gain": OPTION_VALUES,
        "--camera": _path_choice(files, ["camera", "bad.toml", "missing"]),
        "--catalog": _path_choice(files, ["catalog", "missing", "csv"]),
        "--overlay": _outputs(files, [".png"]), "--wcs": _outputs(files, [".fits"]),
    }
    options = data.draw(_options(spec))
    if "--timeout-s" not in options:
        options += ["--timeout-s", "0.2"]  # a solve that runs is bounded; the option itself is fuzzed above
    _check_cli(["solve", *inputs, *options])


@CLI_FUZZ
@given(data=st.data())
def test_cli_track_options(files: dict[str, Path], data: st.DataObject) -> None:
    where = data.draw(st.one_of(
        _path_choice(files, ["frames", "empty", "missing", "image.png"]).map(lambda p: [p]),
        st.sampled_from(["zenith", "mount", "slew", "bogus"]).map(lambda s: ["--scenario", s]),
    ))
    spec: dict[str, st.SearchStrategy[str] | None] = {
        "--interval-s": OPTION_VALUES, "--exposure-s": OPTION_VALUES, "--seed": OPTION_VALUES,
        "--prior": OPTION_VALUES, "--latitude-deg": OPTION_VALUES, "--longitude-deg": OPTION_VALUES,
        "--start-utc": OPTION_VALUES, "--pressure-hpa": OPTION_VALUES, "--temperature-c": OPTION_VALUES,
        "--gain": OPTION_VALUES, "--camera": _path_choice(files, ["camera", "bad.toml", "missing"]),
        "-o": _outputs(files, [".csv", ".json", ".txt"]), "--plot": _outputs(files, [".png", ".pdf"]),
        "--force": None,
    }
    options = data.draw(_options(spec))
    # Simulated series are bounded to a few frames: the frame count is fuzzed only where it cannot be large.
    frames = data.draw(st.sampled_from(["-3", "0", "1", "2", "x"]))
    _check_cli(["track", *where, "--frames", frames, *options])
