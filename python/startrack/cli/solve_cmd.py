"""``startrack solve``: lost-in-space solve of images or centroid lists -> attitude, one file or a batch.

``startrack solve IMAGE|DIR|GLOB...`` reads each image (FITS, TIFF, PNG, JPEG, BMP; a folder contributes its image
files, a quoted glob pattern its matches), detects its stars and identifies them; ``startrack solve --centroids
FILE.csv --width-px W --height-px H --fov-deg X`` solves a centroid list (columns ``x_px, y_px`` and optionally
``flux_dn``, ``sigma_px``). Optics: ``--camera FILE.toml`` (a calibrated camera) or ``--fov-deg X
[--fov-max-error-deg E]`` (focal length estimated); with neither, an image is searched blind over 4-45 deg.

Per-input outputs (:mod:`startrack.cli.batch`): ``--wcs``, ``--corr`` (the identified stars: pixel, HIP, catalog
RA/Dec, V, residual) and ``--overlay`` take a file name for one input, or no value for ``STEM.wcs``,
``STEM.corr.csv``, ``STEM.overlay.png`` per input in ``--out-dir`` (default beside the input). An existing output
is never replaced without ``--overwrite``; an input whose requested outputs all exist is skipped, and says so.
``--jobs N`` solves N inputs at a time. Output: a text block per input, or ``--json``: one JSON object per input
per line (JSON lines); with several inputs a summary line on stderr. Exit status 0 when every input solved (or was
skipped), 1 when one did not, 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from startrack.cli.sensor_options import add_sensor_options, camera_from, gain_from
from startrack.solve import DEFAULT_MAX_CENTROIDS, format_probability


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("solve", help="identify the stars of images or centroid lists and report the attitude")
    p.add_argument("images", nargs="*", type=Path, metavar="IMAGE",
                   help="image files, folders of images, or quoted glob patterns to solve")
    p.add_argument("--centroids", action="append", type=Path, default=[], metavar="FILE.csv",
                   help="centroid list (columns x_px, y_px[, flux_dn][, sigma_px]); repeatable")
    add_sensor_options(p)
    p.add_argument("--catalog", type=Path, default=None, metavar="FILE.stcat",
                   help="onboard catalog to solve with (startrack catalog build; default: the shipped V <= 7.5 one, "
                        "and a V <= 9 one compiled on first use for 4-10 deg fields)")
    p.add_argument("--fov-deg", type=float, default=None, metavar="X", help="estimated FOV across the width, deg")
    p.add_argument("--fov-max-error-deg", type=float, default=None, metavar="E",
                   help="largest error of --fov-deg, deg (default: 10 %% of it; with neither: a blind search)")
    p.add_argument("--width-px", type=int, default=None, help="frame width for --centroids with --fov-deg")
    p.add_argument("--height-px", type=int, default=None, help="frame height for --centroids with --fov-deg")
    p.add_argument("--timeout-s", type=float, default=5.0, metavar="T", help="time limit per input (default 5 s)")
    p.add_argument("--max-centroids", type=int, default=DEFAULT_MAX_CENTROIDS, metavar="N",
                   help=f"brightest detections passed to the solver (default {DEFAULT_MAX_CENTROIDS}; patterns are "
                        "formed from the 30 brightest, the rest are matched in the refinement)")
    p.add_argument("--json", action="store_true", help="print one JSON object per input per line instead of text")
    p.add_argument("--overlay", nargs="?", const="", default=None, metavar="OUT.png",
                   help="write an overlay plot (a name for one image; no value: STEM.overlay.png per image)")
    p.add_argument("--wcs", nargs="?", const="", default=None, metavar="OUT.wcs",
                   help="write a FITS WCS header (a name for one input; no value: STEM.wcs per input)")
    p.add_argument("--corr", nargs="?", const="", default=None, metavar="OUT.csv",
                   help="write the identified stars as CSV (a name for one input; no value: STEM.corr.csv per input)")
    p.add_argument("--out-dir", type=Path, default=None, metavar="DIR",
                   help="folder of the per-input outputs (default: beside each input)")
    p.add_argument("--overwrite", "--force", action="store_true", help="replace existing outputs (default: never)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="inputs solved at a time (default 1)")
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
    if d["status"] == "error":
        return f"{name}: error: {d['error']}"
    if d["status"] == "skipped":
        return f"{name}: skipped (its outputs exist)"
    if d["status"] == "unusable_frame":
        return f"{name}: unusable frame ({d.get('frame_status', '?')}): no solve tried"
    if d["status"] != "solved":
        line = f"{name}: {d['status']} ({d['candidates_tried']} candidates, {d['solve_time_s'] * 1e3:.2f} ms)"
        if "frame_status" in d:
            line += (f"; frame {d['frame_status']}, {d['n_detections']} stars from the "
                     f"{d.get('detection_attempt', 'primary')} detection")
        if "searched" in d:
            fov = ", ".join(f"{lo:g}-{hi:g}" if lo != hi else f"{lo:.4g}" for lo, hi in d["searched"]["fov_deg"])
            line += f"\n  searched FOV {fov} deg, catalog {d['searched']['catalog']}; to widen: {d['searched']['widen']}"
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
    if d.get("parity", 1) < 0:
        lines.append("  parity -1: solved mirrored left-right (the attitude and match pixels are the mirrored image's; "
                     "the WCS and --corr map the image's own pixels)")
    if "detect_time_s" in d:
        retry = "" if d.get("detection_attempt", "primary") == "primary" else f" ({d['detection_attempt']} retry)"
        lines.append(f"  detection {d['detect_time_s'] * 1e3:.1f} ms{retry}, total {d['total_time_s'] * 1e3:.1f} ms")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from startrack.cli.batch import expand_inputs, plan_outputs
    from startrack.errors import UsageError

    for name, v, lo, hi in (("--max-centroids", args.max_centroids, 4, 100_000), ("--jobs", args.jobs, 1, 256),
                            ("--width-px", args.width_px, 1, 1_000_000), ("--height-px", args.height_px, 1, 1_000_000)):
        if v is not None and not lo <= v <= hi:
            raise UsageError(f"{name} must be an integer in {lo}..={hi}, got {v}")
    for name, fv in (("--timeout-s", args.timeout_s), ("--fov-deg", args.fov_deg),
                     ("--fov-max-error-deg", args.fov_max_error_deg)):
        if fv is not None and not (math.isfinite(fv) and fv >= 0):
            raise UsageError(f"{name} must be a finite number >= 0, got {fv}")
    images = expand_inputs(list(args.images))
    inputs = [("image", p) for p in images] + [("centroids", p) for p in args.centroids]
    if not inputs:
        raise UsageError("nothing to solve: give IMAGE files, folders or patterns, or --centroids FILE.csv")
    for _, path in inputs:
        if not path.is_file():
            raise UsageError(f"{path}: no such file")
    if args.camera is not None and args.fov_deg is not None:
        raise UsageError("give --camera or --fov-deg, not both")
    if args.overlay is not None and any(kind != "image" for kind, _ in inputs):
        raise UsageError("--overlay needs images (not --centroids)")
    plan = plan_outputs([p for _, p in inputs], {"wcs": args.wcs, "corr": args.corr, "overlay": args.overlay},
                        args.out_dir, args.overwrite)
    camera = camera_from(args.camera)  # errors here, before any solve
    opts = {
        "camera_path": args.camera, "gain": gain_from(args, camera), "catalog": args.catalog,
        "fov_deg": args.fov_deg, "fov_max_error_deg": _fov_error(args.fov_deg, args.fov_max_error_deg),
        "max_centroids": args.max_centroids, "timeout_s": args.timeout_s, "width_px": args.width_px,
        "height_px": args.height_px, "overwrite": plan.overwrite,
        "batch": len(inputs) > 1,
    }
    if args.catalog is not None and not args.catalog.is_file():
        raise UsageError(f"{args.catalog}: no such catalog file")
    if any(kind == "centroids" for kind, _ in inputs) and camera is None and (
            args.fov_deg is None or args.width_px is None or args.height_px is None):
        raise UsageError("--centroids needs --camera, or --fov-deg with --width-px and --height-px")
    jobs = [(kind, path, {k: v[i] for k, v in plan.paths.items()}, opts) for i, (kind, path) in enumerate(inputs)]
    counts = {"solved": 0, "not_solved": 0, "skipped": 0}
    for d in _run_jobs(jobs, args.jobs):
        counts[d["outcome"]] += 1
        for line in d.pop("messages"):
            print(line, file=sys.stderr)
        if args.json:
            print(json.dumps(d), flush=True)
        else:
            print(_text(d["input"], d), flush=True)
    if len(inputs) > 1:
        print(f"{len(inputs)} inputs: {counts['solved']} solved, {counts['not_solved']} not solved"
              + (f", {counts['skipped']} skipped (outputs exist)" if counts["skipped"] else ""), file=sys.stderr)
    return 0 if counts["not_solved"] == 0 else 1


#: The FOV error assumed when --fov-deg is given without --fov-max-error-deg, as a fraction of the FOV (a lens's
#: nominal focal length and a sensor's nominal size are rarely both known better).
DEFAULT_FOV_ERROR_FRAC = 0.1


def _fov_error(fov_deg: float | None, max_error_deg: float | None) -> float:
    if max_error_deg is not None:
        return max_error_deg
    return 0.0 if fov_deg is None else DEFAULT_FOV_ERROR_FRAC * fov_deg


def _run_jobs(jobs: list[tuple[str, Path, dict[str, Path], dict[str, Any]]], n_jobs: int) -> Any:
    """The results of ``jobs`` in input order, ``n_jobs`` at a time (worker processes when more than one)."""
    if n_jobs <= 1 or len(jobs) <= 1:
        return (solve_one(j) for j in jobs)
    import multiprocessing

    pool = multiprocessing.get_context("spawn").Pool(min(n_jobs, len(jobs)))

    def results() -> Any:
        with pool:
            yield from pool.imap(solve_one, jobs)

    return results()


_SOLVE_CONTEXT: dict[Any, Any] = {}


def _context(opts: dict[str, Any]) -> tuple[Any, Any]:
    """The camera and solver of ``opts``, made once per process."""
    key = (opts["camera_path"], opts["catalog"])
    if key not in _SOLVE_CONTEXT:
        camera = camera_from(opts["camera_path"])
        solver = None
        if opts["catalog"] is not None:
            from startrack.catalog import load_catalog
            from startrack.solve import solver_for_catalog

            solver = solver_for_catalog(load_catalog(opts["catalog"]))
        _SOLVE_CONTEXT[key] = (camera, solver)
    return _SOLVE_CONTEXT[key]


def solve_one(job: tuple[str, Path, dict[str, Path], dict[str, Any]]) -> dict[str, Any]:
    """Solves one input and writes its outputs: the JSON dict of the result with ``input``, ``outcome``
    (solved / not_solved / skipped), ``outputs`` (kind -> path written) and ``messages`` (lines for stderr). An
    input the readers or the solver refuse (a broken file, a frame of another size than ``--camera``) is
    ``not_solved`` with status ``error`` and the reason, and the batch goes on; with a single input the error is
    raised (one line, status 2)."""
    from startrack.errors import StartrackError

    try:
        return _solve_one(job)
    except StartrackError as e:
        if not job[3]["batch"]:
            raise
        name = os.fspath(job[1])
        return {"input": name, "status": "error", "error": str(e), "outcome": "not_solved", "outputs": {},
                "messages": []}


def _solve_one(job: tuple[str, Path, dict[str, Path], dict[str, Any]]) -> dict[str, Any]:
    from startrack.cli.batch import claim, write_corr
    from startrack.solve import (
        mirror_px,
        read_centroids_csv,
        read_image,
        result_to_dict,
        save_overlay,
        solve_centroids,
        solve_image,
        wcs_header,
    )

    kind, path, outputs, opts = job
    messages: list[str] = []
    name = os.fspath(path)
    if outputs and not opts["overwrite"] and all(p.exists() for p in outputs.values()):
        messages.append(f"{name}: skipped: {', '.join(os.fspath(p) for p in outputs.values())} exist; "
                        "not overwritten (--overwrite solves again and replaces them)")
        return {"input": name, "status": "skipped", "outcome": "skipped", "outputs": {}, "messages": messages}
    camera, solver = _context(opts)
    if kind == "image":
        sol = solve_image(path, camera=camera, fov_deg=opts["fov_deg"], fov_max_error_deg=opts["fov_max_error_deg"],
                          max_centroids=opts["max_centroids"], timeout_s=opts["timeout_s"], gain_e_per_dn=opts["gain"],
                          solver=solver)
        res, w, h, parity = sol.result, sol.width_px, sol.height_px, sol.parity
        d = result_to_dict(res)
        d.update(detect_time_s=sol.detect_time_s, total_time_s=sol.total_time_s, n_detections=len(sol.xy_px),
                 frame_status=sol.frame_status, detection_attempt=sol.attempt, parity=parity)
        if parity < 0:
            for m, (x, _) in zip(d.get("matches", []), sol.image_px(res.match_xy_px), strict=True):
                m["x_px"] = float(x)
    else:
        cl = read_centroids_csv(path)
        w, h = (camera.width_px, camera.height_px) if camera is not None else (opts["width_px"], opts["height_px"])
        n = max(opts["max_centroids"], 4)
        parity = 1
        res = solve_centroids(cl.xy_px[:n], camera=camera, width_px=w, height_px=h, fov_deg=opts["fov_deg"],
                              fov_max_error_deg=opts["fov_max_error_deg"],
                              sigma_px=None if cl.sigma_px is None else cl.sigma_px[:n], timeout_s=opts["timeout_s"],
                              solver=solver)
        d = result_to_dict(res)
    d["input"] = name
    d["outcome"] = "solved" if res.solved else "not_solved"
    d["searched"] = _searched(camera, opts)
    written: dict[str, str] = {}
    for out_kind, out in outputs.items():
        if out_kind != "overlay" and not res.solved:
            continue
        if not claim(out, opts["overwrite"]):
            messages.append(f"{out} exists; not overwritten (--overwrite replaces it)")
            continue
        if out_kind == "wcs":
            from astropy.io import fits

            # Header only (NAXIS = 0), as astrometry.net's .wcs.
            fits.PrimaryHDU(header=wcs_header(res, w, h, camera, parity=parity)).writeto(out, overwrite=True)
        elif out_kind == "corr":
            xy = sol.image_px(res.match_xy_px) if kind == "image" else None
            write_corr(out, res, _corr_catalogs(opts["catalog"]), xy)
        elif parity < 0:
            # Drawn on the mirrored image, as it solved (its labels stay readable).
            save_overlay(read_image(path)[:, ::-1], res, out, mirror_px(sol.xy_px, w))
        else:
            save_overlay(read_image(path), res, out, sol.xy_px)
        written[out_kind] = os.fspath(out)
    d["outputs"] = written
    d["messages"] = messages
    return d


def _searched(camera: Any, opts: dict[str, Any]) -> dict[str, Any]:
    """What the solve searched: the FOV range(s) (deg across the width) and the catalog, and how to widen it."""
    from startrack.solve import SEARCH_RANGES_DEG

    if camera is not None:
        return {"fov_deg": [[camera.camera.fov_x_deg] * 2], "catalog": _catalog_name(opts),
                "widen": "check the camera file (its focal length and pixel size)"}
    if opts["fov_deg"] is not None:
        lo, hi = opts["fov_deg"] - opts["fov_max_error_deg"], opts["fov_deg"] + opts["fov_max_error_deg"]
        return {"fov_deg": [[lo, hi]], "catalog": _catalog_name(opts),
                "widen": "a larger --fov-max-error-deg, or no --fov-deg for a blind search"}
    return {"fov_deg": [list(r) for r in SEARCH_RANGES_DEG], "catalog": _catalog_name(opts),
            "widen": "--max-centroids or --timeout-s (a blind search covers 4-45 deg)"}


def _catalog_name(opts: dict[str, Any]) -> str:
    return os.fspath(opts["catalog"]) if opts["catalog"] is not None else "shipped V <= 7.5 (V <= 9 under 10 deg)"


def _corr_catalogs(catalog_path: Path | None) -> list[Any]:
    """Catalogs to look the identified stars up in by HIP: ``--catalog``'s, else the deep catalog (a superset of
    the shipped one at the same epoch: every default search's stars are in it)."""
    if catalog_path is not None:
        from startrack.catalog import load_catalog

        return [load_catalog(catalog_path)]
    from startrack.solve import deep_catalog

    return [deep_catalog()]
