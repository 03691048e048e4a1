//! The external-tool side of the benchmark harness (`shared/bench`, protocol `--ext-qp`):
//!
//! ```text
//! qpbench SOLVER PROBLEM.json OUT.json [REPEATS] [EPS]
//! ```
//!
//! reads a `mpc-qp-sequence/1` file (the generic LTI MPC `z_{t+1} = Az z_t + Bz v_t`, cost
//! `Σ‖Cz z_t − r‖²_Qy + ‖v_t‖²_Rv`, boxes on z and v), solves its `nsim` QPs in order with one
//! solver kept across the sequence (warm start from its own previous QP only), REPEATS times
//! from a fresh solver, and writes `{solver, form, solve_time_s, iters, ok, V}`. Times are the
//! solvers' own in-process measurements of `solve`.
//!
//! SOLVER: `cdal` (sparse; `iters` = coordinate sweeps; `cdal-aa` with Anderson
//! acceleration, `cdal-fixed` with the fixed ρ = 1), `active-set` (condensed; `iters` =
//! working-set changes) or `clarabel` (sparse IPM + polish). Problems whose z is
//! `[x; u_prev]` with v = Δu (AFTI-16) map onto [`MpcProblem`] with Cd = I, Wy = CᵀQyC and
//! the reference lifted to x-space; the others (the mass–spring chain, v = u) are solved as a
//! CDAL [`StageProblem`], and the other solvers exit with status 3 ("not supported").

#![allow(non_snake_case)]

use faer::Mat;
use faer::prelude::Solve;
use gmpc_mpc::cdal::{Cdal, Settings, StageProblem};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::{MpcProblem, MpcSolver, Solution, SolveStatus};
use serde_json::{Value, json};
use std::process::ExitCode;

fn mat(v: &Value) -> Mat<f64> {
    let rows = v.as_array().expect("matrix");
    let n = rows.len();
    let m = rows.first().map_or(0, |r| r.as_array().expect("row").len());
    Mat::from_fn(n, m, |i, j| rows[i][j].as_f64().expect("number"))
}

fn vec_inf(v: &Value, inf: f64) -> Vec<f64> {
    v.as_array()
        .expect("vector")
        .iter()
        .map(|x| x.as_f64().unwrap_or(inf))
        .collect()
}

/// The sequence's problems in one of the two forms.
enum Sequence {
    Mpc(Vec<MpcProblem>),
    Stage(Vec<StageProblem>),
}

fn build(d: &Value) -> Sequence {
    let (Az, Bz, Cz) = (mat(&d["Az"]), mat(&d["Bz"]), mat(&d["Cz"]));
    let (Qy, Rv) = (mat(&d["Qy"]), mat(&d["Rv"]));
    let (nz, nv, horizon) = (Az.nrows(), Bz.ncols(), d["T"].as_u64().expect("T") as usize);
    let zmin = vec_inf(&d["zmin"], f64::NEG_INFINITY);
    let zmax = vec_inf(&d["zmax"], f64::INFINITY);
    let vmin = vec_inf(&d["vmin"], f64::NEG_INFINITY);
    let vmax = vec_inf(&d["vmax"], f64::INFINITY);
    let nsim = d["nsim"].as_u64().expect("nsim") as usize;
    let z0: Vec<Vec<f64>> = (0..nsim).map(|k| vec_inf(&d["z0"][k], 0.0)).collect();
    let r: Vec<Vec<f64>> = (0..nsim).map(|k| vec_inf(&d["r"][k], 0.0)).collect();
    let ny = Cz.nrows();
    // Δu structure: z = [x; u_prev], Az = [[A, B], [0, I]], Bz = [B; I], Cz = [C, 0].
    let nx = nz.saturating_sub(nv);
    let du_form = nz > nv
        && (nx..nz).all(|i| {
            (0..nz).all(|j| Az[(i, j)] == f64::from(u8::from(i == j)))
                && (0..nv).all(|j| Bz[(i, j)] == f64::from(u8::from(i - nx == j)))
        })
        && (0..ny).all(|k| (nx..nz).all(|j| Cz[(k, j)] == 0.0));
    if du_form {
        let C = Mat::from_fn(ny, nx, |k, i| Cz[(k, i)]);
        let Wy = C.transpose() * &Qy * &C;
        let cct = &C * C.transpose();
        let lu = cct.partial_piv_lu();
        let seq = (0..nsim)
            .map(|k| {
                let rk = Mat::from_fn(ny, 1, |i, _| r[k][i]);
                let dr = C.transpose() * lu.solve(&rk);
                MpcProblem {
                    Ad: Mat::from_fn(nx, nx, |i, j| Az[(i, j)]),
                    Bd: Mat::from_fn(nx, nv, |i, j| Az[(i, nx + j)]),
                    Cd: Mat::identity(nx, nx),
                    e: vec![0.0; nx],
                    horizon,
                    Wy: Wy.clone(),
                    Wdu: Rv.clone(),
                    x0: z0[k][..nx].to_vec(),
                    u_prev: z0[k][nx..].to_vec(),
                    dr: (0..nx).map(|i| dr[(i, 0)]).collect(),
                    du_min: vmin.clone(),
                    du_max: vmax.clone(),
                    u_min: zmin[nx..].to_vec(),
                    u_max: zmax[nx..].to_vec(),
                    y_min: zmin[..nx].to_vec(),
                    y_max: zmax[..nx].to_vec(),
                    soft: None,
                    control_horizon: None,
                }
            })
            .collect::<Vec<_>>();
        for p in &seq {
            p.validate().expect("mapped problem is valid");
        }
        Sequence::Mpc(seq)
    } else {
        let Q = Cz.transpose() * &Qy * &Cz;
        let seq = (0..nsim)
            .map(|k| {
                let rk = Mat::from_fn(ny, 1, |i, _| r[k][i]);
                let q = -(Cz.transpose() * &Qy * rk);
                StageProblem {
                    A: Az.clone(),
                    B: Bz.clone(),
                    e: vec![0.0; nz],
                    Q: Q.clone(),
                    q: (0..nz).map(|i| q[(i, 0)]).collect(),
                    R: Rv.clone(),
                    s0: z0[k].clone(),
                    horizon,
                    s_min: zmin.clone(),
                    s_max: zmax.clone(),
                    v_min: vmin.clone(),
                    v_max: vmax.clone(),
                }
            })
            .collect();
        Sequence::Stage(seq)
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!(
            "usage: qpbench cdal|cdal-aa|cdal-fixed|active-set|clarabel PROBLEM.json OUT.json [REPEATS] [EPS]"
        );
        return ExitCode::from(2);
    }
    // `cdal-aa`: CDAL with Anderson acceleration (`Settings::anderson()`); `cdal-fixed`: CDAL
    // with the fixed ρ = 1 instead of the automatic penalty.
    let (solver, cdal_base, anderson) = match args[1].as_str() {
        "cdal-aa" => ("cdal", Settings::anderson(), true),
        // The fixed penalty ρ = 1 of before the automatic one (A/B).
        "cdal-fixed" => (
            "cdal",
            Settings {
                auto_rho: 0.0,
                ..Settings::default()
            },
            false,
        ),
        other => (other, Settings::default(), false),
    };
    let repeats: usize = args.get(4).map_or(3, |s| s.parse().expect("REPEATS"));
    let eps: f64 = args.get(5).map_or(1e-6, |s| s.parse().expect("EPS"));
    let text = std::fs::read_to_string(&args[2]).expect("problem file");
    let d: Value = serde_json::from_str(&text).expect("JSON");
    let seq = build(&d);
    // `CDAL_KAPPA` overrides the automatic penalty's multiple (`Settings::auto_rho`; scans).
    let auto_rho =
        std::env::var("CDAL_KAPPA").map_or(cdal_base.auto_rho, |v| v.parse().expect("CDAL_KAPPA"));
    let cdal_settings = Settings {
        auto_rho,
        eps_primal: eps,
        eps_dual: eps,
        ..cdal_base
    };
    let (mut times, mut iters, mut oks, mut vs) = (vec![], vec![], vec![], vec![]);
    for rep in 0..repeats {
        let mut t = vec![];
        let mut record = |s: &Solution, cdal: bool| {
            t.push(s.info.solve_time_s);
            if rep == 0 {
                iters.push(if cdal {
                    s.info.inner_iterations
                } else {
                    s.info.iterations
                });
                oks.push(s.status == SolveStatus::Solved);
                vs.push(s.du.clone());
            }
        };
        match (&seq, solver) {
            (Sequence::Mpc(ps), "cdal") => {
                let mut s = Cdal::new(&ps[0], cdal_settings);
                ps.iter().for_each(|p| record(s.solve(p), true));
            }
            (Sequence::Mpc(ps), "active-set") => {
                let mut s = CondensedSolver::new(&ps[0], Default::default()).expect("valid");
                ps.iter().for_each(|p| record(s.solve(p), false));
            }
            (Sequence::Mpc(ps), "clarabel") => {
                let mut s = ClarabelMpc::new(&ps[0], ClarabelSettings::default());
                ps.iter().for_each(|p| record(s.solve(p), false));
            }
            (Sequence::Stage(ps), "cdal") => {
                let mut s = Cdal::new_stage(&ps[0], cdal_settings);
                ps.iter().for_each(|p| record(s.solve_stage(p), true));
            }
            (Sequence::Stage(_), _) => {
                eprintln!("{solver}: only CDAL takes problems without the Δu structure");
                return ExitCode::from(3);
            }
            _ => {
                eprintln!("unknown solver {solver}");
                return ExitCode::from(2);
            }
        }
        times.push(t);
    }
    let form = if solver == "active-set" {
        "condensed"
    } else {
        "sparse"
    };
    let out = json!({
        "solver": match (solver, anderson) {
            ("cdal", false) => format!("cdal_eps{eps:e}"),
            ("cdal", true) => format!("cdal_aa_eps{eps:e}"),
            _ => solver.to_string(),
        },
        "form": form, "solve_time_s": times, "iters": iters, "ok": oks, "V": vs,
    });
    std::fs::write(&args[3], out.to_string()).expect("write output");
    ExitCode::SUCCESS
}
