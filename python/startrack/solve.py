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
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from startrack._core import Camera, Catalog, PatternIndex, Solver, SolveResult
from startrack.catalog import DEFAULT_CATALOG_PATH, load_catalog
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


def deep_catalog() -> Catalog:
    """The V <= :data:`DEEP_CATALOG_MAG_LIMIT_V` catalog at the shipped catalog's epoch, compiled from the packaged
    Hipparcos on first use (about a second) and cached beside the pattern indexes (:func:`cache_dir`); an unreadable
    cached file is compiled again. Falls back to compiling into memory when the cache cannot be written."""
    from startrack.catalog.compile import build_catalog, write_catalog

    epoch = load_catalog(DEFAULT_CATALOG_PATH).epoch_jyear
    path = cache_dir() / f"hip_v{_fmt(DEEP_CATALOG_MAG_LIMIT_V)}_j{_fmt(epoch)}.stcat"
    if path.is_file():
        try:
            return load_catalog(path)
        except CatalogFileError:
            pass
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_catalog(path, DEEP_CATALOG_MAG_LIMIT_V, epoch, overwrite=True)
        return load_catalog(path)
    except OSError:
        return Catalog.from_bytes(build_catalog(DEEP_CATALOG_MAG_LIMIT_V, epoch))


@functools.lru_cache(maxsize=8)
def _default_solver(fov_min_deg: float, fov_max_deg: float) -> Solver:
    cat = deep_catalog() if fov_max_deg <= DEEP_CATALOG_BELOW_DEG else load_catalog(DEFAULT_CATALOG_PATH)
    return Solver(cat, load_index(cat, fov_min_deg, fov_max_deg))


def default_solver(fov_range_deg: tuple[float, float] = DEFAULT_FOV_RANGE_DEG) -> Solver:
    """A solver for ``fov_range_deg`` over the shipped catalog (the deeper :func:`deep_catalog` for ranges up to
    :data:`DEEP_CATALOG_BELOW_DEG`) and the cached index (made once per process)."""
    return _default_solver(float(fov_range_deg[0]), float(fov_range_deg[1]))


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
    """The catalog :func:`solve_image` searches a frame ``fov_deg`` wide with: the deeper :func:`deep_catalog`
    when the first search range holding it ends at most at :data:`DEEP_CATALOG_BELOW_DEG`, else the shipped one."""
    hi = _search_order(fov_deg)[0][1]
    return deep_catalog() if hi <= DEEP_CATALOG_BELOW_DEG else load_catalog(DEFAULT_CATALOG_PATH)


def _search_order(fov_deg: float | None) -> list[tuple[float, float]]:
    """The :data:`SEARCH_RANGES_DEG` to try for an FOV (all, in order, when it is not known)."""
    if fov_deg is None:
        return list(SEARCH_RANGES_DEG)
    holding = [r for r in SEARCH_RANGES_DEG if r[0] <= fov_deg <= r[1]]
    return holding or [DEFAULT_FOV_RANGE_DEG]


def _as_camera(camera: Any) -> Camera | None:
    if camera is None or isinstance(camera, Camera):
        return camera
    cam = getattr(camera, "camera", None)  # a CameraDescription
    if isinstance(cam, Camera):
        return cam
    raise InvalidParameterError(f"camera must be a Camera or a CameraDescription, got {type(camera).__name__}")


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
    s = default_solver() if solver is None else solver
    xy = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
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
        Which detection the centroids come from: ``"primary"``, ``"local_background"`` or ``"isolated"``.
    detect_time_s, solve_time_s, total_time_s : float
        Wall-clock times: detection (every attempt), the solver (every attempt), and image read + detection +
        solve.
    parity : int
        1, or -1 when the image solved only mirrored left-right (a diagonal mirror, a flipped FITS): then
        ``result`` (its attitude, its match pixels) is that of the mirrored image, whose pixel ``(x, y)`` is the
        image's ``(width_px - x, y)``; ``xy_px`` and :meth:`image_px` are in the image's own pixels, and
        :func:`wcs_header` with ``parity=-1`` maps the image's pixels.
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

    def image_px(self, xy_px: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Pixels of the solved frame (e.g. ``result.match_xy_px``), shape (N, 2) -> the image's own pixels."""
        return mirror_px(xy_px, self.width_px) if self.parity < 0 else np.asarray(xy_px, np.float64).reshape(-1, 2)

    def wcs(self) -> Any:
        """The solution as an ``astropy.wcs.WCS`` of the image's own pixels (:func:`wcs_header`; FITS pixel
        coordinates, ours + 0.5). UsageError when not solved."""
        import warnings

        from astropy.wcs import WCS, FITSFixedWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FITSFixedWarning)
            return WCS(wcs_header(self.result, self.width_px, self.height_px, parity=self.parity))

    def pixel_to_sky(self, xy_px: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Image pixels (N, 2), project convention -> (RA, Dec) in degrees, each (N,), through :meth:`wcs`."""
        xy = np.asarray(xy_px, np.float64).reshape(-1, 2) + 0.5
        sky = self.wcs().all_pix2world(xy, 1)
        return np.asarray(sky[:, 0]), np.asarray(sky[:, 1])

    def sky_to_pixel(self, ra_deg: npt.ArrayLike, dec_deg: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(RA, Dec) in degrees, each (N,) -> image pixels (N, 2), project convention, through :meth:`wcs`."""
        radec = np.column_stack([np.ravel(ra_deg), np.ravel(dec_deg)]).astype(np.float64)
        return np.asarray(self.wcs().all_world2pix(radec, 1)) - 0.5

    def rotation(self) -> Any:
        """``cam_from_icrs`` as a ``scipy.spatial.transform.Rotation`` (of the mirrored camera when ``parity`` is
        -1). UsageError when not solved."""
        from scipy.spatial.transform import Rotation

        q = self.result.quaternion_xyzw
        if q is None:
            raise UsageError(f"no attitude for an unsolved frame (status {self.result.status})")
        return Rotation.from_quat(q)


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


def solve_image(
    image: str | os.PathLike[str] | npt.NDArray[Any],
    *,
    camera: Any = None,
    fov_deg: float | None = None,
    fov_max_error_deg: float = 0.0,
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
    with the deeper V <= 9 catalog, then 30-45 deg), each over its whole range; with an FOV estimate or a camera,
    the ranges that hold its FOV; ``timeout_s`` bounds them all together. ``solver`` (e.g.
    :func:`solver_for_catalog`) replaces all of them. ``gain_e_per_dn`` (the sensor's gain) lets each star's sigma
    include its own photon noise (without it the solver inflates its covariance by the fit's reduced chi-square).
    ``mirror``: when nothing matches, search the left-right mirror too (``ImageSolution.parity`` says which solved).
    """
    from startrack.io import load_image

    t0 = time.perf_counter()
    saturation = None
    if isinstance(image, (str, os.PathLike)):
        loaded = load_image(Path(image))
        data, saturation = loaded.pixels, loaded.saturation_dn
    else:
        data = np.asarray(image)
    if data.ndim == 3:
        data = data.mean(axis=2)
    if data.ndim != 2:
        raise InvalidParameterError(f"image must be 2-D (or RGB), got shape {data.shape}")
    h, w = data.shape
    cam = _as_camera(camera)
    if cam is not None and fov_deg is not None:
        raise UsageError("give either a camera or an FOV estimate, not both")
    # The searches: the given solver alone, or the default ranges that hold the FOV (every range, in order, when it
    # is not known). The first search runs alone so that the deeper catalog and the other indexes are built only
    # for a frame the default range does not solve; the rest then run in one core call.
    if solver is not None:
        stages: list[list[Solver]] = [[solver]]
    else:
        ranges = _search_order(cam.fov_x_deg if cam is not None else fov_deg)
        stages = [[default_solver(ranges[0])]] + ([[default_solver(r) for r in ranges[1:]]] if ranges[1:] else [])
    pixels = np.ascontiguousarray(data)
    t_start = time.perf_counter()
    times = [0.0, 0.0]  # detection, solver: every attempt

    def search(px: npt.NDArray[Any]) -> Any:
        """The stages in order on ``px`` until one does not end in no match, within one deadline for all."""
        out = None
        for stage in stages:
            budget = None if timeout_s is None else timeout_s - (time.perf_counter() - t_start)
            if budget is not None and budget <= 0.0 and out is not None:
                break
            out = stage[0].solve_image(
                px,
                camera=cam,
                fov_estimate_deg=None if fov_deg is None else float(fov_deg),  # None: blind, or a camera is given
                fov_max_error_deg=float(fov_max_error_deg),
                timeout_s=None if budget is None else max(budget, 0.0),
                max_centroids=int(max_centroids),
                saturation_dn=saturation,
                gain_e_per_dn=gain_e_per_dn,
                also=stage[1:],
            )
            times[0] += out.detect_time_s
            times[1] += out.result.solve_time_s
            if out.result.status != "no_match":
                break
        return out

    out = search(pixels)
    parity = 1
    if mirror and out.result.status == "no_match" and (timeout_s is None or time.perf_counter() - t_start < timeout_s):
        # Nothing matched: the same searches on the left-right mirror (the sky seen through a diagonal mirror, or
        # a FITS written bottom-up and read top-down, has the other handedness; no rotation maps it onto the sky).
        m_out = search(np.ascontiguousarray(pixels[:, ::-1]))
        if m_out.result.solved:
            out, parity = m_out, -1
    detect_s, solve_s = times
    res = out.result
    xy = mirror_px(out.xy_px, int(w)) if parity < 0 else out.xy_px
    return ImageSolution(res, xy, out.sigma_px, int(w), int(h), out.frame_status, out.attempt,
                         detect_s, solve_s, time.perf_counter() - t0, parity)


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
        cam = Camera(int(width_px), int(height_px), float(f), principal_point_px=(width_px / 2.0, height_px / 2.0),
                     k1=float(result.distortion_k1 or 0.0))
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


def save_overlay(
    image: npt.NDArray[Any],
    result: SolveResult,
    path: str | os.PathLike[str],
    xy_px: npt.NDArray[np.float64] | None = None,
) -> None:
    """Writes a PNG of the image (its own size, one PNG pixel per image pixel) with the detected centroids
    ``xy_px`` (shape (N, 2), orange circles), the identified stars (green circles labelled with their HIP number)
    and, when solved, the attitude and FOV as a title. Overwrites ``path`` (the CLI refuses an existing file)."""
    from startrack.io.overlay import GREEN, ORANGE, Marks, write_overlay_png

    marks = Marks()
    if xy_px is not None and len(xy_px):
        marks.add_circles(xy_px, 5.0, ORANGE)
    if result.solved:
        m = result.match_xy_px
        marks.add_circles(m, 8.0, GREEN)
        marks.labels.extend((float(x) + 9.0, float(y) + 3.0, f"HIP {hip}", GREEN)
                            for (x, y), hip in zip(m, result.match_hip, strict=True))
        marks.title = (f"RA {result.ra_deg:.4f}  Dec {result.dec_deg:.4f}  roll {result.roll_deg:.2f}  "
                       f"FOV {result.fov_x_deg:.3f} x {result.fov_y_deg:.3f} deg  ({result.n_matches} stars)")
    write_overlay_png(path, image, marks)


def format_probability(p: float | None) -> str:
    """A false-match probability for people: ``1.2e-17``, or ``< 1e-300`` where the binomial tail underflowed."""
    if p is None:
        return "-"
    return "< 1e-300" if p < 1e-300 else f"{p:.1e}"


def result_to_dict(result: SolveResult) -> dict[str, Any]:
    """A JSON-friendly summary of a result (degrees, arcsec, seconds)."""
    d: dict[str, Any] = {
        "status": result.status,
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
                "quaternion_xyzw": q.tolist(),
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
    "PatternIndex",
    "SolveResult",
    "Solver",
    "cache_dir",
    "default_solver",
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
