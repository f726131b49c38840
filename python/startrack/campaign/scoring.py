"""Scoring of attitude trials against the truth, and the statistics of a campaign (issues 10 and 11).

GROSS (a wrong or over-confident attitude reported valid): solved and (boresight error > 3 arcmin, or roll error >
0.5 deg, or |error / sigma| >= 5 about any camera axis of the reported covariance). WRONG: solved with a boresight
error > 0.1 deg. The roll error is the twist of ``R_solved R_true^T`` about the camera +Z; error / sigma divides
the rotation vector of ``R_solved R_true^T`` (camera frame) by the square roots of the diagonal of the reported
``covariance_cam_rad2``. Records are plain dicts (one per trial, as the studies return them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

ARCSEC_PER_RAD = 180.0 / math.pi * 3600.0

#: GROSS thresholds (issue 10).
GROSS_BORESIGHT_ARCSEC = 180.0
GROSS_ROLL_ARCSEC = 0.5 * 3600.0
GROSS_SIGMA_RATIO = 5.0
#: WRONG: boresight error beyond 0.1 deg.
WRONG_BORESIGHT_ARCSEC = 0.1 * 3600.0
WORST_LISTED = 20


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle between two directions, rad (the core's atan2 form, :func:`startrack.catalog.angle_between_deg`)."""
    from startrack.catalog import angle_between_deg

    return math.radians(float(angle_between_deg(a, b)))


def attitude_errors(q_true_xyzw: Sequence[float] | np.ndarray, q_solved_xyzw: Sequence[float] | np.ndarray,
                    covariance_cam_rad2: np.ndarray | None) -> dict[str, Any]:
    """Boresight and roll errors (arcsec), the rotation error vector in the camera frame (arcsec) and the errors
    over the reported 1-sigma per camera axis (and the Mahalanobis chi^2 of the 3-vector).

    The roll error is the twist of the error rotation about the camera boresight (swing-twist decomposition), not
    a difference of the roll angles of the two pointings: those are measured from north at each boresight, and
    near a celestial pole a small boresight error changes them by degrees.

    The rotation error is ``R_err = R_solved R_true^T`` (both cam_from_icrs): it maps true camera-frame directions
    onto the solved ones, so its rotation vector is in the camera frame like the covariance.
    """
    rt, rs = Rotation.from_quat(q_true_xyzw), Rotation.from_quat(q_solved_xyzw)
    bt, bs = rt.as_matrix()[2], rs.as_matrix()[2]  # boresight in ICRS: R^T e_z = third row of R
    d = (rs * rt.inv()).as_rotvec()
    qe = (rs * rt.inv()).as_quat()  # x y z w
    twist = 2.0 * math.atan2(abs(qe[2]), abs(qe[3]))  # swing-twist: the rotation about the camera +Z, [0, pi]
    twist = min(twist, 2 * math.pi - twist)
    out: dict[str, Any] = {
        "boresight_error_arcsec": _angle(bt, bs) * ARCSEC_PER_RAD,
        "roll_error_arcsec": twist * ARCSEC_PER_RAD,
        "rotation_error_cam_arcsec": (d * ARCSEC_PER_RAD).tolist(),
        "sigma_cam_arcsec": None,
        "error_over_sigma": None,
        "mahalanobis_chi2": None,
    }
    if covariance_cam_rad2 is not None:
        c = np.asarray(covariance_cam_rad2, dtype=np.float64)
        s = np.sqrt(np.diag(c))
        out["sigma_cam_arcsec"] = (s * ARCSEC_PER_RAD).tolist()
        with np.errstate(divide="ignore", invalid="ignore"):
            out["error_over_sigma"] = (d / s).tolist()
        try:
            out["mahalanobis_chi2"] = float(d @ np.linalg.solve(c, d))
        except np.linalg.LinAlgError:
            pass
    return out


def is_gross(rec: dict[str, Any]) -> bool:
    """GROSS: solved and (boresight > 3 arcmin, or roll > 0.5 deg, or |error/sigma| >= 5 on any axis)."""
    if not rec.get("solved"):
        return False
    if rec["boresight_error_arcsec"] > GROSS_BORESIGHT_ARCSEC or rec["roll_error_arcsec"] > GROSS_ROLL_ARCSEC:
        return True
    eos = rec.get("error_over_sigma")
    if eos is None:
        return True  # a solution without a covariance cannot be trusted
    return any((not math.isfinite(e)) or abs(e) >= GROSS_SIGMA_RATIO for e in eos)


def is_wrong(rec: dict[str, Any]) -> bool:
    """WRONG: solved with a boresight error > 0.1 deg."""
    return bool(rec.get("solved")) and rec["boresight_error_arcsec"] > WRONG_BORESIGHT_ARCSEC


def _finite(a: Iterable[float | None]) -> list[float]:
    return [float(x) for x in a if x is not None and math.isfinite(x)]


def _pct(a: Sequence[float], p: float) -> float | None:
    return float(np.percentile(a, p)) if len(a) else None


def _sigma_stats(rows: list[list[float]]) -> dict[str, Any]:
    if not rows:
        return {"n": 0, "rms_x_y_roll": None, "fraction_within_3_sigma_x_y_roll": None}
    a = np.abs(np.array(rows, dtype=np.float64))
    a = np.where(np.isfinite(a), a, np.inf)
    with np.errstate(over="ignore", invalid="ignore"):
        rms = np.sqrt(np.mean(a**2, axis=0))
    return {"n": len(rows), "rms_x_y_roll": [float(x) if math.isfinite(x) else None for x in rms],
            "fraction_within_3_sigma_x_y_roll": np.mean(a < 3.0, axis=0).tolist()}


def summarise_group(recs: list[dict[str, Any]], replay: Callable[[dict[str, Any]], str] | None = None,
                    worst: int = WORST_LISTED) -> dict[str, Any]:
    """The statistics of one group of trial records (see the module docs for GROSS and WRONG)."""
    n = len(recs)
    solved = [r for r in recs if r.get("solved")]
    gross = [r for r in solved if is_gross(r)]
    ok = [r for r in solved if not is_gross(r)]
    status: dict[str, int] = {}
    for r in recs:
        status[r["status"]] = status.get(r["status"], 0) + 1
    times = _finite(r.get("time_s") for r in recs)
    gross_sorted = sorted(gross, key=lambda r: (-r["boresight_error_arcsec"], -_max_abs_eos(r)))
    out: dict[str, Any] = {
        "trials": n,
        "solved": len(solved),
        "success_rate": len(solved) / n if n else None,
        "gross": len(gross),
        "gross_rate_of_solved": len(gross) / len(solved) if solved else None,
        "wrong": sum(1 for r in solved if is_wrong(r)),
        "gross_by_reason": _gross_reasons(gross),
        "gross_by_mechanism": _gross_mechanisms(gross),
        "status": dict(sorted(status.items())),
        "error_over_sigma_solved_not_gross": _sigma_stats([r["error_over_sigma"] for r in ok
                                                           if r.get("error_over_sigma") is not None]),
        "error_over_sigma_all_solved": _sigma_stats([r["error_over_sigma"] for r in solved
                                                     if r.get("error_over_sigma") is not None]),
        "boresight_error_arcsec_solved_not_gross": {"median": _pct([r["boresight_error_arcsec"] for r in ok], 50),
                                                    "p99": _pct([r["boresight_error_arcsec"] for r in ok], 99)},
        "time_ms": {"median": _pct([t * 1e3 for t in times], 50), "p99": _pct([t * 1e3 for t in times], 99),
                    "max": max(times) * 1e3 if times else None},
        "worst_gross": [_brief(r, replay) for r in gross_sorted[:worst]],
    }
    return out


def _max_abs_eos(r: dict[str, Any]) -> float:
    e = r.get("error_over_sigma")
    if not e:
        return math.inf
    return max(abs(x) if math.isfinite(x) else math.inf for x in e)


def _gross_reasons(gross: list[dict[str, Any]]) -> dict[str, int]:
    c = {"boresight_gt_3arcmin": 0, "roll_gt_0p5deg": 0, "sigma_ratio_ge_5_only": 0}
    for r in gross:
        b = r["boresight_error_arcsec"] > GROSS_BORESIGHT_ARCSEC
        ro = r["roll_error_arcsec"] > GROSS_ROLL_ARCSEC
        c["boresight_gt_3arcmin"] += b
        c["roll_gt_0p5deg"] += ro
        c["sigma_ratio_ge_5_only"] += (not b) and (not ro)
    return c


def mechanism(r: dict[str, Any]) -> str:
    """What the matches of a solved trial really were: ``all_matches_right`` or the '+'-joined kinds of the wrong
    ones (``false_star``, ``planet``, ``other_star``, ``hot_pixel``, ``cosmic_hit``, ``false_source``, ...)."""
    mt = r.get("match_truth")
    if not mt:
        return "unknown"
    bad = sorted(k for k, v in mt.items() if k != "right_star" and v > 0)
    return "+".join(bad) if bad else "all_matches_right"


def _gross_mechanisms(gross: list[dict[str, Any]]) -> dict[str, int]:
    c: dict[str, int] = {}
    for r in gross:
        m = mechanism(r)
        c[m] = c.get(m, 0) + 1
    return dict(sorted(c.items(), key=lambda kv: -kv[1]))


def _brief(r: dict[str, Any], replay: Callable[[dict[str, Any]], str] | None) -> dict[str, Any]:
    keys = ("seed", "trial", "variant", "params", "status", "boresight_error_arcsec", "roll_error_arcsec",
            "error_over_sigma", "sigma_cam_arcsec", "n_matches", "false_match_probability", "match_truth",
            "wrong_matches", "fov_x_deg_solved")
    d = {k: r.get(k) for k in keys if k in r}
    d["mechanism"] = mechanism(r)
    if replay is not None:
        d["replay"] = replay(r)
    return d


def summarise(recs: list[dict[str, Any]], variant_keys: Sequence[str],
              replay: Callable[[dict[str, Any]], str] | None = None) -> dict[str, Any]:
    """Overall statistics plus one group per value of each variant key (marginal, not crossed)."""
    out: dict[str, Any] = {"all": summarise_group(recs, replay), "by_variant": {}}
    for k in variant_keys:
        vals = sorted({str(r["variant"][k]) for r in recs})
        out["by_variant"][k] = {v: summarise_group([r for r in recs if str(r["variant"][k]) == v], replay, worst=5)
                                for v in vals}
    return out


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars and arrays as Python numbers and lists, non-finite floats as None (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x

