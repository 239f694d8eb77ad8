"""The stage-cost rows of the square-root Riccati recursion and the Householder kernel that
triangularises them: shared by the unconstrained recursion (:mod:`ubfmpc.mpc.riccati`) and the
interior point whose every iteration is such a recursion (:mod:`ubfmpc.mpc.stagewise_qp`).

The stage cost (:mod:`ubfmpc.mpc.riccati`, eq. 13 stage by stage) is
``‖D_u u_i + D_x x_i + d_i‖²`` with ``D_u = [Q_yw C B; Q_Δy C B; Q_u]``,
``D_x = [Q_yw C A; Q_Δy C (A − I); 0]`` and ``d_i = [−Q_yw w_{k+i+1}; 0; 0]``. With the
input-increment term (extension, :mod:`ubfmpc.mpc.base`) the stage state ends with u_{i−1}
(z_i = [x_i; u_{i−1}]) and ``nu`` more rows ``Q_Δu (u_i − u_{i−1})`` follow.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["cost_rows", "feedback", "triangularise"]


@njit(cache=True)
def triangularise(M, p, dense_from):
    """In place: Householder reflections zero ``M[r, c]`` for c < p, r > c (M is m × ncol).

    The reflection of column c acts on row c and rows ``max(c + 1, dense_from) … m − 1`` only,
    so rows c+1 … dense_from−1 must already be zero in column c: ``dense_from = 0`` is a plain
    Householder QR, ``dense_from = p`` updates an upper-triangular top block by the rows below.
    All ``ncol`` columns are transformed (those ≥ p are the right-hand sides). Reflector as in
    LAPACK ``dlarfg``: H = I − τ v vᵀ, v = [1; x_rest / (x_c − β)], β = −sign(x_c) ‖x‖.
    """
    m, ncol = M.shape
    for c in range(p):
        r0 = max(c + 1, dense_from)
        sigma = 0.0
        for r in range(r0, m):
            sigma += M[r, c] * M[r, c]
        if sigma == 0.0:  # nothing to eliminate
            continue
        a = M[c, c]
        beta = -np.sqrt(a * a + sigma) if a >= 0.0 else np.sqrt(a * a + sigma)
        v0 = a - beta
        tau = -v0 / beta
        for r in range(r0, m):  # v below its leading 1, kept in column c
            M[r, c] /= v0
        for j in range(c + 1, ncol):  # M[:, j] −= τ v (vᵀ M[:, j])
            w = M[c, j]
            for r in range(r0, m):
                w += M[r, c] * M[r, j]
            w *= tau
            M[c, j] -= w
            for r in range(r0, m):
                M[r, j] -= w * M[r, c]
        M[c, c] = beta
        for r in range(r0, m):
            M[r, c] = 0.0


@njit(cache=True)
def cost_rows(A, B, C, W, q_yw, q_dy, q_u, q_du, D, p):
    """In place: ``D = [R_D | d̃_0 … d̃_{N−1}]``, the Householder QR of the stage cost rows
    ``[D_u D_x | d_0 … d_{N−1}]`` (this module's docstring), d_i in column ``p + i``.

    D_u fills columns 0 … nu−1 and D_x columns nu … nu+n−1; columns nu+n … p−1 (a longer stage
    state, none when p = nu + n) stay zero but for the rows of ``q_du`` (nu values, or none:
    size 0), ``Q_Δu (u_i − u_{i−1})`` with u_{i−1} the last nu columns p−nu … p−1 of the stage
    state. D has max(2 ny + nu + q_du.size, p) rows.
    """
    n, nu = B.shape
    ny = C.shape[0]
    N = W.shape[0]
    D[:, :] = 0.0
    for r in range(ny):
        for c in range(nu):
            cb = 0.0
            for k in range(n):
                cb += C[r, k] * B[k, c]
            D[r, c] = q_yw[r] * cb  # Q_yw C B
            D[ny + r, c] = q_dy[r] * cb  # Q_Δy C B
        for c in range(n):
            ca = 0.0
            for k in range(n):
                ca += C[r, k] * A[k, c]
            D[r, nu + c] = q_yw[r] * ca  # Q_yw C A
            D[ny + r, nu + c] = q_dy[r] * (ca - C[r, c])  # Q_Δy C (A − I)
        for i in range(N):
            D[r, p + i] = -q_yw[r] * W[i, r]  # d_i = −Q_yw w_{k+i+1}
    for c in range(nu):
        D[2 * ny + c, c] = q_u[c]  # Q_u
    for c in range(q_du.size):
        D[2 * ny + nu + c, c] = q_du[c]  # Q_Δu u_i
        D[2 * ny + nu + c, p - nu + c] = -q_du[c]  # −Q_Δu u_{i−1}
    triangularise(D, p, 0)


@njit(cache=True)
def feedback(K, r_u, z, u):
    """In place: ``u = −R_uu⁻¹ (R_uz z + r_u)``, the input of one stage of the forward pass, by
    back substitution; ``K = [R_uu R_uz …]`` (nu rows, R_uu upper triangular and nonsingular,
    R_uz in the columns nu … nu + z.size − 1), r_u (nu,), z (nz,), u (nu,)."""
    nu = u.shape[0]
    for r in range(nu - 1, -1, -1):
        acc = -r_u[r]
        for c in range(z.shape[0]):
            acc -= K[r, nu + c] * z[c]
        for c in range(r + 1, nu):
            acc -= K[r, c] * u[c]
        u[r] = acc / K[r, r]
