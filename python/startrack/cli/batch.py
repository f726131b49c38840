"""Inputs and per-file outputs of a batch ``startrack solve`` (issue 13).

What it may touch: the file system only through the paths it is given or derives (never a file it did not name,
never an existing file without ``overwrite``). No solving here: :mod:`startrack.cli.solve_cmd` solves.

Inputs: each argument is a file, a directory (its image files, sorted, not recursive) or a glob pattern (``*``,
``?``, ``[``; sorted). Outputs: ``--wcs``, ``--corr`` and ``--overlay`` take a path for a single input, or no value
for an automatic name per input: ``STEM.wcs``, ``STEM.corr.csv``, ``STEM.overlay.png`` in ``--out-dir`` (default:
beside the input).
"""

from __future__ import annotations

import csv
import glob
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from startrack._core import Catalog, SolveResult
from startrack.catalog import ra_dec_deg
from startrack.errors import UsageError

#: Files a directory argument contributes (the formats ``startrack solve`` reads).
IMAGE_SUFFIXES = (".fits", ".fit", ".fts", ".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp")

#: The per-file outputs, with the suffix of their automatic names.
OUTPUT_SUFFIXES = {"wcs": ".wcs", "corr": ".corr.csv", "overlay": ".overlay.png"}

#: Columns of a ``--corr`` table (one row per identified star).
CORR_COLUMNS = ("x_px", "y_px", "hip", "ra_deg", "dec_deg", "mag_v", "residual_arcsec")

_GLOB_CHARS = set("*?[")


def real_path(p: Path) -> Path:
    """``p`` with its symbolic links resolved, for comparing paths; unlike ``Path.resolve`` (a RuntimeError on
    Python 3.11) a symlink loop stays as it is, and the caller reports it as a missing file."""
    return Path(os.path.realpath(p))


def expand_inputs(args: list[Path]) -> list[Path]:
    """Files, directories (their image files, sorted) and glob patterns (sorted matches) -> input files, in order,
    each once. A name that is none of these stays as given (the caller reports it missing); a directory or pattern
    that yields nothing is a UsageError naming it."""
    out: list[Path] = []
    seen: set[Path] = set()
    for a in args:
        if a.is_dir():
            found = sorted(f for f in a.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise UsageError(f"{a}: no image files ({', '.join(IMAGE_SUFFIXES)}) in this folder")
        elif not a.exists() and _GLOB_CHARS & set(os.fspath(a)):
            found = sorted(Path(p) for p in glob.glob(os.fspath(a)) if Path(p).is_file())
            if not found:
                raise UsageError(f"{a}: no file matches this pattern")
        else:
            found = [a]
        for f in found:
            key = real_path(f)
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out


@dataclass(frozen=True)
class OutputPlan:
    """Where each requested output of each input goes (``paths[kind][i]`` for input ``i``)."""

    paths: dict[str, list[Path]]
    overwrite: bool


def plan_outputs(inputs: list[Path], requested: dict[str, str | None], out_dir: Path | None,
                 overwrite: bool) -> OutputPlan:
    """The output paths of ``requested`` kinds (``{"wcs": "" | "PATH" | None, ...}``: ``""`` automatic, a path for
    one input, None not wanted). UsageError for a path given with several inputs, an ``out_dir`` that is a file,
    or two inputs that would write the same file."""
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out-dir {out_dir} is a file, not a folder")
    paths: dict[str, list[Path]] = {}
    for kind, value in requested.items():
        if value is None:
            continue
        if value:
            if len(inputs) != 1:
                raise UsageError(f"--{kind} {value}: a file name needs exactly one input; give --{kind} with no value "
                                 f"for one {OUTPUT_SUFFIXES[kind]} file per input (in --out-dir, or beside it)")
            paths[kind] = [Path(value)]
            continue
        paths[kind] = [(out_dir if out_dir is not None else p.parent) / (p.stem + OUTPUT_SUFFIXES[kind])
                       for p in inputs]
    written: dict[Path, Path] = {}
    for kind, ps in paths.items():
        for src, dst in zip(inputs, ps, strict=True):
            key = real_path(dst)
            if key in written:
                raise UsageError(f"{written[key]} and {src} would both write {dst}; use --out-dir or rename one")
            if key == real_path(src):
                raise UsageError(f"--{kind} would replace the input {src}")
            written[key] = src
    return OutputPlan(paths=paths, overwrite=overwrite)


def claim(path: Path, overwrite: bool) -> bool:
    """Whether ``path`` may be written: it does not exist, or ``overwrite``. Creates its folder."""
    if path.exists() and not overwrite:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    return True


def write_corr(path: Path, result: SolveResult, catalogs: list[Catalog], xy_px: np.ndarray | None = None) -> None:
    """The identified stars of a solved ``result`` as CSV (:data:`CORR_COLUMNS`): the centroid (``xy_px``, else the
    result's match pixels), the HIP number, the catalog star's ICRS direction at the catalog epoch and V magnitude
    (looked up by HIP in the first of ``catalogs`` that has it), and the residual."""
    hips = np.asarray(result.match_hip, dtype=np.int64)
    xy = np.asarray(result.match_xy_px if xy_px is None else xy_px, dtype=np.float64).reshape(-1, 2)
    res = np.asarray(result.match_residual_arcsec, dtype=np.float64)
    lookup: dict[int, tuple[float, float, float]] = {}
    for cat in reversed(catalogs):
        cat_ra, cat_dec = ra_dec_deg(cat.v_icrs)
        cat_mag = np.asarray(cat.mag_v)
        lookup.update({int(h): (float(a), float(d), float(m))
                       for h, a, d, m in zip(np.asarray(cat.hip), cat_ra, cat_dec, cat_mag, strict=True)})
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(CORR_COLUMNS)
        for h, (x, y), r in zip(hips, xy, res, strict=True):
            ra, dec, mag = lookup.get(int(h), (float("nan"),) * 3)
            w.writerow([f"{x:.4f}", f"{y:.4f}", int(h), f"{ra:.8f}", f"{dec:.8f}", f"{mag:.3f}", f"{r:.3f}"])
    os.replace(tmp, path)
