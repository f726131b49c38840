"""``startrack detect IMAGE``: find the stars in an image file and print them (a table, or ``--json``).

Reads FITS, TIFF, PNG, JPEG or BMP (colour is turned to grey, see :mod:`startrack.io.images`), runs
:func:`startrack.detection.detect` (the detection options of ``startrack solve`` too, with the same defaults, so both
find the same stars: :mod:`startrack.cli.detect_options`) and prints one line per star, brightest first: position (pixels, ``x`` =
column, ``y`` = row, top-left pixel centre at (0.5, 0.5)), flux (DN), 1-sigma position uncertainty (px), SNR and
flags; ``--json``: the document of ``docs/json-schema.md``. ``--overlay OUT.png`` writes the image (contrast-stretched) with a circle around every star found and a
cross on every rejected candidate; an existing file is only replaced with ``--overwrite`` (or ``--force``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from startrack import _core
from startrack.cli.detect_options import add_detect_options, detect_options_from
from startrack.cli.sensor_options import add_sensor_options, camera_from, gain_from
from startrack.detection import detect
from startrack.errors import UsageError
from startrack.io.images import load_image
from startrack.schema import dumps, envelope
from startrack.io.overlay import GREEN, RED, Marks, write_overlay_png

_FLAG_NAMES = (
    (_core.FLAG_SATURATED, "saturated"),
    (_core.FLAG_ELONGATED, "elongated"),
    (_core.FLAG_EDGE, "edge"),
    (_core.FLAG_BAD_PIXELS, "bad_pixels"),
    (_core.FLAG_FALLBACK, "fallback"),
    (_core.FLAG_REPAIRED, "repaired"),
    (_core.FLAG_UNRELIABLE, "unreliable"),
)


def flag_names(flags: int) -> list[str]:
    """Names of the ``FLAG_*`` bits set in ``flags``."""
    return [name for bit, name in _FLAG_NAMES if flags & bit]


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("detect", help="find and centroid the stars in an image file")
    p.add_argument("image", type=Path, help="FITS, TIFF, PNG, JPEG or BMP file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--overlay", type=Path, metavar="OUT.png", help="write a PNG marking found and rejected candidates")
    p.add_argument("--overwrite", "--force", dest="force", action="store_true", help="replace an existing --overlay file")
    add_detect_options(p)
    add_sensor_options(p)
    p.set_defaults(run=run)


def write_overlay(path: Path, pixels: np.ndarray, det: _core.Detections, name: str = "") -> None:
    """Writes ``pixels`` as a PNG (:func:`startrack.io.overlay.write_overlay_png`) with green circles on the stars,
    red crosses on rejected candidates, a legend with their counts and a title."""
    marks = Marks()
    psf = np.nan_to_num(det.psf_sigma_px, nan=1.0)
    marks.add_circles(det.xy_px, np.maximum(6.0, 3.0 * psf), GREEN)
    marks.crosses.extend((float(x), float(y), RED) for x, y in zip(det.rejected_x_px, det.rejected_y_px))
    marks.title = [f"{name}  {pixels.shape[1]} x {pixels.shape[0]} px, status {det.status}",
                   f"{len(det)} stars, threshold {det.threshold_dn:.1f} DN ({det.k_sigma_used:g} sigma)"]
    marks.legend = [("circle", GREEN, f"star found ({len(det)})"),
                    ("cross", RED, f"candidate rejected ({len(det.rejected_x_px)})")]
    write_overlay_png(path, pixels, marks)


def run(args: argparse.Namespace) -> int:
    if args.overlay is not None and args.overlay.exists() and not args.force:
        raise UsageError(f"{args.overlay} exists; not overwritten (--overwrite replaces it)")
    options = detect_options_from(args)
    gain = gain_from(args, camera_from(args.camera))
    img = load_image(args.image)
    t0 = time.perf_counter()
    det = detect(img.pixels, options, gain_e_per_dn=gain, saturation_dn=img.saturation_dn)
    detect_time_s = time.perf_counter() - t0
    rows, cols = img.pixels.shape
    if args.json:
        out = {
            **envelope("detect"),
            "input": str(args.image),
            "width_px": cols,
            "height_px": rows,
            "channels": img.channels,
            "detection": options.to_dict(),
            "gain_e_per_dn": gain,
            "status": det.status,
            "background_dn": det.background_dn,
            "sigma_dn": det.sigma_dn,
            "threshold_dn": det.threshold_dn,
            "detect_time_s": detect_time_s,
            "stars": [
                {
                    "x_px": float(x),
                    "y_px": float(y),
                    "flux_dn": float(f),
                    "sigma_px": float(s),
                    "snr": float(n),
                    "flags": flag_names(int(fl)),
                }
                for x, y, f, s, n, fl in zip(det.x_px, det.y_px, det.flux_dn, det.sigma_px, det.snr, det.flags)
            ],
            "rejected": [
                {"x_px": float(x), "y_px": float(y), "reason": r}
                for x, y, r in zip(det.rejected_x_px, det.rejected_y_px, det.rejected_reason)
            ],
            "rejected_counts": det.rejected_counts,
        }
        print(dumps(out, indent=2))
    else:
        print(f"{args.image}: {cols} x {rows} px, status {det.status}, {len(det)} stars "
              f"(background {det.background_dn:.2f} DN, sigma {det.sigma_dn:.2f} DN, threshold {det.threshold_dn:.2f} DN, "
              f"{detect_time_s * 1e3:.1f} ms)")
        if len(det):
            print(f"{'#':>4} {'x_px':>10} {'y_px':>10} {'flux_dn':>12} {'sigma_px':>9} {'snr':>8}  flags")
            for k, (x, y, f, s, n, fl) in enumerate(zip(det.x_px, det.y_px, det.flux_dn, det.sigma_px, det.snr, det.flags)):
                print(f"{k:>4} {x:>10.3f} {y:>10.3f} {f:>12.1f} {s:>9.4f} {n:>8.1f}  {','.join(flag_names(int(fl)))}")
        counts = {k: v for k, v in det.rejected_counts.items() if v}
        if counts:
            print("rejected: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if args.overlay is not None:
        write_overlay(args.overlay, img.pixels, det, args.image.name)
    return 0
