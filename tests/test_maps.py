"""Hammerstein input maps: exact inverses and validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ehb.maps import InputMap


def test_dead_zone_map_by_hand() -> None:
    m = InputMap.dead_zone(0.3)
    # u = (v - 0.3)/0.7 above the dead zone
    assert float(m(0.2)) == 0.0
    assert float(m(0.65)) == pytest.approx(0.5)
    assert float(m.inverse(0.5)) == pytest.approx(0.65)
    assert float(m.inverse(0.0)) == 0.0
    assert m.dead_zone_end == pytest.approx(0.3)


@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
       st.floats(1e-6, 1.0))
def test_inverse_is_exact(increments: list[float], u: float) -> None:
    # a random monotone map: flat dead zone, increasing part, saturation
    inc = np.array(increments) + 0.01
    u_pts = np.concatenate([[0.0, 0.0], np.cumsum(inc) / inc.sum(), [1.0]])
    v_pts = np.linspace(0.0, 1.0, u_pts.size)
    m = InputMap(v_pts, u_pts)
    assert float(m(m.inverse(u))) == pytest.approx(u, abs=1e-12)
    assert m.inverse_scalar(u) == pytest.approx(float(m.inverse(u)), abs=1e-12)


@pytest.mark.parametrize("v, u", [
    ([0.0, 0.5], [0.0, 1.0]),          # v must end at 1
    ([0.0, 1.0], [0.1, 1.0]),          # f(0) = 0
    ([0.0, 0.6, 1.0], [0.0, 0.8, 0.5]),  # monotone
    ([0.0, 1.0, 1.0], [0.0, 0.5, 1.0]),  # strictly increasing v
])
def test_invalid_maps(v: list[float], u: list[float]) -> None:
    with pytest.raises(ValueError):
        InputMap(np.array(v), np.array(u))
