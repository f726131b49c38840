"""startrack.calibrate: recovery of a simulated camera, degeneracies reported, bad input, the CLI, sensitivity."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from startrack.calibrate import calibrate, fit_camera
from startrack.calibrate import sensitivity as S
from startrack.camera import default_camera, load_camera
from startrack.cli.main import main
from startrack.errors import InvalidParameterError
from startrack.simulate import FrameSimulator
from startrack.solve import solve_image

TRUTH = {"k1": -0.05, "k2": 0.02, "principal_point_px": (520.3, 505.7), "tilt_x_deg": 0.1, "tilt_y_deg": -0.05}


@pytest.fixture(scope="module")
def truth_desc():  # type: ignore[no-untyped-def]
    return dataclasses.replace(default_camera(), **TRUTH)


@pytest.fixture(scope="module")
def frames(truth_desc):  # type: ignore[no-untyped-def]
    fs = FrameSimulator(truth_desc)
    rng = np.random.default_rng(7)
    out = []
    while len(out) < 6:
        img = fs.render(Rotation.random(random_state=rng).as_quat(), seed=len(out) + 1).image
        if solve_image(img, camera=default_camera().camera).solved:
            out.append(img)
    return out


@pytest.fixture(scope="module")
def cal_all(frames):  # type: ignore[no-untyped-def]
    return calibrate(frames, default_camera(), max_sigma_px=math.inf, max_correlation=1.0)


def test_recovers_simulated_camera_within_sigma(cal_all, truth_desc) -> None:  # type: ignore[no-untyped-def]
    c = truth_desc.camera
    truth = {"focal_length_px": c.focal_length_px, "x0_px": 520.3, "y0_px": 505.7, "tilt_x_deg": 0.1,
             "tilt_y_deg": -0.05, "k1": -0.05, "k2": 0.02}
    for name, t in truth.items():
        p = cal_all.fit.parameter(name)
        assert not p.fixed
        assert abs(p.value - t) < 4.0 * p.sigma, (name, p.value, t, p.sigma)
    f = cal_all.fit.parameter("focal_length_px")
    assert abs(f.value - c.focal_length_px) / c.focal_length_px < 1e-4
    assert cal_all.fit.rms_px < 0.6 * cal_all.fit.rms_before_px  # the start camera has no distortion


def test_default_fit_fixes_the_principal_point_it_cannot_determine(cal_all) -> None:  # type: ignore[no-untyped-def]
    # With tilt free, the principal point is held only by the weak distortion centre: sigma of pixels (> 1 px).
    assert cal_all.fit.parameter("x0_px").sigma > 1.0
    fit = fit_camera([s.observations for s in cal_all.frames], default_camera().camera)
    assert fit.parameter("x0_px").fixed and fit.parameter("y0_px").fixed
    assert any("x0_px not determined" in n for n in fit.notes)
    assert fit.parameter("x0_px").value == 512.0


def test_one_frame_pinhole_tilt_and_principal_point_reported_fixed(frames) -> None:  # type: ignore[no-untyped-def]
    cal = calibrate(frames[:1], default_camera())
    fixed = {p.name for p in cal.fit.parameters if p.fixed}
    assert {"x0_px", "y0_px"} <= fixed
    assert "not determined" in cal.report_text()
    assert not cal.fit.parameter("focal_length_px").fixed


def test_camera_file_round_trip_and_solves(cal_all, frames, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "cam.toml"
    cal_all.save(path)
    desc = load_camera(path)
    assert desc.camera == cal_all.fit.camera
    assert "calibration" in desc.extra and "detector" in desc.extra  # the start's sections are kept
    assert solve_image(frames[0], camera=desc.camera).solved
    with pytest.raises(FileExistsError):
        cal_all.save(path)


def test_bad_input_is_a_named_error(frames) -> None:  # type: ignore[no-untyped-def]
    noise = np.random.default_rng(0).normal(100, 3, size=(1024, 1024)).astype(np.uint16)
    with pytest.raises(InvalidParameterError, match="frame 1: did not solve"):
        calibrate([frames[0], noise], default_camera())
    with pytest.raises(InvalidParameterError, match="no frames"):
        calibrate([], default_camera())
    with pytest.raises(InvalidParameterError, match="unknown parameter"):
        calibrate(frames[:1], default_camera(), fix=("focal",))


def test_too_few_stars_for_the_parameters(cal_all) -> None:  # type: ignore[no-untyped-def]
    obs = cal_all.frames[0].observations
    tiny = dataclasses.replace(obs, xy_px=obs.xy_px[:4], sigma_px=obs.sigma_px[:4], v_icrs=obs.v_icrs[:4],
                               hip=obs.hip[:4])
    with pytest.raises(InvalidParameterError, match="too few stars"):
        fit_camera([tiny], default_camera().camera)


def test_cli_errors_exit_2_without_traceback(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text("[sensor\n")
    frame = tmp_path / "f.npy"
    np.save(frame, np.zeros((8, 8), np.uint16))
    assert main(["calibrate", str(frame), "--camera", str(bad), "-o", str(tmp_path / "o.toml")]) == 2
    err = capsys.readouterr().err
    assert "not a valid TOML" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    out = tmp_path / "exists.toml"
    out.write_text("x")
    assert main(["calibrate", str(frame), "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert out.read_text() == "x"


def test_sensitivity_first_order_matches_monte_carlo() -> None:
    desc = default_camera()
    fields = S.simulate_fields(desc, 12, seed=3)
    assert len(fields.xy_px) >= 10
    for kind, err in (("focal_length", 1e-3), ("tilt", 1.0)):
        (p,) = S.monte_carlo(fields, desc.camera, kind, [err])
        assert p.cross_rms == pytest.approx(p.cross_rms_analytic, rel=0.15)
        assert p.roll_rms == pytest.approx(p.roll_rms_analytic, rel=0.15)
    (f,) = S.monte_carlo(fields, desc.camera, "focal_length", [1e-3])
    (t,) = S.monte_carlo(fields, desc.camera, "tilt", [1.0])
    base = S.baseline(fields, desc.camera)
    assert f.cross_rms > 2 * base[0] and f.roll_rms == pytest.approx(base[1], rel=0.02)  # Fig. 23
    assert t.roll_rms > 3 * base[1]  # Fig. 25: the roll is the sensitive axis
