"""Independent numpy references for the mapping tests (docs/theory.md restates the problems).

Each solves the optimisation problem directly (KKT system, least squares, enumeration of active
sets), not through the theorems' closed forms that the C++ library implements.
"""

import itertools

import numpy as np


def random_problem(rng, n, m1, m2):
    """A random J (m1 + m2, n) with well-conditioned Jm and random dense weights."""
    J = rng.standard_normal((m1 + m2, n))
    W1 = rng.standard_normal((n, n)) + 3.0 * np.eye(n)
    W2 = rng.standard_normal((m2, m2)) + 3.0 * np.eye(m2)
    return J, W1, W2


def null_space(A, tol=1e-12):
    u, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > tol * max(A.shape) * (s[0] if s.size else 1.0)))
    return vt[rank:].T


def velocity_kkt(J, W1, W2, m1, vmd, vsd, qd):
    """Problem 2.1 with W1 nonsingular (Theorems 2.3 and 2.4): the KKT system
    [H Jm^T; Jm 0] [q; lam] = [g; vmd], H = W1^T W1 + Js^T W2^T W2 Js."""
    Jm, Js = J[:m1], J[m1:]
    n = J.shape[1]
    H = W1.T @ W1 + Js.T @ W2.T @ W2 @ Js
    g = W1.T @ W1 @ qd + Js.T @ W2.T @ W2 @ vsd
    K = np.block([[H, Jm.T], [Jm, np.zeros((m1, m1))]])
    return np.linalg.solve(K, np.concatenate([g, vmd]))[:n]


def velocity_min_norm(J, W2, m1, vmd, vsd):
    """Theorem 2.5's problem (W1 = 0): the minimum-norm q among the minimisers of
    ||W2 (Js q - vsd)||^2 subject to Jm q = vmd. The minimisers are the solutions of the
    consistent system Jm q = vmd, N^T Js^T W2^T W2 (Js q - vsd) = 0 (N: basis of null(Jm));
    pinv gives its minimum-norm solution."""
    Jm, Js = J[:m1], J[m1:]
    N = null_space(Jm)
    M = W2.T @ W2
    A = np.vstack([Jm, N.T @ Js.T @ M @ Js])
    b = np.concatenate([vmd, N.T @ Js.T @ M @ vsd])
    return np.linalg.pinv(A, rcond=1e-13) @ b


def force_lstsq(J, W3, W4, m1, fmd, fsd, taud):
    """Problem 2.6 by least squares in fs: minimise ||W3 (Jm^T fmd + Js^T fs - taud)||^2 +
    ||W4 (fs - fsd)||^2 (the minimum-norm fs when it is not unique; tau is unique)."""
    Jm, Js = J[:m1], J[m1:]
    A = np.vstack([W3 @ Js.T, W4])
    b = np.concatenate([W3 @ (taud - Jm.T @ fmd), W4 @ fsd])
    fs = np.linalg.lstsq(A, b, rcond=None)[0]
    return Jm.T @ fmd + Js.T @ fs


def bounded_brute_force(J, W1, W2, m1, vmd, vsd, qd, lo, hi):
    """Problem 2.1 in the box lo <= q <= hi with Jm q = vmd feasible: the optimum by enumerating
    every assignment of each joint to free / at lo / at hi, solving the equality-constrained QP
    of each and keeping the best feasible point (the optimum is one of them)."""
    Jm, Js = J[:m1], J[m1:]
    n = J.shape[1]
    H = W1.T @ W1 + Js.T @ W2.T @ W2 @ Js
    g = W1.T @ W1 @ qd + Js.T @ W2.T @ W2 @ vsd
    best, best_f = None, np.inf
    for assign in itertools.product((0, 1, 2), repeat=n):
        fixed = [i for i in range(n) if assign[i] != 0]
        free = [i for i in range(n) if assign[i] == 0]
        qf = np.array([lo[i] if assign[i] == 1 else hi[i] for i in fixed])
        if len(free) < m1:
            continue
        Hf = H[np.ix_(free, free)]
        gf = g[free] - (H[np.ix_(free, fixed)] @ qf if fixed else 0.0)
        A = Jm[:, free]
        b = vmd - (Jm[:, fixed] @ qf if fixed else 0.0)
        if np.linalg.matrix_rank(A) < m1:
            continue
        K = np.block([[Hf, A.T], [A, np.zeros((m1, m1))]])
        x = np.linalg.solve(K, np.concatenate([gf, b]))[: len(free)]
        q = np.zeros(n)
        q[free] = x
        q[fixed] = qf
        if np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9):
            f = 0.5 * q @ H @ q - g @ q
            if f < best_f:
                best, best_f = q, f
    return best


def split(J, v, rows):
    """The stacked rows of J and v cut into the levels' (J_k, v_k), `rows` their row counts."""
    out, o = [], 0
    for r in rows:
        out.append((J[o:o + r], v[o:o + r]))
        o += r
    return out
