//! Development probe: one problem file (`gmpc simulate --dump-qp K`), solved cold by CDAL with
//! growing outer-iteration budgets (100 … 200 000, stopping at the first `Solved`), each line
//! the status, residuals, objective and the largest move error against clarabel:
//! `cdal_trace FILE`. Environment: `RHO` (a fixed penalty; unset or 0 = the automatic one),
//! `MAXIT` (the largest budget tried), `STALL` (stall window, 0 = off), `BETA` (cost weight of
//! the preconditioner), `PRECOND=0` (no preconditioner). Each budget is a fresh solve, so the
//! lines are the iterate after that many iterations (the solver is deterministic).
use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name).map_or(default, |v| v.parse().expect(name))
}

fn main() {
    let Some(file) = std::env::args().nth(1) else {
        eprintln!("usage: cdal_trace FILE");
        std::process::exit(2);
    };
    let text = std::fs::read_to_string(&file).expect("problem file");
    let p = gmpc_mpc::file::parse_problem(&text).expect("problem");
    let c = ClarabelMpc::new(&p, ClarabelSettings::default())
        .solve(&p)
        .clone();
    println!("clarabel {:?} J {:.9e}", c.status, c.objective);
    let d = Settings::default();
    let rho = env("RHO", 0.0);
    for &budget in &[
        100usize, 300, 1000, 3000, 10_000, 20_000, 50_000, 100_000, 200_000,
    ] {
        if budget as f64 > env("MAXIT", 2e5) {
            break;
        }
        let set = Settings {
            max_iter: budget,
            warm_start: false,
            auto_rho: if rho > 0.0 { 0.0 } else { d.auto_rho },
            rho: if rho > 0.0 { rho } else { d.rho },
            stall_window: env("STALL", d.stall_window as f64) as usize,
            cost_weight: env("BETA", d.cost_weight),
            precondition: env("PRECOND", 1.0) != 0.0,
            ..d
        };
        let mut s = Cdal::new(&p, set);
        let r = s.solve(&p).clone();
        let err =
            r.du.iter()
                .zip(&c.du)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        println!(
            "it {budget:6} {:?} pres {:.2e} dual {:.2e} J {:.9e} err {:.2e} rho {:.3e}",
            r.status,
            r.info.primal_residual,
            r.info.dual_residual,
            r.objective,
            err,
            s.penalty()
        );
        if r.status == gmpc_mpc::SolveStatus::Solved {
            break;
        }
    }
}
