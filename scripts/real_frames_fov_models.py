"""How much a real frame's FOV depends on the lens model: refits each frame's identified stars with several models.

For every frame of ``shared/data/sky-images`` this solves the image (``startrack.solve.solve_image``, FOV searched
over 10-30 deg), takes the identified stars (centroid pixel, catalog direction), and refits them by least squares
(``scipy.optimize.least_squares``) with each of these models of the camera, attitude always free:

- ``pinhole``: centred pinhole, focal length ``F``;
- ``k1``: centred radial ``x = c + F u (1 + k1 |u|^2)`` (the solver's FOV-mode model);
- ``k1k2``: adds ``k2 |u|^4``;
- ``k1k2_pp``: ``k1``, ``k2`` and a free principal point;
- ``affine``: tangent-plane projection with a full 2x2 CD matrix (different scales per axis, skew: what
  astrometry.net fits before its SIP polynomial), reference pixel at the frame centre;
- ``sip2`` / ``sip3``: affine plus SIP polynomials of order 2 / 3 in both axes (astrometry.net's TAN-SIP model;
  its ``solve-field`` default order is 2).

Each fitted model gives the FOV the way ``reference.tsv`` and the solver define it: the angle between the rays of
the midpoints of opposite edges, across the width and across the height. Printed per frame and model: the RMS
pixel residual and the FOV width / height differences from the reference in %. A frame whose FOV swings with the
model by more than the reference's own stated accuracy (0.05 %) has an FOV the stars do not pin down (stars on
one half of the frame only extrapolate into the other half); a frame whose well-fitting models agree with each
other and not with the reference points at the reference. ``docs/identify.md`` ("Real frames") discusses the
output. Usage::

    .venv/bin/python scripts/real_frames_fov_models.py [--dir /work/shared/data/sky-images] [--markdown] [FILE ...]
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from startrack.catalog import load_catalog
from startrack.solve import solve_image
from startrack.wcs import sip_terms

F64 = npt.NDArray[np.float64]
MODELS = ("pinhole", "k1", "k1k2", "k1k2_pp", "affine", "sip2", "sip3")


def _radial(name: str, width: int, height: int) -> tuple[int, Callable[[F64], tuple[float, float, float, float]]]:
    """Number of optics parameters of a radial model and how to read (k1, k2, cx, cy) from them."""
    c = (width / 2.0, height / 2.0)
    if name == "pinhole":
        return 0, lambda q: (0.0, 0.0, *c)
    if name == "k1":
        return 1, lambda q: (q[0], 0.0, *c)
    if name == "k1k2":
        return 2, lambda q: (q[0], q[1], *c)
    return 4, lambda q: (q[0], q[1], q[2], q[3])


def fit_model(name: str, xy_px: F64, v_icrs: F64, q0_xyzw: F64, f0_px: float, width: int, height: int
              ) -> tuple[float, Callable[[float, float], F64]]:
    """Fits ``name`` to stars at pixels ``xy_px`` (N, 2) with catalog directions ``v_icrs`` (N, 3).

    Returns the RMS pixel residual (radial models) or tangent-plane residual in pixels (affine / SIP), and the
    fitted pixel -> unit ray function (camera frame for radial models, a frame fixed to the fit for the others:
    angles between rays are what the FOV needs).
    """
    rot0 = Rotation.from_quat(q0_xyzw).as_rotvec()
    if name in ("pinhole", "k1", "k1k2", "k1k2_pp"):
        n_opt, optics = _radial(name, width, height)
        p0 = np.r_[rot0, f0_px, np.zeros(n_opt)]
        if name == "k1k2_pp":
            p0[-2:] = (width / 2.0, height / 2.0)

        def project(p: F64) -> F64:
            c = Rotation.from_rotvec(p[:3]).apply(v_icrs)
            u = c[:, :2] / c[:, 2:3]
            k1, k2, cx, cy = optics(p[4:])
            r2 = (u**2).sum(axis=1, keepdims=True)
            return np.array([cx, cy]) + p[3] * u * (1 + k1 * r2 + k2 * r2 * r2)

        fit = least_squares(lambda p: (project(p) - xy_px).ravel(), p0, method="lm")
        p = fit.x

        def ray(x: float, y: float) -> F64:
            k1, k2, cx, cy = optics(p[4:])
            ud = np.array([(x - cx) / p[3], (y - cy) / p[3]])
            u = ud.copy()
            for _ in range(200):  # fixed point of u (1 + k1 r^2 + k2 r^4) = ud
                r2 = float(u @ u)
                u = ud / (1 + k1 * r2 + k2 * r2 * r2)
            r = np.array([u[0], u[1], 1.0])
            return r / np.linalg.norm(r)

        return math.sqrt(float(np.mean(fit.fun**2)) * 2), ray

    order = {"affine": 1, "sip2": 2, "sip3": 3}[name]
    terms = sip_terms(order)
    nt = len(terms)

    def to_tangent(p: F64, x: F64, y: F64) -> tuple[F64, F64]:
        cd = p[3:7].reshape(2, 2)
        a, b = p[7:7 + nt], p[7 + nt:7 + 2 * nt]
        u, v = x - width / 2.0, y - height / 2.0
        uu = u + sum(a[i] * u**pp * v**qq for i, (pp, qq) in enumerate(terms))
        vv = v + sum(b[i] * u**pp * v**qq for i, (pp, qq) in enumerate(terms))
        return cd[0, 0] * uu + cd[0, 1] * vv, cd[1, 0] * uu + cd[1, 1] * vv

    def resid(p: F64) -> F64:
        c = Rotation.from_rotvec(p[:3]).apply(v_icrs)
        t = c[:, :2] / c[:, 2:3]
        xi, eta = to_tangent(p, xy_px[:, 0], xy_px[:, 1])
        return np.r_[xi - t[:, 0], eta - t[:, 1]] * f0_px  # tangent-plane residual in pixels

    p0 = np.r_[rot0, 1 / f0_px, 0.0, 0.0, 1 / f0_px, np.zeros(2 * nt)]
    scale = np.r_[[1e-3] * 3, [1e-6] * 4, [1e-9] * (2 * nt)]
    fit = least_squares(resid, p0, x_scale=scale, method="trf")
    p = fit.x

    def ray_t(x: float, y: float) -> F64:
        xi, eta = to_tangent(p, np.array([x]), np.array([y]))
        r = np.array([xi[0], eta[0], 1.0])
        return r / np.linalg.norm(r)

    return math.sqrt(float(np.mean(fit.fun**2)) * 2), ray_t


def fovs_deg(ray: Callable[[float, float], F64], width: int, height: int) -> tuple[float, float]:
    """FOV across the width and the height, degrees: the angle between the rays of opposite edge midpoints."""
    def ang(a: F64, b: F64) -> float:
        return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b)))

    return (ang(ray(0.0, height / 2), ray(float(width), height / 2)),
            ang(ray(width / 2, 0.0), ray(width / 2, float(height))))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default=os.environ.get(
        "STARTRACK_SKY_IMAGES", str(Path(__file__).resolve().parents[2] / "shared/data/sky-images")))
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("files", nargs="*", help="frames (paths relative to --dir); default: all of reference.tsv")
    args = ap.parse_args()
    sky = Path(args.dir)
    with (sky / "reference.tsv").open() as fh:
        rows = {r["file"]: r for r in csv.DictReader(fh, delimiter="\t")}
    names = args.files or list(rows)
    v_all = np.asarray(load_catalog().v_icrs).reshape(-1, 3)
    head = ["file", "stars", "x span px"] + [f"{m} rms px / W % / H %" for m in MODELS]
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    for name in names:
        r = rows[name]
        sol = solve_image(sky / name, timeout_s=10.0)
        res = sol.result
        if not res.solved or res.quaternion_xyzw is None or res.focal_length_px is None:
            print(f"{name}: {res.status}")
            continue
        xy = np.asarray(res.match_xy_px, dtype=np.float64)
        v = v_all[np.asarray(res.match_catalog_index)]
        ref_w, ref_h = float(r["fov_width_deg"]), float(r["fov_height_deg"])
        cells = [name, str(len(xy)), f"{xy[:, 0].min():.0f}-{xy[:, 0].max():.0f} of {sol.width_px}"]
        for m in MODELS:
            rms, ray = fit_model(m, xy, v, res.quaternion_xyzw, res.focal_length_px, sol.width_px, sol.height_px)
            fw, fh = fovs_deg(ray, sol.width_px, sol.height_px)
            cells.append(f"{rms:.2f} / {100 * (fw / ref_w - 1):+.3f} / {100 * (fh / ref_h - 1):+.3f}")
        print(("| " + " | ".join(cells) + " |") if args.markdown else "  ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
