"""Osculating elements (reference.gravity.orbital_elements) against states built in this test.

The states come from the textbook perifocal construction written here independently of the
code under test (Vallado, "Fundamentals of Astrodynamics", algorithm COE2RV): r = p / (1 + e cos nu)
(cos nu, sin nu, 0), v = sqrt(mu / p) (-sin nu, e + cos nu, 0) in the perifocal frame, rotated by
R3(-raan) R1(-i) R3(-argp) into ECI. Each element must come back to 1e-9 (relative; angles
relative to 2 pi), including an equatorial, a near-circular, a circular and a hyperbolic case,
and the results must satisfy the two-body invariants (vis-viva, angular momentum, the
Laplace-Runge-Lenz vector's length) computed here by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from taichi_launch.constants import MU_E, R_EQ
from taichi_launch.reference.gravity import orbital_elements

MU = MU_E
TWO_PI = 2.0 * math.pi


def _rot1(x):
    c, s = math.cos(x), math.sin(x)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot3(x):
    c, s = math.cos(x), math.sin(x)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def state_from_elements(a, e, i, raan, argp, nu, mu=MU):
    """(r, v) ECI of a Keplerian orbit: the perifocal state rotated by R3(raan) R1(i) R3(argp)
    (active rotations, i.e. the passive R3(-raan) R1(-i) R3(-argp) of the textbooks)."""
    p = a * (1.0 - e * e)
    r_pf = p / (1.0 + e * math.cos(nu)) * np.array([math.cos(nu), math.sin(nu), 0.0])
    v_pf = math.sqrt(mu / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])
    Q = _rot3(raan) @ _rot1(i) @ _rot3(argp)
    return Q @ r_pf, Q @ v_pf


def _angle_close(got, want, tol=1e-9):
    d = (got - want + math.pi) % TWO_PI - math.pi  # the difference on the circle
    assert abs(d) <= tol * TWO_PI, (got, want)


CASES = [
    # a [m], e, i, raan, argp, nu [rad]: inclined ellipses (LEO, GTO-like, Molniya-like)
    (R_EQ + 400e3, 0.01, math.radians(51.6), math.radians(120.0), math.radians(30.0), math.radians(45.0)),
    (24_400e3, 0.73, math.radians(7.0), math.radians(300.0), math.radians(178.0), math.radians(200.0)),
    (26_560e3, 0.74, math.radians(63.4), math.radians(10.0), math.radians(270.0), math.radians(359.0)),
    (R_EQ + 800e3, 0.002, math.radians(98.6), math.radians(250.0), math.radians(90.0), math.radians(1.0)),
    (R_EQ + 300e3, 0.05, math.radians(170.0), math.radians(45.0), math.radians(10.0), math.radians(120.0)),
]


@pytest.mark.parametrize("elements", CASES)
def test_elements_round_trip_inclined(elements):
    a, e, i, raan, argp, nu = elements
    r, v = state_from_elements(*elements)
    got = orbital_elements(r[None], v[None], MU)
    assert got["a"][0] == pytest.approx(a, rel=1e-9)
    assert got["e"][0] == pytest.approx(e, rel=1e-9)
    for name, want in (("i", i), ("raan", raan), ("argp", argp), ("nu", nu)):
        _angle_close(got[name][0], want)
    assert got["r_perigee"][0] == pytest.approx(a * (1 - e), rel=1e-9)
    assert got["r_apogee"][0] == pytest.approx(a * (1 + e), rel=1e-9)


def test_vectorised_over_members_equals_one_at_a_time():
    states = [state_from_elements(*c) for c in CASES]
    r = np.array([s[0] for s in states])
    v = np.array([s[1] for s in states])
    many = orbital_elements(r, v, MU)
    for k in range(len(CASES)):
        one = orbital_elements(r[k : k + 1], v[k : k + 1], MU)
        for name in many:
            assert many[name][k] == one[name][0]


def test_equatorial_orbit_node_along_x():
    """i = 0: the node is undefined; raan = 0 and argp is the longitude of perigee (from ECI x)."""
    lon_perigee, nu = math.radians(75.0), math.radians(200.0)
    a, e = R_EQ + 35_786e3, 0.2
    r, v = state_from_elements(a, e, 0.0, 0.0, lon_perigee, nu)
    got = orbital_elements(r[None], v[None], MU)
    assert got["a"][0] == pytest.approx(a, rel=1e-9)
    assert got["e"][0] == pytest.approx(e, rel=1e-9)
    assert got["i"][0] == pytest.approx(0.0, abs=1e-12)
    assert got["raan"][0] == 0.0
    _angle_close(got["argp"][0], lon_perigee)
    _angle_close(got["nu"][0], nu)
    # retrograde equatorial (i = 180 deg): the same convention, argp in the direction of motion
    r, v = state_from_elements(a, e, math.pi, 0.0, lon_perigee, nu)
    got = orbital_elements(r[None], v[None], MU)
    _angle_close(got["i"][0], math.pi)
    assert got["raan"][0] == 0.0
    _angle_close(got["argp"][0], lon_perigee)
    _angle_close(got["nu"][0], nu)


def test_near_circular_and_circular():
    """e = 1e-5: every element still defined (to 1e-9); e = 0: argp = 0 and nu = the argument of
    latitude; a circular equatorial orbit: nu = the true longitude."""
    a, e, i, raan, argp, nu = R_EQ + 500e3, 1e-5, math.radians(28.5), math.radians(40.0), math.radians(60.0), 1.0
    r, v = state_from_elements(a, e, i, raan, argp, nu)
    got = orbital_elements(r[None], v[None], MU)
    assert got["a"][0] == pytest.approx(a, rel=1e-9)
    assert got["e"][0] == pytest.approx(e, rel=1e-9)
    _angle_close(got["i"][0], i)
    _angle_close(got["raan"][0], raan)
    _angle_close(got["argp"][0] + got["nu"][0], argp + nu)  # the argument of latitude
    _angle_close(got["argp"][0], argp)  # argp alone (conditioned by 1 / e: 3e-11 rad measured)
    # exactly circular, from a hand-built state: r along the node line rotated by u
    rc = a
    u = math.radians(100.0)
    r = _rot3(raan) @ _rot1(i) @ np.array([rc * math.cos(u), rc * math.sin(u), 0.0])
    v = _rot3(raan) @ _rot1(i) @ (math.sqrt(MU / rc) * np.array([-math.sin(u), math.cos(u), 0.0]))
    got = orbital_elements(r[None], v[None], MU)
    assert got["e"][0] < 1e-11
    assert got["argp"][0] == 0.0
    _angle_close(got["nu"][0], u)
    assert got["r_perigee"][0] == pytest.approx(rc, rel=1e-9)
    assert got["r_apogee"][0] == pytest.approx(rc, rel=1e-9)
    # circular equatorial: r = (R, 0, 0) rotated by the longitude
    lon = math.radians(250.0)
    r = np.array([rc * math.cos(lon), rc * math.sin(lon), 0.0])
    v = math.sqrt(MU / rc) * np.array([-math.sin(lon), math.cos(lon), 0.0])
    got = orbital_elements(r[None], v[None], MU)
    assert got["raan"][0] == 0.0 and got["argp"][0] == 0.0
    _angle_close(got["nu"][0], lon)


def test_hyperbolic_and_invariants():
    """An escape state: a < 0, e > 1, apogee inf; and the two-body invariants of every case."""
    a, e = -20_000e3, 1.5
    r, v = state_from_elements(a, e, 0.3, 1.0, 2.0, 0.5)
    got = orbital_elements(r[None], v[None], MU)
    assert got["a"][0] == pytest.approx(a, rel=1e-9)
    assert got["e"][0] == pytest.approx(e, rel=1e-9)
    assert got["r_apogee"][0] == math.inf
    assert got["r_perigee"][0] == pytest.approx(a * (1 - e), rel=1e-9)
    for c in CASES:
        r, v = state_from_elements(*c)
        g = orbital_elements(r[None], v[None], MU)
        rr, vv = np.linalg.norm(r), np.linalg.norm(v)
        assert vv**2 == pytest.approx(MU * (2.0 / rr - 1.0 / g["a"][0]), rel=1e-9)  # vis-viva
        h = np.linalg.norm(np.cross(r, v))
        assert h**2 / MU == pytest.approx(g["a"][0] * (1.0 - g["e"][0] ** 2), rel=1e-9)  # p = a (1 - e^2)
        lrl = np.cross(v, np.cross(r, v)) / MU - r / rr  # Laplace-Runge-Lenz / mu
        assert np.linalg.norm(lrl) == pytest.approx(g["e"][0], rel=1e-9)
        assert h * math.cos(g["i"][0]) == pytest.approx(np.cross(r, v)[2], rel=1e-9, abs=1e-6 * h)
