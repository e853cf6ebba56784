"""Accuracy of the float64 joint Q = 0 paths of tests/test_joint_graph.py against longdouble.

Question.  ``test_graph_equals_dense_on_every_component`` compares ``joint_pcrb_graph`` with
``joint_pcrb_dense`` (both float64) to 1e-8 on every 6 x 6 diagonal block; the anchorless,
flat-prior cases fail narrowly (two_shells 1.37e-8).  Which path is off?

Method.  From the same float64 inputs (r, v, Phi, the blocks of
``RangeModel.information_blocks``), the information recursion and the constrained inverse
``Pi (Pi J Pi + u u^T)^{-1} Pi`` are run in ``np.longdouble`` (80-bit x87 on x86-64: eps
1.1e-19; Phi^{-1} by Newton refinement of the float64 inverse, an SPD inverse by a scaled
Cholesky written here), per connected component, with the test's gauge decisions.  Printed:
the max relative Frobenius error of each float64 path against it.

Findings (x86-64, numpy 2, this commit; setup 3 = anchorless, rotation_z, flat)::

    topology    graph-ld  dense-ld  graph-dense  max scaled cond
    walker      3.8e-09   3.1e-09   6.8e-09      5.4e+08
    two_shells  8.1e-09   5.8e-09   1.37e-08     5.4e+08
    uneven      1.4e-11   3.1e-11   2.6e-11      1.4e+06
    nearest     1.7e-09   1.1e-09   2.1e-09      9.2e+07
    isolated    9.0e-09   3.5e-09   6.0e-09      5.4e+08

The z-rotation is null to |u^T J u / u^T diag(J) u| < 1e-17 (not a gauge-definition issue).
The error sits at the first invertible epoch (k = 2, three range epochs over 600 s), where the
x/y rotations and x/y translations are seen only through the dynamics: scaled condition
number 5.4e8 (cond * eps = 6e-8); from k = 3 on it is <= 5e5 and both paths agree with the
longdouble reference to ~1e-11.  At k = 2 on one shell (walker): rounding the longdouble J to
float64 alone moves the bound by 3e-10, random 1-ulp perturbations of the scaled J by 1.3e-9,
the float64 recursion (exact inverse of its J) by 1.9e-9; float64 inversion strategies of that
same J: pinned coordinate (the graph path) 8.8e-9, soft pin (J + e_p e_p^T) 3.4e-9, scaled
projection (the dense path) 4.3e-9 (one sample each).  Both float64 paths are within
0.05-0.15 cond * eps of the accurate bound, with errors of either sign, so two independent
float64 paths can differ by ~1.4e-8 there: the failure is the conditioning, not one path.
Scaling by powers of two (exact) instead of 1/sqrt(diag) moved graph-ld to 1.3e-9 / 5.8e-9
(walker / two_shells), dense-ld unchanged, graph-dense still 1.16e-8.

Run: ``python studies/accuracy_graph_joint.py [SETUP ...]`` (indices into the test's
``SETUPS``; all by default), from the repository root; minutes per setup.
"""
import importlib.util
import sys
import time

import numpy as np

spec = importlib.util.spec_from_file_location("tjg", "tests/test_joint_graph.py")
T = importlib.util.module_from_spec(spec)
sys.modules["tjg"] = T
spec.loader.exec_module(T)
LD = np.longdouble


def ld_inv_small(A):
    """Inverse of (..., 6, 6) float64 matrices in longdouble (Newton refinement)."""
    A = np.asarray(A).astype(LD)
    X = np.linalg.inv(A.astype(float)).astype(LD)
    eye = np.eye(A.shape[-1], dtype=LD)
    for _ in range(3):
        X = X + X @ (eye - A @ X)
    return X


def ld_chol(A):
    A = A.copy()
    m = A.shape[0]
    L = np.zeros_like(A)
    for j in range(m):
        d = A[j, j]
        if not d > 0:
            raise np.linalg.LinAlgError("not PD")
        L[j, j] = np.sqrt(d)
        col = A[j + 1:, j] / L[j, j]
        L[j + 1:, j] = col
        A[j + 1:, j + 1:] -= np.outer(col, col)
    return L


def ld_tri_inv(L):
    m = L.shape[0]
    X = np.zeros_like(L)
    for j in range(m):
        e = np.zeros(m, dtype=LD)
        e[j] = 1
        X[j] = (e - L[j, :j] @ X[:j]) / L[j, j]
    return X


def ld_spd_inverse(A):
    """Full inverse of an SPD longdouble matrix, via unit-diagonal scaling + Cholesky."""
    d = np.diagonal(A)
    s = 1 / np.sqrt(d)
    As = A * s[:, None] * s[None, :]
    Li = ld_tri_inv(ld_chol(As))
    P = Li.T @ Li
    return P * s[:, None] * s[None, :]


def ld_modes(r, v):
    z = np.array([0, 0, 1], dtype=LD)
    u = np.concatenate([np.cross(z, r.astype(LD)), np.cross(z, v.astype(LD))], 1).ravel()
    return u / np.sqrt(u @ u)


def ld_dense(D_meas, L_meas, links, r, v, Phi, J0, use_rel, want):
    """Longdouble joint recursion of one component; cov (n_t, n, 6, 6) float64 at epochs want."""
    n_t, n = r.shape[:2]
    D = np.zeros((n, 6, 6), dtype=LD) if J0 is None else J0.astype(LD)
    L = np.zeros((links.shape[0], 6, 6), dtype=LD)
    out = np.full((n_t, n, 6, 6), np.nan)
    info = {}
    idx = np.arange(n)
    for k in range(n_t):
        if k:
            Pi = ld_inv_small(Phi[k - 1])
            PiT = np.swapaxes(Pi, -1, -2)
            D = PiT @ D @ Pi
            L = PiT[links[:, 0]] @ L @ Pi[links[:, 1]]
        D[:, :3, :3] += D_meas[k].astype(LD)
        L[:, :3, :3] += L_meas[k].astype(LD)
        if not want[k]:
            continue
        J = np.zeros((n, 6, n, 6), dtype=LD)
        J[idx, :, idx, :] = D
        J[links[:, 0], :, links[:, 1], :] += L
        J[links[:, 1], :, links[:, 0], :] += np.swapaxes(L, -1, -2)
        J = J.reshape(6 * n, 6 * n)
        J = 0.5 * (J + J.T)
        dg = np.sqrt(np.diagonal(J))
        Js64 = (J / dg[:, None] / dg[None, :]).astype(float)
        w = np.linalg.eigvalsh(Js64)
        if use_rel[k]:
            u = ld_modes(r[k], v[k])
            Ju = J @ u
            q = float((u @ Ju) / (u @ (np.diagonal(J) * u)))
            Pi = np.eye(6 * n, dtype=LD) - np.outer(u, u)
            A = Pi @ J @ Pi + np.outer(u, u)
            P = ld_spd_inverse(A)
            P = Pi @ P @ Pi
            ws = w[1:] if w[0] < 1e-12 else w  # the exact null mode aside
            info[k] = {"cond": float(ws[-1] / ws[0]), "qz": q, "w0": float(w[0])}
        else:
            P = ld_spd_inverse(J)
            info[k] = {"cond": float(w[-1] / w[0])}
        Pb = P.reshape(n, 6, n, 6)
        out[k] = Pb[idx, :, idx, :].astype(float)
    return out, info


def reference_ld(case, anchored, gauge, J0, prior_anchors, ok):
    """Longdouble counterpart of T._reference (same gauge decisions), NaN where not ok."""
    n_t, n = case.r.shape[:2]
    cov = np.full((n_t, n, 6, 6), np.nan)
    D_meas, L_meas = T._model(case, anchored).information_blocks(case.r)
    infos = {}
    for sats in T._components(n, case.links):
        loc = np.full(n, -1)
        loc[sats] = np.arange(sats.size)
        lm = (loc[case.links] >= 0).all(axis=1)
        links = loc[case.links[lm]]
        seen = np.zeros(n_t, dtype=bool)
        ti, si, _ = case.vis
        m = loc[si] >= 0
        if anchored:
            seen[np.unique(ti[m])] = True
        has_anchor = np.maximum.accumulate(seen) | prior_anchors
        use_rel = ~has_anchor if gauge != "none" else np.zeros(n_t, dtype=bool)
        want = ok[:, sats].all(axis=1)
        j0 = None if J0 is None else J0[sats]
        c, info = ld_dense(D_meas[:, sats], L_meas[:, lm], links, case.r[:, sats],
                           case.v[:, sats], case.Phi[:, sats], j0, use_rel, want)
        cov[:, sats] = c
        infos[int(sats[0])] = (sats.size, info)
    return cov, infos


def max_rel(a, b, ok):
    A, B = a[ok], b[ok]
    e = np.linalg.norm(A - B, axis=(-2, -1)) / np.linalg.norm(B, axis=(-2, -1))
    return float(e.max())


def main(only=None):
    cases = {"walker": T._build([T.SHELL_A]),
             "two_shells": T._build([T.SHELL_A, T.SHELL_B]),
             "uneven": T._build([T.SHELL_A], drop=[3, 17, 18, 40, 63]),
             "nearest": T._build([T.SHELL_A, T.SHELL_B], topology="nearest"),
             "isolated": T._build([T.SHELL_A, T.LONE])}
    for anchoring, gauge, prior in T.SETUPS:
        if only and (anchoring, gauge, prior) not in only:
            continue
        for topo, case in cases.items():
            t0 = time.time()
            anchored = anchoring == "anchored"
            J0 = T._priors(case, prior)
            ref, _, _ = T._reference(case, anchored, gauge, J0, prior == "finite")
            gr = T._graph(case, anchored, gauge, J0)
            ok = ~gr.singular_sat
            ld, infos = reference_ld(case, anchored, gauge, J0, prior == "finite", ok)
            ok2 = ok & np.isfinite(ld).all(axis=(-2, -1))
            conds = [d["cond"] for _, inf in infos.values() for d in inf.values()]
            qz = [abs(d.get("qz", 0)) for _, inf in infos.values() for d in inf.values()]
            print(f"{anchoring:10s} {gauge:10s} {prior:6s} {topo:10s} "
                  f"graph-ld {max_rel(gr.cov, ld, ok2):.2e}  dense-ld {max_rel(ref, ld, ok2):.2e}"
                  f"  graph-dense {max_rel(gr.cov, ref, ok):.2e}  maxcond {max(conds):.1e}"
                  f" max|qz| {max(qz):.1e}  ({time.time() - t0:.0f}s)", flush=True)


if __name__ == "__main__":
    sel = None
    if len(sys.argv) > 1:
        sel = [tuple(T.SETUPS[int(i)]) for i in sys.argv[1:]]
    main(sel)
