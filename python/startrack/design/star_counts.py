"""Stars in the field of view: the paper's eqs. (6)-(8), and counts from a real catalog over the whole sky.

Algorithm
---------
Eq. (6): a circular FOV ``A`` wide (full angle) covers ``(1 - cos(A/2)) / 2`` of the sky (a spherical cap's solid
angle ``2 pi (1 - cos(A/2))`` over ``4 pi``). A rectangular FOV ``a x b`` (full angles) has solid angle
``4 asin(sin(a/2) sin(b/2))``. Eq. (7): the number of stars on the whole sky brighter than ``M`` is about
``6.57 exp(1.08 M)`` (the paper's fit to the PPM catalog). Eq. (8): their product, the mean count in the FOV.
Given the mean ``n`` and Poisson statistics, ``P(N >= j)`` estimates the sky coverage for ``j`` stars (stars are
not Poisson on the sky: the galactic plane is crowded, the poles sparse, so the catalog version is the real one).

:func:`catalog_fov_statistics` uses a real catalog: ``n`` pointings on a Fibonacci (golden-spiral) grid, which is
uniform on the sphere to O(1/n), each with a roll from a golden-ratio sequence; for each, the detectable stars the
camera images (the Rust core's ``Catalog.stars_in_field``: the project's one spatial index and the camera model,
so the field has the sensor's real shape). It returns the mean count and the fraction of pointings with at least
1, 2, 3, 4 stars.

Paper check: the example (M_V = 5, A = 15 deg) gives 6.57 e^5.4 (1 - cos 7.5 deg)/2 = 6.22 stars, which matches
the printed 6.2 for a *circular* 15 deg FOV; a square 15 x 15 deg FOV (as in the eq. (13) example) holds 7.9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.stats import poisson

from startrack.radiometry._checks import invalid, require_in_range, require_int_in_range, require_positive

if TYPE_CHECKING:
    from startrack._core import Camera, Catalog

#: Coefficients of the paper's eq. (7): N(< M) = 6.57 exp(1.08 M).
EQ7_COEFFICIENT = 6.57
EQ7_EXPONENT = 1.08


def sky_fraction_circular(fov_deg: float) -> float:
    """Eq. (6): fraction of the sky in a circular FOV of full angle ``fov_deg`` (0 < fov_deg <= 360)."""
    a = math.radians(require_in_range("fov_deg", fov_deg, 0.0, 360.0, lo_open=True))
    return (1.0 - math.cos(a / 2.0)) / 2.0


def sky_fraction_rectangular(fov_x_deg: float, fov_y_deg: float) -> float:
    """Fraction of the sky in a rectangular FOV of full angles ``fov_x_deg x fov_y_deg`` (each in (0, 180))."""
    a = math.radians(require_in_range("fov_x_deg", fov_x_deg, 0.0, 180.0, lo_open=True, hi_open=True))
    b = math.radians(require_in_range("fov_y_deg", fov_y_deg, 0.0, 180.0, lo_open=True, hi_open=True))
    return 4.0 * math.asin(math.sin(a / 2.0) * math.sin(b / 2.0)) / (4.0 * math.pi)


def stars_brighter_than(mag_v: npt.ArrayLike) -> np.ndarray:
    """Eq. (7): stars on the whole sky brighter than ``mag_v``, ``6.57 exp(1.08 M)``."""
    return EQ7_COEFFICIENT * np.exp(EQ7_EXPONENT * np.asarray(mag_v, dtype=np.float64))


def magnitude_for_sky_count(n_stars: float) -> float:
    """Inverse of eq. (7): the magnitude limit that gives ``n_stars`` on the whole sky."""
    return math.log(require_positive("n_stars", n_stars) / EQ7_COEFFICIENT) / EQ7_EXPONENT


def mean_stars_in_fov(mag_limit: float, fov_deg: float) -> float:
    """Eq. (8): mean number of stars brighter than ``mag_limit`` in a circular FOV of full angle ``fov_deg``."""
    return float(stars_brighter_than(mag_limit)) * sky_fraction_circular(fov_deg)


def poisson_coverage(mean_count: float, at_least: int) -> float:
    """``P(N >= at_least)`` for a Poisson count of mean ``mean_count`` (a uniform-sky estimate of coverage)."""
    m = require_in_range("mean_count", mean_count, 0.0, math.inf, hi_open=True)
    j = require_int_in_range("at_least", at_least, 0, 10**9)
    return float(poisson.sf(j - 1, m)) if j > 0 else 1.0


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors on the sphere (golden-spiral grid), shape ``(n, 3)``.

    Point ``i`` has ``z = 1 - (2 i + 1) / n`` and longitude ``i * pi (3 - sqrt 5)``; each represents ``4 pi / n`` sr.
    The core's lattice (the pattern index's field centres), :func:`startrack._core.fibonacci_sphere_vectors`.
    """
    from startrack._core import fibonacci_sphere_vectors

    return fibonacci_sphere_vectors(require_int_in_range("n", n, 1, 10**8))


@dataclass(frozen=True, eq=False)
class FovStatistics:
    """Star counts in the FOV over a uniform grid of pointings.

    Attributes
    ----------
    counts : numpy.ndarray
        Stars (brighter than the limit) in the FOV at each pointing, int64, shape ``(n_pointings,)``.
    pointings_icrs : numpy.ndarray
        Boresight unit vectors, ICRS, shape ``(n_pointings, 3)``.
    mean : float
        Mean count.
    fraction_at_least : dict[int, float]
        Fraction of pointings with at least 1, 2, 3, 4 stars (keys 1-4).
    """

    counts: np.ndarray
    pointings_icrs: np.ndarray
    mean: float
    fraction_at_least: dict[int, float]

    @property
    def fraction_ge3(self) -> float:
        """Fraction of the sky with at least 3 stars in the FOV."""
        return self.fraction_at_least[3]

    @property
    def fraction_ge4(self) -> float:
        """Fraction of the sky with at least 4 stars in the FOV."""
        return self.fraction_at_least[4]


def fov_pointings(n_pointings: int) -> tuple[np.ndarray, np.ndarray]:
    """The grid of :func:`catalog_fov_statistics`: Fibonacci boresights ``(n, 3)`` (ICRS) and rolls ``(n,)``, rad.

    The roll of pointing ``i`` is ``2 pi frac(i / golden ratio)``, so a rectangular field takes every orientation.
    """
    b = fibonacci_sphere(n_pointings)
    roll = 2.0 * math.pi * ((np.arange(b.shape[0]) * 0.6180339887498949) % 1.0)
    return b, roll


#: Most pointings :func:`catalog_fov_statistics` takes (0.2 deg apart; about 100 bytes each, and one field query).
MAX_POINTINGS = 1_000_000


def catalog_fov_statistics(catalog: Catalog, camera: Camera, *, detectable: npt.ArrayLike | None = None,
                           n_pointings: int = 20000) -> FovStatistics:
    """Mean star count and sky coverage over a dense uniform (Fibonacci) grid of pointings, from a catalog.

    Each pointing is one :meth:`startrack._core.Catalog.stars_in_field` query (the core's spatial index and the
    camera model: exactly the stars the sensor images), so the field is the camera's real shape.

    Parameters
    ----------
    catalog : startrack._core.Catalog
        The onboard catalog.
    camera : startrack._core.Camera
        The camera model (sensor size, focal length, distortion).
    detectable : array_like of bool, shape ``(len(catalog),)``, optional
        Which catalog stars count (e.g. sensor-band electrons >= the minimum detectable signal); default all.
    n_pointings : int
        Number of grid pointings, at most :data:`MAX_POINTINGS` (default 20,000: ~1.4 deg spacing); the roll
        varies per pointing (:func:`fov_pointings`).

    Returns
    -------
    FovStatistics
    """
    from startrack._core import quaternion_from_pointing
    from startrack.catalog import ra_dec_deg

    n = len(catalog)
    if detectable is None:
        mask = np.ones(n, dtype=bool)
    else:
        mask = np.asarray(detectable, dtype=bool)
        if mask.shape != (n,):
            raise invalid("detectable shape", mask.shape, f"({n},), one per catalog star")
    b, roll = fov_pointings(require_int_in_range("n_pointings", n_pointings, 1, MAX_POINTINGS))
    counts = np.zeros(b.shape[0], dtype=np.int64)
    if mask.any():
        mag = catalog.mag_v
        mag_limit = float(np.max(mag[mask]))  # no star fainter than every detectable one can count
        ra_deg, dec_deg = ra_dec_deg(b)
        roll_deg = np.degrees(roll)
        for i in range(b.shape[0]):
            q = quaternion_from_pointing(float(ra_deg[i]), float(dec_deg[i]), float(roll_deg[i]))
            idx = catalog.stars_in_field(camera, q, mag_limit).catalog_index
            counts[i] = int(np.count_nonzero(mask[idx]))
    frac = {j: float(np.mean(counts >= j)) for j in (1, 2, 3, 4)}
    return FovStatistics(counts=counts, pointings_icrs=b, mean=float(counts.mean()), fraction_at_least=frac)
