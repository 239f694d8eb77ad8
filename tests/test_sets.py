"""The sets an estimate carries: support functions against independent references.

Box: h(v) is the maximum of vᵀx over the box's 2ⁿ vertices. Ellipsoid: h(v) = vᵀc + κ‖Lᵀv‖ with
P = L Lᵀ (the image of the unit ball under x = c + κ L z), and no sampled boundary point lies
beyond it; the hull is the band c ± κ √diag P.
"""

import itertools

import numpy as np
import pytest

from ubfmpc.sets import Box, Ellipsoid


def test_box_support_is_the_maximum_over_its_vertices():
    rng = np.random.default_rng(1)
    lo = rng.uniform(-2, 0, 3)
    box = Box(lo, lo + rng.uniform(0.1, 2, 3))
    vertices = np.array(list(itertools.product(*zip(box.lo, box.hi, strict=True))))
    V = rng.standard_normal((3, 20))
    np.testing.assert_allclose(box.support(V), (vertices @ V).max(axis=0), rtol=1e-14)
    assert box.support(V[:, 0]) == pytest.approx(float((vertices @ V[:, 0]).max()), rel=1e-14)
    assert box.contains(box.centre) and all(box.contains(v) for v in vertices)
    assert not box.contains(box.hi + 1e-9) and box.contains(box.hi + 1e-9, tol=1e-8)
    assert box.hull() is box


def test_ellipsoid_support_hull_and_membership():
    rng = np.random.default_rng(2)
    L = np.tril(rng.standard_normal((3, 3))) + 2 * np.eye(3)
    P, c, kappa = L @ L.T, rng.standard_normal(3), 3.0
    ell = Ellipsoid(c, P, kappa)
    V = rng.standard_normal((3, 15))
    np.testing.assert_allclose(
        ell.support(V), V.T @ c + kappa * np.linalg.norm(L.T @ V, axis=0), rtol=1e-12
    )
    z = rng.standard_normal((3, 2000))
    boundary = c[:, None] + kappa * L @ (z / np.linalg.norm(z, axis=0))  # points on the surface
    assert np.all(V.T @ boundary <= ell.support(V)[:, None] + 1e-9)
    hull = ell.hull()
    np.testing.assert_allclose(hull.hi, c + kappa * np.sqrt(np.diag(P)), rtol=1e-14)
    np.testing.assert_allclose(hull.lo, c - kappa * np.sqrt(np.diag(P)), rtol=1e-14)
    assert ell.contains(c) and ell.contains(boundary[:, 0], tol=1e-9)
    assert not ell.contains(c + 1.01 * (boundary[:, 0] - c))


def test_a_flat_ellipsoid_holds_only_points_in_its_plane():
    ell = Ellipsoid(np.zeros(2), np.diag([1.0, 0.0]), 1.0)
    assert ell.contains(np.array([0.5, 0.0]))
    assert not ell.contains(np.array([0.5, 1e-6]))
    np.testing.assert_allclose(ell.support(np.eye(2)), [1.0, 0.0])
