//! Per-QP cost over a 200-sample closed loop (warm-started solvers kept across the sequence):
//! CDAL, the condensed active set and clarabel on AFTI-16 (T = 10, 20, 50; r = (0, 10), then
//! (0, 0) from sample 100) and mass–spring chains (nx = 4, 16, 64, T = 10; velocity kicks every
//! 20 samples). The sequence is driven once by clarabel (the reference) and replayed by every
//! solver; one divan iteration = the whole sequence from a fresh solver (`items` = 200 QPs).
//!
//! `cargo bench -p gmpc-mpc --bench qp`

use divan::Bencher;
use divan::counter::ItemsCount;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::test_problems::{Rng, afti16, mass_spring_chain, next_sample};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

const SAMPLES: usize = 200;
const CASES: [&str; 6] = [
    "afti16_T10",
    "afti16_T20",
    "afti16_T50",
    "massspring_nx4_T10",
    "massspring_nx16_T10",
    "massspring_nx64_T10",
];

fn main() {
    divan::main();
}

/// The closed-loop QP sequence of a case, built once.
fn sequence(name: &'static str) -> Vec<MpcProblem> {
    static CACHE: OnceLock<Mutex<HashMap<&'static str, Vec<MpcProblem>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(s) = cache.lock().expect("cache").get(name) {
        return s.clone();
    }
    let (mut p, kicks) = match name {
        "afti16_T10" => (afti16(10), false),
        "afti16_T20" => (afti16(20), false),
        "afti16_T50" => (afti16(50), false),
        "massspring_nx4_T10" => (mass_spring_chain(2, 10, 1), true),
        "massspring_nx16_T10" => (mass_spring_chain(8, 10, 2), true),
        _ => (mass_spring_chain(32, 10, 3), true),
    };
    let mut reference = ClarabelMpc::new(&p, ClarabelSettings::default());
    let mut rng = Rng::new(17);
    let mut seq = Vec::with_capacity(SAMPLES);
    for k in 0..SAMPLES {
        if !kicks && k == SAMPLES / 2 {
            p.dr.iter_mut().for_each(|v| *v = 0.0);
        }
        if kicks && k > 0 && k % 20 == 0 {
            let m = p.ny();
            for i in 0..m {
                p.x0[m + i] += rng.range(-0.3, 0.3);
            }
        }
        seq.push(p.clone());
        let du0 = reference.solve(&p).du[..p.nu()].to_vec();
        p = next_sample(&p, &du0);
    }
    cache.lock().expect("cache").insert(name, seq.clone());
    seq
}

fn run(bencher: Bencher, name: &'static str, make: fn(&MpcProblem) -> Box<dyn MpcSolver>) {
    let seq = sequence(name);
    bencher
        .counter(ItemsCount::new(seq.len()))
        .with_inputs(|| make(&seq[0]))
        .bench_local_values(|mut solver| {
            for p in &seq {
                divan::black_box(solver.solve(p).du[0]);
            }
        });
}

#[divan::bench(args = CASES, sample_count = 3, sample_size = 1)]
fn cdal(bencher: Bencher, name: &'static str) {
    run(bencher, name, |p| {
        Box::new(Cdal::new(p, Settings::default()))
    });
}

#[divan::bench(args = CASES, sample_count = 5, sample_size = 1)]
fn active_set(bencher: Bencher, name: &'static str) {
    run(bencher, name, |p| {
        Box::new(CondensedSolver::new(p, Default::default()).expect("valid"))
    });
}

#[divan::bench(args = CASES, sample_count = 3, sample_size = 1)]
fn clarabel(bencher: Bencher, name: &'static str) {
    run(bencher, name, |p| {
        Box::new(ClarabelMpc::new(p, ClarabelSettings::default()))
    });
}

/// clarabel set up afresh for every QP (what `ClarabelMpc` did before it kept a resident
/// solver per sparsity pattern): the A/B partner of `clarabel`, same answers bit for bit.
struct FreshClarabel(Option<ClarabelMpc>);

impl MpcSolver for FreshClarabel {
    fn solve(&mut self, problem: &MpcProblem) -> &gmpc_mpc::Solution {
        self.0
            .insert(ClarabelMpc::new(problem, ClarabelSettings::default()))
            .solve(problem)
    }

    fn reset_warm_start(&mut self) {}
}

#[divan::bench(args = CASES, sample_count = 3, sample_size = 1)]
fn clarabel_fresh_setup(bencher: Bencher, name: &'static str) {
    run(bencher, name, |_| Box::new(FreshClarabel(None)));
}
