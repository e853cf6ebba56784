"""Selected inversion of block-tridiagonal SPD matrices with a corner block (cyclic chains).

The joint information of a +grid Walker shell, ordered plane by plane, is block tridiagonal in
the planes (in-plane links inside a block, cross-plane links between neighbouring planes) with
one corner block from the seam between the last plane and the first.  This module factors such
a matrix in ``O(N b^3)`` for ``N`` blocks of size ``b`` and returns the diagonal blocks of its
inverse -- what a per-satellite bound needs -- without forming the inverse.

Algorithm: the last block is treated as a border.  The chain ``T`` of blocks ``0 .. N-2`` is
factored by the block Schur recursion ``S_0 = A_0``, ``S_i = A_i - B_{i-1}^T S_{i-1}^{-1}
B_{i-1}``; the diagonal blocks of ``T^{-1}`` follow from ``G_{N-2} = S_{N-2}^{-1}``,
``G_i = S_i^{-1} + S_i^{-1} B_i G_{i+1} B_i^T S_i^{-1}``; the border enters through
``Y = T^{-1} W`` and its Schur complement ``S_b = A_{N-1} - W^T Y``, giving
``(A^{-1})_{ii} = G_i + Y_i S_b^{-1} Y_i^T`` and ``(A^{-1})_{N-1} = S_b^{-1}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from dyncrb._typing import FloatArray


class NotPositiveDefiniteError(np.linalg.LinAlgError):
    """The matrix is singular or indefinite (e.g. an unobservable direction)."""


def _chol(A: FloatArray) -> tuple[FloatArray, bool]:
    try:
        return cho_factor(0.5 * (A + A.T), lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError("block is not positive definite") from None


@dataclass
class CyclicBlockTridiagonal:
    """Factorisation of a symmetric block-tridiagonal matrix with a corner block.

    Parameters
    ----------
    diag : ndarray, shape (N, b, b)
        Diagonal blocks ``A_ii``.
    upper : ndarray, shape (N - 1, b, b)
        ``A_{i, i+1}``.
    corner : ndarray, shape (b, b) or None
        ``A_{0, N-1}`` (``None`` or zeros for a plain chain).  Requires N >= 3.

    Raises
    ------
    NotPositiveDefiniteError
        When the matrix is not positive definite.
    """

    diag: FloatArray
    upper: FloatArray
    corner: FloatArray | None = None

    def __post_init__(self) -> None:
        N, b, _ = self.diag.shape
        self.N, self.b = N, b
        cyclic = self.corner is not None and N >= 3 and np.any(self.corner)
        self.cyclic = bool(cyclic)
        n_chain = N - 1 if self.cyclic else N
        self.n_chain = n_chain
        self._S: list[tuple[FloatArray, bool]] = []
        S = self.diag[0].copy()
        for i in range(n_chain):
            if i:
                B = self.upper[i - 1]
                S = self.diag[i] - B.T @ cho_solve(self._S[i - 1], B, check_finite=False)
            self._S.append(_chol(S))
        if self.cyclic:
            W = np.zeros((n_chain, b, b))
            W[0] += self.corner
            W[n_chain - 1] += self.upper[n_chain - 1]
            self._Y = self._chain_solve(W)
            Sb = self.diag[N - 1] - self.corner.T @ self._Y[0] \
                - self.upper[n_chain - 1].T @ self._Y[n_chain - 1]
            self._Sb = _chol(Sb)

    def _chain_solve(self, rhs: FloatArray) -> FloatArray:
        """Solve ``T X = rhs`` for the chain part; rhs shape (n_chain, b, k)."""
        n = self.n_chain
        y = np.empty_like(rhs)
        y[0] = rhs[0]
        for i in range(1, n):
            B = self.upper[i - 1]
            y[i] = rhs[i] - B.T @ cho_solve(self._S[i - 1], y[i - 1], check_finite=False)
        x = np.empty_like(rhs)
        x[n - 1] = cho_solve(self._S[n - 1], y[n - 1], check_finite=False)
        for i in range(n - 2, -1, -1):
            x[i] = cho_solve(self._S[i], y[i] - self.upper[i] @ x[i + 1], check_finite=False)
        return x

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solve ``A X = rhs`` with rhs of shape (N * b, k) or (N * b,)."""
        vec = rhs.ndim == 1
        R = rhs.reshape(self.N, self.b, -1)
        if not self.cyclic:
            X = self._chain_solve(R)
        else:
            n = self.n_chain
            x_t = self._chain_solve(R[:n])
            # border: S_b x_b = r_b - W^T T^-1 r_T
            rb = R[n] - self.corner.T @ x_t[0] - self.upper[n - 1].T @ x_t[n - 1]
            xb = cho_solve(self._Sb, rb, check_finite=False)
            X = np.empty_like(R)
            X[:n] = x_t - self._Y @ xb
            X[n] = xb
        out = X.reshape(self.N * self.b, -1)
        return out[:, 0] if vec else out

    def inverse_diagonal_blocks(self) -> FloatArray:
        """Diagonal blocks of ``A^{-1}``, shape (N, b, b)."""
        n = self.n_chain
        eye = np.eye(self.b)
        G = np.empty((self.N, self.b, self.b))
        Sinv_next = cho_solve(self._S[n - 1], eye, check_finite=False)
        G[n - 1] = Sinv_next
        for i in range(n - 2, -1, -1):
            Sinv = cho_solve(self._S[i], eye, check_finite=False)
            K = Sinv @ self.upper[i]
            G[i] = Sinv + K @ G[i + 1] @ K.T
        if self.cyclic:
            Sb_inv = cho_solve(self._Sb, eye, check_finite=False)
            G[:n] += self._Y @ Sb_inv @ np.swapaxes(self._Y, -1, -2)
            G[n] = Sb_inv
        return 0.5 * (G + np.swapaxes(G, -1, -2))


__all__ = ["CyclicBlockTridiagonal", "NotPositiveDefiniteError"]
