"""Selected inversion of block-tridiagonal SPD matrices with a corner block (cyclic chains).

Two classes: :class:`CyclicBlockTridiagonal` (blocks of one size, the plane-banded joint PCRB of
one Walker shell) and :class:`BlockTridiagonal` (blocks of varying size, optional corner; the
joint PCRB of any sparse link graph once it is ordered into levels, see
:mod:`dyncrb.bounds.graph`).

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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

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


def _chol_lower(A: FloatArray) -> FloatArray:
    try:
        return np.linalg.cholesky(0.5 * (A + A.T))
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError("block is not positive definite") from None


def _trsm(L: FloatArray, B: FloatArray, *, trans: bool = False) -> FloatArray:
    """``L^{-1} B`` (``trans``: ``L^{-T} B``) for a lower-triangular ``L``."""
    return solve_triangular(L, B, lower=True, trans=1 if trans else 0, check_finite=False)


class BlockTridiagonal:
    """Cholesky factor and selected inverse of a symmetric block-tridiagonal matrix.

    Blocks may differ in size (the levels of a graph ordering), and an optional corner block
    ``A_{0, N-1}`` closes the chain into a cycle (the seam of a ring of orbital planes).

    Algorithm.  The chain ``T`` of blocks ``0 .. n-1`` (``n = N - 1`` when cyclic, else ``N``)
    is factored as ``T = R R^T`` with ``R`` block lower bidiagonal: ``S_0 = A_0``,
    ``S_i = L_i L_i^T``, ``V_i = L_i^{-1} A_{i,i+1}``, ``S_{i+1} = A_{i+1} - V_i^T V_i``.  The
    diagonal blocks of ``T^{-1}`` follow from the block form of the Takahashi, Fagan & Chin
    (1973) / Erisman & Tinney (1975) recursion -- the block-tridiagonal selected inversion of
    Petersen et al. (2008) and Lin et al. (2011, SelInv) --
    ``G_{n-1} = S_{n-1}^{-1}``, ``G_i = L_i^{-T} (I + V_i G_{i+1} V_i^T) L_i^{-1}``.
    A cyclic matrix is treated as a chain bordered by its last block: with
    ``Z = R^{-1} W`` (``W`` the border column: the corner and ``A_{N-2, N-1}``),
    ``S_b = A_{N-1} - Z^T Z = L_b L_b^T`` and ``E = R^{-T} Z L_b^{-T}``,
    ``(A^{-1})_{ii} = G_i + E_i E_i^T`` and ``(A^{-1})_{N-1, N-1} = S_b^{-1}``.

    Cost ``O(sum_i b_i^3)`` flops (about ``9 b^3`` per block of size ``b``, plus ``7 b^2 k``
    per block for a border of size ``k``) and ``O(sum_i b_i b_{i+1})`` memory (the factor).

    Parameters
    ----------
    diag : sequence of ndarray, shapes (b_i, b_i)
        Diagonal blocks ``A_ii`` (only their symmetric part is used).
    upper : sequence of ndarray, shapes (b_i, b_{i+1})
        ``A_{i, i+1}``, ``N - 1`` of them.
    corner : ndarray, shape (b_0, b_{N-1}), optional
        ``A_{0, N-1}``; ignored when ``None``.  For ``N = 2`` it is added to ``upper[0]``.

    Attributes
    ----------
    min_pivot : float
        Smallest squared diagonal entry of the Cholesky factor (for a matrix scaled to unit
        diagonal, a scale-free measure of how close to singular it is).

    Raises
    ------
    NotPositiveDefiniteError
        When the matrix is not (numerically) positive definite.
    """

    def __init__(self, diag: Sequence[FloatArray], upper: Sequence[FloatArray],
                 corner: FloatArray | None = None) -> None:
        N = len(diag)
        if N == 0:
            raise ValueError("a block-tridiagonal matrix needs at least one block")
        if len(upper) != N - 1:
            raise ValueError(f"{len(upper)} upper blocks for {N} diagonal blocks")
        upper = list(upper)
        if corner is not None and N == 2:
            upper[0] = upper[0] + corner
            corner = None
        if corner is not None and N == 1:
            raise ValueError("a corner block needs at least two diagonal blocks")
        self.sizes = [int(d.shape[0]) for d in diag]
        self.N = N
        self.cyclic = corner is not None
        n = N - 1 if self.cyclic else N
        self.n_chain = n
        self._L: list[FloatArray] = []
        self._V: list[FloatArray] = []
        S = diag[0]
        for i in range(n):
            L = _chol_lower(S)
            self._L.append(L)
            if i < n - 1:
                V = _trsm(L, upper[i])
                self._V.append(V)
                S = diag[i + 1] - V.T @ V
        pivots = [np.min(np.diagonal(L)) ** 2 for L in self._L]
        if self.cyclic:
            k = self.sizes[-1]
            W = [np.zeros((self.sizes[i], k)) for i in range(n)]
            W[0] = W[0] + corner
            W[n - 1] = W[n - 1] + upper[n - 1]
            self._Z = self._forward(W)
            Sb = diag[N - 1] - sum(Zi.T @ Zi for Zi in self._Z)
            self._Lb = _chol_lower(Sb)
            pivots.append(np.min(np.diagonal(self._Lb)) ** 2)
        self.min_pivot = float(min(pivots))

    def _forward(self, rhs: Sequence[FloatArray]) -> list[FloatArray]:
        """``R^{-1} rhs`` for the chain, rhs a list of (b_i, k) blocks."""
        z = [_trsm(self._L[0], rhs[0])]
        for i in range(1, self.n_chain):
            z.append(_trsm(self._L[i], rhs[i] - self._V[i - 1].T @ z[i - 1]))
        return z

    def _backward(self, z: Sequence[FloatArray]) -> list[FloatArray]:
        """``R^{-T} z`` for the chain."""
        n = self.n_chain
        x: list[FloatArray] = [np.empty(0)] * n
        x[n - 1] = _trsm(self._L[n - 1], z[n - 1], trans=True)
        for i in range(n - 2, -1, -1):
            x[i] = _trsm(self._L[i], z[i] - self._V[i] @ x[i + 1], trans=True)
        return x

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solve ``A X = rhs``, rhs of shape (sum b_i, k) or (sum b_i,)."""
        vec = rhs.ndim == 1
        R = rhs.reshape(rhs.shape[0], -1)
        cuts = np.cumsum(self.sizes)[:-1]
        parts = np.split(R, cuts)
        z = self._forward(parts[: self.n_chain])
        if self.cyclic:
            zb = _trsm(self._Lb, parts[-1] - sum(Zi.T @ zi for Zi, zi in zip(self._Z, z, strict=True)))
            xb = _trsm(self._Lb, zb, trans=True)
            z = [zi - Zi @ xb for zi, Zi in zip(z, self._Z, strict=True)]
        x = self._backward(z)
        if self.cyclic:
            x.append(xb)
        out = np.concatenate(x)
        return out[:, 0] if vec else out

    def inverse_diagonal_blocks(self, sub: int | None = None) -> list[FloatArray] | FloatArray:
        """Diagonal blocks of ``A^{-1}``.

        Parameters
        ----------
        sub : int, optional
            Return only the ``sub x sub`` diagonal sub-blocks (every block size must be a
            multiple of ``sub``), stacked in order: shape (sum b_i / sub, sub, sub).  Default:
            the full diagonal blocks, a list of (b_i, b_i) arrays.
        """
        n = self.n_chain

        def pick(G: FloatArray) -> FloatArray:
            if sub is None:
                return 0.5 * (G + G.T)
            m = G.shape[0] // sub
            idx = np.arange(m)
            Gs = G.reshape(m, sub, m, sub)[idx, :, idx, :]
            return 0.5 * (Gs + np.swapaxes(Gs, -1, -2))

        out: list[FloatArray] = [np.empty(0)] * self.N
        L = self._L[n - 1]
        G = _trsm(L, _trsm(L, np.eye(L.shape[0])), trans=True)
        if self.cyclic:
            E = self._backward([_trsm(self._Lb, Zi.T).T for Zi in self._Z])
        out[n - 1] = pick(G)
        for i in range(n - 2, -1, -1):
            V, L = self._V[i], self._L[i]
            M = (V @ G) @ V.T
            M[np.diag_indices_from(M)] += 1.0
            X = _trsm(L, M, trans=True)  # L^-T (I + M)
            G = _trsm(L, X.T, trans=True).T  # (L^-T (L^-T (I + M))^T)^T = L^-T (I+M) L^-1
            G = 0.5 * (G + G.T)
            out[i] = pick(G)
        if self.cyclic:
            for i in range(n):
                Ei = E[i]
                if sub is None:
                    out[i] = out[i] + Ei @ Ei.T
                else:
                    Eb = Ei.reshape(-1, sub, Ei.shape[1])
                    out[i] = out[i] + Eb @ np.swapaxes(Eb, -1, -2)
            Lb_inv = _trsm(self._Lb, np.eye(self._Lb.shape[0]))
            out[n] = pick(Lb_inv.T @ Lb_inv)
        if sub is None:
            return out
        return np.concatenate(out)


__all__ = ["BlockTridiagonal", "CyclicBlockTridiagonal", "NotPositiveDefiniteError"]
