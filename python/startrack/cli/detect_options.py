"""The detection options shared by ``startrack detect`` and ``startrack solve`` (one detector, the same stars).

Defaults are :class:`startrack.detection.DetectOptions`'s, those of the core's image solver, so ``startrack detect
FRAME`` lists the stars ``startrack solve FRAME`` starts from (``tests/test_cli.py`` checks it).
"""

from __future__ import annotations

import argparse

from startrack.detection import CENTROIDS, DetectOptions
from startrack.errors import InvalidParameterError, UsageError


def add_detect_options(p: argparse.ArgumentParser, max_stars_flags: tuple[str, ...] = ("--max-stars",)) -> None:
    """Adds ``--max-stars`` (or the given flags), ``--k-sigma``, ``--centroid``, ``--local-background``,
    ``--psf-sigma-px``."""
    d = DetectOptions()
    p.add_argument(*max_stars_flags, dest="max_stars", type=int, default=d.max_stars, metavar="N",
                   help=f"brightest stars kept (default {d.max_stars})")
    p.add_argument("--k-sigma", type=float, default=d.k_sigma, metavar="K",
                   help=f"detection threshold in noise sigmas (default {d.k_sigma:g})")
    p.add_argument("--centroid", choices=CENTROIDS, default=d.centroid,
                   help=f"centroid estimator (default {d.centroid})")
    p.add_argument("--local-background", type=int, default=d.local_background_cell_px, metavar="CELL_PX",
                   help="cell size of a local background and noise map, pixels (default 0 = one global "
                        "background, as solve's first detection)")
    p.add_argument("--psf-sigma-px", type=float, default=d.psf_sigma_px, metavar="S",
                   help="known PSF Gaussian sigma, pixels")


#: Command-line flags of the :class:`DetectOptions` fields, for error messages.
_FLAGS = {"max_stars": "--max-stars", "k_sigma": "--k-sigma", "centroid": "--centroid",
          "local_background_cell_px": "--local-background", "psf_sigma_px": "--psf-sigma-px"}


def detect_options_from(args: argparse.Namespace) -> DetectOptions:
    """The :class:`DetectOptions` of parsed arguments; a bad value is a UsageError naming its flag."""
    try:
        return DetectOptions(max_stars=args.max_stars, k_sigma=args.k_sigma, centroid=args.centroid,
                             local_background_cell_px=args.local_background, psf_sigma_px=args.psf_sigma_px)
    except InvalidParameterError as e:
        msg = str(e)
        for field, flag in _FLAGS.items():
            msg = msg.replace(f"invalid {field} =", f"invalid {flag} =")
        raise UsageError(msg) from None
