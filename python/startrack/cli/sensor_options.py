"""The sensor options shared by the commands that handle frames (``solve``, ``detect``, ``track``).

``--camera FILE.toml`` describes the camera; its ``[detector] gain_e_per_dn`` is the sensor's gain. ``--gain``
(electrons per DN) gives or overrides it. With a gain, each star's centroid sigma includes its own photon noise;
without one, detection measures the noise from the frame itself (and the solver scales the attitude covariance by
the fit's own residuals), never from a placeholder gain.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from startrack.errors import UsageError


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    """Adds ``--camera FILE.toml`` and ``--gain``."""
    p.add_argument("--camera", type=Path, default=None, metavar="FILE.toml",
                   help="camera description file, or 'default' for the shipped camera (its [detector] "
                        "gain_e_per_dn is used)")
    p.add_argument("--gain", type=float, default=None, metavar="E_PER_DN",
                   help="sensor gain, electrons per DN (default: the camera file's [detector] gain_e_per_dn, else none)")


def camera_from(path: Path | str | None) -> Any:
    """The camera description of a ``--camera`` value: None for None, the shipped default camera for
    ``default``, else the file read by :func:`startrack.camera.load_camera`."""
    if path is None:
        return None
    from startrack.camera import default_camera, load_camera

    return default_camera() if str(path) == "default" else load_camera(path)


def gain_from(args: argparse.Namespace, camera_desc: Any) -> float | None:
    """The gain, e-/DN: ``--gain``, else the camera description's ``[detector] gain_e_per_dn``, else None.

    Raises :class:`~startrack.errors.UsageError` for a gain that is not finite and positive (naming where it came
    from).
    """
    gain = getattr(args, "gain", None)
    where = "--gain"
    if gain is None and camera_desc is not None:
        detector = getattr(camera_desc, "extra", {}).get("detector", {})
        gain = detector.get("gain_e_per_dn") if isinstance(detector, dict) else None
        where = f"{getattr(camera_desc, 'source', None) or 'camera'}: [detector] gain_e_per_dn"
    if gain is None:
        return None
    if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not (math.isfinite(gain) and gain > 0):
        raise UsageError(f"invalid {where} = {gain!r}: must be a finite number > 0 (electrons per DN)")
    return float(gain)
