"""Campaign runs end to end (issue 5): chunks, kill and resume, refusal, replay, report numbers.

The kill test kills a real `taichi-launch campaign` process (SIGKILL) after some chunks are on
disk and resumes it with the same command; the result must equal an uninterrupted run's.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from conftest import REPO

pytestmark = pytest.mark.slow  # end-to-end campaigns, kills and resumes

CLI = [sys.executable, "-m", "taichi_launch.cli"]
SMALL = ["--set", "simulation.duration_s=3", "--set", "outputs.history_members=6", "--no-progress"]


def _campaign(out, *extra, members=24, chunk=4, backend="numpy", file="campaigns/mc_seed_k_sigma.toml"):
    return CLI + [
        "campaign",
        str(REPO / file),
        "--backend",
        backend,
        "--members",
        str(members),
        "--chunk-size",
        str(chunk),
        "--out",
        str(out),
        *SMALL,
        *extra,
    ]


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=REPO, **kw)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("camp") / "whole"
    p = _run(_campaign(out))
    assert p.returncode == 0, p.stderr
    return out


def test_killed_campaign_resumes_to_the_identical_result(uninterrupted, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        _campaign(out, "--no-report"),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 600
    while time.time() < deadline:
        done = list((out / "chunks" / "summary").glob("part-*.parquet")) if (out / "chunks").exists() else []
        if len(done) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(list((out / "chunks" / "summary").glob("part-*.parquet")))
    assert 2 <= n_before < 6, "the kill should land mid-campaign"
    assert not (out / "summary.parquet").exists()
    p = _run(_campaign(out, "--no-report"))  # the results, not the report (test_folder_holds_...)
    assert p.returncode == 0, p.stderr
    a = pd.read_parquet(out / "summary.parquet")
    b = pd.read_parquet(uninterrupted / "summary.parquet")
    assert a.equals(b)
    assert pd.read_parquet(out / "history.parquet").equals(pd.read_parquet(uninterrupted / "history.parquet"))
    assert not list(out.rglob("*.tmp"))


def test_chunk_size_does_not_change_results(uninterrupted, tmp_path):
    p = _run(_campaign(tmp_path / "one_chunk", "--no-report", chunk=24))
    assert p.returncode == 0, p.stderr
    a = pd.read_parquet(tmp_path / "one_chunk" / "summary.parquet")
    assert a.equals(pd.read_parquet(uninterrupted / "summary.parquet"))


def test_resume_into_a_different_campaign_is_refused(uninterrupted):
    p = _run(_campaign(uninterrupted, "--set", "turbulence.model=milspec"))
    assert p.returncode == 2
    assert "different campaign or options" in p.stderr and "fingerprint" in p.stderr


def test_folder_holds_inputs_manifest_and_report(uninterrupted):
    m = json.loads((uninterrupted / "manifest.json").read_text())
    assert m["status"] == "complete" and m["identity"]["backend"] == "numpy"
    assert set(m["versions"]) >= {"taichi_launch", "numpy", "taichi", "python"}
    members = pd.read_parquet(uninterrupted / "members.parquet")
    assert len(members) == 24 and members["seed"].nunique() == 24
    assert 0.7 <= members["k_sigma"].min() and members["k_sigma"].max() <= 1.3
    assert (uninterrupted / "campaign.toml").read_text().strip()
    html = (uninterrupted / "report.html").read_text()
    for src in __import__("re").findall(r'src="([^"]+)"', html):
        assert (uninterrupted / src).is_file()


def test_every_parquet_file_carries_units_and_provenance(uninterrupted):
    """Key-value metadata of each Parquet file (read with pyarrow): column units and the
    campaign's provenance, equal to the folder's manifest."""
    import pyarrow.parquet as pq

    m = json.loads((uninterrupted / "manifest.json").read_text())
    files = ["members.parquet", "summary.parquet", "history.parquet", "chunks/summary/part-00000.parquet"]
    for name in files:
        meta = pq.read_schema(uninterrupted / name).metadata
        prov = json.loads(meta[b"taichi_launch.provenance"])
        units = json.loads(meta[b"taichi_launch.units"])
        assert prov["fingerprint"] == m["identity"]["fingerprint"] and prov["campaign"] == m["campaign"]
        assert prov["version"] == m["versions"]["taichi_launch"] and prov["command"] == m["command"]
        assert prov.get("git_commit") == m.get("git_commit") and prov["created"] == m["created"]
        assert prov["setup"]["earth"]["j2"] == pytest.approx(1.08262668e-3)  # Earth options recorded
        assert prov["setup"]["turbulence"]["model"] == "thesis" and "window" in prov["setup"]
        if name.startswith(("summary", "chunks")):
            assert units["alpha_max"] == "rad" and units["q_dyn_max"] == "Pa" and units["t_end"] == "s"
        if name == "history.parquet":
            assert units["altitude"] == "m" and units["q_dyn"] == "Pa"


def test_report_statistics_equal_an_independent_recomputation(uninterrupted):
    s = pd.read_parquet(uninterrupted / "summary.parquet")
    s = s[s["status"].isin(["ok", "burnout"])]
    stats = pd.read_csv(uninterrupted / "tables" / "peak_statistics.csv").set_index("quantity")
    units = {"alpha": ("deg", 180 / np.pi), "beta": ("deg", 180 / np.pi), "q_dyn": ("kPa", 1e-3), "f_y": ("kN", 1e-3)}
    for q, (unit, scale) in units.items():
        x = s[f"{q}_max"].to_numpy()
        row = stats.loc[q]
        assert row["unit"] == unit
        assert row["mean"] == pytest.approx(x.mean() * scale, rel=1e-9)
        assert row["n"] == len(x)
        assert row["std"] == pytest.approx(np.std(x, ddof=1) * scale, rel=1e-9)
        assert row["min"] == pytest.approx(x.min() * scale, rel=1e-9)
        assert row["max"] == pytest.approx(x.max() * scale, rel=1e-9)
        assert row["P50"] == pytest.approx(np.percentile(x, 50) * scale, rel=1e-9)
        assert row["P90"] == pytest.approx(np.percentile(x, 90) * scale, rel=1e-9)


def test_replay_reproduces_a_numpy_member_bit_for_bit(uninterrupted):
    p = _run(CLI + ["replay", str(uninterrupted), "--member", "13"])
    assert p.returncode == 0, p.stdout + p.stderr
    assert "largest relative difference over the summary columns 0 " in p.stdout


def test_taichi_campaign_chunks_equal_one_batch_and_replay_within_tolerance(tmp_path):
    a = _run(_campaign(tmp_path / "t4", "--no-report", backend="taichi", members=12, chunk=5))
    assert a.returncode == 0, a.stderr
    b = _run(_campaign(tmp_path / "t12", "--no-report", backend="taichi", members=12, chunk=12))
    assert b.returncode == 0, b.stderr
    sa = pd.read_parquet(tmp_path / "t4" / "summary.parquet")
    assert sa.equals(pd.read_parquet(tmp_path / "t12" / "summary.parquet"))
    p = _run(CLI + ["replay", str(tmp_path / "t4"), "--member", "7"])
    assert p.returncode == 0, p.stdout + p.stderr


def test_invalid_campaign_fails_before_simulating(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((REPO / "campaigns" / "mc_seed.toml").read_text().replace("[campaign]", "[campaign]\nmembrs = 3", 1))
    p = _run(CLI + ["campaign", str(bad), "--backend", "numpy", "--out", str(tmp_path / "o")])
    assert p.returncode == 2
    assert "membrs" in p.stderr and str(bad) in p.stderr
    assert not (tmp_path / "o").exists()
