"""Truth tests of the mean wind and its CSV loader (thesis §5.2.5, Table 5.4, eqs. 5.30-5.32).

References nobody here wrote: the thesis's Table 5.4 (and its midpoints by hand arithmetic),
numpy.interp, scipy.interpolate.interp1d, scipy.spatial.transform.Rotation, and the NED axes
at the equator worked out by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import interp1d
from scipy.spatial.transform import Rotation

from taichi_launch.errors import InputError
from taichi_launch.inputs.wind_csv import load_wind_csv
from taichi_launch.reference.wind import wind_ned, wind_to_body

DATA = Path(__file__).parent / "data"
TABLE54 = DATA / "wind_table54_ned.csv"
TABLE54_ENU = DATA / "wind_table54_enu.csv"

# Thesis Table 5.4, as printed: altitude (m), V_N, V_E, V_D (m/s).
THESIS_54 = np.array(
    [
        [3500.0, -4.0, 6.5, 0.10],
        [3750.0, -4.8, 7.2, 0.12],
        [4000.0, -5.6, 8.0, 0.15],
        [4250.0, -6.5, 9.3, 0.18],
        [4500.0, -7.5, 10.5, 0.20],
    ]
)
# Midpoints of its rows, by hand: the mean of neighbouring rows.
THESIS_54_MID = np.array(
    [
        [3625.0, -4.4, 6.85, 0.11],
        [3875.0, -5.2, 7.6, 0.135],
        [4125.0, -6.05, 8.65, 0.165],
        [4375.0, -7.0, 9.9, 0.19],
    ]
)
ONES = np.ones(3)


def _write(tmp_path: Path, text: str, name: str = "wind.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _random_states(rng, n):
    """Random attitudes (scalar-first quaternions), NED->ECEF and ECEF->ECI rotations."""
    q = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    R_NE = Rotation.random(n, random_state=rng).as_matrix()
    theta = rng.uniform(0.0, 2.0 * np.pi, n)
    R_EI = Rotation.from_rotvec(theta[:, None] * np.array([0.0, 0.0, 1.0])).as_matrix()
    return q, R_NE, R_EI


def _random_table(rng, k):
    alt = np.cumsum(rng.uniform(10.0, 2000.0, k)) - 500.0
    wind = rng.normal(0.0, 15.0, (k, 3))
    return alt, wind


# ---------------------------------------------------------------- loader


def test_table54_file_reproduces_the_thesis_table():
    prof = load_wind_csv(TABLE54)
    assert prof.frame_in == "NED"
    assert prof.path == str(TABLE54)
    np.testing.assert_array_equal(prof.altitude_m, THESIS_54[:, 0])
    np.testing.assert_array_equal(prof.wind_N, THESIS_54[:, 1:])
    assert prof.altitude_m.shape == (5,) and prof.wind_N.shape == (5, 3)
    assert prof.wind_N.dtype == np.float64


@pytest.mark.parametrize("stem", ["wind_table54", "wind_shear"])
def test_ned_and_enu_files_give_bit_identical_tables(stem):
    ned = load_wind_csv(DATA / f"{stem}_ned.csv")
    enu = load_wind_csv(DATA / f"{stem}_enu.csv")
    assert (ned.frame_in, enu.frame_in) == ("NED", "ENU")
    assert ned.altitude_m.tobytes() == enu.altitude_m.tobytes()
    assert ned.wind_N.tobytes() == enu.wind_N.tobytes()  # also no -0.0 from an up of 0.0


@pytest.mark.parametrize("stem", ["wind_table54", "wind_shear"])
def test_ned_and_enu_files_give_bit_identical_body_wind(stem, rng):
    ned = load_wind_csv(DATA / f"{stem}_ned.csv")
    enu = load_wind_csv(DATA / f"{stem}_enu.csv")
    n = 500
    lo, hi = ned.altitude_m[0], ned.altitude_m[-1]
    h = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), n)
    k = rng.uniform(0.5, 1.5, (n, 3))
    q, R_NE, R_EI = _random_states(rng, n)
    out = []
    for prof in (ned, enu):
        w_N, flag = wind_ned(prof.altitude_m, prof.wind_N, h, k)
        out.append((w_N, flag, wind_to_body(w_N, R_NE, R_EI, q)))
    assert out[0][0].tobytes() == out[1][0].tobytes()
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert out[0][2].tobytes() == out[1][2].tobytes()
    assert np.abs(out[0][2]).max() > 1.0  # a real wind went through


def test_enu_maps_to_ned_components():
    enu = load_wind_csv(TABLE54_ENU)
    # ENU row 1 is (east, north, up) = (6.5, -4.0, -0.10),
    # so NED (north, east, down) = (-4.0, 6.5, 0.10).
    np.testing.assert_array_equal(enu.wind_N[0], [-4.0, 6.5, 0.10])


def test_frame_from_the_config_is_accepted_case_insensitively():
    assert load_wind_csv(TABLE54, frame="ned").frame_in == "NED"
    assert load_wind_csv(TABLE54_ENU, frame="ENU").frame_in == "ENU"


def test_profile_arrays_are_read_only():
    prof = load_wind_csv(TABLE54)
    with pytest.raises(ValueError):
        prof.wind_N[0, 0] = 1.0


def test_single_row_file_is_a_constant_wind(tmp_path, rng):
    path = _write(tmp_path, "altitude_m,east_mps,north_mps,up_mps\n1000,3.0,-2.0,0.5\n")
    prof = load_wind_csv(path)
    h = np.concatenate([rng.uniform(-1e3, 1e5, 20), [1000.0]])
    w, flag = wind_ned(prof.altitude_m, prof.wind_N, h, ONES)
    np.testing.assert_array_equal(w, np.broadcast_to([-2.0, 3.0, -0.5], (21, 3)))
    assert not flag.any()


def _raises(path, frame=None) -> InputError:
    with pytest.raises(InputError) as info:
        load_wind_csv(path, frame=frame)
    return info.value


def _assert_names(err: InputError, path: Path, row: int | None, column: str | None):
    assert err.file == str(path)
    assert err.row == row
    assert err.column == column
    text = str(err)
    assert str(path) in text
    if row is not None:
        assert f"line {row}" in text
    if column is not None:
        assert f"'{column}'" in text


def test_missing_file_is_named(tmp_path):
    path = tmp_path / "nowhere.csv"
    err = _raises(path)
    _assert_names(err, path, None, None)
    assert "no such file" in str(err)


NED_HEADER = "altitude_m,north_mps,east_mps,down_mps\n"

# (file text, frame argument, line, column, words the message must contain)
BAD_FILES = {
    "missing column": ("# a comment\naltitude_m,north_mps,down_mps\n0,1,2\n", None, 2, "east_mps", ["NED", "missing"]),
    "missing altitude": ("north_mps,east_mps,down_mps\n0,1,2\n", None, 1, "altitude_m", []),
    "unknown column": (
        "altitude_m,north_mps,east_mps,down_mps,speed\n0,1,2,3,4\n",
        None,
        1,
        "speed",
        ["unknown column"],
    ),
    "non-number": (NED_HEADER + "0,1,2,3\n100,1,two,3\n", None, 3, "east_mps", ["'two'"]),
    "NaN cell": (
        "# frame: ENU\naltitude_m,east_mps,north_mps,up_mps\n0,1,2,3\n10,1,2,3\n20,1,NaN,3\n",
        None,
        5,
        "north_mps",
        ["NaN"],
    ),
    "empty cell": (NED_HEADER + "0,1,,3\n", None, 2, "east_mps", ["number"]),
    "infinite cell": (NED_HEADER + "0,1,2,inf\n", None, 2, "down_mps", ["finite"]),
    "repeated altitude": (NED_HEADER + "0,1,2,3\n500,1,2,3\n\n500,1,2,3\n", None, 5, "altitude_m", ["increasing"]),
    "decreasing altitude": (NED_HEADER + "0,1,2,3\n500,1,2,3\n400,1,2,3\n", None, 4, "altitude_m", ["increasing"]),
    "frame line vs columns": ("# frame: ENU\n" + NED_HEADER + "0,1,2,3\n", None, 2, "down_mps", ["ENU", "line 1"]),
    "both vertical columns": (
        "altitude_m,north_mps,east_mps,down_mps,up_mps\n0,1,2,3,-3\n",
        None,
        1,
        "down_mps/up_mps",
        ["NED", "ENU"],
    ),
    "both vertical, config NED": (
        "altitude_m,north_mps,east_mps,down_mps,up_mps\n0,1,2,3,-3\n",
        "NED",
        1,
        "up_mps",
        ["config"],
    ),
    "no vertical column": (
        "# source: balloon\naltitude_m,north_mps,east_mps\n0,1,2\n",
        None,
        2,
        "down_mps/up_mps",
        ["frame"],
    ),
    "unknown frame line": ("\n# frame: NWU\n" + NED_HEADER + "0,1,2,3\n", None, 2, "frame", ["'NWU'"]),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_is_rejected_naming_line_and_column(case, tmp_path):
    text, frame, row, column, words = BAD_FILES[case]
    path = _write(tmp_path, text)
    err = _raises(path, frame)
    _assert_names(err, path, row, column)
    for word in words:
        assert word in str(err)


def test_config_frame_disagreeing_with_the_frame_line(tmp_path):
    # wind_table54_ned.csv says "# frame: NED" on line 2.
    err = _raises(TABLE54, frame="ENU")
    _assert_names(err, TABLE54, 2, "frame")
    assert "ENU" in str(err) and "NED" in str(err)


def test_config_frame_disagreeing_with_the_columns():
    # wind_table54_enu.csv has no frame line; its header (line 3) has up_mps, not down_mps.
    err = _raises(TABLE54_ENU, frame="NED")
    _assert_names(err, TABLE54_ENU, 3, "up_mps")
    assert "NED" in str(err)


def test_unknown_frame_in_the_config():
    err = _raises(TABLE54, frame="XYZ")
    _assert_names(err, TABLE54, None, "frame")
    assert "config" in str(err)


def test_header_only_file_is_rejected(tmp_path):
    path = _write(tmp_path, "altitude_m,north_mps,east_mps,down_mps\n")
    err = _raises(path)
    assert err.file == str(path) and "no data" in str(err)


# ---------------------------------------------------------------- wind_ned


def test_table54_rows_are_reproduced_exactly():
    prof = load_wind_csv(TABLE54)
    w, flag = wind_ned(prof.altitude_m, prof.wind_N, THESIS_54[:, 0], ONES)
    np.testing.assert_array_equal(w, THESIS_54[:, 1:])
    assert not flag.any()


def test_table54_midpoints_are_linear():
    prof = load_wind_csv(TABLE54)
    w, flag = wind_ned(prof.altitude_m, prof.wind_N, THESIS_54_MID[:, 0], ONES)
    np.testing.assert_allclose(w, THESIS_54_MID[:, 1:], rtol=1e-14, atol=1e-15)
    assert not flag.any()


@pytest.mark.parametrize("k", [2, 5, 64])
def test_interpolation_matches_numpy_interp(k, rng):
    alt, wind = _random_table(rng, k)
    n = 2000
    h = np.concatenate([rng.uniform(alt[0], alt[-1], n), alt])
    scale = rng.uniform(-1.5, 1.5, (h.size, 3))
    w, flag = wind_ned(alt, wind, h, scale)
    ref = np.stack([np.interp(h, alt, wind[:, j]) for j in range(3)], axis=1) * scale
    np.testing.assert_allclose(w, ref, rtol=1e-13, atol=1e-13 * np.abs(wind).max())
    assert not flag.any()


def test_interpolation_matches_scipy_interp1d(rng):
    alt, wind = _random_table(rng, 40)
    h = rng.uniform(alt[0], alt[-1], 3000)
    w, flag = wind_ned(alt, wind, h, ONES)
    ref = interp1d(alt, wind, axis=0, kind="linear")(h)
    np.testing.assert_allclose(w, ref, rtol=1e-13, atol=1e-13 * np.abs(wind).max())
    assert not flag.any()


def test_clamped_and_flagged_outside_the_table(rng):
    alt, wind = _random_table(rng, 7)
    below = alt[0] - rng.uniform(1e-6, 1e5, 50)
    above = alt[-1] + rng.uniform(1e-6, 1e5, 50)
    h = np.concatenate([below, above, [alt[0], alt[-1]], np.nextafter(alt[[0, -1]], [-1e9, 1e9])])
    scale = rng.uniform(0.5, 1.5, 3)
    w, flag = wind_ned(alt, wind, h, scale)
    # numpy.interp also holds the end values outside the table.
    ref = np.stack([np.interp(h, alt, wind[:, j]) for j in range(3)], axis=1) * scale
    np.testing.assert_array_equal(w[:50], np.broadcast_to(wind[0] * scale, (50, 3)))
    np.testing.assert_array_equal(w[50:100], np.broadcast_to(wind[-1] * scale, (50, 3)))
    np.testing.assert_allclose(w, ref, rtol=1e-14, atol=0.0)
    np.testing.assert_array_equal(flag, [True] * 100 + [False, False, True, True])


def test_nan_altitude_is_flagged():
    w, flag = wind_ned(THESIS_54[:, 0], THESIS_54[:, 1:], np.array([np.nan, 4000.0]), ONES)
    assert flag.tolist() == [True, False]
    assert np.isnan(w[0]).all()


def test_k_wind_scales_each_component():
    k = np.array([[0.7, 1.0, 1.3], [1.3, 0.7, 0.0]])
    w, _ = wind_ned(THESIS_54[:, 0], THESIS_54[:, 1:], np.array([4000.0, 4000.0]), k)
    np.testing.assert_allclose(w, [[-5.6 * 0.7, 8.0, 0.15 * 1.3], [-5.6 * 1.3, 8.0 * 0.7, 0.0]], rtol=1e-15)


@pytest.mark.parametrize(
    "alt, wind",
    [
        (np.array([0.0, 10.0, 10.0]), np.zeros((3, 3))),
        (np.array([0.0, 10.0, 5.0]), np.zeros((3, 3))),
        (np.array([0.0, 10.0]), np.zeros((3, 3))),
        (np.zeros((2, 2)), np.zeros((2, 3))),
        (np.array([]), np.zeros((0, 3))),
    ],
)
def test_bad_tables_raise(alt, wind):
    with pytest.raises(ValueError, match="alt_tab|wind_tab"):
        wind_ned(alt, wind, np.array([1.0]), ONES)


# ---------------------------------------------------------------- wind_to_body


def test_wind_to_body_matches_scipy_rotations(rng):
    n = 1000
    q, R_NE, R_EI = _random_states(rng, n)
    wind_N = rng.normal(0.0, 20.0, (n, 3))
    got = wind_to_body(wind_N, R_NE, R_EI, q)
    body_to_inertial = Rotation.from_quat(q, scalar_first=True)
    wind_I = (Rotation.from_matrix(R_EI) * Rotation.from_matrix(R_NE)).apply(wind_N)
    ref = body_to_inertial.inv().apply(wind_I)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(wind_N).max())


def test_wind_to_body_at_the_equator_by_hand():
    # At latitude 0, longitude 0: up = +x_E, east = +y_E, north = +z_E, down = -x_E (5.21-5.24).
    R_NE = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    q_id = np.array([[1.0, 0.0, 0.0, 0.0]])
    north = wind_to_body(np.array([[10.0, 0.0, 0.0]]), R_NE[None], np.eye(3), q_id)
    np.testing.assert_allclose(north, [[0.0, 0.0, 10.0]], atol=1e-15)
    # Earth turned by theta = 90 deg: ECEF y is ECI -x, so an east wind blows along -x_I.
    R_EI = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # R_z(90 deg)
    east = wind_to_body(np.array([[0.0, 5.0, 0.0]]), R_NE[None], R_EI, q_id)
    np.testing.assert_allclose(east, [[-5.0, 0.0, 0.0]], atol=1e-15)
    # Body yawed +90 deg about z_I: inertial -x is body +y.
    q_yaw = np.array([[np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]])
    yawed = wind_to_body(np.array([[0.0, 5.0, 0.0]]), R_NE[None], R_EI, q_yaw)
    np.testing.assert_allclose(yawed, [[0.0, 5.0, 0.0]], atol=1e-14)
