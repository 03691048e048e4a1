#!/usr/bin/env python3
"""The CSTR SL-MPC closed loop of examples/cstr_mpc.gpm (process CSTR_SLMPC), written with
CasADi, as a benchmark reference for gmpc (issue 9). Not part of the project or its tests.

Same model equations and parameters, Ts = 0.05 min, horizon 20, weights (Wy = 1, WΔu = 0.01),
bounds (250 ≤ Tc ≤ 350, |ΔTc| ≤ 5), set points 350 → 390 (t ≥ 1) → 360 K (t ≥ 5) over 9 min
(180 samples), and the formulation of docs mpc.md §1. Per sample:

  linearise  CasADi AD: one Function (f, ∂f/∂x, ∂f/∂u) built once, evaluated at (x_k, u_{k−1})
  build      Euler (Ad = I + Ts A, Bd = Ts B, e = Ts f), the Δu-augmented condensed QP in numpy
             (Γ by the Markov recursion, Hc = Γ'WyΓ + R̄, hc = Γ'Wy(free − r))
  solve      DAQP (dual active set, the `daqp` package) with its default automatic proximal
             regularisation; --qp qpoases: casadi conic/qpOASES, dense
  (Both fail unregularised on this loop: at sample 28, t = 1.4 min on the way to ignition,
  cond(Hc) = 6.6e12 — DAQP with eps_prox = 0 returns exit flag −5, qpOASES fails even with
  enableRegularisation.)
  integrate  casadi integrator (CVODES, RelTol 1e-8, AbsTol 1e-10) over one sample, Tc held

Run (from the repository root):
  python3 -m venv /tmp/venv-casadi && /tmp/venv-casadi/bin/pip install casadi numpy daqp
  /tmp/venv-casadi/bin/python benches/python/cstr_casadi.py [--compare gmpc.csv] [--repeat N]

--compare takes the results CSV of
  gmpc simulate examples/cstr_mpc.gpm --process CSTR_SLMPC --out gmpc.csv
and prints max |T − T_gmpc| and max |Tc − Tc_gmpc| over the sample instants.
"""

import argparse
import csv
import time

import casadi as ca
import numpy as np

# Parameters of MODEL CSTR and the ASSIGNed inputs.
V, K0, EOR, DH, RHOCP, UA = 0.1, 7.2e10, 8750.0, -5.0e4, 239.0, 50.0
F, CAF, TF, TC0 = 0.1, 1.0, 350.0, 300.0
TS, HORIZON, W_Y, W_DU = 0.05, 20, 1.0, 0.01
TC_MIN, TC_MAX, RATE = 250.0, 350.0, 5.0
T_END = 9.0


def set_point(t):
    """The schedule: RESET Tsp := 390 at t = 1, := 360 at t = 5 (the RESET acts before the
    controller's sample at the same instant)."""
    eps = 1e-9
    if t < 1.0 - eps:
        return 350.0
    if t < 5.0 - eps:
        return 390.0
    return 360.0


def model():
    """x = (Ca, T), u = Tc: the two balances with k, r, Q substituted."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    c_a, temp = x[0], x[1]
    k = K0 * ca.exp(-EOR / temp)
    r = k * c_a
    q = UA * (u[0] - temp)
    rhs = ca.vertcat(
        (F * (CAF - c_a) - V * r) / V,
        (RHOCP * F * (TF - temp) + (-DH) * V * r + q) / (RHOCP * V),
    )
    return x, u, rhs


def condensed_qp(ad, bd, cd, e, dr, u_prev_abs):
    """mpc.md §1 condensed form of the SL-MPC QP (X̂0 = 0): z = ΔU_0..ΔU_{T−1}.
    Returns H, h and the rows/bounds for DAQP (simple bounds first, then L z)."""
    n = HORIZON
    # Markov blocks G_k = Cd S_k, S_0 = Bd, S_k = Ad S_{k−1} + Bd (step response of Δu).
    markov = np.empty(n)
    s = bd.copy()
    for k in range(n):
        if k > 0:
            s = ad @ s + bd
        markov[k] = (cd @ s)[0, 0]
    gamma = np.zeros((n, n))
    for t in range(n):
        gamma[t, : t + 1] = markov[t::-1]
    # Free response: zero moves from X̂0 = 0 with the affine drive e.
    free = np.empty(n)
    x = np.zeros((2, 1))
    for t in range(n):
        x = ad @ x + e
        free[t] = (cd @ x)[0, 0]
    h_mat = W_Y * gamma.T @ gamma + W_DU * np.eye(n)
    h_vec = W_Y * gamma.T @ (free - dr)
    lower_tri = np.tril(np.ones((n, n)))
    lo = np.concatenate([np.full(n, -RATE), np.full(n, TC_MIN - u_prev_abs)])
    hi = np.concatenate([np.full(n, RATE), np.full(n, TC_MAX - u_prev_abs)])
    return h_mat, h_vec, lower_tri, lo, hi


class DaqpSolver:
    def __init__(self):
        import daqp

        self.daqp = daqp

    def solve(self, h_mat, h_vec, a_rows, lo, hi):
        z, _, flag, _ = self.daqp.solve(
            h_mat, h_vec, a_rows, hi, lo, primal_tol=1e-9
        )
        if flag != 1:
            raise RuntimeError(f"DAQP exit flag {flag}")
        return np.asarray(z)


class QpoasesSolver:
    """casadi conic with qpOASES (dense; bounds on z and the L z rows), built once."""

    def __init__(self):
        n = HORIZON
        self.solver = ca.conic(
            "qp",
            "qpoases",
            {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(n, n)},
            {"printLevel": "none", "error_on_fail": True, "enableRegularisation": True},
        )

    def solve(self, h_mat, h_vec, a_rows, lo, hi):
        n = HORIZON
        sol = self.solver(
            h=h_mat, g=h_vec, a=a_rows, lbx=lo[:n], ubx=hi[:n], lba=lo[n:], uba=hi[n:]
        )
        return np.asarray(sol["x"]).ravel()


def steady_state(jac_f, x_guess, u):
    """INITIAL STEADY_STATE: Newton on f(x, u) = 0 from the PRESET guess."""
    x = np.array(x_guess, dtype=float)
    for _ in range(50):
        f, a, _ = (np.asarray(v) for v in jac_f(x, u))
        dx = np.linalg.solve(a, -f.ravel())
        x += dx
        if np.max(np.abs(dx)) < 1e-12 * max(1.0, np.max(np.abs(x))):
            break
    return x


def closed_loop(qp_solver):
    """One run; returns (times, T, Tc, per-phase seconds)."""
    x_sym, u_sym, rhs = model()
    # Built once, outside the loop.
    jac_f = ca.Function(
        "lin", [x_sym, u_sym], [rhs, ca.jacobian(rhs, x_sym), ca.jacobian(rhs, u_sym)]
    )
    plant = ca.integrator(
        "plant",
        "cvodes",
        {"x": x_sym, "p": u_sym, "ode": rhs},
        0.0,
        TS,
        {"reltol": 1e-8, "abstol": 1e-10},
    )
    cd = np.array([[0.0, 1.0]])
    eye = np.eye(2)
    x = steady_state(jac_f, [0.5, 350.0], TC0)
    u = TC0
    n_samples = int(round(T_END / TS))
    times, temps, moves = [], [], []
    split = {"linearise": 0.0, "build": 0.0, "solve": 0.0, "integrate": 0.0}
    for k in range(n_samples):
        t = k * TS
        t0 = time.perf_counter()
        f, a, b = (np.asarray(v) for v in jac_f(x, u))
        t1 = time.perf_counter()
        ad = eye + TS * a
        bd = TS * b.reshape(2, 1)
        e = TS * f.reshape(2, 1)
        h_mat, h_vec, a_rows, lo, hi = condensed_qp(
            ad, bd, cd, e, set_point(t) - x[1], u
        )
        t2 = time.perf_counter()
        try:
            z = qp_solver.solve(h_mat, h_vec, a_rows, lo, hi)
        except RuntimeError as err:
            cond = np.linalg.cond(h_mat)
            raise SystemExit(f"sample {k} (t = {t:.2f} min, cond(Hc) = {cond:.2e}): "
                             f"{str(err).splitlines()[-1]}") from None
        t3 = time.perf_counter()
        u = u + z[0]
        times.append(t)
        temps.append(x[1])
        moves.append(u)
        x = np.asarray(plant(x0=x, p=u)["xf"]).ravel()
        t4 = time.perf_counter()
        split["linearise"] += t1 - t0
        split["build"] += t2 - t1
        split["solve"] += t3 - t2
        split["integrate"] += t4 - t3
    times.append(n_samples * TS)
    temps.append(x[1])
    return np.array(times), np.array(temps), np.array(moves), split


def compare(path, times, temps, moves):
    """max |T − T_gmpc| (and Tc) at the sample instants, from a gmpc results CSV."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    t_key = next(k for k in rows[0] if k.strip().lower() in ("time", "t"))
    col = {k.strip(): k for k in rows[0]}
    t_col = next(col[k] for k in col if k.endswith("R1.T"))
    tc_col = next(col[k] for k in col if k.endswith("R1.Tc"))
    g_t = np.array([float(r[t_key]) for r in rows])
    g_temp = np.array([float(r[t_col]) for r in rows])
    g_tc = np.array([float(r[tc_col]) for r in rows])
    d_temp, d_tc = 0.0, 0.0
    matched = 0
    for i, t in enumerate(times):
        rows_at = np.nonzero(np.abs(g_t - t) <= 1e-9)[0]
        if rows_at.size == 0:
            continue
        matched += 1
        d_temp = max(d_temp, np.max(np.abs(g_temp[rows_at] - temps[i])))
        # At a sample instant the last row holds the input applied from it on.
        if i < len(moves):
            d_tc = max(d_tc, abs(g_tc[rows_at[-1]] - moves[i]))
    return d_temp, d_tc, matched


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--qp", choices=["daqp", "qpoases"], default="daqp")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs (the best is reported)")
    ap.add_argument("--compare", help="gmpc results CSV of CSTR_SLMPC")
    ap.add_argument("--out", help="write this run's time, T, Tc to a CSV")
    args = ap.parse_args()
    qp_solver = DaqpSolver() if args.qp == "daqp" else QpoasesSolver()
    best = None
    for _ in range(args.repeat):
        start = time.perf_counter()
        times, temps, moves, split = closed_loop(qp_solver)
        wall = time.perf_counter() - start
        if best is None or wall < best[0]:
            best = (wall, split)
    wall, split = best
    n = len(moves)
    print(f"CasADi SL-MPC ({args.qp}, CVODES): {n} samples, best of {args.repeat}: "
          f"{wall * 1e3:.2f} ms per run, {wall / n * 1e6:.1f} µs per sample, "
          f"{n / wall:.0f} samples/s")
    print("per-sample split (µs): " + ", ".join(
        f"{k} {v / n * 1e6:.1f}" for k, v in split.items()))
    print(f"T at t = 1, 5, 9 min: {temps[20]:.4f}, {temps[100]:.4f}, {temps[-1]:.4f} K")
    if args.out:
        with open(args.out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time", "T", "Tc"])
            for i, t in enumerate(times):
                w.writerow([t, temps[i], moves[i] if i < n else ""])
    if args.compare:
        d_temp, d_tc, matched = compare(args.compare, times, temps, moves)
        print(f"vs gmpc at {matched} sample instants: max |T - T_gmpc| = {d_temp:.3e} K, "
              f"max |Tc - Tc_gmpc| = {d_tc:.3e} K")


if __name__ == "__main__":
    main()
