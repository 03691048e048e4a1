//! Benchmarks of the condensed path (condensing + warm-started dual active set).
//!
//! Three modes, one binary:
//! - `cargo bench -p gmpc-mpc --bench condensed` — divan: one 200-sample closed-loop replay
//!   (AFTI-16 at T = 10, 20, 50; mass–spring chains) per iteration, the full `MpcSolver::solve`
//!   path, from a fresh solver; divide by 200 for the mean per QP.
//! - `<binary> stats` — per-QP median and p95 (minimum over 5 replays per QP, QP 0 excluded, as
//!   the shared harness does) of the same closed loops, full path.
//! - `<binary> qp PROBLEM.json OUT.json` — the shared harness's external-tool protocol
//!   (`/work/shared/bench/README.md`, `mpc-qp-sequence/1`): solves the exported condensed QPs in
//!   order with our active-set solver, timing each solve in-process, so that DAQP and qpOASES
//!   are measured on identical QPs in the same run. `--no-dual-residual` skips the final
//!   residual certificate (`ActiveSetSettings::compute_dual_residual`), `--range-form-from N`
//!   sets `ActiveSetSettings::range_form_from` (0: the range-space form of the working-set
//!   factors at every size; 1000000: the dense J). DAQP's reported time
//!   leaves out its per-QP update (`daqp_update_ldp`); `benches/daqp_split/` times update and
//!   solve of the same sequences in C, as two more `--ext-qp` tools of the same run.
//! - `<binary> slmpc` — the SL-MPC case (a new model every sample): per-sample median / p95 of
//!   the full `MpcSolver::solve`, and of its parts (`CondensedQp::update` with the matrices
//!   rebuilt, `ActiveSet::solve` with a refactorisation), on a flash-drum sequence (two real
//!   `gmpc simulate --dump-qp` problems of `examples/flash.gpm`, the model interpolated between
//!   them sample by sample) and on AFTI-16 with a perturbed model every sample.

#![allow(non_snake_case)]

#[path = "../tests/condensed_common/mod.rs"]
mod condensed_common;

use std::time::Instant;

use condensed_common::{INF, Rng, afti16, diag, mass_spring, next_sample, zoh};
use faer::Mat;
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{
    ActiveSet, ActiveSetSettings, CondensedSolver, QpData, QpStatus, Settings,
};
use gmpc_mpc::{MpcProblem, MpcSolver};

const SAMPLES: usize = 200;

/// AFTI-16 with the harness's closed-loop settings (`bench/README.md` §A): Wy = 100·I,
/// WΔu = 0.1·I, |Δu| ≤ 5, |u| ≤ 25, |α| ≤ 0.5, |θ| ≤ 100.
fn afti16_harness(horizon: usize) -> MpcProblem {
    let mut p = afti16(horizon);
    p.Wy = diag(&[100.0, 100.0]);
    p.du_min = vec![-5.0; 2];
    p.du_max = vec![5.0; 2];
    p
}

/// Mass–spring chain of `masses` masses with ZOH at Ts = 0.5 (dense Ad), one force per mass,
/// outputs = all states, |u| ≤ 0.2, |p| ≤ 1, |v| ≤ 1.5, WΔu = I, Wy = I (our Δu formulation; the
/// harness's chain weights u instead of Δu, so these are comparable in size, not identical).
fn mass_spring_zoh(masses: usize, horizon: usize) -> MpcProblem {
    let (m, nx) = (masses, 2 * masses);
    let mut a = Mat::<f64>::zeros(nx, nx);
    for i in 0..m {
        a[(i, m + i)] = 1.0;
        a[(m + i, i)] = -2.0;
        if i > 0 {
            a[(m + i, i - 1)] = 1.0;
        }
        if i + 1 < m {
            a[(m + i, i + 1)] = 1.0;
        }
    }
    let b = Mat::from_fn(nx, m, |i, j| if i == m + j { 1.0 } else { 0.0 });
    let (Ad, Bd) = zoh(&a, &b, 0.5);
    let mut base = mass_spring(masses, horizon, 7);
    base.Ad = Ad;
    base.Bd = Bd;
    base.Cd = Mat::from_fn(nx, nx, |i, j| if i == j { 1.0 } else { 0.0 });
    base.Wy = diag(&vec![1.0; nx]);
    base.Wdu = diag(&vec![1.0; m]);
    base.u_prev = vec![0.0; m];
    base.dr = vec![0.0; nx];
    base.du_min = vec![-INF; m];
    base.du_max = vec![INF; m];
    base.u_min = vec![-0.2; m];
    base.u_max = vec![0.2; m];
    base.y_min = (0..nx).map(|i| if i < m { -1.0 } else { -1.5 }).collect();
    base.y_max = (0..nx).map(|i| if i < m { 1.0 } else { 1.5 }).collect();
    base
}

/// The 200 problems of a closed loop driven by our solver (plant = model). AFTI: r = (0, 10)
/// for k < 100, then 0. Chains: velocity kicks U(−0.6, 0.6) every 20 samples.
fn sequence(name: &str) -> Vec<MpcProblem> {
    let (mut p, afti) = match name {
        "afti16_T10" => (afti16_harness(10), true),
        "afti16_T20" => (afti16_harness(20), true),
        "afti16_T50" => (afti16_harness(50), true),
        "massspring_nx4_T10" => (mass_spring_zoh(2, 10), false),
        "massspring_nx16_T10" => (mass_spring_zoh(8, 10), false),
        "massspring_nx64_T10" => (mass_spring_zoh(32, 10), false),
        other => panic!("unknown benchmark problem {other}"),
    };
    let mut solver = CondensedSolver::new(&p, Settings::default()).expect("valid problem");
    let mut rng = Rng::new(21);
    let mut out = Vec::with_capacity(SAMPLES);
    for k in 0..SAMPLES {
        if afti {
            p.dr = if k < 100 {
                vec![0.0, 10.0]
            } else {
                vec![0.0, 0.0]
            };
        } else if k > 0 && k % 20 == 0 {
            let m = p.nu();
            for i in 0..m {
                p.x0[m + i] += rng.range(-0.6, 0.6);
            }
        }
        out.push(p.clone());
        let du0 = solver.solve(&p).first_move(p.nu()).to_vec();
        next_sample(&mut p, &du0);
    }
    out
}

const PROBLEMS: &[&str] = &[
    "afti16_T10",
    "afti16_T20",
    "afti16_T50",
    "massspring_nx4_T10",
    "massspring_nx16_T10",
    "massspring_nx64_T10",
];

/// The 22 real flash-drum SL-MPC problems (`examples/flash.gpm`, process FlashSLMPC, written
/// by `gmpc simulate --dump-qp K` at samples K = 100, 250, 1000, 1750, …, 14500 of the 300 s run).
fn flash_problems() -> Vec<MpcProblem> {
    let text = include_str!("../tests/condensed_data/flash_slmpc_qps.json");
    let all: serde_json::Value = serde_json::from_str(text).expect("flash QP file is JSON");
    all.as_array()
        .expect("an array of {sample, problem}")
        .iter()
        .map(|e| gmpc_mpc::file::parse_problem(&e["problem"].to_string()).expect("flash QP"))
        .collect()
}

/// 200 SL-MPC problems with a new model each. Flash: each of the 22 real problems in sample
/// order, followed by 8 more with every entry of (Ad, Bd, Cd) perturbed by a relative 1e-4 (the
/// change between consecutive samples of the run is of that order), 198 in all; 4 of the 22
/// have the second input saturated (a working set of 10 cumulative-input rows), the others none.
/// AFTI-16 (T = 10): every entry of (Ad, Bd) perturbed by a relative 1e-3 and the states of a
/// closed loop.
fn sl_sequence(name: &str) -> Vec<MpcProblem> {
    let mut rng = Rng::new(5);
    match name {
        "flash_T10" => {
            let mut out = Vec::with_capacity(SAMPLES);
            for base in flash_problems() {
                for k in 0..9 {
                    let mut p = base.clone();
                    if k > 0 {
                        let mut jiggle = |m: &mut Mat<f64>| {
                            for i in 0..m.nrows() {
                                for j in 0..m.ncols() {
                                    m[(i, j)] *= 1.0 + rng.range(-1e-4, 1e-4);
                                }
                            }
                        };
                        jiggle(&mut p.Ad);
                        jiggle(&mut p.Bd);
                        jiggle(&mut p.Cd);
                    }
                    out.push(p);
                }
            }
            out
        }
        "afti16_T10" => {
            let base = afti16_harness(10);
            let mut p = base.clone();
            let mut solver = CondensedSolver::new(&p, Settings::default()).expect("valid");
            let mut out = Vec::with_capacity(SAMPLES);
            for k in 0..SAMPLES {
                p.dr = if k < 100 {
                    vec![0.0, 10.0]
                } else {
                    vec![0.0, 0.0]
                };
                for i in 0..p.nx() {
                    for j in 0..p.nx() {
                        p.Ad[(i, j)] = base.Ad[(i, j)] * (1.0 + rng.range(-1e-3, 1e-3));
                    }
                    for j in 0..p.nu() {
                        p.Bd[(i, j)] = base.Bd[(i, j)] * (1.0 + rng.range(-1e-3, 1e-3));
                    }
                }
                out.push(p.clone());
                let du0 = solver.solve(&p).first_move(p.nu()).to_vec();
                next_sample(&mut p, &du0);
            }
            out
        }
        other => panic!("unknown SL-MPC benchmark problem {other}"),
    }
}

const SL_PROBLEMS: &[&str] = &["flash_T10", "afti16_T10"];

#[divan::bench(args = SL_PROBLEMS, sample_count = 20, sample_size = 1)]
fn sl_mpc_200(bencher: divan::Bencher, name: &str) {
    let problems = sl_sequence(name);
    bencher
        .with_inputs(|| CondensedSolver::new(&problems[0], Settings::default()).unwrap())
        .bench_local_refs(|solver| {
            for p in &problems {
                divan::black_box(solver.solve(p).du[0]);
            }
        });
}

/// Median / p95 (µs) of the per-sample minimum over replays, samples 1.. .
fn median_p95(best: &[f64]) -> (f64, f64) {
    let mut warm = best[1..].to_vec();
    warm.sort_by(f64::total_cmp);
    (1e6 * percentile(&warm, 0.5), 1e6 * percentile(&warm, 0.95))
}

/// The `slmpc [PROBLEM]` mode: full solve and its parts per sample, min over 9 replays.
fn sl_stats(only: Option<&str>) {
    println!(
        "| problem | full solve median / p95 µs | update (rebuild) median µs | QP solve (refactor) median µs | iters max | working set min / median / max |"
    );
    println!("|---|---|---|---|---|---|");
    for &name in SL_PROBLEMS.iter().filter(|n| only.is_none_or(|o| o == **n)) {
        let problems = sl_sequence(name);
        let len = problems.len();
        let (mut full, mut update, mut qp_solve) = (vec![INF; len], vec![INF; len], vec![INF; len]);
        let mut iters_max = 0;
        let mut ws_sizes = Vec::with_capacity(9 * len);
        for _ in 0..9 {
            let mut solver = CondensedSolver::new(&problems[0], Settings::default()).unwrap();
            for (k, p) in problems.iter().enumerate() {
                let start = Instant::now();
                let sol = solver.solve(p);
                full[k] = full[k].min(start.elapsed().as_secs_f64());
                assert_eq!(
                    sol.status,
                    gmpc_mpc::SolveStatus::Solved,
                    "{name} sample {k}"
                );
                iters_max = iters_max.max(sol.info.iterations);
                ws_sizes.push(solver.active_set().working_set_size());
            }
            let mut qp = gmpc_mpc::condensed::CondensedQp::new(&problems[0]);
            let mut active = ActiveSet::new(qp.n, qp.m, ActiveSetSettings::default());
            for (k, p) in problems.iter().enumerate() {
                let start = Instant::now();
                let rebuilt = qp.update(p);
                update[k] = update[k].min(start.elapsed().as_secs_f64());
                assert!(rebuilt, "{name} sample {k}: the model changes every sample");
                let start = Instant::now();
                let status = active.solve(&qp.data(), true, true);
                qp_solve[k] = qp_solve[k].min(start.elapsed().as_secs_f64());
                assert_eq!(status, QpStatus::Solved);
            }
        }
        let (fm, fp) = median_p95(&full);
        let (um, _) = median_p95(&update);
        let (qm, _) = median_p95(&qp_solve);
        ws_sizes.sort_unstable();
        let (ws_min, ws_med, ws_max) = (
            ws_sizes[0],
            ws_sizes[ws_sizes.len() / 2],
            ws_sizes[ws_sizes.len() - 1],
        );
        println!(
            "| {name} | {fm:.2} / {fp:.2} | {um:.2} | {qm:.2} | {iters_max} | {ws_min} / {ws_med} / {ws_max} |"
        );
    }
}

/// The `slmpc-trace PROBLEM` mode: per sample, the full-solve time (min over 9 replays), the
/// working-set size before and after, the working-set changes and whether the range-space
/// fast path was taken — to see which samples make the tail.
fn sl_trace(name: &str) {
    let problems = sl_sequence(name);
    let len = problems.len();
    let mut best = vec![INF; len];
    let mut rows = vec![(0, 0, 0, false); len];
    for _ in 0..9 {
        let mut solver = CondensedSolver::new(&problems[0], Settings::default()).unwrap();
        for (k, p) in problems.iter().enumerate() {
            let q_before = solver.active_set().working_set_size();
            let start = Instant::now();
            let iters = solver.solve(p).info.iterations;
            best[k] = best[k].min(start.elapsed().as_secs_f64());
            let a = solver.active_set();
            rows[k] = (
                q_before,
                a.working_set_size(),
                iters,
                a.range_space_accepted(),
            );
        }
    }
    println!("| sample | µs | q before | q after | changes | range space |");
    println!("|---|---|---|---|---|---|");
    for (k, (t, (qb, qa, it, rs))) in best.iter().zip(&rows).enumerate() {
        println!("| {k} | {:.2} | {qb} | {qa} | {it} | {rs} |", 1e6 * t);
    }
}

#[divan::bench(args = PROBLEMS, sample_count = 20, sample_size = 1)]
fn closed_loop_200(bencher: divan::Bencher, name: &str) {
    let problems = sequence(name);
    bencher
        .with_inputs(|| CondensedSolver::new(&problems[0], Settings::default()).unwrap())
        .bench_local_refs(|solver| {
            for p in &problems {
                divan::black_box(solver.solve(p).du[0]);
            }
        });
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// Per-QP median / p95 of the full path (min over replays per QP, warm QPs 1..N−1), the basis
/// the solver chose, the largest relative move error against clarabel (polished) over the
/// sequence and the largest relative cost excess over clarabel's (both by simulation; negative:
/// ours is cheaper on every QP, the move error is then clarabel's). AFTI-16 at T = 50 also runs with the pre-stabilised basis switched off
/// (`stabilise_above = ∞`, the solver before it existed), on the same problem sequence.
fn stats() {
    println!(
        "| problem | basis | n | rows | median µs | p95 µs | max µs | QP0 (cold) µs | iters median / max | not solved | move err vs clarabel | cost above clarabel |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let open_loop = Settings {
        stabilise_above: INF,
        ..Default::default()
    };
    let mut runs: Vec<(&str, Settings)> =
        PROBLEMS.iter().map(|&n| (n, Settings::default())).collect();
    runs.insert(3, ("afti16_T50", open_loop));
    for (name, settings) in runs {
        let problems = sequence(name);
        let mut best = vec![f64::INFINITY; problems.len()];
        let mut iters = vec![0usize; problems.len()];
        let (mut failures, mut stabilised) = (0, 0);
        let (mut err_max, mut excess_max) = (0.0f64, f64::NEG_INFINITY);
        for replay in 0..5 {
            let mut solver = CondensedSolver::new(&problems[0], settings).unwrap();
            for (k, p) in problems.iter().enumerate() {
                let start = Instant::now();
                let sol = solver.solve(p);
                let t = start.elapsed().as_secs_f64();
                best[k] = best[k].min(t);
                if replay == 0 {
                    iters[k] = sol.info.iterations;
                    failures += usize::from(sol.status != gmpc_mpc::SolveStatus::Solved);
                    let du = sol.du.clone();
                    stabilised += usize::from(solver.stabilised());
                    let reference = ClarabelMpc::new(p, ClarabelSettings::default())
                        .solve(p)
                        .clone();
                    let scale = reference.du.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                    let err = du
                        .iter()
                        .zip(&reference.du)
                        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs() / scale));
                    let (ja, jb) = (p.objective(&du), p.objective(&reference.du));
                    excess_max = excess_max.max((ja - jb) / jb.abs().max(1.0));
                    err_max = err_max.max(err);
                }
            }
        }
        let mut warm = best[1..].to_vec();
        warm.sort_by(f64::total_cmp);
        let mut it = iters[1..].to_vec();
        it.sort_unstable();
        let solver = CondensedSolver::new(&problems[0], settings).unwrap();
        let (n, rows, basis) = if stabilised > 0 {
            let sqp = solver.stabilised_qp();
            (
                sqp.n,
                sqp.m,
                format!("stabilised ({stabilised}/{})", problems.len()),
            )
        } else {
            (solver.qp().n, solver.qp().m, "open loop".to_string())
        };
        println!(
            "| {name} | {basis} | {n} | {rows} | {:.2} | {:.2} | {:.2} | {:.1} | {} / {} | {failures} | {err_max:.1e} | {excess_max:.1e} |",
            1e6 * percentile(&warm, 0.5),
            1e6 * percentile(&warm, 0.95),
            1e6 * warm[warm.len() - 1],
            1e6 * best[0],
            it[it.len() / 2],
            it[it.len() - 1],
        );
    }
}

fn matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().expect("matrix").iter().map(vector).collect()
}

fn vector(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("vector")
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// Bounds with JSON null (or |b| ≥ 1e20) read as infinite.
fn bound_vector(v: &serde_json::Value, sign: f64) -> Vec<f64> {
    v.as_array()
        .expect("vector")
        .iter()
        .map(|x| match x.as_f64() {
            Some(b) if b.abs() < 1e20 => b,
            _ => sign * INF,
        })
        .collect()
}

/// A QP sequence from the harness: fixed H, A and variable bounds; per-QP g and row bounds.
struct Sequence {
    n: usize,
    m: usize,
    h: Vec<f64>,
    a: Vec<f64>,
    row_len: Vec<usize>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    fs: Vec<Vec<f64>>,
    glo: Vec<Vec<f64>>,
    ghi: Vec<Vec<f64>>,
}

/// The exported `condensed` block (H, G, vlo, vhi, f[k], glo[k], ghi[k]).
fn from_condensed_block(c: &serde_json::Value) -> Result<Sequence, String> {
    let h_rows = matrix(&c["H"]);
    let g_rows = matrix(&c["G"]);
    let n = h_rows.len();
    let m = g_rows.len();
    let mut h = vec![0.0; n * n];
    for (i, row) in h_rows.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            // Symmetrise exactly (the file is symmetric up to rounding).
            h[j * n + i] = 0.5 * (v + h_rows[j][i]);
        }
    }
    let a: Vec<f64> = g_rows.iter().flatten().copied().collect();
    let row_len = g_rows
        .iter()
        .map(|r| r.iter().rposition(|v| *v != 0.0).map_or(0, |p| p + 1))
        .collect();
    let bounds = |key: &str, sign: f64| -> Result<Vec<Vec<f64>>, String> {
        Ok(c[key]
            .as_array()
            .ok_or(format!("missing {key}"))?
            .iter()
            .map(|v| bound_vector(v, sign))
            .collect())
    };
    Ok(Sequence {
        n,
        m,
        h,
        a,
        row_len,
        lb: bound_vector(&c["vlo"], -1.0),
        ub: bound_vector(&c["vhi"], 1.0),
        fs: matrix(&c["f"]),
        glo: bounds("glo", -1.0)?,
        ghi: bounds("ghi", 1.0)?,
    })
}

/// `H = Γ'Q̄Γ + R̄` block by block from the output Markov blocks `out[k] = Cz Az^k Bz` and
/// `qout[k] = Qy out[k]`.
fn model_hessian(
    out: &[Vec<Vec<f64>>],
    qout: &[Vec<Vec<f64>>],
    rv: &[Vec<f64>],
    t: usize,
) -> Vec<f64> {
    let (ny, nv) = (out[0].len(), rv.len());
    let n = t * nv;
    let mut h = vec![0.0; n * n];
    for i in 0..t {
        for j in 0..t {
            for a in 0..nv {
                for b in 0..nv {
                    let mut s = if i == j { rv[a][b] } else { 0.0 };
                    for st in i.max(j)..t {
                        for r in 0..ny {
                            s += out[st - i][r][a] * qout[st - j][r][b];
                        }
                    }
                    h[(j * nv + b) * n + i * nv + a] = s;
                }
            }
        }
    }
    h
}

/// Our own condensing of the harness's generic LTI MPC (README §A) when the file has no
/// condensed block: `min Σ_{t=1..T} ‖Cz z_t − r‖²_Qy + Σ ‖v_t‖²_Rv`, `z_{t+1} = Az z_t + Bz v_t`,
/// boxes on v and on z_t (rows only for entries with a finite bound). Set-up only, not timed.
fn from_model(d: &serde_json::Value) -> Result<Sequence, String> {
    let az = matrix(&d["Az"]);
    let bz = matrix(&d["Bz"]);
    let cz = matrix(&d["Cz"]);
    let qy = matrix(&d["Qy"]);
    let rv = matrix(&d["Rv"]);
    let t = d["T"].as_u64().ok_or("T")? as usize;
    let (nz, nv, ny) = (az.len(), bz[0].len(), cz.len());
    let zmin = bound_vector(&d["zmin"], -1.0);
    let zmax = bound_vector(&d["zmax"], 1.0);
    let n = t * nv;
    let mul = |a: &[Vec<f64>], b: &[Vec<f64>]| -> Vec<Vec<f64>> {
        (0..a.len())
            .map(|i| {
                (0..b[0].len())
                    .map(|j| (0..b.len()).map(|k| a[i][k] * b[k][j]).sum())
                    .collect()
            })
            .collect()
    };
    // Markov blocks P_k = Az^k Bz and their outputs Cz P_k, by the recursion P_k = Az P_{k−1}.
    let mut markov = vec![bz.clone()];
    for k in 1..t {
        markov.push(mul(&az, &markov[k - 1]));
    }
    let out: Vec<Vec<Vec<f64>>> = markov.iter().map(|p| mul(&cz, p)).collect();
    let qout: Vec<Vec<Vec<f64>>> = out.iter().map(|o| mul(&qy, o)).collect();
    let h = model_hessian(&out, &qout, &rv, t);
    let bounded: Vec<usize> = (0..nz)
        .filter(|&i| zmin[i].is_finite() || zmax[i].is_finite())
        .collect();
    let m = t * bounded.len();
    let mut a = vec![0.0; m * n];
    let mut row_len = vec![0; m];
    for s in 0..t {
        for (bi, &i) in bounded.iter().enumerate() {
            let row = s * bounded.len() + bi;
            for j in 0..=s {
                for c in 0..nv {
                    a[row * n + j * nv + c] = markov[s - j][i][c];
                }
            }
            row_len[row] = (s + 1) * nv;
        }
    }
    let z0s = matrix(&d["z0"]);
    let rs = matrix(&d["r"]);
    let (mut fs, mut glo, mut ghi) = (Vec::new(), Vec::new(), Vec::new());
    for (z0, r) in z0s.iter().zip(&rs) {
        // Free response z_t = Az^t z0, t = 1..T.
        let mut z = z0.clone();
        let mut free = Vec::with_capacity(t);
        for _ in 0..t {
            z = (0..nz)
                .map(|i| (0..nz).map(|k| az[i][k] * z[k]).sum())
                .collect();
            free.push(z.clone());
        }
        let mut f = vec![0.0; n];
        for j in 0..t {
            for c in 0..nv {
                let mut v = 0.0;
                for (st, zf) in free.iter().enumerate().skip(j) {
                    for rr in 0..ny {
                        let e: f64 = (0..nz).map(|k| cz[rr][k] * zf[k]).sum::<f64>() - r[rr];
                        v += qout[st - j][rr][c] * e;
                    }
                }
                f[j * nv + c] = v;
            }
        }
        fs.push(f);
        let (mut lo, mut hi) = (vec![0.0; m], vec![0.0; m]);
        for (s, zf) in free.iter().enumerate() {
            for (bi, &i) in bounded.iter().enumerate() {
                lo[s * bounded.len() + bi] = zmin[i] - zf[i];
                hi[s * bounded.len() + bi] = zmax[i] - zf[i];
            }
        }
        glo.push(lo);
        ghi.push(hi);
    }
    let v = |key: &str, sign: f64| -> Vec<f64> {
        let one = bound_vector(&d[key], sign);
        (0..n).map(|k| one[k % nv]).collect()
    };
    Ok(Sequence {
        n,
        m,
        h,
        a,
        row_len,
        lb: v("vmin", -1.0),
        ub: v("vmax", 1.0),
        fs,
        glo,
        ghi,
    })
}

/// The harness protocol on the exported QP sequence.
fn external_qp(problem: &str, out: &str, settings: ActiveSetSettings) -> Result<(), String> {
    let text = std::fs::read_to_string(problem).map_err(|e| format!("{problem}: {e}"))?;
    let d: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let seq = match d.get("condensed").filter(|c| !c.is_null()) {
        Some(c) => from_condensed_block(c)?,
        None => from_model(&d)?,
    };
    let Sequence {
        n,
        m,
        h,
        a,
        row_len,
        lb,
        ub,
        fs,
        glo,
        ghi,
    } = seq;
    let nsim = fs.len();
    let replays = 5;
    let mut times = Vec::with_capacity(replays);
    let (mut iters, mut oks, mut solutions) = (Vec::new(), Vec::new(), Vec::new());
    let mut g = vec![0.0; n];
    let mut lba = vec![0.0; m];
    let mut uba = vec![0.0; m];
    for replay in 0..replays {
        let mut solver = ActiveSet::new(n, m, settings);
        let mut t = Vec::with_capacity(nsim);
        for k in 0..nsim {
            let start = Instant::now();
            g.copy_from_slice(&fs[k]);
            lba.copy_from_slice(&glo[k]);
            uba.copy_from_slice(&ghi[k]);
            let data = QpData {
                h: &h,
                g: &g,
                lb: &lb,
                ub: &ub,
                a: &a,
                lba: &lba,
                uba: &uba,
                row_len: &row_len,
            };
            let status = solver.solve(&data, k == 0, true);
            t.push(start.elapsed().as_secs_f64());
            if replay == 0 {
                iters.push(solver.iterations());
                oks.push(status == QpStatus::Solved);
                solutions.push(solver.x().to_vec());
            }
        }
        times.push(t);
    }
    let json = serde_json::json!({
        "solver": "gmpc-active-set",
        "form": "condensed",
        "solve_time_s": times,
        "iters": iters,
        "ok": oks,
        "V": solutions,
    });
    std::fs::write(out, json.to_string()).map_err(|e| format!("{out}: {e}"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("stats") => stats(),
        Some("slmpc") => sl_stats(args.get(2).map(String::as_str)),
        Some("slmpc-trace") => sl_trace(args.get(2).map_or("afti16_T10", String::as_str)),
        Some("qp") if args.len() >= 4 => {
            // `--range-form-from N`: the working-set factorisation's switch (0 = range-space
            // form at every size, a huge N = dense J), for A/B runs of the two on one QP.
            let range_form_from = match args.iter().position(|a| a == "--range-form-from") {
                Some(i) => match args.get(i + 1).and_then(|v| v.parse().ok()) {
                    Some(v) => v,
                    None => {
                        eprintln!("error: --range-form-from needs a number of variables");
                        std::process::exit(2);
                    }
                },
                None => ActiveSetSettings::default().range_form_from,
            };
            let settings = ActiveSetSettings {
                compute_dual_residual: !args.iter().any(|a| a == "--no-dual-residual"),
                range_form_from,
                ..Default::default()
            };
            if let Err(e) = external_qp(&args[2], &args[3], settings) {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
        _ => divan::main(),
    }
}
