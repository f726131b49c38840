"""Frames -> matched stars: each frame identified lost in space by the image solver (:func:`startrack.solve.solve_image`).

The solver's matches (``result.match_centroid_index`` into ``ImageSolution.xy_px``, ``result.match_hip``) give
each frame's measured centroids and catalog stars; the catalog directions are looked up by HIP in the V <= 9
catalog (:func:`startrack.ranges.deep_catalog`, which holds every star any search range uses) at the epoch asked.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from startrack._core import Camera, Catalog, InvalidParameterError
from startrack.calibrate.fit import FrameObservations
from startrack.ranges import deep_catalog
from startrack.solution import ImageSolution
from startrack.solve import solve_image


@dataclass(frozen=True, eq=False)
class SolvedFrame:
    """A frame as identified: its name, size, the :class:`~startrack.solution.ImageSolution` and the matched stars."""

    name: str
    width_px: int
    height_px: int
    solution: ImageSolution
    observations: FrameObservations


def frame_name(frame: Any, i: int) -> str:
    """A file's name, or ``frame <i>`` for an array."""
    return os.fspath(frame) if isinstance(frame, (str, os.PathLike)) else f"frame {i}"


def observations_from_solution(name: str, sol: ImageSolution, catalog: Catalog) -> FrameObservations:
    """The matched stars of a solved frame: measured centroids and sigmas, catalog directions by HIP."""
    r = sol.result
    ci = np.asarray(r.match_centroid_index, dtype=np.int64)
    hip = np.asarray(r.match_hip, dtype=np.uint32)
    pos = np.searchsorted(catalog.hip, hip)
    pos = np.minimum(pos, len(catalog.hip) - 1)
    found = catalog.hip[pos] == hip
    if not np.all(found):
        raise InvalidParameterError(f"{name}: {int((~found).sum())} matched HIP star(s) are not in the catalog "
                                    f"{catalog.source}")
    q = r.quaternion_xyzw
    assert q is not None
    return FrameObservations(name=name, xy_px=sol.xy_px[ci], sigma_px=sol.sigma_px[ci],
                             v_icrs=catalog.v_icrs[pos], hip=hip, cam_from_icrs_xyzw=q)


def solve_frames(frames: list[Any], camera: Camera | None = None, *, epoch_jyear: float | None = None,
                 max_centroids: int = 100, timeout_s: float | None = 10.0,
                 gain_e_per_dn: float | None = None, skip_unsolved: bool = False,
                 skipped: list[str] | None = None) -> list[SolvedFrame]:
    """Identifies every frame (file names or 2-D arrays) lost in space.

    With a ``camera``, each frame is solved in camera mode, and when that fails, with the camera's FOV +- 10 %
    (a start camera that is only roughly right); without one, blind (the solver's FOV search). Mirrored
    solutions (``parity = -1``) are refused: a calibration is of the image as read. ``skip_unsolved``: leave
    out a frame that does not solve (its name and status appended to ``skipped``) instead of raising.

    Raises
    ------
    InvalidParameterError
        A frame that does not solve (named, with the solver's status), a mirrored frame, or frames of different
        sizes.
    """
    catalog = deep_catalog(epoch_jyear)
    out: list[SolvedFrame] = []
    for i, frame in enumerate(frames):
        name = frame_name(frame, i)
        kw: dict[str, Any] = {"epoch_jyear": epoch_jyear, "max_centroids": max_centroids, "timeout_s": timeout_s,
                              "gain_e_per_dn": gain_e_per_dn, "mirror": False}
        image = frame
        if isinstance(frame, (str, os.PathLike)) and not Path(frame).is_file():
            raise FileNotFoundError(2, "frame not found", os.fspath(frame))
        if camera is not None:
            sol = solve_image(image, camera=camera, **kw)
            if not sol.solved:
                sol = solve_image(image, fov_deg=camera.fov_x_deg, fov_max_error_deg=0.1 * camera.fov_x_deg, **kw)
        else:
            sol = solve_image(image, **kw)
        if not sol.solved and skip_unsolved:
            if skipped is not None:
                skipped.append(f"{name} (status {sol.status})")
            continue
        if not sol.solved:
            why = f", frame {sol.frame_status}" if sol.frame_status != "ok" else ""
            raise InvalidParameterError(f"{name}: did not solve (status {sol.status}{why}); calibrate needs frames "
                                        "that identify lost in space (remove it, or give --camera with a closer "
                                        "start)")
        if out and (sol.width_px, sol.height_px) != (out[0].width_px, out[0].height_px):
            raise InvalidParameterError(f"{name}: {sol.width_px} x {sol.height_px} px, but {out[0].name} is "
                                        f"{out[0].width_px} x {out[0].height_px} px: one camera, one frame size")
        if camera is not None and (sol.width_px, sol.height_px) != (camera.width_px, camera.height_px):
            raise InvalidParameterError(f"{name}: {sol.width_px} x {sol.height_px} px, but the start camera is "
                                        f"{camera.width_px} x {camera.height_px} px")
        out.append(SolvedFrame(name, sol.width_px, sol.height_px, sol, observations_from_solution(name, sol, catalog)))
    return out



def rematch(frame: SolvedFrame, cam: Camera, cam_from_icrs_xyzw: Any, catalog: Catalog, radius_px: float
            ) -> FrameObservations:
    """The frame's detections matched again to every catalog star the camera ``cam`` images at the attitude: a
    detection and a star match when each is the other's nearest and they lie within ``radius_px``, and no other
    catalog star lies within ``2 radius_px`` of the detection (no ambiguous pairs). Used after a first fit, when
    the model is good enough to reach the fainter stars and the field edges the solver's own model did not."""
    from scipy.spatial import cKDTree

    sol = frame.solution
    field = catalog.stars_in_field(cam, cam_from_icrs_xyzw)
    xy_cat = np.asarray(field.pixel_xy, dtype=np.float64).reshape(-1, 2)
    xy_det = np.asarray(sol.xy_px, dtype=np.float64).reshape(-1, 2)
    if len(xy_cat) < 3 or len(xy_det) < 3:
        return frame.observations
    tree_cat, tree_det = cKDTree(xy_cat), cKDTree(xy_det)
    d, j = tree_cat.query(xy_det, k=2)  # nearest two catalog stars of each detection
    _, back = tree_det.query(xy_cat[j[:, 0]])
    ok = (d[:, 0] <= radius_px) & (d[:, 1] > 2.0 * radius_px) & (back == np.arange(len(xy_det)))
    if ok.sum() < frame.observations.n_stars:
        return frame.observations
    ci = np.flatnonzero(ok)
    idx = np.asarray(field.catalog_index)[j[ci, 0]]
    return FrameObservations(name=frame.name, xy_px=xy_det[ci], sigma_px=np.asarray(sol.sigma_px)[ci],
                             v_icrs=catalog.v_icrs[idx], hip=catalog.hip[idx],
                             cam_from_icrs_xyzw=np.asarray(cam_from_icrs_xyzw, dtype=np.float64))
