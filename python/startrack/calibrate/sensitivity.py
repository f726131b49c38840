"""Attitude error against a calibration error (the paper's Figs. 23-25): first-order analytic and Monte Carlo.

A camera parameter known with an error moves every star's interpreted pixel by a displacement field ``dp(u)``
(``u = (x - x0, y - y0)`` px, ``F`` the focal length), to first order (``docs/calibration.md`` derives them):

- focal length ``F + dF``:          ``dp = -(dF / F) u``
- principal point ``(x0, y0) + d``: ``dp = -d``
- tilt about X by ``t`` (rad):      ``dp = (t / F) (u_x u_y, u_y^2)``;  about Y: ``dp = -(t / F) (u_x^2, u_x u_y)``

A least-squares attitude (QUEST) of unit vectors ``v_j`` perturbed by ``dv_j`` (``dv = (I - v v^T) (dp, 0) / |w|``,
``|w| = sqrt(|u|^2 + F^2)``) rotates by the small camera-frame angle ``phi = M^-1 sum_j v_j x dv_j`` with
``M = sum_j (I - v_j v_j^T)``. :func:`first_order_error` evaluates that for given stars; the Monte Carlo
(:func:`monte_carlo`) renders frames with the simulator, identifies them with the true camera, and runs QUEST on
the rays of the perturbed camera (the core's ``pixel_to_ray``), so nothing of the first-order algebra enters it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from startrack._core import Camera, quaternion_to_matrix, quest
from startrack.calibrate.fit import camera_from_vector, camera_vector, PARAMETERS

#: The perturbations of the study: name -> (parameter index in PARAMETERS, what a unit of the sweep means).
PERTURBATIONS = {
    "focal_length": "relative focal-length error dF/F",
    "principal_point": "principal-point error along x, px",
    "tilt": "focal-plane tilt error about X, deg",
}


def displacement_px(kind: str, error: float, u_px: npt.NDArray[np.float64], focal_length_px: float
                    ) -> npt.NDArray[np.float64]:
    """First-order displacement (N, 2) px of the interpreted pixels for an ``error`` of ``kind`` (units of
    :data:`PERTURBATIONS`); ``u_px`` the stars' offsets from the principal point (N, 2)."""
    u = np.asarray(u_px, dtype=np.float64).reshape(-1, 2)
    f = float(focal_length_px)
    if kind == "focal_length":
        return -error * u
    if kind == "principal_point":
        return np.broadcast_to(np.array([-error, 0.0]), u.shape).copy()
    if kind == "tilt":
        t = math.radians(error)
        return (t / f) * np.stack([u[:, 0] * u[:, 1], u[:, 1] ** 2], axis=1)
    raise KeyError(kind)


def first_order_error(kind: str, error: float, u_px: npt.NDArray[np.float64], focal_length_px: float
                      ) -> npt.NDArray[np.float64]:
    """The small rotation ``phi`` (3,) rad, camera frame, of a least-squares attitude from stars at offsets
    ``u_px`` (N, 2) when the camera has an ``error`` of ``kind``: ``M^-1 sum v x dv``."""
    u = np.asarray(u_px, dtype=np.float64).reshape(-1, 2)
    f = float(focal_length_px)
    w = np.column_stack([u, np.full(len(u), f)])
    norm = np.linalg.norm(w, axis=1)
    v = w / norm[:, None]
    dp = displacement_px(kind, error, u, f)
    d3 = np.column_stack([dp, np.zeros(len(u))]) / norm[:, None]
    dv = d3 - v * np.sum(v * d3, axis=1)[:, None]
    b = np.sum(np.cross(v, dv), axis=0)
    m = len(v) * np.eye(3) - v.T @ v
    return np.linalg.solve(m, b)


def perturbed_camera(cam: Camera, kind: str, error: float) -> Camera:
    """The camera with an ``error`` of ``kind`` (the camera an analysis would believe in)."""
    theta = camera_vector(cam)
    if kind == "focal_length":
        theta[PARAMETERS.index("focal_length_px")] *= 1.0 + error
    elif kind == "principal_point":
        theta[PARAMETERS.index("x0_px")] += error
    elif kind == "tilt":
        theta[PARAMETERS.index("tilt_x_rad")] += math.radians(error)
    else:
        raise KeyError(kind)
    return camera_from_vector(cam.width_px, cam.height_px, theta)


@dataclass(frozen=True, eq=False)
class StarFields:
    """Identified stars of simulated frames: per frame the measured centroids (px), catalog directions, and the
    true attitude (``cam_from_icrs`` matrix)."""

    xy_px: list[npt.NDArray[np.float64]]
    v_icrs: list[npt.NDArray[np.float64]]
    cam_from_icrs: list[npt.NDArray[np.float64]]


def simulate_fields(desc, n_frames: int, seed: int = 0) -> StarFields:  # type: ignore[no-untyped-def]
    """Renders ``n_frames`` frames at random attitudes (:class:`startrack.simulate.FrameSimulator`), identifies each
    with the true camera (:func:`startrack.solve.solve_image`), and keeps the solved ones' matched stars."""
    from startrack.calibrate.frames import observations_from_solution
    from startrack.simulate import FrameSimulator
    from startrack.ranges import deep_catalog
    from startrack.solve import solve_image

    fs = FrameSimulator(desc)
    rng = np.random.default_rng(seed)
    cat = deep_catalog()
    xy, vi, rt = [], [], []
    for i in range(n_frames):
        q = Rotation.random(random_state=rng).as_quat()
        fr = fs.render(q, seed=int(rng.integers(2**31)))
        sol = solve_image(fr.image, camera=desc.camera)
        if not sol.solved:
            continue
        obs = observations_from_solution(f"frame {i}", sol, cat)
        xy.append(obs.xy_px)
        vi.append(obs.v_icrs)
        rt.append(quaternion_to_matrix(fr.cam_from_icrs_xyzw))
    return StarFields(xy, vi, rt)


@dataclass(frozen=True)
class SensitivityPoint:
    """Attitude errors over the frames for one perturbation, arcsec: ``cross_rms`` and ``roll_rms`` about their
    mean over the frames (the relative accuracy: a constant bias is an alignment, removed), ``cross_bias`` and
    ``roll_bias`` that mean; ``*_analytic``: the same from :func:`first_order_error` added in quadrature to the
    unperturbed Monte Carlo's scatter."""

    kind: str
    error: float
    cross_rms: float
    roll_rms: float
    cross_bias: float
    roll_bias: float
    cross_rms_analytic: float
    roll_rms_analytic: float
    cross_bias_analytic: float
    roll_bias_analytic: float


def _stats(e: npt.NDArray[np.float64]) -> tuple[float, float, float, float]:
    arcsec = math.degrees(1.0) * 3600.0
    mean = e.mean(axis=0)
    dev = e - mean
    return (float(np.sqrt(np.mean(np.sum(dev[:, :2] ** 2, axis=1)))) * arcsec,
            float(np.sqrt(np.mean(dev[:, 2] ** 2))) * arcsec, float(np.hypot(mean[0], mean[1])) * arcsec,
            float(abs(mean[2])) * arcsec)


def monte_carlo(fields: StarFields, cam: Camera, kind: str, errors: npt.ArrayLike, sigma_rad: float = 1e-5
                ) -> list[SensitivityPoint]:
    """For each error of ``kind``: QUEST on every frame with the perturbed camera's rays, the attitude error
    ``rotvec(R_est R_true^T)`` (camera frame), and its statistics; with the first-order prediction beside it."""
    x0, y0 = cam.principal_point_px
    base = None
    out = []
    for err in [0.0, *np.asarray(errors, dtype=np.float64).tolist()]:
        pc = perturbed_camera(cam, kind, err)
        e_mc, e_an = [], []
        for xy, vi, rt in zip(fields.xy_px, fields.v_icrs, fields.cam_from_icrs, strict=True):
            sol = quest(pc.pixel_to_ray(xy), vi, sigma_rad)
            e_mc.append(Rotation.from_matrix(sol.matrix @ rt.T).as_rotvec())
            e_an.append(first_order_error(kind, err, xy - np.array([x0, y0]), cam.focal_length_px))
        s_mc = _stats(np.array(e_mc))
        s_an = _stats(np.array(e_an))
        if base is None:
            base = s_mc
            continue
        out.append(SensitivityPoint(kind, err, *s_mc, math.hypot(base[0], s_an[0]), math.hypot(base[1], s_an[1]),
                                    s_an[2], s_an[3]))
    assert base is not None
    return [dataclasses.replace(p) for p in out]


def baseline(fields: StarFields, cam: Camera, sigma_rad: float = 1e-5) -> tuple[float, float]:
    """Cross-boresight and roll RMS (arcsec) with the true camera: the noise floor of the study."""
    e = [Rotation.from_matrix(quest(cam.pixel_to_ray(xy), vi, sigma_rad).matrix @ rt.T).as_rotvec()
         for xy, vi, rt in zip(fields.xy_px, fields.v_icrs, fields.cam_from_icrs, strict=True)]
    s = _stats(np.array(e))
    return s[0], s[1]
