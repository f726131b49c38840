"""Study ``hostile_centroids``: hostile centroid lists through ``startrack._core.Solver.solve`` (issue 10).

Uniform random attitudes (10 % of the trials pointed within 3 deg of the Pleiades, 10 % within 3 deg of Mizar,
random roll), frame 640x480 / 1024x768 / 1280x960 / 2048x1536, FOV across the width U(10, 20) deg, catalog stars to
V U(5.5, 7.0) with 20-50 % of them dropped, Gaussian noise sigma U(0, 1) px, brightness ranks jittered by N(0, U(0,
0.3)) mag, false stars (up to a third of the list) at uniform positions and ranks, 0-3 planets at the head of the
list, the brightest 30-100 kept. Optics: the true FOV with a 1 % maximum error (75 %) or the camera
(``Camera.from_fov``, 25 %). The per-star sigma is given in half the trials. The ranges named in :data:`DEFAULTS`
can be changed by a campaign spec (same random draws, other bounds).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from startrack.campaign import seeds
from startrack.campaign.studies import common

FRAME_SIZES = ((640, 480), (1024, 768), (1280, 960), (2048, 1536))
STREAM = "centroids"
VARIANT_KEYS = ("optics", "sigma_given", "pointing")
#: Spec parameters and their defaults: the solver's wall-clock budget, and the [low, high] of each uniform draw.
DEFAULTS: dict[str, Any] = {"timeout_s": 5.0, "fov_deg": [10.0, 20.0], "mag_limit_v": [5.5, 7.0],
                            "drop_fraction": [0.2, 0.5], "noise_px": [0.0, 1.0], "rank_jitter_mag": [0.0, 0.3]}
#: How each parameter is checked (:mod:`startrack.campaign.spec`): a positive number, or [low, high] within bounds.
PARAM_KINDS: dict[str, tuple[Any, ...]] = {"timeout_s": ("positive",), "fov_deg": ("range", 1.0, 120.0),
                                           "mag_limit_v": ("range", -2.0, 20.0), "drop_fraction": ("range", 0.0, 1.0),
                                           "noise_px": ("range", 0.0, 100.0), "rank_jitter_mag": ("range", 0.0, 10.0)}


def make_centroid_trial(seed: int, ranges: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The inputs of one hostile centroid trial (and the truth label of every centroid); ``ranges``: the [low, high]
    of the draws named in :data:`DEFAULTS` (the defaults where absent)."""
    from startrack._core import Camera

    rg = {**DEFAULTS, **(ranges or {})}
    rng = np.random.default_rng(seed)
    w, h = FRAME_SIZES[int(rng.integers(len(FRAME_SIZES)))]
    fov = float(rng.uniform(*rg["fov_deg"]))
    u = rng.uniform()
    kind = "pleiades" if u < 0.1 else ("mizar" if u < 0.2 else "random")
    cam = Camera.from_fov(w, h, fov)
    q = common.random_attitude(rng, kind, cam.fov_y_deg)
    optics = "camera" if rng.uniform() < 0.25 else "fov"
    vlim = float(rng.uniform(*rg["mag_limit_v"]))
    drop = float(rng.uniform(*rg["drop_fraction"]))
    noise = float(rng.uniform(*rg["noise_px"]))
    jitter = float(rng.uniform(*rg["rank_jitter_mag"]))
    sigma_given = bool(rng.uniform() < 0.5)
    n_planets = int(rng.integers(0, 4))
    n_keep = int(rng.integers(30, 101))
    stars = common.catalog().stars_in_field(cam, q, vlim)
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


def run_centroid_trial(seed: int, timeout_s: float | None = 5.0,
                       ranges: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """One hostile centroid trial solved and scored (the record of :mod:`startrack.campaign.scoring`)."""
    t = make_centroid_trial(seed, ranges)
    p = t["params"]
    solver = common.solver()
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
        rec = common.solution_fields(res, t["q"])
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



def run_trial(base_seed: int, index: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """Trial ``index`` of a campaign of base seed ``base_seed`` (see :mod:`startrack.campaign.seeds`)."""
    p = {**DEFAULTS, **params}
    return run_centroid_trial(seeds.trial_seed(base_seed, STREAM, index), p["timeout_s"], p)
