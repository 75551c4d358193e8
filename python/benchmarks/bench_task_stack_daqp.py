#!/usr/bin/env python3
"""primap.TaskStack against DAQP's hierarchical QP on benchmarks/bench_task_stack.cpp's problem
(docs/task-stack.md, "Speed"), both called from Python.
Usage: python bench_task_stack_daqp.py [--repeat R] [--number C]   (needs the `daqp` package)

The problem: TaskStack<7,3,3> on a Franka-Panda-like arm (modified DH, geometric Jacobian; level 1
end-effector position, level 2 orientation), 64 configurations along a joint-space path, a new
one every call, v = (0.10, -0.05, 0.08, 0.3, -0.2, 0.1), qd = 0, W = diag(1, 1, 1, 1, 2, 2, 2);
unbounded and in the C++ benchmark's box at 60 % (each joint's unbounded speed magnitude at
cycle 0 times 0.6, plus 1e-3, off-centre by 10 %).

- primap: `ts.set_jacobian(J)` + `ts.map(v, qd[, lo, hi])` on one TaskStack (the Python call is
  cold every time: docs/task-stack.md, "Warm start").
- DAQP: one `daqp.solve` of the hierarchical QP of python/tests/test_task_stack_daqp.py
  (daqp_hierarchical: z = (x, s), x = W (q - qd), hard rows [J W^-1, -I] z = v - J qd and the
  box, priority levels s_1 = 0, s_2 = 0, H = I), its arrays built for all 64 cycles before the
  timing, so only the solve call (DAQP's setup of its workspace included, as every call of
  daqp.solve does) is timed, plus q = qd + W^-1 x.
Both include the Python call overhead (argument conversion, result arrays). CPU time of this
process (time.process_time), median over R repeats of C calls, microseconds per call, with the
min and max of the repeats. The two answers are compared once per cycle (max |q - q_daqp|).
"""

import argparse

import numpy as np

import daqp
import primap
from bench_task_stack import per_call_us  # the same timer as the package's benchmark

KA = (0, 0, 0, 0.0825, -0.0825, 0, 0.088)
KD = (0.333, 0, 0.316, 0, 0.384, 0, 0)
KALPHA = (0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2)


def panda_jacobian(q):
    """Geometric Jacobian (rows: position, then orientation) of the modified-DH chain at q,
    as benchmarks/bench_task_stack.cpp's panda_jacobian."""
    T = np.eye(4)
    z, p = [], []
    for i in range(7):
        ca, sa = np.cos(KALPHA[i]), np.sin(KALPHA[i])
        ct, st = np.cos(q[i]), np.sin(q[i])
        A = np.array([[ct, -st, 0, KA[i]], [st * ca, ct * ca, -sa, -sa * KD[i]],
                      [st * sa, ct * sa, ca, ca * KD[i]], [0, 0, 0, 1]])
        T = T @ A
        z.append(T[:3, 2].copy())
        p.append(T[:3, 3].copy())
    pe = p[6] + z[6] * 0.107
    J = np.zeros((6, 7))
    for i in range(7):
        J[:3, i] = np.cross(z[i], pe - p[i])
        J[3:, i] = z[i]
    return J


def cycles():
    Js = []
    for k in range(64):
        q = np.array([0.3 + 0.4 * np.sin(0.1 * k + i) for i in range(7)])
        q[3] = -1.5 + 0.2 * np.sin(0.1 * k)
        Js.append(panda_jacobian(q))
    return Js


def daqp_problem(J, W, v, qd, lo=None, hi=None, rows=(3, 3)):
    n, m = len(qd), J.shape[0]
    Wi = np.linalg.inv(W)
    b0 = v - J @ qd
    A, bu, bl = [np.hstack([J @ Wi, -np.eye(m)])], [b0], [b0]
    if lo is not None:
        A.append(np.hstack([Wi, np.zeros((n, m))]))
        bu.append(hi - qd)
        bl.append(lo - qd)
    hard = sum(a.shape[0] for a in A)
    A.append(np.hstack([np.zeros((m, n)), np.eye(m)]))
    bu.append(np.zeros(m))
    bl.append(np.zeros(m))
    sense = np.zeros(hard + m, dtype=np.intc)
    sense[:m] = 5
    bp = np.cumsum((hard,) + tuple(rows)).astype(np.intc)
    return (np.eye(n + m), np.zeros(n + m), np.ascontiguousarray(np.vstack(A)),
            np.concatenate(bu), np.concatenate(bl), sense, bp, Wi)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--number", type=int, default=6400)
    a = ap.parse_args()
    Js = cycles()
    v = np.array([0.10, -0.05, 0.08, 0.3, -0.2, 0.1])
    qd = np.zeros(7)
    W = np.diag([1.0, 1, 1, 1, 2, 2, 2])
    ts = primap.TaskStack(Js[0], W, levels=(3, 3))
    x0, _ = ts.map(v, qd)
    m = np.abs(x0) * 0.6 + 1e-3
    lo, hi = -m + 0.1 * m, m + 0.1 * m
    print(f"daqp {getattr(daqp, '__version__', '')} primap {getattr(primap, '__version__', '')}")
    for name, box in (("unbounded", None), ("box 60 %", (lo, hi))):
        blo, bhi = box if box else (None, None)
        probs = [daqp_problem(J, W, v, qd, blo, bhi) for J in Js]
        # Agreement and the active bounds, once per cycle.
        dq, active, steps, flags = 0.0, 0, 0, set()
        for J, pr in zip(Js, probs):
            ts.set_jacobian(J)
            q, rep = ts.map(v, qd) if box is None else ts.map(v, qd, blo, bhi)
            z, _, ef, info = daqp.solve(*pr[:6], break_points=pr[6])
            flags.add(ef)
            q_daqp = qd + pr[7] @ np.asarray(z)[:7]
            dq = max(dq, np.abs(q - q_daqp).max())
            active += bin(rep.at_lower | rep.at_upper).count("1")
            steps += info["iterations"]
        k = [0]

        def primap_call():
            i = k[0]
            ts.set_jacobian(Js[i])
            if box is None:
                ts.map(v, qd)
            else:
                ts.map(v, qd, blo, bhi)
            k[0] = (i + 1) & 63

        def daqp_call():
            i = k[0]
            pr = probs[i]
            z, _, _, _ = daqp.solve(*pr[:6], break_points=pr[6])
            qd + pr[7] @ np.asarray(z)[:7]
            k[0] = (i + 1) & 63

        for label, fn in (("primap.TaskStack set_jacobian+map", primap_call),
                          ("daqp.solve hierarchical", daqp_call)):
            med, mn, mx = per_call_us(fn, a.number, a.repeat)
            print(f"{name:10s} {label:36s} {med:8.2f} us  (min {mn:.2f}, max {mx:.2f})")
        print(f"{name:10s} max |q - q_daqp| {dq:.1e}, active bounds/cycle {active / 64:.2f}, "
              f"DAQP iterations/cycle {steps / 64:.1f}, DAQP exitflags {sorted(flags)}")


if __name__ == "__main__":
    main()
