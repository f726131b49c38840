"""Running a campaign: its chunks as tasks on a Dask cluster, each chunk's rows written to its Parquet file as it
arrives, the chunks already on disk skipped.

Algorithm: chunk ``k`` holds trials ``k * chunk_size ..``; a task computes one chunk on a worker (the study's
``run_trial`` for each trial, then one Arrow table) and returns it; the client writes it (so workers need no shared
file system). Trial ``i``'s record depends only on (study, params, base seed, ``i``), so the files are the same
whatever the number of workers or the order the chunks finish in (wall-clock fields aside: ``time_s``, and a
solver ``timeout`` status under a heavily loaded worker).

Where it runs: ``scheduler=None`` starts a ``dask.distributed.LocalCluster`` (one worker process per core, one
thread each); an address (``tcp://host:8786``) or a ``distributed.Client`` uses a running cluster (``dask
scheduler`` + ``dask worker``, dask-jobqueue, dask-kubernetes: whatever serves a scheduler address), whose workers
must import the same startrack; ``scheduler="inprocess"`` runs the chunks here, one after another (no Dask).
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from startrack.campaign import store
from startrack.campaign.spec import CampaignSpec, parse_spec
from startrack.errors import UsageError

ProgressFn = Callable[[int, int, str], None]


@dataclass
class CampaignResult:
    """What a run did: the chunks it computed and those it found done, the trials it computed and its wall time."""

    out_dir: Path
    spec: CampaignSpec
    chunks_computed: list[int] = field(default_factory=list)
    chunks_skipped: list[int] = field(default_factory=list)
    trials_computed: int = 0
    wall_time_s: float = 0.0
    workers: int = 0

    @property
    def trials_per_s(self) -> float | None:
        return self.trials_computed / self.wall_time_s if self.trials_computed and self.wall_time_s > 0 else None


def compute_chunk(spec_dict: dict[str, Any], k: int) -> list[dict[str, Any]]:
    """The records of chunk ``k`` (runs on a worker): ``trial`` (the campaign's trial index) first."""
    spec = parse_spec(spec_dict, "<task>")
    run = spec.study_def.module.run_trial
    return [{"trial": i, **run(spec.base_seed, i, spec.params)} for i in spec.chunk_trials(k)]


def chunk_table(spec_dict: dict[str, Any], k: int) -> tuple[int, Any, str]:
    """Chunk ``k`` as an Arrow table (runs on a worker), with the worker's name."""
    from startrack.campaign.records import to_table

    return k, to_table(compute_chunk(spec_dict, k)), store.host_name()


@contextmanager
def _executor(scheduler: Any, workers: int | None) -> Iterator[tuple[Callable[..., Iterator[Any]], int]]:
    """``(map_unordered(fn, spec_dict, ks), n_workers)`` on the cluster asked for (see the module docs)."""
    if scheduler == "inprocess":
        def local_map(fn: Callable[..., Any], spec_dict: dict[str, Any], ks: Sequence[int]) -> Iterator[Any]:
            for k in ks:
                yield fn(spec_dict, k)
        yield local_map, 1
        return
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise UsageError("campaigns on Dask need dask[distributed]: pip install 'dask[distributed]'") from None
    import logging

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", worker_dashboard_address=":0",
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    elif isinstance(scheduler, Client):
        client = scheduler
    else:
        try:
            client = Client(str(scheduler), timeout=30)
        except (OSError, TimeoutError) as e:
            raise UsageError(f"cannot reach the Dask scheduler {scheduler}: {e}") from None

    def dask_map(fn: Callable[..., Any], spec_dict: dict[str, Any], ks: Sequence[int]) -> Iterator[Any]:
        futs = client.map(fn, [spec_dict] * len(ks), list(ks), pure=False)
        for fut in as_completed(futs):
            yield fut.result()
            fut.release()

    try:
        yield dask_map, n if cluster is not None else len(client.scheduler_info().get("workers", {}))
    finally:
        if scheduler is None or not isinstance(scheduler, Client):
            client.close()
        if cluster is not None:
            cluster.close()


def run_campaign(spec: CampaignSpec, out_dir: str | Path, scheduler: Any = None, workers: int | None = None,
                 overwrite: bool = False, progress: ProgressFn | None = None) -> CampaignResult:
    """Runs the chunks of ``spec`` not yet in ``out_dir`` and writes each as ``chunk-NNNNNN.parquet``.

    ``scheduler``: None (a local cluster of ``workers`` processes, default one per core), a scheduler address or a
    ``distributed.Client``, or ``"inprocess"``. An ``out_dir`` of another spec is refused unless ``overwrite``.
    ``progress(done, total, label)`` is called as chunks finish.
    """
    out = Path(out_dir)
    store.prepare_out_dir(out, spec, overwrite)
    res = CampaignResult(out, spec)
    todo: list[int] = []
    for k in range(spec.n_chunks):
        (res.chunks_skipped if store.chunk_done(out, spec, k) else todo).append(k)
    run_id = uuid.uuid4().hex[:12]
    total = spec.n_chunks
    done = len(res.chunks_skipped)
    if progress:
        progress(done, total, "chunks")
    t0 = time.perf_counter()
    if todo:
        with _executor(scheduler, workers) as (map_unordered, n_workers):
            res.workers = n_workers
            t0 = time.perf_counter()  # the cluster's start is not the campaign's throughput
            for k, table, host in map_unordered(chunk_table, spec.to_dict(), todo):
                store.write_chunk(out, spec, k, table, run_id, host)
                res.chunks_computed.append(k)
                res.trials_computed += table.num_rows
                done += 1
                if progress:
                    progress(done, total, "chunks")
    res.wall_time_s = time.perf_counter() - t0
    res.chunks_computed.sort()
    return res


def run_trials(spec: CampaignSpec, scheduler: Any = "inprocess", workers: int | None = None,
               progress: ProgressFn | None = None) -> list[dict[str, Any]]:
    """Every record of ``spec`` in trial order, in memory (no files): the scripts' campaigns."""
    chunks: dict[int, list[dict[str, Any]]] = {}
    with _executor(scheduler, workers) as (map_unordered, _):
        for recs in map_unordered(compute_chunk, spec.to_dict(), range(spec.n_chunks)):
            chunks[recs[0]["trial"] // spec.chunk_size] = recs
            if progress:
                progress(len(chunks), spec.n_chunks, "chunks")
    return [r for k in sorted(chunks) for r in chunks[k]]
