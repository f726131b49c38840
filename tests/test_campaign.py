"""Monte Carlo campaigns on Dask (issue 16, ``docs/campaigns.md``): a real ``dask scheduler`` with two ``dask
worker`` processes gives the same rows as an in-process run of the same spec; an interrupted campaign resumes
without redoing its finished chunks; bad specs and foreign output folders are one clear error."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("dask.distributed")
pq = pytest.importorskip("pyarrow.parquet")

from startrack.campaign import parse_spec, run_campaign, store, summarise_dir  # noqa: E402
from startrack.campaign.studies import TIMING_KEYS  # noqa: E402
from startrack.cli.main import main  # noqa: E402
from startrack.errors import CampaignSpecError, UsageError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEC = {"study": "hostile_centroids", "trials": 40, "base_seed": 5, "chunk_size": 10}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A ``dask scheduler`` and two ``dask worker --nthreads 1`` processes on localhost, torn down after."""
    from dask.distributed import Client

    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads",
                                           "1", "--no-dashboard", "--host", "127.0.0.1"], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(addr, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _rows(out: Path) -> list[dict]:
    """Every chunk's rows, wall-clock columns left out."""
    spec = store.read_spec(out)
    rows: list[dict] = []
    for k in range(spec.n_chunks):
        t = pq.read_table(store.chunk_path(out, k))
        rows += t.drop_columns([c for c in TIMING_KEYS if c in t.column_names]).to_pylist()
    return rows


def test_cluster_run_equals_local_run_and_resumes(scheduler: str, tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    local = run_campaign(spec, tmp_path / "local", scheduler="inprocess")
    assert local.chunks_computed == [0, 1, 2, 3] and local.trials_computed == 40
    dist = run_campaign(spec, tmp_path / "dist", scheduler=scheduler)
    assert dist.chunks_computed == [0, 1, 2, 3] and dist.workers == 2
    a, b = _rows(tmp_path / "local"), _rows(tmp_path / "dist")
    assert len(a) == 40 and [r["trial"] for r in a] == list(range(40))
    assert a == b
    assert sum(r["solved"] for r in a) >= 20  # hostile, but most solve: the rows hold real outcomes
    hosts = {store.chunk_meta(store.chunk_path(tmp_path / "dist", k))["worker"] for k in range(4)}
    assert len(hosts) >= 1 and all(h for h in hosts)
    meta = store.chunk_meta(store.chunk_path(tmp_path / "dist", 0))
    assert meta["spec"]["study"] == "hostile_centroids" and meta["spec_hash"] == spec.spec_hash
    assert meta["versions"]["startrack"] and meta["versions"]["numpy"] and meta["n_trials"] == 10

    # Interrupted: chunk 2 lost, chunk 3 truncated (a partial write). Only those two are recomputed, to the same rows.
    out = tmp_path / "dist"
    before = {k: store.chunk_path(out, k).stat().st_mtime_ns for k in range(4)}
    run_ids = {k: store.chunk_meta(store.chunk_path(out, k))["run_id"] for k in range(4)}
    store.chunk_path(out, 2).unlink()
    p3 = store.chunk_path(out, 3)
    p3.write_bytes(p3.read_bytes()[:200])
    again = run_campaign(spec, out, scheduler=scheduler)
    assert again.chunks_computed == [2, 3] and again.chunks_skipped == [0, 1]
    for k in (0, 1):
        assert store.chunk_path(out, k).stat().st_mtime_ns == before[k]
        assert store.chunk_meta(store.chunk_path(out, k))["run_id"] == run_ids[k]
    new_ids = {store.chunk_meta(store.chunk_path(out, k))["run_id"] for k in (2, 3)}
    assert len(new_ids) == 1 and new_ids.isdisjoint(run_ids.values())
    assert _rows(out) == a
    # A complete campaign reruns nothing.
    assert run_campaign(spec, out, scheduler=scheduler).chunks_computed == []


def test_summary_counts_the_rows(tmp_path: Path) -> None:
    spec = parse_spec({**SPEC, "trials": 24, "chunk_size": 8})
    run_campaign(spec, tmp_path / "c", scheduler="inprocess")
    store.chunk_path(tmp_path / "c", 1).unlink()
    s = summarise_dir(tmp_path / "c")
    assert s.trials == 16 and s.missing_chunks == [1]
    rows = {r["group"]: r for r in s.rows}
    recs = s.records
    assert rows["all"]["trials"] == 16 and rows["all"]["solved"] == sum(r["solved"] for r in recs)
    assert rows["all"]["success_rate"] == pytest.approx(rows["all"]["solved"] / 16)
    assert sum(rows[g]["trials"] for g in rows if g.startswith("optics=")) == 16
    assert "eos_rms_roll" in s.format_table().splitlines()[1]


def test_centroid_crlb_study_is_near_the_bound(tmp_path: Path) -> None:
    """The fit of a bright star of a 1 px PSF is within 30 % of the Cramer-Rao bound (docs/centroid-study.md: 1.03)."""
    spec = parse_spec({"study": "centroid_crlb", "trials": 600, "base_seed": 1, "chunk_size": 300,
                       "params": {"psf_sigma_px": [1.0], "read_noise_e": [0.0], "photoelectrons": [1e4, 1e5],
                                  "estimators": ["fit"]}})
    run_campaign(spec, tmp_path / "c", scheduler="inprocess")
    (row,) = summarise_dir(tmp_path / "c").rows
    assert row["trials"] == 600 and row["measured_rate"] == 1.0
    assert 0.8 < row["error_over_crlb_rms_x"] < 1.3 and 0.8 < row["error_over_crlb_rms_y"] < 1.3


def _spec_file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,field", [
    ('trials = 10\nbase_seed = 1\n', "study"),
    ('study = "nope"\ntrials = 10\nbase_seed = 1\n', "study"),
    ('study = "hostile_centroids"\ntrials = -5\nbase_seed = 1\n', "trials"),
    ('study = "hostile_centroids"\nbase_seed = 1\n', "trials"),
    ('study = "hostile_centroids"\ntrials = 10\n', "base_seed"),
    ('study = "hostile_centroids"\ntrials = 10\nbase_seed = 1\nchunk_size = 0\n', "chunk_size"),
    ('study = "hostile_centroids"\ntrials = 10\nbase_seed = 1\ntrails = 3\n', "trails"),
    ('study = "hostile_centroids"\ntrials = 10\nbase_seed = 1\n[params]\nfov_deg = [20.0, 10.0]\n', "params.fov_deg"),
    ('study = "hostile_centroids"\ntrials = 10\nbase_seed = 1\n[params]\nwarp = 1\n', "params.warp"),
    ('study = "trust_classes"\ntrials = 10\nbase_seed = 1\n[params]\nclasses = ["x"]\n', "params.classes"),
    ('study = "hostile_centroids"\ntrials = 10\nbase_seed = 1\n[params]\ntimeout_s = "5"\n', "params.timeout_s"),
    ('study = "hostile_centroids"\ntrials = = 10\n', "not valid TOML"),
])
def test_bad_specs_name_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str) -> None:
    from startrack.campaign import load_spec

    p = _spec_file(tmp_path, text)
    with pytest.raises(CampaignSpecError, match=field.replace(".", r"\.").replace("[", r"\[")):
        load_spec(p)
    assert main(["campaign", str(p), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("startrack: error: campaign spec") and field in err[0]
    assert not (tmp_path / "out").exists()


def test_another_specs_folder_is_not_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = _spec_file(tmp_path, 'study = "hostile_centroids"\ntrials = 4\nbase_seed = 1\nchunk_size = 2\n')
    out = tmp_path / "out"
    assert main(["campaign", str(a), "-o", str(out), "--workers", "1", "--no-plot", "--scheduler", "inprocess"]) == 0
    assert "all" in capsys.readouterr().out
    b = tmp_path / "b.toml"
    b.write_text('study = "hostile_centroids"\ntrials = 4\nbase_seed = 2\nchunk_size = 2\n')
    assert main(["campaign", str(b), "-o", str(out), "--scheduler", "inprocess"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another campaign" in err[0] and "--overwrite" in err[0]
    assert store.read_spec(out).base_seed == 1
    with pytest.raises(UsageError):
        run_campaign(parse_spec({**SPEC, "base_seed": 2}), out, scheduler="inprocess")
    assert main(["campaign", str(b), "-o", str(out), "--overwrite", "--no-plot", "--scheduler", "inprocess"]) == 0
    assert store.read_spec(out).base_seed == 2
    assert main(["campaign", "summary", str(out), "--json"]) == 0
    assert '"trials": 4' in capsys.readouterr().out
