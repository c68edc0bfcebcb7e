"""Figures 7-8 read the core's field functions: the vectorised values are the scalar ones."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.planning import fields
from app.repro.surfaces import Table3, force_curves, potentials


def test_table3_k_r3_is_the_printed_100():
    assert Table3().k_r3 == pytest.approx(100.0, abs=0.01)


def test_surfaces_and_curves_are_the_core_functions():
    t = Table3()
    s = potentials(t, n=11)
    i, j = 4, 7  # grid point (7, 4)
    x, y = s["x"][i, j], s["y"][i, j]
    d_a, d_r = np.hypot(x, y), np.hypot(x - 3.0, y - 3.0)
    assert s["apf_attractive"][i, j] == fields.apf_attractive_potential(d_a, t.k_a)
    assert s["iapf_attractive"][i, j] == fields.iapf_attractive_potential(d_a, 1.0, 50.0, 5.0, 10.0, 0.0)
    assert s["iapf_repulsive"][i, j] == fields.iapf_repulsive_potential(d_r, 50.0, 4.0, 8.0, t.k_r3, 5.0)
    c = force_curves(t, n=9)
    for k, d in enumerate(c["d_a"]):
        assert c["iapf_attractive"][k] == fields.iapf_attractive_force(d, 1.0, 50.0, 5.0, 10.0, 0.0)
    for k, d in enumerate(c["d_r"]):
        assert c["iapf_repulsive"][k] == fields.iapf_repulsive_force(d, 50.0, 4.0, 8.0, 5.0)
    # the repulsion is bounded for IAPF and unbounded for APF
    assert np.nanmax(c["iapf_repulsive"]) <= 50.0
    assert np.isinf(c["apf_repulsive"][0])
