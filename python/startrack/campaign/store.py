"""The output folder of a campaign: ``campaign.json`` (the spec and its hash) and one Parquet file per chunk,
``chunk-NNNNNN.parquet``, each holding its trials' rows and, in the Parquet key-value metadata under
``startrack.campaign``, the spec, the chunk, the versions (startrack, numpy, pyarrow, dask, Python, git commit) and
the run that computed it.

A chunk file is written to a temporary name and renamed, so a file under the final name is complete; it is taken
as done (skipped on a rerun) only if its metadata names the same spec hash and chunk and it holds the chunk's rows.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from startrack.campaign.spec import CampaignSpec, parse_spec
from startrack.errors import UsageError

META_KEY = b"startrack.campaign"
SPEC_FILE = "campaign.json"


def chunk_path(out_dir: Path, k: int) -> Path:
    return out_dir / f"chunk-{k:06d}.parquet"


@cache
def versions() -> dict[str, str | None]:
    """Versions of what computed the results (the git commit of the source tree, if it is a git checkout)."""
    import numpy

    import startrack

    try:
        import dask

        dask_version: str | None = dask.__version__
    except ImportError:
        dask_version = None
    return {"startrack": startrack.__version__, "numpy": numpy.__version__, "pyarrow": pa.__version__,
            "dask": dask_version, "python": platform.python_version(), "git_commit": git_commit()}


def git_commit() -> str | None:
    """`git describe` of the source tree this package runs from, if it is a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        r = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=12"],
                           capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None


def prepare_out_dir(out_dir: Path, spec: CampaignSpec, overwrite: bool = False) -> None:
    """Creates ``out_dir`` for ``spec``, or checks it holds the same spec (a resume). Another spec's folder, or a
    non-empty folder that is no campaign's, is a :class:`~startrack.errors.UsageError` unless ``overwrite`` (then
    the other campaign's chunk files and summary are removed; files that are no campaign's are left)."""
    f = out_dir / SPEC_FILE
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"campaign output {out_dir} exists and is not a folder")
    if f.exists():
        try:
            old = json.loads(f.read_text())["spec_hash"]
        except (OSError, ValueError, KeyError, TypeError):
            old = None
        if old != spec.spec_hash:
            if not overwrite:
                raise UsageError(f"campaign output {out_dir} holds another campaign (spec hash {old}, this one "
                                 f"{spec.spec_hash}): use another --out-dir, or --overwrite to replace it")
            for p in list(out_dir.glob("chunk-*.parquet")) + [out_dir / "summary.json", out_dir / "summary.png"]:
                p.unlink(missing_ok=True)
    elif out_dir.exists() and any(out_dir.iterdir()) and not overwrite:
        raise UsageError(f"campaign output {out_dir} is a non-empty folder that is no campaign's "
                         f"(no {SPEC_FILE}): use another --out-dir, or --overwrite to write into it")
    out_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"spec_hash": spec.spec_hash, "spec": spec.to_dict(), "versions": versions()}, indent=1)
    tmp = f.with_name(f".{SPEC_FILE}.tmp")
    tmp.write_text(text + "\n")
    os.replace(tmp, f)


def write_chunk(out_dir: Path, spec: CampaignSpec, k: int, table: pa.Table, run_id: str, host: str | None) -> Path:
    """Writes chunk ``k`` atomically, with the campaign metadata."""
    meta = {"spec_hash": spec.spec_hash, "spec": spec.to_dict(), "chunk": k,
            "first_trial": spec.chunk_trials(k).start, "n_trials": len(spec.chunk_trials(k)),
            "versions": versions(), "run_id": run_id, "worker": host}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), META_KEY: json.dumps(meta).encode()})
    path = chunk_path(out_dir, k)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def chunk_meta(path: Path) -> dict[str, Any] | None:
    """The campaign metadata of a chunk file (with its row count as ``rows``), or None if unreadable."""
    try:
        md = pq.read_metadata(path)
        raw = (md.metadata or {}).get(META_KEY)
        if raw is None:
            return None
        meta = json.loads(raw)
    except (OSError, ValueError, pa.ArrowException):
        return None
    meta["rows"] = md.num_rows
    return meta if isinstance(meta, dict) else None


def chunk_done(out_dir: Path, spec: CampaignSpec, k: int) -> bool:
    """Whether chunk ``k`` of ``spec`` is complete on disk (see the module docs)."""
    m = chunk_meta(chunk_path(out_dir, k))
    return (m is not None and m.get("spec_hash") == spec.spec_hash and m.get("chunk") == k
            and m.get("rows") == len(spec.chunk_trials(k)))


def read_spec(out_dir: Path) -> CampaignSpec:
    """The spec of a campaign folder."""
    f = out_dir / SPEC_FILE
    try:
        d = json.loads(f.read_text())["spec"]
    except FileNotFoundError:
        raise UsageError(f"{out_dir} is not a campaign folder (no {SPEC_FILE})") from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise UsageError(f"{f}: unreadable campaign file ({e})") from None
    return parse_spec(d, str(f))


def read_records(out_dir: Path) -> tuple[CampaignSpec, list[dict[str, Any]], list[int]]:
    """The spec, every complete chunk's records (trial order) and the missing chunks."""
    from startrack.campaign.records import from_table

    spec = read_spec(out_dir)
    recs: list[dict[str, Any]] = []
    missing = []
    for k in range(spec.n_chunks):
        if chunk_done(out_dir, spec, k):
            recs += from_table(pq.read_table(chunk_path(out_dir, k)))
        else:
            missing.append(k)
    return spec, recs, missing


def host_name() -> str:
    """This process, as a chunk's metadata names the worker that computed it."""
    return f"{platform.node()}:{os.getpid()}"
