"""The installed `taichi-launch` script on campaign folders, from a folder outside the checkout:
campaign by name and by file, rerun of a complete folder, other options (automatic folder,
refusal, --force), report --single-file, replay --out, export csv/netcdf, compare; and the
progress counter's rate (fake clock)."""

import base64
import json
import re
import shutil
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from conftest import REPO
from test_cli import one_error_line, run_cli

pytestmark = pytest.mark.slow  # the installed command end to end

SMALL = ["--backend", "numpy", "--members", "6", "--chunk-size", "3", "--set", "simulation.duration_s=2"]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A working folder outside the checkout with a campaign run by name (mc_seed)."""
    cwd = tmp_path_factory.mktemp("user")
    p = run_cli(["campaign", "mc_seed", *SMALL], cwd)
    assert p.returncode == 0, p.stderr
    return cwd


@pytest.fixture(scope="module")
def by_file(work):
    """A campaign given as a user file whose vehicle and wind paths are relative to it."""
    d = work / "mine"
    (d / "data").mkdir(parents=True)
    for sub in ("vehicles", "aero", "wind"):
        shutil.copytree(REPO / "data" / sub, d / "data" / sub)
    text = (REPO / "campaigns" / "mc_seed_k_sigma.toml").read_text().replace("../data/", "data/")
    (d / "gusty.toml").write_text(text)
    p = run_cli(["campaign", "mine/gusty.toml", *SMALL, "--no-report", "--set", "turbulence.model=milspec"], work)
    assert p.returncode == 0, p.stderr
    return work / "reports" / "mc_seed_k_sigma"


def test_campaign_by_name_runs_from_outside_the_checkout(work):
    out = work / "reports" / "mc_seed"
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and m["identity"]["n_members"] == 6
    assert str(REPO / "campaigns" / "mc_seed.toml") == m["source"]
    assert len(pd.read_parquet(out / "summary.parquet")) == 6
    assert (out / "report.html").is_file()


def test_campaign_by_file_resolves_paths_relative_to_the_file(by_file, work):
    toml = (by_file / "campaign.toml").read_text()
    assert str(work / "mine" / "data" / "wind" / "moderate_ned.csv") in toml
    assert str(work / "mine" / "data" / "vehicles" / "reference_launcher.toml") in toml


def test_rerun_of_a_complete_folder_says_so_and_rebuilds_the_report(work):
    out = work / "reports" / "mc_seed"
    (out / "report.html").unlink()
    before = (out / "manifest.json").read_text()
    p = run_cli(["campaign", "mc_seed", *SMALL], work)
    assert p.returncode == 0, p.stderr
    assert "complete" in p.stderr and "rebuilding the report" in p.stderr
    assert "chunk 1/2" not in p.stderr  # nothing simulated again
    assert "complete since an earlier run" in p.stdout and "wall time:" not in p.stdout
    assert (out / "report.html").is_file()
    assert (out / "manifest.json").read_text() == before


def test_other_options_go_to_their_own_folder_or_are_refused(work):
    p = run_cli(["campaign", "mc_seed", *SMALL, "--no-report", "--set", "turbulence.model=off"], work)
    assert p.returncode == 0, p.stderr
    auto = [d.name for d in (work / "reports").iterdir() if re.fullmatch(r"mc_seed-[0-9a-f]{8}", d.name)]
    assert len(auto) == 1 and auto[0] in p.stderr
    again = run_cli(["campaign", "mc_seed", *SMALL, "--no-report", "--set", "turbulence.model=off"], work)
    assert "finished earlier), no report (--no-report)" in again.stderr and auto[0] in again.stdout  # same folder
    out = work / "reports" / "mc_seed"
    p = run_cli(["campaign", "mc_seed", *SMALL, "--set", "turbulence.model=off", "--out", str(out)], work)
    assert p.returncode == 2
    line = one_error_line(p)
    assert "different campaign or options" in line and "fingerprint" in line and "--force" in line


def test_force_starts_the_folder_afresh(work):
    out = work / "reports" / "forced"
    quick = [*SMALL, "--no-report"]  # the folder's records, not its report
    p = run_cli(["campaign", "mc_seed", *quick, "--out", str(out)], work)
    assert p.returncode == 0, p.stderr
    p = run_cli(["campaign", "mc_seed", *quick, "--set", "turbulence.model=off", "--out", str(out), "--force"], work)
    assert p.returncode == 0, p.stderr
    assert "chunk 2/2" in p.stderr
    assert "turbulence.model=off" in json.loads((out / "manifest.json").read_text())["overrides"]
    other = work / "not_a_campaign"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    p = run_cli(["campaign", "mc_seed", *SMALL, "--out", str(other), "--force"], work)
    assert p.returncode == 2 and "refusing" in one_error_line(p)
    assert (other / "thesis.tex").exists()


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.imgs = [], []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href", "srcset", "poster", "data", "action") or (v and "url(" in v):
                self.refs.append((tag, k, v))
            if tag == "img" and k == "src":
                self.imgs.append(v)


def test_single_file_report_embeds_every_image_and_references_nothing_outside(work):
    out = work / "reports" / "mc_seed"
    p = run_cli(["report", str(out), "--single-file"], work)
    assert p.returncode == 0, p.stderr
    single = out / "report-single.html"
    assert str(single) in p.stdout
    original = _Refs()
    original.feed((out / "report.html").read_text())
    parsed = _Refs()
    text = single.read_text()
    parsed.feed(text)
    assert len(parsed.imgs) == len(original.imgs) >= 3
    for v in parsed.imgs:
        assert v.startswith("data:image/png;base64,")
        assert base64.b64decode(v.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for tag, k, v in parsed.refs:
        assert v.startswith(("data:", "#")), (tag, k, v[:80])
    assert "url(" not in text and "@import" not in text


def test_replay_out_writes_the_members_history_with_units_and_its_figure(work):
    out = work / "reports" / "mc_seed"
    dest = work / "replay4"
    p = run_cli(["replay", str(out), "--member", "4", "--out", str(dest)], work)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "largest relative difference over the summary columns 0 " in p.stdout
    from taichi_launch.analysis import export

    h, units = export.read_csv(dest / "history.csv")
    assert set(h["member"]) == {4} and units["alpha"] == "rad" and units["t"] == "s"
    saved = pd.read_parquet(out / "history.parquet")
    saved = saved[saved["member"] == 4]
    np.testing.assert_array_equal(h["t"].to_numpy(), saved["t"].to_numpy())  # every sample
    np.testing.assert_allclose(h["alpha"].to_numpy(), saved["alpha"].to_numpy(), rtol=1e-12, atol=0)
    assert export.parquet_units(dest / "history.parquet")["q_dyn"] == "Pa"
    s, _ = export.read_csv(dest / "summary.csv")
    assert list(s["source"]) == ["saved", "replayed"]
    assert s["alpha_max"].iloc[0] == s["alpha_max"].iloc[1]
    assert (dest / "trajectory.png").stat().st_size > 10_000
    p = run_cli(["replay", str(out), "--member", "6"], work)
    assert p.returncode == 2 and "0..5" in one_error_line(p)


def test_export_csv_and_netcdf_round_trip_with_units(work):
    xr = pytest.importorskip("xarray")
    out = work / "reports" / "mc_seed"
    p = run_cli(["export", str(out), "--format", "csv"], work)
    assert p.returncode == 0, p.stderr
    from taichi_launch.analysis import export

    s, units = export.read_csv(out / "export" / "summary.csv")
    ref = pd.read_parquet(out / "summary.parquet")
    assert np.array_equal(s["q_dyn_max"].to_numpy(), ref["q_dyn_max"].to_numpy())
    assert units["q_dyn_max"] == "Pa" and units["alpha_t_max"] == "s"
    assert json.loads((out / "export" / "provenance.json").read_text())["campaign"] == "mc_seed"
    p = run_cli(["export", str(out), "--format", "netcdf"], work)
    assert p.returncode == 0, p.stderr
    with xr.open_dataset(out / "mc_seed.nc") as ds:
        assert ds["alpha_max"].attrs["units"] == "rad" and ds["q_dyn_max"].attrs["units"] == "Pa"
        assert ds["alpha"].attrs["units"] == "rad" and ds["time"].attrs["units"] == "s"
        assert ds["k_sigma"].attrs["units"] == "1"
        np.testing.assert_array_equal(ds["alpha_max"].values, ref["alpha_max"].to_numpy())
        assert list(ds["status"].values) == list(ref["status"])
        hist = pd.read_parquet(out / "history.parquet")
        m0 = hist[hist["member"] == 0]
        np.testing.assert_array_equal(ds["q_dyn"].sel(history_member=0).values[: len(m0)], m0["q_dyn"].to_numpy())
        manifest = json.loads((out / "manifest.json").read_text())
        assert ds.attrs["fingerprint"] == manifest["identity"]["fingerprint"]
        assert ds.attrs["backend"] == "numpy" and "[campaign]" in ds.attrs["campaign_toml"]


def test_compare_two_campaigns(work, by_file):
    a = work / "reports" / "mc_seed"
    p = run_cli(["compare", str(a), str(by_file), "--out", "cmp", "--single-file"], work)
    assert p.returncode == 0, p.stderr
    page = (work / "cmp" / "compare.html").read_text()
    assert "mc_seed vs mc_seed_k_sigma" in page and "P99 CIs overlap" in page and "P50 CI" in page
    for fig in ("box_angles.png", "box_loads.png", "envelopes.png"):
        assert (work / "cmp" / "figures" / fig).stat().st_size > 10_000
    stats = pd.read_csv(work / "cmp" / "tables" / "compare_peak_statistics.csv")
    assert set(stats["campaign"]) == {"mc_seed", "mc_seed_k_sigma"}
    single = _Refs()
    single.feed((work / "cmp" / "compare-single.html").read_text())
    assert single.imgs and all(v.startswith("data:image/png;base64,") for v in single.imgs)
    assert "peak alpha [deg]" in p.stdout


def test_kernel_campaign_says_it_compiles_and_counts_members_and_chunks(tmp_path):
    quick = ["--set", "simulation.duration_s=2", "--no-report"]  # the progress lines, not the report
    args = ["campaign", "mc_seed", "--members", "4", "--chunk-size", "2", *quick]
    p = run_cli(args, tmp_path)
    assert p.returncode == 0, p.stderr
    assert "compiling the kernel" in p.stderr
    assert p.stderr.index("compiling the kernel") < p.stderr.index("chunk 1/2")
    assert "chunk 2/2 (members 2-3)" in p.stderr and "members/s" in p.stderr
    assert "[Taichi]" not in p.stdout + p.stderr  # banner only with -v
    v = run_cli([*args, "--force", "-v"], tmp_path)
    assert v.returncode == 0, v.stderr
    assert "[Taichi] version" in v.stdout + v.stderr and "Starting on arch" in v.stderr


# --- the progress counter, on a fake clock ---


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_rate_excludes_the_compile():
    from taichi_launch.batch.run import Progress

    clock = _Clock()
    p = Progress("x", n_members=4000, n_chunks=4, show=False, clock=clock)
    p.start_chunk(0, 0, 1000, compiling=True)
    clock.t = 30.0  # the first window: compile + 100 members
    p.update(100)
    assert p.rate() is None  # nothing measured after the compile yet
    clock.t = 30.9
    p.update(1000)  # 900 members in 0.9 s
    assert p.rate() == pytest.approx(1000.0)
    clock.t = 32.0  # copy-out kernels compile at the end of the chunk
    p.end_chunk(32.0)
    p.start_chunk(1, 1000, 2000)
    assert p.rate() == pytest.approx(1000.0)  # the previous estimate until new data
    clock.t = 32.1
    p.update(100)
    clock.t = 33.0
    p.update(1000)  # 900 members in 0.9 s again
    assert p.rate() == pytest.approx(1000.0)
    assert p.remaining_s() == pytest.approx(2.0)
    p.end_chunk(1.0)
    assert p.done == 2000 and p.chunks_done == 2


def test_progress_counts_resumed_chunks_as_done_but_not_in_the_rate():
    from taichi_launch.batch.run import Progress

    clock = _Clock()
    p = Progress("x", n_members=300, n_chunks=3, show=False, clock=clock)
    p.skip(200, 2)
    p.start_chunk(2, 200, 300)
    clock.t = 2.0
    p.update(50)
    assert p.done == 250 and p.rate() == pytest.approx(25.0)
    assert p.remaining_s() == pytest.approx(2.0)


def test_sensitivity_campaign_prints_tables_6_1_to_6_3_not_monte_carlo_statistics(work):
    p = run_cli(
        ["campaign", "sensitivity_k_sigma_milspec", "--backend", "numpy", "--set", "simulation.duration_s=2"], work
    )
    assert p.returncode == 0, p.stderr
    assert "sensitivity to k_sigma" in p.stdout and "P99_lo" not in p.stdout
    rows = [line.split() for line in p.stdout.splitlines() if re.match(r"^\s+(0\.7|1|1\.3)\s+\d+\s+ok", line)]
    assert [r[0] for r in rows] == ["0.7", "1", "1.3"]  # one row per case, sorted by k_sigma
    saved = pd.read_parquet(work / "reports" / "sensitivity_k_sigma_milspec" / "summary.parquet").sort_values("k_sigma")
    for r, (_, s) in zip(rows, saved.iterrows()):
        assert np.isclose(float(r[3]), np.degrees(s.alpha_max), rtol=1e-4)  # alpha max [deg], 5 digits
