"""compare.side_by_side on summaries with known peaks: values, CI overlap verdicts, ratios."""

import numpy as np
import pandas as pd
import pytest

from taichi_launch import compare
from taichi_launch import statistics as st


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
