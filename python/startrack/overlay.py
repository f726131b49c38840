"""The overlay of a solution (``startrack solve --overlay``): which marks a solved or unsolved frame gets
(identified, unmatched and predicted stars, the title and legend). Drawing and the PNG file are
:mod:`startrack.io.overlay`'s.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import numpy.typing as npt

from startrack._core import Catalog
from startrack.camera import as_camera
from startrack.ranges import catalog_for_fov
from startrack.solution import ImageSolution
from startrack.wcs import solved_camera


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
        cam = as_camera(camera) or solved_camera(res, solution.width_px, solution.height_px)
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
