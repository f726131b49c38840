"""Campaign throughput on this machine (issue 16): hostile centroid trials on a local Dask cluster of 1 and of 2
worker processes (one thread each), trials/s, the 2-vs-1 ratio, and the projected wall time of 10^6 trials with
2 workers. Writes ``benches/results/campaign_scaling.json``. A benchmark, not a test; on a shared machine the
numbers move with the other load (``load_average`` is recorded)::

    nice .venv/bin/python benches/campaign_scaling.py [--trials 6000] [--chunk-size 500]

Each run is a fresh campaign folder; the cluster's start-up is excluded (``CampaignResult.wall_time_s`` starts when
the workers are up), the workers' first-trial warm-up (catalog, solver index) is included.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

from startrack.campaign import parse_spec, run_campaign
from startrack.campaign.store import versions

ROOT = Path(__file__).resolve().parents[1]


def measure(trials: int, chunk_size: int, workers: int, seed: int) -> dict[str, float]:
    spec = parse_spec({"study": "hostile_centroids", "trials": trials, "base_seed": seed, "chunk_size": chunk_size})
    with tempfile.TemporaryDirectory() as d:
        res = run_campaign(spec, Path(d) / "c", workers=workers)
    return {"workers": workers, "trials": res.trials_computed, "wall_time_s": res.wall_time_s,
            "trials_per_s": res.trials_per_s or 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--trials", type=int, default=6000)
    ap.add_argument("--chunk-size", type=int, default=500)
    ap.add_argument("--out", type=Path, default=ROOT / "benches/results/campaign_scaling.json")
    a = ap.parse_args()
    load0 = os.getloadavg()
    one = measure(a.trials, a.chunk_size, 1, 101)
    two = measure(a.trials, a.chunk_size, 2, 101)
    ratio = two["trials_per_s"] / one["trials_per_s"]
    projected_s = 1e6 / two["trials_per_s"]
    out = {"study": "hostile_centroids", "trials_per_run": a.trials, "chunk_size": a.chunk_size,
           "one_worker": one, "two_workers": two, "speedup_2_vs_1": ratio,
           "projected_1e6_trials_2_workers_s": projected_s, "projected_1e6_trials_2_workers_h": projected_s / 3600,
           "goals": {"speedup_2_vs_1": ">= 1.8", "projected_1e6_trials_h": "< 1"},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "load_average_before": load0, "load_average_after": os.getloadavg()},
           "versions": versions(),
           "caveat": "shared 2-core machine: other jobs ran at the same time (see load_average); run with nice"}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"1 worker {one['trials_per_s']:.0f} trials/s, 2 workers {two['trials_per_s']:.0f} trials/s, "
          f"ratio {ratio:.2f}; 10^6 trials on 2 workers: {projected_s / 60:.1f} min (load {load0[0]:.1f})")
    print(a.out)


if __name__ == "__main__":
    main()
