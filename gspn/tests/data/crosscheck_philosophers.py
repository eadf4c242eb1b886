#!/usr/bin/env python3
"""Independent cross-check of the philosophers' mean time to deadlock, in
extended precision. Reads the GreatSPN file with the standard library,
builds the CTMC by breadth-first search, and solves (-Q_TT) tau = 1 over the
transient markings by Gauss-Seidel in numpy's long double (80-bit on x86), to
a residual of 1e-17. Shares no code with petrinav.

    python3 -m pip install numpy
    python3 crosscheck_philosophers.py ../../../../shared/benchmarks/gspn/philosophers.12.PNPRO

Only what these files use is read: EXP transitions whose delays name
constants, INPUT and OUTPUT arcs, and infinite-server semantics (the rate
times the enabling degree), the default when `nservers` is absent.
"""
import sys
import xml.etree.ElementTree as ET

import numpy as np

root = ET.parse(sys.argv[1]).getroot()
consts = {c.get("name"): float(c.get("value")) for c in root.iter("constant")}
places = [p.get("name") for p in root.iter("place")]
index = {p: i for i, p in enumerate(places)}
m0 = tuple(int(p.get("marking", "0")) for p in root.iter("place"))
trans = {}
for t in root.iter("transition"):
    assert t.get("type") == "EXP" and t.get("nservers") is None, t.attrib
    d = t.get("delay")
    trans[t.get("name")] = {"rate": consts[d] if d in consts else float(d), "in": {}, "out": {}}
for a in root.iter("arc"):
    kind, mult = a.get("kind"), int(a.get("mult", "1"))
    if kind == "INPUT":
        trans[a.get("head")]["in"][index[a.get("tail")]] = mult
    elif kind == "OUTPUT":
        trans[a.get("tail")]["out"][index[a.get("head")]] = mult
    else:
        raise SystemExit(f"unexpected arc kind {kind}")

states = {m0: 0}
order = [m0]
succ = []  # per state: list of (target, rate)
k = 0
while k < len(order):
    m = order[k]
    out = []
    for t in trans.values():
        degree = min((m[p] // w for p, w in t["in"].items()), default=0)
        if degree == 0:
            continue
        n = list(m)
        for p, w in t["in"].items():
            n[p] -= w
        for p, w in t["out"].items():
            n[p] += w
        n = tuple(n)
        if n not in states:
            states[n] = len(order)
            order.append(n)
        out.append((states[n], t["rate"] * degree))
    succ.append(out)
    k += 1

transient = [i for i, o in enumerate(succ) if o]
print(f"{len(order)} markings, {len(order) - len(transient)} dead")
tau = np.zeros(len(order), dtype=np.longdouble)
exit_rate = [np.longdouble(sum(r for _, r in o)) for o in succ]
one = np.longdouble(1)
for sweep in range(1, 100000):
    for i in transient:
        tau[i] = (one + sum(np.longdouble(r) * tau[j] for j, r in succ[i])) / exit_rate[i]
    residual = max(
        abs(exit_rate[i] * tau[i] - one - sum(np.longdouble(r) * tau[j] for j, r in succ[i]))
        for i in transient
    )
    if residual < 1e-17:
        break
value = np.format_float_positional(tau[0], precision=18, unique=False)
print(f"mean time to deadlock {value} (long double, {sweep} sweeps, residual {float(residual):.1e})")
