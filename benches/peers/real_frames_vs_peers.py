"""Image -> attitude on the real frames of ``shared/data/sky-images``: startrack against cedar-solve 0.5.1 and
tetra3rs 0.14.0, each peer in its own environment (``benches/peers/setup_envs.sh``).

Every frame is read once with ``startrack.io.load_image`` (colour -> grey mean) and the same grey pixel array goes
to every tool; the timed call goes from that array to the attitude (star extraction + identification + attitude,
one thread, file decoding excluded):

- startrack: ``startrack.solve.solve_image(array, fov_deg=, fov_max_error_deg=, timeout_s=)``, everything else at
  its defaults: the core's image solver (detection with its local-background retry, the ``max_centroids=100``
  brightest detections passed to the solver (patterns from its 30 brightest, the rest matched in the
  refinement), the crowded-frame retry with isolated detections on no match), the cached 10-30 deg index;
- cedar-solve: ``Tetra3().solve_from_image(PIL image, fov_estimate=, fov_max_error=, solve_timeout=)``, its
  shipped database and extraction defaults;
- tetra3rs: ``extract_centroids(array, threads=1)`` then ``SolverDatabase.solve_from_centroids(...)`` with the
  10-30 deg database of ``generate_from_gaia`` (tetra3rs has no one-call image solver).

Same FOV knowledge for all: the reference FOV across the width as the estimate with a ``--fov-error`` (default
3 %) largest error; the same timeout (``--timeout``, default 10 s). One warm-up, then ``--repeat`` timed runs
(median; once only when the first run took more than 2 s). Scored against ``reference.tsv`` (astrometry.net,
good to about 10 arcsec and 0.05 %): boresight error (arcsec), FOV error (%), roll error (arcsec; the reference
is in tetra3's convention, which startrack and cedar-solve share; tetra3rs's roll is recomputed from its
rotation matrix). Each solved frame also records the FOV the tool reports (``fov_deg``, across the width) beside
the reference's width and height FOV, and for startrack ``fov_y_deg`` (across the height) and ``distortion_k1``.
Output: ``benches/results/solver_real_frames_peers.json``.

Run from the repository root with the project's environment::

    bash benches/peers/setup_envs.sh     # once
    nice .venv/bin/python benches/peers/real_frames_vs_peers.py [--repeat 3] [--timeout 10] [--fov-error 0.03]
"""

from __future__ import annotations

import argparse
import csv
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

from detect_vs_peers import real_frames  # same folder; sys.path[0] is this script's directory
from solver_bench import unit

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def reference(sky: Path) -> dict[str, dict[str, float]]:
    """``reference.tsv`` as {relative file name: {ra_deg, dec_deg, roll_deg, fov_width_deg, fov_height_deg}}."""
    with (sky / "reference.tsv").open() as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    keys = ("ra_deg", "dec_deg", "roll_deg", "fov_width_deg", "fov_height_deg")
    return {r["file"]: {k: float(r[k]) for k in keys} for r in rows}


def run_ours(frames: list[tuple[str, np.ndarray, float, float]], repeat: int, timeout_s: float) -> list[dict]:
    from startrack.solve import default_solver, solve_image

    default_solver()  # index from the cache (or built once) outside the timings
    out = []
    for _, img, fov, err in frames:
        def once() -> dict:
            t = time.perf_counter()
            s = solve_image(img, fov_deg=fov, fov_max_error_deg=err, timeout_s=timeout_s)
            dt = time.perf_counter() - t
            r = s.result
            d = {"solved": r.solved, "status": r.status, "time_s": dt, "detect_s": s.detect_time_s,
                 "solve_s": s.solve_time_s, "centroids": len(s.xy_px)}
            if r.solved:
                d.update(ra_deg=r.ra_deg, dec_deg=r.dec_deg, roll_deg=r.roll_deg, fov_deg=r.fov_x_deg,
                         fov_y_deg=r.fov_y_deg, distortion_k1=r.distortion_k1, matches=r.n_matches)
            d["isolated_retry"] = s.attempt == "isolated"
            return d

        once()  # warm-up
        runs = []
        for k in range(repeat):
            runs.append(once())
            if k == 0 and runs[0]["time_s"] > 2.0:
                break
        d = dict(runs[-1])
        for key in ("time_s", "detect_s", "solve_s"):
            d[key] = float(np.median([r[key] for r in runs]))
        d["times_s"] = [r["time_s"] for r in runs]
        d["solved_runs"] = sum(r["solved"] for r in runs)
        out.append(d)
    return out


def run_peer(name: str, jobs: Path, repeat: int, timeout_s: float) -> tuple[list[dict], dict]:
    py = HERE / f".venv-{name.split('_')[0]}" / "bin" / "python"  # tetra3rs_fast: tetra3rs's environment
    if not py.exists():
        raise SystemExit(f"{py} missing: run benches/peers/setup_envs.sh")
    r = subprocess.run([str(py), str(HERE / "peer_runner.py"), name, "--images", str(jobs), str(repeat),
                        str(timeout_s)], capture_output=True, text=True, timeout=7200)
    if r.returncode != 0:
        raise SystemExit(f"{name} failed:\n{r.stderr[-3000:]}")
    res = json.loads(r.stdout)
    return res["results"], res["info"]


def score(r: dict, ref: dict[str, float]) -> dict:
    """Adds the reference FOVs, and boresight / FOV / roll errors against the reference to a solved result."""
    from startrack import _core

    r["ref_fov_width_deg"], r["ref_fov_height_deg"] = ref["fov_width_deg"], ref["fov_height_deg"]
    if not r["solved"]:
        return r
    vt, vs = unit(ref["ra_deg"], ref["dec_deg"]), unit(r["ra_deg"], r["dec_deg"])
    r["boresight_error_arcsec"] = math.degrees(math.atan2(np.linalg.norm(np.cross(vt, vs)), float(vt @ vs))) * 3600
    r["fov_error_percent"] = abs(r["fov_deg"] / ref["fov_width_deg"] - 1.0) * 100
    if r.get("fov_y_deg") is not None:  # startrack: across the height too
        r["fov_y_error_percent"] = abs(r["fov_y_deg"] / ref["fov_height_deg"] - 1.0) * 100
    roll = r["roll_deg"]
    if "matrix_icrs_to_cam" in r:  # tetra3rs: its own roll convention; ours (= tetra3's) from its matrix
        q = _core.matrix_to_quaternion(np.array(r.pop("matrix_icrs_to_cam")))
        roll = r["roll_tetra3_convention_deg"] = _core.pointing_from_quaternion(q).roll_deg
    r["roll_error_arcsec"] = abs((roll - ref["roll_deg"] + 180.0) % 360.0 - 180.0) * 3600
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=10.0, help="per solve, seconds")
    ap.add_argument("--fov-error", type=float, default=0.03, help="largest FOV error, fraction of the FOV")
    ap.add_argument("--peers", nargs="*", default=["tetra3rs", "tetra3rs_fast", "cedar"])
    ap.add_argument("--output", type=Path, default=ROOT / "benches/results/solver_real_frames_peers.json")
    args = ap.parse_args()
    from startrack.io.images import load_image

    paths = real_frames()
    if not paths:
        raise SystemExit("shared/data/sky-images not found")
    sky = paths[0].parents[1]
    refs = reference(sky)
    names = [str(p.relative_to(sky)) for p in paths]
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for k, (p, name) in enumerate(zip(paths, names, strict=True)):
            img = np.asarray(load_image(p).pixels)
            if img.ndim == 3:
                img = img.mean(axis=2)
            img = np.ascontiguousarray(img)
            fov = refs[name]["fov_width_deg"]
            npy = Path(tmp) / f"frame_{k}.npy"
            np.save(npy, img)
            frames.append((name, img, fov, args.fov_error * fov))
            jobs.append({"npy": str(npy), "fov_deg": fov, "fov_max_error_deg": args.fov_error * fov})
        jobs_path = Path(tmp) / "jobs.json"
        jobs_path.write_text(json.dumps(jobs))
        tools: dict[str, tuple[list[dict], dict]] = {}
        tools["startrack"] = (run_ours(frames, args.repeat, args.timeout), {"solver": "startrack (this tree)"})
        print("startrack done", file=sys.stderr)
        for peer in args.peers:
            tools[peer] = run_peer(peer, jobs_path, args.repeat, args.timeout)
            print(f"{peer} done", file=sys.stderr)

    report: dict = {
        "description": __doc__,
        "settings": {"repeat": args.repeat, "timeout_s": args.timeout, "fov_max_error_fraction": args.fov_error,
                     "pixels": "startrack.io.load_image, colour -> grey mean; same array for every tool"},
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "tools": {},
    }
    for tool, (results, info) in tools.items():
        per = {n: score(r, refs[n]) for n, r in zip(names, results, strict=True)}
        ok = [r for r in per.values() if r["solved"]]
        within = [r for r in ok if r["boresight_error_arcsec"] <= 30 and r["fov_error_percent"] <= 0.1]
        report["tools"][tool] = {
            "info": info,
            "frames": per,
            "solved": len(ok),
            "within_30_arcsec_and_0p1_percent": len(within),
            "median_time_ms": 1e3 * float(np.median([r["time_s"] for r in per.values()])),
            "p90_time_ms": 1e3 * float(np.percentile([r["time_s"] for r in per.values()], 90)),
            "median_time_solved_ms": 1e3 * float(np.median([r["time_s"] for r in ok])) if ok else None,
            "slowest_ms": 1e3 * max(r["time_s"] for r in per.values()),
            "slowest_frame": max(per, key=lambda n: per[n]["time_s"]),
            **{f"median_{k}": (float(np.median([r[k] for r in ok])) if ok else None)
               for k in ("boresight_error_arcsec", "fov_error_percent", "roll_error_arcsec")},
        }
    tl = list(report["tools"])
    report["median_time_ratios"] = {
        f"{tl[0]}_vs_{t}": {k: report["tools"][t][k] / report["tools"][tl[0]][k]
                            for k in ("median_time_ms", "p90_time_ms", "median_time_solved_ms")
                            if report["tools"][t][k] and report["tools"][tl[0]][k]}
        for t in tl[1:]}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")

    print("| frame | " + " | ".join(f"{t} ms / bore \" / FOV % / roll \" / FOV deg" for t in tl) + " |")
    print("|---|" + "---|" * len(tl))
    for n in names:
        cells = []
        for t in tl:
            r = report["tools"][t]["frames"][n]
            if r["solved"]:
                cells.append(f"{1e3 * r['time_s']:.1f} / {r['boresight_error_arcsec']:.1f} / "
                             f"{r['fov_error_percent']:.3f} / {r['roll_error_arcsec']:.0f} / {r['fov_deg']:.4f}")
            else:
                cells.append(f"{1e3 * r['time_s']:.1f} / {r.get('status')}")
        ref = refs[n]
        print(f"| {n.split('/')[-1]} (ref {ref['fov_width_deg']:.4f} x {ref['fov_height_deg']:.4f} deg) | "
              + " | ".join(cells) + " |")
    for t in tl:
        s = report["tools"][t]
        print(f"{t}: solved {s['solved']}/{len(names)}, within 30\"/0.1 %: "
              f"{s['within_30_arcsec_and_0p1_percent']}, median {s['median_time_ms']:.1f} ms", file=sys.stderr)
    print("median time ratios:", json.dumps(report["median_time_ratios"]), file=sys.stderr)
    print(args.output, file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
