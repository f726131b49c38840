"""Quantum-efficiency curves of focal-plane arrays, as validated tables.

Algorithm
---------
A table is a CSV file: ``#`` comment lines (which must name the curve's source), a header
``wavelength_nm,qe``, then rows of wavelength (nm, strictly increasing) and absolute QE (fraction in [0, 1]).
:func:`load_qe` reads a built-in table by name (``python/startrack/data/qe/<name>.csv``) or any file by path and
returns a :class:`QECurve`, linearly interpolated and 0 outside the table.

Built-in tables (sources in their headers and in ``docs/radiometry.md``):

- ``kaf0401e``: typical front-illuminated full-frame CCD (Kodak KAF-0400/0401E, the paper's Fig. 9 device).
- ``bsi_cmos``: typical back-illuminated scientific CMOS.

Caveats
-------
The built-in curves are approximate readings of published typical curves (about +/-0.05 absolute). Every
malformed table raises :class:`startrack.errors.InvalidParameterError` naming the file, the row (1-based line
number in the file) and the allowed range.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from startrack.errors import InvalidParameterError

#: Name of the default QE table (the paper's device).
DEFAULT_QE_TABLE = "kaf0401e"


@dataclass(frozen=True, eq=False)
class QECurve:
    """A quantum-efficiency curve.

    Attributes
    ----------
    name : str
        Table name (file stem).
    wavelength_nm : numpy.ndarray
        Wavelengths, nm, strictly increasing, shape ``(n,)``.
    qe : numpy.ndarray
        Absolute QE (electrons per incident photon), in [0, 1], shape ``(n,)``.
    source : str
        The table's header comments (where the numbers come from).
    """

    name: str
    wavelength_nm: np.ndarray
    qe: np.ndarray
    source: str

    def __call__(self, wavelength_nm: npt.ArrayLike) -> np.ndarray:
        """QE at ``wavelength_nm`` (nm, any shape), linear interpolation, 0 outside the table."""
        return np.interp(np.asarray(wavelength_nm, dtype=np.float64), self.wavelength_nm, self.qe,
                         left=0.0, right=0.0)


def _qe_dir() -> Path:
    return Path(str(resources.files("startrack").joinpath("data", "qe")))


def available_qe_tables() -> list[str]:
    """Names of the built-in QE tables (sorted)."""
    return sorted(p.stem for p in _qe_dir().glob("*.csv"))


def _bad(path: str, line: int, what: str) -> InvalidParameterError:
    return InvalidParameterError(f"QE table {path}, row {line}: {what}")


def parse_qe_table(text: str, path: str = "<text>") -> QECurve:
    """Parse and validate the CSV text of a QE table (see the module doc for the format).

    Raises
    ------
    startrack.errors.InvalidParameterError
        Naming ``path``, the row (1-based line) and what is allowed: a QE outside [0, 1], wavelengths not
        strictly increasing or not > 0, a non-numeric field, a wrong header or fewer than 2 rows.
    """
    comments: list[str] = []
    header_seen = False
    wl: list[float] = []
    qe: list[float] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            comments.append(line.lstrip("#").strip())
            continue
        fields = [f.strip() for f in line.split(",")]
        if not header_seen:
            if [f.lower() for f in fields] != ["wavelength_nm", "qe"]:
                raise _bad(path, lineno, f"header {line!r}: must be 'wavelength_nm,qe'")
            header_seen = True
            continue
        if len(fields) != 2:
            raise _bad(path, lineno, f"{line!r}: must be two fields 'wavelength_nm,qe'")
        try:
            w, q = float(fields[0]), float(fields[1])
        except ValueError:
            raise _bad(path, lineno, f"{line!r}: fields must be numbers") from None
        if not (np.isfinite(w) and w > 0):
            raise _bad(path, lineno, f"wavelength_nm = {w:g}: must be finite and > 0")
        if wl and w <= wl[-1]:
            raise _bad(path, lineno, f"wavelength_nm = {w:g}: must be > the previous row's {wl[-1]:g} "
                                     "(strictly increasing)")
        if not (np.isfinite(q) and 0.0 <= q <= 1.0):
            raise _bad(path, lineno, f"qe = {q:g}: must be in [0, 1]")
        wl.append(w)
        qe.append(q)
    if not header_seen:
        raise _bad(path, 1, "no header: must be 'wavelength_nm,qe'")
    if len(wl) < 2:
        raise InvalidParameterError(f"QE table {path}: {len(wl)} data rows: must be at least 2")
    name = Path(path).stem
    return QECurve(name=name, wavelength_nm=np.array(wl), qe=np.array(qe), source="\n".join(comments))


def load_qe(name_or_path: str | os.PathLike[str] = DEFAULT_QE_TABLE) -> QECurve:
    """Load a QE table: a built-in name (:func:`available_qe_tables`) or a path to a CSV file.

    Raises
    ------
    startrack.errors.InvalidParameterError
        For an unknown name or a malformed table (file, row and allowed range named).
    """
    s = os.fspath(name_or_path)
    p = Path(s)
    if p.suffix.lower() != ".csv" and os.sep not in s and "/" not in s:
        p = _qe_dir() / f"{s}.csv"
        if not p.is_file():
            raise InvalidParameterError(
                f"invalid qe_table = {s!r}: must be one of {available_qe_tables()} or a path to a .csv file")
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise InvalidParameterError(f"QE table {p}: cannot be read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise InvalidParameterError(f"QE table {p}: not a UTF-8 text (CSV) file: {err}") from None
    curve = parse_qe_table(text, str(p))
    return curve
