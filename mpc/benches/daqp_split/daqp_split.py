#!/usr/bin/env python
"""DAQP with its update timed: an --ext-qp tool for the shared benchmark harness.

Usage (from the harness's run_all.py):
  --ext-qp "daqp_full=PY mpc/benches/daqp_split/daqp_split.py full {problem} {out}"
  --ext-qp "daqp_solve=PY mpc/benches/daqp_split/daqp_split.py solve {problem} {out}"

Why: DAQP's Python binding forms the LDP of each new QP (v = R^-T f, d = b + M v) in
`Model.update`, outside the `solve_time` the harness reports for it; our solver's time per QP
includes the equivalent work. `full` reports update + solve per QP, `solve` the solve alone
(which should reproduce the harness's own DAQP row, a check of this tool). Both time the C
calls with a monotonic clock in C (daqp_split.c), on DAQP built from its pip sdist
(DAQP_SRC = the unpacked `daqp-<version>/csrc`) with the binding's compiler flags. The QP
sequence is the harness's: the exported condensed block when present, otherwise condensed
by the harness's own `problems_mpc` (BENCH_DIR = the harness directory).
Benchmark-only; not part of the build.
"""
import ctypes
import glob
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPEATS = 5


def build():
    src = os.environ["DAQP_SRC"]
    lib = os.path.join(os.environ.get("TMPDIR", "/tmp"), "libdaqp_split.so")
    sources = sorted(glob.glob(os.path.join(src, "src", "*.c"))) + [os.path.join(HERE, "daqp_split.c")]
    if not os.path.exists(lib) or os.path.getmtime(lib) < max(map(os.path.getmtime, sources)):
        subprocess.check_call(["gcc", "-shared", "-fPIC", "-O3", "-DPROFILING", "-fassociative-math",
                               "-fno-signed-zeros", "-fno-trapping-math", "-I" + os.path.join(src, "include"),
                               "-o", lib] + sources + ["-lm"])
    return ctypes.CDLL(lib)


def sequence(d):
    """(H, G, vlo, vhi, [f], [glo], [ghi]) of the exported problem, as the harness's DAQP gets them."""
    if "condensed" in d:
        c = d["condensed"]
        return (np.array(c["H"], float), np.array(c["G"], float), np.array(c["vlo"], float),
                np.array(c["vhi"], float), [np.array(v, float) for v in c["f"]],
                [np.array(v, float) for v in c["glo"]], [np.array(v, float) for v in c["ghi"]])
    sys.path.insert(0, os.environ["BENCH_DIR"])
    import problems_mpc as pm
    p = pm.by_name(d["name"])
    c = pm.condense(p)
    vecs = [c.vectors(np.array(z, float), np.array(r, float)) for z, r in zip(d["z0"], d["r"])]
    return c.H, c.G, c.vlo, c.vhi, [v[0] for v in vecs], [v[1] for v in vecs], [v[2] for v in vecs]


def main(mode, problem, out):
    with open(problem) as f:
        d = json.load(f)
    H, G, vlo, vhi, F, GLO, GHI = sequence(d)
    n, mg, nqp = H.shape[0], G.shape[0], len(F)
    m = n + mg
    # The harness's adapter (qp_solvers.Daqp): simple bounds first, infinite row bounds at +-1e30.
    bu = np.ascontiguousarray([np.concatenate([vhi, np.minimum(g, 1e30)]) for g in GHI])
    bl = np.ascontiguousarray([np.concatenate([vlo, np.maximum(g, -1e30)]) for g in GLO])
    f = np.ascontiguousarray(F)
    H = np.ascontiguousarray(H)
    A = np.ascontiguousarray(G) if mg else np.zeros((1, n))
    t_upd = np.zeros((REPEATS, nqp))
    t_sol = np.zeros((REPEATS, nqp))
    x = np.zeros((nqp, n))
    iters = np.zeros(nqp, dtype=np.int32)
    flags = np.zeros(nqp, dtype=np.int32)
    lib = build()
    dp = ctypes.POINTER(ctypes.c_double)
    ip = ctypes.POINTER(ctypes.c_int)
    P = lambda a: a.ctypes.data_as(dp)  # noqa: E731
    lib.run_sequence.argtypes = [ctypes.c_int] * 4 + [dp] * 8 + [ip, ip]
    flag = lib.run_sequence(n, mg, nqp, REPEATS, P(H), P(A), P(f), P(bu), P(bl), P(t_upd), P(t_sol),
                            P(x), iters.ctypes.data_as(ip), flags.ctypes.data_as(ip))
    if flag < 0:
        raise SystemExit(f"daqp setup failed: {flag}")
    t = t_sol if mode == "solve" else t_upd + t_sol
    with open(out, "w") as fo:
        json.dump(dict(solver=f"daqp-c-{mode}", form="condensed", solve_time_s=t.tolist(),
                       iters=iters.tolist(), ok=[bool(v in (1, 2)) for v in flags], V=x.tolist()), fo)


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in ("full", "solve"):
        raise SystemExit(__doc__)
    main(*sys.argv[1:])
