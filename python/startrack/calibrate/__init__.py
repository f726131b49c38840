"""Camera calibration from star images (``docs/calibration.md``): the paper's Section VII done from the sky.

:func:`calibrate` identifies every frame lost in space (:func:`startrack.solve.solve_image`), then fits jointly
over all frames the camera model of the Rust core (:class:`startrack._core.Camera`: focal length, principal point,
focal-plane tilt, radial k1/k2, optionally k3 and tangential p1/p2) and one attitude per frame
(:func:`startrack.calibrate.fit.fit_camera`), with outlier rejection, a covariance, and the parameters the stars
do not determine fixed and named. The result writes a camera file every command reads (``--camera FILE.toml``)
and a report (:mod:`startrack.calibrate.report`).

    >>> from startrack.calibrate import calibrate                         # doctest: +SKIP
    >>> cal = calibrate(["a.tiff", "b.tiff", "c.tiff"])                   # doctest: +SKIP
    >>> print(cal.report_text()); cal.save("cam.toml")                    # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from startrack._core import Camera, InvalidParameterError
from startrack.calibrate.fit import (
    DEFAULT_FREE,
    K_SIGMA,
    MAX_CORRELATION,
    MAX_SIGMA_PX,
    PARAMETERS,
    SIGMA_FLOOR_PX,
    CameraFit,
    FrameObservations,
    ParameterEstimate,
    fit_camera,
)
from startrack.calibrate.frames import SolvedFrame, solve_frames
from startrack.camera import CameraDescription, camera_to_toml

__all__ = [
    "DEFAULT_FREE",
    "PARAMETERS",
    "Calibration",
    "CameraFit",
    "FrameObservations",
    "ParameterEstimate",
    "calibrate",
    "description_from_fit",
    "fit_camera",
    "free_parameters",
]


def free_parameters(tangential: bool = False, k3: bool = False, fix: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The fitted parameters: :data:`DEFAULT_FREE`, plus ``p1``, ``p2`` (``tangential``) and ``k3``, minus
    ``fix`` (names as in reports: ``focal_length_px``, ``x0_px``, ``y0_px``, ``principal_point``, ``tilt``,
    ``tilt_x_deg``, ``tilt_y_deg``, ``k1``, ``k2``, ``k3``, ``p1``, ``p2``)."""
    free = list(DEFAULT_FREE) + (["p1", "p2"] if tangential else []) + (["k3"] if k3 else [])
    groups = {"principal_point": ("x0_px", "y0_px"), "tilt": ("tilt_x_rad", "tilt_y_rad"),
              "tilt_x_deg": ("tilt_x_rad",), "tilt_y_deg": ("tilt_y_rad",), "focal_length": ("focal_length_px",)}
    for name in fix:
        targets = groups.get(name, (name,))
        for t in targets:
            if t not in PARAMETERS:
                raise InvalidParameterError(f"unknown parameter to fix: {name} (known: focal_length_px, x0_px, "
                                            "y0_px, principal_point, tilt, tilt_x_deg, tilt_y_deg, k1, k2, k3, p1, p2)")
        free = [p for p in free if p not in targets]
    return tuple(free)


def description_from_fit(start: CameraDescription, cam: Camera, summary: dict[str, Any] | None = None
                         ) -> CameraDescription:
    """The start description with the fitted camera's parameters (the focal length in the start's unit: mm when
    it had ``focal_length_mm``), and ``summary`` (if given) as a ``[calibration]`` section."""
    f = cam.focal_length_px
    focal: dict[str, Any] = ({"focal_length_mm": f * start.pixel_pitch_um * 1e-3, "focal_length_px": None}
                             if start.focal_length_mm is not None and start.pixel_pitch_um is not None
                             else {"focal_length_px": f, "focal_length_mm": None})
    extra = dict(start.extra)
    if summary is not None:
        extra["calibration"] = summary
    return replace(start, **focal, principal_point_px=tuple(cam.principal_point_px), k1=cam.k1, k2=cam.k2,
                   k3=cam.k3, p1=cam.p1, p2=cam.p2, tilt_x_deg=math.degrees(cam.tilt_x_rad),
                   tilt_y_deg=math.degrees(cam.tilt_y_rad), extra=extra, source=None)


@dataclass(frozen=True, eq=False)
class Calibration:
    """The result of :func:`calibrate`: the fit, the calibrated camera description, the start, the frames.

    Attributes
    ----------
    fit : CameraFit
        Parameters with 1-sigma, attitudes, residuals before/after, covariance, correlation, notes.
    camera : CameraDescription
        The calibrated camera (write it with :meth:`save`; its ``[calibration]`` section summarises the fit).
    start : CameraDescription
        The start camera (given, or the pinhole + k1 of the first frame's blind solve).
    frames : list of SolvedFrame
        Each frame's name, size, solution and matched stars.
    """

    fit: CameraFit
    camera: CameraDescription
    start: CameraDescription
    frames: list[SolvedFrame]

    def to_toml(self) -> str:
        return camera_to_toml(self.camera)

    def save(self, path: str | os.PathLike[str], overwrite: bool = False) -> None:
        """Writes the camera file; FileExistsError when it exists and not ``overwrite``."""
        p = Path(path)
        if p.exists() and not overwrite:
            raise FileExistsError(17, "output exists (give overwrite=True / --overwrite to replace it)", str(p))
        p.write_text(self.to_toml(), encoding="utf-8")

    def to_dict(self) -> dict[str, Any]:
        from startrack.calibrate.report import calibration_dict

        return calibration_dict(self)

    def report_text(self) -> str:
        from startrack.calibrate.report import report_text

        return report_text(self)

    def save_figure(self, path: str | os.PathLike[str]) -> None:
        from startrack.calibrate.report import residual_figure

        residual_figure(self, path)


def _start_description(camera: Any) -> CameraDescription | None:
    if camera is None:
        return None
    if isinstance(camera, CameraDescription):
        return camera
    if isinstance(camera, (str, os.PathLike)):
        from startrack.cli.sensor_options import camera_from

        return camera_from(camera)
    raise InvalidParameterError(f"camera must be a CameraDescription, a camera file or None, got "
                                f"{type(camera).__name__}")


def calibrate(frames: Any, camera: Any = None, *, free: tuple[str, ...] | None = None, tangential: bool = False,
              k3: bool = False, fix: tuple[str, ...] = (), epoch_jyear: float | None = None,
              k_sigma: float = K_SIGMA, sigma_floor_px: float = SIGMA_FLOOR_PX, max_sigma_px: float = MAX_SIGMA_PX,
              max_correlation: float = MAX_CORRELATION, max_centroids: int = 100, timeout_s: float | None = 10.0,
              gain_e_per_dn: float | None = None, skip_unsolved: bool = False, rematch: bool = True,
              rematch_mag_limit_v: float | None = None) -> Calibration:
    """Calibrates a camera from star frames.

    Parameters
    ----------
    frames : sequence of (path or 2-D array)
        The frames, one camera, one size (at least one; several at different attitudes determine far more).
    camera : CameraDescription, path, 'default' or None
        The start camera (its sensor, optics and detector sections are kept in the result). None: a pinhole
        centred on the frame with the focal length and k1 of the first frame's blind solve.
    free : tuple of str, optional
        The parameters to fit (names of :data:`PARAMETERS`); default :func:`free_parameters` of ``tangential``,
        ``k3`` and ``fix``.
    epoch_jyear : float, optional
        Observation epoch for the catalog (proper motion), default the shipped catalog's.
    k_sigma, sigma_floor_px, max_sigma_px, max_correlation
        As :func:`startrack.calibrate.fit.fit_camera`.
    max_centroids, timeout_s, gain_e_per_dn
        As :func:`startrack.solve.solve_image`.
    skip_unsolved : bool
        Leave out frames that do not solve (named in the notes) instead of raising.
    rematch : bool
        After the first fit, match each frame's detections again to every catalog star (V <= 9, or
        ``rematch_mag_limit_v``) the fitted camera images, within 5 times the fit's residual RMS (at least 1 px),
        and fit again: more stars, and more of them toward the field edges, where the distortion shows.

    Raises
    ------
    InvalidParameterError
        No frames, a frame that does not solve, too few stars for the parameters, a bad option (named).
    FileNotFoundError
        A frame or camera file that does not exist.
    """
    if isinstance(frames, (str, os.PathLike, np.ndarray)):
        frames = [frames]
    frames = list(frames)
    if not frames:
        raise InvalidParameterError("no frames to calibrate from")
    start = _start_description(camera)
    free = free_parameters(tangential, k3, fix) if free is None else tuple(free)
    skipped: list[str] = []
    solved = solve_frames(frames, None if start is None else start.camera, epoch_jyear=epoch_jyear,
                          max_centroids=max_centroids, timeout_s=timeout_s, gain_e_per_dn=gain_e_per_dn,
                          skip_unsolved=skip_unsolved, skipped=skipped)
    if not solved:
        raise InvalidParameterError(f"none of the {len(frames)} frame(s) solved: {'; '.join(skipped)}")
    if start is None:
        r = solved[0].solution.result
        assert r.focal_length_px is not None
        start = CameraDescription(width_px=solved[0].width_px, height_px=solved[0].height_px,
                                  focal_length_px=float(r.focal_length_px), k1=float(r.distortion_k1 or 0.0))
    opts = {"free": free, "k_sigma": k_sigma, "sigma_floor_px": sigma_floor_px, "max_sigma_px": max_sigma_px,
            "max_correlation": max_correlation}
    fit = fit_camera([s.observations for s in solved], start.camera, **opts)  # type: ignore[arg-type]
    if rematch:
        from startrack.calibrate.frames import rematch as rematch_frame
        from startrack.ranges import catalog_at, deep_catalog

        cat = deep_catalog(epoch_jyear) if rematch_mag_limit_v is None else catalog_at(rematch_mag_limit_v,
                                                                                        epoch_jyear)
        radius = max(1.0, 5.0 * fit.rms_px)
        obs = [rematch_frame(s, fit.camera, q, cat, radius) for s, q in zip(solved, fit.cam_from_icrs_xyzw,
                                                                            strict=True)]
        solved = [replace(s, observations=o) for s, o in zip(solved, obs, strict=True)]
        fit = fit_camera(obs, start.camera, **opts)  # type: ignore[arg-type]
    from startrack.calibrate.report import toml_summary

    if skipped:
        fit = replace(fit, notes=(*fit.notes, f"{len(skipped)} frame(s) did not solve and were left out: "
                                               + "; ".join(skipped)))
    cal = Calibration(fit, description_from_fit(start, fit.camera), start, solved)
    return replace(cal, camera=description_from_fit(start, fit.camera, toml_summary(cal)))

