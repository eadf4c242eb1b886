#!/usr/bin/env python3
"""Independent cross-check of the Kanban throughput: builds the CTMC from the
description in shared/benchmarks/gspn/README.md with plain Python and solves
it with scipy's SuperLU. Shares no code with petrinav.

    python3 -m pip install scipy numpy
    python3 crosscheck_kanban.py 3
"""
import sys
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

N = int(sys.argv[1]) if len(sys.argv) > 1 else 3
redo, ok = [0.36, 0.42, 0.39, 0.33], [0.84, 0.98, 0.91, 0.77]
P = {}
for i in range(4):
    for k in ("free", "m", "b", "d"):
        P[f"{k}{i+1}"] = len(P)
T = [({"free1": 1}, {"m1": 1}, 1.0)]
for i in range(1, 5):
    T += [({f"m{i}": 1}, {f"b{i}": 1}, redo[i-1]), ({f"m{i}": 1}, {f"d{i}": 1}, ok[i-1]),
          ({f"b{i}": 1}, {f"m{i}": 1}, 0.3)]
T += [({"d1": 1, "free2": 1, "free3": 1}, {"free1": 1, "m2": 1, "m3": 1}, 0.4),
      ({"d2": 1, "d3": 1, "free4": 1}, {"free2": 1, "free3": 1, "m4": 1}, 0.5),
      ({"d4": 1}, {"free4": 1}, 0.9)]
T = [([(P[k], v) for k, v in i.items()], [(P[k], v) for k, v in o.items()], r) for i, o, r in T]
m0 = [0] * 16
for i in range(4):
    m0[P[f"free{i+1}"]] = N
index = {tuple(m0): 0}
states = [tuple(m0)]
rows, cols, vals = [], [], []
k = 0
while k < len(states):
    m = states[k]
    for ins, outs, r in T:
        if all(m[p] >= v for p, v in ins):
            n = list(m)
            for p, v in ins:
                n[p] -= v
            for p, v in outs:
                n[p] += v
            n = tuple(n)
            if n not in index:
                index[n] = len(states)
                states.append(n)
            rows.append(k); cols.append(index[n]); vals.append(r)
    k += 1
n = len(states)
Q = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
Q = Q - sp.diags(np.asarray(Q.sum(axis=1)).ravel())
A = Q.T.tolil()
A[n - 1, :] = np.ones(n)
b = np.zeros(n); b[n - 1] = 1.0
pi = spla.spsolve(A.tocsc(), b)
x_in = sum(pi[i] for i, m in enumerate(states) if m[P["free1"]] > 0)
print(f"N={N} states={n} transitions={len(vals)} throughput(in)={x_in:.15f}")
