"""``startrack solve``: lost-in-space solve of images or centroid lists -> attitude.

``startrack solve IMAGE...`` reads each image (FITS, TIFF, PNG, JPEG, BMP), detects its stars and identifies them;
``startrack solve --centroids FILE.csv --width-px W --height-px H --fov-deg X`` solves a centroid list (columns
``x_px, y_px`` and optionally ``flux_dn``, ``sigma_px``). Optics: ``--camera FILE.toml`` (a calibrated camera) or
``--fov-deg X [--fov-max-error-deg E]`` (focal length estimated); with neither, an image is searched over the
default 10-30 deg range. Output: text, or ``--json`` (one object per input, in a list); ``--overlay OUT.png`` and
``--wcs OUT.fits`` for a single input. Exit status 0 when every input solved, 1 when one did not, 2 on a usage
error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

from startrack.cli.sensor_options import add_sensor_options, gain_from
from startrack.solve import DEFAULT_MAX_CENTROIDS, format_probability


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("solve", help="identify the stars of images or centroid lists and report the attitude")
    p.add_argument("images", nargs="*", type=Path, metavar="IMAGE", help="image files to solve")
    p.add_argument("--centroids", action="append", type=Path, default=[], metavar="FILE.csv",
                   help="centroid list (columns x_px, y_px[, flux_dn][, sigma_px]); repeatable")
    add_sensor_options(p)
    p.add_argument("--catalog", type=Path, default=None, metavar="FILE.stcat",
                   help="onboard catalog to solve with (startrack catalog build; default: the shipped V <= 7.5 one, "
                        "and a V <= 9 one compiled on first use for 4-10 deg fields)")
    p.add_argument("--fov-deg", type=float, default=None, metavar="X", help="estimated FOV across the width, deg")
    p.add_argument("--fov-max-error-deg", type=float, default=None, metavar="E",
                   help="largest error of --fov-deg, deg (default 0; with neither: the 10-30 deg range)")
    p.add_argument("--width-px", type=int, default=None, help="frame width for --centroids with --fov-deg")
    p.add_argument("--height-px", type=int, default=None, help="frame height for --centroids with --fov-deg")
    p.add_argument("--timeout-s", type=float, default=5.0, metavar="T", help="time limit per input (default 5 s)")
    p.add_argument("--max-centroids", type=int, default=DEFAULT_MAX_CENTROIDS, metavar="N",
                   help=f"brightest detections passed to the solver (default {DEFAULT_MAX_CENTROIDS}; patterns are "
                        "formed from the 30 brightest, the rest are matched in the refinement)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--overlay", type=Path, default=None, metavar="OUT.png", help="write an overlay plot (one image)")
    p.add_argument("--wcs", type=Path, default=None, metavar="OUT.fits", help="write a FITS WCS header (one input)")
    p.set_defaults(run=run)


def _optics_line(d: dict[str, Any]) -> str:
    if not d["focal_length_estimated"]:
        return f"  FOV {d['fov_x_deg']:.4f} x {d['fov_y_deg']:.4f} deg, focal length {d['focal_length_px']:.2f} px (camera)"
    line = (f"  FOV {d['fov_x_deg']:.4f} +- {d['fov_x_sigma_deg']:.4f} x {d['fov_y_deg']:.4f} +- "
            f"{d['fov_y_sigma_deg']:.4f} deg, focal length {d['focal_length_px']:.2f} +- "
            f"{d['focal_length_sigma_px']:.2f} px (estimated)")
    if d["distortion_k1"]:
        line += f", k1 {d['distortion_k1']:+.4f} +- {d['distortion_k1_sigma']:.4f}"
    return line


def _text(name: str, d: dict[str, Any]) -> str:
    if d["status"] == "unusable_frame":
        return f"{name}: unusable frame ({d.get('frame_status', '?')}): no solve tried"
    if d["status"] != "solved":
        line = f"{name}: {d['status']} ({d['candidates_tried']} candidates, {d['solve_time_s'] * 1e3:.2f} ms)"
        if "frame_status" in d:
            line += (f"; frame {d['frame_status']}, {d['n_detections']} stars from the "
                     f"{d.get('detection_attempt', 'primary')} detection")
        return line
    s = d["sigma_cam_arcsec"]
    lines = [
        f"{name}: solved in {d['solve_time_s'] * 1e3:.2f} ms ({d['candidates_tried']} candidates)",
        f"  RA {d['ra_deg']:.5f} deg  Dec {d['dec_deg']:.5f} deg  roll {d['roll_deg']:.4f} deg",
        _optics_line(d),
        f"  quaternion cam_from_icrs (x, y, z, w) = ({', '.join(f'{v:.9f}' for v in d['quaternion_xyzw'])})",
        f"  1-sigma x, y, roll = {s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f} arcsec; RMS residual {d['rms_residual_arcsec']:.2f} arcsec",
        f"  {len(d['matches'])} stars identified, false-match probability {format_probability(d['false_match_probability'])}",
    ]
    if "detect_time_s" in d:
        retry = "" if d.get("detection_attempt", "primary") == "primary" else f" ({d['detection_attempt']} retry)"
        lines.append(f"  detection {d['detect_time_s'] * 1e3:.1f} ms{retry}, total {d['total_time_s'] * 1e3:.1f} ms")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from startrack.camera import load_camera
    from startrack.errors import UsageError
    from startrack.solve import (
        read_centroids_csv,
        read_image,
        result_to_dict,
        save_overlay,
        solve_centroids,
        solve_image,
        wcs_header,
    )

    for name, v, lo, hi in (("--max-centroids", args.max_centroids, 4, 100_000),
                            ("--width-px", args.width_px, 1, 1_000_000), ("--height-px", args.height_px, 1, 1_000_000)):
        if v is not None and not lo <= v <= hi:
            raise UsageError(f"{name} must be an integer in {lo}..={hi}, got {v}")
    for name, fv in (("--timeout-s", args.timeout_s), ("--fov-deg", args.fov_deg),
                     ("--fov-max-error-deg", args.fov_max_error_deg)):
        if fv is not None and not (math.isfinite(fv) and fv >= 0):
            raise UsageError(f"{name} must be a finite number >= 0, got {fv}")
    inputs = [("image", p) for p in args.images] + [("centroids", p) for p in args.centroids]
    if not inputs:
        raise UsageError("nothing to solve: give IMAGE files or --centroids FILE.csv")
    if args.camera is not None and args.fov_deg is not None:
        raise UsageError("give --camera or --fov-deg, not both")
    if (args.overlay or args.wcs) and len(inputs) != 1:
        raise UsageError("--overlay and --wcs need exactly one input")
    if args.overlay and inputs[0][0] != "image":
        raise UsageError("--overlay needs an image")
    for out in (args.overlay, args.wcs):
        if out is not None and out.exists():
            raise UsageError(f"{out} exists; not overwritten")
    camera = load_camera(args.camera) if args.camera is not None else None
    gain = gain_from(args, camera)
    solver = None
    if args.catalog is not None:
        from startrack.catalog import load_catalog
        from startrack.solve import solver_for_catalog

        if not args.catalog.is_file():
            raise UsageError(f"{args.catalog}: no such catalog file")
        solver = solver_for_catalog(load_catalog(args.catalog))
    err = args.fov_max_error_deg if args.fov_max_error_deg is not None else 0.0

    results: list[dict[str, Any]] = []
    all_solved = True
    for kind, path in inputs:
        if not path.is_file():
            raise UsageError(f"{path}: no such file")
        if kind == "image":
            sol = solve_image(path, camera=camera, fov_deg=args.fov_deg, fov_max_error_deg=err,
                              max_centroids=args.max_centroids, timeout_s=args.timeout_s, gain_e_per_dn=gain,
                              solver=solver)
            res, w, h = sol.result, sol.width_px, sol.height_px
            d = result_to_dict(res)
            d.update(detect_time_s=sol.detect_time_s, total_time_s=sol.total_time_s, n_detections=len(sol.xy_px),
                     frame_status=sol.frame_status, detection_attempt=sol.attempt)
            if args.overlay:
                save_overlay(read_image(path), res, args.overlay, sol.xy_px)
        else:
            cl = read_centroids_csv(path)
            if camera is not None:
                w, h = camera.width_px, camera.height_px
            else:
                if args.fov_deg is None or args.width_px is None or args.height_px is None:
                    raise UsageError("--centroids needs --camera, or --fov-deg with --width-px and --height-px")
                w, h = args.width_px, args.height_px
            res = solve_centroids(cl.xy_px[: max(args.max_centroids, 4)], camera=camera, width_px=w, height_px=h,
                                  fov_deg=args.fov_deg, fov_max_error_deg=err,
                                  sigma_px=None if cl.sigma_px is None else cl.sigma_px[: max(args.max_centroids, 4)],
                                  timeout_s=args.timeout_s, solver=solver)
            d = result_to_dict(res)
        d["input"] = os.fspath(path)
        all_solved &= res.solved
        if args.wcs and res.solved:
            hdr = wcs_header(res, w, h, camera)
            from astropy.io import fits

            fits.PrimaryHDU(header=hdr).writeto(args.wcs)  # header only (NAXIS = 0), as astrometry.net's .wcs
        results.append(d)
        if not args.json:
            print(_text(os.fspath(path), d))
    if args.json:
        print(json.dumps(results, indent=2))
    return 0 if all_solved else 1
