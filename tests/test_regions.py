"""Region shapes: exact signed distances against brute-force constructions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pibb_tl.regions import Box, Cylinder, Region, Sphere, region_from_dict

SETTINGS = settings(max_examples=150, deadline=None)


def box_oracle(p, c, h):
    """Outside: distance to the nearest point of the box (clamp); inside: minus distance to the nearest face."""
    lo, hi = np.asarray(c) - h, np.asarray(c) + h
    if np.all((lo <= p) & (p <= hi)):
        return -min(min(p[i] - lo[i], hi[i] - p[i]) for i in range(len(p)))
    return float(np.linalg.norm(p - np.clip(p, lo, hi)))


def cylinder_oracle(p, c, r, hh):
    v = np.asarray(p) - c
    radial = float(np.hypot(v[0], v[1]))
    if len(p) == 2:
        return radial - r
    if radial <= r and abs(v[2]) <= hh:
        return -min(r - radial, hh - abs(v[2]))
    # nearest point of the solid cylinder: clamp the radius and the height
    return float(np.hypot(max(radial - r, 0.0), max(abs(v[2]) - hh, 0.0)))


coords = st.floats(-2, 2, allow_nan=False)
sizes = st.floats(0.05, 1.0)


@SETTINGS
@given(st.integers(2, 3).flatmap(lambda d: st.tuples(st.lists(coords, min_size=d, max_size=d),
                                                     st.lists(sizes, min_size=d, max_size=d),
                                                     st.lists(st.lists(coords, min_size=d, max_size=d), min_size=1, max_size=5))))
def test_box_exact(args):
    c, h, pts = args
    box = Box(c, h)
    P = np.array(pts)
    got = box.signed_distance(P)
    want = [box_oracle(p, np.array(c), np.array(h)) for p in P]
    np.testing.assert_allclose(got, want, atol=1e-12)


@SETTINGS
@given(st.integers(2, 3).flatmap(lambda d: st.tuples(st.lists(coords, min_size=d, max_size=d), sizes, sizes,
                                                     st.lists(st.lists(coords, min_size=d, max_size=d), min_size=1, max_size=5))))
def test_cylinder_exact(args):
    c, r, hh, pts = args
    cyl = Cylinder(c, r, hh)
    P = np.array(pts)
    want = [cylinder_oracle(p, np.array(c), r, hh) for p in P]
    np.testing.assert_allclose(cyl.signed_distance(P), want, atol=1e-12)


@SETTINGS
@given(st.integers(2, 3).flatmap(lambda d: st.tuples(st.lists(coords, min_size=d, max_size=d), sizes,
                                                     st.lists(st.lists(coords, min_size=d, max_size=d), min_size=1, max_size=5))))
def test_sphere_exact(args):
    c, r, pts = args
    P = np.array(pts)
    want = np.linalg.norm(P - np.array(c), axis=1) - r
    np.testing.assert_allclose(Sphere(c, r).signed_distance(P), want, atol=1e-12)


def test_known_values_and_shapes():
    s = Sphere([0.25, 0.75], 0.1)
    assert s.signed_distance(np.array([0.25, 0.75])) == pytest.approx(-0.1)
    assert s.signed_distance(np.zeros((20, 101, 2))).shape == (20, 101)
    b = Box((0, 0, 0), (1, 2, 3))
    assert b.signed_distance([[0, 0, 0], [0, 0, 5], [2, 3, 3]]).tolist() == pytest.approx([-1, 2, np.sqrt(2)])
    c2 = Cylinder((0, 0), 1.0)  # 2-D: a circle
    assert c2.signed_distance([[3, 4]]).tolist() == pytest.approx([4.0])
    assert isinstance(s, Region) and isinstance(b, Region) and isinstance(c2, Region)
    assert s.dimension == 2 and b.dimension == 3
    assert hash(s) == hash(Sphere((0.25, 0.75), 0.1)) and s == Sphere(np.array([0.25, 0.75]), 0.1)
    assert isinstance(s.center, tuple)


def test_dimension_mismatch():
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        Sphere((0, 0, 0), 1).signed_distance(np.zeros((4, 2)))


@pytest.mark.parametrize("make, message", [
    (lambda: Sphere((0,), 1), "2 or 3 coordinates"),
    (lambda: Sphere((0, 0), 0), "radius must be a positive number"),
    (lambda: Sphere((0, np.nan), 1), "center must be finite"),
    (lambda: Box((0, 0), (1,)), "half_size must have 2 entries"),
    (lambda: Box((0, 0), (1, -1)), "positive"),
    (lambda: Cylinder((0, 0, 0), 1), "3-D cylinder needs half_height"),
])
def test_bad_fields(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize("region", [Sphere((0.2, 0.75), 0.12), Box((0, 0, 1), (1, 2, 3)),
                                    Cylinder((0, 0, 0.5), 0.1, 0.2), Cylinder((1, 2), 0.3)])
def test_dict_round_trip(region):
    d = region.to_dict()
    assert region_from_dict(d, where="regions.A") == region


@pytest.mark.parametrize("d, message", [
    ({"center": [0, 0], "radius": 1}, "regions.A: missing field 'shape'"),
    ({"shape": "cube", "center": [0, 0]}, "regions.A: unknown shape 'cube'"),
    ({"shape": "sphere", "center": [0, 0]}, "regions.A: missing field 'radius'"),
    ({"shape": "sphere", "center": [0, 0], "radius": 1, "colour": "red"}, "regions.A: unknown field 'colour'"),
    ({"shape": "box", "center": [0, 0], "half_size": [1, 0]}, "regions.A: every half_size entry must be a positive"),
    ({"shape": "sphere", "center": "ab", "radius": 1}, "regions.A: center must be finite"),
    ([1, 2], "regions.A: a region must be a table"),
])
def test_region_from_dict_errors(d, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        region_from_dict(d, where="regions.A")
