"""Figures 7-8 show what section 4.1 says about the two methods, on Table 3's plane."""

from __future__ import annotations

import numpy as np
import pytest

from app.repro.surfaces import Table3, force_curves, potentials


def test_table3_k_r3_is_the_printed_100():
    assert Table3().k_r3 == pytest.approx(100.0, abs=0.01)


def test_figure7_is_table3s_scene():
    """The surfaces' geometry: every attraction is zero at the goal and grows away from it;
    APF's repulsion is positive exactly inside d_0 of the obstacle and infinite on it, IAPF's
    bounded repulsion keeps its surface finite everywhere."""
    t = Table3()
    s = potentials(t, n=101)  # grid step 0.1: the obstacle (3, 3) is the node [30, 30]
    d_a = np.hypot(s["x"] - t.goal[0], s["y"] - t.goal[1])
    d_r = np.hypot(s["x"] - t.obstacle[0], s["y"] - t.obstacle[1])
    for name in ("apf_attractive", "iapf_attractive"):
        u = s[name]
        assert u[0, 0] == pytest.approx(0.0, abs=1e-12) and np.all(u >= -1e-12)
        order = np.argsort(d_a, axis=None)  # larger goal distance, larger potential
        assert np.all(np.diff(u.ravel()[order]) >= -1e-9)
    inside = d_r < t.d_0
    assert np.all(s["apf_repulsive"][~inside] == 0.0)
    assert np.all(s["apf_repulsive"][inside] > 0.0)
    assert np.isinf(s["apf_repulsive"][30, 30])
    assert np.all(np.isfinite(s["iapf_repulsive"]))


def test_figure8_curves_are_the_slopes_of_figure7s_surfaces():
    """Along the x axis the goal distance is x: the force curves of Figure 8 equal the
    negative slope of Figure 7's attractive surfaces there (central differences), so the
    two figures draw one field each, consistently."""
    t = Table3()
    s = potentials(t, n=1001)  # step 0.01 along x on the row y = 0
    x, step = s["x"][0], s["x"][0, 1] - s["x"][0, 0]
    curves = force_curves(t, n=4001)
    for name in ("apf_attractive", "iapf_attractive"):
        slope = np.gradient(s[name][0], step)[1:-1]
        force = np.interp(x[1:-1], curves["d_a"], curves[name])
        np.testing.assert_allclose(force, slope, rtol=2e-3, atol=2e-3)


def test_iapf_pulls_harder_near_the_goal_and_pushes_with_a_bounded_force():
    """Section 4.1's two claims: close to the goal IAPF's attraction exceeds APF's fading
    k_a d (so an obstacle near the goal cannot hold the point off: TPNR), and IAPF's
    repulsion is at most U_r,max, while APF's grows without bound towards the obstacle."""
    t = Table3()
    c = force_curves(t, n=401)
    near = (c["d_a"] > 0.3) & (c["d_a"] < 3.5)
    assert np.all(c["iapf_attractive"][near] > c["apf_attractive"][near])
    assert np.nanmax(c["iapf_repulsive"]) <= t.u_r_max
    assert c["iapf_repulsive"][0] == pytest.approx(t.u_r_max / (1 + np.exp(-t.k_r2)), rel=1e-12)
    close = c["apf_repulsive"][1:6]  # the first distances after contact
    assert np.all(np.diff(close) < 0) and close[0] > 100 * t.u_r_max
