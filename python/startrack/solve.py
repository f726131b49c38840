"""Lost-in-space solving from Python: centroids or an image -> identified stars and attitude.

The work is done by the Rust core (``startrack._core.Solver``, algorithm in ``docs/identify.md``); this module
adds what runs on a desk: the pattern index cache, reading centroid lists, the image pipeline (read -> detect ->
solve), a FITS WCS header and an overlay plot.

Pattern index cache
-------------------
The index for the default FOV range (:data:`DEFAULT_FOV_RANGE_DEG`, 10-30 deg) is not shipped: it is built on
first use (about half a second) and cached in ``$STARTRACK_CACHE_DIR`` or else ``$XDG_CACHE_HOME/startrack`` or
else ``~/.cache/startrack``, under a name holding the catalog checksum, the FOV range and the format version, so a
different catalog or range gets its own file. An unreadable cached file is rebuilt. Nothing is ever fetched.
"""

from __future__ import annotations

import csv
import functools
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from startrack._core import Camera, Catalog, PatternIndex, Solver, SolveResult
from startrack.catalog import DEFAULT_CATALOG_PATH, load_catalog
from startrack.detection import DetectOptions
from startrack.errors import CatalogFileError, InvalidParameterError, UsageError

if TYPE_CHECKING:
    from astropy.io.fits import Header

#: FOV range (degrees, across the frame width) of the default pattern index.
DEFAULT_FOV_RANGE_DEG: tuple[float, float] = (10.0, 30.0)
#: The FOV ranges (degrees across the width) an image is searched over when its FOV is not known, in order: the
#: default range, then narrow fields (with the deeper catalog, :data:`DEEP_CATALOG_MAG_LIMIT_V`), then wide ones.
SEARCH_RANGES_DEG: tuple[tuple[float, float], ...] = (DEFAULT_FOV_RANGE_DEG, (4.0, 10.0), (30.0, 45.0))

#: Faintest V of the catalog used for ranges narrower than :data:`DEEP_CATALOG_BELOW_DEG` (a 6 deg field holds
#: 9-15 stars of V <= 7.5, about 60 of V <= 9). Compiled from the packaged Hipparcos on first use and cached.
DEEP_CATALOG_MAG_LIMIT_V = 9.0

#: Ranges whose largest FOV is at most this use the deeper catalog, degrees.
DEEP_CATALOG_BELOW_DEG = 10.0

#: Index file format version used in cache names (the core checks the real version on open).
INDEX_FORMAT_VERSION = 1
#: Brightest detections :func:`solve_image` passes to the solver (patterns use its 30 brightest, the rest refine).
DEFAULT_MAX_CENTROIDS = 100
#: Default wall-clock budget of one solve, seconds.
DEFAULT_TIMEOUT_S = 5.0


def cache_dir() -> Path:
    """The directory of cached pattern indexes (module docs); not created here."""
    env = os.environ.get("STARTRACK_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "startrack"


def _fmt(x: float) -> str:
    return f"{x:g}".replace(".", "p")


def load_index(
    catalog: Catalog | None = None,
    fov_min_deg: float = DEFAULT_FOV_RANGE_DEG[0],
    fov_max_deg: float = DEFAULT_FOV_RANGE_DEG[1],
    *,
    cache: bool = True,
) -> PatternIndex:
    """The pattern index of ``catalog`` (default: the shipped one) for an FOV range, from the cache or built.

    With ``cache=False`` the index is built and not written. A cached file that cannot be read (corrupt,
    truncated, another version) is rebuilt and replaced.
    """
    cat = load_catalog() if catalog is None else catalog
    name = f"patterns_{cat.payload_checksum:016x}_{_fmt(fov_min_deg)}-{_fmt(fov_max_deg)}deg_v{INDEX_FORMAT_VERSION}.stidx"
    path = cache_dir() / name
    if cache and path.is_file():
        try:
            return PatternIndex.open(path, cat)
        except CatalogFileError:
            pass
    index = PatternIndex.build(cat, fov_min_deg, fov_max_deg)
    if cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            index.save(tmp)
            os.replace(tmp, path)
        except OSError:
            pass  # a read-only cache only costs the rebuild next time
    return index


def catalog_at(mag_limit_v: float, epoch_jyear: float | None = None) -> Catalog:
    """The shipped catalog's stars to V <= ``mag_limit_v`` at ``epoch_jyear`` (default: the shipped catalog's
    epoch, J2027.0): the shipped catalog itself when both are its own, else compiled from the packaged Hipparcos
    with proper motion to the epoch (about a second), cached beside the pattern indexes (:func:`cache_dir`); an
    unreadable cached file is compiled again, and an unwritable cache compiles into memory."""
    from startrack.catalog.compile import _check_params

    shipped = _shipped_catalog()
    epoch = shipped.epoch_jyear if epoch_jyear is None else float(epoch_jyear)
    mag, epoch = _check_params(mag_limit_v, epoch)
    if mag == shipped.mag_limit_v and epoch == shipped.epoch_jyear:
        return shipped
    return _compiled_catalog(mag, epoch)


@functools.lru_cache(maxsize=1)
def _shipped_catalog() -> Catalog:
    return load_catalog(DEFAULT_CATALOG_PATH)


@functools.lru_cache(maxsize=8)
def _compiled_catalog(mag: float, epoch: float) -> Catalog:
    from startrack.catalog.compile import build_catalog, write_catalog

    path = cache_dir() / f"hip_v{_fmt(mag)}_j{_fmt(epoch)}.stcat"
    if path.is_file():
        try:
            return load_catalog(path)
        except CatalogFileError:
            pass
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_catalog(path, mag, epoch, overwrite=True)
        return load_catalog(path)
    except OSError:
        return Catalog.from_bytes(build_catalog(mag, epoch))


def deep_catalog(epoch_jyear: float | None = None) -> Catalog:
    """The V <= :data:`DEEP_CATALOG_MAG_LIMIT_V` catalog (:func:`catalog_at`) at ``epoch_jyear`` (default: the
    shipped catalog's epoch)."""
    return catalog_at(DEEP_CATALOG_MAG_LIMIT_V, epoch_jyear)


def range_catalog(fov_range_deg: tuple[float, float], epoch_jyear: float | None = None) -> Catalog:
    """The catalog a search over ``fov_range_deg`` uses: :func:`deep_catalog` for ranges ending at most at
    :data:`DEEP_CATALOG_BELOW_DEG`, else the shipped V <= 7.5 stars; at ``epoch_jyear`` (default the shipped
    epoch)."""
    if fov_range_deg[1] <= DEEP_CATALOG_BELOW_DEG:
        return deep_catalog(epoch_jyear)
    return catalog_at(_shipped_catalog().mag_limit_v, epoch_jyear)


@functools.lru_cache(maxsize=8)
def _default_solver(fov_min_deg: float, fov_max_deg: float, epoch_jyear: float | None = None) -> Solver:
    cat = range_catalog((fov_min_deg, fov_max_deg), epoch_jyear)
    return Solver(cat, load_index(cat, fov_min_deg, fov_max_deg))


def default_solver(fov_range_deg: tuple[float, float] = DEFAULT_FOV_RANGE_DEG,
                   epoch_jyear: float | None = None) -> Solver:
    """A solver for ``fov_range_deg`` over :func:`range_catalog` (the shipped catalog, the deeper
    :func:`deep_catalog` for ranges up to :data:`DEEP_CATALOG_BELOW_DEG`; at ``epoch_jyear``, default the shipped
    epoch) and the cached index (made once per process)."""
    return _default_solver(float(fov_range_deg[0]), float(fov_range_deg[1]),
                           None if epoch_jyear is None else float(epoch_jyear))


def solver_for_catalog(catalog: Catalog, fov_range_deg: tuple[float, float] = DEFAULT_FOV_RANGE_DEG) -> Solver:
    """A solver over a catalog of your own (``startrack catalog build``) with its cached index for the range."""
    return Solver(catalog, load_index(catalog, float(fov_range_deg[0]), float(fov_range_deg[1])))


def acquisition_search(camera: Camera, catalog: Catalog | None = None) -> tuple[Catalog, PatternIndex]:
    """The catalog and pattern index a lost-in-space acquisition with a known ``camera`` should use: the first of
    :data:`SEARCH_RANGES_DEG` holding the camera's FOV (the default range when none does), over ``catalog``, or by
    default the shipped catalog (the deeper :func:`deep_catalog` for ranges up to :data:`DEEP_CATALOG_BELOW_DEG`),
    as :func:`solve_image` searches a frame of that FOV."""
    lo, hi = _search_order(camera.fov_x_deg)[0]
    cat = catalog_for_fov(camera.fov_x_deg) if catalog is None else catalog
    return cat, load_index(cat, lo, hi)


def catalog_for_fov(fov_deg: float) -> Catalog:
    """The catalog :func:`solve_image` searches a frame ``fov_deg`` wide with: :func:`range_catalog` of the first
    search range holding it (the deeper :func:`deep_catalog` when it ends at most at :data:`DEEP_CATALOG_BELOW_DEG`,
    else the shipped one)."""
    return range_catalog(_search_order(fov_deg)[0])


def _search_order(fov_deg: float | None) -> list[tuple[float, float]]:
    """The :data:`SEARCH_RANGES_DEG` to try for an FOV (all, in order, when it is not known)."""
    if fov_deg is None:
        return list(SEARCH_RANGES_DEG)
    holding = [r for r in SEARCH_RANGES_DEG if r[0] <= fov_deg <= r[1]]
    return holding or [DEFAULT_FOV_RANGE_DEG]


def check_sky_hint(ra_deg: Any, dec_deg: Any, radius_deg: Any,
                   names: tuple[str, str, str] = ("ra_deg", "dec_deg", "radius_deg")) -> tuple[float, float, float]:
    """Validates a sky hint and returns it as floats; raises :class:`~startrack.errors.InvalidParameterError`
    naming the field (``names``: e.g. the command line's ``--ra-deg``) and its range."""
    out = []
    for name, v, lo, hi, lo_open in ((names[0], ra_deg, 0.0, 360.0, False), (names[1], dec_deg, -90.0, 90.0, False),
                                     (names[2], radius_deg, 0.0, 180.0, True)):
        try:
            f = float(v)
        except (TypeError, ValueError):
            f = math.nan
        if isinstance(v, bool) or not (math.isfinite(f) and (lo < f if lo_open else lo <= f) and f <= hi):
            rng = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
            raise InvalidParameterError(f"invalid {name} = {v!r}: must be a number in {rng} deg")
        out.append(f)
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class SkyHint:
    """Where the boresight (the image centre) is known to be: within ``radius_deg`` of (``ra_deg``, ``dec_deg``),
    ICRS, degrees. :func:`solve_image` then searches only the catalog stars a frame so pointed can hold, and a
    solution farther than ``radius_deg`` from the hint is not reported as solved (``ImageSolution.status``
    ``"outside_hint"``). Validated on construction (``ra_deg`` in [0, 360], ``dec_deg`` in [-90, 90],
    ``radius_deg`` in (0, 180])."""

    ra_deg: float
    dec_deg: float
    radius_deg: float

    def __post_init__(self) -> None:
        ra, dec, r = check_sky_hint(self.ra_deg, self.dec_deg, self.radius_deg)
        object.__setattr__(self, "ra_deg", ra)
        object.__setattr__(self, "dec_deg", dec)
        object.__setattr__(self, "radius_deg", r)

    def separation_deg(self, ra_deg: float, dec_deg: float) -> float:
        """The angle from the hint's centre to (``ra_deg``, ``dec_deg``), degrees."""
        from startrack.catalog import angle_between_deg, v_icrs_from_ra_dec_deg

        return float(angle_between_deg(v_icrs_from_ra_dec_deg(self.ra_deg, self.dec_deg),
                                       v_icrs_from_ra_dec_deg(ra_deg, dec_deg)))

    def to_dict(self) -> dict[str, float]:
        return {"ra_deg": self.ra_deg, "dec_deg": self.dec_deg, "radius_deg": self.radius_deg}


def fov_from_scale(scale_arcsec_per_px: tuple[float, float], width_px: int) -> tuple[float, float]:
    """Pixel-scale bounds (arcsec per pixel at the centre, low and high, as ``solve-field --scale-low/-high``) ->
    the FOV estimate and its largest error, degrees across ``width_px``, for a pinhole
    (``fov = 2 atan(W tan(s) / 2)``)."""
    lo, hi = (float(v) for v in scale_arcsec_per_px)
    for name, v in (("scale_low_arcsec_per_px", lo), ("scale_high_arcsec_per_px", hi)):
        if not (math.isfinite(v) and 0.0 < v <= 3600.0):
            raise InvalidParameterError(f"invalid {name} = {v!r}: must be a number in (0, 3600] arcsec/px")
    if hi < lo:
        raise InvalidParameterError(f"invalid pixel-scale bounds: scale_high_arcsec_per_px ({hi:g}) < "
                                    f"scale_low_arcsec_per_px ({lo:g})")
    fov = [math.degrees(2.0 * math.atan(width_px * math.tan(math.radians(s / 3600.0)) / 2.0)) for s in (lo, hi)]
    return 0.5 * (fov[0] + fov[1]), 0.5 * (fov[1] - fov[0])


def _as_camera(camera: Any) -> Camera | None:
    if camera is None or isinstance(camera, Camera):
        return camera
    cam = getattr(camera, "camera", None)  # a CameraDescription
    if isinstance(cam, Camera):
        return cam
    raise InvalidParameterError(f"camera must be a Camera or a CameraDescription, got {type(camera).__name__}")


def _check_args(integers: dict[str, Any] = {}, numbers: dict[str, Any] = {}) -> None:  # noqa: B006 (never mutated)
    """InvalidParameterError naming the argument for a value of the wrong type (a bool, a string, 1.5 for an
    integer, an integer beyond the core's 64 bits); None passes. Ranges are the core's to check."""
    for name, v in integers.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or
                              not -(2**63) <= int(v) < 2**63):
            raise InvalidParameterError(f"invalid {name} = {v!r}: must be an integer")
    for name, v in numbers.items():
        if v is None:
            continue
        try:
            ok = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating)) and float(v) == v
        except OverflowError:  # an integer beyond the float range
            ok = False
        if not (ok or (isinstance(v, (float, np.floating)) and math.isnan(v))):
            raise InvalidParameterError(f"invalid {name} = {v!r:.40}: must be a number")


def _centroid_array(xy_px: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``xy_px`` as an (N, 2) float64 array; InvalidParameterError for another shape or a non-numeric type (the
    old ``reshape(-1, 2)`` read an (N, 3) table as pairs, and a complex array lost its imaginary part)."""
    a = np.asarray(xy_px) if not isinstance(xy_px, np.ndarray) else xy_px
    if a.size == 0:
        return np.zeros((0, 2))
    ok = a.ndim == 2 and a.shape[1] == 2 and (a.dtype.kind in "uif" or a.dtype.kind == "O")
    try:
        out = np.asarray(a, dtype=np.float64) if ok else None
    except (TypeError, ValueError):
        out = None
    if out is None:
        raise InvalidParameterError(f"invalid xy_px: must be an (N, 2) array of numbers (x, y), got {a.dtype} of "
                                    f"shape {a.shape}")
    return out


def solve_centroids(
    xy_px: npt.ArrayLike,
    *,
    camera: Any = None,
    width_px: int | None = None,
    height_px: int | None = None,
    fov_deg: float | None = None,
    fov_max_error_deg: float = 0.0,
    sigma_px: float | npt.ArrayLike | None = None,
    timeout_s: float | None = DEFAULT_TIMEOUT_S,
    solver: Solver | None = None,
) -> SolveResult:
    """Identifies the stars of a centroid list and returns the attitude.

    Parameters
    ----------
    xy_px : array_like, shape (N, 2)
        Centroids ``(x, y)`` = (column, row), pixels, top-left pixel centre at (0.5, 0.5), brightest first.
    camera : Camera or CameraDescription, optional
        A calibrated camera (focal length known). Otherwise give ``width_px``, ``height_px`` and ``fov_deg``.
    fov_deg, fov_max_error_deg : float
        Estimated FOV across the width and its largest error, degrees (the focal length is then estimated).
    sigma_px : float or array_like (N,), optional
        1-sigma centroid errors, pixels (default: the solver's, 0.5 px).
    timeout_s : float or None
        Wall-clock budget, seconds.
    solver : Solver, optional
        Default: :func:`default_solver` for the default FOV range.

    Returns
    -------
    SolveResult
        ``status`` says whether it solved; failing to solve is not an exception.
    """
    _check_args({"width_px": width_px, "height_px": height_px},
                {"fov_deg": fov_deg, "fov_max_error_deg": fov_max_error_deg, "timeout_s": timeout_s})
    if solver is not None and not isinstance(solver, Solver):
        raise InvalidParameterError(f"solver must be a Solver, got {type(solver).__name__}")
    if sigma_px is not None and np.asarray(sigma_px).dtype.kind not in "uif":
        raise InvalidParameterError(f"invalid sigma_px = {sigma_px!r:.40}: must be a number or an array of numbers, px")
    s = default_solver() if solver is None else solver
    xy = _centroid_array(xy_px)
    cam = _as_camera(camera)
    if cam is not None:
        if fov_deg is not None:
            raise UsageError("give either a camera or an FOV estimate, not both")
        return s.solve(xy, camera=cam, sigma_px=sigma_px, timeout_s=timeout_s)
    if fov_deg is None or width_px is None or height_px is None:
        raise UsageError("without a camera, width_px, height_px and fov_deg are required")
    return s.solve(
        xy,
        width_px=int(width_px),
        height_px=int(height_px),
        fov_estimate_deg=float(fov_deg),
        fov_max_error_deg=float(fov_max_error_deg),
        sigma_px=sigma_px,
        timeout_s=timeout_s,
    )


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


@dataclass(frozen=True)
class ImageSolution:
    """The result of :func:`solve_image`.

    Attributes
    ----------
    result : SolveResult
        The solve (``result.status``, attitude, matches); ``"unusable_frame"`` when the detector could not use
        the image (``frame_status`` says why).
    xy_px : ndarray (N, 2)
        The centroids passed to the solver (of the detection ``attempt`` returned), pixels, brightest first.
    sigma_px : ndarray (N,)
        Their 1-sigma position errors, pixels.
    width_px, height_px : int
        Frame size.
    frame_status : str
        The detector's status of the frame (``"ok"``, ``"no_stars"``, ``"saturated"``, ...).
    attempt : str
        Which detection the centroids come from: ``"primary"``, ``"local_background"`` or ``"isolated"``
        (``"options"`` when :class:`~startrack.detection.DetectOptions` other than the defaults were given).
    detect_time_s, solve_time_s, total_time_s : float
        Wall-clock times: detection (every attempt), the solver (every attempt), and image read + detection +
        solve (+ a hinted index's build).
    parity : int
        1, or -1 when the image solved only mirrored left-right (a diagonal mirror, a flipped FITS): then
        ``result`` (its attitude, its match pixels) is that of the mirrored image, whose pixel ``(x, y)`` is the
        image's ``(width_px - x, y)``; ``xy_px`` and :meth:`image_px` are in the image's own pixels, and
        :func:`wcs_header` with ``parity=-1`` maps the image's pixels.
    hint : SkyHint or None
        The sky hint searched with; a solution outside it is not :attr:`solved` (:attr:`status` ``outside_hint``).
    detection : DetectOptions
        The detection options used.
    """

    result: SolveResult
    xy_px: npt.NDArray[np.float64]
    sigma_px: npt.NDArray[np.float64]
    width_px: int
    height_px: int
    frame_status: str
    attempt: str
    detect_time_s: float
    solve_time_s: float
    total_time_s: float
    parity: int = 1
    hint: SkyHint | None = None
    detection: DetectOptions = field(default_factory=DetectOptions)

    @property
    def hint_separation_deg(self) -> float | None:
        """The angle from the hint's centre to the solved boresight, degrees (None without a hint or a solve)."""
        r = self.result
        if self.hint is None or not r.solved or r.ra_deg is None or r.dec_deg is None:
            return None
        return self.hint.separation_deg(r.ra_deg, r.dec_deg)

    @property
    def status(self) -> str:
        """``result.status``, or ``"outside_hint"`` when the solver's solution lies farther than the hint's
        radius from its centre (the attitude is kept in ``result`` so that a user sees where it was)."""
        sep = self.hint_separation_deg
        if sep is not None and self.hint is not None and sep > self.hint.radius_deg:
            return "outside_hint"
        return self.result.status

    @property
    def solved(self) -> bool:
        """Whether the frame solved (inside the hint, when one was given)."""
        return self.status == "solved"

    def image_px(self, xy_px: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Pixels of the solved frame (e.g. ``result.match_xy_px``), shape (N, 2) -> the image's own pixels."""
        return mirror_px(xy_px, self.width_px) if self.parity < 0 else np.asarray(xy_px, np.float64).reshape(-1, 2)

    def to_wcs(self) -> Any:
        """The solution as an ``astropy.wcs.WCS`` of the image's own pixels (:func:`wcs_header`; FITS pixel
        coordinates, ours + 0.5). UsageError when not :attr:`solved`."""
        import warnings

        from astropy.wcs import WCS, FITSFixedWarning

        if not self.solved:
            raise UsageError(f"no WCS for an unsolved frame (status {self.status})")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FITSFixedWarning)
            return WCS(wcs_header(self.result, self.width_px, self.height_px, parity=self.parity))

    #: The same as :meth:`to_wcs`.
    wcs = to_wcs

    def pixel_to_sky(self, xy_px: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Image pixels (N, 2), project convention -> (RA, Dec) in degrees, each (N,), through :meth:`to_wcs`."""
        xy = np.asarray(xy_px, np.float64).reshape(-1, 2) + 0.5
        sky = self.to_wcs().all_pix2world(xy, 1)
        return np.asarray(sky[:, 0]), np.asarray(sky[:, 1])

    def sky_to_pixel(self, ra_deg: npt.ArrayLike, dec_deg: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(RA, Dec) in degrees, each (N,) -> image pixels (N, 2), project convention, through :meth:`to_wcs`."""
        radec = np.column_stack([np.ravel(ra_deg), np.ravel(dec_deg)]).astype(np.float64)
        return np.asarray(self.to_wcs().all_world2pix(radec, 1)) - 0.5

    def rotation(self) -> Any:
        """``cam_from_icrs`` as a ``scipy.spatial.transform.Rotation`` (of the mirrored camera when ``parity`` is
        -1). UsageError when not :attr:`solved`."""
        from scipy.spatial.transform import Rotation

        q = self.result.quaternion_xyzw
        if q is None or not self.solved:
            raise UsageError(f"no attitude for an unsolved frame (status {self.status})")
        return Rotation.from_quat(q)

    def to_dict(self) -> dict[str, Any]:
        """The solution as a document of the JSON schema (:mod:`startrack.schema`, kind ``solve``): the
        envelope, :func:`result_to_dict` with :attr:`status` and :attr:`solved`, match pixels in the image's own
        pixels, the frame, the centroids (``stars``), the detection options, the hint. ``startrack solve --json``
        prints this dict (with its per-input keys)."""
        from startrack.schema import envelope

        d = {**envelope("solve"), **result_to_dict(self.result)}
        d["status"], d["solved"] = self.status, self.solved
        if self.parity < 0:
            for m, (x, _) in zip(d.get("matches", []), self.image_px(self.result.match_xy_px), strict=True):
                m["x_px"] = float(x)
        d.update(width_px=self.width_px, height_px=self.height_px, detect_time_s=self.detect_time_s,
                 total_time_s=self.total_time_s, n_detections=len(self.xy_px), frame_status=self.frame_status,
                 detection_attempt=self.attempt, parity=self.parity, detection=self.detection.to_dict(),
                 hint=None if self.hint is None else self.hint.to_dict(),
                 hint_separation_deg=self.hint_separation_deg,
                 stars=[{"x_px": float(x), "y_px": float(y), "sigma_px": float(s)}
                        for (x, y), s in zip(self.xy_px, self.sigma_px, strict=True)])
        return d


def mirror_px(xy_px: npt.ArrayLike, width_px: int) -> npt.NDArray[np.float64]:
    """Pixel positions (N, 2) under a left-right mirror of a frame ``width_px`` wide: ``(x, y) -> (W - x, y)``
    (pixel ``i`` spans ``[i, i + 1]``, so column ``i`` goes to ``W - 1 - i``)."""
    xy = np.array(xy_px, dtype=np.float64).reshape(-1, 2)
    xy[:, 0] = width_px - xy[:, 0]
    return xy


def read_image(path: str | os.PathLike[str]) -> npt.NDArray[Any]:
    """Reads an image file as a grey 2-D array (:func:`startrack.io.read_image`; FITS, TIFF, PNG, JPEG, BMP)."""
    from startrack.io import read_image as _read

    return _read(Path(path))


#: One search stage: (FOV range, solver) pairs made on first use, so that a frame the first stage solves never
#: loads the deeper catalog or the other indexes.
_Stage = Callable[[], list[tuple[tuple[float, float], Solver]]]


def _stages(ranges: list[tuple[float, float]], solver: Solver | None, catalog: Catalog | None,
            epoch_jyear: float | None) -> list[_Stage]:
    """The searches of :func:`solve_image`: the given solver alone; else the first range alone, then the rest
    together (one core call), each over the range's catalog (``catalog``, else :func:`range_catalog` at the
    epoch). A hint does not change them: the core rejects every candidate outside its cone."""
    if solver is not None:
        return [lambda: [(ranges[0], solver)]]

    def make(r: tuple[float, float]) -> Solver:
        if catalog is not None:
            return _catalog_solver(catalog, r)
        return default_solver(r, epoch_jyear)

    stages: list[_Stage] = [lambda: [(ranges[0], make(ranges[0]))]]
    if ranges[1:]:
        stages.append(lambda: [(r, make(r)) for r in ranges[1:]])
    return stages


_CATALOG_SOLVERS: dict[tuple[int, float, float], Solver] = {}


def _catalog_solver(catalog: Catalog, fov_range_deg: tuple[float, float]) -> Solver:
    """:func:`solver_for_catalog`, made once per process for each catalog and range."""
    key = (catalog.payload_checksum, float(fov_range_deg[0]), float(fov_range_deg[1]))
    if key not in _CATALOG_SOLVERS:
        _CATALOG_SOLVERS[key] = solver_for_catalog(catalog, fov_range_deg)
    return _CATALOG_SOLVERS[key]


def solve_image(
    image: str | os.PathLike[str] | npt.NDArray[Any],
    *,
    camera: Any = None,
    fov_deg: float | None = None,
    fov_max_error_deg: float = 0.0,
    scale_arcsec_per_px: tuple[float, float] | None = None,
    hint: SkyHint | None = None,
    epoch_jyear: float | None = None,
    catalog: Catalog | None = None,
    detect_options: DetectOptions | None = None,
    max_centroids: int = DEFAULT_MAX_CENTROIDS,
    timeout_s: float | None = DEFAULT_TIMEOUT_S,
    gain_e_per_dn: float | None = None,
    solver: Solver | None = None,
    mirror: bool = True,
) -> ImageSolution:
    """Image (a file name or a 2-D array) -> attitude, by the core's image solver (:meth:`Solver.solve_image`).

    The core detects the stars (the defaults of ``startrack detect``; the file's saturation level; a local
    background when a global one finds fewer than 8 stars), passes the ``max_centroids`` brightest to the solver
    (patterns from its 30 brightest, the rest matched in the refinement: more stars toward the edges, a better
    focal length and distortion fit) and, when nothing matches, tries once more with only the isolated detections
    (clutter such as lit foliage comes in clusters that fill the brightest list). The tracker's lost-in-space
    acquisition runs the same code. Algorithm: ``docs/identify.md``.

    Without a camera and FOV estimate, the :data:`SEARCH_RANGES_DEG` are searched in order (10-30 deg, then 4-10 deg
    with the deeper V <= 9 catalog, then 30-45 deg), each over its whole range; with an FOV estimate (``fov_deg``
    and ``fov_max_error_deg``, or pixel-scale bounds ``scale_arcsec_per_px = (low, high)`` arcsec/px, as
    solve-field's) or a camera, the ranges that hold its FOV; ``timeout_s`` bounds them all together (not counting
    the catalogs and indexes loaded or built on first use in the process).

    ``hint`` (:class:`SkyHint`): the core rejects every candidate attitude whose boresight lies farther than the
    hint's radius from its centre, before verifying it, and so a refined solution (the same cached indexes, the
    whole catalog for verification). ``epoch_jyear``: the
    catalogs compiled at that epoch (proper motion; cached) instead of the shipped J2027.0. ``catalog`` (e.g. from
    ``startrack catalog build``) replaces the shipped catalogs for every range; ``solver`` (e.g.
    :func:`solver_for_catalog`) replaces all the searches. ``gain_e_per_dn`` (the sensor's gain) lets each star's
    sigma include its own photon noise (without it the solver inflates its covariance by the fit's reduced
    chi-square). ``detect_options`` (:class:`~startrack.detection.DetectOptions`, the options of
    ``startrack detect``; its ``max_stars`` is the number of centroids): other than the defaults, the stars are
    detected with them (:func:`startrack.detection.detect`, the same stars ``startrack detect`` lists) and solved
    as a centroid list, without the core's retries. ``mirror``: when nothing matches, search the left-right mirror
    too (``ImageSolution.parity`` says which solved).
    """
    from startrack.detection import detect
    from startrack.io import load_image

    t0 = time.perf_counter()
    _check_args({"max_centroids": max_centroids}, {"fov_deg": fov_deg, "fov_max_error_deg": fov_max_error_deg,
                                                   "timeout_s": timeout_s, "gain_e_per_dn": gain_e_per_dn})
    if solver is not None and not isinstance(solver, Solver):
        raise InvalidParameterError(f"solver must be a Solver, got {type(solver).__name__}")
    if detect_options is None:
        detect_options = DetectOptions(max_stars=int(max_centroids))
    elif max_centroids != DEFAULT_MAX_CENTROIDS and max_centroids != detect_options.max_stars:
        raise UsageError("give max_centroids or detect_options.max_stars, not both")
    saturation = None
    if isinstance(image, (str, os.PathLike)):
        loaded = load_image(Path(image))
        data, saturation = loaded.pixels, loaded.saturation_dn
    else:
        data = np.asarray(image)
    from startrack._core import MAX_FRAME_PX

    if data.ndim in (2, 3) and data.shape[0] * data.shape[1] > MAX_FRAME_PX:  # before any copy (a broadcast view)
        raise InvalidParameterError(f"invalid image of {data.shape[1]} x {data.shape[0]} pixels: at most "
                                    f"{MAX_FRAME_PX} pixels (100 Mpx) are accepted")
    if data.ndim == 3 and data.shape[2] in (3, 4):  # RGB(A), channels last; alpha is not light
        data = data[..., :3].mean(axis=2)
    if data.ndim != 2:
        raise InvalidParameterError(f"invalid image shape {data.shape}: must be (rows, columns), or (rows, columns, "
                                    "3 or 4) for RGB(A)")
    h, w = data.shape
    cam = _as_camera(camera)
    if cam is not None and (fov_deg is not None or scale_arcsec_per_px is not None):
        raise UsageError("give either a camera or an FOV estimate (fov_deg or scale_arcsec_per_px), not both")
    if scale_arcsec_per_px is not None:
        if fov_deg is not None:
            raise UsageError("give fov_deg or scale_arcsec_per_px, not both")
        fov_deg, fov_max_error_deg = fov_from_scale(scale_arcsec_per_px, int(w))
    if catalog is not None and (solver is not None or epoch_jyear is not None):
        raise UsageError("a catalog has its own epoch and replaces the shipped ones: give catalog alone "
                         "(not with solver or epoch_jyear)")
    if hint is not None and not isinstance(hint, SkyHint):
        raise InvalidParameterError(f"hint must be a SkyHint, got {type(hint).__name__}")
    fov = cam.fov_x_deg if cam is not None else fov_deg
    stages = _stages(_search_order(fov), solver, catalog, epoch_jyear)
    cone = None if hint is None else (hint.ra_deg, hint.dec_deg, hint.radius_deg)
    pixels = np.ascontiguousarray(data)
    t_start = time.perf_counter()
    times = [0.0, 0.0]  # detection, solver: every attempt
    core_detects = detect_options.is_default

    loading_s = [0.0]  # catalogs and indexes loaded or built on first use: once a process, not the frame's time

    def budget() -> float | None:
        return None if timeout_s is None else timeout_s - (time.perf_counter() - t_start - loading_s[0])

    def load(stage: _Stage) -> list[tuple[tuple[float, float], Solver]]:
        t = time.perf_counter()
        searches = stage()
        loading_s[0] += time.perf_counter() - t
        return searches

    def search_core(px: npt.NDArray[Any]) -> Any:
        """The stages in order on ``px`` (the core detects) until one does not end in no match, within one
        deadline for all."""
        out = None
        for stage in stages:
            left = budget()
            if left is not None and left <= 0.0 and out is not None:
                break
            searches = load(stage)
            left = budget()
            out = searches[0][1].solve_image(
                px,
                camera=cam,
                fov_estimate_deg=None if fov_deg is None else float(fov_deg),  # None: blind, or a camera is given
                fov_max_error_deg=float(fov_max_error_deg),
                timeout_s=None if left is None else max(left, 0.0),
                max_centroids=detect_options.max_stars,
                saturation_dn=saturation,
                gain_e_per_dn=gain_e_per_dn,
                also=[s for _, s in searches[1:]],
                boresight_cone_deg=cone,
            )
            times[0] += out.detect_time_s
            times[1] += out.result.solve_time_s
            if out.result.status != "no_match":
                break
        assert out is not None
        return out.result, out.xy_px, out.sigma_px, out.frame_status, out.attempt

    det_t = time.perf_counter()
    det = None if core_detects else detect(pixels, detect_options, gain_e_per_dn=gain_e_per_dn,
                                           saturation_dn=saturation)
    times[0] += time.perf_counter() - det_t

    def search_centroids(xy: npt.NDArray[np.float64]) -> Any:
        """The stages in order on the centroids ``xy`` of :func:`startrack.detection.detect` (each range as the
        core searches it: the camera, the FOV estimate, else the range's middle +- half its width)."""
        assert det is not None
        res = None
        for stage in stages:
            left = budget()
            if left is not None and left <= 0.0 and res is not None:
                break
            for (lo, hi), s in load(stage):
                left = budget()
                kw: dict[str, Any] = {"camera": cam} if cam is not None else {
                    "width_px": int(w), "height_px": int(h),
                    "fov_estimate_deg": 0.5 * (lo + hi) if fov_deg is None else float(fov_deg),
                    "fov_max_error_deg": 0.5 * (hi - lo) if fov_deg is None else float(fov_max_error_deg)}
                res = s.solve(xy, sigma_px=det.sigma_px, timeout_s=None if left is None else max(left, 0.0),
                              boresight_cone_deg=cone, **kw)
                times[1] += res.solve_time_s
                if res.status != "no_match":
                    break
            if res is not None and res.status != "no_match":
                break
        return res, xy, det.sigma_px, det.status, "options"

    def search(mirrored: bool) -> Any:
        if core_detects:
            return search_core(np.ascontiguousarray(pixels[:, ::-1]) if mirrored else pixels)
        assert det is not None
        xy = np.asarray(det.xy_px, dtype=np.float64).reshape(-1, 2)
        return search_centroids(mirror_px(xy, int(w)) if mirrored else xy)

    res, xy, sigma, frame_status, attempt = search(False)
    parity = 1
    left = budget()
    if mirror and res.status == "no_match" and (left is None or left > 0.0):
        # Nothing matched: the same searches on the left-right mirror (the sky seen through a diagonal mirror, or
        # a FITS written bottom-up and read top-down, has the other handedness; no rotation maps it onto the sky).
        m = search(True)
        if m[0].solved:
            (res, xy, sigma, frame_status, attempt), parity = m, -1
    detect_s, solve_s = times
    xy = mirror_px(xy, int(w)) if parity < 0 else np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return ImageSolution(res, xy, np.asarray(sigma, dtype=np.float64), int(w), int(h), frame_status, attempt,
                         detect_s, solve_s, time.perf_counter() - t0, parity, hint, detect_options)


#: Largest SIP order :func:`wcs_header` tries, and the grid error (pixels) at which it stops raising the order.
WCS_SIP_MAX_ORDER = 6
WCS_SIP_TOLERANCE_PX = 0.01


def sip_terms(order: int) -> list[tuple[int, int]]:
    """The ``(p, q)`` of the SIP monomials ``u^p v^q`` with ``2 <= p + q <= order`` (FITS SIP convention)."""
    return [(p, n - p) for n in range(2, order + 1) for p in range(n + 1)]


def _sip_fit(u: npt.NDArray[np.float64], v: npt.NDArray[np.float64], du: npt.NDArray[np.float64],
             dv: npt.NDArray[np.float64], order: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                                            float]:
    """Least-squares SIP coefficients of ``du, dv`` over ``u, v`` (pixels); returns them and the worst error."""
    terms = sip_terms(order)
    m = np.column_stack([u**p * v**q for p, q in terms])
    c = np.asarray(np.linalg.lstsq(m, np.column_stack([du, dv]), rcond=None)[0], dtype=np.float64)
    err = float(np.max(np.hypot(m @ c[:, 0] - du, m @ c[:, 1] - dv)))
    return c[:, 0], c[:, 1], err


def wcs_header(result: SolveResult, width_px: int, height_px: int, camera: Any = None, parity: int = 1) -> Header:
    """A FITS WCS header (TAN, or TAN-SIP when the solution's camera model has distortion) of a solved frame.

    ``parity=-1`` (:attr:`ImageSolution.parity`): ``result`` solved the left-right mirrored image and the header maps
    the image's own pixels. The camera model is ``camera`` when given, else the solved one: a centred pinhole with the solved focal length
    and, in FOV mode, the fitted radial ``distortion_k1``. CRPIX is the principal point, CRVAL the boresight, the
    CD matrix the pinhole scale and orientation there. With distortion, the SIP polynomials (forward A/B and
    inverse AP/BP) are fitted on a 41 x 41 grid of pixels over the frame against the model's exact rays, raising
    the order from 3 until the worst grid error is below 0.01 px (at most order 6); the achieved errors are written
    as comments. FITS pixel coordinates are ours + 0.5 (FITS puts the first pixel's centre at 1), axis 1 = column,
    axis 2 = row in the array's order.
    """
    from astropy.io import fits
    from scipy.spatial.transform import Rotation

    if not result.solved:
        raise UsageError(f"no WCS for an unsolved frame (status {result.status})")
    q = result.quaternion_xyzw
    f = result.focal_length_px
    ra = result.ra_deg
    dec = result.dec_deg
    assert q is not None and f is not None and ra is not None and dec is not None
    cam = _as_camera(camera)
    if cam is None:
        cam = solved_camera(result, width_px, height_px)
    cx, cy = cam.principal_point_px
    rot = Rotation.from_quat(q)  # cam_from_icrs
    a, d = np.radians(ra), np.radians(dec)
    east = np.array([-np.sin(a), np.cos(a), 0.0])
    north = np.array([-np.sin(d) * np.cos(a), -np.sin(d) * np.sin(a), np.cos(d)])
    e_cam, n_cam = rot.apply(east), rot.apply(north)
    scale = np.degrees(1.0) / f
    cd = np.array([[scale * e_cam[0], scale * e_cam[1]], [scale * n_cam[0], scale * n_cam[1]]])
    hdr = fits.Header()
    hdr["WCSAXES"] = 2
    distorted = any(getattr(cam, k) != 0.0 for k in ("k1", "k2", "k3", "p1", "p2", "tilt_x_rad", "tilt_y_rad"))
    hdr["CTYPE1"] = "RA---TAN-SIP" if distorted else "RA---TAN"
    hdr["CTYPE2"] = "DEC--TAN-SIP" if distorted else "DEC--TAN"
    hdr["CUNIT1"] = "deg"
    hdr["CUNIT2"] = "deg"
    hdr["CRPIX1"] = cx + 0.5
    hdr["CRPIX2"] = cy + 0.5
    hdr["CRVAL1"] = ra
    hdr["CRVAL2"] = dec
    hdr["CD1_1"], hdr["CD1_2"] = cd[0]
    hdr["CD2_1"], hdr["CD2_2"] = cd[1]
    hdr["RADESYS"] = "ICRS"
    hdr["IMAGEW"] = int(width_px)
    hdr["IMAGEH"] = int(height_px)
    if not distorted:
        hdr["COMMENT"] = "startrack lost-in-space solution (pinhole camera model: no distortion terms)"
        return _mirrored_header(hdr, width_px) if parity < 0 else hdr
    gx, gy = np.meshgrid(np.linspace(0.0, width_px, 41), np.linspace(0.0, height_px, 41))
    pix = np.column_stack([gx.ravel(), gy.ravel()])
    rays = cam.pixel_to_ray(pix)
    ok = np.all(np.isfinite(rays), axis=1) & (rays[:, 2] > 0)
    pix, rays = pix[ok], rays[ok]
    # Intermediate world coordinates (gnomonic about the boresight, degrees), then pixel offsets by CD^-1.
    xi_eta = np.degrees(np.column_stack([rays @ e_cam, rays @ n_cam]) / rays[:, 2:3])
    uv_true = np.linalg.solve(cd, xi_eta.T).T
    u, v = pix[:, 0] - cx, pix[:, 1] - cy
    for order in range(3, WCS_SIP_MAX_ORDER + 1):
        ca, cb, err = _sip_fit(u, v, uv_true[:, 0] - u, uv_true[:, 1] - v, order)
        cap, cbp, err_inv = _sip_fit(uv_true[:, 0], uv_true[:, 1], u - uv_true[:, 0], v - uv_true[:, 1], order)
        if max(err, err_inv) < WCS_SIP_TOLERANCE_PX:
            break
    for prefix, order_key, coeffs in (("A", "A_ORDER", ca), ("B", "B_ORDER", cb), ("AP", "AP_ORDER", cap),
                                      ("BP", "BP_ORDER", cbp)):
        hdr[order_key] = order
        for (pp, qq), c in zip(sip_terms(order), coeffs, strict=True):
            hdr[f"{prefix}_{pp}_{qq}"] = float(c)
    hdr["COMMENT"] = "startrack lost-in-space solution; SIP terms represent the camera model's distortion"
    hdr["COMMENT"] = f"SIP fit over the frame: worst error {err:.4f} px forward, {err_inv:.4f} px inverse"
    return _mirrored_header(hdr, width_px) if parity < 0 else hdr


def _mirrored_header(hdr: Header, width_px: int) -> Header:
    """The WCS of a solution of the left-right mirrored frame as the WCS of the image itself: FITS column
    ``x' = W + 1 - x``, so ``u' = -u`` about CRPIX1 -> ``W + 1 - CRPIX1``, the CD matrix's first column negated, and
    each SIP term ``u^p v^q`` of the x correction times ``-(-1)^p`` (of the y correction times ``(-1)^p``)."""
    out = hdr.copy()
    out["CRPIX1"] = width_px + 1.0 - float(hdr["CRPIX1"])
    out["CD1_1"] = -float(hdr["CD1_1"])
    out["CD2_1"] = -float(hdr["CD2_1"])
    for key in list(hdr.keys()):
        parts = key.split("_")
        if len(parts) == 3 and parts[0] in ("A", "B", "AP", "BP") and parts[1].isdigit() and parts[2].isdigit():
            p = int(parts[1])
            sign = -((-1) ** p) if parts[0] in ("A", "AP") else (-1) ** p
            out[key] = sign * float(hdr[key])
    out["COMMENT"] = "parity -1: the image solved mirrored left-right; this WCS maps the image's own pixels"
    return out


#: Most predicted catalog stars an overlay labels (the brightest; the legend says how many more are in the field).
OVERLAY_MAX_PREDICTED = 150


def save_overlay(image: npt.NDArray[Any], solution: ImageSolution, path: str | os.PathLike[str],
                 catalog: Catalog | None = None, name: str = "", camera: Any = None) -> None:
    """Writes a PNG of the image (:func:`startrack.io.overlay.write_overlay_png`: stretched, bounded size, legend,
    boxed title) in its own pixels with the identified stars (green circles, labelled HIP), the detections the
    solve did not match (orange circles) and, when solved, the catalog stars predicted in the field and not matched
    (cyan squares labelled HIP; the brightest :data:`OVERLAY_MAX_PREDICTED`, the legend counts the rest), from
    ``catalog`` or the catalog of the solved FOV (:func:`catalog_for_fov`), through ``camera`` (the one solved
    with) or else :func:`solved_camera`. Overwrites ``path``."""
    from startrack.io.overlay import CYAN, GREEN, ORANGE, Marks, write_overlay_png

    res = solution.result
    marks = Marks()
    xy = solution.xy_px
    matched = np.asarray(res.match_centroid_index, dtype=np.int64) if solution.solved else np.zeros(0, np.int64)
    unmatched = np.setdiff1d(np.arange(len(xy)), matched)
    marks.add_circles(xy[unmatched], 6.0, ORANGE)
    n_pred = n_pred_drawn = 0
    if solution.solved:
        m_xy = solution.image_px(res.match_xy_px)
        marks.add_circles(m_xy, 10.0, GREEN)
        marks.add_labels(m_xy, [f"HIP {h}" for h in res.match_hip], GREEN)
        cat = catalog if catalog is not None else catalog_for_fov(float(res.fov_x_deg or 0.0))
        q = res.quaternion_xyzw
        assert q is not None
        cam = _as_camera(camera) or solved_camera(res, solution.width_px, solution.height_px)
        field_stars = cat.stars_in_field(cam, q)
        keep = ~np.isin(field_stars.hip, np.asarray(res.match_hip))
        p_xy, p_hip = solution.image_px(field_stars.pixel_xy[keep]), field_stars.hip[keep]
        n_pred, n_pred_drawn = len(p_hip), min(len(p_hip), OVERLAY_MAX_PREDICTED)
        marks.add_squares(p_xy[:n_pred_drawn], 7.0, CYAN)
        marks.add_labels(p_xy[:n_pred_drawn], [f"HIP {h}" for h in p_hip[:n_pred_drawn]], CYAN)
        marks.title = [f"{name}  solved{'  (parity -1: mirrored)' if solution.parity < 0 else ''}",
                       f"RA {res.ra_deg:.4f}  Dec {res.dec_deg:+.4f}  roll {res.roll_deg:.2f} deg",
                       f"FOV {res.fov_x_deg:.3f} x {res.fov_y_deg:.3f} deg, {res.n_matches} stars, "
                       f"RMS {res.rms_residual_arcsec:.1f} arcsec"]
    else:
        marks.title = [f"{name}  {solution.status}", f"{len(xy)} stars detected ({solution.attempt} detection), "
                       f"frame {solution.frame_status}"]
    marks.legend = [("circle", GREEN, f"identified star, HIP ({len(matched)})"),
                    ("circle", ORANGE, f"detected, not identified ({len(unmatched)})")]
    if solution.solved:
        more = f"; {n_pred - n_pred_drawn} fainter not drawn" if n_pred > n_pred_drawn else ""
        marks.legend.append(("square", CYAN, f"catalog star predicted, not identified ({n_pred_drawn}{more})"))
    write_overlay_png(path, image, marks)


def solved_camera(result: SolveResult, width_px: int, height_px: int) -> Camera:
    """The camera model of a solution without a given camera: a pinhole centred on the frame with the solved
    focal length and, in FOV mode, the fitted radial ``distortion_k1``."""
    f = result.focal_length_px
    if f is None:
        raise UsageError(f"no camera model for an unsolved frame (status {result.status})")
    return Camera(int(width_px), int(height_px), float(f), principal_point_px=(width_px / 2.0, height_px / 2.0),
                  k1=float(result.distortion_k1 or 0.0))


def format_probability(p: float | None) -> str:
    """A false-match probability for people: ``1.2e-17``, or ``< 1e-300`` where the binomial tail underflowed."""
    if p is None:
        return "-"
    return "< 1e-300" if p < 1e-300 else f"{p:.1e}"


def result_to_dict(result: SolveResult) -> dict[str, Any]:
    """The keys of a solve in the JSON schema (:mod:`startrack.schema`, kind ``solve``; degrees, arcsec, seconds,
    the attitude as ``cam_from_icrs_xyzw``), without the envelope: :meth:`ImageSolution.to_dict` and the command
    line's documents add it."""
    d: dict[str, Any] = {
        "status": result.status,
        "solved": result.solved,
        "candidates_tried": result.candidates_tried,
        "solve_time_s": result.solve_time_s,
    }
    if result.solved:
        q = result.quaternion_xyzw
        cov = result.covariance_cam_rad2
        sig = result.sigma_cam_arcsec
        assert q is not None and cov is not None and sig is not None
        d.update(
            {
                "cam_from_icrs_xyzw": q.tolist(),
                "ra_deg": result.ra_deg,
                "dec_deg": result.dec_deg,
                "roll_deg": result.roll_deg,
                "fov_x_deg": result.fov_x_deg,
                "fov_y_deg": result.fov_y_deg,
                "focal_length_px": result.focal_length_px,
                "focal_length_estimated": result.focal_length_estimated,
                "distortion_k1": result.distortion_k1,
                "focal_length_sigma_px": result.focal_length_sigma_px,
                "distortion_k1_sigma": result.distortion_k1_sigma,
                "fov_x_sigma_deg": result.fov_x_sigma_deg,
                "fov_y_sigma_deg": result.fov_y_sigma_deg,
                "sigma_cam_arcsec": sig.tolist(),
                "covariance_cam_rad2": cov.tolist(),
                "rms_residual_arcsec": result.rms_residual_arcsec,
                "false_match_probability": result.false_match_probability,
                "patterns_tried": result.patterns_tried,
                "matches": [
                    {
                        "centroid_index": int(c),
                        "hip": int(h),
                        "x_px": float(p[0]),
                        "y_px": float(p[1]),
                        "residual_arcsec": float(r),
                    }
                    for c, h, p, r in zip(
                        result.match_centroid_index,
                        result.match_hip,
                        result.match_xy_px,
                        result.match_residual_arcsec,
                        strict=True,
                    )
                ],
            }
        )
    return d


__all__ = [
    "DEFAULT_FOV_RANGE_DEG",
    "DEFAULT_MAX_CENTROIDS",
    "DEFAULT_TIMEOUT_S",
    "CentroidList",
    "ImageSolution",
    "SkyHint",
    "PatternIndex",
    "SolveResult",
    "Solver",
    "cache_dir",
    "catalog_at",
    "check_sky_hint",
    "default_solver",
    "fov_from_scale",
    "format_probability",
    "load_index",
    "read_centroids_csv",
    "read_image",
    "result_to_dict",
    "save_overlay",
    "sip_terms",
    "solve_centroids",
    "solve_image",
    "wcs_header",
]
