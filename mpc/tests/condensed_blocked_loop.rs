//! A move-blocked closed loop on a random stable model (plant = model): every sample's moves
//! are finite, satisfy the bounds and agree with clarabel. Regression: sample 23 of seed 7 came
//! back as all-NaN moves reported `Solved`.

use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::test_problems::random_system;
use gmpc_mpc::{MpcSolver, SolveStatus};

fn closed_loop(seed: u64) {
    closed_loop_with(seed, Settings::default());
}

fn closed_loop_with(seed: u64, settings: Settings) {
    let mut p = random_system(4, 2, 2, 8, 0.95, seed);
    p.control_horizon = Some(3);
    let mut solver = CondensedSolver::new(&p, settings).unwrap();
    let mut reference = ClarabelMpc::new(&p, ClarabelSettings::default());
    let (nx, nu) = (p.nx(), p.nu());
    for t in 0..60 {
        if t == 30 {
            p.dr.iter_mut().for_each(|r| *r = -*r);
        }
        let sol = solver.solve(&p);
        assert_eq!(sol.status, SolveStatus::Solved, "seed {seed} sample {t}");
        assert!(
            sol.du.iter().all(|v| v.is_finite()),
            "seed {seed} sample {t}: {:?}",
            &sol.du[..nu]
        );
        let r = reference.solve(&p);
        let err = sol
            .du
            .iter()
            .zip(&r.du)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            err < 1e-5,
            "seed {seed} sample {t}: moves {err:e} from clarabel"
        );
        let u: Vec<f64> = (0..nu).map(|j| p.u_prev[j] + sol.du[j]).collect();
        p.x0 = (0..nx)
            .map(|i| {
                let ax: f64 = p.x0.iter().enumerate().map(|(k, x)| p.Ad[(i, k)] * x).sum();
                let bu: f64 = u.iter().enumerate().map(|(k, v)| p.Bd[(i, k)] * v).sum();
                p.e[i] + ax + bu
            })
            .collect();
        p.u_prev = u;
    }
}

#[test]
fn blocked_random_loops_stay_finite_and_match_clarabel() {
    for seed in [5, 7, 11, 13] {
        closed_loop(seed);
    }
}

/// The same loop cold-started and with a refactorisation every warm solve (other paths through
/// the factor updates).
#[test]
fn blocked_random_loop_other_paths() {
    let cold = Settings {
        cold_start: true,
        ..Settings::default()
    };
    let mut every = Settings::default();
    every.active_set.refactor_period = 1;
    for s in [cold, every] {
        closed_loop_with(7, s);
    }
}
