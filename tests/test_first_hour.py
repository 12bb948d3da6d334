"""Issue 30 item 6, the first hour: the README's API example as written (one line per member on
its figure), the campaign list in the README, the usage text's default campaign, shipped data
named from a user's campaign file, the compile message's measured range, Taichi's cache-lock
warning of parallel workers."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _readme_api_example() -> str:
    text = (REPO / "README.md").read_text()
    block = text.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    return block


@pytest.mark.slow
def test_readme_api_example_draws_one_line_per_member():
    """Run as written (up to its plot; the 10,000-member kernel run after it is left out): the
    figure has one line per member (3 seeds, 3 lines), each over the members' own times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    code = _readme_api_example()
    upto = code[: code.index(".plot(")]
    upto = code[: code.index("\n", len(upto)) + 1]
    assert "pivot" in upto
    plt.close("all")
    ns: dict = {}
    exec(compile(upto, "README.md", "exec"), ns)  # noqa: S102 - the README's own example
    ax = plt.gca()
    lines = ax.get_lines()
    assert len(lines) == ns["res"].summary.shape[0] == 3
    for ln in lines:  # no line wraps back in time (the old long-format plot did)
        x = ln.get_xdata()
        assert all(b > a for a, b in zip(x[:-1], x[1:]))
    plt.close("all")


def test_readme_names_every_shipped_campaign():
    text = (REPO / "README.md").read_text()
    names = {p.stem for p in (REPO / "campaigns").glob("*.toml")}
    missing = {n for n in names if f"`{n}`" not in text and not n.endswith("_milspec")}
    assert not missing  # the *_milspec twins are named as "their `*_milspec` twins"
    assert "`whole_ascent`" in text


def test_usage_text_says_how_long_the_default_campaign_flies():
    """The default campaign flies about 110 s (its duration_s, burnout stops it earlier)."""
    import tomllib

    from taichi_launch.cli import EPILOG

    cfg = tomllib.loads((REPO / "campaigns" / "default.toml").read_text())
    assert "x 30 s" not in EPILOG and "1,000 members" in EPILOG and cfg["campaign"]["members"] == 1000
    assert "110 s" in EPILOG


def test_a_user_campaign_names_shipped_data_by_prefix(tmp_path):
    """`shipped:<folder>/<file>` in a user's campaign file (any folder) names a shipped vehicle
    and wind; a shipped name that does not exist is a one-line InputError naming it."""
    from taichi_launch import resources
    from taichi_launch.batch.config import load_campaign
    from taichi_launch.errors import InputError

    f = tmp_path / "mine.toml"
    f.write_text(
        '[campaign]\nname = "mine"\nmembers = 2\n'
        '[vehicle]\nfile = "shipped:vehicles/vega_class.toml"\n'
        '[environment]\nwind_file = "shipped:wind/jetstream_ned.csv"\n'
        "[simulation]\nduration_s = 1.0\n"
        # the Vega-class vehicle flies its upper stages closed loop: it needs its target orbit
        "[target]\nperigee_altitude_m = 695000.0\napogee_altitude_m = 695000.0\ninclination_deg = 98.2\n"
    )
    c = load_campaign(f)
    files = c.data_files()
    assert files["vehicle"] == resources.data_file("vehicles", "vega_class.toml")
    assert files["wind"] == resources.data_file("wind", "jetstream_ned.csv")
    assert c.vehicle.name == "vega_class"
    f.write_text(f.read_text().replace("jetstream_ned.csv", "no_such.csv"))
    with pytest.raises(InputError) as e:
        load_campaign(f)
    assert "shipped:wind/no_such.csv" in str(e.value)
    # and --set takes it as it is (not a path of the working folder)
    f.write_text(f.read_text().replace("no_such.csv", "jetstream_ned.csv"))
    c = load_campaign(f, ["environment.wind_file=shipped:wind/moderate_ned.csv"])
    assert c.data_files()["wind"] == resources.data_file("wind", "moderate_ned.csv")


def test_the_compile_message_gives_the_measured_range():
    from taichi_launch.batch import run as campaign

    assert re.fullmatch(r"\d+-\d+ s", campaign.COLD_COMPILE_RANGE)
    assert campaign.COLD_COMPILE_RANGE in campaign.compile_message()
    assert "about 5 s" not in campaign.compile_message()
    readme = (REPO / "README.md").read_text()
    assert campaign.COLD_COMPILE_RANGE in readme


@pytest.mark.parametrize("argv", [["-v", "help", "report"], ["campaign", "--list", "-v"]])
def test_verbose_says_more_on_every_command(argv, capsys):
    """-v: every command logs its resolved arguments and its time at debug level (the report,
    export, compare and the loaders add their own debug lines); without -v none of it."""
    from taichi_launch import cli

    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert f"DEBUG taichi_launch: taichi-launch {argv[1] if argv[0] == '-v' else argv[0]}" in err
    assert "done in" in err
    quiet = [a for a in argv if a != "-v"]
    assert cli.main(quiet) == 0
    assert "DEBUG" not in capsys.readouterr().err


def test_parallel_workers_hide_taichis_cache_lock_warning(caplog):
    """--workers N: the workers run Taichi at log level "error" unless -v, and the campaign says
    so in one line (Taichi's raw "[W ...] Lock .../ticache.lock failed" is not shown)."""
    import logging

    from taichi_launch.batch import run as campaign

    with caplog.at_level(logging.INFO, logger="taichi_launch.campaign"):
        with campaign.local_executor(2, "numpy", "cpu") as ex:
            assert ex is not None
    with caplog.at_level(logging.INFO, logger="taichi_launch.campaign"):
        with campaign.local_executor(2, "taichi", "cpu") as ex:
            pass
    notes = [r.getMessage() for r in caplog.records if "ticache.lock" in r.getMessage()]
    assert len(notes) == 1 and "-v" in notes[0]
