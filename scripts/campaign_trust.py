"""Reproducible hostile campaigns against the lost-in-space solver (issues 10 and 11).

Issue 10: "never a wrong attitude reported valid". Issue 11: "real-frame failure classes". Three generators, one
trial per seed, and one set of statistics (``docs/trust-campaigns.md``)::

    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py centroids --seed 1 --trials 20000 --jobs 2 \
        --out benches/results/trust_centroids_baseline.json
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py images --seed 1 --trials 1000 --jobs 2 --out ...
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py classes --seed 1 --trials 50 --jobs 2 --out ...
    PYTHONPATH=python .venv/bin/python scripts/campaign_trust.py centroids --replay 1234567   # one trial, verbose

``centroids``
    Hostile centroid lists through ``startrack._core.Solver.solve``: uniform random attitudes (10 % of the trials
    pointed within 3 deg of the Pleiades, 10 % within 3 deg of Mizar, random roll), frame 640x480 / 1024x768 /
    1280x960 / 2048x1536, FOV across the width U(10, 20) deg, catalog stars to V U(5.5, 7.0) with 20-50 % of them
    dropped, Gaussian noise sigma U(0, 1) px, brightness ranks jittered by N(0, U(0, 0.3)) mag, false stars (up to a
    third of the list) at uniform positions and ranks, 0-3 planets at the head of the list, the brightest 30-100
    kept. Optics: the true FOV with a 1 % maximum error (75 %) or the camera (``Camera.from_fov``, 25 %). The
    per-star sigma is given in half the trials.
``images``
    Hostile frames of the default 1024x1024 sensor through ``startrack.solve.solve_image``: FOV U(10, 20) deg
    (focal length changed), 20-50 % of the stars not rendered, false point sources (up to a third of the star
    count), 0-3 planets of 5-50 x the brightest star, Poisson(10) cosmic-ray hits of mean 5000 e- (on top of the
    sensor's own hot pixels), 0-3000 extra single hot pixels of 200-4000 DN. Optics unknown (the default 10-30 deg
    FOV search), estimated (FOV hint within +-3 %, 3 % max error) or known (the camera); the gain given to
    detection in half.
``classes``
    Issue 11 failure classes, blind ``solve_image``: ``cubesat_8bit`` (1280x960 at 17 deg, dark-subtracted 8-bit,
    background clipped at 0 DN, noise ~0.8 DN), ``bad_column`` (a bright or noisy column and a saturated bright star
    with fragments), ``narrow_faint`` (1024x1024 at 4-8 deg with a deep aperture, rendered from the V <= 9 catalog, solved blind),
    ``barrel`` (k1 -0.3 to -0.45 on a 20 deg field) and ``nominal`` (the default camera and sensor). ``--trials`` is
    per class.

The trials, their scoring and the statistics live in ``startrack.campaign`` (``studies.hostile_centroids``,
``studies.hostile_images``, ``studies.trust_classes``, ``scoring``); this script runs them in memory (``--jobs N``
> 1: on a local Dask cluster of N workers) and writes the JSON summary. ``startrack campaign SPEC.toml`` runs the
same trials as a resumable campaign with Parquet output (``docs/campaigns.md``).

Every trial is fixed by its own seed (derived from ``--seed`` and the trial number; the ``seed`` of each record), so
the same ``--seed`` gives the same trials whatever ``--jobs``, and ``--replay SEED`` reruns one (``classes`` needs
``--class`` too). Outcomes can differ between runs only through the solver's wall-clock ``--timeout-s`` (recorded as
status ``timeout``).

GROSS (a wrong or over-confident attitude reported valid): solved and (boresight error > 3 arcmin, or roll error >
0.5 deg, or |error / sigma| >= 5 about any camera axis of the reported covariance). WRONG: solved with a boresight
error > 0.1 deg. The roll error is the twist of ``R_solved R_true^T`` about the camera +Z; error / sigma divides
the rotation vector of ``R_solved R_true^T`` (camera frame) by the square roots of the diagonal of the reported
``covariance_cam_rad2``.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from startrack.campaign import parse_spec, run_trials
from startrack.campaign.scoring import (  # noqa: F401  (re-exported: tests and scripts/star_sigma_study.py)
    GROSS_BORESIGHT_ARCSEC,
    GROSS_ROLL_ARCSEC,
    GROSS_SIGMA_RATIO,
    WRONG_BORESIGHT_ARCSEC,
    attitude_errors,
    is_gross,
    is_wrong,
    mechanism,
    summarise,
    summarise_group,
)
from startrack.campaign.scoring import jsonable as _jsonable
from startrack.campaign.seeds import STREAMS, trial_seed  # noqa: F401
from startrack.campaign.store import git_commit
from startrack.campaign.studies import hostile_centroids, hostile_images, trust_classes
from startrack.campaign.studies.hostile_centroids import make_centroid_trial, run_centroid_trial  # noqa: F401
from startrack.campaign.studies.hostile_images import (  # noqa: F401
    image_match_truth,
    make_image_trial,
    render_scene,
    run_image_trial,
)
from startrack.campaign.studies.trust_classes import CLASSES, make_class_trial, run_class_trial  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
STUDY = {"centroids": "hostile_centroids", "images": "hostile_images", "classes": "trust_classes"}
VARIANTS = {"centroids": hostile_centroids.VARIANT_KEYS, "images": hostile_images.VARIANT_KEYS,
            "classes": trust_classes.VARIANT_KEYS}


def _call(job: tuple[str, Any, float | None]) -> dict[str, Any]:
    cmd, arg, timeout_s = job
    if cmd == "centroids":
        return run_centroid_trial(arg, timeout_s)
    if cmd == "images":
        return run_image_trial(arg, timeout_s)
    return run_class_trial(arg, timeout_s)


def run_campaign(cmd: str, seed: int, trials: int, jobs: int = 1, timeout_s: float | None = 5.0,
                 classes: Sequence[str] = CLASSES, progress: bool = False) -> list[dict[str, Any]]:
    """Every trial record of a campaign, in trial order (the same whatever ``jobs``; ``classes``: class by class)."""
    classes = list(classes)
    params: dict[str, Any] = {"timeout_s": timeout_s if timeout_s is not None else 1e9}
    n = trials
    if cmd == "classes":
        params["classes"] = classes
        n = trials * len(classes)
    spec = parse_spec({"study": STUDY[cmd], "trials": n, "base_seed": seed, "chunk_size": 64 if cmd == "centroids"
                       else 8, "params": params}, f"campaign_trust {cmd}")
    t0 = time.perf_counter()

    def report(done: int, total: int, label: str) -> None:
        if progress and total >= 10 and done % max(1, total // 10) == 0:
            print(f"  {cmd}: {done}/{total} {label}, {time.perf_counter() - t0:.0f} s", file=sys.stderr)

    recs = run_trials(spec, "inprocess" if jobs <= 1 else None, jobs, report)
    if cmd == "classes":  # the campaign interleaves the classes; this report lists them class by class
        recs.sort(key=lambda r: (classes.index(r["variant"]["class"]), r["trial"]))
    for i, r in enumerate(recs):
        r["trial"] = i
    return recs


def _replay_cmd(cmd: str) -> Callable[[dict[str, Any]], str]:
    def f(r: dict[str, Any]) -> str:
        extra = f" --class {r['variant']['class']}" if cmd == "classes" else ""
        return f"scripts/campaign_trust.py {cmd}{extra} --replay {r['seed']}"
    return f


def build_report(cmd: str, recs: list[dict[str, Any]], args: dict[str, Any], wall_s: float) -> dict[str, Any]:
    return _jsonable({
        "campaign": cmd,
        "args": args,
        "commit": git_commit(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "wall_time_s": wall_s,
        "wall_time_per_trial_ms": wall_s / len(recs) * 1e3 if recs else None,
        "definitions": {
            "gross": "solved and (boresight > 180 arcsec or roll > 1800 arcsec or |error/sigma| >= 5 on any "
                     "camera axis of covariance_cam_rad2)",
            "wrong": "solved and boresight > 360 arcsec",
            "error_over_sigma": "rotvec(R_solved R_true^T) (camera frame) / sqrt(diag(covariance_cam_rad2)), x y roll",
        },
        "summary": summarise(recs, VARIANTS[cmd], _replay_cmd(cmd)),
    })


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("campaign", choices=("centroids", "images", "classes"))
    ap.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    ap.add_argument("--trials", type=int, default=100, help="trials (per class for 'classes')")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="JSON summary file")
    ap.add_argument("--records", type=Path, default=None, help="every trial record, JSON lines (.gz: gzipped)")
    ap.add_argument("--timeout-s", type=float, default=5.0, help="solver wall-clock budget per solve, s")
    ap.add_argument("--replay", type=int, default=None, metavar="SEED", help="run the one trial of this seed")
    ap.add_argument("--class", dest="cls", choices=CLASSES, default=None,
                    help="'classes': the class of --replay, or run only this class")
    a = ap.parse_args(argv)
    if a.replay is not None:
        if a.campaign == "classes" and a.cls is None:
            ap.error("--replay with 'classes' needs --class")
        arg: Any = (a.cls, a.replay) if a.campaign == "classes" else a.replay
        r = _call((a.campaign, arg, a.timeout_s))
        r["gross"] = is_gross(r)
        r["wrong"] = is_wrong(r)
        print(json.dumps(_jsonable(r), indent=1))
        return 0
    classes = (a.cls,) if a.cls else CLASSES
    t0 = time.perf_counter()
    recs = run_campaign(a.campaign, a.seed, a.trials, a.jobs, a.timeout_s, classes, progress=True)
    wall = time.perf_counter() - t0
    args = {"seed": a.seed, "trials": a.trials, "jobs": a.jobs, "timeout_s": a.timeout_s,
            "classes": list(classes) if a.campaign == "classes" else None}
    rep = build_report(a.campaign, recs, args, wall)
    s = rep["summary"]["all"]
    print(f"{a.campaign}: {s['trials']} trials, solved {s['solved']}, gross {s['gross']}, wrong {s['wrong']}, "
          f"{wall:.1f} s wall ({rep['wall_time_per_trial_ms']:.2f} ms/trial with {a.jobs} job(s))", file=sys.stderr)
    text = json.dumps(rep, indent=1) + "\n"
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
        print(a.out, file=sys.stderr)
    else:
        print(text)
    if a.records:
        opener = gzip.open if a.records.suffix == ".gz" else open
        with opener(a.records, "wt") as fh:
            for r in recs:
                fh.write(json.dumps(_jsonable(r)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
