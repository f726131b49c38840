"""``startrack simulate``: render a star-tracker frame from the catalog and write it with its truth sidecar.

``startrack simulate (--ra-deg RA --dec-deg DEC [--roll-deg R] | --random) [--seed N] [--camera FILE]
[--catalog FILE] [--exposure-s S] [--rate-deg-s WX WY WZ] [--mag-limit M] [--no-hot-pixels] [--no-cosmic-rays]
[--fixed-pattern-seed N] -o OUT.(fits|png|tif|tiff|npy) [--overwrite] [--json]``

The image format follows the suffix; the truth goes to ``OUT.truth.json`` (``docs/simulator.md``). ``--random``
draws a uniformly distributed attitude from ``--seed``. ``--rate-deg-s`` is the body rate in the camera frame
(deg/s) during the exposure (motion smear). An existing output is never replaced without ``--overwrite`` (or ``--force``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("simulate", help="render a simulated frame (FITS/PNG/TIFF/NPY) with a JSON truth sidecar",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ra-deg", type=float, default=None, help="boresight right ascension, deg")
    p.add_argument("--dec-deg", type=float, default=None, help="boresight declination, deg (-90..90)")
    p.add_argument("--roll-deg", type=float, default=None, help="roll, deg (default 0; docs/attitude.md)")
    p.add_argument("--random", action="store_true", help="a uniformly random attitude drawn from --seed")
    p.add_argument("--seed", type=int, default=0, help="noise seed (and --random attitude seed), default 0")
    p.add_argument("--fixed-pattern-seed", type=int, default=0, help="sensor fixed-pattern seed, default 0")
    p.add_argument("--camera", type=Path, default=None, metavar="FILE",
                   help="camera description (TOML with [detector], docs/camera.md), or 'default' (the built-in "
                        "camera, the default)")
    p.add_argument("--catalog", type=Path, default=None, metavar="FILE",
                   help="onboard catalog (.stcat); default: the shipped catalog")
    p.add_argument("--exposure-s", type=float, default=None, help="exposure, s (default: the camera file's)")
    p.add_argument("--rate-deg-s", type=float, nargs=3, default=None, metavar=("WX", "WY", "WZ"),
                   help="body rate in the camera frame during the exposure, deg/s")
    p.add_argument("--mag-limit", type=float, default=None, metavar="M", help="render only stars with V <= M")
    p.add_argument("--hot-pixels", action=argparse.BooleanOptionalAction, default=True,
                   help="hot pixels (default on)")
    p.add_argument("--cosmic-rays", action=argparse.BooleanOptionalAction, default=True,
                   help="cosmic-ray / proton hits (default on)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT",
                   help="output image: .fits, .fit, .fts, .png, .tif, .tiff or .npy")
    p.add_argument("--overwrite", "--force", dest="force", action="store_true", help="replace existing output files")
    p.add_argument("--json", action="store_true", help="print a JSON summary (docs/json-schema.md) instead of text")
    p.set_defaults(run=run)


def _attitude(args: argparse.Namespace) -> np.ndarray:
    from startrack import quaternion_from_pointing
    from startrack.errors import UsageError

    given = [n for n, v in (("--ra-deg", args.ra_deg), ("--dec-deg", args.dec_deg), ("--roll-deg", args.roll_deg))
             if v is not None]
    if args.random:
        if given:
            raise UsageError(f"--random and {', '.join(given)} exclude each other")
        from scipy.spatial.transform import Rotation

        # scipy's as_quat is scalar-last (x, y, z, w), our convention; uniform on SO(3).
        return np.asarray(Rotation.random(random_state=np.random.default_rng(args.seed)).as_quat(), dtype=float)
    if args.ra_deg is None or args.dec_deg is None:
        raise UsageError("give --ra-deg and --dec-deg (and optionally --roll-deg), or --random")
    roll = 0.0 if args.roll_deg is None else args.roll_deg
    for name, value in (("--ra-deg", args.ra_deg), ("--dec-deg", args.dec_deg), ("--roll-deg", roll)):
        if not math.isfinite(value):
            raise UsageError(f"{name} must be a finite number, got {value}")
    if not -90.0 <= args.dec_deg <= 90.0:
        raise UsageError(f"--dec-deg must be within -90..90, got {args.dec_deg}")
    return np.asarray(quaternion_from_pointing(args.ra_deg, args.dec_deg, roll))


def run(args: argparse.Namespace) -> int:
    from startrack.catalog import load_catalog
    from startrack.errors import UsageError
    from startrack.io.frame_files import image_format, truth_path, write_frame
    from startrack.simulate import FrameSimulator

    for name, v in (("--seed", args.seed), ("--fixed-pattern-seed", args.fixed_pattern_seed)):
        if not 0 <= v < 2**64:
            raise UsageError(f"{name} must be in 0..2^64-1, got {v}")
    if args.exposure_s is not None and not (math.isfinite(args.exposure_s) and args.exposure_s > 0):
        raise UsageError(f"--exposure-s must be finite and > 0 s, got {args.exposure_s}")
    if args.mag_limit is not None and not math.isfinite(args.mag_limit):
        raise UsageError(f"--mag-limit must be a finite number, got {args.mag_limit}")
    rate = None
    if args.rate_deg_s is not None:
        if not all(math.isfinite(w) for w in args.rate_deg_s):
            raise UsageError(f"--rate-deg-s must be 3 finite numbers, got {args.rate_deg_s}")
        rate = np.radians(np.asarray(args.rate_deg_s, dtype=float))
    fmt = image_format(args.output)  # an unknown suffix fails before any work
    if not args.force:
        for p in (args.output, truth_path(args.output)):
            if p.exists():
                raise UsageError(f"{p} exists (--overwrite or --force replaces it)")
    q = _attitude(args)
    catalog = load_catalog(args.catalog)
    fs = FrameSimulator(None if args.camera is None or str(args.camera) == "default" else args.camera,
                        exposure_s=args.exposure_s, catalog=catalog, mag_limit_v=args.mag_limit,
                        hot_pixels=args.hot_pixels, cosmic_rays=args.cosmic_rays,
                        fixed_pattern_seed=args.fixed_pattern_seed)
    frame = fs.render(q, seed=args.seed, rate_cam_rad_s=rate)
    written = write_frame(frame, args.output, force=args.force)
    if args.json:
        from startrack.schema import dumps

        print(dumps(summary_document(frame, str(written.image_path), str(written.truth_path)), indent=2))
    else:
        print(summary(frame, str(written.image_path), str(written.truth_path), fmt))
    return 0


def summary_document(frame: object, image_path: str, truth_file: str) -> dict[str, object]:
    """The simulated frame's summary as a document of the JSON schema (kind ``simulate``); the full truth is the
    sidecar ``truth_file`` (``docs/simulator.md``)."""
    from startrack.schema import envelope
    from startrack.simulate import SimulatedFrame

    assert isinstance(frame, SimulatedFrame)
    t, c = frame.truth, frame.camera
    h, w = frame.image.shape
    return {**envelope("simulate"), "image": image_path, "truth": truth_file, "width_px": int(w), "height_px": int(h),
            "cam_from_icrs_xyzw": [float(v) for v in frame.cam_from_icrs_xyzw], "ra_deg": float(frame.ra_deg),
            "dec_deg": float(frame.dec_deg), "roll_deg": float(frame.roll_deg), "fov_x_deg": float(c.fov_x_deg),
            "fov_y_deg": float(c.fov_y_deg), "exposure_s": float(frame.exposure_s), "seed": int(frame.seed),
            "fixed_pattern_seed": int(frame.fixed_pattern_seed),
            "catalog_epoch_jyear": float(frame.catalog_epoch_jyear), "n_stars": int(t.n_stars),
            "n_hot_pixels": int(t.hot_pixels.shape[0]), "n_hits": int(t.hits.shape[0])}


def summary(frame: object, image_path: str, truth_file: str, fmt: str) -> str:
    """The one-screen text summary of a simulated frame."""
    from startrack.simulate import SimulatedFrame

    assert isinstance(frame, SimulatedFrame)
    f, t, s, c = frame, frame.truth, frame.sensor, frame.camera
    h, w = f.image.shape
    q = ", ".join(f"{v:+.8f}" for v in f.cam_from_icrs_xyzw)
    rate = "none" if f.rate_cam_rad_s is None else \
        "(" + ", ".join(f"{math.degrees(v):g}" for v in f.rate_cam_rad_s) + ") deg/s (camera frame)"
    sat_dn = min(2 ** s.adc_bits - 1, s.bias_dn + s.full_well_e / s.gain_e_per_dn)
    lines = [
        f"wrote {image_path} ({w} x {h} px, uint16, {fmt.upper()}) and {truth_file}",
        f"attitude   RA {f.ra_deg:.4f} deg, Dec {f.dec_deg:+.4f} deg, roll {f.roll_deg:.4f} deg; "
        f"cam_from_icrs q_xyzw = ({q})",
        f"camera     {Path(c.source).name if c.source else '(in memory)'}: {c.width_px} x {c.height_px} px, "
        f"{c.fov_x_deg:.3f} x {c.fov_y_deg:.3f} deg, aperture {s.aperture_diameter_mm:g} mm, "
        f"PSF sigma {s.psf_sigma_px:g} px, QE {s.qe_table}",
        f"exposure   {f.exposure_s:g} s, rate {rate}, seed {f.seed}, fixed-pattern seed {f.fixed_pattern_seed}",
        f"catalog    {f.catalog_source}, V <= {f.catalog_mag_limit_v:g}, epoch J{f.catalog_epoch_jyear:g}"
        + ("" if f.mag_limit_v is None else f", rendering V <= {f.mag_limit_v:g}"),
        f"stars      {t.n_stars} rendered (query margin {f.margin_px} px beyond the edge)",
    ]
    if t.n_stars:
        k = int(np.argmin(t.mag_v))
        lines.append(f"brightest  HIP {int(t.hip[k])}, V {t.mag_v[k]:.2f}, at ({t.x_px[k]:.2f}, {t.y_px[k]:.2f}) px, "
                     f"{t.electrons[k]:,.0f} e-")
        lines.append(f"electrons  total {t.electrons.sum():,.0f} e- from stars ({t.electrons_in_frame.sum():,.0f} "
                     f"on the frame); faintest V {np.nanmax(t.mag_v):.2f} gives {t.electrons.min():,.0f} e-")
    lines.append(f"defects    {t.hot_pixels.shape[0]} hot pixels, {t.hits.shape[0]} cosmic-ray hits")
    img = f.image
    lines.append(f"image      DN min {int(img.min())}, median {float(np.median(img)):.0f}, max {int(img.max())}; "
                 f"{int(np.count_nonzero(img >= math.floor(sat_dn)))} pixels at saturation ({sat_dn:.0f} DN)")
    return "\n".join(lines)
