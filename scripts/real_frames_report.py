"""Per-frame accuracy of ``solve_image`` on ``shared/data/sky-images`` against its ``reference.tsv``.

Prints, per frame: status, boresight error (arcsec), FOV-width and FOV-height errors (%) and the same differences
in units of the solver's own 1-sigma FOV uncertainty (``fov_x_sigma_deg``), the fitted radial distortion ``k1``
(FOV mode), the number of matches, and pass/fail against the acceptance bounds of issue 5 (30 arcsec, 0.1 % of the
FOV width). Usage::

    .venv/bin/python scripts/real_frames_report.py [--dir /work/shared/data/sky-images] [--markdown]
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from startrack.solve import solve_image

ARCSEC = math.pi / 180.0 / 3600.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default=os.environ.get(
        "STARTRACK_SKY_IMAGES", str(Path(__file__).resolve().parents[2] / "shared/data/sky-images")))
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    sky = Path(args.dir)
    with (sky / "reference.tsv").open() as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    if args.markdown:
        print("| file | status | boresight err \" | FOV-x err % | FOV-y err % | FOV-x err / sigma | FOV-y err / sigma "
              "| k1 | matches | pass |")
        print("|---|---|---|---|---|---|---|---|---|---|")
    n_pass = 0
    for r in rows:
        sol = solve_image(sky / r["file"], timeout_s=10.0)
        res = sol.result
        if not res.solved:
            line = (r["file"], res.status, "-", "-", "-", "-", "-", "-", "0", "FAIL")
        else:
            ra, dec = math.radians(float(r["ra_deg"])), math.radians(float(r["dec_deg"]))
            v_ref = np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
            v = Rotation.from_quat(res.quaternion_xyzw).inv().apply([0.0, 0.0, 1.0])
            err = math.atan2(np.linalg.norm(np.cross(v, v_ref)), float(np.dot(v, v_ref))) / ARCSEC
            fx = 100 * (res.fov_x_deg / float(r["fov_width_deg"]) - 1)
            fy = 100 * (res.fov_y_deg / float(r["fov_height_deg"]) - 1)
            zx = (res.fov_x_deg - float(r["fov_width_deg"])) / res.fov_x_sigma_deg
            zy = (res.fov_y_deg - float(r["fov_height_deg"])) / res.fov_y_sigma_deg
            k1 = res.distortion_k1
            ok = err < 30 and abs(fx) < 0.1
            n_pass += ok
            line = (r["file"], res.status, f"{err:.1f}", f"{fx:+.3f}", f"{fy:+.3f}", f"{zx:+.1f}", f"{zy:+.1f}",
                    "-" if k1 is None else f"{k1:+.4f}", str(res.n_matches), "pass" if ok else "FAIL")
        if args.markdown:
            print("| " + " | ".join(line) + " |")
        else:
            print("{:<52} {:<9} {:>7} {:>8} {:>8} {:>6} {:>6} {:>8} {:>4} {}".format(*line))
    print(f"{n_pass} of {len(rows)} pass")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
