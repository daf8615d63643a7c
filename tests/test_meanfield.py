"""The seed's closed forms (§III–IV), checked against each other and against the ground-state
equations; the expansions converge at their stated order."""

import numpy as np
import pytest

from polymech import meanfield as mf

PS = mf.P_STAR


def test_p_star():
    np.testing.assert_allclose(PS, np.sqrt(8 * np.sqrt(3)), rtol=1e-15)
    np.testing.assert_allclose(PS, 3.7224194364083982, rtol=1e-15)
    np.testing.assert_allclose(mf.p_star(6), PS, rtol=1e-15)
    np.testing.assert_allclose(mf.p_star(4), 4.0, rtol=1e-15)  # unit square


def test_ground_state_solves_the_cubic_and_minimizes():
    p0 = np.linspace(0.05, 3.7, 40)[:, None]
    r = np.array([1e-3, 0.01, 0.1, 1.0, 10.0, 1e3])[None, :]
    m = mf.mean_field(p0, r)
    p = m.p
    res = p**3 + 0.5 * (r * PS**4 - 2 * PS**2) * p - 0.5 * r * PS**4 * p0
    assert np.abs(res).max() < 1e-10
    np.testing.assert_allclose(m.a, p**2 / PS**2, rtol=1e-14)
    np.testing.assert_allclose(m.tension, 2 * r * (p - p0), rtol=1e-9)  # naive form cancels
    # e(p) is minimal among nearby p
    e = lambda q: 0.5 * (q**2 / PS**2 - 1) ** 2 + 0.5 * r * (q - p0) ** 2  # noqa: E731
    for d in (1e-4, -1e-4):
        assert (e(p * (1 + d)) > e(p)).all()


def test_relaxed_moduli_match_the_seed_closed_forms():
    p0 = np.linspace(0.1, 3.6, 25)[:, None]
    r = np.logspace(-3, 2, 11)[None, :]
    m = mf.mean_field(p0, r)
    p, a = m.p, m.a
    np.testing.assert_allclose(m.G, r * (p - p0) * p / (4 * a), rtol=1e-10)
    np.testing.assert_allclose(m.K, a + r * p * p0 / (4 * a), rtol=1e-13)
    # the seed's explicit Y and nu agree with the isotropic relations
    Y = (p - p0) * r * p * (4 * a**2 + r * p * p0) / (a * (4 * a**2 + r * p**2))
    nu = 1 - 2 * r * p * (p - p0) / (4 * a**2 + r * p**2)
    np.testing.assert_allclose(m.Y, Y, rtol=1e-10)
    np.testing.assert_allclose(m.nu, nu, rtol=1e-10)
    np.testing.assert_allclose(m.G_aff, 1.5 * m.G, rtol=1e-15)
    np.testing.assert_allclose(m.K_aff, m.K, rtol=1e-15)


def test_compatible_regime():
    m = mf.mean_field([3.8, 4.2, 4.6], 0.3)
    assert (m.regime == "compatible").all()
    np.testing.assert_array_equal(m.G, 0)
    np.testing.assert_array_equal(m.Y, 0)
    np.testing.assert_array_equal(m.K, 1)
    np.testing.assert_array_equal(m.nu, 1)
    np.testing.assert_allclose(m.K_aff, 1 + 0.3 * np.array([3.8, 4.2, 4.6]) ** 2 / 4)
    assert np.isnan(m.G_aff).all()


def test_bulk_modulus_jumps_at_p_star():
    r = 0.5
    below = mf.mean_field(PS * (1 - 1e-12), r)
    above = mf.mean_field(PS * (1 + 1e-12), r)
    np.testing.assert_allclose(below.K, 1 + r * PS**2 / 4, rtol=1e-9)
    assert float(above.K) == 1.0
    assert float(below.G) < 1e-10


def test_compatible_shapes():
    p0 = 4.2
    fmax = p0**2 / 8
    for phi in np.linspace(2 * np.pi / 3, 2.6, 9):
        for branch in (1, -1):
            s = mf.compatible_shape(p0, phi, branch)
            if mf.f_phi(phi) > fmax or not np.isfinite(s["h"]):
                continue
            np.testing.assert_allclose(s["h"] * s["w"], 1.0, rtol=1e-13)
            np.testing.assert_allclose(2 * s["l1"] + 4 * s["l2"], p0, rtol=1e-13)
    np.testing.assert_allclose(mf.f_phi(2 * np.pi / 3), np.sqrt(3), rtol=1e-15)
    lo, hi = mf.affine_shear_range(p0, 1.0)
    assert 0 <= lo < 1e-6 < hi  # the affine shear of some compatible shapes vanishes


def test_thresholds():
    # p0 = 0: collapse for r > 2/p*^2, negative Poisson ratio for r > 4/(3 p*^2)
    rc, rn = mf.COLLAPSE_R_AT_P0_ZERO, mf.NEGATIVE_POISSON_R
    np.testing.assert_allclose(rc, 0.1443375673, rtol=1e-9)
    np.testing.assert_allclose(rn, 0.0962250449, rtol=1e-9)
    assert mf.mean_field(0.0, rc * 0.99).regime == "incompatible"
    assert mf.mean_field(0.0, rc * 1.01).regime == "collapsed"
    assert float(mf.mean_field(0.0, rn * 0.99).nu) > 0
    assert float(mf.mean_field(0.0, rn * 1.01).nu) < 0
    # the p0 = 0 solution of the seed
    r = 0.1
    np.testing.assert_allclose(mf.mean_field(0.0, r).p, PS * np.sqrt(1 - 0.5 * r * PS**2),
                               rtol=1e-13)
    # the high-r tension maximum 2^(3/2) 3^(-7/4) at p0 = p*/sqrt(3)
    p0 = np.linspace(0.5, 3.5, 30001)
    t = mf.high_r(p0, 1.0)["tension"]
    np.testing.assert_allclose(p0[np.argmax(t)], mf.TENSION_MAX_P0, atol=2e-4)
    np.testing.assert_allclose(t.max(), 2**1.5 * 3**-1.75, rtol=1e-8)
    # Young's modulus maximum 2 at p0 = 0 for large r ... in the high-r limit
    np.testing.assert_allclose(mf.high_r(0.0, 1.0)["Y"], 2.0)


def test_collapse_for_negative_p0_at_high_r():
    assert mf.mean_field(-1.0, 10.0).regime == "collapsed"
    assert mf.mean_field(-1.0, 1e-3).regime == "incompatible"
    assert np.isnan(mf.mean_field(-1.0, 10.0).G)


def _slope(x, err):
    return np.polyfit(np.log(x), np.log(err), 1)[0]


@pytest.mark.parametrize("p0", [0.5, 2.0, 3.3])
def test_low_r_expansions_are_first_order(p0):
    r = np.logspace(-5, -3.5, 6)
    exact = mf.mean_field(p0, r)
    approx = mf.low_r(p0, r)
    for key in ("p", "a", "tension", "G", "K", "Y", "nu"):
        err = np.abs(approx[key] - getattr(exact, key))
        # error O(r^2): slope 2 in log-log
        assert abs(_slope(r, err) - 2.0) < 0.05, key


@pytest.mark.parametrize("p0", [0.5, 2.0, 3.3])
def test_high_r_expansions(p0):
    r = np.logspace(3.5, 5, 6)
    exact = mf.mean_field(p0, r)
    approx = mf.high_r(p0, r)
    order = {"p": 2, "a": 2, "G": 2, "nu": 2, "tension": 1, "K": 1, "Y": 1}
    for key, k in order.items():
        err = np.abs(approx[key] - getattr(exact, key))
        # error O(1/r^k): slope -k in log-log
        assert abs(_slope(r, err) + k) < 0.05, key


def test_seed_high_r_shear_term_is_wrong():
    """CONVENTIONS §1: the printed 1/r term leaves an O(1/r) error."""
    p0, r = 2.0, np.logspace(3.5, 5, 6)
    exact = mf.mean_field(p0, r).G
    printed = 0.5 * (1 - p0**2 / PS**2) - (PS**2 - p0**2) ** 2 / (PS**6 * r)
    assert abs(_slope(r, np.abs(printed - exact)) + 1) < 0.05
