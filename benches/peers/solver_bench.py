"""Side-by-side lost-in-space benchmark: startrack vs cedar-solve 0.5.1 and tetra3rs 0.14.0 on identical centroids.

Run from the repository root with the project's environment (peers run in their own, made by
``benches/peers/setup_envs.sh``)::

    nice .venv/bin/python benches/peers/solver_bench.py --trials 1000 --false 2 10
    nice .venv/bin/python benches/peers/solver_bench.py --trials 10000 --false 2 10 --only-ours

Centroid sets: a uniformly random attitude, FOV uniform in 10-20 deg across a 1024x768 frame (centred pinhole),
the catalog stars imaged there (startrack's shipped Hipparcos V <= 7.5 catalog, J2027) brightest first, Gaussian
noise with sigma uniform in 0.1-0.3 px per set, ``F`` false stars at uniform positions and uniform ranks, the 30
brightest centroids kept. Every solver gets the same centroids and the same FOV knowledge: the true FOV as the
estimate, with a 1 % maximum error. Times are wall-clock around each solver's Python call (one process at a time,
after a warm-up solve), so each includes its own binding overhead; startrack's core time is reported too.
A solution is wrong when its boresight is more than 0.1 deg from the truth. For startrack, error / reported 1-sigma
(attitude about camera x, y, roll; FOV from ``fov_x_sigma_deg``) checks its uncertainty. Results: ``benches/results/``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
WIDTH, HEIGHT = 1024, 768


def make_sets(n: int, n_false: int, seed: int) -> dict[str, np.ndarray]:
    from startrack import _core
    from startrack.catalog import load_catalog

    cat = load_catalog()
    rng = np.random.default_rng(seed)
    xy = np.full((n, 30, 2), np.nan)
    count = np.zeros(n, dtype=np.int64)
    fov = rng.uniform(10.0, 20.0, n)
    q = Rotation.random(n, random_state=rng).as_quat()
    noise = rng.uniform(0.1, 0.3, n)
    for t in range(n):
        cam = _core.Camera.from_fov(WIDTH, HEIGHT, float(fov[t]))
        stars = cat.stars_in_field(cam, q[t])
        k = min(len(stars), 30 - n_false)
        p = stars.pixel_xy[:k] + rng.normal(0.0, noise[t], size=(k, 2))
        for _ in range(n_false):
            r = int(rng.integers(0, len(p) + 1))
            p = np.insert(p, r, [rng.uniform(0, WIDTH), rng.uniform(0, HEIGHT)], axis=0)
        count[t] = len(p)
        xy[t, : len(p)] = p
    return {"xy": xy, "count": count, "fov_deg": fov, "q_xyzw": q, "noise_px": noise}


def run_ours(sets: dict[str, np.ndarray]) -> tuple[list[dict], dict]:
    from startrack import _core
    from startrack.catalog import load_catalog

    cat = load_catalog()
    t0 = time.perf_counter()
    index = _core.PatternIndex.build(cat, 10.0, 30.0)
    build_s = time.perf_counter() - t0
    solver = _core.Solver(cat, index)
    out = []
    n = len(sets["fov_deg"])
    for t in range(-1, n):
        tt = max(t, 0)
        xy = sets["xy"][tt, : sets["count"][tt]]
        fov = float(sets["fov_deg"][tt])
        t1 = time.perf_counter()
        r = solver.solve(xy, width_px=WIDTH, height_px=HEIGHT, fov_estimate_deg=fov, fov_max_error_deg=0.01 * fov)
        dt = time.perf_counter() - t1
        if t < 0:
            continue  # warm-up
        d = {"solved": r.solved, "time_s": dt, "core_time_s": r.solve_time_s}
        if r.solved:
            d.update(ra_deg=r.ra_deg, dec_deg=r.dec_deg, roll_deg=r.roll_deg, fov_deg=r.fov_x_deg,
                     q_xyzw=r.quaternion_xyzw.tolist(), cov=r.covariance_cam_rad2.tolist(),
                     fov_sigma_deg=r.fov_x_sigma_deg)
        out.append(d)
    return out, {"build_time_s": build_s, "size_bytes": index.file_size_bytes, "patterns": len(index)}


def run_peer(name: str, npz: Path) -> tuple[list[dict], dict]:
    py = HERE / f".venv-{name}" / "bin" / "python"
    if not py.exists():
        raise SystemExit(f"{py} missing: run benches/peers/setup_envs.sh")
    res = json.loads(subprocess.run([str(py), str(HERE / "peer_runner.py"), name, str(npz)], check=True,
                                    capture_output=True, text=True).stdout)
    return res["results"], res["info"]


def unit(ra_deg: float, dec_deg: float) -> np.ndarray:
    a, d = math.radians(ra_deg), math.radians(dec_deg)
    return np.array([math.cos(d) * math.cos(a), math.cos(d) * math.sin(a), math.sin(d)])


def summarise(results: list[dict], sets: dict[str, np.ndarray]) -> dict:
    from startrack import _core

    n = len(results)
    times = np.array([r["time_s"] for r in results]) * 1e3
    bore, roll, fov_err, wrong, solved = [], [], [], 0, 0
    chi, fov_chi = [], []
    for t, r in enumerate(results):
        if not r["solved"]:
            continue
        p = _core.pointing_from_quaternion(sets["q_xyzw"][t])
        vt, vs = unit(p.ra_deg, p.dec_deg), unit(r["ra_deg"], r["dec_deg"])
        e = math.atan2(np.linalg.norm(np.cross(vt, vs)), float(np.dot(vt, vs)))
        if e > math.radians(0.1):
            wrong += 1
            continue
        solved += 1
        bore.append(math.degrees(e) * 3600)
        roll_deg = r["roll_deg"]
        if "matrix_icrs_to_cam" in r:
            # tetra3rs reports roll in another convention; ours from its rotation matrix (same camera axes).
            roll_deg = _core.pointing_from_quaternion(_core.matrix_to_quaternion(np.array(r["matrix_icrs_to_cam"]))).roll_deg
        roll.append(abs((roll_deg - p.roll_deg + 180.0) % 360.0 - 180.0) * 3600)
        fov_err.append(abs(r["fov_deg"] / sets["fov_deg"][t] - 1) * 100)
        if "cov" in r:
            d = (Rotation.from_quat(r["q_xyzw"]) * Rotation.from_quat(sets["q_xyzw"][t]).inv()).as_rotvec()
            s = np.sqrt(np.diag(np.array(r["cov"])))
            chi.append((d / s).tolist())
        if r.get("fov_sigma_deg"):
            fov_chi.append((r["fov_deg"] - sets["fov_deg"][t]) / r["fov_sigma_deg"])

    def q(a: list[float] | np.ndarray, p: float) -> float | None:
        return float(np.percentile(a, p)) if len(a) else None

    out = {
        "trials": n,
        "solved": solved,
        "wrong": wrong,
        "failed": n - solved - wrong,
        "time_ms": {"median": q(times, 50), "p99": q(times, 99), "max": float(times.max()) if n else None},
        "boresight_error_arcsec": {"median": q(bore, 50), "p99": q(bore, 99)},
        "roll_error_arcsec": {"median": q(roll, 50), "p99": q(roll, 99)},
        "fov_error_percent": {"median": q(fov_err, 50), "p99": q(fov_err, 99)},
    }
    if "core_time_s" in (results[0] if results else {}):
        ct = np.array([r["core_time_s"] for r in results]) * 1e3
        out["core_time_ms"] = {"median": q(ct, 50), "p99": q(ct, 99), "max": float(ct.max())}
    if chi:
        c = np.abs(np.array(chi))
        out["error_over_sigma"] = {
            "rms_x_y_roll": np.sqrt(np.mean(c**2, axis=0)).tolist(),
            "fraction_within_3_sigma_x_y_roll": np.mean(c < 3, axis=0).tolist(),
        }
    if fov_chi:
        f = np.abs(np.array(fov_chi))
        out["fov_error_over_sigma"] = {"n": len(f), "rms": float(np.sqrt(np.mean(f**2))),
                                       "fraction_within_3_sigma": float(np.mean(f < 3))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--false", type=int, nargs="+", default=[2, 10])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--only-ours", action="store_true")
    ap.add_argument("--peers", nargs="+", default=["tetra3rs", "cedar"])
    ap.add_argument("--output", type=Path, default=None)
    args = ap.parse_args()
    report: dict = {
        "description": __doc__,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "runs": [],
    }
    with tempfile.TemporaryDirectory() as tmp:
        for nf in args.false:
            sets = make_sets(args.trials, nf, args.seed + nf)
            npz = Path(tmp) / f"sets_{nf}.npz"
            np.savez(npz, **sets)
            run: dict = {"false_stars": nf, "solvers": {}}
            res, info = run_ours(sets)
            run["solvers"]["startrack"] = {"index": info, **summarise(res, sets)}
            print(f"false={nf} startrack: {json.dumps(run['solvers']['startrack'])}", file=sys.stderr)
            if not args.only_ours:
                for peer in args.peers:
                    res, info = run_peer(peer, npz)
                    run["solvers"][peer] = {"index": info, **summarise(res, sets)}
                    print(f"false={nf} {peer}: {json.dumps(run['solvers'][peer])}", file=sys.stderr)
            report["runs"].append(run)
    name = "solver_ours_only.json" if args.only_ours else "solver_peers.json"
    out = args.output or (ROOT / "benches" / "results" / name)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
