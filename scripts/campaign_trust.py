"""Reproducible hostile campaigns against the lost-in-space solver (issues 10 and 11).

Issue 10: "never a wrong attitude reported valid". Issue 11: "real-frame failure classes". Three generators, one
trial per seed, and one set of statistics (``docs/trust-campaigns.md``)::

    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py centroids --seed 1 --trials 20000 --jobs 2 \
        --out benches/results/trust_centroids_baseline.json
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py images --seed 1 --trials 1000 --jobs 2 --out ...
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py classes --seed 1 --trials 50 --jobs 2 --out ...
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py centroids --replay 1234567   # one trial, verbose

``centroids``
    Hostile centroid lists through ``startrack._core.Solver.solve``: uniform random attitudes (10 % of the trials
    pointed within 3 deg of the Pleiades, 10 % within 3 deg of Mizar, random roll), frame 640x480 / 1024x768 /
    1280x960 / 2048x1536, FOV across the width U(10, 20) deg, catalog stars to V U(5.5, 7.0) with 20-50 % of them
    dropped, Gaussian noise sigma U(0, 1) px, brightness ranks jittered by N(0, U(0, 0.3)) mag, false stars (up to a
    third of the list) at uniform positions and ranks, 0-3 planets at the head of the list, the brightest 30-100
    kept. Optics: the true FOV with a 1 % maximum error (75 %) or the camera (``Camera.from_fov``, 25 %). The
    per-star sigma is given in half the trials.
``images``
    Hostile frames of the default 1024x1024 sensor through ``startrack.solve.solve_image``: FOV U(10, 20) deg
    (focal length changed), 20-50 % of the stars not rendered, false point sources (up to a third of the star
    count), 0-3 planets of 5-50 x the brightest star, Poisson(10) cosmic-ray hits of mean 5000 e- (on top of the
    sensor's own hot pixels), 0-3000 extra single hot pixels of 200-4000 DN. Optics unknown (the default 10-30 deg
    FOV search), estimated (FOV hint within +-3 %, 3 % max error) or known (the camera); the gain given to
    detection in half.
``classes``
    Issue 11 failure classes, blind ``solve_image``: ``cubesat_8bit`` (1280x960 at 17 deg, dark-subtracted 8-bit,
    background clipped at 0 DN, noise ~0.8 DN), ``bad_column`` (a bright or noisy column and a saturated bright star
    with fragments), ``narrow_faint`` (1024x1024 at 4-8 deg with a deep aperture, rendered from the V <= 9 catalog, solved blind),
    ``barrel`` (k1 -0.3 to -0.45 on a 20 deg field) and ``nominal`` (the default camera and sensor). ``--trials`` is
    per class.

Every trial is fixed by its own seed (derived from ``--seed`` and the trial number; the ``seed`` of each record), so
the same ``--seed`` gives the same trials whatever ``--jobs``, and ``--replay SEED`` reruns one (``classes`` needs
``--class`` too). Outcomes can differ between runs only through the solver's wall-clock ``--timeout-s`` (recorded as
status ``timeout``).

GROSS (a wrong or over-confident attitude reported valid): solved and (boresight error > 3 arcmin, or roll error >
0.5 deg, or |error / sigma| >= 5 about any camera axis of the reported covariance). WRONG: solved with a boresight
error > 0.1 deg. The roll error is the twist of ``R_solved R_true^T`` about the camera +Z; error / sigma divides
the rotation vector of ``R_solved R_true^T`` (camera frame) by the square roots of the diagonal of the reported
``covariance_cam_rad2``.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
ARCSEC_PER_RAD = 180.0 / math.pi * 3600.0

#: GROSS thresholds (issue 10).
GROSS_BORESIGHT_ARCSEC = 180.0
GROSS_ROLL_ARCSEC = 0.5 * 3600.0
GROSS_SIGMA_RATIO = 5.0
#: WRONG: boresight error beyond 0.1 deg.
WRONG_BORESIGHT_ARCSEC = 0.1 * 3600.0

PLEIADES_RA_DEC_DEG = (56.75, 24.12)
MIZAR_RA_DEC_DEG = (200.98, 54.93)
FRAME_SIZES = ((640, 480), (1024, 768), (1280, 960), (2048, 1536))
CLASSES = ("cubesat_8bit", "bad_column", "narrow_faint", "barrel", "nominal")
STREAMS = {"centroids": 1, "images": 2, **{f"classes/{c}": 10 + i for i, c in enumerate(CLASSES)}}
WORST_LISTED = 20


# ---- seeds --------------------------------------------------------------------------------------------------------

def trial_seed(base_seed: int, stream: str, i: int) -> int:
    """The seed of trial ``i`` of a campaign (63 bits, independent of the number of jobs)."""
    s = np.random.SeedSequence([int(base_seed), STREAMS[stream], int(i)]).generate_state(1, np.uint64)[0]
    return int(s >> np.uint64(1))


# ---- truth comparison ---------------------------------------------------------------------------------------------

def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))


def attitude_errors(q_true_xyzw: Sequence[float] | np.ndarray, q_solved_xyzw: Sequence[float] | np.ndarray,
                    covariance_cam_rad2: np.ndarray | None) -> dict[str, Any]:
    """Boresight and roll errors (arcsec), the rotation error vector in the camera frame (arcsec) and the errors
    over the reported 1-sigma per camera axis (and the Mahalanobis chi^2 of the 3-vector).

    The roll error is the twist of the error rotation about the camera boresight (swing-twist decomposition), not
    a difference of the roll angles of the two pointings: those are measured from north at each boresight, and
    near a celestial pole a small boresight error changes them by degrees.

    The rotation error is ``R_err = R_solved R_true^T`` (both cam_from_icrs): it maps true camera-frame directions
    onto the solved ones, so its rotation vector is in the camera frame like the covariance.
    """
    rt, rs = Rotation.from_quat(q_true_xyzw), Rotation.from_quat(q_solved_xyzw)
    bt, bs = rt.as_matrix()[2], rs.as_matrix()[2]  # boresight in ICRS: R^T e_z = third row of R
    d = (rs * rt.inv()).as_rotvec()
    qe = (rs * rt.inv()).as_quat()  # x y z w
    twist = 2.0 * math.atan2(abs(qe[2]), abs(qe[3]))  # swing-twist: the rotation about the camera +Z, [0, pi]
    twist = min(twist, 2 * math.pi - twist)
    out: dict[str, Any] = {
        "boresight_error_arcsec": _angle(bt, bs) * ARCSEC_PER_RAD,
        "roll_error_arcsec": twist * ARCSEC_PER_RAD,
        "rotation_error_cam_arcsec": (d * ARCSEC_PER_RAD).tolist(),
        "sigma_cam_arcsec": None,
        "error_over_sigma": None,
        "mahalanobis_chi2": None,
    }
    if covariance_cam_rad2 is not None:
        c = np.asarray(covariance_cam_rad2, dtype=np.float64)
        s = np.sqrt(np.diag(c))
        out["sigma_cam_arcsec"] = (s * ARCSEC_PER_RAD).tolist()
        with np.errstate(divide="ignore", invalid="ignore"):
            out["error_over_sigma"] = (d / s).tolist()
        try:
            out["mahalanobis_chi2"] = float(d @ np.linalg.solve(c, d))
        except np.linalg.LinAlgError:
            pass
    return out


def is_gross(rec: dict[str, Any]) -> bool:
    """GROSS: solved and (boresight > 3 arcmin, or roll > 0.5 deg, or |error/sigma| >= 5 on any axis)."""
    if not rec.get("solved"):
        return False
    if rec["boresight_error_arcsec"] > GROSS_BORESIGHT_ARCSEC or rec["roll_error_arcsec"] > GROSS_ROLL_ARCSEC:
        return True
    eos = rec.get("error_over_sigma")
    if eos is None:
        return True  # a solution without a covariance cannot be trusted
    return any((not math.isfinite(e)) or abs(e) >= GROSS_SIGMA_RATIO for e in eos)


def is_wrong(rec: dict[str, Any]) -> bool:
    """WRONG: solved with a boresight error > 0.1 deg."""
    return bool(rec.get("solved")) and rec["boresight_error_arcsec"] > WRONG_BORESIGHT_ARCSEC


def _finite(a: Iterable[float | None]) -> list[float]:
    return [float(x) for x in a if x is not None and math.isfinite(x)]


def _pct(a: Sequence[float], p: float) -> float | None:
    return float(np.percentile(a, p)) if len(a) else None


def _sigma_stats(rows: list[list[float]]) -> dict[str, Any]:
    if not rows:
        return {"n": 0, "rms_x_y_roll": None, "fraction_within_3_sigma_x_y_roll": None}
    a = np.abs(np.array(rows, dtype=np.float64))
    a = np.where(np.isfinite(a), a, np.inf)
    with np.errstate(over="ignore", invalid="ignore"):
        rms = np.sqrt(np.mean(a**2, axis=0))
    return {"n": len(rows), "rms_x_y_roll": [float(x) if math.isfinite(x) else None for x in rms],
            "fraction_within_3_sigma_x_y_roll": np.mean(a < 3.0, axis=0).tolist()}


def summarise_group(recs: list[dict[str, Any]], replay: Callable[[dict[str, Any]], str] | None = None,
                    worst: int = WORST_LISTED) -> dict[str, Any]:
    """The statistics of one group of trial records (see the module docs for GROSS and WRONG)."""
    n = len(recs)
    solved = [r for r in recs if r.get("solved")]
    gross = [r for r in solved if is_gross(r)]
    ok = [r for r in solved if not is_gross(r)]
    status: dict[str, int] = {}
    for r in recs:
        status[r["status"]] = status.get(r["status"], 0) + 1
    times = _finite(r.get("time_s") for r in recs)
    gross_sorted = sorted(gross, key=lambda r: (-r["boresight_error_arcsec"], -_max_abs_eos(r)))
    out: dict[str, Any] = {
        "trials": n,
        "solved": len(solved),
        "success_rate": len(solved) / n if n else None,
        "gross": len(gross),
        "gross_rate_of_solved": len(gross) / len(solved) if solved else None,
        "wrong": sum(1 for r in solved if is_wrong(r)),
        "gross_by_reason": _gross_reasons(gross),
        "gross_by_mechanism": _gross_mechanisms(gross),
        "status": dict(sorted(status.items())),
        "error_over_sigma_solved_not_gross": _sigma_stats([r["error_over_sigma"] for r in ok
                                                           if r.get("error_over_sigma") is not None]),
        "error_over_sigma_all_solved": _sigma_stats([r["error_over_sigma"] for r in solved
                                                     if r.get("error_over_sigma") is not None]),
        "boresight_error_arcsec_solved_not_gross": {"median": _pct([r["boresight_error_arcsec"] for r in ok], 50),
                                                    "p99": _pct([r["boresight_error_arcsec"] for r in ok], 99)},
        "time_ms": {"median": _pct([t * 1e3 for t in times], 50), "p99": _pct([t * 1e3 for t in times], 99),
                    "max": max(times) * 1e3 if times else None},
        "worst_gross": [_brief(r, replay) for r in gross_sorted[:worst]],
    }
    return out


def _max_abs_eos(r: dict[str, Any]) -> float:
    e = r.get("error_over_sigma")
    if not e:
        return math.inf
    return max(abs(x) if math.isfinite(x) else math.inf for x in e)


def _gross_reasons(gross: list[dict[str, Any]]) -> dict[str, int]:
    c = {"boresight_gt_3arcmin": 0, "roll_gt_0p5deg": 0, "sigma_ratio_ge_5_only": 0}
    for r in gross:
        b = r["boresight_error_arcsec"] > GROSS_BORESIGHT_ARCSEC
        ro = r["roll_error_arcsec"] > GROSS_ROLL_ARCSEC
        c["boresight_gt_3arcmin"] += b
        c["roll_gt_0p5deg"] += ro
        c["sigma_ratio_ge_5_only"] += (not b) and (not ro)
    return c


def mechanism(r: dict[str, Any]) -> str:
    """What the matches of a solved trial really were: ``all_matches_right`` or the '+'-joined kinds of the wrong
    ones (``false_star``, ``planet``, ``other_star``, ``hot_pixel``, ``cosmic_hit``, ``false_source``, ...)."""
    mt = r.get("match_truth")
    if not mt:
        return "unknown"
    bad = sorted(k for k, v in mt.items() if k != "right_star" and v > 0)
    return "+".join(bad) if bad else "all_matches_right"


def _gross_mechanisms(gross: list[dict[str, Any]]) -> dict[str, int]:
    c: dict[str, int] = {}
    for r in gross:
        m = mechanism(r)
        c[m] = c.get(m, 0) + 1
    return dict(sorted(c.items(), key=lambda kv: -kv[1]))


def _brief(r: dict[str, Any], replay: Callable[[dict[str, Any]], str] | None) -> dict[str, Any]:
    keys = ("seed", "trial", "variant", "params", "status", "boresight_error_arcsec", "roll_error_arcsec",
            "error_over_sigma", "sigma_cam_arcsec", "n_matches", "false_match_probability", "match_truth",
            "wrong_matches", "fov_x_deg_solved")
    d = {k: r.get(k) for k in keys if k in r}
    d["mechanism"] = mechanism(r)
    if replay is not None:
        d["replay"] = replay(r)
    return d


def summarise(recs: list[dict[str, Any]], variant_keys: Sequence[str],
              replay: Callable[[dict[str, Any]], str] | None = None) -> dict[str, Any]:
    """Overall statistics plus one group per value of each variant key (marginal, not crossed)."""
    out: dict[str, Any] = {"all": summarise_group(recs, replay), "by_variant": {}}
    for k in variant_keys:
        vals = sorted({str(r["variant"][k]) for r in recs})
        out["by_variant"][k] = {v: summarise_group([r for r in recs if str(r["variant"][k]) == v], replay, worst=5)
                                for v in vals}
    return out


# ---- worker state -------------------------------------------------------------------------------------------------

_STATE: dict[str, Any] = {}


def _solver() -> Any:
    from startrack.solve import default_solver

    return default_solver()


def _catalog(deep: bool = False) -> Any:
    """The shipped catalog, or (``deep``) the V <= 9 one the solver uses for narrow fields."""
    from startrack.catalog import load_catalog
    from startrack.solve import deep_catalog

    key = "deep_catalog" if deep else "catalog"
    if key not in _STATE:
        _STATE[key] = deep_catalog() if deep else load_catalog()
    return _STATE[key]


def _default_sensor() -> Any:
    from startrack.camera import default_camera
    from startrack.sensor import sensor_from_camera

    if "sensor" not in _STATE:
        _STATE["sensor"] = sensor_from_camera(default_camera())
    return _STATE["sensor"]


def _catalog_electrons(deep: bool = False) -> np.ndarray:
    """Photoelectrons of every catalog star through the default camera (aperture 14.3 mm, 0.1 s)."""
    from startrack.simulate import FrameSimulator

    key = "deep_electrons" if deep else "electrons"
    if key not in _STATE:
        _STATE[key] = FrameSimulator(None, catalog=_catalog(deep), hot_pixels=False,
                                     cosmic_rays=False).catalog_electrons()
    return _STATE[key]


def _simulator(key: str, make: Callable[[], Any]) -> Any:
    cache = _STATE.setdefault("simulators", {})
    if key not in cache:
        if len(cache) > 16:
            cache.clear()
        cache[key] = make()
    return cache[key]


def _random_attitude(rng: np.random.Generator, kind: str, fov_y_deg: float) -> np.ndarray:
    """A uniform random attitude, or one pointed within min(3 deg, 0.4 FOV_y) of a cluster with random roll."""
    from startrack._core import quaternion_from_pointing

    if kind == "random":
        return Rotation.random(random_state=rng).as_quat()
    ra0, dec0 = PLEIADES_RA_DEC_DEG if kind == "pleiades" else MIZAR_RA_DEC_DEG
    c = np.array([math.cos(math.radians(dec0)) * math.cos(math.radians(ra0)),
                  math.cos(math.radians(dec0)) * math.sin(math.radians(ra0)), math.sin(math.radians(dec0))])
    return _pointed_near(rng, c, min(3.0, 0.4 * fov_y_deg), quaternion_from_pointing)


def _pointed_near(rng: np.random.Generator, center_icrs: np.ndarray, radius_deg: float, qfp: Any) -> np.ndarray:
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


def _solution_fields(res: Any, q_true: np.ndarray) -> dict[str, Any]:
    d: dict[str, Any] = {"status": res.status, "solved": bool(res.solved), "n_matches": int(res.n_matches),
                         "patterns_tried": res.patterns_tried, "candidates_tried": res.candidates_tried}
    if res.solved:
        d.update(attitude_errors(q_true, res.quaternion_xyzw, res.covariance_cam_rad2))
        d["false_match_probability"] = res.false_match_probability
        d["fov_x_deg_solved"] = res.fov_x_deg
        d["quaternion_xyzw_solved"] = res.quaternion_xyzw.tolist()
        d["rms_residual_arcsec"] = res.rms_residual_arcsec
    return d


# ---- centroids ----------------------------------------------------------------------------------------------------

def make_centroid_trial(seed: int) -> dict[str, Any]:
    """The inputs of one hostile centroid trial (and the truth label of every centroid)."""
    from startrack._core import Camera

    rng = np.random.default_rng(seed)
    w, h = FRAME_SIZES[int(rng.integers(len(FRAME_SIZES)))]
    fov = float(rng.uniform(10.0, 20.0))
    u = rng.uniform()
    kind = "pleiades" if u < 0.1 else ("mizar" if u < 0.2 else "random")
    cam = Camera.from_fov(w, h, fov)
    q = _random_attitude(rng, kind, cam.fov_y_deg)
    optics = "camera" if rng.uniform() < 0.25 else "fov"
    vlim = float(rng.uniform(5.5, 7.0))
    drop = float(rng.uniform(0.2, 0.5))
    noise = float(rng.uniform(0.0, 1.0))
    jitter = float(rng.uniform(0.0, 0.3))
    sigma_given = bool(rng.uniform() < 0.5)
    n_planets = int(rng.integers(0, 4))
    n_keep = int(rng.integers(30, 101))
    stars = _catalog().stars_in_field(cam, q, vlim)
    n_field = len(stars)
    keep = rng.uniform(size=n_field) >= drop
    xy = stars.pixel_xy[keep] + rng.normal(0.0, noise, size=(int(keep.sum()), 2))
    hip = stars.hip[keep].astype(np.int64)
    mag = stars.mag_v[keep] + rng.normal(0.0, jitter, size=len(hip))
    order = np.argsort(mag, kind="stable")
    xy, hip = xy[order], hip[order]
    n_false = int(rng.integers(0, len(hip) // 2 + 1))  # at most a third of the final list (planets aside)
    labels = list(hip)
    pts = [tuple(p) for p in xy]
    for _ in range(n_false):
        r = int(rng.integers(0, len(pts) + 1))
        pts.insert(r, (rng.uniform(0, w), rng.uniform(0, h)))
        labels.insert(r, 0)
    planets = [(rng.uniform(0, w), rng.uniform(0, h)) for _ in range(n_planets)]
    pts = planets + pts
    labels = [-1] * n_planets + labels
    pts, labels = pts[:n_keep], labels[:n_keep]
    arr = np.array(pts, dtype=np.float64).reshape(-1, 2)
    params = {"width_px": w, "height_px": h, "fov_x_deg": fov, "pointing": kind, "optics": optics,
              "mag_limit_v": vlim, "drop_fraction": drop, "noise_px": noise, "rank_jitter_mag": jitter,
              "sigma_given": sigma_given, "n_planets": n_planets, "n_false_inserted": n_false, "n_keep": n_keep,
              "n_field_stars": n_field, "n_list": len(labels), "n_real_in_list": sum(1 for x in labels if x > 0),
              "n_false_in_list": labels.count(0), "q_true_xyzw": q.tolist()}
    return {"xy": arr, "labels": np.array(labels, dtype=np.int64), "q": q, "camera": cam, "params": params}


def run_centroid_trial(seed: int, timeout_s: float | None = 5.0) -> dict[str, Any]:
    t = make_centroid_trial(seed)
    p = t["params"]
    solver = _solver()
    sigma = np.full(len(t["xy"]), max(p["noise_px"], 0.01)) if p["sigma_given"] else None
    kw: dict[str, Any] = {"sigma_px": sigma, "timeout_s": timeout_s}
    if p["optics"] == "camera":
        kw["camera"] = t["camera"]
    else:
        kw.update(width_px=p["width_px"], height_px=p["height_px"], fov_estimate_deg=p["fov_x_deg"],
                  fov_max_error_deg=0.01 * p["fov_x_deg"])
    t0 = time.perf_counter()
    if len(t["xy"]) == 0:
        rec: dict[str, Any] = {"status": "too_few_stars", "solved": False, "n_matches": 0}
        res = None
    else:
        res = solver.solve(t["xy"], **kw)
        rec = _solution_fields(res, t["q"])
    rec["time_s"] = time.perf_counter() - t0
    rec.update(seed=seed, params=p, variant={"optics": p["optics"], "sigma_given": p["sigma_given"],
                                              "pointing": p["pointing"]})
    if res is not None and res.solved:
        rec.update(_centroid_match_truth(res, t["labels"]))
    return rec


def _centroid_match_truth(res: Any, labels: np.ndarray) -> dict[str, Any]:
    """What each matched centroid really was: the right star, another star, a false star or a planet."""
    counts = {"right_star": 0, "other_star": 0, "false_star": 0, "planet": 0}
    wrong = []
    for c, h in zip(res.match_centroid_index, res.match_hip, strict=True):
        lab = int(labels[int(c)])
        if lab == int(h):
            kind = "right_star"
        else:
            kind = "other_star" if lab > 0 else ("false_star" if lab == 0 else "planet")
        counts[kind] += 1
        if kind != "right_star":
            wrong.append({"rank": int(c), "was": kind, "true_hip": lab if lab > 0 else None, "matched_hip": int(h)})
    return {"match_truth": counts, "wrong_matches": wrong[:20]}


# ---- images -------------------------------------------------------------------------------------------------------

def _padded(cam: Any, m: int) -> tuple[Any, int]:
    from startrack._core import Camera, InvalidParameterError

    x0, y0 = cam.principal_point_px
    try:
        return Camera(cam.width_px + 2 * m, cam.height_px + 2 * m, cam.focal_length_px,
                      principal_point_px=(x0 + m, y0 + m), k1=cam.k1, k2=cam.k2, k3=cam.k3, p1=cam.p1,
                      p2=cam.p2), m
    except InvalidParameterError:
        return cam, 0


def _field(cam: Any, q: np.ndarray, margin_px: int = 7, mag_limit_v: float | None = None,
           deep: bool = False) -> tuple[np.ndarray, ...]:
    """Catalog stars whose light reaches the frame: pixel positions (K, 2), catalog indices, HIP, V."""
    qcam, m = _padded(cam, margin_px)
    f = _catalog(deep).stars_in_field(qcam, q, mag_limit_v)
    return f.pixel_xy - m, f.catalog_index, f.hip.astype(np.int64), f.mag_v


def render_scene(sim: Any, xy: np.ndarray, electrons: np.ndarray, ids: np.ndarray, seed: int) -> Any:
    """One Rust render of point sources (stars, false sources, planets: ids tell them apart)."""
    return sim.render(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]),
                      np.ascontiguousarray(electrons, dtype=np.float64), int(seed) & 0xFFFFFFFF,
                      ids=np.ascontiguousarray(ids, dtype=np.uint64))


FALSE_ID0 = 1 << 40
PLANET_ID0 = 2 << 40


def _image_sensor_params() -> Any:
    import dataclasses

    s = dataclasses.replace(_default_sensor(), cosmic_rate_per_cm2_s=0.0, cosmic_hits_per_frame=10.0,
                            cosmic_mean_e=5000.0)
    return s


def make_image_trial(seed: int) -> dict[str, Any]:
    """One hostile 1024x1024 frame of the default sensor, with its truth."""
    from startrack._core import Camera, Simulator

    rng = np.random.default_rng(seed)
    sen = _image_sensor_params()
    w, h = sen.width_px, sen.height_px
    fov = float(rng.uniform(10.0, 20.0))
    f_px = (w / 2) / math.tan(math.radians(fov) / 2)
    cam = Camera(w, h, f_px)
    q = Rotation.random(random_state=rng).as_quat()
    optics = ("unknown", "estimated", "known")[int(rng.integers(3))]
    gain_given = bool(rng.uniform() < 0.5)
    fov_hint = fov * (1.0 + rng.uniform(-0.03, 0.03))
    drop = float(rng.uniform(0.2, 0.5))
    n_planets = int(rng.integers(0, 4))
    n_hot = int(rng.integers(0, 3001))
    fp_seed = int(rng.integers(8))
    xy, cidx, hip, mag = _field(cam, q)
    e_all = _catalog_electrons()[cidx]
    keep = rng.uniform(size=len(cidx)) >= drop
    xy, cidx, hip, e = xy[keep], cidx[keep], hip[keep], e_all[keep]
    on = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    n_on = int(on.sum())
    n_false = int(rng.integers(0, n_on // 3 + 1))
    e_lo, e_hi = (float(e[on].min()), float(e[on].max())) if n_on else (400.0, 4000.0)
    false_xy = np.column_stack([rng.uniform(0, w, n_false), rng.uniform(0, h, n_false)])
    false_e = np.exp(rng.uniform(math.log(e_lo), math.log(e_hi), n_false))
    planet_xy = np.column_stack([rng.uniform(0, w, n_planets), rng.uniform(0, h, n_planets)])
    planet_x = rng.uniform(5.0, 50.0, n_planets)
    planet_e = planet_x * e_hi
    sim = _simulator(f"images/{fp_seed}", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                            fixed_pattern_seed=fp_seed))
    all_xy = np.vstack([xy, false_xy, planet_xy])
    all_e = np.concatenate([e, false_e, planet_e])
    ids = np.concatenate([cidx, FALSE_ID0 + np.arange(n_false), PLANET_ID0 + np.arange(n_planets)]).astype(np.uint64)
    fr = render_scene(sim, all_xy, all_e, ids, seed)
    img = fr.image.astype(np.int64)
    hot_cols = rng.integers(0, w, n_hot)
    hot_rows = rng.integers(0, h, n_hot)
    hot_dn = rng.uniform(200.0, 4000.0, n_hot)
    np.add.at(img, (hot_rows, hot_cols), np.round(hot_dn).astype(np.int64))
    img = np.clip(img, 0, (1 << sen.adc_bits) - 1).astype(np.uint16)
    hot_xy = np.vstack([np.column_stack([hot_cols + 0.5, hot_rows + 0.5]),
                        np.asarray(fr.hot_pixels, dtype=np.float64).reshape(-1, 2) + 0.5])
    params = {"width_px": w, "height_px": h, "fov_x_deg": fov, "focal_length_px": f_px, "optics": optics,
              "fov_hint_deg": fov_hint if optics == "estimated" else None, "gain_given": gain_given,
              "drop_fraction": drop, "n_stars_on_sensor": n_on, "n_false_sources": n_false, "n_planets": n_planets,
              "planet_x_brightest": planet_x.tolist(), "n_extra_hot_pixels": n_hot,
              "n_sensor_hot_pixels": int(len(fr.hot_pixels)), "n_cosmic_hits": int(len(fr.hits)),
              "fixed_pattern_seed": fp_seed, "q_true_xyzw": q.tolist()}
    sid = np.asarray(fr.star_id, dtype=np.uint64)
    is_star = sid < FALSE_ID0
    truth = {"star_xy": np.column_stack([fr.star_x_px, fr.star_y_px])[is_star],
             "star_hip": _catalog().hip[sid[is_star].astype(np.int64)].astype(np.int64),
             "star_mag": _catalog().mag_v[sid[is_star].astype(np.int64)],
             "false_xy": false_xy, "planet_xy": planet_xy, "hot_xy": hot_xy,
             "hit_xy": np.asarray(fr.hits, dtype=np.float64).reshape(-1, 2)}
    return {"image": img, "q": q, "camera": cam, "params": params, "truth": truth, "gain": sen.gain_e_per_dn}


def _nearest(xy: np.ndarray, pts: np.ndarray) -> tuple[int, float]:
    if len(pts) == 0:
        return -1, math.inf
    d = np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1])
    k = int(np.argmin(d))
    return k, float(d[k])


def image_match_truth(res: Any, truth: dict[str, np.ndarray], star_px: float = 2.0,
                      other_px: float = 3.0) -> dict[str, Any]:
    """What each matched detection really was: the right star (within 2 px), another star, or the nearest false
    source / planet / hot pixel / cosmic hit within 3 px, else unexplained. For wrong ones: the nearest hot pixel."""
    counts = {"right_star": 0, "other_star": 0, "false_source": 0, "planet": 0, "hot_pixel": 0, "cosmic_hit": 0,
              "unexplained": 0}
    wrong = []
    for c, h, p in zip(res.match_centroid_index, res.match_hip, res.match_xy_px, strict=True):
        k, d = _nearest(p, truth["star_xy"])
        if d <= star_px and int(truth["star_hip"][k]) == int(h):
            counts["right_star"] += 1
            continue
        kind = "other_star" if d <= star_px else None
        if kind is None:
            best = ("unexplained", math.inf)
            for name, key in (("false_source", "false_xy"), ("planet", "planet_xy"), ("hot_pixel", "hot_xy"),
                              ("cosmic_hit", "hit_xy")):
                _, dd = _nearest(p, truth[key])
                lim = 10.0 if name == "planet" else other_px
                if dd <= lim and dd < best[1]:
                    best = (name, dd)
            kind = best[0]
        counts[kind] += 1
        _, dhot = _nearest(p, truth["hot_xy"])
        wrong.append({"rank": int(c), "was": kind, "xy_px": [float(p[0]), float(p[1])], "matched_hip": int(h),
                      "nearest_star_px": d, "nearest_star_hip": int(truth["star_hip"][k]) if k >= 0 else None,
                      "nearest_star_mag_v": float(truth["star_mag"][k]) if k >= 0 else None,
                      "nearest_hot_pixel_px": dhot})
    return {"match_truth": counts, "wrong_matches": wrong[:20]}


def _solve_image(img: np.ndarray, solver: Any, q: np.ndarray, *, camera: Any = None, fov_deg: float | None = None,
                 fov_max_error_deg: float = 0.0, gain: float | None = None, timeout_s: float | None = 5.0,
                 truth: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    from startrack.solve import solve_image

    sol = solve_image(img, camera=camera, fov_deg=fov_deg, fov_max_error_deg=fov_max_error_deg, gain_e_per_dn=gain,
                      timeout_s=timeout_s, solver=solver)
    rec = _solution_fields(sol.result, q)
    rec.update(time_s=sol.total_time_s, detect_time_s=sol.detect_time_s, frame_status=sol.frame_status,
               attempt=sol.attempt, n_centroids=int(len(sol.xy_px)))
    if sol.result.solved and truth is not None:
        rec.update(image_match_truth(sol.result, truth))
    return rec


def run_image_trial(seed: int, timeout_s: float | None = 5.0) -> dict[str, Any]:
    t = make_image_trial(seed)
    p = t["params"]
    kw: dict[str, Any] = {}
    if p["optics"] == "known":
        kw["camera"] = t["camera"]
    elif p["optics"] == "estimated":
        kw.update(fov_deg=p["fov_hint_deg"], fov_max_error_deg=0.03 * p["fov_hint_deg"])
    rec = _solve_image(t["image"], _solver(), t["q"], gain=t["gain"] if p["gain_given"] else None,
                       timeout_s=timeout_s, truth=t["truth"], **kw)
    rec.update(seed=seed, params=p, variant={"optics": p["optics"], "gain_given": p["gain_given"]})
    return rec


# ---- classes ------------------------------------------------------------------------------------------------------

def make_class_trial(cls: str, seed: int) -> dict[str, Any]:
    """One frame of an issue 11 failure class, with its truth (see the module docs)."""
    from startrack._core import Camera, SensorParams, Simulator

    rng = np.random.default_rng(seed)
    sen = _default_sensor()
    params: dict[str, Any] = {"class": cls}
    extra_xy = np.zeros((0, 2))
    extra_e = np.zeros(0)
    e_scale = 1.0
    solve_kw: dict[str, Any] = {}
    narrow = False
    q = Rotation.random(random_state=rng).as_quat()
    if cls == "cubesat_8bit":
        w, h, fov = 1280, 960, 17.0
        cam = Camera.from_fov(w, h, fov)
        e_scale = float(rng.uniform(0.05, 0.2))  # a 3-6 mm aperture instead of 14.3 mm
        psf = float(rng.uniform(0.7, 1.2))
        sp = SensorParams(gain_e_per_dn=5.0, bias_dn=0.0, read_noise_e=3.5, dark_current_e_per_s=20.0,
                          dsnu_e_per_s=0.0, prnu_rms=0.01, full_well_e=10000.0, adc_bits=8, sky_e_per_px_s=2.0,
                          exposure_s=0.1, hot_pixel_fraction=0.0, cosmic_rate_per_cm2_s=0.0,
                          cosmic_hits_per_frame=0.0, pixel_pitch_um=sen.pixel_pitch_um)
        sim = _simulator(f"cubesat/{psf:.3f}", lambda: Simulator(w, h, sp, psf_sigma_px=psf, fixed_pattern_seed=1))
        params.update(flux_scale=e_scale, psf_sigma_px=psf)
    elif cls in ("bad_column", "nominal"):
        w, h = sen.width_px, sen.height_px
        cam = Camera(w, h, sen.focal_length_px)
        sim = _simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        fov = cam.fov_x_deg
        if cls == "bad_column":
            from startrack._core import quaternion_from_pointing

            cat = _catalog()
            bright = np.flatnonzero(cat.mag_v < 1.5)
            b = int(bright[int(rng.integers(len(bright)))])
            q = _pointed_near(rng, cat.v_icrs[b], 5.0, quaternion_from_pointing)
            params.update(bright_hip=int(cat.hip[b]), bright_mag_v=float(cat.mag_v[b]))
    elif cls == "narrow_faint":
        w, h = 1024, 1024
        fov = float(rng.uniform(4.0, 8.0))
        cam = Camera.from_fov(w, h, fov)
        e_scale = float(rng.uniform(4.0, 10.0))  # a 29-45 mm aperture: the catalog's V 7.5 is far above the limit
        sim = _simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        narrow = True  # rendered from the V <= 9 catalog; solved blind (the solver's own search ranges)
        params.update(flux_scale=e_scale)
    elif cls == "barrel":
        w, h = 1024, 1024
        k1 = float(rng.uniform(-0.45, -0.3))
        cam = Camera(w, h, (w / 2) / math.tan(math.radians(10.0)), k1=k1)
        fov = cam.fov_x_deg
        sim = _simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        params.update(k1=k1)
    else:
        raise ValueError(f"unknown class {cls!r}")
    xy, cidx, hip, mag = _field(cam, q, deep=narrow)
    e = _catalog_electrons(narrow)[cidx] * e_scale
    if cls == "bad_column":
        # Saturated bright star (x U(1, 20) brighter: bloom) with fragments along two spikes.
        bi = int(np.argmin(mag)) if len(mag) else -1
        if bi >= 0:
            e[bi] *= float(rng.uniform(1.0, 20.0))
            n_frag = int(rng.integers(4, 13))
            ang = rng.uniform(0, math.pi / 2) + (math.pi / 2) * rng.integers(0, 4, n_frag)
            rad = rng.uniform(8.0, 60.0, n_frag)
            extra_xy = xy[bi] + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
            extra_e = rng.uniform(2000.0, 20000.0, n_frag)
            params.update(n_fragments=n_frag, bright_star_xy_px=xy[bi].tolist(),
                          bright_star_electrons=float(e[bi]))
    ids = np.concatenate([cidx, FALSE_ID0 + np.arange(len(extra_e))]).astype(np.uint64)
    fr = render_scene(sim, np.vstack([xy, extra_xy]), np.concatenate([e, extra_e]), ids, seed)
    img = fr.image.astype(np.int64)
    vmax = (1 << int(sim.sensor.adc_bits)) - 1
    if cls == "bad_column":
        col = int(rng.integers(0, w))
        r0 = int(rng.integers(0, h // 2))
        kind = "bright" if rng.uniform() < 0.5 else "noisy"
        if kind == "bright":
            lvl = float(rng.uniform(30.0, 400.0))
            img[r0:, col] += int(round(lvl))
        else:
            lvl = float(rng.uniform(10.0, 60.0))
            img[r0:, col] += np.round(rng.normal(0.0, lvl, h - r0)).astype(np.int64)
        params.update(column=col, column_from_row=r0, column_kind=kind, column_level_dn=lvl)
    img = np.clip(img, 0, vmax)
    img = img.astype(np.uint8) if vmax <= 255 else img.astype(np.uint16)
    sid = np.asarray(fr.star_id, dtype=np.uint64)
    is_star = sid < FALSE_ID0
    on = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    params.update(width_px=w, height_px=h, fov_x_deg=fov, n_stars_on_sensor=int(on.sum()),
                  faintest_on_sensor_mag_v=float(mag[on].max()) if on.any() else None, q_true_xyzw=q.tolist(),
                  background_median_dn=float(np.median(img)))
    truth = {"star_xy": np.column_stack([fr.star_x_px, fr.star_y_px])[is_star],
             "star_hip": _catalog(narrow).hip[sid[is_star].astype(np.int64)].astype(np.int64),
             "star_mag": _catalog(narrow).mag_v[sid[is_star].astype(np.int64)],
             "false_xy": extra_xy, "planet_xy": np.zeros((0, 2)),
             "hot_xy": np.asarray(fr.hot_pixels, dtype=np.float64).reshape(-1, 2) + 0.5,
             "hit_xy": np.asarray(fr.hits, dtype=np.float64).reshape(-1, 2)}
    return {"image": img, "q": q, "camera": cam, "params": params, "truth": truth, "narrow": narrow,
            "solve_kw": solve_kw}


def run_class_trial(job: tuple[str, int], timeout_s: float | None = 5.0) -> dict[str, Any]:
    cls, seed = job
    t = make_class_trial(cls, seed)
    rec = _solve_image(t["image"], None, t["q"], timeout_s=timeout_s, truth=t["truth"], **t["solve_kw"])
    rec.update(seed=seed, params=t["params"], variant={"class": cls})
    return rec


# ---- driver -------------------------------------------------------------------------------------------------------

def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _call(job: tuple[str, Any, float | None]) -> dict[str, Any]:
    cmd, arg, timeout_s = job
    if cmd == "centroids":
        return run_centroid_trial(arg, timeout_s)
    if cmd == "images":
        return run_image_trial(arg, timeout_s)
    return run_class_trial(arg, timeout_s)


def run_campaign(cmd: str, seed: int, trials: int, jobs: int = 1, timeout_s: float | None = 5.0,
                 classes: Sequence[str] = CLASSES, progress: bool = False) -> list[dict[str, Any]]:
    """Every trial record of a campaign, in trial order (the same whatever ``jobs``)."""
    if cmd == "classes":
        args: list[Any] = [(c, trial_seed(seed, f"classes/{c}", i)) for c in classes for i in range(trials)]
    else:
        args = [trial_seed(seed, cmd, i) for i in range(trials)]
    work = [(cmd, a, timeout_s) for a in args]
    out: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    if jobs <= 1:
        it: Iterable[dict[str, Any]] = map(_call, work)
        pool = None
    else:
        pool = multiprocessing.get_context("fork").Pool(jobs, initializer=_worker_init)
        it = pool.imap(_call, work, chunksize=8 if cmd != "centroids" else 64)
    try:
        for i, r in enumerate(it):
            r["trial"] = i
            out.append(r)
            if progress and len(work) >= 200 and (i + 1) % (len(work) // 10) == 0:
                print(f"  {cmd}: {i + 1}/{len(work)} trials, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return out


VARIANTS = {"centroids": ("optics", "sigma_given", "pointing"), "images": ("optics", "gain_given"),
            "classes": ("class",)}


def _replay_cmd(cmd: str) -> Callable[[dict[str, Any]], str]:
    def f(r: dict[str, Any]) -> str:
        extra = f" --class {r['variant']['class']}" if cmd == "classes" else ""
        return f"scripts/campaign_trust.py {cmd}{extra} --replay {r['seed']}"
    return f


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=7"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def build_report(cmd: str, recs: list[dict[str, Any]], args: dict[str, Any], wall_s: float) -> dict[str, Any]:
    return _jsonable({
        "campaign": cmd,
        "args": args,
        "commit": _git_commit(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "wall_time_s": wall_s,
        "wall_time_per_trial_ms": wall_s / len(recs) * 1e3 if recs else None,
        "definitions": {
            "gross": "solved and (boresight > 180 arcsec or roll > 1800 arcsec or |error/sigma| >= 5 on any "
                     "camera axis of covariance_cam_rad2)",
            "wrong": "solved and boresight > 360 arcsec",
            "error_over_sigma": "rotvec(R_solved R_true^T) (camera frame) / sqrt(diag(covariance_cam_rad2)), x y roll",
        },
        "summary": summarise(recs, VARIANTS[cmd], _replay_cmd(cmd)),
    })


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("campaign", choices=("centroids", "images", "classes"))
    ap.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    ap.add_argument("--trials", type=int, default=100, help="trials (per class for 'classes')")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="JSON summary file")
    ap.add_argument("--records", type=Path, default=None, help="every trial record, JSON lines (.gz: gzipped)")
    ap.add_argument("--timeout-s", type=float, default=5.0, help="solver wall-clock budget per solve, s")
    ap.add_argument("--replay", type=int, default=None, metavar="SEED", help="run the one trial of this seed")
    ap.add_argument("--class", dest="cls", choices=CLASSES, default=None,
                    help="'classes': the class of --replay, or run only this class")
    a = ap.parse_args(argv)
    if a.replay is not None:
        if a.campaign == "classes" and a.cls is None:
            ap.error("--replay with 'classes' needs --class")
        arg: Any = (a.cls, a.replay) if a.campaign == "classes" else a.replay
        r = _call((a.campaign, arg, a.timeout_s))
        r["gross"] = is_gross(r)
        r["wrong"] = is_wrong(r)
        print(json.dumps(_jsonable(r), indent=1))
        return 0
    classes = (a.cls,) if a.cls else CLASSES
    t0 = time.perf_counter()
    recs = run_campaign(a.campaign, a.seed, a.trials, a.jobs, a.timeout_s, classes, progress=True)
    wall = time.perf_counter() - t0
    args = {"seed": a.seed, "trials": a.trials, "jobs": a.jobs, "timeout_s": a.timeout_s,
            "classes": list(classes) if a.campaign == "classes" else None}
    rep = build_report(a.campaign, recs, args, wall)
    s = rep["summary"]["all"]
    print(f"{a.campaign}: {s['trials']} trials, solved {s['solved']}, gross {s['gross']}, wrong {s['wrong']}, "
          f"{wall:.1f} s wall ({rep['wall_time_per_trial_ms']:.2f} ms/trial with {a.jobs} job(s))", file=sys.stderr)
    text = json.dumps(rep, indent=1) + "\n"
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
        print(a.out, file=sys.stderr)
    else:
        print(text)
    if a.records:
        opener = gzip.open if a.records.suffix == ".gz" else open
        with opener(a.records, "wt") as fh:
            for r in recs:
                fh.write(json.dumps(_jsonable(r)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
