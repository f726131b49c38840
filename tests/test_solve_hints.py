"""Sky hints, pixel-scale bounds, epoch and detection options on `startrack solve` (issue 13), and the Python
result's WCS, rotation and dict."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from startrack.cli.main import main as cli_main

SKY = Path(__file__).resolve().parents[2] / "shared" / "data" / "sky-images"
ARCSEC = math.pi / 180 / 3600
ESA = "esa-tetra3/2019-07-29T204726_Alt40_Azi-45_Try1.tiff"


def _reference() -> dict[str, dict[str, str]]:
    if not (SKY / "reference.tsv").is_file():
        pytest.skip("no shared sky-images")
    with (SKY / "reference.tsv").open() as fh:
        return {r["file"]: r for r in csv.DictReader(fh, delimiter="\t")}


def _boresight_error_arcsec(ra_deg: float, dec_deg: float, ref: dict[str, str]) -> float:
    from startrack.catalog import angle_between_deg, v_icrs_from_ra_dec_deg

    return float(angle_between_deg(v_icrs_from_ra_dec_deg(ra_deg, dec_deg),
                                   v_icrs_from_ra_dec_deg(float(ref["ra_deg"]), float(ref["dec_deg"])))) * 3600


@pytest.mark.parametrize("name", ["cedar-contrib/orion2.jpg", ESA, "cedar-contrib/virgo.jpg"])
def test_a_hint_at_the_truth_solves_within_30_arcsec(name: str) -> None:
    from startrack.schema import validate
    from startrack.solve import SkyHint, solve_image

    ref = _reference()[name]
    hint = SkyHint(float(ref["ra_deg"]), float(ref["dec_deg"]), 5.0)
    sol = solve_image(SKY / name, hint=hint)
    r = sol.result
    assert sol.solved and sol.status == "solved" and r.ra_deg is not None and r.dec_deg is not None
    assert _boresight_error_arcsec(r.ra_deg, r.dec_deg, ref) < 30.0
    assert sol.hint_separation_deg is not None and sol.hint_separation_deg < 30.0 / 3600 + 1e-9
    d = sol.to_dict()
    assert validate(d) == [] and d["hint"] == {"ra_deg": hint.ra_deg, "dec_deg": hint.dec_deg, "radius_deg": 5.0}


def test_a_hint_40_deg_off_fails_and_says_the_hint_excluded_it(capsys: pytest.CaptureFixture[str]) -> None:
    ref = _reference()[ESA]
    dec = float(ref["dec_deg"]) - 40.0
    code = cli_main(["solve", str(SKY / ESA), "--ra-deg", ref["ra_deg"], "--dec-deg", f"{dec}", "--radius-deg", "5"])
    out = capsys.readouterr().out
    assert code == 1 and "no_match" in out and "the hint excluded the rest of the sky" in out
    assert "a larger --radius-deg, or no hint" in out


def test_a_solution_beyond_the_hint_radius_is_never_returned(capsys: pytest.CaptureFixture[str]) -> None:
    """8 deg off with a 5 deg radius: the core rejects the true attitude (its boresight is outside the cone) and
    every other candidate, so the frame does not solve (no wrong attitude inside the cone either), and the same
    frame with a 9 deg radius solves to the reference."""
    from startrack.solve import SkyHint, solve_image

    ref = _reference()["cedar-contrib/orion2.jpg"]
    ra, dec = float(ref["ra_deg"]), float(ref["dec_deg"])
    sol = solve_image(SKY / "cedar-contrib/orion2.jpg", hint=SkyHint(ra, dec + 8.0, 5.0))
    assert not sol.result.solved and not sol.solved and sol.status == "no_match"
    with pytest.raises(Exception, match="unsolved"):
        sol.to_wcs()
    sol = solve_image(SKY / "cedar-contrib/orion2.jpg", hint=SkyHint(ra, dec + 8.0, 9.0))
    assert sol.solved and sol.hint_separation_deg == pytest.approx(8.0, abs=0.05)
    code = cli_main(["solve", str(SKY / "cedar-contrib/orion2.jpg"), "--ra-deg", ref["ra_deg"], "--dec-deg",
                     f"{dec + 8.0}", "--radius-deg", "5", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 1 and d["status"] == "no_match" and d["solved"] is False


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--ra-deg", "10", "--dec-deg", "20"], "missing --radius-deg"),
    (["--ra-deg", "10", "--dec-deg", "95", "--radius-deg", "5"], "--dec-deg = 95.0: must be a number in [-90, 90]"),
    (["--ra-deg", "400", "--dec-deg", "5", "--radius-deg", "5"], "--ra-deg = 400.0: must be a number in [0, 360]"),
    (["--ra-deg", "1", "--dec-deg", "5", "--radius-deg", "0"], "--radius-deg = 0.0: must be a number in (0, 180]"),
    (["--scale-low", "30"], "missing --scale-high"),
    (["--scale-low", "40", "--scale-high", "30"], "--scale-high (30) must be >= --scale-low (40)"),
    (["--scale-low", "30", "--scale-high", "40", "--fov-deg", "10"], "not both"),
    (["--epoch", "5000"], "--epoch must be a Julian year"),
    (["--k-sigma", "0"], "--k-sigma = 0.0"),
    (["--local-background", "3"], "--local-background = 3"),
    (["--gain", "-1"], "--gain = -1.0"),
])
def test_bad_hints_and_options_are_one_line_naming_the_field(argv: list[str], fragment: str,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    _reference()
    assert cli_main(["solve", str(SKY / ESA), *argv]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_hints_file_gives_each_input_its_own_hint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refs = _reference()
    names = [ESA, "cedar-contrib/pleiades.jpg"]
    hints = tmp_path / "hints.csv"
    with hints.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "ra_deg", "dec_deg", "radius_deg"])
        w.writerow([Path(ESA).name, refs[ESA]["ra_deg"], refs[ESA]["dec_deg"], 2])  # by name
        w.writerow([str(SKY / names[1]), refs[names[1]]["ra_deg"], refs[names[1]]["dec_deg"], 3])  # by path
    code = cli_main(["solve", *(str(SKY / n) for n in names), "--hints", str(hints), "--json"])
    docs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 0 and [d["status"] for d in docs] == ["solved", "solved"]
    assert [d["hint"]["radius_deg"] for d in docs] == [2.0, 3.0]
    for n, d in zip(names, docs, strict=True):
        assert _boresight_error_arcsec(d["ra_deg"], d["dec_deg"], refs[n]) < 30.0
    bad = tmp_path / "bad.csv"
    bad.write_text("file,ra_deg,dec_deg,radius_deg\nnot_an_input.jpg,1,2,3\n")
    assert cli_main(["solve", str(SKY / ESA), "--hints", str(bad)]) == 2
    assert "line 2: 'not_an_input.jpg' is not one of the inputs" in capsys.readouterr().err
    bad.write_text("file,ra_deg,dec_deg\nx.jpg,1,2\n")
    assert cli_main(["solve", str(SKY / ESA), "--hints", str(bad)]) == 2
    assert "missing column 'radius_deg'" in capsys.readouterr().err


def test_pixel_scale_bounds_instead_of_an_fov(capsys: pytest.CaptureFixture[str]) -> None:
    ref = _reference()[ESA]
    scale = float(ref["pixel_scale_arcsec"])
    assert cli_main(["solve", str(SKY / ESA), "--scale-low", f"{scale * 0.95}", "--scale-high", f"{scale * 1.05}",
                     "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    (lo, hi), = d["searched"]["fov_ranges_deg"]
    assert lo < float(ref["fov_width_deg"]) < hi and hi - lo < 1.2
    assert _boresight_error_arcsec(d["ra_deg"], d["dec_deg"], ref) < 30.0
    # Bounds that exclude the frame's scale: not solved (searched only there).
    assert cli_main(["solve", str(SKY / ESA), "--scale-low", f"{scale * 1.6}", "--scale-high", f"{scale * 1.7}",
                     "--json", "--timeout-s", "1"]) == 1
    assert json.loads(capsys.readouterr().out)["status"] != "solved"


def test_epoch_solves_with_the_catalog_at_that_epoch(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    from startrack.solve import catalog_at

    monkeypatch.setenv("STARTRACK_CACHE_DIR", str(tmp_path / "cache"))
    ref = _reference()[ESA]
    assert cli_main(["solve", str(SKY / ESA), "--epoch", "2019.6", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["status"] == "solved" and "epoch J2019.6" in d["searched"]["catalog"]
    assert _boresight_error_arcsec(d["ra_deg"], d["dec_deg"], ref) < 30.0
    assert catalog_at(7.5, 2019.6).epoch_jyear == pytest.approx(2019.6)
    assert cli_main(["solve", str(SKY / ESA), "--epoch", "2019.6", "--catalog", "x.stcat"]) == 2
    assert "--catalog has its own epoch" in capsys.readouterr().err


def test_detect_and_solve_report_the_same_stars(capsys: pytest.CaptureFixture[str]) -> None:
    """One detector: on the same frame with the same options, `detect --json` lists exactly the centroids `solve
    --json` starts from (the defaults, and other options)."""
    _reference()
    for extra in ([], ["--k-sigma", "8", "--local-background", "64", "--max-stars", "30"]):
        assert cli_main(["detect", str(SKY / ESA), "--json", *extra]) == 0
        det = json.loads(capsys.readouterr().out)
        assert cli_main(["solve", str(SKY / ESA), "--json", *extra]) == 0
        sol = json.loads(capsys.readouterr().out)
        assert det["detection"] == sol["detection"]
        assert len(det["stars"]) >= 9
        assert [(s["x_px"], s["y_px"]) for s in det["stars"]] == [(s["x_px"], s["y_px"]) for s in sol["stars"]]
        assert [s["sigma_px"] for s in det["stars"]] == pytest.approx([s["sigma_px"] for s in sol["stars"]], abs=1e-12)
        assert sol["status"] == "solved"


def test_solution_to_wcs_rotation_and_dict_agree() -> None:
    from astropy.wcs import WCS
    from scipy.spatial.transform import Rotation

    from startrack.catalog import load_catalog
    from startrack.schema import validate
    from startrack.solve import solve_image

    _reference()
    sol = solve_image(SKY / ESA)
    w = sol.to_wcs()
    assert isinstance(w, WCS) and isinstance(sol.rotation(), Rotation)
    d = sol.to_dict()
    assert validate(d) == [] and d["cam_from_icrs_xyzw"] == pytest.approx(sol.rotation().as_quat().tolist())
    cat = load_catalog()
    for m in d["matches"]:
        # Through the astropy WCS, each matched centroid lands on its catalog star within its residual + 0.05".
        ra, dec = sol.pixel_to_sky([[m["x_px"], m["y_px"]]])
        v = np.asarray(cat.v_icrs)[cat.find_hip(m["hip"])]
        u = np.array([np.cos(np.radians(dec[0])) * np.cos(np.radians(ra[0])),
                      np.cos(np.radians(dec[0])) * np.sin(np.radians(ra[0])), np.sin(np.radians(dec[0]))])
        err = math.degrees(math.atan2(np.linalg.norm(np.cross(u, v)), float(u @ v))) * 3600
        assert err < m["residual_arcsec"] + 0.05


def test_progress_bar_only_on_a_terminal_and_never_with_json(monkeypatch: pytest.MonkeyPatch) -> None:
    from startrack.cli.progress import Progress, progress_for

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stderr", Tty())
    assert progress_for(False, 21).enabled and not progress_for(True, 21).enabled
    assert not progress_for(False, 1).enabled
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert not progress_for(False, 21).enabled
    buf = io.StringIO()
    p = Progress(True, buf, width=10)
    p(0, 4, "a.jpg")
    p(2, 4, "b.jpg")
    p.clear()
    p(4, 4)
    text = buf.getvalue()
    assert "[#####.....] 2/4 b.jpg" in text and text.endswith("[##########] 4/4\n")
    off = io.StringIO()
    Progress(False, off)(1, 2, "x")
    assert off.getvalue() == ""
