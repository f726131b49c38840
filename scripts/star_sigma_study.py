"""Per-star honesty of detection's centroid sigmas on the hostile simulated frames of the trust campaign (issue 10).

For each frame of ``campaign_trust.make_image_trial(seed)`` (seeds ``--first-seed`` ..), detect with and without the
sensor's gain (``detect_stars`` defaults otherwise), keep the detections within 1.5 px of a rendered star that have no
other star within 6 px and no false source, planet, hot pixel or cosmic hit within 4 px, and report per SNR bin the
RMS of ``(x - x_true) / sigma_x`` and ``(y - y_true) / sigma_y`` (1 for honest sigmas), the median reported PSF width
and sigma, and the frame PSF width the detector fitted. Rerun (docs/trust.md, section 4)::

    nice .venv/bin/python scripts/star_sigma_study.py --frames 30
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import campaign_trust as ct  # noqa: E402  (same folder)

SNR_BINS = ((0, 10), (10, 20), (20, 40), (40, 80), (80, 200), (200, np.inf))


def rows_for(seed: int) -> list[tuple[bool, float, float, float, float, float]]:
    """(gain given, SNR, x error / sigma_x, y error / sigma_y, PSF width px, sigma px) of the clean detections."""
    import startrack

    t = ct.make_image_trial(seed)
    tr = t["truth"]
    stars = tr["star_xy"]
    others = np.vstack([tr["false_xy"], tr["planet_xy"], tr["hot_xy"], tr["hit_xy"]])
    out = []
    for gain in (t["gain"], None):
        d = startrack.detect_stars(t["image"], gain_e_per_dn=gain, max_stars=100)
        for k in range(len(d)):
            p = np.array([d.x_px[k], d.y_px[k]])
            dist = np.hypot(*(stars - p).T)
            order = np.argsort(dist)
            if dist[order[0]] > 1.5 or (len(order) > 1 and dist[order[1]] < 6.0):
                continue
            if len(others) and np.min(np.hypot(*(others - p).T)) < 4.0:
                continue
            e = p - stars[order[0]]
            out.append((gain is not None, float(d.snr[k]), e[0] / d.sigma_x_px[k], e[1] / d.sigma_y_px[k],
                        float(d.psf_sigma_px[k]), float(d.sigma_px[k])))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=5000)
    args = ap.parse_args(argv)
    r = np.array([row for s in range(args.first_seed, args.first_seed + args.frames) for row in rows_for(s)])
    for gain in (True, False):
        m = r[:, 0] == gain
        print(("with the gain" if gain else "without the gain") + f": {int(m.sum())} stars")
        for lo, hi in SNR_BINS:
            b = m & (r[:, 1] >= lo) & (r[:, 1] < hi)
            if b.sum() < 5:
                continue
            rx, ry = np.sqrt(np.mean(r[b, 2] ** 2)), np.sqrt(np.mean(r[b, 3] ** 2))
            print(f"  SNR {lo:>4}-{hi:<4} n {int(b.sum()):5d}  error/sigma RMS x {rx:.2f} y {ry:.2f}  "
                  f"PSF width median {np.median(r[b, 4]):.2f} px  sigma median {np.median(r[b, 5]):.3f} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
