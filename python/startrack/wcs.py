"""FITS WCS of a solved frame: :func:`wcs_header` (TAN, or TAN-SIP fitted to the camera model's distortion; a
mirrored solve's header mapping the image's own pixels) and :func:`solved_camera`, the camera model of a solution
without a given camera. Needs astropy (imported on use); touches no file (the CLI writes the header).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from startrack._core import Camera, SolveResult, north_east_icrs_deg
from startrack.camera import as_camera
from startrack.errors import UsageError

if TYPE_CHECKING:
    from astropy.io.fits import Header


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
    cam = as_camera(camera)
    if cam is None:
        cam = solved_camera(result, width_px, height_px)
    cx, cy = cam.principal_point_px
    rot = Rotation.from_quat(q)  # cam_from_icrs
    north, east = north_east_icrs_deg(float(ra), float(dec))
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



def solved_camera(result: SolveResult, width_px: int, height_px: int) -> Camera:
    """The camera model of a solution without a given camera: a pinhole centred on the frame with the solved
    focal length and, in FOV mode, the fitted radial ``distortion_k1``."""
    f = result.focal_length_px
    if f is None:
        raise UsageError(f"no camera model for an unsolved frame (status {result.status})")
    return Camera(int(width_px), int(height_px), float(f), principal_point_px=(width_px / 2.0, height_px / 2.0),
                  k1=float(result.distortion_k1 or 0.0))
