"""Units of every result column, CSV/Parquet with units, the netCDF Dataset, and the one-file
HTML (report.single_file_html)."""

import base64
import json

import numpy as np
import pandas as pd
import pytest

from taichi_launch.analysis import export
from taichi_launch.errors import InputError


@pytest.fixture(scope="module")
def res():
    from taichi_launch import api

    return api.simulate(duration=1.0, seed=[1, 2], turbulence="milspec")


def test_every_result_column_has_a_unit(res):
    unknown = [c for c in [*res.summary.columns, *res.history.columns] if export.column_unit(c) == "?"]
    assert not unknown
    assert export.column_unit("alpha") == "rad" and export.column_unit("fa_y") == "N"
    assert export.column_unit("f_y_max") == "N" and export.column_unit("q_alpha_tot_rms") == "Pa rad"
    assert export.column_unit("q_dyn_h_max") == "m" and export.column_unit("status") == "-"


def test_unknown_column_is_marked_and_warned(caplog):
    assert export.column_unit("no_such_column") == "?"
    assert "no_such_column" in caplog.text


def test_csv_round_trip_keeps_values_and_units(res, tmp_path):
    path = export.write_csv(res.history, tmp_path / "h.csv")
    header = path.read_text().splitlines()[0]
    assert header.startswith("member[-],t[s],")
    back, units = export.read_csv(path)
    assert list(back.columns) == list(res.history.columns)
    np.testing.assert_array_equal(back["alpha"].to_numpy(), res.history["alpha"].to_numpy())
    assert units["lat"] == "rad" and units["h_geodetic"] == "m"
    with pytest.raises(ValueError, match="no \\[unit\\]"):
        export.split_header("alpha")


def test_parquet_carries_units_in_its_metadata(res, tmp_path):
    path = export.write_parquet(res.summary, tmp_path / "s.parquet")
    assert pd.read_parquet(path).equals(res.summary)
    units = export.parquet_units(path)
    assert units["alpha_max"] == "rad" and units["alpha_t_max"] == "s" and set(units) == set(res.summary)
    res.summary.to_parquet(tmp_path / "plain.parquet")
    assert export.parquet_units(tmp_path / "plain.parquet") == {}


def test_netcdf_dataset_round_trips_with_units_and_provenance(res, tmp_path):
    xr = pytest.importorskip("xarray")
    manifest = {
        "campaign": "c1",
        "kind": "montecarlo",
        "created": "2026-12-16T00:00:00",
        "identity": {"fingerprint": "abc", "backend": "numpy", "arch": "cpu", "n_members": 2, "chunk_size": 2},
        "versions": {"numpy": np.__version__},
        "overrides": ["a=1"],
        "source": "x.toml",
    }
    ds = export.campaign_dataset(res.summary, res.history, manifest, "[campaign]\n")
    path = tmp_path / "c.nc"
    ds.to_netcdf(path, engine="netcdf4")
    with xr.open_dataset(path) as back:
        assert back["q_dyn_max"].attrs["units"] == "Pa" and back["alpha"].attrs["units"] == "rad"
        assert back["seed"].attrs["units"] == "1" and back["time"].attrs["units"] == "s"
        assert back["alpha"].dims == ("history_member", "time")
        np.testing.assert_array_equal(back["f_y_max"].values, res.summary["f_y_max"].to_numpy())
        h1 = res.history[res.history["member"] == 1]
        np.testing.assert_array_equal(back["beta"].sel(history_member=1).values, h1["beta"].to_numpy())
        np.testing.assert_array_equal(back["time"].values, h1["t"].to_numpy())
        assert back.attrs["fingerprint"] == "abc" and json.loads(back.attrs["overrides"]) == ["a=1"]
        assert back["status"].values.tolist() == res.summary["status"].tolist()


def test_export_refuses_an_unknown_format_and_a_folder_without_results(tmp_path):
    with pytest.raises(InputError, match="csv"):
        export.export_campaign(tmp_path, "xlsx")
    with pytest.raises(InputError, match="manifest.json"):
        export.export_campaign(tmp_path, "csv")


def test_single_file_html_embeds_local_files_and_refuses_external_ones(tmp_path):
    from taichi_launch.analysis import report

    (tmp_path / "figures").mkdir()
    png = b"\x89PNG\r\n\x1a\n" + b"0" * 20
    (tmp_path / "figures" / "a b.png").write_bytes(png)
    (tmp_path / "t.csv").write_text("x[m]\n1\n")
    page = tmp_path / "p.html"
    page.write_text('<img src="figures/a b.png" alt="a"><a href="t.csv">t</a><a href="#top">up</a>')
    out = report.single_file_html(page)
    text = out.read_text()
    assert out.name == "p-single.html"
    src = text.split('src="', 1)[1].split('"', 1)[0]
    assert src.startswith("data:image/png;base64,") and base64.b64decode(src.split(",", 1)[1]) == png
    assert 'href="data:text/csv;base64,' in text and 'download="t.csv"' in text and 'href="#top"' in text
    page.write_text('<img src="https://example.org/x.png">')
    with pytest.raises(ValueError, match="external reference"):
        report.single_file_html(page)
    page.write_text('<img src="figures/missing.png">')
    with pytest.raises(ValueError, match="missing"):
        report.single_file_html(page)
