"""The 4-RRR PKM model against the independent references of docs/robot.md §12."""

import numpy as np
import pytest

from ubfmpc.plants.pkm4rrr import PKM, KinematicsError, PKMParams

Y1 = np.array([0.03, -0.02, 0.1])
YD1 = np.array([0.2, -0.15, 0.5])


@pytest.fixture(scope="module")
def robot() -> PKM:
    return PKM()


def test_vectors_at_home(robot: PKM) -> None:
    """§12 test vectors at y = 0, ẏ = 0 (printed to 6 decimals there)."""
    arms = robot.arms(np.zeros(3))
    np.testing.assert_allclose(arms.alpha, [-3.2213, -1.6505, -0.0797, 1.4910], atol=5e-5)
    np.testing.assert_allclose(arms.theta, [-1.4910, 0.0797, 1.6505, 3.2213], atol=5e-5)
    Ja_ref = [
        [0.322754, -4.038548, -0.308391],
        [4.038548, 0.322754, -0.308391],
        [-0.322754, 4.038548, -0.308391],
        [-4.038548, -0.322754, -0.308391],
    ]
    np.testing.assert_allclose(arms.Ja, Ja_ref, atol=1e-6)
    M, h, _ = robot.dynamics(np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(M, np.diag([3.448354, 3.448354, 0.02217994]), atol=1e-6)
    np.testing.assert_array_equal(h, 0.0)
    f, g = robot.f_g(np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(f, 0.0)
    g_ref = [
        [0.093597, 1.171152, -0.093597, -1.171152],
        [-1.171152, 0.093597, 1.171152, -0.093597],
        [-13.904031, -13.904031, -13.904031, -13.904031],
    ]
    np.testing.assert_allclose(g, g_ref, atol=1e-6)
    # symmetry: the ψ row of g is the same for all four drives
    assert np.ptp(g[2]) < 1e-12


def test_vectors_moving(robot: PKM) -> None:
    """§12 test vectors at y = (0.03, −0.02, 0.1), ẏ = (0.2, −0.15, 0.5)."""
    arms = robot.arms(Y1)
    np.testing.assert_allclose(arms.alpha, [-3.156167, -1.560102, -0.187201, 1.345046], atol=1e-6)
    np.testing.assert_allclose(arms.theta, [-1.396834, -0.026868, 1.486418, 3.249622], atol=1e-6)
    M, h, _ = robot.dynamics(Y1, YD1)
    M_ref = [
        [3.483382, -0.001724, -0.002065],
        [-0.001724, 3.433928, 0.011340],
        [-0.002065, 0.011340, 0.019855],
    ]
    np.testing.assert_allclose(M, M_ref, atol=1e-6)
    np.testing.assert_allclose(h, [0.094697, 0.067405, -0.015862], atol=1e-6)
    f, g = robot.f_g(Y1, YD1)
    np.testing.assert_allclose(f, [-0.026717, -0.022314, 0.808893], atol=1e-6)
    g_ref = [
        [0.192971, 1.141464, 0.090697, -1.217397],
        [-1.118739, 0.009628, 1.206980, -0.083086],
        [-14.87560, -12.22418, -12.13291, -15.27750],
    ]
    np.testing.assert_allclose(g, g_ref, atol=1e-5)


def test_vector_with_friction_and_input() -> None:
    """§12: b_v = 0.02, u = (0.1, −0.2, 0.05, 0.3) → ÿ = (−0.635838, −0.073578, −3.518411)."""
    robot = PKM(PKMParams(b_v=0.02))
    u = np.array([0.1, -0.2, 0.05, 0.3])
    xd = robot.derivative(np.r_[Y1, YD1], u)
    np.testing.assert_allclose(xd[3:], [-0.635838, -0.073578, -3.518411], atol=1e-6)
    np.testing.assert_array_equal(xd[:3], YD1)


def test_jacobians_match_finite_differences_of_ik(robot: PKM) -> None:
    """α̇ = Ja ẏ, θ̇ = Jt ẏ: columns against central differences of the inverse kinematics."""
    arms = robot.arms(Y1)
    eps = 1e-6
    for j in range(3):
        dy = np.zeros(3)
        dy[j] = eps
        ap, am = robot.arms(Y1 + dy), robot.arms(Y1 - dy)
        np.testing.assert_allclose((ap.alpha - am.alpha) / (2 * eps), arms.Ja[:, j], atol=4e-8)
        np.testing.assert_allclose((ap.theta - am.theta) / (2 * eps), arms.Jt[:, j], atol=4e-8)


@pytest.mark.parametrize("y", [np.zeros(3), Y1, np.array([-0.06, 0.05, -0.08])])
def test_bias_matches_lagrangian_form(robot: PKM, y: np.ndarray) -> None:
    """h = Ṁ ẏ − ½ ∇_y(ẏᵀ M ẏ) (no friction), with Ṁ and ∇ by central differences of M(y)."""
    eps = 1e-6

    def M_at(q: np.ndarray) -> np.ndarray:
        return robot.mass_matrix(robot.arms(q))

    dM = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        dM.append((M_at(y + e) - M_at(y - e)) / (2 * eps))
    Mdot = sum(dM[j] * YD1[j] for j in range(3))
    grad = np.array([YD1 @ dM[j] @ YD1 for j in range(3)])
    h_lagrange = Mdot @ YD1 - 0.5 * grad
    _, h, _ = robot.dynamics(y, YD1)
    np.testing.assert_allclose(h, h_lagrange, atol=1e-8)


def test_kinetic_energy_conserved_without_input(robot: PKM) -> None:
    """u = 0, b_v = 0: T = ½ ẏᵀ M(y) ẏ is constant along the motion (0.2 s of RK4)."""

    def energy(x: np.ndarray) -> float:
        M, _, _ = robot.dynamics(x[:3], x[3:])
        return 0.5 * float(x[3:] @ M @ x[3:])

    x = np.r_[Y1, YD1]
    e0 = energy(x)
    u = np.zeros(4)
    for _ in range(20):
        x = robot.step(x, u, 0.01, 10)
    assert np.linalg.norm(x[:3] - Y1) > 0.03  # it really moved
    assert abs(energy(x) - e0) / e0 < 1e-10


def _dae_acceleration(p: PKMParams, robot: PKM, y, yd, u) -> np.ndarray:
    """ÿ from the multiplier (index-1 DAE) form of §5.1 in 11 mixed coordinates."""
    arms = robot.arms(y)
    al, th = arms.alpha, arms.theta
    ald, thd = arms.Ja @ yd, arms.Jt @ yd
    c2, I2, IA = p.l2 / 2, p.m2 * p.l2**2 / 12, p.I_A
    a, b, c = IA + p.m2 * p.l1**2, p.m2 * p.l1 * c2, I2 + p.m2 * c2**2
    n = 11
    Ms = np.zeros((n, n))
    Ms[:3, :3] = np.diag([p.mp, p.mp, p.mp * p.r_p**2 / 3])
    cs = np.zeros(n)
    Q = np.zeros(n)
    Phi = np.zeros((8, n))
    gam = np.zeros(8)
    R = np.array([[np.cos(y[2]), -np.sin(y[2])], [np.sin(y[2]), np.cos(y[2])]])
    E = np.array([[0.0, -1.0], [1.0, 0.0]])
    for i in range(4):
        ia, it = 3 + i, 7 + i
        cg, sg = np.cos(th[i] - al[i]), np.sin(th[i] - al[i])
        Ms[ia, ia], Ms[it, it] = a, c
        Ms[ia, it] = Ms[it, ia] = b * cg
        cs[ia] = -b * sg * thd[i] ** 2 + p.b_v * ald[i]
        cs[it] = b * sg * ald[i] ** 2
        Q[ia] = u[i]
        Rb = R @ robot.b_body[i]
        rows = slice(2 * i, 2 * i + 2)
        Phi[rows, :2] = -np.eye(2)
        Phi[rows, 2] = -(E @ Rb)
        Phi[rows, ia] = p.l1 * np.array([-np.sin(al[i]), np.cos(al[i])])
        Phi[rows, it] = p.l2 * np.array([-np.sin(th[i]), np.cos(th[i])])
        gam[rows] = (
            -(yd[2] ** 2) * Rb
            + p.l1 * ald[i] ** 2 * np.array([np.cos(al[i]), np.sin(al[i])])
            + p.l2 * thd[i] ** 2 * np.array([np.cos(th[i]), np.sin(th[i])])
        )
    K = np.block([[Ms, Phi.T], [Phi, np.zeros((8, 8))]])
    sol = np.linalg.solve(K, np.r_[Q - cs, gam])
    return sol[:3]


@pytest.mark.parametrize("b_v", [0.0, 0.02])
def test_multiplier_form_gives_same_accelerations(b_v: float) -> None:
    p = PKMParams(b_v=b_v)
    robot = PKM(p)
    u = np.array([0.1, -0.2, 0.05, 0.3])
    ydd = robot.derivative(np.r_[Y1, YD1], u)[3:]
    np.testing.assert_allclose(ydd, _dae_acceleration(p, robot, Y1, YD1, u), atol=1e-12)


@pytest.mark.parametrize("b_v", [0.0, 0.03])
def test_linear_like_factorisation_is_exact(b_v: float) -> None:
    """A_c(x) x = [ẏ; f(y, ẏ)] and B_c = [0; g] (paper Sec. IV-A, docs/robot.md §6)."""
    robot = PKM(PKMParams(b_v=b_v))
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3)]
        Ac, Bc = robot.linear_like(x)
        f, g = robot.f_g(x[:3], x[3:])
        np.testing.assert_allclose(Ac @ x, np.r_[x[3:], f], atol=1e-12)
        np.testing.assert_array_equal(Bc[:3], 0.0)
        np.testing.assert_allclose(Bc[3:], g, atol=1e-14)


def test_g_rank_three_and_null_space_is_internal_preload(robot: PKM) -> None:
    """g has rank 3; a torque in its null space (preload) moves nothing from rest."""
    for y in (np.zeros(3), Y1):
        _, g = robot.f_g(y, np.zeros(3))
        assert np.linalg.matrix_rank(g) == 3
        n = np.linalg.svd(g)[2][-1]
        x = np.r_[y, np.zeros(3)]
        x_end = robot.step(x, 10.0 * n, 0.1, 20)
        np.testing.assert_allclose(x_end, x, atol=1e-12)
    _, g0 = robot.f_g(np.zeros(3), np.zeros(3))
    n0 = np.linalg.svd(g0)[2][-1]
    np.testing.assert_allclose(np.abs(n0), 0.5, atol=1e-12)  # (−1, 1, −1, 1)/2 up to sign
    assert np.allclose(n0 * np.sign(n0[1]), [-0.5, 0.5, -0.5, 0.5])


def test_inverse_dynamics_reproduces_acceleration(robot: PKM) -> None:
    ydd = np.array([0.1, -0.2, 0.3])
    u = robot.inverse_dynamics(Y1, YD1, ydd)
    np.testing.assert_allclose(robot.derivative(np.r_[Y1, YD1], u)[3:], ydd, atol=1e-12)
    # minimum norm: orthogonal to the null space of g
    _, g = robot.f_g(Y1, YD1)
    assert abs(np.linalg.svd(g)[2][-1] @ u) < 1e-12


def test_unreachable_and_singular_poses_raise(robot: PKM) -> None:
    with pytest.raises(KinematicsError, match="out of reach"):
        robot.arms(np.array([0.5, 0.5, 0.0]))
    # arm 1 stretched to about 2° from straight
    with pytest.raises(KinematicsError, match=r"arm 1 is .* from straight or folded"):
        robot.arms(np.array([-0.1242, -0.1242, 0.0]))
