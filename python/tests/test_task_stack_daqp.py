"""primap.TaskStack against a second, independent reference: DAQP (the registry package `daqp`,
Arnstroem, Bemporad, Axehill, a dual active-set QP solver with hierarchical QPs; docs/python.md
"Tests", docs/task-stack.md). The other reference, test_task_stack.py, is numpy's SVD and brute
force over the box's faces; this one is a different algorithm written by other people.

The reference: a sequence of DAQP QPs, one per level, each fixing the task values reached above,
then the W-weighted least-distance pick (daqp_sequential), on random cases: K = 1 .. 3, n = 2 .. 7,
independent levels, a level 2 that repeats combinations of level 1's rows (rank 0 there) or
shares all but one direction with them, a conflicting level 1 (more rows than joints), the
benchmark's shape (n = 7, levels (3, 3)), unbounded and in off-centre boxes, some with a held
joint (lo_i = hi_i). Both the levels' residuals and q are compared (q is unique: W nonsingular).

How DAQP is made to solve exactly primap's problem (docs/task-stack.md, "Meaning"):
- Variables z = (x, s), x = W (q - qd), s = J_k q - v_k the level's task error: hard equality
  rows [J_k W^-1, -I] z = v_k - J_k qd, and the level asks s = 0 as DAQP's soft (prioritised)
  level. DAQP normalises every constraint row to unit norm before it softens it, so asking
  J_k q = v_k directly would meet a conflicting level in a row-weighted least-squares sense, not
  ||J_k q - v_k||; the rows of s = 0 are unit rows already, so the violation DAQP minimises is
  ||s|| = ||J_k q - v_k||.
- The levels above are fixed by B x = c, B an orthonormal basis of their rows (numpy SVD), c its
  values at the previous level's solution: J_j q is the same at every minimiser of level j, so
  fixing it is fixing the level, and the basis keeps DAQP's equality rows independent.
- The box is hard: lo - qd <= W^-1 x <= hi - qd. The last QP minimises ||x||^2 = ||W (q - qd)||^2
  (H = I) over the box and all levels' fixed values.

Tolerance. DAQP is not exact to round-off: a soft level's slack is weighted against ||z||^2 with
rho_soft = 1e-6 and the solution is feasible to primal_tol = 1e-6 (its defaults; smaller
rho_soft makes DAQP report infeasible or run out of freedom on some of these cases). Over the
cases here DAQP's q differs from primap's by at most 1.9e-7 (1 + max |q|) and the residuals
by at most 7.7e-7 (1 + max residual); the test allows TOL (1 + max |value|), TOL = 1e-5, ten times DAQP's
primal_tol. primap is exact to round-off (test_task_stack.py checks it to 1e-7), so a difference
beyond TOL is an error (test_detects_a_wrong_answer).

DAQP's hierarchical solve. test_matches_daqp_hierarchical also solves the whole stack in one
DAQP call (daqp_hierarchical: all levels' s = 0 as DAQP's priority levels, break_points). It
agrees with primap within TOL on 154 of 160 cases (the generator above, seeds 0 .. 79,
unbounded and boxed), all the independent-level ones
("random", "conflict", "panda" shapes), which the test runs. It disagrees on 6 unbounded cases,
each with a level 2 dependent on level 1's rows that cannot be met (residual > 0) and a level 3
below it: DAQP stops with exitflag 2 (soft optimal) but leaves level 3 unmet (residual 7.35
where 0 is reachable, 6.09, 0.46, 1.62 more than primap) or misses the W pick (||W (q - qd)||
2.7415 against 2.7398, 8.64 against 7.86); the numpy reference of test_task_stack.py agrees
with primap there. A likely cause (not verified): its source, src/hierarchical.c, counts
each level's active rows against the degrees of freedom left, and a dependent level's rows
consume none.
"""

import numpy as np
import pytest

import primap
from reference import split

daqp = pytest.importorskip(
    "daqp", reason="the registry package daqp (pyproject's `test` extra) is not installed")

TOL = 1e-5


def daqp_hierarchical(J, W, rows, v, qd, lo=None, hi=None):
    """The lexicographic problem as one DAQP hierarchical QP (module docstring). Returns
    (q, exitflag, info)."""
    n, m = len(qd), J.shape[0]
    Wi = np.linalg.inv(W)
    b0 = v - J @ qd
    A = [np.hstack([J @ Wi, -np.eye(m)])]  # s = J q - v, hard
    bu, bl = [b0], [b0]
    if lo is not None:
        A.append(np.hstack([Wi, np.zeros((n, m))]))  # the box, hard
        bu.append(hi - qd)
        bl.append(lo - qd)
    hard = sum(a.shape[0] for a in A)
    A.append(np.hstack([np.zeros((m, n)), np.eye(m)]))  # level k: s_k = 0, soft
    bu.append(np.zeros(m))
    bl.append(np.zeros(m))
    break_points = np.cumsum((hard,) + tuple(rows)).astype(np.intc)
    sense = np.zeros(hard + m, dtype=np.intc)
    sense[:m] = 5  # equality
    nz = n + m
    z, _, exitflag, info = daqp.solve(np.eye(nz), np.zeros(nz), np.ascontiguousarray(np.vstack(A)),
                                      np.concatenate(bu), np.concatenate(bl), sense,
                                      break_points=break_points)
    return qd + Wi @ np.asarray(z)[:n], exitflag, info


def row_basis(M, scale):
    """Orthonormal basis of M's row space (SVD, rank relative to scale)."""
    _, sv, vt = np.linalg.svd(M, full_matrices=False)
    return vt[:int(np.sum(sv > 1e-9 * scale))]


def daqp_sequential(J, W, rows, v, qd, lo=None, hi=None):
    """The lexicographic problem as a sequence of DAQP QPs in x = W (q - qd), one per level, each
    fixing the task values reached above, then the least-distance pick (module docstring).
    Level k: hard rows [J_k W^-1, -I] (x, s) = v_k - J_k qd, the box, B x = c (B an orthonormal
    basis of the rows of levels 1..k-1, c their values at the previous level's solution: J_j q is
    the same at every minimiser of level j, so fixing it is fixing the level, and the basis keeps
    DAQP's equality rows independent); one soft level s = 0 (unit rows). Returns (q, exitflags)."""
    n = len(qd)
    Wi = np.linalg.inv(W)
    JW, r = J @ Wi, v - J @ qd
    scale = max(np.linalg.norm(JW), 1e-300)
    box = ([Wi], [hi - qd], [lo - qd]) if lo is not None else ([], [], [])
    B, c, o, flags = np.zeros((0, n)), np.zeros(0), 0, []
    for mk in rows:
        Ak, rk = JW[o:o + mk], r[o:o + mk]
        o += mk
        A = [np.hstack([Ak, -np.eye(mk)])]
        A += [np.hstack([a, np.zeros((a.shape[0], mk))]) for a in box[0] + [B]]
        bu, bl = [rk] + box[1] + [c], [rk] + box[2] + [c]
        hard = sum(a.shape[0] for a in A)
        A.append(np.hstack([np.zeros((mk, n)), np.eye(mk)]))
        bu.append(np.zeros(mk))
        bl.append(np.zeros(mk))
        sense = np.zeros(hard + mk, dtype=np.intc)
        sense[:mk] = 5
        sense[hard - B.shape[0]:hard] = 5
        nz = n + mk
        z, _, exitflag, _ = daqp.solve(np.eye(nz), np.zeros(nz),
                                       np.ascontiguousarray(np.vstack(A)), np.concatenate(bu),
                                       np.concatenate(bl), sense,
                                       break_points=np.array([hard, hard + mk], dtype=np.intc))
        flags.append(exitflag)
        x = np.asarray(z)[:n]
        B = row_basis(JW[:o], scale)
        c = B @ x
    A = np.ascontiguousarray(np.vstack(box[0] + [B]))
    bu, bl = np.concatenate(box[1] + [c]), np.concatenate(box[2] + [c])
    sense = np.zeros(len(bu), dtype=np.intc)
    sense[len(bu) - len(c):] = 5
    x, _, exitflag, _ = daqp.solve(np.eye(n), np.zeros(n), A, bu, bl, sense)
    flags.append(exitflag)
    return qd + Wi @ np.asarray(x), flags


def random_case(rng, shape):
    """shape: 'random', 'repeat' (level 2 = combinations of level 1's rows: rank 0 there),
    'partial' (level 2 shares all but one direction with level 1), 'conflict' (level 1 has more
    rows than joints), 'panda' (n = 7, levels (3, 3) as benchmarks/bench_task_stack.cpp)."""
    if shape == "panda":
        n, rows = 7, (3, 3)
    else:
        n = int(rng.integers(2, 8))
        K = int(rng.integers(1, 4))
        rows = [int(r) for r in rng.integers(1, 4, size=K)]
        if shape == "conflict":
            rows[0] = n + int(rng.integers(1, 3))
        if shape in ("repeat", "partial") and K == 1:
            rows.append(int(rng.integers(1, 4)))
        rows = tuple(rows)
    J = rng.standard_normal((sum(rows), n))
    if shape in ("repeat", "partial"):
        block = rng.standard_normal((rows[1], rows[0])) @ J[:rows[0]]
        if shape == "partial":
            block[-1] = rng.standard_normal(n)
        J[rows[0]:rows[0] + rows[1]] = block
    W = rng.standard_normal((n, n)) + 3.0 * np.eye(n)
    v = 3.0 * rng.standard_normal(sum(rows))
    qd = rng.standard_normal(n)
    return J, W, rows, v, qd


def off_centre_box(rng, n, held):
    c = rng.uniform(-1.0, 1.0, n)
    w = rng.uniform(0.05, 1.0, n) * 0.6
    lo, hi = c - w, c + w
    if held:
        lo[0] = hi[0]  # a held joint
    return lo, hi


SHAPES = ("random", "repeat", "partial", "conflict", "panda")
INDEPENDENT = ("random", "conflict", "panda")


def assert_close(actual, desired):
    """|actual - desired| <= TOL (1 + max |desired|), elementwise (module docstring)."""
    desired = np.asarray(desired)
    np.testing.assert_allclose(actual, desired, rtol=0,
                               atol=TOL * (1.0 + np.abs(desired).max(initial=0.0)))


def residuals(J, v, rows, q):
    return np.array([np.linalg.norm(A @ q - b) for A, b in split(J, v, rows)])


def case(seed, bounded):
    rng = np.random.default_rng((6000 if bounded else 5000) + seed)
    J, W, rows, v, qd = random_case(rng, SHAPES[seed % len(SHAPES)])
    lo = hi = None
    if bounded:
        lo, hi = off_centre_box(rng, len(qd), held=seed % 4 == 3)
    return J, W, rows, v, qd, lo, hi


def primap_map(J, W, rows, v, qd, lo, hi):
    ts = primap.TaskStack(J, W, levels=rows)
    q, rep = ts.map(v, qd) if lo is None else ts.map(v, qd, lo, hi)
    if lo is not None:
        assert np.all(q >= lo) and np.all(q <= hi)
    return q, rep


def compare(J, W, rows, v, qd, lo, hi, q):
    """primap's q against the sequence of DAQP QPs: level by level the residuals (the
    lexicographic objective), then q itself (unique: W nonsingular)."""
    q_daqp, flags = daqp_sequential(J, W, rows, v, qd, lo, hi)
    # 1 optimal, 2 optimal with soft constraints (the level could not be met exactly).
    assert all(f in (1, 2) for f in flags), flags
    assert_close(residuals(J, v, rows, q), residuals(J, v, rows, q_daqp))
    assert_close(q, q_daqp)


@pytest.mark.parametrize("seed", range(50))
def test_unbounded_matches_daqp_sequence(seed):
    J, W, rows, v, qd, lo, hi = case(seed, False)
    q, _ = primap_map(J, W, rows, v, qd, lo, hi)
    compare(J, W, rows, v, qd, lo, hi, q)


@pytest.mark.parametrize("seed", range(80))
def test_box_matches_daqp_sequence(seed):
    J, W, rows, v, qd, lo, hi = case(seed, True)
    q, _ = primap_map(J, W, rows, v, qd, lo, hi)
    compare(J, W, rows, v, qd, lo, hi, q)


def test_boxes_are_active():
    """The boxes above cut the unbounded optimum in most cases (the active-set path runs)."""
    active = sum(primap_map(*case(seed, True))[1].box_active for seed in range(80))
    assert active >= 60, active


def test_detects_a_wrong_answer():
    """The comparison fails when primap's q is off by 10 TOL (1 + max |q|) in one joint."""
    J, W, rows, v, qd, lo, hi = case(4, True)  # the panda shape, in a box
    q, _ = primap_map(J, W, rows, v, qd, lo, hi)
    compare(J, W, rows, v, qd, lo, hi, q)
    e = np.zeros(len(q))
    e[2] = 10 * TOL * (1 + np.abs(q).max())
    with pytest.raises(AssertionError):
        compare(J, W, rows, v, qd, lo, hi, q + e)


@pytest.mark.parametrize("seed", [s for s in range(80) if SHAPES[s % len(SHAPES)] in INDEPENDENT])
@pytest.mark.parametrize("bounded", (False, True))
def test_matches_daqp_hierarchical(seed, bounded):
    """DAQP's own hierarchical solve, one call, where it applies: levels whose rows are
    independent of the rows above (module docstring, "Where DAQP's hierarchical solve
    disagrees")."""
    J, W, rows, v, qd, lo, hi = case(seed, bounded)
    q, _ = primap_map(J, W, rows, v, qd, lo, hi)
    q_daqp, exitflag, info = daqp_hierarchical(J, W, rows, v, qd, lo, hi)
    assert exitflag in (1, 2), (exitflag, info)
    assert_close(residuals(J, v, rows, q), residuals(J, v, rows, q_daqp))
    assert_close(q, q_daqp)
