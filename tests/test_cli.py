"""The command line: demo and stars give correct content; user mistakes are one line and exit status 2."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from startrack.cli.main import main


def test_demo_solves_a_simulated_frame(capsys: pytest.CaptureFixture[str]) -> None:
    """The demo simulates, detects and identifies a frame: the solution is within arcseconds of the truth and every
    identified star is a star of the frame."""
    assert main(["demo", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    err = re.search(r"error \(camera x, y, roll\): ([-\d.]+), ([-\d.]+), ([-\d.]+) arcsec", out)
    assert err, out
    ex, ey, ez = (abs(float(v)) for v in err.groups())
    assert ex < 10 and ey < 10 and ez < 120
    ident = re.search(r"identities: (\d+) of (\d+)", out)
    assert ident and ident.group(1) == ident.group(2) and int(ident.group(2)) >= 10


def test_stars_json_positions_are_on_the_sensor_and_match_the_camera(capsys: pytest.CaptureFixture[str]) -> None:
    from startrack import default_camera, quaternion_to_matrix

    assert main(["stars", "--ra-deg", "83.8", "--dec-deg", "-5.4", "--roll-deg", "30", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    cam = default_camera().camera
    stars = doc["stars"]
    assert len(stars) > 5
    mags = [s["mag_v"] for s in stars]
    assert mags == sorted(mags)
    r = quaternion_to_matrix(np.array(doc["cam_from_icrs_xyzw"]))
    for s in stars:
        assert 0 <= s["x_px"] < cam.width_px and 0 <= s["y_px"] < cam.height_px
        ra, dec = math.radians(s["ra_deg"]), math.radians(s["dec_deg"])
        v_icrs = np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
        xy = cam.ray_to_pixel((r @ v_icrs)[None, :])[0]
        assert xy == pytest.approx([s["x_px"], s["y_px"]], abs=1e-6)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["stars", "--ra-deg", "10", "--dec-deg", "95"], "--dec-deg"),
        (["stars", "--ra-deg", "nan", "--dec-deg", "0"], "--ra-deg"),
        (["stars", "--ra-deg", "10", "--dec-deg", "0", "--camera", "/nonexistent/cam.toml"], "cam.toml"),
        (["stars", "--ra-deg", "10", "--dec-deg", "0", "--catalog", "/nonexistent/x.stcat"], "x.stcat"),
    ],
)
def test_user_mistakes_are_one_line_and_status_2(argv: list[str], fragment: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("startrack: error:") and "\n" not in err and fragment in err


def test_a_broken_pipe_exits_quietly() -> None:
    """``startrack ... | head -1``: the reader closes the pipe early; no traceback and no error line."""
    import subprocess
    import sys

    cmd = f"{sys.executable} -m startrack.cli.main stars --ra-deg 83.8 --dec-deg -5.4 --roll-deg 0 | head -c 10"
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd} > /dev/null"], capture_output=True, text=True,
                       timeout=120)
    assert r.stderr == "", r.stderr


@pytest.mark.filterwarnings("ignore:File may have been truncated")
def test_a_header_claiming_a_huge_frame_is_refused_before_decoding(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A 20,000 x 20,000 PNG (small on disk) and a FITS header claiming 100,000 x 100,000 pixels: one error line
    naming the file and the limit, exit 2, no traceback and no attempt to decode."""
    import numpy as np
    from astropy.io import fits
    from PIL import Image

    png = tmp_path / "huge.png"
    Image.new("L", (20_000, 20_000)).save(png)
    hdr = fits.Header()
    hdr["SIMPLE"], hdr["BITPIX"], hdr["NAXIS"], hdr["NAXIS1"], hdr["NAXIS2"] = True, 16, 2, 100_000, 100_000
    fit = tmp_path / "huge.fits"
    fit.write_bytes(hdr.tostring().encode() + np.zeros(2880, np.uint8).tobytes())
    for path in (png, fit):
        for cmd in (["detect", str(path)], ["solve", str(path)]):
            assert main(cmd) == 2
            err = capsys.readouterr().err
            assert str(path) in err and "100 Mpx" in err, err


def test_bad_files_and_options_are_one_line_and_exit_2(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Issue 12's causes of tracebacks: a non-UTF-8 centroid CSV, a deeply nested camera TOML, garbage and
    object-dtype .npy frames in a track folder, integers that do not fit the core, a date that is not one."""
    import numpy as np

    frame = tmp_path / "frame.fits"
    assert main(["simulate", "--random", "--seed", "3", "-o", str(frame)]) == 0
    capsys.readouterr()
    csv_bad = tmp_path / "bad.csv"
    csv_bad.write_bytes(b"x_px,y_px\n\xff\xfe1,2\n")
    toml_deep = tmp_path / "deep.toml"
    toml_deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    npy = tmp_path / "frames"
    npy.mkdir()
    (npy / "a.npy").write_bytes(b"not a numpy file at all")
    np.save(npy / "b.npy", np.array([{"x": 1}, None], dtype=object), allow_pickle=True)
    cases = [
        (["solve", "--centroids", str(csv_bad), "--fov-deg", "15", "--width-px", "1024", "--height-px", "1024"],
         "UTF-8"),
        (["solve", str(frame), "--camera", str(toml_deep)], "nested"),
        (["track", str(npy)], ".npy"),
        (["solve", str(frame), "--max-centroids", "-5"], "--max-centroids"),
        (["solve", "--centroids", str(csv_bad), "--fov-deg", "15", "--width-px", "10000000000000", "--height-px", "9"],
         "--width-px"),
        (["detect", str(frame), "--local-background", "100000000000000000000"], "--local-background"),
        (["track", "--scenario", "zenith", "--frames", "3", "--start-utc", "not-a-date"], "start_utc"),
    ]
    for argv, word in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and word in err, (argv, err)


def test_sample_writes_the_shipped_frame_and_never_overwrites(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`startrack sample -o F` writes the shipped real frame (it solves: the README's example); a second run
    refuses to replace it, --overwrite replaces it."""
    out = tmp_path / "photo.jpg"
    assert main(["sample", "-o", str(out)]) == 0 and out.stat().st_size > 50_000
    assert main(["solve", str(out), "--fov-deg", "10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["status"] == "solved"
    out.write_bytes(b"mine")
    assert main(["sample", "-o", str(out)]) == 2
    assert "not overwritten" in capsys.readouterr().err and out.read_bytes() == b"mine"
    assert main(["sample", "-o", str(out), "--overwrite"]) == 0 and out.stat().st_size > 50_000
