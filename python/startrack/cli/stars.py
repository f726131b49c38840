"""``startrack stars``: the catalog stars in a camera's frame at a given pointing.

``startrack stars --ra-deg 83.8 --dec-deg -5.4 --roll-deg 0 [--camera cam.toml] [--mag-limit 6] [--json]``
lists, brightest first, every catalog star the camera images on its sensor with its HIP id, V magnitude, pixel
position ``(x, y)`` (column, row; top-left pixel centre at (0.5, 0.5)) and ICRS RA/Dec; ``--json``: the document
of ``docs/json-schema.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("stars", help="list the catalog stars in the camera's frame at a pointing")
    p.add_argument("--ra-deg", type=float, required=True, help="boresight right ascension, deg")
    p.add_argument("--dec-deg", type=float, required=True, help="boresight declination, deg (-90..90)")
    p.add_argument("--roll-deg", type=float, default=0.0,
                   help="roll: celestial north from image up, counter-clockwise, deg (default 0)")
    p.add_argument("--camera", type=Path, default=None, metavar="FILE",
                   help="camera description (TOML, docs/camera.md), or 'default' (the built-in camera, the default)")
    p.add_argument("--catalog", type=Path, default=None, metavar="FILE",
                   help="onboard catalog file; default: the shipped Hipparcos catalog")
    p.add_argument("--mag-limit", type=float, default=None, metavar="M", help="list only stars with V <= M")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from startrack import quaternion_from_pointing
    from startrack.camera import default_camera
    from startrack.cli.sensor_options import camera_from
    from startrack.catalog import load_catalog, ra_dec_deg
    from startrack.errors import UsageError
    from startrack.schema import dumps, envelope

    for name, value in (("--ra-deg", args.ra_deg), ("--dec-deg", args.dec_deg), ("--roll-deg", args.roll_deg)):
        if not math.isfinite(value):
            raise UsageError(f"{name} must be a finite number, got {value}")
    if not -90.0 <= args.dec_deg <= 90.0:
        raise UsageError(f"--dec-deg must be within -90..90, got {args.dec_deg}")
    desc = default_camera() if args.camera is None else camera_from(args.camera)
    catalog = load_catalog(args.catalog)
    q = quaternion_from_pointing(args.ra_deg, args.dec_deg, args.roll_deg)
    field = catalog.stars_in_field(desc.camera, q, mag_limit_v=args.mag_limit)
    v_icrs = catalog.v_icrs[field.catalog_index]
    ra_deg, dec_deg = ra_dec_deg(v_icrs)
    if args.json:
        doc = {
            **envelope("stars"),
            "ra_deg": args.ra_deg, "dec_deg": args.dec_deg, "roll_deg": args.roll_deg,
            "cam_from_icrs_xyzw": q.tolist(),
            "camera": {"width_px": desc.camera.width_px, "height_px": desc.camera.height_px,
                       "fov_x_deg": desc.camera.fov_x_deg, "fov_y_deg": desc.camera.fov_y_deg},
            "stars": [
                {"hip": int(h), "mag_v": float(m), "x_px": float(xy[0]), "y_px": float(xy[1]),
                 "ra_deg": float(r), "dec_deg": float(d)}
                for h, m, xy, r, d in zip(field.hip, field.mag_v, field.pixel_xy, ra_deg, dec_deg, strict=True)
            ],
        }
        print(dumps(doc, indent=2))
        return 0
    cam = desc.camera
    print(f"pointing RA {args.ra_deg:.4f} deg, Dec {args.dec_deg:+.4f} deg, roll {args.roll_deg:.4f} deg; "
          f"camera {cam.width_px} x {cam.height_px} px, {cam.fov_x_deg:.3f} x {cam.fov_y_deg:.3f} deg")
    print(format_star_table(field.hip, field.mag_v, field.pixel_xy, ra_deg, dec_deg))
    print(f"{len(field)} stars in the frame")
    return 0


def format_star_table(hip: np.ndarray, mag_v: np.ndarray, pixel_xy: np.ndarray, ra_deg: np.ndarray,
                      dec_deg: np.ndarray, limit: int | None = None) -> str:
    """An aligned text table of stars: HIP, V, x_px, y_px, RA_deg, Dec_deg (first ``limit`` rows)."""
    rows = [f"{'HIP':>7} {'V':>6} {'x_px':>9} {'y_px':>9} {'RA_deg':>10} {'Dec_deg':>10}"]
    n = len(hip) if limit is None else min(limit, len(hip))
    for i in range(n):
        rows.append(f"{int(hip[i]):>7} {mag_v[i]:>6.2f} {pixel_xy[i, 0]:>9.3f} {pixel_xy[i, 1]:>9.3f} "
                    f"{ra_deg[i]:>10.5f} {dec_deg[i]:>+10.5f}")
    if n < len(hip):
        rows.append(f"... and {len(hip) - n} fainter")
    return "\n".join(rows)
