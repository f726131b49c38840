"""The camera model from Python (startrack._core.Camera) and camera description files (startrack.camera)."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from startrack._core import Camera, InvalidParameterError, ShapeError
from startrack.camera import (
    CameraDescription,
    camera_to_toml,
    default_camera,
    description_from_dict,
    load_camera,
    save_camera,
)

DEG = math.pi / 180


def distorted_camera() -> Camera:
    return Camera.from_fov(
        1280,
        960,
        20.0,
        principal_point_px=(643.2, 477.9),
        k1=-0.12,
        k2=0.2,
        k3=-0.4,
        p1=5e-4,
        p2=-3e-4,
        tilt_x_rad=0.7 * DEG,
        tilt_y_rad=-0.9 * DEG,
    )


def sensor_grid(cam: Camera, n: int = 41) -> np.ndarray:
    x, y = np.meshgrid(np.linspace(0, cam.width_px, n), np.linspace(0, cam.height_px, n))
    return np.column_stack([x.ravel(), y.ravel()])


# ---- Camera (the Rust model) --------------------------------------------------------------------------------------


def test_pinhole_is_corrected_eq1_in_project_axes():
    cam = Camera(1024, 768, 1800.0, principal_point_px=(500.0, 400.0))
    xy = np.array([[0.5, 0.5], [1000.0, 3.0], [10.0, 700.0], [500.0, 400.0]])
    v = cam.pixel_to_ray(xy)
    dx, dy = xy[:, 0] - 500.0, xy[:, 1] - 400.0
    expect = np.column_stack([dx, dy, np.full_like(dx, 1800.0)])
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    np.testing.assert_allclose(v, expect, rtol=0, atol=1e-15)
    assert v[3].tolist() == [0.0, 0.0, 1.0]
    # +X = increasing column, +Y = increasing row.
    assert v[1, 0] > 0 and v[1, 1] < 0 and v[2, 0] < 0 and v[2, 1] > 0


def test_principal_point_maps_to_boresight_exactly_with_distortion_and_tilt():
    cam = distorted_camera()
    v = cam.pixel_to_ray(np.array([cam.principal_point_px]))
    assert v.tolist() == [[0.0, 0.0, 1.0]]
    assert cam.ray_to_pixel(np.array([[0.0, 0.0, 3.0]])).tolist() == [list(cam.principal_point_px)]


def test_round_trips_over_the_sensor():
    cam = distorted_camera()
    xy = sensor_grid(cam)
    rays = cam.pixel_to_ray(xy)
    assert rays.shape == (len(xy), 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, rtol=0, atol=1e-15)
    back = cam.ray_to_pixel(rays)
    assert np.max(np.hypot(*(back - xy).T)) < 1e-9
    again = cam.pixel_to_ray(back)
    angle = np.arctan2(np.linalg.norm(np.cross(again, rays), axis=1), np.sum(again * rays, axis=1))
    assert np.max(angle) < 1e-12


@settings(max_examples=200, deadline=None)
@given(
    w=st.integers(64, 4096),
    h=st.integers(64, 4096),
    fov_deg=st.floats(5.0, 30.0),
    k1=st.floats(-0.2, 0.2),
    k2=st.floats(-0.5, 0.5),
    p1=st.floats(-1e-3, 1e-3),
    p2=st.floats(-1e-3, 1e-3),
    tx=st.floats(-1.0, 1.0),
    ty=st.floats(-1.0, 1.0),
    u=st.floats(0.0, 1.0),
    v=st.floats(0.0, 1.0),
)
def test_pixel_ray_pixel_property(w, h, fov_deg, k1, k2, p1, p2, tx, ty, u, v):
    # The field (5-30 deg) spans the longer side, as in crates/startrack/tests/camera_props.rs.
    f = max(w, h) / 2 / math.tan(fov_deg * DEG / 2)
    cam = Camera(w, h, f, k1=k1, k2=k2, p1=p1, p2=p2, tilt_x_rad=tx * DEG, tilt_y_rad=ty * DEG)
    xy = np.array([[u * w, v * h], [0.0, 0.0], [w, h]])
    back = cam.ray_to_pixel(cam.pixel_to_ray(xy))
    assert np.max(np.hypot(*(back - xy).T)) < 1e-9


def test_rays_not_imaged_are_nan_rows():
    cam = distorted_camera()
    v = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 1.0], [5.0, 0.0, 1.0]])
    p = cam.ray_to_pixel(v)
    assert p.shape == (5, 2)
    assert np.isfinite(p[0]).all()
    assert np.isnan(p[1:]).all()  # behind, sideways, NaN, and beyond the distortion's domain
    rays = cam.pixel_to_ray(np.array([[np.nan, 1.0], [1e7, 0.0]]))
    assert np.isnan(rays).all()


def test_star_at_field_angle_lands_at_f_tan_theta():
    cam = Camera(1024, 1024, 3636.36)
    theta = np.deg2rad([0.0, 0.5, 3.0, 7.5])
    v = np.column_stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)])
    p = cam.ray_to_pixel(v)
    np.testing.assert_allclose(p[:, 0] - 512.0, 3636.36 * np.tan(theta), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(p[:, 1], 512.0)


def test_is_on_sensor():
    cam = Camera(100, 50, 80.0)
    xy = np.array([[0.0, 0.0], [99.999, 49.999], [100.0, 10.0], [10.0, 50.0], [-0.001, 3.0], [np.nan, 1.0]])
    assert cam.is_on_sensor(xy).tolist() == [True, True, False, False, False, False]
    assert cam.is_on_sensor(xy).dtype == bool


def test_fov_focal_length_round_trip_and_getters():
    cam = Camera.from_fov(2048, 1536, 12.5, k1=0.01, p2=1e-4, tilt_y_rad=0.002)
    assert cam.focal_length_px == pytest.approx(1024 / math.tan(6.25 * DEG), rel=1e-15)
    pinhole = Camera.from_fov(2048, 1536, 12.5)
    assert pinhole.fov_x_deg == pytest.approx(12.5, abs=1e-12)
    assert pinhole.fov_y_deg == pytest.approx(2 * math.degrees(math.atan(768 / pinhole.focal_length_px)), abs=1e-12)
    assert pinhole.is_pinhole and not cam.is_pinhole
    assert math.isinf(pinhole.domain_radius) and cam.domain_radius > 0.2
    assert (cam.k1, cam.k2, cam.k3, cam.p1, cam.p2) == (0.01, 0.0, 0.0, 0.0, 1e-4)
    assert (cam.tilt_x_rad, cam.tilt_y_rad) == (0.0, 0.002)
    assert (cam.width_px, cam.height_px, cam.principal_point_px) == (2048, 1536, (1024.0, 768.0))
    half_diag = math.hypot(1024, 768)
    assert pinhole.max_field_angle_rad == pytest.approx(math.atan(half_diag / pinhole.focal_length_px), rel=1e-14)


def test_repr_round_trips():
    cam = distorted_camera()
    again = eval(repr(cam), {"Camera": Camera})
    assert again == cam and again is not cam
    assert Camera(10, 10, 5.0) != Camera(10, 10, 5.5)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"width_px": 0}, "width_px"),
        ({"width_px": -4}, "width_px"),
        ({"height_px": 0}, "height_px"),
        ({"focal_length_px": 0.0}, "focal_length_px"),
        ({"focal_length_px": -1.0}, "focal_length_px"),
        ({"focal_length_px": math.nan}, "focal_length_px"),
        ({"focal_length_px": math.inf}, "focal_length_px"),
        ({"principal_point_px": (math.nan, 1.0)}, "principal_point_px.x"),
        ({"k1": math.nan}, "k1"),
        ({"p2": math.inf}, "p2"),
        ({"tilt_x_rad": math.nan}, "tilt.about_x_rad"),
        ({"tilt_y_rad": 2.0}, "tilt.about_y_rad"),
        ({"k1": -3.0}, "distortion"),  # folds over inside the field
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    args = {"width_px": 1024, "height_px": 1024, "focal_length_px": 1000.0, **kwargs}
    with pytest.raises(InvalidParameterError, match=rf"invalid {re.escape(field)} ="):
        Camera(**args)


def test_bad_shapes():
    cam = Camera(10, 10, 5.0)
    with pytest.raises(ShapeError, match="xy must have shape"):
        cam.pixel_to_ray(np.zeros((4, 3)))
    with pytest.raises(ShapeError, match="v_cam must have shape"):
        cam.ray_to_pixel(np.zeros((4, 2)))
    assert cam.pixel_to_ray(np.zeros((0, 2))).shape == (0, 3)
    assert cam.pixel_to_ray([[5, 5]]).tolist() == [[0.0, 0.0, 1.0]]  # array-likes and ints are converted


# ---- camera description files -------------------------------------------------------------------------------------


def test_default_camera():
    desc = default_camera()
    assert (desc.width_px, desc.height_px, desc.pixel_pitch_um) == (1024, 1024, 5.5)
    assert (desc.focal_length_mm, desc.aperture_diameter_mm) == (20.0, 14.3)
    cam = desc.camera
    assert cam.is_pinhole
    assert cam.focal_length_px == pytest.approx(20e-3 / 5.5e-6, rel=1e-15)
    assert cam.principal_point_px == (512.0, 512.0)
    # 2 atan(512 * 5.5e-3 mm / 20 mm) = 16.029 deg (not 15.96).
    expected = 2 * math.degrees(math.atan(512 * 5.5e-3 / 20))
    assert expected == pytest.approx(16.0291, abs=1e-4)
    assert desc.fov_x_deg == pytest.approx(expected, abs=1e-10)
    assert desc.fov_y_deg == pytest.approx(expected, abs=1e-10)
    assert desc.resolved_focal_length_mm == 20.0


EXAMPLE = """\
name = "bench camera"

[sensor]
width_px = 2048
height_px = 1536
pixel_pitch_um = 3.45

[optics]
focal_length_mm = 25
aperture_diameter_mm = 12.5
principal_point_px = [1030.25, 770.5]
k1 = -0.08
k2 = 0.11
p1 = 2e-4
p2 = -1e-4
tilt_x_deg = 0.3
tilt_y_deg = -0.2

[detector]
quantum_efficiency = 0.6
read_noise_e = 3.2

[detector.band]
name = "V"
"""


def write(tmp_path: Path, text: str, name: str = "cam.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_load_example_and_round_trip(tmp_path):
    path = write(tmp_path, EXAMPLE)
    desc = load_camera(path)
    assert desc.source == str(path)
    assert desc.focal_length_mm == 25.0 and isinstance(desc.focal_length_mm, float)
    assert desc.focal_length_px is None
    assert desc.principal_point_px == (1030.25, 770.5)
    assert desc.k3 == 0.0
    assert desc.extra == {
        "name": "bench camera",
        "detector": {"quantum_efficiency": 0.6, "read_noise_e": 3.2, "band": {"name": "V"}},
    }
    cam = desc.camera
    assert cam.focal_length_px == pytest.approx(25e3 / 3.45, rel=1e-15)
    assert cam.tilt_x_rad == pytest.approx(0.3 * DEG, rel=1e-15)
    assert cam.principal_point_px == (1030.25, 770.5)
    # Write and read back: an equal description and an equal camera.
    text = camera_to_toml(desc)
    again = load_camera(write(tmp_path, text, "again.toml"))
    assert again == desc
    assert again.camera == desc.camera
    assert tomllib.loads(text)["detector"] == tomllib.loads(EXAMPLE)["detector"]
    save_camera(desc, tmp_path / "saved.toml")
    assert load_camera(tmp_path / "saved.toml") == desc


def test_focal_length_in_pixels_and_replace(tmp_path):
    path = write(tmp_path, "[sensor]\nwidth_px = 640\nheight_px = 480\n[optics]\nfocal_length_px = 900.5\n")
    desc = load_camera(path)
    assert desc.pixel_pitch_um is None and desc.aperture_diameter_mm is None
    assert desc.resolved_focal_length_px == 900.5 and desc.resolved_focal_length_mm is None
    assert desc.camera.principal_point_px == (320.0, 240.0)
    assert description_from_dict(tomllib.loads(camera_to_toml(desc))) == desc
    changed = dataclasses.replace(desc, k1=0.05)
    assert changed.camera.k1 == 0.05 and desc.camera.k1 == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        desc.k1 = 1.0  # type: ignore[misc]


@settings(max_examples=100, deadline=None)
@given(
    w=st.integers(16, 10_000),  # a sensor with room for a +-10 px principal-point offset
    pitch=st.floats(1.0, 20.0),
    f_over_width=st.floats(1.0, 20.0),  # fields up to 53 deg across
    k1=st.floats(-0.05, 0.05),
    tilt=st.floats(-1.0, 1.0),
    pp=st.none() | st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
)
def test_toml_round_trip_property(w, pitch, f_over_width, k1, tilt, pp):
    f_mm = f_over_width * w * pitch * 1e-3
    desc = CameraDescription(
        width_px=w,
        height_px=w // 2 + 1,
        pixel_pitch_um=pitch,
        focal_length_mm=f_mm,
        principal_point_px=None if pp is None else (w / 2 + pp[0], w / 4 + pp[1]),
        k1=k1,
        tilt_x_deg=tilt,
    )
    assert description_from_dict(tomllib.loads(camera_to_toml(desc))) == desc


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n", r"missing section \[optics\]"),
        ("[optics]\nfocal_length_px = 10\n", r"missing section \[sensor\]"),
        ("[sensor]\nheight_px = 10\n[optics]\nfocal_length_px = 10\n", r"missing key \[sensor\] width_px"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\nwidht = 3\n[optics]\nfocal_length_px = 10\n",
         r"unknown key \[sensor\] widht"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = 10\nfocal_lenght_mm = 3\n",
         r"unknown key \[optics\] focal_lenght_mm"),
        ("[sensor]\nwidth_px = 10.0\nheight_px = 10\n[optics]\nfocal_length_px = 10\n",
         r"\[sensor\] width_px = 10.0: must be an integer"),
        ("[sensor]\nwidth_px = 0\nheight_px = 10\n[optics]\nfocal_length_px = 10\n",
         r"\[sensor\] width_px: invalid width_px = 0"),
        ("[sensor]\nwidth_px = 99999999999999999999999\nheight_px = 10\n[optics]\nfocal_length_px = 10\n",
         r"\[sensor\] width_px = 99999999999999999999999: must be > 0 and < 2\^32"),  # was an OverflowError
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = -10\n",
         r"\[optics\] focal_length_px: invalid focal_length_px = -10"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\npixel_pitch_um = 5\n[optics]\nfocal_length_mm = 0\n",
         r"\[optics\] focal_length_mm = 0.0: must be finite and > 0"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\npixel_pitch_um = -5\n[optics]\nfocal_length_mm = 2\n",
         r"\[sensor\] pixel_pitch_um = -5.0: must be finite and > 0"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_mm = 2\n",
         r"pixel_pitch_um is required"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\npixel_pitch_um = 5\n[optics]\nfocal_length_mm = 2\n"
         "focal_length_px = 400\n", r"exactly one of focal_length_mm and focal_length_px \(got both\)"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\n", r"exactly one of .* \(got neither\)"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = 10\nk1 = \"big\"\n",
         r"\[optics\] k1 = 'big': must be a number"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = 10\nk2 = nan\n",
         r"\[optics\] k2: invalid k2 = NaN"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = 10\nprincipal_point_px = [1]\n",
         r"\[optics\] principal_point_px = \[1\]: must be a pair"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\n[optics]\nfocal_length_px = 10\ntilt_x_deg = 95\n",
         r"\[optics\] tilt_x_deg: invalid tilt.about_x_rad"),
        ("[sensor]\nwidth_px = 1000\nheight_px = 1000\n[optics]\nfocal_length_px = 500\nk1 = -2.0\n",
         r"\[optics\] k1..p2: invalid distortion .* folds over"),
        ("[sensor]\nwidth_px = 10\nheight_px = 10\naperture_diameter_mm = 3\n[optics]\nfocal_length_px = 10\n",
         r"unknown key \[sensor\] aperture_diameter_mm"),
        ("[sensor\nwidth_px = 10\n", r"not a valid TOML file"),
        ("sensor = 3\n[optics]\nfocal_length_px = 10\n", r"\[sensor\] must be a table"),
    ],
)
def test_bad_files_name_the_file_and_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(InvalidParameterError, match=message) as err:
        load_camera(path)
    assert str(err.value).startswith(str(path))


def test_missing_file_names_it(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(FileNotFoundError, match="camera description file not found") as err:
        load_camera(missing)
    assert err.value.filename == str(missing)
    assert "nope.toml" in str(err.value)



def test_focal_length_mm_of_a_huge_focal_length_in_pixels_is_finite():
    # px * um overflowed to inf first, and the simulator's truth sidecar (JSON, no inf) failed (hostile suite).
    desc = CameraDescription(width_px=64, height_px=48, pixel_pitch_um=5.5, focal_length_px=1e308)
    assert desc.resolved_focal_length_mm == pytest.approx(5.5e305)
