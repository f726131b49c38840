"""Study ``trust_classes``: the issue-11 failure classes, solved blind with ``solve_image``.

``cubesat_8bit`` (1280x960 at 17 deg, dark-subtracted 8-bit, background clipped at 0 DN, noise ~0.8 DN),
``bad_column`` (a bright or noisy column and a saturated bright star with fragments), ``narrow_faint`` (1024x1024 at
4-8 deg with a deep aperture, rendered from the V <= 9 catalog, solved blind), ``barrel`` (k1 -0.3 to -0.45 on a
20 deg field) and ``nominal`` (the default camera and sensor).

In a campaign, trial ``i`` is trial ``i // n`` of class ``classes[i % n]`` (``n`` classes): the classes interleave,
so any prefix of a campaign covers them all; each class has its own seed stream (``classes/NAME``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from startrack.campaign import seeds
from startrack.campaign.studies import common
from startrack.campaign.studies.hostile_images import (
    FALSE_ID0,
    field_stars,
    render_scene,
    solve_and_score,
)

CLASSES = seeds.TRUST_CLASSES
VARIANT_KEYS = ("class",)
#: Spec parameters and their defaults: the solver's wall-clock budget per solve (s), and the classes to run.
DEFAULTS: dict[str, Any] = {"timeout_s": 5.0, "classes": list(CLASSES)}
PARAM_KINDS: dict[str, tuple[Any, ...]] = {"timeout_s": ("positive",), "classes": ("subset", CLASSES)}


def make_class_trial(cls: str, seed: int) -> dict[str, Any]:
    """One frame of an issue 11 failure class, with its truth (see the module docs)."""
    from startrack._core import Camera, SensorParams, Simulator

    rng = np.random.default_rng(seed)
    sen = common.default_sensor()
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
        sim = common.simulator(f"cubesat/{psf:.3f}", lambda: Simulator(w, h, sp, psf_sigma_px=psf, fixed_pattern_seed=1))
        params.update(flux_scale=e_scale, psf_sigma_px=psf)
    elif cls in ("bad_column", "nominal"):
        w, h = sen.width_px, sen.height_px
        cam = Camera(w, h, sen.focal_length_px)
        sim = common.simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        fov = cam.fov_x_deg
        if cls == "bad_column":
            from startrack._core import quaternion_from_pointing

            cat = common.catalog()
            bright = np.flatnonzero(cat.mag_v < 1.5)
            b = int(bright[int(rng.integers(len(bright)))])
            q = common.pointed_near(rng, cat.v_icrs[b], 5.0, quaternion_from_pointing)
            params.update(bright_hip=int(cat.hip[b]), bright_mag_v=float(cat.mag_v[b]))
    elif cls == "narrow_faint":
        w, h = 1024, 1024
        fov = float(rng.uniform(4.0, 8.0))
        cam = Camera.from_fov(w, h, fov)
        e_scale = float(rng.uniform(4.0, 10.0))  # a 29-45 mm aperture: the catalog's V 7.5 is far above the limit
        sim = common.simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        narrow = True  # rendered from the V <= 9 catalog; solved blind (the solver's own search ranges)
        params.update(flux_scale=e_scale)
    elif cls == "barrel":
        w, h = 1024, 1024
        k1 = float(rng.uniform(-0.45, -0.3))
        cam = Camera(w, h, (w / 2) / math.tan(math.radians(10.0)), k1=k1)
        fov = cam.fov_x_deg
        sim = common.simulator("default", lambda: Simulator(w, h, sen.sensor_params(), psf_sigma_px=sen.psf_sigma_px,
                                                      fixed_pattern_seed=0))
        params.update(k1=k1)
    else:
        raise ValueError(f"unknown class {cls!r}")
    xy, cidx, hip, mag = field_stars(cam, q, deep=narrow)
    e = common.catalog_electrons(narrow)[cidx] * e_scale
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
             "star_hip": common.catalog(narrow).hip[sid[is_star].astype(np.int64)].astype(np.int64),
             "star_mag": common.catalog(narrow).mag_v[sid[is_star].astype(np.int64)],
             "false_xy": extra_xy, "planet_xy": np.zeros((0, 2)),
             "hot_xy": np.asarray(fr.hot_pixels, dtype=np.float64).reshape(-1, 2) + 0.5,
             "hit_xy": np.asarray(fr.hits, dtype=np.float64).reshape(-1, 2)}
    return {"image": img, "q": q, "camera": cam, "params": params, "truth": truth, "narrow": narrow,
            "solve_kw": solve_kw}


def run_class_trial(job: tuple[str, int], timeout_s: float | None = 5.0) -> dict[str, Any]:
    cls, seed = job
    t = make_class_trial(cls, seed)
    rec = solve_and_score(t["image"], None, t["q"], timeout_s=timeout_s, truth=t["truth"], **t["solve_kw"])
    rec.update(seed=seed, params=t["params"], variant={"class": cls})
    return rec



def run_trial(base_seed: int, index: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """Trial ``index`` of a campaign of base seed ``base_seed``: class ``classes[index % n]``, its trial ``index //
    n``."""
    p = {**DEFAULTS, **params}
    classes = list(p["classes"])
    cls = classes[index % len(classes)]
    return run_class_trial((cls, seeds.trial_seed(base_seed, f"classes/{cls}", index // len(classes))), p["timeout_s"])
