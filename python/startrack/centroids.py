"""Centroid lists from CSV files (``startrack solve --centroids FILE.csv``): the reader and its result type.
Reads one text file; no solving, no images.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from startrack.errors import UsageError


@dataclass(frozen=True)
class CentroidList:
    """Centroids read from a CSV file, brightest first.

    Attributes
    ----------
    xy_px : ndarray, shape (N, 2)
        ``(x, y)`` pixels.
    flux : ndarray (N,) or None
        Brightness, any unit (the file's ``flux_dn`` or ``flux`` column).
    sigma_px : ndarray (N,) or None
        1-sigma centroid errors, pixels (``sigma_px`` column).
    """

    xy_px: npt.NDArray[np.float64]
    flux: npt.NDArray[np.float64] | None
    sigma_px: npt.NDArray[np.float64] | None


def read_centroids_csv(path: str | os.PathLike[str]) -> CentroidList:
    """Reads a CSV with a header naming ``x_px`` and ``y_px`` (and optionally ``flux_dn``/``flux``, ``sigma_px``).

    Rows are sorted brightest first when a flux column is present; otherwise the file's order is kept. Lines
    starting with ``#`` are comments. Raises :class:`~startrack.errors.UsageError` for a missing column or a
    value that is not a number.
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(line for line in fh if not line.lstrip().startswith("#")) if r]
    except UnicodeDecodeError as e:
        raise UsageError(f"{p}: not a UTF-8 text (CSV) file: {e}") from None
    except csv.Error as e:
        raise UsageError(f"{p}: not a readable CSV file: {e}") from None
    if not rows:
        raise UsageError(f"{p}: empty centroid file")
    header = [h.strip() for h in rows[0]]
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise UsageError(f"{p}: column {repeated[0]!r} appears more than once in the header ({', '.join(header)})")
    for need in ("x_px", "y_px"):
        if need not in header:
            raise UsageError(f"{p}: missing column {need!r} (header: {', '.join(header)})")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for k, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise UsageError(f"{p}: line {k} has {len(r)} fields, the header has {len(header)}")
        for h, v in zip(header, r, strict=True):
            try:
                cols[h].append(float(v))
            except ValueError:
                raise UsageError(f"{p}: line {k}, column {h!r}: {v!r} is not a number") from None
    xy = np.column_stack([cols["x_px"], cols["y_px"]]).astype(np.float64).reshape(-1, 2)
    flux_key = "flux_dn" if "flux_dn" in cols else ("flux" if "flux" in cols else None)
    flux = np.asarray(cols[flux_key], dtype=np.float64) if flux_key else None
    sigma = np.asarray(cols["sigma_px"], dtype=np.float64) if "sigma_px" in cols else None
    if flux is not None:
        order = np.argsort(-flux, kind="stable")
        xy = xy[order]
        flux = flux[order]
        sigma = sigma[order] if sigma is not None else None
    return CentroidList(xy, flux, sigma)

