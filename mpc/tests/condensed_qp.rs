//! The dense dual active-set solver on its own: against brute-force enumeration of active sets
//! on small random QPs, an exact KKT certificate on larger ones, warm starts, degenerate and
//! infeasible cases.

// Reference code indexes matrices explicitly: clearer than iterator chains here.
#![allow(clippy::needless_range_loop)]

mod condensed_common;

use condensed_common::{INF, Rng};

/// Every test runs with both factorisations of the working set: the dense `J = L⁻ᵀQ` (the
/// default below `range_form_from` = 64 variables, all sizes here) and the range-space
/// `L⁻¹N = Q₁R`.
fn forms() -> [ActiveSetSettings; 2] {
    [usize::MAX, 0].map(|range_form_from| ActiveSetSettings {
        range_form_from,
        ..Default::default()
    })
}
use gmpc_mpc::condensed::{ActiveSet, ActiveSetSettings, QpData, QpStatus};

/// A QP owned by the test: H (col-major), g, bounds, rows (row-major).
#[derive(Clone)]
struct Qp {
    n: usize,
    m: usize,
    h: Vec<f64>,
    g: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    a: Vec<f64>,
    lba: Vec<f64>,
    uba: Vec<f64>,
    row_len: Vec<usize>,
}

impl Qp {
    fn data(&self) -> QpData<'_> {
        QpData {
            h: &self.h,
            g: &self.g,
            lb: &self.lb,
            ub: &self.ub,
            a: &self.a,
            lba: &self.lba,
            uba: &self.uba,
            row_len: &self.row_len,
        }
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                s += 0.5 * x[i] * self.h[j * n + i] * x[j];
            }
            s += self.g[i] * x[i];
        }
        s
    }
    fn row(&self, r: usize) -> &[f64] {
        &self.a[r * self.n..(r + 1) * self.n]
    }
    fn max_violation(&self, x: &[f64]) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n {
            v = v.max(self.lb[i] - x[i]).max(x[i] - self.ub[i]);
        }
        for r in 0..self.m {
            let ax: f64 = self.row(r).iter().zip(x).map(|(a, b)| a * b).sum();
            v = v.max(self.lba[r] - ax).max(ax - self.uba[r]);
        }
        v
    }
}

/// A random strictly convex QP whose constraints hold at a random interior point x_f, with
/// some bounds and row sides infinite; `coupling` scales the chance that a bound is finite.
fn random_qp(n: usize, m: usize, seed: u64) -> Qp {
    let mut rng = Rng::new(seed);
    let f: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..n).map(|k| f[i * n + k] * f[j * n + k]).sum();
            h[j * n + i] = s + if i == j { 0.1 } else { 0.0 };
        }
    }
    let g: Vec<f64> = (0..n).map(|_| rng.range(-4.0, 4.0)).collect();
    let xf: Vec<f64> = (0..n).map(|_| rng.range(-0.5, 0.5)).collect();
    let mut lb = vec![-INF; n];
    let mut ub = vec![INF; n];
    for i in 0..n {
        if rng.uniform() < 0.7 {
            lb[i] = xf[i] - rng.range(0.05, 1.0);
        }
        if rng.uniform() < 0.7 {
            ub[i] = xf[i] + rng.range(0.05, 1.0);
        }
    }
    let a: Vec<f64> = (0..m * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut lba = vec![-INF; m];
    let mut uba = vec![INF; m];
    for r in 0..m {
        let ax: f64 = (0..n).map(|k| a[r * n + k] * xf[k]).sum();
        if rng.uniform() < 0.7 {
            lba[r] = ax - rng.range(0.0, 0.6);
        }
        if rng.uniform() < 0.7 {
            uba[r] = ax + rng.range(0.0, 0.6);
        }
    }
    Qp {
        n,
        m,
        h,
        g,
        lb,
        ub,
        a,
        lba,
        uba,
        row_len: vec![n; m],
    }
}

/// Solves the equality-constrained QP on the given active constraints (normals as rows, rhs)
/// through the KKT system, by Gaussian elimination; None if singular.
fn eqp(qp: &Qp, normals: &[Vec<f64>], rhs: &[f64]) -> Option<Vec<f64>> {
    let (n, k) = (qp.n, normals.len());
    let dim = n + k;
    let mut m = vec![vec![0.0; dim + 1]; dim];
    for i in 0..n {
        for j in 0..n {
            m[i][j] = qp.h[j * n + i];
        }
        m[i][dim] = -qp.g[i];
        for (c, nc) in normals.iter().enumerate() {
            m[i][n + c] = nc[i];
            m[n + c][i] = nc[i];
        }
    }
    for (c, r) in rhs.iter().enumerate() {
        m[n + c][dim] = *r;
    }
    for col in 0..dim {
        let piv = (col..dim).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[piv][col].abs() < 1e-12 {
            return None;
        }
        m.swap(col, piv);
        for r in col + 1..dim {
            let f = m[r][col] / m[col][col];
            for c in col..=dim {
                m[r][c] -= f * m[col][c];
            }
        }
    }
    let mut x = vec![0.0; dim];
    for r in (0..dim).rev() {
        let s: f64 = (r + 1..dim).map(|c| m[r][c] * x[c]).sum();
        x[r] = (m[r][dim] - s) / m[r][r];
    }
    x.truncate(n);
    Some(x)
}

/// The optimum by enumeration: every choice of (inactive / at lower / at upper) for each of the
/// n + m constraints with at most n active; the feasible EQP solution of least cost.
fn brute_force(qp: &Qp) -> Option<Vec<f64>> {
    let total = qp.n + qp.m;
    let combos = 3usize.pow(total as u32);
    let mut best: Option<(f64, Vec<f64>)> = None;
    for code in 0..combos {
        let mut c = code;
        let mut normals = Vec::new();
        let mut rhs = Vec::new();
        let mut ok = true;
        for k in 0..total {
            let choice = c % 3;
            c /= 3;
            if choice == 0 {
                continue;
            }
            let (normal, lo, hi) = if k < qp.n {
                let mut e = vec![0.0; qp.n];
                e[k] = 1.0;
                (e, qp.lb[k], qp.ub[k])
            } else {
                let r = k - qp.n;
                (qp.row(r).to_vec(), qp.lba[r], qp.uba[r])
            };
            let b = if choice == 1 { lo } else { hi };
            if !b.is_finite() {
                ok = false;
                break;
            }
            normals.push(normal);
            rhs.push(b);
        }
        if !ok || normals.len() > qp.n {
            continue;
        }
        let Some(x) = eqp(qp, &normals, &rhs) else {
            continue;
        };
        if qp.max_violation(&x) > 1e-9 {
            continue;
        }
        let f = qp.objective(&x);
        if best.as_ref().is_none_or(|(bf, _)| f < *bf) {
            best = Some((f, x));
        }
    }
    best.map(|(_, x)| x)
}

/// Checks the KKT conditions from the solver's own working set, independently recomputed:
/// stationarity, primal feasibility, dual sign, complementarity; returns the worst residual.
fn kkt_residual(qp: &Qp, solver: &ActiveSet) -> f64 {
    let n = qp.n;
    let x = solver.x();
    let mut grad: Vec<f64> = (0..n)
        .map(|i| qp.g[i] + (0..n).map(|j| qp.h[j * n + i] * x[j]).sum::<f64>())
        .collect();
    let mut worst: f64 = 0.0;
    for (c, side, lam) in solver.working_set() {
        worst = worst.max(-lam); // dual sign
        let (ax, lo, hi, normal): (f64, f64, f64, Vec<f64>) = if c < n {
            let mut e = vec![0.0; n];
            e[c] = 1.0;
            (x[c], qp.lb[c], qp.ub[c], e)
        } else {
            let r = c - n;
            let row = qp.row(r).to_vec();
            let ax = row.iter().zip(x).map(|(a, b)| a * b).sum();
            (ax, qp.lba[r], qp.uba[r], row)
        };
        // Complementarity: an active constraint holds with equality.
        let gap = if side > 0.0 { ax - lo } else { hi - ax };
        worst = worst.max(gap.abs() * lam.abs().max(1.0));
        for i in 0..n {
            grad[i] -= lam * side * normal[i];
        }
    }
    let stationarity = grad.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
    worst.max(stationarity).max(qp.max_violation(x))
}

#[test]
fn matches_brute_force_enumeration_on_small_random_qps() {
    for form in forms() {
        let mut compared = 0;
        for seed in 0..120 {
            let n = 1 + (seed as usize % 4);
            let m = seed as usize % 4;
            let qp = random_qp(n, m, seed);
            let Some(reference) = brute_force(&qp) else {
                continue;
            };
            let mut solver = ActiveSet::new(n, m, form);
            let status = solver.solve(&qp.data(), true, false);
            assert_eq!(status, QpStatus::Solved, "seed {seed}");
            for (a, b) in solver.x().iter().zip(&reference) {
                assert!(
                    (a - b).abs() <= 1e-7 * (1.0 + b.abs()),
                    "seed {seed}: {:?} vs brute force {:?}",
                    solver.x(),
                    reference
                );
            }
            compared += 1;
        }
        assert!(compared >= 100, "only {compared} feasible instances");
    }
}

#[test]
fn kkt_conditions_hold_on_larger_random_qps() {
    for form in forms() {
        for seed in 0..40 {
            let (n, m) = (10 + seed as usize % 25, 5 + seed as usize % 30);
            let qp = random_qp(n, m, 1000 + seed);
            let mut solver = ActiveSet::new(n, m, form);
            let status = solver.solve(&qp.data(), true, false);
            assert_eq!(status, QpStatus::Solved, "seed {seed}");
            let res = kkt_residual(&qp, &solver);
            assert!(res < 1e-8, "seed {seed}: KKT residual {res:e}");
            assert!(solver.dual_residual() < 1e-8);
        }
    }
}

#[test]
fn warm_start_agrees_with_cold_start_and_needs_fewer_iterations() {
    for form in forms() {
        let (n, m) = (30, 40);
        let base = random_qp(n, m, 77);
        let mut warm = ActiveSet::new(n, m, form);
        let mut cold = ActiveSet::new(n, m, form);
        let (mut warm_iters, mut cold_iters) = (0, 0);
        let mut rng = Rng::new(5);
        let mut qp = base.clone();
        for k in 0..60 {
            // A slowly drifting linear term and bounds, as in a closed loop.
            for i in 0..n {
                qp.g[i] = base.g[i] + 0.05 * k as f64 * rng.range(-1.0, 1.0);
            }
            let first = k == 0;
            assert_eq!(warm.solve(&qp.data(), first, true), QpStatus::Solved);
            assert_eq!(cold.solve(&qp.data(), first, false), QpStatus::Solved);
            for (a, b) in warm.x().iter().zip(cold.x()) {
                assert!((a - b).abs() <= 1e-8 * (1.0 + b.abs()), "sample {k}");
            }
            assert!(kkt_residual(&qp, &warm) < 1e-8);
            warm_iters += warm.iterations();
            cold_iters += cold.iterations();
        }
        assert!(
            2 * warm_iters < cold_iters,
            "warm {warm_iters} vs cold {cold_iters} iterations"
        );
    }
}

#[test]
fn hessian_change_refactorises_and_keeps_the_warm_start_correct() {
    for form in forms() {
        let (n, m) = (12, 15);
        let mut warm = ActiveSet::new(n, m, form);
        let mut cold = ActiveSet::new(n, m, form);
        for k in 0..20 {
            let qp = random_qp(n, m, 300 + k);
            assert_eq!(warm.solve(&qp.data(), true, true), QpStatus::Solved);
            assert_eq!(cold.solve(&qp.data(), true, false), QpStatus::Solved);
            for (a, b) in warm.x().iter().zip(cold.x()) {
                assert!((a - b).abs() <= 1e-8 * (1.0 + b.abs()), "sample {k}");
            }
            assert!(kkt_residual(&qp, &warm) < 1e-8);
        }
    }
}

#[test]
fn degenerate_duplicate_and_redundant_constraints() {
    for form in forms() {
        // min ½‖x − (2, 2)‖²  s.t. x1 + x2 ≤ 1 (three copies), x1 ≤ 0.5, x2 ≤ 0.5 (all through (½, ½)),
        // and the equality row x1 − x2 = 0.
        let n = 2;
        let rows = [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, -1.0]];
        let qp = Qp {
            n,
            m: rows.len(),
            h: vec![1.0, 0.0, 0.0, 1.0],
            g: vec![-2.0, -2.0],
            lb: vec![-INF; 2],
            ub: vec![0.5, 0.5],
            a: rows.iter().flatten().copied().collect(),
            lba: vec![-INF, -INF, -INF, 0.0],
            uba: vec![1.0, 1.0, 1.0, 0.0],
            row_len: vec![2; 4],
        };
        let mut solver = ActiveSet::new(n, qp.m, form);
        assert_eq!(solver.solve(&qp.data(), true, false), QpStatus::Solved);
        assert!((solver.x()[0] - 0.5).abs() < 1e-12 && (solver.x()[1] - 0.5).abs() < 1e-12);
        assert!(kkt_residual(&qp, &solver) < 1e-10);
        assert!(solver.working_set_size() <= 2);
    }
}

#[test]
fn inconsistent_constraints_are_reported_infeasible() {
    for form in forms() {
        // x1 + x2 ≥ 2 with x ≤ 0.5.
        let qp = Qp {
            n: 2,
            m: 1,
            h: vec![2.0, 0.5, 0.5, 1.0],
            g: vec![1.0, -1.0],
            lb: vec![-INF; 2],
            ub: vec![0.5, 0.5],
            a: vec![1.0, 1.0],
            lba: vec![2.0],
            uba: vec![INF],
            row_len: vec![2],
        };
        let mut solver = ActiveSet::new(2, 1, form);
        assert_eq!(solver.solve(&qp.data(), true, false), QpStatus::Infeasible);
        // A pair of contradictory rows: x1 ≥ 1 and x1 ≤ 0 as two rows.
        let qp2 = Qp {
            n: 2,
            m: 2,
            h: vec![1.0, 0.0, 0.0, 1.0],
            g: vec![0.0, 0.0],
            lb: vec![-INF; 2],
            ub: vec![INF; 2],
            a: vec![1.0, 0.0, 1.0, 0.0],
            lba: vec![1.0, -INF],
            uba: vec![INF, 0.0],
            row_len: vec![2; 2],
        };
        let mut solver = ActiveSet::new(2, 2, form);
        assert_eq!(solver.solve(&qp2.data(), true, false), QpStatus::Infeasible);
    }
}

#[test]
fn iteration_budget_gives_max_iterations() {
    for form in forms() {
        let qp = random_qp(30, 40, 4242);
        let mut full = ActiveSet::new(30, 40, form);
        assert_eq!(full.solve(&qp.data(), true, false), QpStatus::Solved);
        assert!(full.iterations() > 2, "needs a non-trivial instance");
        let settings = ActiveSetSettings {
            max_iterations: 1,
            ..form
        };
        let mut capped = ActiveSet::new(30, 40, settings);
        assert_eq!(
            capped.solve(&qp.data(), true, false),
            QpStatus::MaxIterations
        );
        assert_eq!(capped.iterations(), 1);
    }
}

#[test]
fn indefinite_hessian_is_a_numerical_error() {
    for form in forms() {
        let qp = Qp {
            n: 2,
            m: 0,
            h: vec![1.0, 2.0, 2.0, 1.0],
            g: vec![0.0, 0.0],
            lb: vec![-1.0; 2],
            ub: vec![1.0; 2],
            a: vec![],
            lba: vec![],
            uba: vec![],
            row_len: vec![],
        };
        let mut solver = ActiveSet::new(2, 0, form);
        assert_eq!(
            solver.solve(&qp.data(), true, false),
            QpStatus::NumericalError
        );
    }
}

/// `qp` with H replaced by `H + ε·(F'F)` for a random F (a new SPD Hessian near the old one,
/// as a new linearisation per sample under SL-MPC).
fn perturbed_hessian(qp: &Qp, eps: f64, rng: &mut Rng) -> Qp {
    let n = qp.n;
    let f: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut out = qp.clone();
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..n).map(|k| f[i * n + k] * f[j * n + k]).sum();
            out.h[j * n + i] += eps * s;
        }
    }
    out
}

/// Sample `k`: `qp` solved warm by `warm` and cold by `cold`, both `Solved`, to the same solution.
fn solve_warm_and_cold(warm: &mut ActiveSet, cold: &mut ActiveSet, qp: &Qp, k: usize) {
    assert_eq!(
        warm.solve(&qp.data(), true, true),
        QpStatus::Solved,
        "sample {k}"
    );
    assert_eq!(
        cold.solve(&qp.data(), true, false),
        QpStatus::Solved,
        "sample {k}"
    );
    assert_same_solution(warm, cold, qp, &format!("sample {k}"));
}

fn assert_same_solution(warm: &ActiveSet, cold: &ActiveSet, qp: &Qp, what: &str) {
    for (a, b) in warm.x().iter().zip(cold.x()) {
        assert!(
            (a - b).abs() <= 1e-8 * (1.0 + b.abs()),
            "{what}: {a} vs {b}"
        );
    }
    assert!(kkt_residual(qp, warm) < 1e-8, "{what}: KKT residual");
}

#[test]
fn a_new_hessian_with_the_same_optimal_working_set_is_solved_by_the_range_space_path() {
    for form in forms() {
        // SL-MPC-like: H changes a little every sample, g drifts; the working set mostly stays.
        let (n, m) = (20, 30);
        let base = random_qp(n, m, 4242);
        let mut warm = ActiveSet::new(n, m, form);
        let mut cold = ActiveSet::new(n, m, form);
        let mut rng = Rng::new(8);
        let (mut accepted, mut with_constraints) = (0, 0);
        for k in 0..40 {
            let mut qp = perturbed_hessian(&base, 1e-3, &mut rng);
            for i in 0..n {
                qp.g[i] = base.g[i] + 1e-3 * k as f64 * rng.range(-1.0, 1.0);
            }
            solve_warm_and_cold(&mut warm, &mut cold, &qp, k);
            assert!(warm.dual_residual() < 1e-9, "sample {k}: certificate");
            if warm.range_space_accepted() {
                accepted += 1;
                assert_eq!(warm.iterations(), 0);
            } else if k > 0 {
                // Rejected only when the previous working set really was not optimal any more.
                assert!(
                    warm.iterations() > 0,
                    "sample {k}: optimal working set rejected"
                );
            }
            with_constraints += usize::from(cold.working_set_size() > 0);
        }
        assert!(
            with_constraints >= 35,
            "only {with_constraints} samples with active constraints"
        );
        assert!(
            accepted >= 20,
            "the range-space path took only {accepted} of 40 samples"
        );
    }
}

#[test]
fn after_the_range_space_path_a_reused_factorisation_rebuilds_the_working_set_factors() {
    for form in forms() {
        // The range-space solve leaves J and R stale; the next solve on the same H (only g and the
        // bounds change, linear MPC) must rebuild them and still iterate correctly.
        let (n, m) = (16, 24);
        let base = random_qp(n, m, 99);
        let mut warm = ActiveSet::new(n, m, form);
        let mut cold = ActiveSet::new(n, m, form);
        let mut rng = Rng::new(2);
        let first = perturbed_hessian(&base, 1e-3, &mut rng);
        assert_eq!(warm.solve(&first.data(), true, true), QpStatus::Solved);
        let second = perturbed_hessian(&base, 1e-3, &mut rng);
        assert_eq!(warm.solve(&second.data(), true, true), QpStatus::Solved);
        assert!(
            warm.range_space_accepted(),
            "the working set stayed optimal"
        );
        let mut qp = second.clone();
        for k in 0..10 {
            // Large enough drifts of g to change the working set now and then.
            for i in 0..n {
                qp.g[i] = second.g[i] + 0.3 * k as f64 * rng.range(-1.0, 1.0);
            }
            assert_eq!(
                warm.solve(&qp.data(), false, true),
                QpStatus::Solved,
                "step {k}"
            );
            assert!(!warm.range_space_accepted());
            assert_eq!(
                cold.solve(&qp.data(), true, false),
                QpStatus::Solved,
                "step {k}"
            );
            assert_same_solution(&warm, &cold, &qp, &format!("step {k}"));
        }
    }
}

#[test]
fn a_working_set_that_is_no_longer_optimal_is_iterated_from_its_qr_factors() {
    for form in forms() {
        let (n, m) = (20, 30);
        let base = random_qp(n, m, 31);
        let mut warm = ActiveSet::new(n, m, form);
        let mut cold = ActiveSet::new(n, m, form);
        let mut rng = Rng::new(4);
        assert_eq!(warm.solve(&base.data(), true, true), QpStatus::Solved);
        assert!(warm.working_set_size() > 0);
        let mut fallbacks = 0;
        for k in 0..10 {
            // A new Hessian and a reversed, rescaled gradient: the old working set is wrong.
            let mut qp = perturbed_hessian(&base, 1e-2, &mut rng);
            let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
            for i in 0..n {
                qp.g[i] = sign * base.g[i] * rng.range(0.5, 1.5);
            }
            solve_warm_and_cold(&mut warm, &mut cold, &qp, k);
            fallbacks += usize::from(!warm.range_space_accepted());
        }
        assert!(
            fallbacks >= 5,
            "only {fallbacks} of 10 samples needed the fallback"
        );
    }
}
