//! The condensed active set on unstable models over long horizons, where open-loop condensing
//! puts ρ^{2T} into the Hessian: AFTI-16 at T = 50, random unstable systems (ρ = 1.3) at T = 50
//! and the exothermic CSTR linearised at its unstable steady states over T = 100. Each fails
//! in the open-loop basis (status NumericalError, or "Solved" with moves visibly off) and must
//! be solved in the pre-stabilised basis, agreeing with clarabel (an interior point on the
//! sparse form, which never forms A^k, plus its active-set polish) to 1e-6. The pre-stabilised
//! basis must also give the same QP as the open-loop one on well-conditioned problems.
//!
//! (Off-steady linearisations in the ignition region itself, e.g. Ca = 0.3, T = 380 K, are not
//! here: their drift outruns the ±5 K rate limit, the predicted runaway of 1e11 and more is
//! unavoidable, and clarabel and both bases report them infeasible.)

mod condensed_common;
mod reference;

use condensed_common::{FORMS, INF, Rng, afti16, diag, in_form, next_sample, random_problem};
use faer::Mat;
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use reference::{clarabel, rel_err};

fn open_loop_only(form: usize) -> Settings {
    Settings {
        stabilise_above: INF,
        ..in_form(form)
    }
}

fn always_stabilised(form: usize) -> Settings {
    Settings {
        stabilise_above: 0.0,
        ..in_form(form)
    }
}

/// The parameters of `examples/cstr_mpc.gpm`: V, k0, E/R, ΔH, ρCp, UA, F, Caf, Tf.
const CSTR: (f64, f64, f64, f64, f64, f64, f64, f64, f64) =
    (0.1, 7.2e10, 8750.0, -5.0e4, 239.0, 50.0, 0.1, 1.0, 350.0);

/// The steady state (Ca, Tc) of the CSTR at reactor temperature T (mass balance for Ca, then
/// the energy balance for the coolant temperature).
fn cstr_steady_state(t: f64) -> (f64, f64) {
    let (v, k0, eor, dh, rcp, ua, f, caf, tf) = CSTR;
    let k = k0 * (-eor / t).exp();
    let ca = f / v * caf / (f / v + k);
    let tc = t - (f / v * (tf - t) - dh / rcp * k * ca) / (ua / (rcp * v));
    (ca, tc)
}

/// The exothermic CSTR of `examples/cstr_mpc.gpm` (states Ca, T; input Tc; output T),
/// linearised analytically at (Ca, T, Tc) (e = Ts·f, zero at a steady state), Euler at
/// Ts = 0.05 min, tracking `t_sp` with the example's weights and bounds plus T ≤ `t_max`.
fn cstr_linearised(ca: f64, t: f64, tc: f64, t_sp: f64, t_max: f64, horizon: usize) -> MpcProblem {
    let (v, k0, eor, dh, rcp, ua, f, caf, tf) = CSTR;
    let ts = 0.05;
    let k = k0 * (-eor / t).exp();
    let dk = k * eor / (t * t);
    let a = [
        [-f / v - k, -dk * ca],
        [-dh / rcp * k, -f / v - dh / rcp * dk * ca - ua / (rcp * v)],
    ];
    let b = [0.0, ua / (rcp * v)];
    let fx = [
        f / v * (caf - ca) - k * ca,
        f / v * (tf - t) - dh / rcp * k * ca + ua / (rcp * v) * (tc - t),
    ];
    // Every field is set below; the base only supplies the ones this test does not use.
    let mut p = random_problem(2, 1, 1, horizon, 0);
    p.Ad = Mat::from_fn(2, 2, |i, j| f64::from(u8::from(i == j)) + ts * a[i][j]);
    p.Bd = Mat::from_fn(2, 1, |i, _| ts * b[i]);
    p.Cd = Mat::from_fn(1, 2, |_, j| if j == 1 { 1.0 } else { 0.0 });
    p.e = vec![ts * fx[0], ts * fx[1]];
    p.Wy = diag(&[1.0]);
    p.Wdu = diag(&[0.01]);
    p.x0 = vec![0.0; 2];
    p.u_prev = vec![0.0];
    p.dr = vec![t_sp - t];
    p.du_min = vec![-5.0];
    p.du_max = vec![5.0];
    p.u_min = vec![250.0 - tc];
    p.u_max = vec![350.0 - tc];
    p.y_min = vec![-INF];
    p.y_max = vec![t_max - t];
    p
}

/// A random system scaled to spectral radius `radius` (power iteration on the random matrix).
fn unstable_random(radius: f64, horizon: usize, seed: u64) -> MpcProblem {
    let mut p = random_problem(4, 2, 2, horizon, seed);
    let mut x = vec![1.0; 4];
    let mut rho = 1.0;
    let mut rng = Rng::new(seed);
    for v in &mut x {
        *v += rng.range(-0.1, 0.1);
    }
    for _ in 0..500 {
        let y: Vec<f64> = (0..4)
            .map(|i| (0..4).map(|j| p.Ad[(i, j)] * x[j]).sum())
            .collect();
        rho = y.iter().map(|v| v * v).sum::<f64>().sqrt()
            / x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let norm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        x = y.iter().map(|v| v / norm).collect();
    }
    let s = radius / rho;
    p.Ad = Mat::from_fn(4, 4, |i, j| p.Ad[(i, j)] * s);
    p
}

/// Solves `p` with the default settings; asserts Solved in the pre-stabilised basis, the
/// clarabel moves to 1e-6 (relative), a feasible prediction (inputs and outputs by simulation)
/// and a cost no worse than the reference's. The cost is compared one-sidedly: with growth
/// 1e6–1e7 over the horizon, clarabel's point (strictly interior by ~5e-8 on an active output
/// bound) costs up to 3e-4 more than the vertex, while the moves agree to 1e-8. Returns our
/// moves.
fn solved_like_clarabel(solver: &mut CondensedSolver, p: &MpcProblem, what: &str) -> Vec<f64> {
    let ours = solver.solve(p).clone();
    assert_eq!(ours.status, SolveStatus::Solved, "{what}");
    assert!(
        solver.stabilised(),
        "{what}: bound {:e}",
        solver.condition_bound()
    );
    let reference = clarabel(p);
    assert_eq!(
        reference.status,
        SolveStatus::Solved,
        "{what}: the reference"
    );
    let err = rel_err(&ours.du, &reference.du);
    assert!(err <= 1e-6, "{what}: relative move error {err:e}");
    assert_feasible(p, &ours.du, what);
    let (ja, jb) = (p.objective(&ours.du), p.objective(&reference.du));
    assert!(
        ja <= jb + 1e-9 * jb.abs().max(1.0),
        "{what}: cost {ja} above the reference's {jb}"
    );
    assert!(
        (ours.objective - ja).abs() <= 1e-8 * ja.abs().max(1.0),
        "{what}: reported cost {} vs {ja}",
        ours.objective
    );
    ours.du
}

/// Moves and cumulative inputs within their bounds (to `tol`).
fn assert_inputs_feasible(p: &MpcProblem, du: &[f64], tol: f64, what: &str) {
    let nu = p.nu();
    let mut u = p.u_prev.clone();
    for t in 0..p.horizon {
        for c in 0..nu {
            let d = du[t * nu + c];
            u[c] += d;
            assert!(
                d >= p.du_min[c] - tol && d <= p.du_max[c] + tol,
                "{what}: move {t} = {d:e} in [{}, {}]",
                p.du_min[c],
                p.du_max[c]
            );
            assert!(
                u[c] >= p.u_min[c] - tol && u[c] <= p.u_max[c] + tol,
                "{what}: input {t}"
            );
        }
    }
}

/// Inputs (cumulative and moves) and the simulated outputs within their bounds (to 1e-6).
fn assert_feasible(p: &MpcProblem, du: &[f64], what: &str) {
    assert_inputs_feasible(p, du, 1e-9, what);
    let ny = p.ny();
    let y = condensed_common::simulate_outputs(p, du);
    for (i, v) in y.iter().enumerate() {
        let r = i % ny;
        assert!(
            *v >= p.y_min[r] - 1e-6 && *v <= p.y_max[r] + 1e-6,
            "{what}: output {i} = {v} outside [{}, {}]",
            p.y_min[r],
            p.y_max[r]
        );
    }
}

/// Whether the open-loop basis fails on `p`: not the reference's status (Solved, or Relaxed
/// with soft bounds), or moves off clarabel's by > 1e-6.
fn open_loop_fails(p: &MpcProblem, form: usize) -> bool {
    let mut solver = CondensedSolver::new(p, open_loop_only(form)).unwrap();
    let sol = solver.solve(p).clone();
    let reference = clarabel(p);
    assert!(
        matches!(reference.status, SolveStatus::Solved | SolveStatus::Relaxed),
        "the reference solves it: {:?}",
        reference.status
    );
    sol.status != reference.status || rel_err(&sol.du, &reference.du) > 1e-6
}

#[test]
fn the_stabilised_basis_is_the_same_qp_on_well_conditioned_problems() {
    for form in FORMS {
        let mut compared = 0;
        for seed in 0..20u64 {
            let p = random_problem(
                2 + seed as usize % 4,
                1 + seed as usize % 3,
                1 + seed as usize % 2,
                6 + seed as usize % 9,
                900 + seed,
            );
            let mut open = CondensedSolver::new(&p, open_loop_only(form)).unwrap();
            let mut stab = CondensedSolver::new(&p, always_stabilised(form)).unwrap();
            let a = open.solve(&p).clone();
            let b = stab.solve(&p).clone();
            assert!(stab.stabilised() && !open.stabilised());
            assert_eq!(a.status, b.status, "seed {seed}");
            if a.status != SolveStatus::Solved {
                continue;
            }
            compared += 1;
            let err = rel_err(&b.du, &a.du);
            assert!(err <= 1e-8, "seed {seed}: moves differ by {err:e}");
            assert!(
                (a.objective - b.objective).abs() <= 1e-9 * a.objective.abs().max(1.0),
                "seed {seed}: cost {} vs {}",
                a.objective,
                b.objective
            );
            // The QP's own constant + quadratic form gives the same cost as the simulation.
            let sqp = stab.stabilised_qp();
            let mut v = vec![0.0; sqp.n];
            sqp.decision(&b.du, &mut v);
            let mut back = vec![0.0; sqp.n];
            sqp.moves(&v, &mut back);
            assert!(
                rel_err(&back, &b.du) <= 1e-12,
                "seed {seed}: moves ↔ decision"
            );
            let n = sqp.n;
            let quad: f64 = (0..n)
                .map(|i| v[i] * (0..n).map(|j| sqp.h[j * n + i] * v[j]).sum::<f64>())
                .sum();
            let j =
                0.5 * quad + sqp.g.iter().zip(&v).map(|(g, x)| g * x).sum::<f64>() + sqp.constant;
            assert!(
                (j - b.objective).abs() <= 1e-9 * j.abs().max(1.0),
                "seed {seed}: QP cost {j} vs {}",
                b.objective
            );
        }
        assert!(compared >= 15, "only {compared} solved");
    }
}

#[test]
fn afti16_at_t50_is_solved_in_the_stabilised_basis_along_a_closed_loop() {
    for form in FORMS {
        let mut p = afti16(50);
        assert!(
            open_loop_fails(&p, form),
            "the open-loop basis handles T = 50 now"
        );
        let mut solver = CondensedSolver::new(&p, in_form(form)).unwrap();
        for k in 0..20 {
            p.dr = if k < 10 {
                vec![0.0, 10.0]
            } else {
                vec![0.0, 0.0]
            };
            let du = solved_like_clarabel(&mut solver, &p, &format!("AFTI-16 sample {k}"));
            let du0 = du[..2].to_vec();
            next_sample(&mut p, &du0);
        }
        let sqp = solver.stabilised_qp();
        assert!(sqp.closed_loop_growth() < 1.0, "K stabilises Â");
    }
}

#[test]
fn a_random_unstable_system_at_t50_is_solved() {
    for form in FORMS {
        let (mut solved, mut failed_open) = (0, 0);
        for seed in 0..8u64 {
            let p = unstable_random(1.3, 50, 70 + seed);
            let mut solver = CondensedSolver::new(&p, in_form(form)).unwrap();
            if clarabel(&p).status == SolveStatus::Infeasible {
                // The bounds cannot hold a growth of 5e5: ours must not claim a solution either
                // (the stabilised basis finds it infeasible; the solver then falls back to the
                // open-loop basis, whose status it reports).
                let status = solver.solve(&p).status;
                assert!(
                    matches!(
                        status,
                        SolveStatus::Infeasible | SolveStatus::NumericalError
                    ),
                    "seed {seed}: {status:?}"
                );
                continue;
            }
            solved += 1;
            failed_open += usize::from(open_loop_fails(&p, form));
            solved_like_clarabel(&mut solver, &p, &format!("seed {seed}"));
        }
        assert!(solved >= 5, "clarabel solved only {solved} of 8");
        assert!(
            failed_open >= 2,
            "only {failed_open} of {solved} fail open-loop"
        );
    }
}

#[test]
fn the_cstr_linearised_at_its_unstable_steady_states_is_solved_over_t100() {
    for form in FORMS {
        // The middle (open-loop unstable) steady-state branch between ignition and extinction:
        // Euler growth ≈ 1.17 per sample, 1e6–1e7 over the 100 samples (5 min) of the horizon,
        // so cond(Hc) reaches 1e15 and more. Set point 390 K with T ≤ 386 K (active), and 370 K
        // with T ≤ 371 K (active from 356 K).
        for t in [356.0, 360.0] {
            let (ca, tc) = cstr_steady_state(t);
            for (sp, t_max) in [(390.0, 386.0), (370.0, 371.0)] {
                let p = cstr_linearised(ca, t, tc, sp, t_max, 100);
                let what = format!("CSTR at T = {t} K, set point {sp} K");
                assert!(
                    open_loop_fails(&p, form),
                    "{what}: the open-loop basis works"
                );
                let mut solver = CondensedSolver::new(&p, in_form(form)).unwrap();
                solved_like_clarabel(&mut solver, &p, &what);
                assert!(solver.stabilised_qp().closed_loop_growth() < 1.0);
            }
        }
    }
}

/// The SL-MPC QP of `examples/cstr_mpc.gpm` at t = 1.5 min (T = 434 K after ignition), as
/// `gmpc simulate --dump-qp 30` wrote it: Euler on the now very fast reaction mode gives an
/// eigenvalue of −5.5 per sample, and no input within the rate limit stops the predicted
/// oscillation (cost 2e26; clarabel reports it infeasible). The stabilised basis fails too;
/// the solver must then give the open-loop basis's answer, exactly as without stabilisation.
#[test]
fn a_qp_ill_posed_in_both_bases_gets_the_open_loop_answer() {
    for form in FORMS {
        let mut p = random_problem(2, 1, 1, 20, 0);
        p.Ad = Mat::from_fn(2, 2, |i, j| {
            [
                [-5.496779008399343, -0.0024281099729686327],
                [1348.6985373220382, 1.3533702872319315],
            ][i][j]
        });
        p.Bd = Mat::from_fn(2, 1, |i, _| [0.0, 0.10460251046025104][i]);
        p.Cd = Mat::from_fn(1, 2, |_, j| if j == 1 { 1.0 } else { 0.0 });
        p.e = vec![-0.0027820296767310107, -9.154623263484448];
        p.Wy = diag(&[1.0]);
        p.Wdu = diag(&[0.01]);
        p.x0 = vec![0.0; 2];
        p.u_prev = vec![0.0];
        p.dr = vec![-44.44543467904407];
        (p.du_min, p.du_max) = (vec![-5.0], vec![5.0]);
        (p.u_min, p.u_max) = (vec![-32.540528520203566], vec![67.45947147979643]);
        (p.y_min, p.y_max) = (vec![-INF], vec![INF]);
        let open = CondensedSolver::new(&p, open_loop_only(form))
            .unwrap()
            .solve(&p)
            .clone();
        let mut solver = CondensedSolver::new(&p, in_form(form)).unwrap();
        let ours = solver.solve(&p).clone();
        assert!(solver.condition_bound() > 1e20);
        assert_ne!(ours.status, SolveStatus::Solved);
        assert_eq!(ours.status, open.status);
        assert_eq!(ours.du, open.du);
        assert_feasible(&p, &ours.du, "projected moves");
    }
}

/// Solves `p` (soft-bounded or blocked) with the default settings; asserts Solved or Relaxed
/// in the pre-stabilised basis, the status clarabel reports, and clarabel's moves to 1e-6
/// (relative). None when clarabel finds `p` infeasible (a runaway the input bounds cannot
/// stop; ours must not claim a solution then), else whether the open-loop basis fails it and
/// the status.
fn extended_like_clarabel(p: &MpcProblem, what: &str, form: usize) -> Option<(bool, SolveStatus)> {
    let mut solver = CondensedSolver::new(p, in_form(form)).unwrap();
    let ours = solver.solve(p).clone();
    let reference = clarabel(p);
    if reference.status == SolveStatus::Infeasible {
        // clarabel gives up on some of these (costs of 1e17 and more), though holding the
        // inputs (ΔU = 0) is feasible when no output bound is hard. Ours may then either fail
        // or solve: a claimed solution must keep the input bounds and cost no more than that
        // feasible point (blocked seed 4: 1.4e17 against 5.6e18).
        if matches!(ours.status, SolveStatus::Solved | SolveStatus::Relaxed) {
            let hard_output_bound =
                p.soft.is_none() && p.y_min.iter().chain(&p.y_max).any(|b| b.is_finite());
            assert!(!hard_output_bound, "{what}: ΔU = 0 need not be feasible");
            assert!(solver.stabilised(), "{what}: not stabilised");
            // To the solver's accuracy tolerance: ΔU = K X̂ + v cancels v of 1e8 and more
            // (soft seed 4: a move 2.6e-9 above its bound).
            assert_inputs_feasible(p, &ours.du, 1e-6, what);
            let hold = p.objective(&vec![0.0; ours.du.len()]);
            assert!(
                ours.objective <= hold,
                "{what}: {:e} > {hold:e}",
                ours.objective
            );
        } else {
            assert!(
                matches!(
                    ours.status,
                    SolveStatus::Infeasible | SolveStatus::NumericalError
                ),
                "{what}: {:?}",
                ours.status
            );
        }
        return None;
    }
    assert!(
        matches!(reference.status, SolveStatus::Solved | SolveStatus::Relaxed),
        "{what}: the reference {:?}",
        reference.status
    );
    assert_eq!(ours.status, reference.status, "{what}");
    assert!(solver.stabilised(), "{what}: not stabilised");
    let err = rel_err(&ours.du, &reference.du);
    assert!(err <= 1e-6, "{what}: relative move error {err:e}");
    let free = p.free_moves() * p.nu();
    assert!(ours.du[free..].iter().all(|&d| d == 0.0), "{what}: blocked");
    Some((open_loop_fails(p, form), ours.status))
}

#[test]
fn soft_bounded_random_unstable_systems_at_t50_are_solved_in_the_stabilised_basis() {
    for form in FORMS {
        let (mut solved, mut failed_open, mut relaxed) = (0, 0, 0);
        for seed in 0..6u64 {
            let mut p = unstable_random(1.3, 50, 70 + seed);
            // Tight output bounds, softened: the reference is often Relaxed.
            p.y_min = vec![-0.5; 2];
            p.y_max = vec![0.5; 2];
            p.soft = Some(gmpc_mpc::problem::SoftOutputs::uniform(2, 0.1, 0.1));
            if let Some((failed, status)) =
                extended_like_clarabel(&p, &format!("soft seed {seed}"), form)
            {
                solved += 1;
                failed_open += usize::from(failed);
                relaxed += usize::from(status == SolveStatus::Relaxed);
            }
        }
        assert!(solved >= 4, "clarabel solved only {solved} of 6");
        assert!(
            failed_open >= 2,
            "only {failed_open} of {solved} fail open-loop"
        );
        assert!(relaxed >= 1, "no QP needed its slacks");
    }
}

#[test]
fn blocked_random_unstable_systems_at_t50_are_solved_in_the_stabilised_basis() {
    for form in FORMS {
        let (mut solved, mut failed_open) = (0, 0);
        for seed in 0..6u64 {
            let mut p = unstable_random(1.3, 50, 70 + seed);
            p.control_horizon = Some(10);
            p.y_min = vec![-INF; 2];
            p.y_max = vec![INF; 2];
            if let Some((failed, _)) =
                extended_like_clarabel(&p, &format!("blocked seed {seed}"), form)
            {
                solved += 1;
                failed_open += usize::from(failed);
            }
        }
        assert!(solved >= 4, "clarabel solved only {solved} of 6");
        assert!(
            failed_open >= 2,
            "only {failed_open} of {solved} fail open-loop"
        );
    }
}
