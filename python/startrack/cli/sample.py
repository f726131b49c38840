"""``startrack sample -o FILE``: writes the shipped real sky frame (``startrack/data/sample/orion2.jpg``, a 507 x 507
JPEG about 10.2 deg across; provenance in the NOTICE beside it) to ``FILE``, so that ``startrack solve FILE`` and
the README's examples run on a fresh install. An existing file is never replaced without ``--overwrite``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

#: The shipped sample frame.
SAMPLE_FRAME = Path(__file__).resolve().parent.parent / "data" / "sample" / "orion2.jpg"


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("sample", help="write the shipped real sky frame (orion2.jpg, 10 deg) to a file to try")
    p.add_argument("-o", "--output", type=Path, default=Path("orion2.jpg"), metavar="FILE",
                   help="where to write it (default ./orion2.jpg)")
    p.add_argument("--overwrite", "--force", action="store_true", help="replace an existing file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from startrack.errors import UsageError

    out: Path = args.output
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; not overwritten (--overwrite replaces it)")
    if out.is_dir():
        raise UsageError(f"{out} is a folder")
    shutil.copyfile(SAMPLE_FRAME, out)
    print(f"{out}: real sky frame, 507 x 507 px, about 10.2 deg across (cedar-solve's orion2.jpg); try "
          f"`startrack solve {out}`")
    return 0
