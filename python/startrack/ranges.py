"""Where a lost-in-space search looks, and with what: the FOV search ranges, the catalog of each range (the shipped
V <= 7.5 stars, the deeper V <= 9 one for narrow fields, either at another epoch), the pattern-index cache and the
solvers made once per process.

It may read and write the cache directory (below) and compile catalogs from the packaged Hipparcos; it does not
read images, detect or solve (:mod:`startrack.solve` does, over the solvers made here).

Pattern index cache
-------------------
The index for the default FOV range (:data:`DEFAULT_FOV_RANGE_DEG`, 10-30 deg) is not shipped: it is built on
first use (about half a second) and cached in ``$STARTRACK_CACHE_DIR`` or else ``$XDG_CACHE_HOME/startrack`` or
else ``~/.cache/startrack``, under a name holding the catalog checksum, the FOV range and the format version, so a
different catalog or range gets its own file. An unreadable cached file is rebuilt. Nothing is ever fetched.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from startrack._core import Camera, Catalog, PatternIndex, Solver
from startrack.catalog import DEFAULT_CATALOG_PATH, load_catalog
from startrack.errors import CatalogFileError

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
    lo, hi = search_order(camera.fov_x_deg)[0]
    cat = catalog_for_fov(camera.fov_x_deg) if catalog is None else catalog
    return cat, load_index(cat, lo, hi)


def catalog_for_fov(fov_deg: float) -> Catalog:
    """The catalog :func:`solve_image` searches a frame ``fov_deg`` wide with: :func:`range_catalog` of the first
    search range holding it (the deeper :func:`deep_catalog` when it ends at most at :data:`DEEP_CATALOG_BELOW_DEG`,
    else the shipped one)."""
    return range_catalog(search_order(fov_deg)[0])



def search_order(fov_deg: float | None) -> list[tuple[float, float]]:
    """The :data:`SEARCH_RANGES_DEG` to try for an FOV (all, in order, when it is not known)."""
    if fov_deg is None:
        return list(SEARCH_RANGES_DEG)
    holding = [r for r in SEARCH_RANGES_DEG if r[0] <= fov_deg <= r[1]]
    return holding or [DEFAULT_FOV_RANGE_DEG]


_CATALOG_SOLVERS: dict[tuple[int, float, float], Solver] = {}


def catalog_solver(catalog: Catalog, fov_range_deg: tuple[float, float]) -> Solver:
    """:func:`solver_for_catalog`, made once per process for each catalog and range."""
    key = (catalog.payload_checksum, float(fov_range_deg[0]), float(fov_range_deg[1]))
    if key not in _CATALOG_SOLVERS:
        _CATALOG_SOLVERS[key] = solver_for_catalog(catalog, fov_range_deg)
    return _CATALOG_SOLVERS[key]
