"""Batch `startrack solve` (issue 13): folders and patterns in, a WCS and a match table per input out, nothing
replaced without --overwrite, JSON lines, a summary and an exit status."""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from startrack.cli.main import main as cli_main

SKY = Path(__file__).resolve().parents[2] / "shared" / "data" / "sky-images"


def _sky_folders() -> list[Path]:
    if not (SKY / "reference.tsv").is_file():
        pytest.skip("no shared sky-images")
    return sorted(p for p in SKY.iterdir() if p.is_dir())


def test_every_shared_frame_solves_into_a_wcs_and_a_match_table(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """One command solves the 21 shared frames into 21 WCS files and 21 match tables; astropy maps every matched
    star within its reported residual (plus 0.05"); rerunning without --overwrite changes nothing and says so."""
    from astropy.io import fits
    from astropy.wcs import FITSFixedWarning, WCS

    folders = _sky_folders()
    out = tmp_path / "out"
    code = cli_main(["solve", *map(str, folders), "--wcs", "--corr", "--out-dir", str(out), "--json", "--jobs", "2"])
    cap = capsys.readouterr()
    docs = [json.loads(line) for line in cap.out.splitlines()]
    n = sum(1 for f in folders for p in f.iterdir() if p.suffix.lower() in (".jpg", ".tiff", ".png", ".fits"))
    assert code == 0 and len(docs) == n == 21
    assert f"{n} inputs: {n} solved, 0 not solved" in cap.err
    for d in docs:
        assert d["status"] == "solved", d["input"]
        wcs_path, corr_path = Path(d["outputs"]["wcs"]), Path(d["outputs"]["corr"])
        assert wcs_path.parent == out and corr_path.name == Path(d["input"]).stem + ".corr.csv"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FITSFixedWarning)
            w = WCS(fits.getheader(wcs_path))
        rows = list(csv.DictReader(corr_path.open()))
        assert len(rows) == len(d["matches"]) >= 4
        for r in rows:
            # Our pixel centres are at +0.5; FITS pixels are 1-based at their centres.
            ra, dec = w.all_pix2world([[float(r["x_px"]) + 0.5, float(r["y_px"]) + 0.5]], 1)[0]
            a, b = math.radians(ra), math.radians(dec)
            c, e = math.radians(float(r["ra_deg"])), math.radians(float(r["dec_deg"]))
            sep = math.acos(min(1.0, math.sin(b) * math.sin(e) + math.cos(b) * math.cos(e) * math.cos(a - c)))
            assert math.degrees(sep) * 3600 <= float(r["residual_arcsec"]) + 0.05, (d["input"], r["hip"])
    stamps = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.iterdir()}
    assert cli_main(["solve", *map(str, folders), "--wcs", "--corr", "--out-dir", str(out)]) == 0
    cap = capsys.readouterr()
    assert f"{n} inputs: 0 solved, 0 not solved, {n} skipped (outputs exist)" in cap.err
    assert "not overwritten" in cap.err
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.iterdir()} == stamps


def test_patterns_conflicts_and_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A quoted glob pattern expands sorted; a file name for an output with several inputs, two inputs writing one
    file, or an output replacing its input are usage errors; --overwrite replaces."""
    from startrack.simulate import simulate_frame
    from startrack.camera import default_camera
    from astropy.io import fits

    cam = default_camera()
    for k, seed in enumerate((3, 4)):
        img = simulate_frame(cam, np.array([0.1 * k, 0.2, 0.3, 0.9]) / np.linalg.norm([0.1 * k, 0.2, 0.3, 0.9]),
                             seed=seed).image
        fits.PrimaryHDU(img).writeto(tmp_path / f"f{k}.fits")
    pattern = os.fspath(tmp_path / "f*.fits")
    assert cli_main(["solve", pattern, "--json"]) == 0
    docs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [Path(d["input"]).name for d in docs] == ["f0.fits", "f1.fits"]
    assert all(d["status"] == "solved" for d in docs)

    assert cli_main(["solve", pattern, "--wcs", str(tmp_path / "one.wcs")]) == 2
    assert "needs exactly one input" in capsys.readouterr().err
    (tmp_path / "sub").mkdir()
    fits.PrimaryHDU(np.zeros((8, 8), np.uint16)).writeto(tmp_path / "sub" / "f0.fits")
    assert cli_main(["solve", str(tmp_path / "f0.fits"), str(tmp_path / "sub" / "f0.fits"), "--wcs",
                     "--out-dir", str(tmp_path / "o")]) == 2
    assert "would both write" in capsys.readouterr().err
    assert cli_main(["solve", pattern, "--corr", "--out-dir", str(tmp_path / "f0.fits")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert cli_main(["solve", str(tmp_path / "f0.fits"), "--wcs", str(tmp_path / "f0.fits")]) == 2
    assert "would replace the input" in capsys.readouterr().err
    assert cli_main(["solve", str(tmp_path / "nothing*.fits")]) == 2
    assert "no file matches" in capsys.readouterr().err

    wcs = tmp_path / "f0.wcs"
    assert cli_main(["solve", str(tmp_path / "f0.fits"), "--wcs"]) == 0 and wcs.is_file()
    wcs.write_bytes(b"mine")
    assert cli_main(["solve", str(tmp_path / "f0.fits"), "--wcs"]) == 0
    assert "not overwritten" in capsys.readouterr().err and wcs.read_bytes() == b"mine"
    assert cli_main(["solve", str(tmp_path / "f0.fits"), "--wcs", "--overwrite"]) == 0
    assert wcs.read_bytes() != b"mine"


def test_camera_default_and_a_bad_input_in_a_batch(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--camera default` is the shipped camera on solve and detect; in a batch an input the solver refuses (a frame
    of another size than the camera) is an error line, the others still solve, and the status is 1."""
    from astropy.io import fits

    from startrack.camera import default_camera
    from startrack.simulate import simulate_frame

    good = tmp_path / "good.fits"
    fits.PrimaryHDU(simulate_frame(default_camera(), np.array([0.1, 0.2, 0.3, 0.927]) / np.linalg.norm(
        [0.1, 0.2, 0.3, 0.927]), seed=5).image).writeto(good)
    small = tmp_path / "small.fits"
    fits.PrimaryHDU(np.full((64, 80), 100, np.uint16)).writeto(small)
    assert cli_main(["solve", str(good), "--camera", "default"]) == 0
    assert "(camera)" in capsys.readouterr().out
    assert cli_main(["detect", str(good), "--camera", "default"]) == 0
    capsys.readouterr()
    assert cli_main(["solve", str(good), str(small), "--camera", "default"]) == 1
    cap = capsys.readouterr()
    assert "small.fits: error: shape mismatch" in cap.out and "good.fits: solved" in cap.out
    assert "2 inputs: 1 solved, 1 not solved" in cap.err
    assert cli_main(["solve", str(small), "--camera", "default"]) == 2
    assert "shape mismatch" in capsys.readouterr().err


def test_mirrored_copies_of_the_shared_frames_solve_with_parity(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13: a left-right mirrored copy of every shared frame solves, reports parity -1, and its WCS maps each
    identified star of the mirrored image within its residual (plus 0.05") of its catalog position."""
    from astropy.io import fits
    from astropy.wcs import FITSFixedWarning, WCS
    from PIL import Image

    from startrack.io import load_image

    frames = sorted(p for f in _sky_folders() for p in f.iterdir() if p.suffix.lower() in (".jpg", ".tiff"))
    src = tmp_path / "mirrored"
    src.mkdir()
    for p in frames:
        px = load_image(p).pixels[:, ::-1]
        bits = np.uint16 if px.max() > 255 else np.uint8
        Image.fromarray(np.clip(px, 0, np.iinfo(bits).max).astype(bits)).save(src / (p.stem + ".png"))
    out = tmp_path / "out"
    code = cli_main(["solve", str(src), "--wcs", "--corr", "--out-dir", str(out), "--json", "--jobs", "2"])
    docs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(docs) == len(frames) == 21
    assert [d["input"] for d in docs if d["status"] != "solved"] == [] and code == 0
    assert all(d["parity"] == -1 for d in docs)
    for d in docs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FITSFixedWarning)
            w = WCS(fits.getheader(d["outputs"]["wcs"]))
        for r in csv.DictReader(open(d["outputs"]["corr"])):
            ra, dec = w.all_pix2world([[float(r["x_px"]) + 0.5, float(r["y_px"]) + 0.5]], 1)[0]
            a, b = math.radians(ra), math.radians(dec)
            c, e = math.radians(float(r["ra_deg"])), math.radians(float(r["dec_deg"]))
            sep = math.acos(min(1.0, math.sin(b) * math.sin(e) + math.cos(b) * math.cos(e) * math.cos(a - c)))
            assert math.degrees(sep) * 3600 <= float(r["residual_arcsec"]) + 0.05, (d["input"], r["hip"])


def test_image_solution_helpers_round_trip() -> None:
    """`ImageSolution.wcs()`, `pixel_to_sky`, `sky_to_pixel` and `rotation()` agree with each other and with the
    matches: pixel -> sky -> pixel within 1e-6 px, each match's sky position within its residual of the catalog's."""
    from startrack.camera import default_camera
    from startrack.catalog import load_catalog, ra_dec_deg
    from startrack.simulate import simulate_frame
    from startrack.solve import solve_image

    q = np.array([0.3, -0.2, 0.1, 0.927])
    q /= np.linalg.norm(q)
    sol = solve_image(simulate_frame(default_camera(), q, seed=8).image)
    assert sol.result.solved and sol.parity == 1
    xy = sol.image_px(sol.result.match_xy_px)
    ra, dec = sol.pixel_to_sky(xy)
    assert np.allclose(sol.sky_to_pixel(ra, dec), xy, atol=1e-6)
    cat = load_catalog()
    cra, cdec = ra_dec_deg(cat.v_icrs[np.asarray(sol.result.match_catalog_index)])
    sep = np.degrees(np.arccos(np.clip(np.sin(np.radians(dec)) * np.sin(np.radians(cdec)) + np.cos(np.radians(dec))
                                       * np.cos(np.radians(cdec)) * np.cos(np.radians(ra - cra)), -1, 1))) * 3600
    assert np.all(sep <= np.asarray(sol.result.match_residual_arcsec) + 0.05)
    boresight = sol.rotation().inv().apply([0.0, 0.0, 1.0])
    assert np.allclose(ra_dec_deg(boresight)[0], sol.result.ra_deg) and np.allclose(ra_dec_deg(boresight)[1],
                                                                                     sol.result.dec_deg)
