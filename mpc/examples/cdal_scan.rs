//! Development probe: CDAL sweeps per QP over the AFTI-16 closed loop (r = (0,10) for 50 steps,
//! then 0) for a grid of settings: `cdal_scan T eps rho inner [warm|cold] [ADAPT]` (ADAPT =
//! `Settings::rho_adapt_interval`). Environment: `CDAL_DYN=1` (dynamics moves), `CDAL_BETA`
//! (cost weight of the preconditioner), `CDAL_ETA` (restart factor), `CDAL_V` (sweeps per QP), `CDAL_AA` (Anderson memory, 0 = off),
//! `CDAL_SG` (Anderson safeguard factor).
use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::test_problems::*;

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name).map_or(default, |v| v.parse().expect(name))
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let horizon: usize = a.get(1).map_or(10, |s| s.parse().unwrap());
    let eps: f64 = a.get(2).map_or(1e-6, |s| s.parse().unwrap());
    let rho: f64 = a.get(3).map_or(1.0, |s| s.parse().unwrap());
    let inner: usize = a.get(4).map_or(1, |s| s.parse().unwrap());
    let warm = a.get(5).is_none_or(|s| s != "cold");
    let mut p = afti16(horizon);
    let set = Settings {
        rho,
        inner_sweeps: inner,
        max_inner_sweeps: inner,
        eps_primal: eps,
        eps_dual: eps,
        warm_start: warm,
        rho_adapt_interval: a.get(6).map_or(0, |s| s.parse().unwrap()),
        detect_infeasibility: a.get(7).is_none(),
        restart: env("CDAL_ETA", 0.999),
        dynamics_moves: env("CDAL_DYN", 0.0) != 0.0,
        cost_weight: env("CDAL_BETA", 1.0),
        anderson_memory: env("CDAL_AA", 0.0) as usize,
        anderson_safeguard: env("CDAL_SG", 1.0),
        ..Settings::default()
    };
    let mut s = Cdal::new(&p, set);
    let mut c = ClarabelMpc::new(&p, ClarabelSettings::default());
    let (mut sweeps, mut times, mut worst, mut unsolved) = (vec![], vec![], 0.0f64, 0);
    let (mut extrapolated, mut rejected) = (0, 0);
    for k in 0..100 {
        if k == 50 {
            p.dr = vec![0.0, 0.0];
        }
        let r = s.solve(&p).clone();
        let rc = c.solve(&p);
        let sc = rc.du.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        worst = worst.max(
            r.du.iter()
                .zip(&rc.du)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
                / sc,
        );
        if r.status != gmpc_mpc::SolveStatus::Solved {
            unsolved += 1;
            if unsolved == 1 {
                eprintln!("k {k} {:?} {:?}", r.status, r.info);
            }
        }
        if std::env::var("CDAL_V").is_ok() {
            eprintln!(
                "qp {k} sweeps {} du0 {:?}",
                r.info.inner_iterations,
                &r.du[..2]
            );
        }
        let (e, j) = s.anderson_counts();
        extrapolated += e;
        rejected += j;
        sweeps.push(r.info.inner_iterations);
        times.push(r.info.solve_time_s);
        p = next_sample(&p, &r.du[..2]);
    }
    let per_sweep = times.iter().sum::<f64>() / sweeps.iter().sum::<usize>() as f64;
    sweeps.sort();
    times.sort_by(f64::total_cmp);
    println!(
        "T {horizon} eps {eps:e} rho {rho} inner {inner} warm {warm}: sweeps median {} p95 {} max {} | time median {:.1} us p95 {:.1} us ({:.2} us per sweep) | max rel err {worst:.1e} unsolved {unsolved} | anderson extrapolated {extrapolated} rejected {rejected}",
        sweeps[50],
        sweeps[95],
        sweeps[99],
        times[50] * 1e6,
        times[95] * 1e6,
        per_sweep * 1e6
    );
}
