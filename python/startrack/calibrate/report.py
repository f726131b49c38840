"""The calibration report: parameter table with 1-sigma, stars per frame, residual RMS before and after, the notes
(what was fixed and why), a JSON document, and the figure of residual vectors across the focal plane."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from startrack._core import pointing_from_quaternion

if TYPE_CHECKING:
    from startrack.calibrate import Calibration


def toml_summary(cal: Calibration) -> dict[str, Any]:
    """The ``[calibration]`` section of the written camera file: 1-sigma of each fitted parameter, what was fixed,
    the frames and the residual RMS."""
    f = cal.fit
    return {
        "frames": len(cal.frames),
        "stars_used": int(sum(int(m.sum()) for m in f.used)),
        "rms_px": f.rms_px,
        "rms_before_px": f.rms_before_px,
        "sigma": {p.name: p.sigma for p in f.parameters if not p.fixed},
        "fixed": [p.name for p in f.parameters if p.fixed],
        "notes": list(f.notes),
    }


def calibration_dict(cal: Calibration) -> dict[str, Any]:
    """A JSON-ready document of the calibration (``startrack calibrate --json``)."""
    f = cal.fit
    frames = []
    for s, q, used, r, rb in zip(cal.frames, f.cam_from_icrs_xyzw, f.used, f.residual_px, f.residual_before_px,
                                 strict=True):
        p = pointing_from_quaternion(q)
        frames.append({
            "file": s.name, "stars_matched": int(len(used)), "stars_used": int(used.sum()),
            "rms_px": _rms(r[used]), "rms_before_px": _rms(rb[used]),
            "cam_from_icrs_xyzw": np.asarray(q).tolist(), "ra_deg": p.ra_deg, "dec_deg": p.dec_deg,
            "roll_deg": p.roll_deg,
        })
    return {
        "parameters": [{"name": p.name, "value": p.value, "sigma": p.sigma, "start": p.start, "fixed": p.fixed,
                        "reason": p.reason} for p in f.parameters],
        "fov_x_deg": cal.camera.fov_x_deg, "fov_y_deg": cal.camera.fov_y_deg,
        "rms_px": f.rms_px, "rms_before_px": f.rms_before_px, "sigma0": f.sigma0,
        "condition_number": f.condition_number, "free": list(f.free),
        "correlation": f.correlation.tolist(), "notes": list(f.notes), "frames": frames,
    }


def _rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if len(r) else float("nan")


def report_text(cal: Calibration) -> str:
    """The report as text (what ``startrack calibrate`` prints)."""
    f = cal.fit
    lines = [f"camera calibration from {len(cal.frames)} frame(s), {cal.camera.width_px} x {cal.camera.height_px} px",
             "", f"{'parameter':<16} {'value':>16} {'1-sigma':>12} {'start':>14}  status"]
    for p in f.parameters:
        status = f"fixed: {p.reason}" if p.fixed else "fitted"
        sig = "-" if p.fixed else f"{p.sigma:.3g}"
        lines.append(f"{p.name:<16} {p.value:>16.8g} {sig:>12} {p.start:>14.8g}  {status}")
    lines += ["", f"field of view {cal.camera.fov_x_deg:.5f} x {cal.camera.fov_y_deg:.5f} deg; residual RMS "
              f"{f.rms_before_px:.4f} px before (start camera, attitudes refitted), {f.rms_px:.4f} px after; "
              f"sigma0 {f.sigma0:.3f}; condition number {f.condition_number:.3g}", "",
              f"{'frame':<50} {'matched':>7} {'used':>5} {'rms before':>11} {'rms after':>10}"]
    d = calibration_dict(cal)
    for fr in d["frames"]:
        name = os.path.basename(fr["file"])
        lines.append(f"{name:<50} {fr['stars_matched']:>7} {fr['stars_used']:>5} {fr['rms_before_px']:>9.4f}px "
                     f"{fr['rms_px']:>8.4f}px")
    if f.free:
        names = list(f.free)
        c = np.abs(f.correlation - np.eye(len(names)))
        k = np.unravel_index(int(np.nanargmax(c)), c.shape) if len(names) > 1 else (0, 0)
        if len(names) > 1:
            lines += ["", f"largest correlation between camera parameters: {names[k[0]]} / {names[k[1]]} "
                          f"{f.correlation[k]:+.4f}"]
    if f.notes:
        lines += ["", *[f"note: {n}" for n in f.notes]]
    return "\n".join(lines) + "\n"


def residual_figure(cal: Calibration, path: str | os.PathLike[str]) -> None:
    """PNG: residual vectors (model - measured, magnified) across the focal plane, before and after."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = cal.fit
    w, h = cal.camera.width_px, cal.camera.height_px
    xy = np.concatenate([s.observations.xy_px for s in cal.frames])
    used = np.concatenate(f.used)
    before = np.concatenate(f.residual_before_px)
    after = np.concatenate(f.residual_px)
    longest = float(np.nanpercentile(np.linalg.norm(before[used], axis=1), 95)) if used.any() else 1.0
    scale = 0.08 * max(w, h) / max(longest, 1e-9)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2 * h / w + 1.0), sharex=True, sharey=True)
    for ax, r, title, rms in ((axes[0], before, "before (start camera)", f.rms_before_px),
                              (axes[1], after, "after (calibrated)", f.rms_px)):
        ax.quiver(xy[used, 0], xy[used, 1], r[used, 0], r[used, 1], angles="xy", scale_units="xy",
                  scale=1.0 / scale, width=0.003, color="tab:blue")
        if (~used).any():
            ax.plot(xy[~used, 0], xy[~used, 1], "x", color="tab:red", ms=5, label="rejected")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_aspect("equal")
        ax.set_title(f"{title}: RMS {rms:.3f} px")
        ax.set_xlabel("x (column), px")
    axes[0].set_ylabel("y (row), px")
    fig.suptitle(f"residual vectors (model - measured) x {scale:.0f}, {len(cal.frames)} frame(s), "
                 f"{int(used.sum())} stars")
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)
