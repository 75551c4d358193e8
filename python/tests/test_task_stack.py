"""primap.TaskStack (docs/task-stack.md, docs/python.md "TaskStack") against an independent numpy
reference: the lexicographic problem solved level by level by null-space recursion with
numpy.linalg.pinv (unbounded), and for the box by brute force over every face of the box
(each joint free, at lo or at hi: 3^n faces, n <= 5).

Why the brute force is exact: let q* be the (unique, W nonsingular) lexicographic optimum in the
box and F the face with q* in its relative interior. Any point y of aff(F) lexicographically
better than q* would make the points q* + t (y - q*), t small, (in F by relative interiority)
better too (convexity of every level, level by level), so q* is also the lexicographic optimum
over aff(F) without bounds: the unbounded solve on F's free joints returns q*. Every other
feasible candidate is a point of the box, so the lexicographically smallest feasible candidate
is q*.
"""

import itertools
import os
import pydoc

import numpy as np
import pytest

import primap
from reference import split

TOL = 1e-7


def lex_solve(levels):
    """Lexicographic least squares: levels = [(A_k, b_k)], the last of full column rank.
    Null-space recursion: x = x0 + N y, each level's minimum-norm least-squares step y (pinv),
    then N <- N null(A_k N). Returns (x, ranks)."""
    f = levels[0][0].shape[1]
    x = np.zeros(f)
    N = np.eye(f)
    ranks = []
    for A, b in levels:
        if N.shape[1] == 0:
            ranks.append(0)
            continue
        B = A @ N
        scale = max(np.linalg.norm(A), 1e-300)
        u, s, vt = np.linalg.svd(B)
        r = int(np.sum(s > 1e-9 * scale))
        ranks.append(r)
        if r == 0:
            continue
        y = vt[:r].T @ ((u[:, :r].T @ (b - A @ x)) / s[:r])
        x = x + N @ y
        N = N @ vt[r:].T
    return x, ranks


def reference_unbounded(J, W, rows, v, qd):
    """The unbounded stack in x = q - qd (W-weighted last level ||W x||)."""
    lv = [(A, b - A @ qd) for A, b in split(J, v, rows)]
    x, ranks = lex_solve(lv + [(W, np.zeros(len(qd)))])
    return qd + x, ranks[:-1]


def reference_box(J, W, rows, v, qd, lo, hi):
    """Brute force over the 3^n faces of the box (module docstring)."""
    n = len(qd)
    lv = split(J, v, rows)
    best, best_key = None, None
    for face in itertools.product((0, 1, 2), repeat=n):
        fixed = np.array([lo[i] if s == 1 else (hi[i] if s == 2 else 0.0)
                          for i, s in enumerate(face)])
        free = [i for i, s in enumerate(face) if s == 0]
        q = fixed.copy()
        if free:
            sub = [(A[:, free], b - A @ fixed) for A, b in lv]
            sub.append((W[:, free], W @ (qd - fixed)))
            x, _ = lex_solve(sub)
            q[free] = x
            if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
                continue
        key = [np.linalg.norm(A @ q - b) for A, b in lv] + [np.linalg.norm(W @ (q - qd))]
        if best is None or lex_less(key, best_key):
            best, best_key = q, key
    return best


def lex_less(a, b, tol=1e-9):
    for x, y in zip(a, b):
        if x < y - tol * (1 + abs(y)):
            return True
        if x > y + tol * (1 + abs(y)):
            return False
    return False


def random_weight(rng, n):
    return rng.standard_normal((n, n)) + 3.0 * np.eye(n)


def dependent_jacobian(rng, n, rows, kind):
    """J with conflicting or dependent levels: 'repeat' (level 2 = combination of level 1's rows,
    rank 0), 'partial' (level 2 shares one direction with level 1), 'random'."""
    J = rng.standard_normal((sum(rows), n))
    if kind in ("repeat", "partial") and len(rows) >= 2:
        J1 = J[:rows[0]]
        C = rng.standard_normal((rows[1], rows[0]))
        block = C @ J1
        if kind == "partial":
            block[-1] = rng.standard_normal(n)
        J[rows[0]:rows[0] + rows[1]] = block
    return J


def check_report(ts, J, rows, v, q, rep, lo=None, hi=None):
    res = [np.linalg.norm(A @ q - b) for A, b in split(J, v, rows)]
    np.testing.assert_allclose(rep.residual, res, rtol=1e-9, atol=1e-9)
    assert rep.residual.shape == (len(rows),) and rep.rank.shape == (len(rows),)
    assert rep.optimal and not rep.step_cap_hit
    if lo is None:
        assert rep.at_lower == 0 and rep.at_upper == 0 and not rep.box_active
    else:
        assert rep.at_lower == sum(1 << i for i in range(len(q)) if q[i] == lo[i])
        assert rep.at_upper == sum(1 << i for i in range(len(q)) if q[i] == hi[i])


@pytest.mark.parametrize("seed", range(40))
def test_unbounded_matches_null_space_recursion(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 13))
    K = int(rng.integers(1, 5))
    rows = tuple(int(r) for r in rng.integers(1, 13, size=K))
    kind = ("random", "repeat", "partial")[seed % 3]
    J = dependent_jacobian(rng, n, rows, kind)
    W = random_weight(rng, n)
    v = rng.standard_normal(sum(rows))
    qd = rng.standard_normal(n)
    ts = primap.TaskStack(J, W, levels=rows)
    q, rep = ts.map(v, qd)
    q_ref, ranks = reference_unbounded(J, W, rows, v, qd)
    np.testing.assert_allclose(q, q_ref, atol=TOL * (1 + np.abs(q_ref).max()))
    assert list(rep.rank) == ranks, (rows, n, kind)
    if kind == "repeat" and K >= 2:
        assert rep.rank[1] == 0
    check_report(ts, J, rows, v, q, rep)
    # The padding joints of the padded instantiation come out exactly 0; the small family
    # (6 joints, levels of 6 rows) serves every problem that fits it.
    small = n <= 6 and max(rows) <= 6
    assert ts._padded_joints == (6 if small else 12)
    qp = ts._map_padded(v, qd)
    assert qp.shape == (ts._padded_joints,) and np.all(qp[n:] == 0.0)
    np.testing.assert_array_equal(qp[:n], q)


def off_centre_box(rng, n, scale):
    c = rng.uniform(-1.0, 1.0, n)
    w = rng.uniform(0.05, 1.0, n) * scale
    return c - w, c + w


@pytest.mark.parametrize("seed", range(60))
def test_box_matches_brute_force(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(1, 6))
    K = int(rng.integers(1, 4))
    rows = tuple(int(r) for r in rng.integers(1, 4, size=K))
    if seed % 4 == 3:
        rows = (7,) + rows[1:]  # a level of 7 rows: the 12-joint family
    kind = ("random", "repeat", "partial")[seed % 3]
    J = dependent_jacobian(rng, n, rows, kind)
    W = random_weight(rng, n)
    v = 3.0 * rng.standard_normal(sum(rows))
    qd = rng.standard_normal(n)
    lo, hi = off_centre_box(rng, n, 0.6)
    if seed % 5 == 4:
        lo[0] = hi[0]  # a held joint
    ts = primap.TaskStack(J, W, levels=rows)
    assert ts._padded_joints == (12 if seed % 4 == 3 else 6)
    q, rep = ts.map(v, qd, lo, hi)
    q_ref = reference_box(J, W, rows, v, qd, lo, hi)
    assert np.all(q >= lo) and np.all(q <= hi)
    np.testing.assert_allclose(q, q_ref, atol=1e-6)
    check_report(ts, J, rows, v, q, rep, lo, hi)
    q_free, _ = reference_unbounded(J, W, rows, v, qd)
    assert rep.box_active == bool(np.any(q_free < lo) or np.any(q_free > hi))
    qp = ts._map_padded(v, qd, lo, hi)
    assert qp.shape == (ts._padded_joints,) and np.all(qp[n:] == 0.0)
    np.testing.assert_array_equal(qp[:n], q)


def test_box_is_active_in_most_cases():
    """The random boxes above are tight enough that the active-set path runs (not only the
    clipping-free fast path)."""
    active = 0
    for seed in range(60):
        rng = np.random.default_rng(1000 + seed)
        n = int(rng.integers(1, 6))
        K = int(rng.integers(1, 4))
        rows = tuple(int(r) for r in rng.integers(1, 4, size=K))
        if seed % 4 == 3:
            rows = (7,) + rows[1:]
        J = dependent_jacobian(rng, n, rows, ("random", "repeat", "partial")[seed % 3])
        W = random_weight(rng, n)
        v = 3.0 * rng.standard_normal(sum(rows))
        qd = rng.standard_normal(n)
        lo, hi = off_centre_box(rng, n, 0.6)
        _, rep = primap.TaskStack(J, W, levels=rows).map(v, qd, lo, hi)
        active += rep.box_active and rep.iterations > 0
    assert active >= 30


def test_conflicting_levels_do_not_disturb_higher_ones():
    """Level 2 asks the opposite of level 1 on the same rows: level 1 is met exactly, level 2's
    residual is what level 1 forces."""
    rng = np.random.default_rng(7)
    n = 4
    A = rng.standard_normal((2, n))
    J = np.vstack([A, A])
    v = np.array([1.0, -1.0, -1.0, 1.0])
    ts = primap.TaskStack(J, np.eye(n), levels=(2, 2))
    q, rep = ts.map(v, np.zeros(n))
    np.testing.assert_allclose(A @ q, v[:2], atol=1e-12)
    assert list(rep.rank) == [2, 0]
    np.testing.assert_allclose(rep.residual, [0.0, np.linalg.norm(v[:2] - v[2:])], atol=1e-12)


def test_options_are_the_unpadded_classs():
    ts = primap.TaskStack(np.ones((5, 3)), np.eye(3), levels=(2, 3))
    assert ts.max_steps == 8 * (3 + 1) * (2 + 1)
    assert ts.rank_tolerance == 16 * np.finfo(float).eps * 5
    assert (ts.n, ts.K, ts.levels) == (3, 2, (2, 3))
    assert "levels=(2, 3)" in repr(ts)


def test_set_jacobian_replaces_and_rejects_nan():
    rng = np.random.default_rng(3)
    n, rows = 6, (3, 2)
    J1, J2 = rng.standard_normal((5, n)), rng.standard_normal((5, n))
    W = random_weight(rng, n)
    v, qd = rng.standard_normal(5), rng.standard_normal(n)
    ts = primap.TaskStack(J1, W, levels=rows)
    ts.set_jacobian(J2)
    q, _ = ts.map(v, qd)
    np.testing.assert_allclose(q, reference_unbounded(J2, W, rows, v, qd)[0], atol=1e-9)
    bad = J1.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="non_finite_input"):
        ts.set_jacobian(bad)
    np.testing.assert_array_equal(ts.map(v, qd)[0], q)  # the old J is kept
    with pytest.raises(ValueError, match=r"J must have shape \(5, 6\), got shape \(5, 5\)"):
        ts.set_jacobian(J1[:, :5])


def test_errors():
    J, W = np.ones((4, 3)), np.eye(3)
    ts = primap.TaskStack(J, W, levels=(1, 3))
    with pytest.raises(ValueError, match=r"v must have shape \(4,\), got shape \(3,\)"):
        ts.map(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"qd must have shape \(3,\)"):
        ts.map(np.zeros(4), np.zeros(4))
    with pytest.raises(TypeError, match=r"must be a real float64 array of shape \(4,\)"):
        ts.map("abc", np.zeros(3))
    with pytest.raises(ValueError, match="non_finite_input"):
        ts.map(np.array([0, np.nan, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError, match="non_finite_input"):
        ts.map(np.zeros(4), np.zeros(3), np.full(3, -np.inf), np.ones(3) * np.nan)
    with pytest.raises(ValueError, match="out_of_range"):
        ts.map(np.zeros(4), np.zeros(3), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.5, 1.0]))
    with pytest.raises(TypeError, match="both lo and hi"):
        ts.map(np.zeros(4), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"J must have shape \(sum\(levels\), n\) = \(5, n\)"):
        primap.TaskStack(J, W, levels=(2, 3))
    with pytest.raises(ValueError, match=r"W must have shape \(3, 3\)"):
        primap.TaskStack(J, np.eye(4), levels=(1, 3))
    with pytest.raises(ValueError, match=r"TaskStack: W must be nonsingular \(1-norm reciprocal"):
        primap.TaskStack(J, np.diag([1.0, 1.0, 0.0]), levels=(1, 3))
    with pytest.raises(ValueError, match="TaskStack: W contains a non-finite entry"):
        primap.TaskStack(J, np.diag([1.0, np.inf, 1.0]), levels=(1, 3))
    with pytest.raises(ValueError, match="TaskStack: J contains a non-finite entry"):
        primap.TaskStack(np.full((4, 3), np.nan), W, levels=(1, 3))
    with pytest.raises(ValueError, match=r"1 \.\. 4 levels"):
        primap.TaskStack(np.ones((5, 3)), W, levels=(1, 1, 1, 1, 1))
    with pytest.raises(ValueError, match=r"level 2 has 13 rows; each level needs 1 \.\. 12"):
        primap.TaskStack(np.ones((14, 3)), W, levels=(1, 13))
    with pytest.raises(ValueError, match=r"at most \(48, 12\)"):
        primap.TaskStack(np.ones((4, 13)), np.eye(13), levels=(1, 3))
    with pytest.raises(TypeError, match="levels must be a sequence of ints"):
        primap.TaskStack(J, W, levels=4)


def test_badly_scaled_weight_is_accepted():
    """A W that is nonsingular but badly scaled is accepted at its real size (the padding
    block c I keeps the padded W's conditioning)."""
    n = 3
    W = np.diag([1e-6, 1e-6, 1e-6])
    ts = primap.TaskStack(np.eye(n), W, levels=(n,))
    q, _ = ts.map(np.array([1.0, 2.0, 3.0]), np.zeros(n))
    np.testing.assert_allclose(q, [1.0, 2.0, 3.0], atol=1e-12)


def test_help_and_stubs():
    text = pydoc.render_doc(primap.TaskStack, renderer=pydoc.plaintext)
    for needle in ("Lexicographic", "sum(levels)", "set_jacobian", "lo <= q <= hi", "<= 12"):
        assert needle in text, needle
    stub = os.path.join(os.path.dirname(primap._primap.__file__), "_primap.pyi")
    with open(stub) as f:
        stubs = f.read()
    assert "class TaskStack" in stubs and "class TaskStackReport" in stubs
    assert "-> tuple[numpy.typing.NDArray[numpy.float64], TaskStackReport]" in stubs
