"""``startrack design``: the design budget of a star-tracker camera and sensor (paper Sections III and V).

Values come, lowest priority first, from the :class:`startrack.design.SensorDesign` defaults (the paper's example
tracker) or, with ``--camera FILE`` (``--camera default``: the shipped default camera), from a camera TOML file
(``docs/camera.md``: ``[sensor]``, ``[optics]``, ``[detector]``, ``[exposure]``, ``[design]``; the same parser as
``startrack simulate``), then the options given. The catalog star count and sky coverage come from the onboard
catalog (``--catalog FILE.stcat``, default the shipped one; ``--no-catalog`` for the Poisson estimate from eq. (7)).
``--json`` prints the budget as JSON instead of a table.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from startrack.errors import UsageError

#: (option, field, type, unit/help)
_FIELDS: tuple[tuple[str, str, type, str], ...] = (
    ("--fov-deg", "fov_deg", float, "FOV across the columns, deg"),
    ("--focal-length-mm", "focal_length_mm", float, "focal length, mm (instead of --fov-deg)"),
    ("--pixels", "pixels_x", int, "pixels across (columns)"),
    ("--pixels-y", "pixels_y", int, "rows (default: square)"),
    ("--pixel-pitch-um", "pixel_pitch_um", float, "pixel pitch, um"),
    ("--aperture-mm", "aperture_diameter_mm", float, "aperture diameter, mm"),
    ("--exposure-s", "exposure_s", float, "exposure time, s"),
    ("--passband-lo-nm", "passband_lo_nm", float, "passband lower edge, nm"),
    ("--passband-hi-nm", "passband_hi_nm", float, "passband upper edge, nm"),
    ("--transmission", "transmission", float, "optics transmission, 0-1"),
    ("--qe", "qe_table", str, "QE table: built-in name or CSV path"),
    ("--read-noise-e", "read_noise_e", float, "read noise, e- rms"),
    ("--dark-current-e-per-s", "dark_current_e_per_s", float, "dark current, e-/px/s"),
    ("--dsnu-e-per-s", "dsnu_e_per_s", float, "dark-current non-uniformity, e-/px/s rms"),
    ("--psf-sigma-px", "psf_sigma_px", float, "Gaussian PSF sigma, px"),
    ("--full-well-e", "full_well_e", float, "full well, e-"),
    ("--gain-e-per-dn", "gain_e_per_dn", float, "gain, e-/DN"),
    ("--adc-bits", "adc_bits", int, "ADC bits"),
    ("--sky-e-per-px-per-s", "sky_e_per_px_per_s", float, "sky background, e-/px/s"),
    ("--k-sigma", "k_sigma", float, "threshold, background sigmas"),
    ("--star-temperature-k", "star_temperature_k", float, "reference star temperature, K"),
    ("--flux-standard", "flux_standard", str, "V=0 standard: bessell1998 or liebe2002"),
)


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("design", help="print the design budget of a camera and sensor",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--camera", type=Path,
                   help="camera TOML file (docs/camera.md), or 'default' for the shipped default camera")
    for opt, field, typ, help_ in _FIELDS:
        p.add_argument(opt, dest=field, type=typ, default=None, help=help_)
    p.add_argument("--centroid-noise-px", type=float, default=None,
                   help="use this centroid noise (px) in the NEA instead of the predicted one")
    p.add_argument("--n-stars", type=float, default=None, help="use this mean star count in the NEA")
    p.add_argument("--catalog", type=Path, default=None, metavar="FILE.stcat",
                   help="onboard catalog for the star counts (default: the shipped catalog)")
    p.add_argument("--no-catalog", action="store_true",
                   help="no catalog: sky coverage from eq. (7) and Poisson statistics")
    p.add_argument("--n-pointings", type=int, default=20000, help="sky grid pointings for the catalog statistics")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=run)


def _sensor(args: argparse.Namespace) -> tuple[Any, Any]:
    """The SensorDesign and, with a camera file, its camera model."""
    from startrack.design import SensorDesign
    from startrack.sensor import default_sensor, load_sensor

    overrides = {field: getattr(args, field) for _, field, _, _ in _FIELDS if getattr(args, field) is not None}
    if "focal_length_mm" in overrides and "fov_deg" not in overrides:
        overrides["fov_deg"] = None
    if "fov_deg" in overrides and "focal_length_mm" not in overrides:
        overrides["focal_length_mm"] = None
    if args.camera is None:
        return SensorDesign(**overrides), None
    if str(args.camera) == "default":
        from startrack.camera import default_camera

        sensor, desc = default_sensor(), default_camera()
    else:
        from startrack.camera import load_camera

        desc = load_camera(args.camera)
        sensor = load_sensor(args.camera)
    design = SensorDesign.from_sensor(sensor, **overrides)
    geometry = {"fov_deg", "focal_length_mm", "pixels_x", "pixels_y", "pixel_pitch_um"}
    return design, (None if geometry & set(overrides) else desc.camera)


def _table(b: Any) -> str:
    s = b.sensor
    rows: list[tuple[str, str, str]] = [
        ("FOV", f"{math.degrees(s.fov_x_rad):.3f} x {math.degrees(s.fov_y_rad):.3f}", "deg"),
        ("pixels", f"{s.pixels_x} x {s.rows}", "px"),
        ("aperture / exposure", f"{s.aperture_diameter_mm:g} / {s.exposure_s:g}", "mm / s"),
        ("QE table / flux standard", f"{s.qe_table} / {s.flux_standard}", ""),
        ("M_V=0 star rate", f"{b.mag0_rate_e_per_s_per_mm2:,.0f}", "e-/s/mm^2"),
        ("M_V=0 star signal", f"{b.mag0_signal_e:,.0f}", "e-/exposure"),
        ("background mean", f"{b.background_mean_e:.2f}", "e-/px"),
        ("background noise", f"{b.background_sigma_e:.2f}", "e- rms"),
        (f"threshold (mean + {s.k_sigma:g} sigma)", f"{b.threshold_e:.1f} ({b.threshold_dn:.1f})",
         "e- (DN) above bias"),
        ("brightest-pixel fraction min / max", f"{b.peak_fraction_min:.4f} / {b.peak_fraction_max:.4f}", ""),
        ("signal at the limit", f"{b.min_signal_e:,.0f}", "e-"),
        ("limiting magnitude", f"{b.limiting_magnitude:.2f}", "M_V"),
        ("saturation magnitude", f"{b.saturation_magnitude:.2f}", "M_V"),
        ("false crossings", f"{b.false_crossings_per_frame:.3g}", "px/frame"),
        ("mean stars in FOV, eq. (8)", f"{b.mean_stars_eq8:.1f}", "stars"),
        ("mean stars in FOV, eq. (7) x FOV", f"{b.mean_stars_eq7_fov:.1f}", "stars"),
        ("mean stars in FOV, catalog",
         "-" if b.mean_stars_catalog is None else f"{b.mean_stars_catalog:.1f}", "stars"),
        ("sky with >= 3 / >= 4 stars", f"{100 * b.sky_fraction_ge3:.2f} / {100 * b.sky_fraction_ge4:.2f}",
         f"% ({b.coverage_source})"),
        ("centroid noise at the limit", f"{b.centroid_noise_limit_px:.4f}", "px (Cramer-Rao)"),
        ("centroid noise, detected stars", f"{b.centroid_noise_mean_px:.4f}", "px rms (Cramer-Rao)"),
        ("centroid noise used / stars used", f"{b.centroid_noise_used_px:.4f} / {b.n_stars_used:.1f}",
         f"px / stars ({b.n_stars_source})"),
        ("NEA cross-boresight, eq. (12)", f"{b.nea_cross_boresight_arcsec:.3f}", "arcsec (1 sigma, per axis)"),
        ("NEA roll, eq. (16)", f"{b.nea_roll_arcsec:.3f}", "arcsec (1 sigma)"),
        ("NEA roll, least squares", f"{b.nea_roll_lsq_arcsec:.3f}", "arcsec (1 sigma)"),
    ]
    if b.catalog_mag_limit_v is not None and b.limiting_magnitude > b.catalog_mag_limit_v:
        rows.append(("note", f"limit M_V {b.limiting_magnitude:.2f} > catalog V <= {b.catalog_mag_limit_v:g}",
                     "catalog counts miss the fainter detectable stars"))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {v:>{w1}}  {u}".rstrip() for a, v, u in rows)


def run(args: argparse.Namespace) -> int:
    from startrack.catalog import load_catalog
    from startrack.design import design_budget

    sensor, camera = _sensor(args)
    if args.no_catalog and args.catalog is not None:
        raise UsageError("--catalog and --no-catalog exclude each other")
    from startrack.design.star_counts import MAX_POINTINGS

    if not 1 <= args.n_pointings <= MAX_POINTINGS:
        raise UsageError(f"--n-pointings must be an integer in 1..={MAX_POINTINGS}, got {args.n_pointings}")
    catalog = None if args.no_catalog else load_catalog(args.catalog)
    budget = design_budget(sensor, catalog=catalog, camera=camera, centroid_noise_px=args.centroid_noise_px,
                           n_stars=args.n_stars, n_pointings=args.n_pointings)
    if args.json:
        print(json.dumps(budget.to_dict(), indent=2))
    else:
        print(_table(budget))
    return 0
