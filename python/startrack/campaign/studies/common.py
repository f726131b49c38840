"""What the attitude studies share: the per-process caches (solver, catalogs, sensor, simulators: built once per
worker process, reused by every trial it runs), random attitudes, and the fields of a solution scored against the
truth."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from startrack.campaign.scoring import attitude_errors

PLEIADES_RA_DEC_DEG = (56.75, 24.12)
MIZAR_RA_DEC_DEG = (200.98, 54.93)

_STATE: dict[str, Any] = {}


def solver() -> Any:
    from startrack.ranges import default_solver

    return default_solver()


def catalog(deep: bool = False) -> Any:
    """The shipped catalog, or (``deep``) the V <= 9 one the solver uses for narrow fields."""
    from startrack.catalog import load_catalog
    from startrack.ranges import deep_catalog

    key = "deep_catalog" if deep else "catalog"
    if key not in _STATE:
        _STATE[key] = deep_catalog() if deep else load_catalog()
    return _STATE[key]


def default_sensor() -> Any:
    from startrack.camera import default_camera
    from startrack.sensor import sensor_from_camera

    if "sensor" not in _STATE:
        _STATE["sensor"] = sensor_from_camera(default_camera())
    return _STATE["sensor"]


def catalog_electrons(deep: bool = False) -> np.ndarray:
    """Photoelectrons of every catalog star through the default camera (aperture 14.3 mm, 0.1 s)."""
    from startrack.simulate import FrameSimulator

    key = "deep_electrons" if deep else "electrons"
    if key not in _STATE:
        _STATE[key] = FrameSimulator(None, catalog=catalog(deep), hot_pixels=False,
                                     cosmic_rays=False).catalog_electrons()
    return _STATE[key]


def simulator(key: str, make: Callable[[], Any]) -> Any:
    cache = _STATE.setdefault("simulators", {})
    if key not in cache:
        if len(cache) > 16:
            cache.clear()
        cache[key] = make()
    return cache[key]


def random_attitude(rng: np.random.Generator, kind: str, fov_y_deg: float) -> np.ndarray:
    """A uniform random attitude, or one pointed within min(3 deg, 0.4 FOV_y) of a cluster with random roll."""
    from startrack._core import quaternion_from_pointing

    if kind == "random":
        return Rotation.random(random_state=rng).as_quat()
    ra0, dec0 = PLEIADES_RA_DEC_DEG if kind == "pleiades" else MIZAR_RA_DEC_DEG
    c = np.array([math.cos(math.radians(dec0)) * math.cos(math.radians(ra0)),
                  math.cos(math.radians(dec0)) * math.sin(math.radians(ra0)), math.sin(math.radians(dec0))])
    return pointed_near(rng, c, min(3.0, 0.4 * fov_y_deg), quaternion_from_pointing)


def pointed_near(rng: np.random.Generator, center_icrs: np.ndarray, radius_deg: float, qfp: Any) -> np.ndarray:
    r = math.radians(radius_deg) * math.sqrt(rng.uniform())  # uniform in the disc
    phi = rng.uniform(0, 2 * math.pi)
    e1 = np.cross(center_icrs, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 1e-9:
        e1 = np.array([1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(center_icrs, e1)
    v = math.cos(r) * center_icrs + math.sin(r) * (math.cos(phi) * e1 + math.sin(phi) * e2)
    ra = math.degrees(math.atan2(v[1], v[0])) % 360.0
    dec = math.degrees(math.asin(max(-1.0, min(1.0, v[2]))))
    return np.asarray(qfp(ra, dec, float(rng.uniform(0, 360))), dtype=np.float64)


def solution_fields(res: Any, q_true: np.ndarray) -> dict[str, Any]:
    d: dict[str, Any] = {"status": res.status, "solved": bool(res.solved), "n_matches": int(res.n_matches),
                         "patterns_tried": res.patterns_tried, "candidates_tried": res.candidates_tried}
    if res.solved:
        d.update(attitude_errors(q_true, res.quaternion_xyzw, res.covariance_cam_rad2))
        d["false_match_probability"] = res.false_match_probability
        d["fov_x_deg_solved"] = res.fov_x_deg
        d["quaternion_xyzw_solved"] = res.quaternion_xyzw.tolist()
        d["rms_residual_arcsec"] = res.rms_residual_arcsec
    return d

