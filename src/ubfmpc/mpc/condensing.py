"""Condensing: a horizon's predictions written in the plan U by stacked powers and block-Toeplitz
gathers.

The condensed solver (:mod:`ubfmpc.mpc.qr`) and its constrained QP
(:mod:`ubfmpc.mpc.condensed_qp`) substitute x_{k+j} = A^j x̂ + Σ_{i<j} A^{j−1−i} B u_{k+i} into
outputs (C x) and constraint rows (E_x x): both need the stacked blocks S A^j of some row block S
and the block-lower-triangular Toeplitz matrix of the Markov parameters S A^j B.
"""

from __future__ import annotations

import numpy as np

__all__ = ["output_powers", "toeplitz_index"]


def output_powers(A: np.ndarray, C: np.ndarray, N: int, out: np.ndarray) -> np.ndarray:
    """Fill ``out`` (shape ((N+1) ny, n)) with the stacked blocks C A^j, j = 0 … N.

    By doubling: with blocks 0 … f−1 known, blocks f … 2f−1 are ``[C; …; C A^{f−1}] A^f``, and
    A^f comes from repeated squaring, so N = 10 takes 4 stacked products and 3 squarings.
    """
    ny = C.shape[0]
    out[:ny] = C
    Ap = A  # A^f
    f = 1  # blocks known
    while f < N + 1:
        k = min(f, N + 1 - f)
        np.dot(out[: k * ny], Ap, out=out[f * ny : (f + k) * ny])
        f += k
        if f < N + 1:
            Ap = np.dot(Ap, Ap)
    return out


def toeplitz_index(N: int, ny: int, nu: int, base: int) -> np.ndarray:
    """Index into a flat source vector that gathers a block-Toeplitz, block-lower-triangular matrix.

    The source holds 0 at index 0 and the blocks H_0, …, H_{N−1} (each ny × nu, row-major) from
    index ``base`` on. Block (i, j) of the gathered (N ny, N nu) matrix is H_{i−j} for i ≥ j and
    zero above the diagonal.
    """
    i = np.arange(N)[:, None, None, None]
    r = np.arange(ny)[None, :, None, None]
    j = np.arange(N)[None, None, :, None]
    c = np.arange(nu)[None, None, None, :]
    flat = base + ((i - j) * ny + r) * nu + c  # element (i ny + r, j nu + c) ← H_{i−j}[r, c]
    return np.where(i >= j, flat, 0).reshape(N * ny, N * nu)
