"""Runs one peer solver on the centroid sets of ``solver_bench.py`` inside the peer's own environment.

``python peer_runner.py tetra3rs|cedar SETS.npz`` prints JSON ``{"info": ..., "results": [...]}`` on stdout, one
result per set: solved, wall-clock time of the solve call (seconds), RA/Dec/roll/FOV (degrees).

``python peer_runner.py tetra3rs|tetra3rs_fast|cedar --images JOBS.json REPEAT TIMEOUT_S`` (used by ``real_frames_vs_peers.py``)
solves whole frames instead: JOBS.json lists ``{"npy": grey frame, "fov_deg": estimate, "fov_max_error_deg": ...}``;
each frame is solved once as a warm-up and then REPEAT times (once if the first timed run took over 2 s), the
timed call going from the pixel array to the attitude (the peer's own star extraction + its solve, one thread).
Results as above, ``time_s`` the median and ``times_s`` every run.

Pixel conventions: our centroids are ``(x, y)`` with the top-left pixel's centre at (0.5, 0.5); tetra3rs takes
``(x, y)`` from the image centre, cedar-solve ``(y, x)`` from the top-left corner with the centre at size / 2.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

import numpy as np

WIDTH, HEIGHT = 1024, 768


def tetra3rs_database():
    """tetra3rs's database for 10-30 deg (built from its bundled Gaia catalog) and its description."""
    import tetra3rs

    t0 = time.perf_counter()
    db = tetra3rs.SolverDatabase.generate_from_gaia(max_fov_deg=30.0, min_fov_deg=10.0, epoch_proper_motion_year=2027.0)
    build = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "db.bin")
        db.save_to_file(path)
        size = os.path.getsize(path)
    info = {"solver": f"tetra3rs {getattr(tetra3rs, '__version__', '0.14.0')}", "build_time_s": build,
            "size_bytes": size, "database": "generate_from_gaia(min_fov_deg=10, max_fov_deg=30)"}
    return db, info


def tetra3rs_result(r, dt: float) -> dict:
    """One tetra3rs solve (``SolveResult`` or ``SolveFailure``) as a JSON-able dict."""
    ok = r is not None and getattr(r, "status", None) == "match_found"
    if not ok:
        return {"solved": False, "time_s": dt, "status": str(getattr(r, "status", None))}
    return {"solved": True, "time_s": dt, "ra_deg": float(r.ra_deg), "dec_deg": float(r.dec_deg),
            "roll_deg": float(r.roll_deg), "fov_deg": float(r.fov_deg),
            "matrix_icrs_to_cam": np.asarray(r.rotation_matrix_icrs_to_camera).tolist()}


def tetra3rs_solver():
    db, info = tetra3rs_database()

    def solve(xy, fov, w, h):
        c = np.column_stack([xy[:, 0] - w / 2.0, xy[:, 1] - h / 2.0])
        t1 = time.perf_counter()
        r = db.solve_from_centroids(c, fov_estimate_deg=fov, image_width=w, image_height=h,
                                    fov_max_error_deg=0.01 * fov if fov else None)
        return tetra3rs_result(r, time.perf_counter() - t1)

    return solve, info


def tetra3rs_image_solver(timeout_s: float, fast: bool = False):
    """Frame -> attitude with tetra3rs: ``extract_centroids`` (defaults, one thread; ``fast``: its single-pass
    ``extract_centroids_fast``, defaults) then ``solve_from_centroids``."""
    import tetra3rs

    db, info = tetra3rs_database()
    extract = tetra3rs.extract_centroids_fast if fast else tetra3rs.extract_centroids
    info["extraction"] = "extract_centroids_fast(image), its defaults" if fast else \
        "extract_centroids(image, threads=1), its defaults"

    def solve(img, fov, fov_err):
        h, w = img.shape
        t1 = time.perf_counter()
        ex = extract(img) if fast else extract(img, threads=1)
        r = db.solve_from_centroids(ex.centroids, fov_estimate_deg=fov, image_width=w, image_height=h,
                                    fov_max_error_deg=fov_err, solve_timeout_ms=int(timeout_s * 1e3))
        return tetra3rs_result(r, time.perf_counter() - t1)

    return solve, info


def cedar_database():
    """cedar-solve's ``Tetra3`` with its shipped database, and its description."""
    import tetra3

    t3 = tetra3.Tetra3()
    info = {"solver": "cedar-solve 0.5.1", "database": "shipped default_database",
            "database_properties": {k: (v if isinstance(v, (int, float, str)) else str(v))
                                    for k, v in (t3.database_properties or {}).items()}}
    return t3, info


CEDAR_STATUS = {1: "match_found", 2: "no_match", 3: "timeout", 4: "cancelled", 5: "too_few"}  # tetra3.MATCH_FOUND...


def cedar_result(r: dict, dt: float) -> dict:
    """One cedar-solve solution dict as a JSON-able dict."""
    if r.get("RA") is None:
        return {"solved": False, "time_s": dt, "status": CEDAR_STATUS.get(r.get("status"), str(r.get("status")))}
    return {"solved": True, "time_s": dt, "ra_deg": float(r["RA"]), "dec_deg": float(r["Dec"]),
            "roll_deg": float(r["Roll"]), "fov_deg": float(r["FOV"])}


def cedar_solver():
    t3, info = cedar_database()

    def solve(xy, fov, w, h):
        yx = np.column_stack([xy[:, 1], xy[:, 0]])
        t1 = time.perf_counter()
        r = t3.solve_from_centroids(yx, (h, w), fov_estimate=fov, fov_max_error=0.01 * fov if fov else None,
                                    solve_timeout=5000)
        return cedar_result(r, time.perf_counter() - t1)

    return solve, info


def cedar_image_solver(timeout_s: float):
    """Frame -> attitude with cedar-solve: ``solve_from_image`` (its ``get_centroids_from_image`` defaults)."""
    from PIL import Image

    t3, info = cedar_database()
    info["extraction"] = "solve_from_image(PIL image of the grey frame), get_centroids_from_image defaults"

    def solve(img, fov, fov_err):
        pil = Image.fromarray(img)  # not timed: the caller would hold a PIL image already
        t1 = time.perf_counter()
        r = t3.solve_from_image(pil, fov_estimate=fov, fov_max_error=fov_err, solve_timeout=timeout_s * 1e3)
        return cedar_result(r, time.perf_counter() - t1)

    return solve, info


def run_images(name: str, jobs_path: str, repeat: int, timeout_s: float) -> dict:
    """The ``--images`` mode (module docs)."""
    if name in ("tetra3rs", "tetra3rs_fast"):
        solve, info = tetra3rs_image_solver(timeout_s, fast=name == "tetra3rs_fast")
    else:
        solve, info = cedar_image_solver(timeout_s)
    results = []
    for job in json.load(open(jobs_path)):
        img = np.load(job["npy"])
        if name == "cedar" and img.dtype not in (np.uint8, np.float32):
            img = img.astype(np.float32)  # Pillow 8 takes 8-bit or float32 grey arrays
        fov, err = float(job["fov_deg"]), float(job["fov_max_error_deg"])
        solve(img, fov, err)  # warm-up
        runs = []
        for k in range(repeat):
            runs.append(solve(img, fov, err))
            if k == 0 and runs[0]["time_s"] > 2.0:
                break
        times = [r["time_s"] for r in runs]
        r = dict(runs[-1])
        r["time_s"] = float(np.median(times))
        r["times_s"] = times
        r["solved_runs"] = sum(x["solved"] for x in runs)
        results.append(r)
    return {"info": info, "results": results}


def main() -> int:
    name, npz = sys.argv[1], sys.argv[2]
    if npz == "--images":
        json.dump(run_images(name, sys.argv[3], int(sys.argv[4]), float(sys.argv[5])), sys.stdout)
        return 0
    solve, info = tetra3rs_solver() if name == "tetra3rs" else cedar_solver()
    sets = np.load(npz)
    xy, count, fov = sets["xy"], sets["count"], sets["fov_deg"]
    results = []
    for t in range(-1, len(fov)):
        tt = max(t, 0)
        r = solve(xy[tt, : count[tt]], float(fov[tt]), WIDTH, HEIGHT)
        if t >= 0:
            results.append(r)
    json.dump({"info": info, "results": results}, sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
