"""The zonotope filter (estimators/zono.py) and the Zonotope set, against independent references:
brute-force vertices (support functions), ``scipy.optimize.linprog`` (membership, the exact
polytope posterior over (x_0, ν_1..k), the bounding box of a box ∩ strip), the paper-mode UBF run
on the same data, and the enclosure invariant of a simulated exact model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog

from ubfmpc.estimators.base import EmptyIntersectionError, EstimatorSettings
from ubfmpc.estimators.ubf import UBF
from ubfmpc.estimators.zono import (
    ZONO,
    ZonoOptions,
    clip_strip,
    reduce_girard,
    strip_update,
    time_update,
)
from ubfmpc.sets import Box, Zonotope

TOL = 1e-9  # rounding of a few hundred steps on states of size ≲ 10: what "inside" allows


def vertices(c: np.ndarray, G: np.ndarray) -> np.ndarray:
    """All points c + G ξ, ξ ∈ {−1, 1}^q (columns; q small): the zonotope's vertices among them."""
    xi = np.array(list(itertools.product((-1.0, 1.0), repeat=G.shape[1]))).T
    return c[:, None] + G @ xi


def stable_system(rng: np.random.Generator, n: int, ny: int, unit_rows: bool):
    """A random stable discrete (A, B, C): spectral radius 0.97; C unit rows or dense."""
    A = rng.standard_normal((n, n))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, 2))
    if unit_rows:
        C = np.eye(n)[rng.choice(n, ny, replace=False)] * rng.uniform(0.5, 2.0, (ny, 1))
    else:
        C = rng.standard_normal((ny, n))
    return A, B, C


def simulate(rng, A, B, C, rho, r, x0, T, u_scale=1.0):
    """x_k, u_{k−1}, y_k for k = 1..T of the exact model, the noise often at its bounds."""
    xs, us, ys, x = [], [], [], x0
    for k in range(T):
        u = u_scale * np.array([np.sin(0.1 * k), np.cos(0.23 * k)])[: B.shape[1]]
        nu = rng.uniform(-rho, rho) if k % 3 else rho * rng.choice((-1.0, 1.0), rho.size)
        x = A @ x + B @ u + nu
        e = rng.uniform(-r, r) if k % 2 else r * rng.choice((-1.0, 1.0), r.size)
        xs.append(x), us.append(u), ys.append(C @ x + e)
    return xs, us, ys


def two_mass(Ts: float = 0.01):
    """Two masses on springs (wall–m₁–m₂), light damping (ζ ≈ 0.01), force on m₂; the
    positions measured. x = (p₁, p₂, v₁, v₂); ZOH at Ts. ρ, r, prior half-widths for a sensor
    of 1 mm and a few mm/s of unknown drift per second."""
    k, c = 4.0, 0.02
    Ac = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-2 * k, k, -2 * c, c], [k, -k, c, -c]])
    Bc = np.array([[0.0], [0.0], [0.0], [1.0]])
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 5))]]) * Ts)
    A, B = M[:4, :4], M[:4, 4:]
    C = np.hstack((np.eye(2), np.zeros((2, 2))))
    return A, B, C, np.array([1e-5, 1e-5, 1e-4, 1e-4]), np.array([1e-3, 1e-3]), np.full(4, 0.05)


# --------------------------------------------------------------------------- the set


def test_zonotope_support_hull_and_membership_against_its_vertices():
    rng = np.random.default_rng(3)
    c, G = rng.standard_normal(3), rng.standard_normal((3, 5))
    Z = Zonotope(c, G)
    V, P = rng.standard_normal((3, 25)), vertices(c, G)
    np.testing.assert_allclose(Z.support(V), (V.T @ P).max(axis=1), rtol=1e-13)
    assert Z.support(V[:, 0]) == pytest.approx(float((V[:, 0] @ P).max()), rel=1e-13)
    hull = Z.hull()
    np.testing.assert_allclose(hull.lo, P.min(axis=1), rtol=1e-13)
    np.testing.assert_allclose(hull.hi, P.max(axis=1), rtol=1e-13)
    w = rng.dirichlet(np.ones(P.shape[1]))
    assert Z.contains(P @ w) and Z.contains(P[:, 7], tol=1e-9) and Z.contains(c)
    outside = c + 1.001 * (P[:, int(np.argmax(V[:, 0] @ P))] - c)
    assert not Z.contains(outside) and not Z.contains(hull.hi)  # the hull's corner is not in Z


def test_zonotope_maps_sums_and_bounds():
    rng = np.random.default_rng(4)
    c, G, M = rng.standard_normal(2), rng.standard_normal((2, 3)), rng.standard_normal((3, 2))
    Z, box = Zonotope(c, G), Box(np.array([-1.0, 0.0]), np.array([0.5, 2.0]))
    V = rng.standard_normal((3, 10))
    np.testing.assert_allclose(Z.linear_map(M).support(V), Z.support(M.T @ V), rtol=1e-13)
    W = V[:2]
    np.testing.assert_allclose(Z.plus(box).support(W), Z.support(W) + box.support(W), rtol=1e-13)
    as_zono = Zonotope.from_box(box).hull()
    (
        np.testing.assert_array_equal(as_zono.lo, box.lo),
        np.testing.assert_array_equal(as_zono.hi, box.hi),
    )
    cut = Zonotope(c, G, box)
    np.testing.assert_allclose(cut.support(W), np.minimum(Z.support(W), box.support(W)))
    hull = cut.hull()
    assert np.all(hull.lo >= box.lo) and np.all(hull.hi <= box.hi)
    inside = vertices(c, G)[:, 0]
    assert cut.contains(inside, 1e-9) == box.contains(inside, 1e-9)


# --------------------------------------------------------------------------- the pure steps


def test_time_update_is_exact_against_brute_force_vertices():
    """Support of A Z ⊕ {B u} ⊕ [−ρ, ρ] equals the maximum over the Minkowski sum's vertex
    candidates: every (A x + B u + ν) with x a vertex of Z and ν a vertex of the box."""
    rng = np.random.default_rng(5)
    c, G, A = rng.standard_normal(3), rng.standard_normal((3, 4)), rng.standard_normal((3, 3))
    Bu, rho = rng.standard_normal(3), rng.uniform(0.1, 1.0, 3)
    c1, G1 = time_update(c, G, A, Bu, rho)
    assert G1.shape == (3, 7)
    box = vertices(np.zeros(3), np.diag(rho))
    pts = ((A @ vertices(c, G) + Bu[:, None])[:, :, None] + box[:, None, :]).reshape(3, -1)
    V = rng.standard_normal((3, 30))
    np.testing.assert_allclose(Zonotope(c1, G1).support(V), (V.T @ pts).max(axis=1), rtol=1e-12)


def test_strip_update_encloses_the_exact_intersection():
    """Points of Z ∩ strip (sampled, and the LP's extreme points along random directions) lie in
    the updated zonotope; its support never falls below the LP support of Z ∩ strip."""
    rng = np.random.default_rng(6)
    n, q = 3, 6
    c, G, h = rng.standard_normal(n), rng.standard_normal((n, q)), rng.standard_normal(n)
    y, r = float(h @ c) + 0.7, 0.4
    c1, G1 = strip_update(c, G, h, y, r)
    Z1 = Zonotope(c1, G1)
    for v in rng.standard_normal((12, n)):
        res = linprog(
            -(v @ G), A_ub=np.vstack((h @ G, -(h @ G))),
            b_ub=[y + r - h @ c, r - y + h @ c], bounds=[(-1, 1)] * q, method="highs",
        )  # fmt: skip
        assert res.status == 0
        x = c + G @ res.x
        assert Z1.contains(x, TOL)
        assert Z1.support(v) >= v @ x - TOL


def test_strip_update_gain_minimises_the_f_radius():
    """Combastel 2015's λ: no perturbation of it gives a smaller ‖[(I − λhᵀ)G, rλ]‖_F."""
    rng = np.random.default_rng(7)
    c, G, h, r = rng.standard_normal(4), rng.standard_normal((4, 7)), rng.standard_normal(4), 0.3
    _, G1 = strip_update(c, G, h, 0.0, r)
    lam = G1[:, -1] / r

    def f_radius(lam: np.ndarray) -> float:
        return float(np.linalg.norm(np.hstack((G - np.outer(lam, h @ G), r * lam[:, None]))))

    best = f_radius(lam)
    for d in rng.standard_normal((50, 4)):
        assert f_radius(lam + 1e-3 * d) > best


def test_girard_reduction_encloses_and_bounds_the_generator_count():
    rng = np.random.default_rng(8)
    n, q = 3, 7
    c, G = rng.standard_normal(n), rng.standard_normal((n, q))
    G[:, 2] *= 1e-3  # a small generator, the first to go
    for q_max in (n, 5, 6):
        R = reduce_girard(G, q_max)
        assert R.shape == (n, q_max)
        V = rng.standard_normal((n, 200))
        assert np.all(Zonotope(c, R).support(V) >= Zonotope(c, G).support(V) - 1e-12)
        reduced = Zonotope(c, R)
        assert all(reduced.contains(x, TOL) for x in vertices(c, G).T)
    np.testing.assert_array_equal(reduce_girard(G, q), G)
    kept = reduce_girard(G, 6)[:, :3]  # 7 − 6 + 3 = 4 generators go into a box of 3
    idx = [int(np.flatnonzero((g[:, None] == G).all(axis=0))[0]) for g in kept.T]
    assert idx == sorted(idx) and 2 not in idx  # kept in order; the small one went


def test_clip_strip_is_the_tight_box_of_box_and_strip():
    """Against 2n linprog bounds of {lo ≤ x ≤ hi, |y − hᵀx| ≤ r}, for dense and unit rows."""
    rng = np.random.default_rng(9)
    for h in (rng.standard_normal(4), np.array([0.0, -2.0, 0.0, 0.0])):
        lo = rng.uniform(-2, 0, 4)
        hi = lo + rng.uniform(0.5, 2, 4)
        y, r = float(h @ (0.5 * (lo + hi))) + 0.3, 0.25
        c_lo, c_hi, ok = clip_strip(lo, hi, h, y, r, 1e-9)
        assert ok
        A_ub, b_ub = np.vstack((h, -h)), [y + r, r - y]
        for j in range(4):
            e = np.eye(4)[j]
            for sign, edge in ((1.0, c_lo[j]), (-1.0, c_hi[j])):
                res = linprog(sign * e, A_ub=A_ub, b_ub=b_ub, bounds=list(zip(lo, hi, strict=True)))
                assert sign * res.fun == pytest.approx(edge, abs=1e-9)
    assert not clip_strip(lo, hi, np.ones(4), float(hi.sum()) + 1.0, 0.5, 1e-9)[2]


# --------------------------------------------------------------------------- the filter


@pytest.mark.parametrize("unit_rows", [True, False])
def test_the_set_contains_the_true_state_at_every_step(unit_rows):
    """Exact model, true bounds, the noise often at its bounds: over 24 seeds (n = 4…8, one to
    three outputs, orders 1 to 20) the true x_k is in the zonotope ∩ box (an LP) and in the
    hull at every step; no event."""
    for seed in range(24):
        rng = np.random.default_rng(100 + seed)
        n, ny = int(rng.integers(4, 9)), int(rng.integers(1, 4))
        A, B, C = stable_system(rng, n, ny, unit_rows)
        rho, r = rng.uniform(0.01, 0.1, n), rng.uniform(0.01, 0.2, ny)
        x0 = rng.standard_normal(n)
        half = rng.uniform(0.1, 1.0, n)
        prior = x0 + rng.uniform(-half, half)
        s = EstimatorSettings(rho, r, prior - half, prior + half, C)
        f = ZONO(s, ZonoOptions(order=int(rng.choice([1, 3, 10, 20]))))
        f.initial()
        for k, (x, u, y) in enumerate(zip(*simulate(rng, A, B, C, rho, r, x0, 60), strict=True)):
            est = f.step(u, A, B, y)
            assert est.events == 0
            assert est.set.hull().contains(x, TOL), (seed, k)
            assert est.set.hull().contains(est.x_hat)
            if k % 4 == 0:
                assert est.set.contains(x, TOL), (seed, k)
            assert est.set.G.shape[1] <= f.q_max


def test_on_the_robot_model_the_set_holds_the_true_state():
    """The robot's own discrete model at the true state (A_k, B_k change every step: the
    ``discrete`` plant under state feedback), its bounds (ρ = 10⁻⁶, r = 1 mm, the noise often at
    its bounds), 400 steps of the input 0.1·(cos, cos, −cos, −cos) on 5 seeds: the true state is
    in the hull at every step and in the set (LP) every 20th, no event, and the box never leaves
    the paper-mode UBF's."""
    from ubfmpc.discretize import zoh
    from ubfmpc.plants.pkm4rrr import PKM

    plant = PKM()
    C = np.hstack((np.eye(3), np.zeros((3, 3))))
    rho, r = np.full(6, 1e-6), np.full(3, 1e-3)
    half = np.r_[np.full(3, 1e-3), np.full(3, 1e-6)]
    for seed in range(5):
        rng = np.random.default_rng(300 + seed)
        x = np.zeros(6)
        prior = x + rng.uniform(-half, half)
        s = EstimatorSettings(rho, r, prior - half, prior + half, C)
        f, ubf = ZONO(s, ZonoOptions(order=10)), UBF(s)
        for k in range(400):
            wave = np.cos(2 * np.pi * 0.01 * k * np.array([0.5, 0.8]))
            u = 0.1 * np.r_[wave, -wave]
            A, B = zoh(*plant.linear_like(x), 0.01)
            x = A @ x + B @ u + rho * rng.choice((-1.0, 1.0), 6)
            y = C @ x + rng.uniform(-r, r)
            z, b = f.step(u, A, B, y), ubf.step(u, A, B, y)
            assert z.events == 0 and z.set.hull().contains(x, TOL), (seed, k)
            assert k % 20 or z.set.contains(x, TOL), (seed, k)
            assert np.all(z.x_lo >= b.x_lo - TOL) and np.all(z.x_hi <= b.x_hi + TOL)


def exact_support(A, B, C, rho, r, lo, hi, us, ys, V):
    """max vᵀx_k over the exact posterior {x_k : x_0 ∈ [lo, hi], |ν_j| ≤ ρ, |y_j − C x_j| ≤ r,
    j = 1..k}: an LP in (x_0, ν_1..ν_k), x_j = A x_{j−1} + B u_{j−1} + ν_j, for each column v."""
    n, k = A.shape[0], len(ys)
    N = n * (k + 1)
    M, m = np.hstack((np.eye(n), np.zeros((n, N - n)))), np.zeros(n)  # x_0 = M z + m
    rows, lo_b, hi_b = [], [], []
    for j in range(k):
        M = A @ M
        M[:, n * (j + 1) : n * (j + 2)] += np.eye(n)
        m = A @ m + B @ us[j]
        rows.append(C @ M), lo_b.append(ys[j] - r - C @ m), hi_b.append(ys[j] + r - C @ m)
    G = np.vstack(rows)
    A_ub, b_ub = np.vstack((G, -G)), np.r_[np.concatenate(hi_b), -np.concatenate(lo_b)]
    bounds = [*zip(lo, hi, strict=True), *[(-p, p) for p in np.tile(rho, k)]]
    out = []
    for v in V.T:
        res = linprog(-(v @ M), A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        assert res.status == 0
        out.append(-res.fun + v @ m)
    return np.array(out)


def test_the_support_encloses_the_exact_polytope_posterior():
    """n = 2 and 3, one output: along 20 random directions, for k = 1..8, the zonotope's
    support ≥ the exact posterior's (an LP over (x_0, ν_1..k)); the excess, relative to the
    posterior's width along v, is printed and bounded (a filter returning a huge set fails)."""
    excess = []
    for seed, n in ((0, 2), (1, 3)):
        rng = np.random.default_rng(seed)
        A, B, C = stable_system(rng, n, 1, unit_rows=False)
        rho, r = np.full(n, 0.05), np.array([0.1])
        x0, half = np.zeros(n), np.full(n, 0.5)
        s = EstimatorSettings(rho, r, x0 - half, x0 + half, C)
        f = ZONO(s, ZonoOptions(order=10))
        f.initial()
        _, us, ys = simulate(rng, A, B, C, rho, r, x0, 8)
        V = rng.standard_normal((n, 20))
        for k in range(8):
            est = f.step(us[k], A, B, ys[k])
            exact = exact_support(
                A, B, C, rho, r, x0 - half, x0 + half, us[: k + 1], ys[: k + 1], V
            )
            width = exact + exact_support(
                A, B, C, rho, r, x0 - half, x0 + half, us[: k + 1], ys[: k + 1], -V
            )
            for z in (est.set, Zonotope(est.set.c, est.set.G)):
                h = z.support(V)
                assert np.all(h >= exact - TOL), (n, k)
                excess.extend((h - exact) / width)
    print(
        f"zonotope support above the exact posterior's, in its width along v: "
        f"median {np.median(excess):.3f}, max {max(excess):.3f}"
    )
    assert max(excess) < 1.0


def test_the_box_is_never_wider_than_the_paper_mode_ubf_box():
    """Unit-row C (one output per measured state): on the same data, at every step and on every
    coordinate, the reported box lies inside the paper-mode UBF's (strip ∩ previous on the
    measured coordinates, the interval time update on the others)."""
    for seed in range(10):
        rng = np.random.default_rng(200 + seed)
        n, ny = int(rng.integers(4, 9)), int(rng.integers(1, 4))
        A, B, C = stable_system(rng, n, ny, unit_rows=True)
        rho, r = rng.uniform(0.01, 0.1, n), rng.uniform(0.01, 0.2, ny)
        x0 = rng.standard_normal(n)
        s = EstimatorSettings(rho, r, x0 - 1.0, x0 + 1.0, C)
        f, ubf = ZONO(s, ZonoOptions(order=int(rng.choice([1, 5, 20])))), UBF(s)
        for _, u, y in zip(*simulate(rng, A, B, C, rho, r, x0, 80), strict=True):
            z, b = f.step(u, A, B, y), ubf.step(u, A, B, y)
            assert np.all(z.x_lo >= b.x_lo - TOL) and np.all(z.x_hi <= b.x_hi + TOL)


def test_the_box_is_narrower_than_the_paper_mode_ubf_on_the_unmeasured_states():
    """The two-mass system, positions measured, a 20-s run (2000 steps at 10 ms), the open-loop
    input u = sat(sin 0.7t + ½ sin 2.3t): over the second half the mean box width of the
    velocities is below half the paper-mode UBF's (measured ≈ 0.05 at the default order)."""
    A, B, C, rho, r, half = two_mass()
    rng = np.random.default_rng(11)
    x0 = np.zeros(4)
    prior = x0 + rng.uniform(-half, half)
    s = EstimatorSettings(rho, r, prior - half, prior + half, C)
    f, ubf = ZONO(s), UBF(s)
    T, x, widths = 2000, x0, []
    for k in range(T):
        u = np.array([np.clip(np.sin(0.007 * k) + 0.5 * np.sin(0.023 * k), -1.0, 1.0)])
        x_new = A @ x + B @ u + rng.uniform(-rho, rho)
        y = C @ x_new + rng.uniform(-r, r)
        z, b = f.step(u, A, B, y), ubf.step(u, A, B, y)
        assert z.set.hull().contains(x_new, TOL)
        widths.append(((z.x_hi - z.x_lo)[2:], (b.x_hi - b.x_lo)[2:]))
        x = x_new
    zw, bw = (np.mean([w[i] for w in widths[T // 2 :]], axis=0) for i in (0, 1))
    print(f"velocities' mean box width, 2nd half: zono {zw}, paper UBF {bw}, ratio {zw / bw}")
    assert np.all(zw < 0.5 * bw)


def test_same_data_same_numbers_and_initial_resets():
    rng = np.random.default_rng(12)
    A, B, C = stable_system(rng, 5, 2, unit_rows=False)
    rho, r = np.full(5, 0.05), np.full(2, 0.1)
    s = EstimatorSettings(rho, r, -np.ones(5), np.ones(5), C)
    data = list(zip(*simulate(rng, A, B, C, rho, r, np.zeros(5), 40), strict=True))
    f, g = ZONO(s, ZonoOptions(order=3)), ZONO(s, ZonoOptions(order=3))

    def run(filt):
        filt.initial()
        return [filt.step(u, A, B, y) for _, u, y in data]

    first, again, other = run(f), run(f), run(g)
    for a, b, c in zip(first, again, other, strict=True):
        for e in (b, c):
            assert np.array_equal(a.x_hat, e.x_hat) and np.array_equal(a.set.G, e.set.G)
            assert np.array_equal(a.x_lo, e.x_lo) and np.array_equal(a.x_hi, e.x_hi)


def outlier_filter(on_empty: str) -> tuple[ZONO, tuple]:
    """A filter one step from a measurement 10 r beyond anything the prediction allows."""
    A, B, C = np.eye(2), np.zeros((2, 1)), np.array([[1.0, 0.0]])
    s = EstimatorSettings([0.01, 0.01], [0.1], [-1.0, -1.0], [1.0, 1.0], C)
    return ZONO(s, ZonoOptions(on_empty=on_empty)), (np.zeros(1), A, B, np.array([2.11]))


def test_on_empty_raise_names_the_output():
    f, args = outlier_filter("raise")
    with pytest.raises(EmptyIntersectionError, match=r"k=1: .*output\(s\) \[0\]"):
        f.step(*args)


def test_on_empty_skip_keeps_the_prediction():
    f, args = outlier_filter("skip")
    est = f.step(*args)
    assert est.events == 1 and f.n_events == 1
    np.testing.assert_allclose(est.x_lo, [-1.01, -1.01]), np.testing.assert_allclose(est.x_hi, 1.01)


def test_on_empty_inflate_r_meets_the_measurement():
    f, args = outlier_filter("inflate_r")
    est = f.step(*args)
    assert est.events == 1 and f.last_inflation == pytest.approx(11.0, rel=1e-6)
    assert est.x_hi[0] == pytest.approx(1.01, rel=1e-6) and est.x_lo[0] > 0.9
    assert est.set.hull().contains(est.x_hat)


@pytest.mark.parametrize("order", [0, -2, 1.5, True, "10"])
def test_the_order_must_be_a_positive_integer(order):
    with pytest.raises(ValueError, match=r"^order: expected (an integer|a value ≥ 1), got"):
        ZonoOptions(order=order)


def test_the_initial_set_is_the_prior_box_as_a_zonotope():
    s = EstimatorSettings([0.1, 0.1], [0.1], [-1.0, 0.0], [1.0, 4.0], [[1.0, 0.0]])
    est = ZONO(s).initial()
    assert isinstance(est.set, Zonotope) and est.set.G.shape == (2, 2)
    np.testing.assert_array_equal(est.x_lo, [-1.0, 0.0])
    np.testing.assert_array_equal(est.x_hi, [1.0, 4.0])
    np.testing.assert_array_equal(est.x_hat, [0.0, 2.0])


def test_rows_in_turn_give_the_joint_f_radius_update():
    """Two strips one after the other equal the joint update ⟨c + Λ(y − Cc), [(I − ΛC)G, ΛR]⟩,
    Λ = PCᵀ(CPCᵀ + R²)⁻¹, P = GGᵀ, R = diag r (column by column; the other order swaps the
    two new generators), up to rounding."""
    rng = np.random.default_rng(13)
    c, G, C = rng.standard_normal(4), rng.standard_normal((4, 6)), rng.standard_normal((2, 4))
    y, r = rng.standard_normal(2), np.array([0.3, 0.7])
    P = G @ G.T
    Lam = P @ C.T @ np.linalg.inv(C @ P @ C.T + np.diag(r**2))
    joint_c, joint_G = c + Lam @ (y - C @ c), np.hstack(((np.eye(4) - Lam @ C) @ G, Lam * r))
    c1, G1 = strip_update(*strip_update(c, G, C[0], y[0], r[0]), C[1], y[1], r[1])
    np.testing.assert_allclose(c1, joint_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(G1, joint_G, rtol=1e-12, atol=1e-12)
    c2, G2 = strip_update(*strip_update(c, G, C[1], y[1], r[1]), C[0], y[0], r[0])
    np.testing.assert_allclose(c2, joint_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(G2, joint_G[:, [0, 1, 2, 3, 4, 5, 7, 6]], rtol=1e-12, atol=1e-12)
