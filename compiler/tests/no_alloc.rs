//! Evaluation allocates nothing: residuals (f64), directional derivatives (Dual64) and full
//! sparse Jacobians (DualSVec64<K>) are run under a counting global allocator after the
//! workspaces are prepared. This file holds a single test so no other test thread allocates
//! while the count is taken.
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use std::alloc::System;

use gmpc_compiler::ad::SparseJacobian;
use gmpc_compiler::expr::{CmpOp, ExprArena, Leaf, VarId};
use gmpc_compiler::tape::{SlotKind, SlotLayout, Tape};
use num_dual::Dual64;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn evaluation_and_jacobians_do_not_allocate() {
    // $x_i = x_{i-1} - 2 x_i + x_{i+1} + IF x_i > 1 THEN EXP(-1/x_i) ELSE x_i^2
    let n = 200u32;
    let mut a = ExprArena::new();
    let mut layout = SlotLayout::new();
    for i in 0..n {
        layout
            .push(Leaf::Der(VarId(i)), SlotKind::Derivative)
            .unwrap();
    }
    for i in 0..n {
        layout.push(Leaf::Var(VarId(i)), SlotKind::State).unwrap();
    }
    let residuals: Vec<_> = (0..n)
        .map(|i| {
            let xi = a.var(VarId(i));
            let left = a.var(VarId(i.saturating_sub(1)));
            let right = a.var(VarId((i + 1).min(n - 1)));
            let two = a.constant(2.0);
            let one = a.constant(1.0);
            let m = a.mul(two, xi);
            let lap = a.sub(left, m);
            let lap = a.add(lap, right);
            let q = a.div(one, xi);
            let nq = a.neg(q);
            let ex = a.exp(nq);
            let sq = a.powi(xi, 2);
            let c = a.compare(CmpOp::Gt, xi, one);
            let src = a.select(c, ex, sq);
            let rhs = a.add(lap, src);
            let d = a.der(VarId(i));
            a.sub(d, rhs)
        })
        .collect();
    let tape = Tape::compile(&a, &residuals, &layout).unwrap();
    let values: Vec<f64> = (0..2 * n).map(|k| 0.5 + 0.01 * f64::from(k)).collect();
    let dual_values: Vec<Dual64> = values.iter().map(|&v| Dual64::new(v, 1.0)).collect();
    let mut ws = tape.workspace::<f64>();
    let mut dual_ws = tape.workspace::<Dual64>();
    let mut out = vec![0.0; tape.n_outputs()];
    let mut dual_out = vec![Dual64::from(0.0); tape.n_outputs()];
    let states = layout.slots_of_kind(&[SlotKind::State]);
    let mut jac = SparseJacobian::<4>::new(&tape, &states).unwrap();
    let mut csr = vec![0.0; jac.pattern().nnz()];
    let mut modes = vec![false; tape.conditions().len()];

    let region = Region::new(GLOBAL);
    for _ in 0..3 {
        tape.eval(&values, &mut ws, &mut out).unwrap();
        tape.eval(&dual_values, &mut dual_ws, &mut dual_out)
            .unwrap();
        jac.evaluate(&tape, &values).unwrap();
        assert!(jac.csr_values(&mut csr));
        tape.current_modes(&values, &mut ws, &mut modes).unwrap();
        tape.eval_with_modes(&values, &modes, &mut ws, &mut out)
            .unwrap();
        jac.evaluate_with_modes(&tape, &values, &modes).unwrap();
    }
    let stats = region.change();
    assert_eq!(stats.allocations, 0, "{stats:?}");
    assert_eq!(stats.reallocations, 0, "{stats:?}");
    // The work was real: a tridiagonal pattern, three colours, one pass with K = 4.
    assert_eq!(jac.pattern().nnz(), 3 * n as usize - 2);
    assert_eq!(jac.coloring().n_colors(), 3);
    assert_eq!(jac.n_passes(), 1);
    assert!(out.iter().all(|r| r.is_finite()) && dual_out.iter().all(|r| r.eps.is_finite()));
    assert_eq!(modes.len(), n as usize);
    assert!(modes.iter().all(|&m| m), "every state value exceeds 1 here");
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    evaluation_and_jacobians_do_not_allocate();
    println!("no_alloc.rs: evaluation_and_jacobians_do_not_allocate ok");
}
