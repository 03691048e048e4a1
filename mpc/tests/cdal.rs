//! CDAL and the clarabel reference against published values (`mpc.md` §2.3), against each other
//! and the condensed active set on random and structured problems, plus the KKT certificate,
//! determinism, warm start, bad input and infeasibility.

#![allow(clippy::needless_range_loop, non_snake_case)] // index loops mirror the formulas

mod reference;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::test_problems::*;
use gmpc_mpc::{MpcError, MpcProblem, MpcSolver, Solution, SolveStatus};
use reference::{active_set, clarabel, rel_err};

fn tight() -> Settings {
    Settings {
        eps_primal: 1e-9,
        eps_dual: 1e-9,
        max_iter: 100_000,
        ..Settings::default()
    }
}

fn cdal(p: &MpcProblem) -> Solution {
    Cdal::new(p, tight()).solve(p).clone()
}

#[test]
fn afti16_published_first_moves() {
    // mpc.md §2.3 check 1 (ZOH, Ts = 0.05), published to 6 decimals.
    let cases = [
        (afti16(10), [-19.130074, 25.0]),
        (afti16(20), [-19.959325, 25.0]),
        (afti16_unconstrained(10), [-41.814373, 39.379900]),
        (afti16_unconstrained(20), [-42.200755, 39.781058]),
    ];
    for (p, want) in cases {
        for (name, sol) in [("cdal", cdal(&p)), ("clarabel", clarabel(&p))] {
            assert_eq!(sol.status, SolveStatus::Solved, "{name} T={}", p.horizon);
            for j in 0..2 {
                assert!(
                    (sol.du[j] - want[j]).abs() <= 2e-6,
                    "{name} T={}: du0 = {:?}, published {want:?}",
                    p.horizon,
                    &sol.du[..2]
                );
            }
        }
    }
}

fn assert_agree(p: &MpcProblem, what: &str) {
    p.validate().unwrap();
    let (c, r, a) = (cdal(p), clarabel(p), active_set(p));
    assert_eq!(r.status, SolveStatus::Solved, "{what}: clarabel");
    assert_eq!(c.status, SolveStatus::Solved, "{what}: cdal");
    assert_eq!(a.status, SolveStatus::Solved, "{what}: active set");
    let e = rel_err(&c.du, &r.du);
    assert!(e <= 1e-6, "{what}: cdal vs clarabel {e:.2e}");
    let e = rel_err(&a.du, &r.du);
    assert!(e <= 1e-6, "{what}: active set vs clarabel {e:.2e}");
    assert!((c.objective - r.objective).abs() <= 1e-6 * (1.0 + r.objective.abs()));
}

/// How many bounds the reference solution holds active (to make sure the cases test bounds).
fn active_bounds(p: &MpcProblem, du: &[f64]) -> usize {
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let mut x = p.x0.clone();
    let mut u = p.u_prev.clone();
    let mut count = 0;
    let near = |v: f64, b: f64| (v - b).abs() <= 1e-7 * (1.0 + b.abs());
    for t in 0..p.horizon {
        for j in 0..nu {
            let d = du[t * nu + j];
            u[j] += d;
            count += usize::from(near(d, p.du_min[j]) || near(d, p.du_max[j]));
            count += usize::from(near(u[j], p.u_min[j]) || near(u[j], p.u_max[j]));
        }
        let xn: Vec<f64> = (0..nx)
            .map(|i| {
                p.e[i]
                    + (0..nx).map(|k| p.Ad[(i, k)] * x[k]).sum::<f64>()
                    + (0..nu).map(|k| p.Bd[(i, k)] * u[k]).sum::<f64>()
            })
            .collect();
        x = xn;
        for k in 0..ny {
            let y: f64 = (0..nx).map(|i| p.Cd[(k, i)] * x[i]).sum();
            count += usize::from(near(y, p.y_min[k]) || near(y, p.y_max[k]));
        }
    }
    count
}

#[test]
fn three_solvers_agree_on_structured_problems() {
    for (p, what) in [
        (afti16(10), "afti16 T=10"),
        (double_integrator(20), "double integrator"),
        (mass_spring_chain(2, 10, 3), "mass-spring nx=4"),
        (mass_spring_chain(8, 10, 4), "mass-spring nx=16"),
        (mass_spring_chain(32, 5, 5), "mass-spring nx=64"),
    ] {
        let r = clarabel(&p);
        assert!(active_bounds(&p, &r.du) > 0, "{what}: no bound active");
        assert_agree(&p, what);
    }
}

#[test]
fn three_solvers_agree_on_random_stable_and_unstable_systems() {
    for seed in 0..6 {
        let radius = if seed % 2 == 0 { 0.9 } else { 1.15 };
        let p = random_system(3 + seed as usize, 1 + seed as usize % 3, 2, 8, radius, seed);
        let r = clarabel(&p);
        assert!(active_bounds(&p, &r.du) > 0, "seed {seed}: no bound active");
        assert_agree(&p, &format!("random seed {seed}, radius {radius}"));
    }
    // Output matrix that does not select states (the y-extended stage form) with output bounds.
    let mut p = random_system(5, 2, 2, 10, 1.05, 42);
    p.y_min = vec![-0.8; 2];
    p.y_max = vec![0.8; 2];
    assert_agree(&p, "random with two-sided output bounds");
}

/// §2.3 check 2 on AFTI-16 (selected outputs, so s = [x; u] and λ has 6 entries per stage):
/// with the returned moves, the simulated states and CDAL's multipliers, the projected
/// gradient of the Lagrangian is small in every coordinate, computed here independently.
#[test]
fn afti16_kkt_certificate_holds_independently() {
    let p = afti16(10);
    let set = tight();
    let mut solver = Cdal::new(&p, set);
    let sol = solver.solve(&p).clone();
    assert_eq!(sol.status, SolveStatus::Solved);
    let lam = solver.multipliers().to_vec();
    let (nx, nu, n) = (4, 2, p.horizon);
    let ns = nx + nu;
    assert_eq!(lam.len(), n * ns);
    // States s_k = [x_k; u_{k−1}], k = 0..N.
    let mut s = vec![vec![0.0; ns]; n + 1];
    s[0][..nx].copy_from_slice(&p.x0);
    s[0][nx..].copy_from_slice(&p.u_prev);
    for k in 0..n {
        let mut u = s[k][nx..].to_vec();
        for j in 0..nu {
            u[j] += sol.du[k * nu + j];
        }
        for i in 0..nx {
            s[k + 1][i] = (0..nx).map(|c| p.Ad[(i, c)] * s[k][c]).sum::<f64>()
                + (0..nu).map(|c| p.Bd[(i, c)] * u[c]).sum::<f64>();
        }
        s[k + 1][nx..].copy_from_slice(&u);
    }
    // Â = [[Ad, Bd], [0, I]], B̂ = [Bd; I].
    let ahat = |i: usize, j: usize| -> f64 {
        if i < nx {
            if j < nx {
                p.Ad[(i, j)]
            } else {
                p.Bd[(i, j - nx)]
            }
        } else {
            f64::from(u8::from(i == j))
        }
    };
    let bhat = |i: usize, j: usize| -> f64 {
        if i < nx {
            p.Bd[(i, j)]
        } else {
            f64::from(u8::from(i - nx == j))
        }
    };
    let lo = [-f64::INFINITY, -0.5, -f64::INFINITY, -100.0, -25.0, -25.0];
    let hi = [f64::INFINITY, 0.5, f64::INFINITY, 100.0, 25.0, 25.0];
    let projected = |g: f64, x: f64, l: f64, h: f64| -> f64 {
        let tol = 1e-7 * (1.0 + x.abs());
        if x <= l + tol {
            (-g).max(0.0)
        } else if x >= h - tol {
            g.max(0.0)
        } else {
            g.abs()
        }
    };
    let sel = [1usize, 3];
    let mut worst = 0.0f64;
    for k in 1..=n {
        for j in 0..ns {
            // ∇J: Wy (y − r) on the selected states.
            let mut g = 0.0;
            if let Some(o) = sel.iter().position(|&c| c == j) {
                g += p.Wy[(o, o)] * (s[k][j] - p.dr[o]);
            }
            g += lam[(k - 1) * ns + j];
            if k < n {
                g -= (0..ns).map(|i| ahat(i, j) * lam[k * ns + i]).sum::<f64>();
            }
            worst = worst.max(projected(g, s[k][j], lo[j], hi[j]));
        }
        for j in 0..nu {
            let g = p.Wdu[(j, j)] * sol.du[(k - 1) * nu + j]
                - (0..ns)
                    .map(|i| bhat(i, j) * lam[(k - 1) * ns + i])
                    .sum::<f64>();
            worst = worst.max(g.abs());
        }
    }
    // The bound follows from eps_dual = 1e-9 up to the amplification of the small dynamics
    // residual (≤ 1e-9) by Q and Â over the horizon.
    assert!(worst <= 1e-5, "projected Lagrangian gradient {worst:.2e}");
}

#[test]
fn preconditioner_does_not_change_the_solution() {
    // §2.3 check 3 (on a problem where the unpreconditioned method converges in budget).
    let p = mass_spring_chain(3, 8, 9);
    let with = cdal(&p);
    let mut solver = Cdal::new(
        &p,
        Settings {
            precondition: false,
            ..tight()
        },
    );
    let without = solver.solve(&p).clone();
    assert_eq!(without.status, SolveStatus::Solved);
    assert!(rel_err(&with.du, &without.du) <= 1e-6);
}

#[test]
fn fixed_budget_is_deterministic_and_inside_the_input_bounds() {
    // §2.3 check 6.
    let p = afti16(10);
    let budget = Settings {
        max_iter: 40,
        ..Settings::default()
    };
    let a = Cdal::new(&p, budget).solve(&p).clone();
    let b = Cdal::new(&p, budget).solve(&p).clone();
    assert_eq!(a.status, SolveStatus::MaxIterations);
    assert_eq!(a.info.iterations, 40);
    let bits = |s: &Solution| s.du.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    let mut u = p.u_prev.clone();
    for t in 0..p.horizon {
        for j in 0..2 {
            u[j] += a.du[t * 2 + j];
            assert!(u[j] >= p.u_min[j] - 1e-12 && u[j] <= p.u_max[j] + 1e-12);
        }
    }
}

/// §2.3 check 4: AFTI-16 closed loop, r = (0, 10) for 50 steps, then (0, 0); first moves
/// against clarabel at every step; warm start must cut the total iteration count.
#[test]
fn afti16_closed_loop_matches_clarabel_and_warm_start_helps() {
    let settings = Settings {
        eps_primal: 1e-8,
        eps_dual: 1e-8,
        ..Settings::default()
    };
    let mut total = [0usize; 2];
    let mut final_y = [0.0; 2];
    for (run, warm) in [true, false].into_iter().enumerate() {
        let mut p = afti16(10);
        let mut solver = Cdal::new(
            &p,
            Settings {
                warm_start: warm,
                ..settings
            },
        );
        let mut reference = ClarabelMpc::new(&p, ClarabelSettings::default());
        let mut worst = 0.0f64;
        for k in 0..100 {
            if k == 50 {
                p.dr = vec![0.0, 0.0];
            }
            let sol = solver.solve(&p).clone();
            assert_eq!(sol.status, SolveStatus::Solved, "step {k}");
            total[run] += sol.info.iterations;
            if warm {
                let r = reference.solve(&p);
                worst = worst.max(rel_err(&sol.du[..2], &r.du[..2]));
            }
            p = next_sample(&p, &sol.du[..2]);
        }
        if warm {
            assert!(worst <= 1e-6, "max relative first-move error {worst:.2e}");
            for (i, y) in final_y.iter_mut().enumerate() {
                *y = (0..4).map(|c| p.Cd[(i, c)] * p.x0[c]).sum();
            }
        }
    }
    assert!(
        final_y[0].abs() < 0.01 && final_y[1].abs() < 0.01,
        "final y {final_y:?}"
    );
    // Measured: about 0.75 of the cold count at these tolerances (BENCHMARKS.md).
    assert!(
        10 * total[0] < 9 * total[1],
        "warm {} vs cold {} iterations",
        total[0],
        total[1]
    );
}

#[test]
fn bad_input_names_the_field() {
    let good = afti16(5);
    let check = |p: MpcProblem, field: &str| {
        let err = p.validate().unwrap_err();
        assert!(err.to_string().contains(field), "{err} should name {field}");
    };
    let mut p = good.clone();
    p.x0 = vec![0.0; 3];
    check(p, "`x0`");
    let mut p = good.clone();
    p.Wy[(0, 1)] = 1.0;
    check(p, "`Wy`");
    let mut p = good.clone();
    p.u_min[1] = 30.0;
    check(p, "`u_min[1]`");
    let mut p = good.clone();
    p.Ad[(2, 3)] = f64::NAN;
    check(p, "`Ad`");
    let mut p = good.clone();
    p.dr[0] = f64::NAN;
    check(p, "`dr`");
    let mut p = good;
    p.horizon = 0;
    assert_eq!(p.validate(), Err(MpcError::Horizon));
}

#[test]
fn infeasible_output_bounds_give_the_infeasible_status() {
    // No move allowed (Δu ∈ [0, 0]) and the free response leaves the output band at once.
    let mut p = double_integrator(10);
    p.x0 = vec![0.5, 1.0];
    p.du_min = vec![0.0];
    p.du_max = vec![0.0];
    p.y_max = vec![0.6];
    p.validate().unwrap();
    let c = Cdal::new(&p, Settings::default()).solve(&p).clone();
    assert_eq!(c.status, SolveStatus::Infeasible);
    assert_eq!(clarabel(&p).status, SolveStatus::Infeasible);
    // Infeasible through the interplay of rate and output bounds on AFTI-16.
    let mut p = afti16(10);
    p.x0 = vec![0.0, 3.0, 0.0, 0.0];
    p.du_min = vec![-0.1; 2];
    p.du_max = vec![0.1; 2];
    let c = Cdal::new(&p, Settings::default()).solve(&p).clone();
    assert_eq!(c.status, SolveStatus::Infeasible);
    assert_eq!(clarabel(&p).status, SolveStatus::Infeasible);
}

/// The generic stage-form entry point on AFTI-16 written out by hand (s = [x; u₋₁],
/// v = Δu) gives the MPC solution.
#[test]
fn stage_problem_entry_point_matches_the_mpc_path() {
    use faer::Mat;
    use gmpc_mpc::cdal::StageProblem;
    let p = afti16(10);
    let (nx, nu) = (4, 2);
    let ns = nx + nu;
    let A = Mat::from_fn(ns, ns, |i, j| match (i < nx, j < nx) {
        (true, true) => p.Ad[(i, j)],
        (true, false) => p.Bd[(i, j - nx)],
        _ => f64::from(u8::from(i == j)),
    });
    let B = Mat::from_fn(ns, nu, |i, j| {
        if i < nx {
            p.Bd[(i, j)]
        } else {
            f64::from(u8::from(i - nx == j))
        }
    });
    // Outputs x2, x4 with Wy = 10·I, reference (0, 10).
    let Q = Mat::from_fn(ns, ns, |i, j| {
        if i == j && (i == 1 || i == 3) {
            10.0
        } else {
            0.0
        }
    });
    let q = vec![0.0, 0.0, 0.0, -100.0, 0.0, 0.0];
    let inf = f64::INFINITY;
    let sp = StageProblem {
        A,
        B,
        e: vec![0.0; ns],
        Q,
        q,
        R: Mat::from_fn(nu, nu, |i, j| if i == j { 0.1 } else { 0.0 }),
        s0: vec![0.0; ns],
        horizon: 10,
        s_min: vec![-inf, -0.5, -inf, -100.0, -25.0, -25.0],
        s_max: vec![inf, 0.5, inf, 100.0, 25.0, 25.0],
        v_min: vec![-inf; 2],
        v_max: vec![inf; 2],
    };
    let mut solver = Cdal::new_stage(&sp, tight());
    let sol = solver.solve_stage(&sp).clone();
    assert_eq!(sol.status, SolveStatus::Solved);
    let r = clarabel(&p);
    assert!(rel_err(&sol.du, &r.du) <= 1e-6);
    // Same cost up to the constant ½·Σ‖δr‖²_Wy = ½·10·100·10.
    assert!((sol.objective + 5000.0 - r.objective).abs() <= 1e-6 * r.objective);
}

/// The automatic penalty on a scalar stage problem, against the formula written out by hand:
/// E² = a² + w (β = 1), Q̃ = w/E², ã = a, b̃² = E²b²; ratios Q̃/(1 + ã²) and r/b̃²; ρ = 5·√(product).
/// The solve at that ρ matches the closed-form unconstrained N = 1 solution.
#[test]
fn automatic_penalty_is_the_geometric_mean_of_the_curvature_ratios() {
    use faer::Mat;
    use gmpc_mpc::cdal::{AUTO_RHO, StageProblem};
    let (a, b, w, r, s0, q) = (0.9f64, 0.5f64, 2.0f64, 0.1f64, 1.0f64, -0.4f64);
    let inf = f64::INFINITY;
    let sp = StageProblem {
        A: Mat::from_fn(1, 1, |_, _| a),
        B: Mat::from_fn(1, 1, |_, _| b),
        e: vec![0.0],
        Q: Mat::from_fn(1, 1, |_, _| w),
        q: vec![q],
        R: Mat::from_fn(1, 1, |_, _| r),
        s0: vec![s0],
        horizon: 1,
        s_min: vec![-inf],
        s_max: vec![inf],
        v_min: vec![-inf],
        v_max: vec![inf],
    };
    let mut solver = Cdal::new_stage(&sp, tight());
    let sol = solver.solve_stage(&sp).clone();
    let e2 = a * a + w;
    let expected = AUTO_RHO * ((w / e2) / (1.0 + a * a) * (r / (e2 * b * b))).sqrt();
    assert!(
        (solver.penalty() - expected).abs() <= 1e-14 * expected,
        "{} vs {expected}",
        solver.penalty()
    );
    // min_v ½w(a s0 + b v)² + q(a s0 + b v) + ½r v²  ⇒  v = −b(w a s0 + q)/(w b² + r).
    let v = -b * (w * a * s0 + q) / (w * b * b + r);
    assert_eq!(sol.status, SolveStatus::Solved);
    assert!((sol.du[0] - v).abs() <= 1e-8, "{} vs {v}", sol.du[0]);
    // A fixed ρ is used as given.
    let fixed = Settings {
        auto_rho: 0.0,
        rho: 0.37,
        ..tight()
    };
    let mut solver = Cdal::new_stage(&sp, fixed);
    solver.solve_stage(&sp);
    assert_eq!(solver.penalty(), 0.37);
}

#[test]
fn penalty_adaptation_keeps_the_solution() {
    for p in [afti16(10), random_system(6, 2, 3, 10, 1.1, 11)] {
        let mut solver = Cdal::new(
            &p,
            Settings {
                rho_adapt_interval: 200,
                ..tight()
            },
        );
        let sol = solver.solve(&p).clone();
        assert_eq!(sol.status, SolveStatus::Solved);
        let r = clarabel(&p);
        assert!(
            rel_err(&sol.du, &r.du) <= 1e-6,
            "{:.2e}",
            rel_err(&sol.du, &r.du)
        );
    }
}

/// §2.3 check 5: successive linearisation of the nonlinear CSTR (`mpc.md` §5.2, normalised
/// Seborg parameters): a new model (A, B and the affine term e) at every sample, ZOH
/// discretised; CDAL's sparse construction-free path and the condensed active set give the same
/// first move at every sample while the reference ramps C_A from 8.57 towards 2 through the
/// open-loop-unstable region. The plant is the nonlinear model (RK4, 20 substeps).
#[test]
fn cstr_successive_linearisation_sparse_and_condensed_paths_agree() {
    use gmpc_mpc::discretize::{Discretization, discretize};
    let (k0, er, dh, ua) = (34_930_800.0f64, 5963.6f64, -11.92f64, 0.3f64);
    let (caf, tf) = (10.0, 300.0);
    let rhs = |x: [f64; 2], tc: f64| -> [f64; 2] {
        let r = k0 * (-er / x[1]).exp() * x[0];
        [(caf - x[0]) - r, (tf - x[1]) - dh * r - ua * (x[1] - tc)]
    };
    let ts = 0.5;
    let mut x = [8.56909, 311.2742];
    let mut tc = 292.0;
    let mut worst = 0.0f64;
    let mut unconverged = Vec::new();
    let mut penalties = Vec::new();
    let mut defaults: Option<Cdal> = None;
    let mut worst_default = 0.0f64;
    for k in 0..30 {
        let kr = k0 * (-er / x[1]).exp();
        let a = [
            [-1.0 - kr, -kr * x[0] * er / (x[1] * x[1])],
            [-dh * kr, -1.0 - dh * kr * x[0] * er / (x[1] * x[1]) - ua],
        ];
        let f = rhs(x, tc);
        let d = discretize(
            faer::Mat::from_fn(2, 2, |i, j| a[i][j]).as_ref(),
            faer::Mat::from_fn(2, 1, |i, _| if i == 1 { ua } else { 0.0 }).as_ref(),
            faer::Mat::<f64>::identity(2, 2).as_ref(),
            None,
            &f,
            ts,
            Discretization::ZeroOrderHold,
        )
        .unwrap();
        let reference = (8.57 - 0.3 * k as f64).max(2.0);
        let p = MpcProblem {
            Ad: d.Ad,
            Bd: d.Bd,
            Cd: d.Cd,
            e: d.e,
            horizon: 12,
            Wy: gmpc_mpc::test_problems::diag(&[1.0, 0.0]),
            Wdu: gmpc_mpc::test_problems::diag(&[0.01]),
            x0: vec![0.0; 2],
            u_prev: vec![0.0],
            dr: vec![reference - x[0], 0.0],
            du_min: vec![-5.0],
            du_max: vec![5.0],
            u_min: vec![273.0 - tc],
            u_max: vec![322.0 - tc],
            y_min: vec![-x[0], 300.0 - x[1]],
            y_max: vec![10.0 - x[0], 390.0 - x[1]],
            soft: None,
            control_horizon: None,
        };
        p.validate().unwrap();
        let a_sol = active_set(&p);
        let defaults = defaults.get_or_insert_with(|| Cdal::new(&p, Settings::default()));
        // The automatic penalty (the default): a fixed ρ = 1 or 10 stalls on samples 19–23
        // (dynamics residual ~2e-4 after 1e5 iterations, first moves up to 4 K off, reported
        // as MaxIterations); the automatic one follows the model (ρ ≈ 0.02 there, where the
        // scaled C_A weight is 0.011) and converges on every sample.
        let mut cdal = Cdal::new(&p, tight());
        let c_sol = cdal.solve(&p).clone();
        penalties.push(cdal.penalty());
        // The plain defaults (ε = 1e-6, 20 000 iterations, warm-started along the loop):
        // solved at every sample, first move within 1e-4 of the active set.
        let d_sol = defaults.solve(&p).clone();
        assert_eq!(
            d_sol.status,
            SolveStatus::Solved,
            "sample {k}: {:?}",
            d_sol.info
        );
        worst_default = worst_default.max(rel_err(&d_sol.du[..1], &a_sol.du[..1]));
        assert_eq!(a_sol.status, SolveStatus::Solved, "sample {k}");
        let e = rel_err(&c_sol.du[..1], &a_sol.du[..1]);
        if c_sol.status == SolveStatus::Solved {
            worst = worst.max(e);
        } else {
            // Non-convergence must be reported, never a wrong "solved".
            assert_eq!(c_sol.status, SolveStatus::MaxIterations, "sample {k}");
            unconverged.push((k, e));
        }
        tc += a_sol.du[0];
        let h = ts / 20.0;
        for _ in 0..20 {
            let k1 = rhs(x, tc);
            let k2 = rhs([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]], tc);
            let k3 = rhs([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]], tc);
            let k4 = rhs([x[0] + h * k3[0], x[1] + h * k3[1]], tc);
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    assert!(
        worst <= 1e-6,
        "max relative first-move difference {worst:.2e}"
    );
    assert!(unconverged.is_empty(), "{unconverged:?}");
    assert!(
        worst_default <= 1e-4,
        "defaults: first-move difference {worst_default:.2e}"
    );
    // The penalty followed the model: at the start ρ ≥ 1/4, in the unstable region ≤ 1/20
    // (where any fixed ρ ≥ 0.3 stalls).
    eprintln!("automatic penalties {penalties:.3?}");
    let lo = penalties.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(penalties[0] >= 0.25 && lo <= 0.05, "{penalties:?}");
    // The loop tracks the ramp: C_A well below its start after 30 samples.
    assert!(x[0] < 6.0, "C_A = {}", x[0]);
}

/// Sample 50 of `examples/cstr_mpc.gpm`'s SL-MPC run (`gmpc simulate … --dump-qp 50`, the
/// active-set loop at T = 390 K): an oscillatory linearisation (Ad_21 = 135) on which the cyclic
/// sweep with one multiplier step per sweep does not converge — the iteration settles into a
/// bounded cycle (dynamics residual ≈ 0.4), as the direct multi-block extension of ADMM can.
const CSTR_SAMPLE_50: &str = r#"{"Ad":[[0.30409189453731456,-0.0026786433006294854],[135.12721871604296,1.4057831172865032]],"Bd":[[0.0],[0.10460251046025104]],"Cd":[[0.0,1.0]],"Wdu":[[0.01]],"Wy":[[1.0]],"control_horizon":null,"dr":[0.09384975063693446],"du_max":[5.0],"du_min":[-5.0],"e":[-0.00014275175001529668,0.008358722517302259],"horizon":20,"soft":null,"u_max":[34.018934353113764],"u_min":[-65.98106564688624],"u_prev":[0.0],"x0":[0.0,0.0],"y_max":[null],"y_min":[null]}"#;

#[test]
fn stall_guard_turns_a_cycling_cstr_qp_into_a_converging_one() {
    let p = gmpc_mpc::file::parse_problem(CSTR_SAMPLE_50).unwrap();
    p.validate().unwrap();
    let r = clarabel(&p);
    assert_eq!(r.status, SolveStatus::Solved);
    // Cyclic sweeps only (the guard off): the iteration limit, never a wrong "solved".
    let cyclic = Settings {
        stall_window: 0,
        ..Settings::default()
    };
    let c = Cdal::new(&p, cyclic).solve(&p).clone();
    assert_eq!(c.status, SolveStatus::MaxIterations, "{:?}", c.info);
    assert!(c.info.primal_residual > 1e-2, "{:?}", c.info);
    // The defaults: the guard switches to symmetric sweeps (two sweeps per outer iteration
    // from then on) and the solve converges, to clarabel's moves within the tolerance.
    let d = Cdal::new(&p, Settings::default()).solve(&p).clone();
    assert_eq!(d.status, SolveStatus::Solved, "{:?}", d.info);
    assert!(d.info.inner_iterations > d.info.iterations, "{:?}", d.info);
    let e = rel_err(&d.du, &r.du);
    assert!(e <= 1e-4, "defaults vs clarabel {e:.2e}");
    assert_tight_solutions_agree(&p, &r);
}

/// At tight tolerances CDAL and the active set give clarabel's moves `r` to 1e-6.
fn assert_tight_solutions_agree(p: &MpcProblem, r: &Solution) {
    let t = cdal(p);
    assert_eq!(t.status, SolveStatus::Solved, "{:?}", t.info);
    let e = rel_err(&t.du, &r.du);
    assert!(e <= 1e-6, "tight vs clarabel {e:.2e}");
    let e = rel_err(&active_set(p).du, &r.du);
    assert!(e <= 1e-6, "active set vs clarabel {e:.2e}");
}

/// Sample 42 of `examples/cstr_mpc.gpm` PROCESS CSTR_LMPC (`gmpc simulate … --dump-qp 42`,
/// the active-set loop): the fixed model linearised at 350 K (unstable, eigenvalues 1.14 and
/// 0.98 per sample) just after the 40 K set-point step; the optimal moves sit on their bounds.
/// The automatic ρ (0.197, one value for the fixed model) is ≈ 100× too small for it: after the
/// switch to symmetric sweeps the dynamics residual still falls by less than half per
/// 1 000 iterations.
const CSTR_LMPC_SAMPLE_42: &str = r#"{"Ad":[[0.8999836545204201,-0.0017859496984870772],[10.463670602422571,1.2190271335747023]],"Bd":[[0.0],[0.10460251046025104]],"Cd":[[0.0,1.0]],"Wdu":[[0.01]],"Wy":[[1.0]],"control_horizon":null,"dr":[39.994471309787116],"du_max":[5.0],"du_min":[-5.0],"e":[-1.3877787807814457e-16,2.4735211554493866e-14],"horizon":20,"soft":null,"u_max":[50.0],"u_min":[-50.0],"u_prev":[1.981836191869661],"x0":[-0.27956271538446886,2.127293831112013],"y_max":[null],"y_min":[null]}"#;

#[test]
fn stall_guard_raises_the_penalty_on_a_cstr_linear_mpc_qp() {
    let p = gmpc_mpc::file::parse_problem(CSTR_LMPC_SAMPLE_42).unwrap();
    p.validate().unwrap();
    let r = clarabel(&p);
    assert_eq!(r.status, SolveStatus::Solved);
    // The guard's first stage only (symmetric sweeps, ρ fixed): the iteration limit.
    let fixed_rho = Settings {
        stall_penalty: 1.0,
        ..Settings::default()
    };
    let c = Cdal::new(&p, fixed_rho).solve(&p).clone();
    assert_eq!(c.status, SolveStatus::MaxIterations, "{:?}", c.info);
    assert!(c.info.primal_residual > 1e-3, "{:?}", c.info);
    // The defaults: ρ × 100 at the second stalled window, and the solve converges to
    // clarabel's moves within the tolerance.
    let mut solver = Cdal::new(&p, Settings::default());
    let d = solver.solve(&p).clone();
    assert_eq!(d.status, SolveStatus::Solved, "{:?}", d.info);
    assert!(
        d.info.iterations > 2 * gmpc_mpc::cdal::STALL_WINDOW,
        "{:?}",
        d.info
    );
    let e = rel_err(&d.du, &r.du);
    assert!(e <= 1e-4, "defaults vs clarabel {e:.2e}");
    assert!((d.objective - r.objective).abs() <= 1e-6 * (1.0 + r.objective.abs()));
    assert_tight_solutions_agree(&p, &r);
}
