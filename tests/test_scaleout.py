"""Chunks as a public, pure API and campaigns on an executor (issue 16): a campaign run on two
worker processes is bit-identical (summary, history, envelopes) to the same campaign run in one
process, for two chunk sizes; run_chunk writes nothing and equals the serial run's chunk."""

from __future__ import annotations

import json
import textwrap

import pandas as pd
import pytest

from taichi_launch.batch import run as camp
from taichi_launch.batch.config import load_campaign
from taichi_launch.errors import InputError

TEXT = """
[campaign]
members = {members}
chunk_size = {chunk}
seed = 16
[turbulence]
model = "milspec"
seed = "per_member"
[simulation]
duration_s = 1.0
[initial]
velocity_mps = [50.0, 0.0, 0.0]
[outputs]
history_members = [0, 3, 7, 10]
[dispersions]
k_sigma = {{ dist = "normal_clipped", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }}
"""
TABLES = ("summary.parquet", "history.parquet", "envelopes.parquet")


def _campaign(tmp_path, members=12, chunk=5, extra=""):
    p = tmp_path / f"c{members}_{chunk}.toml"
    p.write_text(textwrap.dedent(TEXT.format(members=members, chunk=chunk)) + extra)
    return load_campaign(p)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    d = tmp_path_factory.mktemp("serial")
    c = _campaign(d)
    camp.run_campaign(c, d / "out", backend="numpy", build_report=False)
    return c, d / "out"


def test_run_chunk_is_pure_and_equals_the_serial_runs_chunk(serial, tmp_path):
    c, out = serial
    before = sorted(p.name for p in tmp_path.iterdir())
    res = camp.run_chunk(c, 1, backend="numpy")
    assert res.index == 1 and res.members == (5, 10)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    pd.testing.assert_frame_equal(res.summary, pd.read_parquet(camp.chunk_file(out, "summary", 1)))
    pd.testing.assert_frame_equal(res.envelopes, pd.read_parquet(camp.chunk_file(out, "envelopes", 1)))
    assert res.timings["wall_s"] > 0
    with pytest.raises(ValueError, match="chunk 3"):
        camp.run_chunk(c, 3, backend="numpy")


@pytest.mark.slow
@pytest.mark.parametrize("chunk", [5, 2])
def test_two_worker_processes_are_bit_identical_to_one(serial, tmp_path, chunk):
    _, out = serial
    c = _campaign(tmp_path, chunk=chunk)
    with camp.local_executor(2, "numpy", "cpu") as ex:
        run = camp.run_campaign(c, tmp_path / "par", backend="numpy", build_report=False, executor=ex)
    assert run.chunks_run == len(c.chunks())
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "par" / name), pd.read_parquet(out / name))
    m = json.loads((tmp_path / "par" / "manifest.json").read_text())
    assert sorted(int(k) for k in m["chunks"]) == list(range(len(c.chunks())))  # every chunk recorded
    assert all(r["wall_s"] > 0 for r in m["chunks"].values()) and m["wall_s_chunks"] > 0


def test_a_stopping_rule_refuses_an_executor(tmp_path):
    rule = '\n[stopping]\nquantity = "alpha_max"\nquantile = 0.9\nrelative_width = 0.1\nmin_members = 100\n'
    c = _campaign(tmp_path, extra=rule)
    with pytest.raises(InputError, match="stopping"):
        camp.run_campaign(c, tmp_path / "x", backend="numpy", executor=object())


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


@pytest.mark.slow
def test_dask_local_cluster_is_bit_identical_and_survives_a_killed_worker(serial, tmp_path, dask_client):
    import os
    import signal
    import threading

    _, out = serial
    c = _campaign(tmp_path, chunk=2)
    ex = dask_client.get_executor()
    run = camp.run_campaign(c, tmp_path / "dask", backend="numpy", build_report=False, executor=ex)
    assert run.chunks_run == 6
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "dask" / name), pd.read_parquet(out / name))
    # a real SIGKILL of one worker process while its chunks run: Dask runs them elsewhere
    # (the serial run's members, a chunk each: ~0.5 s of numpy per chunk)
    c6 = _campaign(tmp_path, members=12, chunk=1, extra="")
    pids = list(dask_client.run(os.getpid).values())
    seen = {}

    def kill_after_two_chunks():  # mid-campaign: two chunks saved, ten still to come
        first = tmp_path / "kill" / "chunks" / "summary"
        while not (first.is_dir() and len(list(first.glob("part-*.parquet"))) >= 2):
            threading.Event().wait(0.01)
        seen["saved"] = len(list(first.glob("part-*.parquet")))
        os.kill(pids[0], signal.SIGKILL)

    killer = threading.Thread(target=kill_after_two_chunks, daemon=True)
    killer.start()
    got = camp.run_campaign(c6, tmp_path / "kill", backend="numpy", build_report=False,
                            executor=dask_client.get_executor())  # fmt: skip
    killer.join(5)
    assert 2 <= seen["saved"] < 12  # killed while chunks were still running
    assert pids[0] not in dask_client.run(os.getpid).values()  # that worker did die (and was replaced)
    assert got.chunks_run == 12
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "kill" / name), pd.read_parquet(out / name))
