"""The compiled field lookup returns bit-for-bit the numpy bilinear formulation."""
import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner.critics import field_lookup


def _numpy_lookup(field, x, y):
    """The formulation the planner used before it was compiled (and its specification)."""
    h, w = field.dist.shape
    u = (np.asarray(x) - field.origin[0]) * (1.0 / field.resolution) - 0.5
    v = (np.asarray(y) - field.origin[1]) * (1.0 / field.resolution) - 0.5
    c0, r0 = np.floor(u), np.floor(v)
    fu, fv = u - c0, v - r0
    inside = (r0 >= -1) & (r0 < h) & (c0 >= -1) & (c0 < w)
    r = np.clip(r0, -1, h - 1).astype(np.int64)
    c = np.clip(c0, -1, w - 1).astype(np.int64)
    d = np.pad(field.dist, 1, mode="edge")
    top = d[r + 1, c + 1] * (1.0 - fu) + d[r + 1, c + 2] * fu
    bot = d[r + 2, c + 1] * (1.0 - fu) + d[r + 2, c + 2] * fu
    return np.where(inside, top * (1.0 - fv) + bot * fv, 0.0)


def _field(seed=0):
    rng = np.random.default_rng(seed)
    occ = rng.random((37, 53)) < 0.05
    return DistanceField.from_occupancy(occ, (-1.3, 0.7), 0.05)


def test_same_bits_as_numpy_inside_on_the_border_and_outside():
    f = _field()
    rng = np.random.default_rng(1)
    # the grid spans x in [-1.3, 1.35], y in [0.7, 2.55]; sample beyond it on every side
    x = rng.uniform(-1.5, 1.6, (400, 30))
    y = rng.uniform(0.5, 2.8, (400, 30))
    got = field_lookup(f, x, y)
    assert got.shape == x.shape and got.dtype == np.float64
    assert np.array_equal(got, _numpy_lookup(f, x, y))
    assert (got[(x < -1.3 - 0.025) | (y > 2.55 + 0.025)] == 0.0).all()


def test_cell_centres_broadcasting_and_non_finite_points():
    f = _field(2)
    r, c = np.mgrid[0:37, 0:53]
    xc, yc = -1.3 + (c + 0.5) * 0.05, 0.7 + (r + 0.5) * 0.05
    assert np.allclose(field_lookup(f, xc, yc), f.dist, atol=1e-6)   # at a centre: its value
    col = field_lookup(f, np.array([[0.0], [0.5]]), np.array([1.0, 1.5, 2.0]))
    assert col.shape == (2, 3)
    assert np.array_equal(col, _numpy_lookup(f, *np.broadcast_arrays(
        np.array([[0.0], [0.5]]), np.array([1.0, 1.5, 2.0]))))
    assert field_lookup(f, np.array([np.nan, np.inf]), np.array([1.0, 1.0])).tolist() == [0, 0]
