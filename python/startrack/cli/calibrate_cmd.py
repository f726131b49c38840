"""``startrack calibrate``: fit the camera model to star frames and write a camera file every command reads.

``startrack calibrate FRAME... [--camera START.toml] -o CAMERA.toml [--report DIR] [--tangential] [--k3]
[--fix NAME ...] [--k-sigma K] [--epoch YEAR] [--skip-unsolved] [--overwrite] [--json]``

Each frame is identified lost in space (``startrack solve``'s image solver), then the focal length, principal
point, focal-plane tilt, radial k1/k2 (``--tangential``: p1/p2; ``--k3``) and one attitude per frame are fitted
jointly over all frames, with outlier rejection and a covariance (``docs/calibration.md``). Parameters the stars
do not determine are fixed at the start value and named. ``--report DIR`` writes ``DIR/report.txt``,
``DIR/calibration.json`` and ``DIR/residuals.png`` (residual vectors across the focal plane, before and after).
An existing output is never replaced without ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("calibrate", help="fit the camera model (focal length, principal point, tilt, distortion) "
                       "to star frames", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("frames", nargs="+", type=Path, metavar="FRAME", help="star frames of one camera (any image "
                   "format startrack reads)")
    p.add_argument("--camera", type=Path, default=None, metavar="START.toml",
                   help="start camera (its other sections are kept), or 'default'; default: a centred pinhole "
                        "from the first frame's blind solve")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="CAMERA.toml", help="calibrated camera file")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="write report.txt, calibration.json and residuals.png into DIR")
    p.add_argument("--tangential", action="store_true", help="fit the tangential p1, p2 too")
    p.add_argument("--k3", action="store_true", help="fit k3 too")
    p.add_argument("--fix", nargs="+", default=[], metavar="NAME",
                   help="hold these at the start value: focal_length_px, principal_point, x0_px, y0_px, tilt, "
                        "tilt_x_deg, tilt_y_deg, k1, k2")
    p.add_argument("--k-sigma", type=float, default=4.0, help="outlier rejection level, robust sigmas (default 4)")
    p.add_argument("--epoch", type=float, default=None, metavar="YEAR",
                   help="observation epoch for the catalog (Julian year), default the shipped catalog's")
    p.add_argument("--max-centroids", type=int, default=100, metavar="N",
                   help="brightest detections passed to the solver per frame (default 100)")
    p.add_argument("--skip-unsolved", action="store_true", help="leave out frames that do not solve (else an error)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--json", action="store_true", help="print the calibration as JSON instead of the report")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from startrack.calibrate import calibrate
    from startrack.errors import UsageError

    if not (math.isfinite(args.k_sigma) and args.k_sigma > 0):
        raise UsageError(f"--k-sigma must be a finite number > 0, got {args.k_sigma}")
    if args.max_centroids < 3:
        raise UsageError(f"--max-centroids must be >= 3, got {args.max_centroids}")
    outputs = [args.output]
    if args.report is not None:
        if args.report.exists() and not args.report.is_dir():
            raise UsageError(f"--report {args.report}: exists and is not a folder")
        outputs += [args.report / n for n in ("report.txt", "calibration.json", "residuals.png")]
    if not args.overwrite:
        for out in outputs:
            if out.exists():
                raise UsageError(f"{out} already exists; not overwritten (--overwrite replaces it)")
    for f in args.frames:
        if not f.is_file():
            raise UsageError(f"frame not found: {f}")
    cal = calibrate([str(f) for f in args.frames], None if args.camera is None else str(args.camera),
                    tangential=args.tangential, k3=args.k3, fix=tuple(args.fix), epoch_jyear=args.epoch,
                    k_sigma=args.k_sigma, max_centroids=args.max_centroids, skip_unsolved=args.skip_unsolved)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    cal.save(args.output, overwrite=True)
    if args.report is not None:
        args.report.mkdir(parents=True, exist_ok=True)
        (args.report / "report.txt").write_text(cal.report_text(), encoding="utf-8")
        (args.report / "calibration.json").write_text(json.dumps(cal.to_dict(), indent=1), encoding="utf-8")
        cal.save_figure(args.report / "residuals.png")
    if args.json:
        print(json.dumps(cal.to_dict(), indent=1))
    else:
        print(cal.report_text(), end="")
        print(f"wrote {args.output}" + (f" and {args.report}/" if args.report is not None else ""))
    return 0
