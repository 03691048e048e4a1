//! Structural analysis (matching + Dulmage–Mendelsohn + BLT) on a generated distributed model.
//!
//! The incidence pattern is a steady-state tray column: per tray a component balance coupling the
//! trays above and below, a phase equilibrium, a summation and a weir equation, four unknowns
//! (x, y, T, L). All trays form one large algebraic loop, which exercises the iterative Tarjan
//! search at full depth, and the greedy start of Hopcroft–Karp leaves work for the augmenting phases.
//!
//! The index-reduction bench uses uncoupled Cartesian pendulums (index 3, three equations each):
//! Pantelides differentiates every length constraint twice and selects two dummy derivatives per
//! pendulum, then the reduced system is verified by a final matching.
//!
//! `rod_chain_reduction` does the same on a hanging chain of masses joined by rigid rods, where the
//! constraints are coupled through the shared masses.
//!
//! Run: `cargo bench -p gmpc-compiler --bench structure`

use gmpc_compiler::structure::index::reduce_index;
use gmpc_compiler::structure::{DaeStructure, Incidence, IncidenceBuilder, VarIdx, analyze};

fn main() {
    divan::main();
}

const VARS_PER_TRAY: u32 = 4;

/// Incidence of an `n_eqs`-equation tray column (rounded down to whole trays).
fn tray_column(n_eqs: usize) -> Incidence {
    let trays = (n_eqs / VARS_PER_TRAY as usize) as u32;
    let var = |tray: u32, k: u32| VarIdx::new(tray * VARS_PER_TRAY + k);
    let (x, y, t, l) = (0, 1, 2, 3);
    let mut b = IncidenceBuilder::with_capacity((trays * VARS_PER_TRAY) as usize, n_eqs, 4 * n_eqs);
    for i in 0..trays {
        let mut balance = vec![var(i, x), var(i, y), var(i, l)];
        if i > 0 {
            balance.extend([var(i - 1, x), var(i - 1, l)]);
        }
        if i + 1 < trays {
            balance.push(var(i + 1, y));
        }
        b.add_equation(balance);
        b.add_equation([var(i, y), var(i, t), var(i, x)]);
        b.add_equation([var(i, t), var(i, y)]);
        b.add_equation([var(i, l), var(i, t)]);
    }
    b.build().expect("generated column is well formed")
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 10)]
fn build_incidence(bencher: divan::Bencher, n_eqs: usize) {
    bencher.bench(|| tray_column(divan::black_box(n_eqs)));
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 10)]
fn matching_dm_blt(bencher: divan::Bencher, n_eqs: usize) {
    bencher
        .with_inputs(|| tray_column(n_eqs))
        .bench_refs(|graph| {
            let report = analyze(graph);
            assert!(report.is_nonsingular());
            report
        });
}

/// `n_eqs / 3` second-order pendulums: x'' = λx, y'' = λy − g, x² + y² = L².
fn pendulums(n_eqs: usize) -> DaeStructure {
    let n = (n_eqs / 3) as u32;
    let mut b = IncidenceBuilder::with_capacity(7 * n as usize, n_eqs, 8 * n as usize);
    let mut derivatives = Vec::with_capacity(4 * n as usize);
    for p in 0..n {
        let v = |k: u32| VarIdx::new(7 * p + k);
        b.add_equation([v(2), v(6), v(0)]);
        b.add_equation([v(5), v(6), v(3)]);
        b.add_equation([v(0), v(3)]);
        derivatives.extend([(v(0), v(1)), (v(1), v(2)), (v(3), v(4)), (v(4), v(5))]);
    }
    DaeStructure::new(b.build().expect("well formed"), &derivatives).expect("valid chains")
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 10)]
fn pantelides_dummy_derivatives(bencher: divan::Bencher, n_eqs: usize) {
    bencher.with_inputs(|| pendulums(n_eqs)).bench_refs(|dae| {
        let plan = reduce_index(dae).expect("pendulums reduce");
        assert_eq!(plan.max_differentiations(), 2);
        plan
    });
}

/// A hanging chain of point masses joined by rigid rods (index 3, coupled constraints).
/// Per mass i: x_i'' and y_i'' equations coupling rods i and i+1, and rod i's length constraint.
fn rod_chain(n_eqs: usize) -> DaeStructure {
    let n = (n_eqs / 3) as u32;
    // columns per mass: x, x', x'', y, y', y'', λ (rod tension to the previous mass)
    let v = |i: u32, k: u32| VarIdx::new(7 * i + k);
    let mut b = IncidenceBuilder::new(7 * n as usize);
    let mut derivatives = Vec::new();
    for i in 0..n {
        let mut ex = vec![v(i, 2), v(i, 6), v(i, 0)];
        let mut ey = vec![v(i, 5), v(i, 6), v(i, 3)];
        let mut rod = vec![v(i, 0), v(i, 3)];
        if i > 0 {
            ex.push(v(i - 1, 0));
            ey.push(v(i - 1, 3));
            rod.extend([v(i - 1, 0), v(i - 1, 3)]);
        }
        if i + 1 < n {
            ex.extend([v(i + 1, 6), v(i + 1, 0)]);
            ey.extend([v(i + 1, 6), v(i + 1, 3)]);
        }
        b.add_equation(ex);
        b.add_equation(ey);
        b.add_equation(rod);
        derivatives.extend([
            (v(i, 0), v(i, 1)),
            (v(i, 1), v(i, 2)),
            (v(i, 3), v(i, 4)),
            (v(i, 4), v(i, 5)),
        ]);
    }
    DaeStructure::new(b.build().expect("well formed"), &derivatives).expect("valid chains")
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 5)]
fn rod_chain_reduction(bencher: divan::Bencher, n_eqs: usize) {
    bencher.with_inputs(|| rod_chain(n_eqs)).bench_refs(|dae| {
        let plan = reduce_index(dae).expect("chain reduces");
        assert_eq!(plan.max_differentiations(), 2);
        plan
    });
}
