//! Development probe: CDAL sweeps per QP over a closed loop for a grid of settings:
//! `cdal_scan T eps rho inner [warm|cold] [ADAPT]` (ADAPT = `Settings::rho_adapt_interval`;
//! rho = `auto` or 0 for the automatic penalty).
//!
//! `CDAL_PROBLEM` picks the loop: `afti` (default: the AFTI-16 of `mpc.md` §2.3, r = (0,10) for
//! 50 steps, then 0, 100 QPs), `afti100` (the same with the harness's weights Wy = 100·I and
//! |Δu| ≤ 5), `cstr` (the successive linearisation of `mpc/tests/cdal.rs`, 30 QPs, T fixed by
//! the argument, plant driven by the active set), `chainM` (the Δu-formulated mass–spring chain
//! of M masses, nx = 2M, 100 QPs; every 20 QPs from the 10th a velocity kick of `CDAL_KICK`,
//! default 0.5, on every mass: at M = 16 it makes QPs 12–99 infeasible, by all three solvers),
//! `files:A.json,B.json,…` (problems of `gmpc simulate --dump-qp`).
//! Errors are against clarabel (AFTI, chains) or the active set (CSTR).
//! Environment: `CDAL_DYN=1` (dynamics moves), `CDAL_BETA` (cost weight of the
//! preconditioner), `CDAL_ETA` (restart factor), `CDAL_V` (sweeps per QP), `CDAL_AA` (Anderson
//! memory, 0 = off), `CDAL_SG` (Anderson safeguard factor), `CDAL_STALL` (stall window of the
//! symmetric-sweep guard, 0 = off), `CDAL_XCHECK=1` (each QP also solved cold by the active
//! set and clarabel: the three statuses and objectives).
#![allow(non_snake_case)]
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::discretize::{Discretization, discretize};
use gmpc_mpc::test_problems::*;
use gmpc_mpc::{MpcProblem, MpcSolver, Solution};

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name).map_or(default, |v| v.parse().expect(name))
}

/// The CSTR of `mpc/tests/cdal.rs`: (k0, E/R, ΔH, UA), feed (C_Af, T_f).
const CSTR: (f64, f64, f64, f64) = (34_930_800.0, 5963.6, -11.92, 0.3);

fn cstr_rhs(x: [f64; 2], tc: f64) -> [f64; 2] {
    let (k0, er, dh, ua) = CSTR;
    let r = k0 * (-er / x[1]).exp() * x[0];
    [
        (10.0 - x[0]) - r,
        (300.0 - x[1]) - dh * r - ua * (x[1] - tc),
    ]
}

/// The SL-MPC QP of the CSTR at state x and coolant temperature tc, sample k.
fn cstr_problem(x: [f64; 2], tc: f64, k: usize, horizon: usize) -> MpcProblem {
    let (k0, er, dh, ua) = CSTR;
    let kr = k0 * (-er / x[1]).exp();
    let a = [
        [-1.0 - kr, -kr * x[0] * er / (x[1] * x[1])],
        [-dh * kr, -1.0 - dh * kr * x[0] * er / (x[1] * x[1]) - ua],
    ];
    let d = discretize(
        faer::Mat::from_fn(2, 2, |i, j| a[i][j]).as_ref(),
        faer::Mat::from_fn(2, 1, |i, _| if i == 1 { ua } else { 0.0 }).as_ref(),
        faer::Mat::<f64>::identity(2, 2).as_ref(),
        None,
        &cstr_rhs(x, tc),
        0.5,
        Discretization::ZeroOrderHold,
    )
    .unwrap();
    let reference = (8.57 - 0.3 * k as f64).max(2.0);
    MpcProblem {
        Ad: d.Ad,
        Bd: d.Bd,
        Cd: d.Cd,
        e: d.e,
        horizon,
        Wy: diag(&[1.0, 0.0]),
        Wdu: diag(&[0.01]),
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
    }
}

/// The 30 CSTR QPs with their active-set solutions (the plant follows the active set: RK4,
/// 20 substeps per sample of 0.5).
fn cstr_sequence(horizon: usize) -> Vec<(MpcProblem, Solution)> {
    let (mut x, mut tc) = ([8.56909, 311.2742], 292.0);
    let mut out = Vec::new();
    for k in 0..30 {
        let p = cstr_problem(x, tc, k, horizon);
        let a = CondensedSolver::new(&p, Default::default())
            .unwrap()
            .solve(&p)
            .clone();
        tc += a.du[0];
        let h = 0.5 / 20.0;
        for _ in 0..20 {
            let k1 = cstr_rhs(x, tc);
            let k2 = cstr_rhs([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]], tc);
            let k3 = cstr_rhs([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]], tc);
            let k4 = cstr_rhs([x[0] + h * k3[0], x[1] + h * k3[1]], tc);
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        out.push((p, a));
    }
    out
}

/// A closed loop of `n` QPs whose plant is the model, driven by clarabel's moves; `update`
/// changes the problem before QP k.
fn model_sequence(
    mut p: MpcProblem,
    n: usize,
    update: impl Fn(usize, &mut MpcProblem),
) -> Vec<(MpcProblem, Solution)> {
    let mut c = ClarabelMpc::new(&p, ClarabelSettings::default());
    let nu = p.nu();
    let mut out = Vec::new();
    for k in 0..n {
        update(k, &mut p);
        let rc = c.solve(&p).clone();
        let next = next_sample(&p, &rc.du[..nu]);
        out.push((p, rc));
        p = next;
    }
    out
}

fn sequence(name: &str, horizon: usize) -> Vec<(MpcProblem, Solution)> {
    if let Some(files) = name.strip_prefix("files:") {
        // Problems written by `gmpc simulate --dump-qp K` (comma-separated), each solved in
        // order, against the active set (T is the files').
        return files
            .split(',')
            .map(|f| {
                let text = std::fs::read_to_string(f).expect("problem file");
                let p = gmpc_mpc::file::parse_problem(&text).expect("problem");
                let a = CondensedSolver::new(&p, Default::default())
                    .unwrap()
                    .solve(&p)
                    .clone();
                (p, a)
            })
            .collect();
    }
    if name == "cstr" {
        return cstr_sequence(horizon);
    }
    if let Some(m) = name.strip_prefix("chain") {
        let m: usize = m.parse().expect("chainM: M masses");
        let kick = env("CDAL_KICK", 0.5);
        return model_sequence(mass_spring_chain(m, horizon, 1), 100, |k, p| {
            if k % 20 == 10 {
                // A velocity kick: the chain's second half of the state.
                let nx = p.nx();
                for v in &mut p.x0[nx / 2..] {
                    *v += kick;
                }
            }
        });
    }
    let mut p = afti16(horizon);
    if name == "afti100" {
        p.Wy = diag(&[100.0, 100.0]);
        p.du_min = vec![-5.0; 2];
        p.du_max = vec![5.0; 2];
    }
    model_sequence(p, 100, |k, p| {
        if k == 50 {
            p.dr = vec![0.0, 0.0];
        }
    })
}

/// Prints the verdicts of CDAL (`r`), the active set and clarabel (both cold) on QP `k`.
fn cross_check(k: usize, p: &MpcProblem, r: &Solution) {
    let a = CondensedSolver::new(p, Default::default())
        .unwrap()
        .solve(p)
        .clone();
    let c = ClarabelMpc::new(p, ClarabelSettings::default())
        .solve(p)
        .clone();
    eprintln!(
        "qp {k} cdal {:?} active set {:?} clarabel {:?} J {:.6e} {:.6e} {:.6e}",
        r.status, a.status, c.status, r.objective, a.objective, c.objective
    );
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let horizon: usize = a.get(1).map_or(10, |s| s.parse().unwrap());
    let eps: f64 = a.get(2).map_or(1e-6, |s| s.parse().unwrap());
    let rho: f64 = a
        .get(3)
        .map_or(1.0, |s| if s == "auto" { 0.0 } else { s.parse().unwrap() });
    let inner: usize = a.get(4).map_or(1, |s| s.parse().unwrap());
    let warm = a.get(5).is_none_or(|s| s != "cold");
    let name = std::env::var("CDAL_PROBLEM").unwrap_or_else(|_| "afti".into());
    let seq = sequence(&name, horizon);
    // A file list prints as its first file and its length.
    let name = match name.strip_prefix("files:") {
        Some(f) => format!(
            "{} … ({} files)",
            f.split(',').next().unwrap_or(""),
            seq.len()
        ),
        None => name,
    };
    let defaults = Settings::default();
    let set = Settings {
        rho: if rho > 0.0 { rho } else { defaults.rho },
        auto_rho: if rho > 0.0 {
            0.0
        } else {
            env("CDAL_KAPPA", defaults.auto_rho)
        },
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
        stall_window: env("CDAL_STALL", defaults.stall_window as f64) as usize,
        stall_penalty: env("CDAL_SP", defaults.stall_penalty),
        ..defaults
    };
    let mut s = Cdal::new(&seq[0].0, set);
    let (mut sweeps, mut times, mut worst, mut unsolved) = (vec![], vec![], 0.0f64, 0);
    let (mut extrapolated, mut rejected) = (0, 0);
    for (k, (p, reference)) in seq.iter().enumerate() {
        let r = s.solve(p).clone();
        let nu = p.nu();
        let sc = reference.du.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        worst = worst.max(
            r.du[..nu]
                .iter()
                .zip(&reference.du[..nu])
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
        if std::env::var("CDAL_XCHECK").is_ok() {
            cross_check(k, p, &r);
        }
        if std::env::var("CDAL_V").is_ok() {
            eprintln!(
                "qp {k} sweeps {} status {:?} reference {:?} rho {:.3e} du0 {:?}",
                r.info.inner_iterations,
                r.status,
                reference.status,
                s.penalty(),
                &r.du[..nu]
            );
        }
        let (e, j) = s.anderson_counts();
        extrapolated += e;
        rejected += j;
        sweeps.push(r.info.inner_iterations);
        times.push(r.info.solve_time_s);
    }
    let n = sweeps.len();
    let per_sweep = times.iter().sum::<f64>() / sweeps.iter().sum::<usize>().max(1) as f64;
    sweeps.sort_unstable();
    times.sort_by(f64::total_cmp);
    let (med, p95) = (n / 2, (n * 95).div_ceil(100).min(n) - 1);
    println!(
        "{name} T {horizon} eps {eps:e} rho {} inner {inner} warm {warm}: sweeps median {} p95 {} max {} | time median {:.1} us p95 {:.1} us ({:.2} us per sweep) | max rel err {worst:.1e} unsolved {unsolved}/{n} | anderson extrapolated {extrapolated} rejected {rejected}",
        a.get(3).map_or("1", String::as_str),
        sweeps[med],
        sweeps[p95],
        sweeps[n - 1],
        times[med] * 1e6,
        times[p95] * 1e6,
        per_sweep * 1e6
    );
}
