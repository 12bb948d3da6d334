"""compare.side_by_side on summaries with known peaks: values, CI overlap verdicts, ratios."""

import numpy as np
import pandas as pd
import pytest

from taichi_launch.analysis import compare
from taichi_launch.analysis import statistics as st


def _summary(values: dict, n: int) -> pd.DataFrame:
    df = pd.DataFrame({"member": np.arange(n), "status": ["ok"] * n})
    for q in st.CHAPTER6_QUANTITIES:
        df[f"{q}_max"] = values[q]
    return df


def _uniform(n, shift=0.0, scale=1.0):
    x = (np.arange(n) + 0.5) / n * scale + shift
    return {"alpha": np.radians(x), "beta": np.radians(x), "q_dyn": 1e3 * x, "f_y": 1e3 * x}


def test_side_by_side_reports_both_campaigns_in_display_units():
    a = st.peak_statistics(_summary(_uniform(2000), 2000))
    b = st.peak_statistics(_summary(_uniform(2000, scale=2.0), 2000))
    t = compare.side_by_side(a, b, "A", "B").set_index("quantity")
    assert list(t.index) == ["peak alpha [deg]", "peak beta [deg]", "peak q_dyn [kPa]", "peak F_y [kN]"]
    assert t.loc["peak q_dyn [kPa]", "mean A"] == pytest.approx(0.5)
    assert t.loc["peak alpha [deg]", "mean B"] == pytest.approx(1.0)
    assert t.loc["peak F_y [kN]", "P99 ratio B/A"] == pytest.approx(2.0)
    assert t.loc["peak F_y [kN]", "P99 CIs overlap"] == "no"
    assert t.loc["peak F_y [kN]", "P50 CIs overlap"] == "no" and t.loc[
        "peak beta [deg]", "P50 ratio B/A"
    ] == pytest.approx(2.0)
    assert t.loc["peak F_y [kN]", "n A"] == 2000
    lo, hi = (float(v) for v in t.loc["peak q_dyn [kPa]", "P99 CI A"].strip("[]").split(","))
    assert lo < t.loc["peak q_dyn [kPa]", "P99 A"] < hi


def test_same_distribution_overlaps_and_small_campaigns_say_n_a():
    a = st.peak_statistics(_summary(_uniform(2000), 2000))
    b = st.peak_statistics(_summary(_uniform(1999, shift=1e-4), 1999))
    assert set(compare.side_by_side(a, b, "A", "B")["P99 CIs overlap"]) == {"yes"}
    small = st.peak_statistics(_summary(_uniform(50), 50))  # P99 has no upper bound at n = 50
    t = compare.side_by_side(a, small, "A", "S")
    assert set(t["P99 CIs overlap"]) == {"n/a"}
    assert set(t["P50 CIs overlap"]) == {"yes"}  # the median has a CI at n = 50


def test_trajectory_deviation_of_known_end_states():
    """Issue 28: the end-state table against hand values: +1 km of altitude, a flight-path
    angle of 45 deg against 0, and 0.001 rad of latitude apart (6371.0088 m on the mean radius)."""
    import numpy as np
    import pandas as pd

    from taichi_launch.analysis.compare import trajectory_deviation

    def summary(alt, vd, lat):
        return pd.DataFrame(
            {
                "member": [0, 1],
                "altitude_end": [alt, alt],
                "v_north_end": [100.0, 100.0],
                "v_east_end": [0.0, 0.0],
                "v_down_end": [vd, vd],
                "lat_end": [lat, lat],
                "lon_end": [0.2, 0.2],
            }
        )

    t = trajectory_deviation(summary(60e3, 0.0, 0.5), summary(61e3, -100.0, 0.501), "A", "B").set_index("quantity")
    d = t["B - A (medians)"]
    assert d["altitude_end [km]"] == 1.0 and d["flight_path_angle_end [deg]"] == 45.0
    assert np.isclose(d["speed_end [m/s]"], 100.0 * (np.sqrt(2.0) - 1.0), rtol=1e-14)
    assert np.isclose(d["end point distance [km]"], 6.3710088, rtol=1e-9)
    assert np.isclose(t.loc["end point distance [km]", "max |B - A| per member"], 6.3710088, rtol=1e-9)
