"""Tracking mode from Python: the bound tracker, the Section VI series, the ``startrack track`` command."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from startrack._core import Tracker, quaternion_from_pointing
from startrack.cli.main import main
from startrack.errors import InvalidParameterError, ShapeError
from startrack.sequences import SIDEREAL_DEG_S, SeriesParams, run_series
from startrack.simulate import FrameSimulator

ARCSEC_DEG = 1 / 3600.0  # one arcsecond in degrees (the other test modules' ARCSEC is in radians)


@pytest.fixture(scope="module")
def fs() -> FrameSimulator:
    return FrameSimulator(exposure_s=0.2, cosmic_rays=False)


def _angle_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    d = abs(float(np.dot(q1, q2)))
    return math.degrees(2 * math.acos(min(1.0, d)))


def test_tracker_acquires_tracks_and_never_reports_a_lens_cap_frame(fs: FrameSimulator) -> None:
    q = np.asarray(quaternion_from_pointing(40.0, 30.0, 10.0))
    prior = np.asarray(quaternion_from_pointing(40.2, 30.1, 10.0))
    tr = Tracker(fs.catalog, fs.camera.camera, prior, gain_e_per_dn=fs.sensor.gain_e_per_dn, psf_sigma_px=1.0)
    states = []
    for k in range(12):
        img = fs.render(q, seed=k).image
        if 5 <= k < 9:
            img = np.full_like(img, 100)  # lens cap: background only
        r = tr.step(img, 0.1 * k)
        states.append(r.state)
        if r.valid:
            assert _angle_deg(r.quaternion_xyzw, q) < 30 * ARCSEC_DEG
            assert r.n_matched >= 4
            assert np.all(np.isfinite(r.covariance_cam_rad2))
        else:
            assert r.failure is not None
    assert states[0] == "acquired"
    assert states[1:5] == ["tracking"] * 4
    assert all(s in ("coasting", "lost") for s in states[5:9])
    assert "lost" in states[5:9]
    r_lost = [s for s in states[5:9] if s == "lost"]
    assert r_lost
    assert states[9] == "acquired" and states[10:] == ["tracking", "tracking"]
    assert tr.window_hip.shape == tr.window_matched.shape
    assert tr.window_predicted_px.shape[1] == 2


@pytest.mark.parametrize(("field", "value", "words"), [
    ("seed", -1, "invalid seed = -1"),  # was an OverflowError traceback from the simulator (hostile suite)
    ("seed", 2**64 - 1, "0..2^64 - n_frames"),
    ("longitude_deg", float("nan"), "invalid longitude_deg = nan"),  # was a NaN series, silently
    ("temperature_c", -1e308, "absolute zero"),
    ("rate_deg_s", (0.0, float("inf"), 0.0), "invalid rate_deg_s"),
])
def test_series_params_refuse_what_would_be_misread(field: str, value: object, words: str) -> None:
    with pytest.raises(InvalidParameterError, match=re.escape(words)):
        SeriesParams(scenario="slew", n_frames=2, **{field: value})  # type: ignore[arg-type]


def test_tracker_input_errors(fs: FrameSimulator) -> None:
    tr = Tracker(fs.catalog, fs.camera.camera, np.asarray(quaternion_from_pointing(0.0, 0.0, 0.0)))
    with pytest.raises(ShapeError):
        tr.step(np.zeros((10, 10), np.uint16), 0.0)
    with pytest.raises(InvalidParameterError):
        tr.step(np.zeros((1024, 1024), np.int32), 0.0)
    tr.step(np.zeros((1024, 1024), np.uint16), 1.0)
    r = tr.step(np.zeros((1024, 1024), np.uint16), 1.0)  # time must increase: an outcome, not an attitude
    assert r.state == "rejected" and not r.valid and r.failure == "time_not_increasing"
    r = tr.step(np.zeros((1024, 1024), np.uint16), 0.5)
    assert r.state == "rejected" and r.failure == "time_not_increasing"
    with pytest.raises(InvalidParameterError):
        Tracker(fs.catalog, fs.camera.camera, max_window_px=8)


def test_zenith_series_drifts_at_the_sidereal_rate() -> None:
    s = run_series(SeriesParams(scenario="zenith", n_frames=25, frame_interval_s=2.0))
    st = s.stats
    assert st.n_valid == 25
    # RA drift = sidereal rate (within 0.3 %: noise over 48 s).
    assert st.ra_rate_deg_s == pytest.approx(SIDEREAL_DEG_S, rel=3e-3)
    # Dec and roll constant to the noise: a few arcsec at most, and the boresight within a few arcsec of truth.
    assert st.rms_dec_arcsec < 3.0
    assert st.rms_roll_arcsec < 10.0
    assert st.rms_cross_err_arcsec < 5.0
    # About a line in time (the precession ramp removed) the Dec scatter is the tracker's own: within a factor 2
    # of its QUEST sigma, and never above the RMS about the mean.
    assert st.rms_dec_detrended_arcsec <= st.rms_dec_arcsec and st.rms_roll_detrended_arcsec <= st.rms_roll_arcsec
    assert 0.5 * st.mean_sigma_cross_arcsec < st.rms_dec_detrended_arcsec < 2.0 * st.mean_sigma_cross_arcsec
    # Dec of the zenith = site latitude to precession/geodetic effects (< 0.3 deg).
    assert abs(float(np.nanmean(s.dec_deg)) - 34.2) < 0.3


def test_mount_series_noise_matches_the_covariance() -> None:
    s = run_series(SeriesParams(scenario="mount", n_frames=30, frame_interval_s=0.5))
    st = s.stats
    assert st.n_valid == 30
    assert abs(st.ra_rate_deg_s) * 15.0 * 3600 < 1.0  # no drift: < 1 arcsec over the series
    # NEA: the scatter is the QUEST sigma within a factor 2 either way (30 frames).
    assert 0.5 * st.mean_sigma_cross_arcsec < st.rms_dec_arcsec < 2.0 * st.mean_sigma_cross_arcsec
    assert st.rms_roll_arcsec < 2.0 * st.mean_sigma_roll_arcsec


def test_cli_track_scenario_writes_and_refuses_to_overwrite(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.json"
    png = tmp_path / "s.png"
    assert main(["track", "--scenario", "slew", "--frames", "8", "--interval-s", "0.1", "-o", str(out),
                 "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert doc["params"]["scenario"] == "slew" and len(doc["frames"]) == 8
    assert doc["frames"][0]["state"] == "acquired"
    assert all(f["state"] == "tracking" for f in doc["frames"][1:])
    assert png.stat().st_size > 10_000
    assert main(["track", "--scenario", "slew", "--frames", "3", "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["track", str(tmp_path)]) == 2  # a folder without frames


def test_lost_in_space_tracker_needs_no_prior_and_reacquires_after_a_jump(fs: FrameSimulator) -> None:
    from startrack.solve import load_index

    tr = Tracker(fs.catalog, fs.camera.camera, index=load_index(fs.catalog), gain_e_per_dn=fs.sensor.gain_e_per_dn,
                 psf_sigma_px=1.0)
    q_a = np.asarray(quaternion_from_pointing(120.0, -40.0, 75.0))
    q_b = np.asarray(quaternion_from_pointing(300.0, 20.0, -30.0))  # far away: only lost-in-space finds it
    states = []
    for k in range(8):
        q = q_a if k < 4 else q_b
        r = tr.step(fs.render(q, seed=100 + k).image, 0.1 * k)
        states.append(r.state)
        if r.valid:
            assert _angle_deg(r.quaternion_xyzw, q) < 30 * ARCSEC_DEG
    assert states[0] == "acquired" and states[1:4] == ["tracking"] * 3
    assert states[4] != "tracking" and "acquired" in states[4:7], states
    assert states[-1] == "tracking"
    with pytest.raises(InvalidParameterError, match="lost-in-space"):
        tr.set_prior(q_a)


def test_track_folder_without_prior_acquires_lost_in_space(fs: FrameSimulator, tmp_path, capsys) -> None:
    q = np.asarray(quaternion_from_pointing(210.0, 55.0, 5.0))
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(4):
        np.save(folder / f"f{k:02d}.npy", fs.render(q, seed=k).image)
    out = tmp_path / "series.json"
    assert main(["track", str(folder), "--interval-s", "0.5", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [f["state"] for f in doc["frames"]] == ["acquired", "tracking", "tracking", "tracking"]
    # Big-endian and 64-bit integer frames are the same pixels (they were refused as an unknown dtype).
    np.save(folder / "f01.npy", fs.render(q, seed=1).image.astype(">u2"))
    np.save(folder / "f02.npy", fs.render(q, seed=2).image.astype(np.int64))
    out.unlink()
    assert main(["track", str(folder), "--interval-s", "0.5", "-o", str(out)]) == 0
    assert [f["state"] for f in json.loads(out.read_text())["frames"]] == [f["state"] for f in doc["frames"]]
    # --frames -1 was a slice that silently dropped the last frame.
    capsys.readouterr()
    assert main(["track", str(folder), "--frames", "-1"]) == 2
    assert "--frames -1: must be an integer in 2..=1000000" in capsys.readouterr().err


@pytest.mark.parametrize("content, words", [
    # A 100-byte header claiming 10^10 pixels: refused before numpy allocates them (a MemoryError before).
    ("huge", "claims 100000 x 100000 pixels"),
    (b"not an npy file at all", "not a readable .npy array"),
    (None, "a frame must be a 2-D numeric array, got object"),
    (b"", "not a readable .npy array"),
])
def test_track_folder_npy_frames_are_checked_before_reading(fs: FrameSimulator, tmp_path, capsys, content,
                                                           words) -> None:  # type: ignore[no-untyped-def]
    folder = tmp_path / "frames"
    folder.mkdir()
    np.save(folder / "00.npy", fs.render(np.asarray(quaternion_from_pointing(1.0, 2.0, 3.0)), seed=0).image)
    bad = folder / "01.npy"
    if content is None:
        np.save(bad, np.array([[{"a": 1}, None]], dtype=object), allow_pickle=True)
    elif content == "huge":
        with bad.open("wb") as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<u2", "fortran_order": False,
                                                      "shape": (100_000, 100_000)})
            fh.write(bytes(64))
    else:
        bad.write_bytes(content)
    assert main(["track", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"startrack: error: {bad}: ") and words in err[-1], err
