"""``startrack campaign SPEC.toml``: runs a Monte Carlo campaign (``docs/campaigns.md``) as chunks on Dask (a local
cluster of one worker process per core, or ``--scheduler ADDRESS``), one Parquet file per chunk in ``--out-dir``
(default ``SPEC_STEM.campaign``), skipping the chunks already there, then prints the summary table and writes
``summary.json`` and ``summary.png`` beside them. ``startrack campaign summary DIR``: the table and plot of a
campaign folder (complete or not). A folder of another spec is never replaced without ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("campaign", help="run a Monte Carlo campaign on Dask (SPEC.toml), or 'summary DIR'",
                       description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("spec", metavar="SPEC.toml", help="the campaign spec (or the word 'summary', then DIR)")
    p.add_argument("dir", nargs="?", type=Path, default=None, metavar="DIR", help="with 'summary': the folder")
    p.add_argument("-o", "--out-dir", type=Path, default=None,
                   help="output folder (default SPEC_STEM.campaign beside the current folder)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local cluster: worker processes (default one per core)")
    p.add_argument("--overwrite", action="store_true", help="replace an output folder of another campaign")
    p.add_argument("--no-plot", action="store_true", help="do not write summary.png")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from startrack.campaign import load_spec, plot_summary, run_campaign, summarise_dir
    from startrack.errors import UsageError

    from .progress import progress_for

    if args.spec == "summary" and args.dir is not None:
        out = args.dir
    else:
        if args.dir is not None:
            raise UsageError(f"unexpected argument {args.dir} (only 'summary' takes a folder)")
        if args.workers is not None and args.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {args.workers}")
        spec = load_spec(args.spec)
        out = args.out_dir if args.out_dir is not None else Path(f"{Path(args.spec).stem}.campaign")
        bar = progress_for(args.json, spec.n_chunks)
        res = run_campaign(spec, out, scheduler=args.scheduler, workers=args.workers, overwrite=args.overwrite,
                           progress=bar)
        bar.clear()
        rate = f", {res.trials_per_s:.0f} trials/s" if res.trials_per_s else ""
        print(f"{out}: {len(res.chunks_computed)} chunks computed, {len(res.chunks_skipped)} already done "
              f"({res.trials_computed} trials in {res.wall_time_s:.1f} s on {res.workers} workers{rate})",
              file=sys.stderr)
    s = summarise_dir(out)
    (out / "summary.json").write_text(json.dumps(s.to_dict(), indent=1) + "\n")
    if not args.no_plot and s.records:
        plot_summary(s, out / "summary.png")
    print(json.dumps(s.to_dict(), indent=1) if args.json else s.format_table())
    return 0
