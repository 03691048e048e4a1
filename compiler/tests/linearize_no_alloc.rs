//! `Linearizer::at` allocates nothing: after preparation, re-linearisations at several points,
//! including ones that need Newton iterations for (x', z), run under a counting global allocator.
//! This file holds a single test so no other test thread allocates while the count is taken.

use std::alloc::System;

use gmpc_compiler::expr::{ExprArena, ExprId, Leaf, VarId};
use gmpc_compiler::linearize::{LinearizeOptions, Linearizer, LinearizerSpec, Output};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// A chain of `n` reactors, one state and five algebraic variables each (k, r, T, w, s), with an
/// algebraic loop T ↔ k ↔ r per unit; inputs: the feed concentration and each unit's coolant
/// temperature. Returns (arena, residuals, layout, inputs, outputs, point with guesses).
fn reactor_chain(
    n: u32,
) -> (
    ExprArena,
    Vec<ExprId>,
    SlotLayout,
    Vec<SlotId>,
    Vec<Output>,
    Vec<f64>,
) {
    let mut a = ExprArena::new();
    let mut layout = SlotLayout::new();
    let mut next = 0u32;
    let mut fresh = |layout: &mut SlotLayout, kind: SlotKind| {
        let v = VarId(next);
        next += 1;
        if kind == SlotKind::State {
            layout.push(Leaf::Der(v), SlotKind::Derivative).unwrap();
        }
        layout.push(Leaf::Var(v), kind).unwrap();
        v
    };
    let feed = fresh(&mut layout, SlotKind::Input);
    let mut inputs = vec![layout.slot(Leaf::Var(feed)).unwrap()];
    let mut guesses = vec![(Leaf::Var(feed), 2.0)];
    let mut residuals = Vec::new();
    let mut upstream_c = a.var(feed);
    let mut upstream_t = a.constant(350.0);
    let mut upstream_s = a.constant(0.0);
    let mut last = (feed, feed);
    for _ in 0..n {
        let c = fresh(&mut layout, SlotKind::State);
        let [k, r, t, w, s] = [(); 5].map(|_| fresh(&mut layout, SlotKind::Algebraic));
        let tc = fresh(&mut layout, SlotKind::Input);
        inputs.push(layout.slot(Leaf::Var(tc)).unwrap());
        guesses.extend([
            (Leaf::Var(c), 1.0),
            (Leaf::Var(tc), 340.0),
            (Leaf::Var(t), 350.0),
            (Leaf::Var(k), 0.5),
            (Leaf::Var(r), 0.5),
            (Leaf::Var(w), 1.0),
            (Leaf::Var(s), 1.0),
        ]);
        let (ce, ke, re, te, we, se, tce) = (
            a.var(c),
            a.var(k),
            a.var(r),
            a.var(t),
            a.var(w),
            a.var(s),
            a.var(tc),
        );
        // $c = (c_up − c) − r + 0.01 s_up
        let d = a.sub(upstream_c, ce);
        let d = a.sub(d, re);
        let centi = a.constant(0.01);
        let fs = a.mul(centi, upstream_s);
        let rhs = a.add(d, fs);
        let dc = a.der(c);
        residuals.push(a.sub(dc, rhs));
        // k = 1e6 EXP(−5000 / T)
        let e = a.constant(5000.0);
        let q = a.div(e, te);
        let nq = a.neg(q);
        let ex = a.exp(nq);
        let k0 = a.constant(1e6);
        let arr = a.mul(k0, ex);
        residuals.push(a.sub(ke, arr));
        // r = k c
        let kc = a.mul(ke, ce);
        residuals.push(a.sub(re, kc));
        // T = T_up + 10 r − 0.5 (T − T_c)
        let beta = a.constant(10.0);
        let heat = a.mul(beta, re);
        let gamma = a.constant(0.5);
        let dtc = a.sub(te, tce);
        let cool = a.mul(gamma, dtc);
        let rhs = a.add(upstream_t, heat);
        let rhs = a.sub(rhs, cool);
        residuals.push(a.sub(te, rhs));
        // w = c T / 300
        let ct = a.mul(ce, te);
        let scale = a.constant(1.0 / 300.0);
        let rhs = a.mul(ct, scale);
        residuals.push(a.sub(we, rhs));
        // s = SQRT(w) + 0.1 r
        let sq = a.sqrt(we);
        let tenth = a.constant(0.1);
        let rt = a.mul(tenth, re);
        let rhs = a.add(sq, rt);
        residuals.push(a.sub(se, rhs));
        upstream_c = ce;
        upstream_t = te;
        upstream_s = se;
        last = (c, t);
    }
    let outputs = vec![
        Output::Slot(layout.slot(Leaf::Var(last.0)).unwrap()),
        Output::Slot(layout.slot(Leaf::Var(last.1)).unwrap()),
    ];
    let mut point = vec![0.0; layout.len()];
    for (leaf, v) in guesses {
        point[layout.slot(leaf).unwrap().index()] = v;
    }
    (a, residuals, layout, inputs, outputs, point)
}

#[test]
fn relinearisation_does_not_allocate() {
    let (arena, residuals, layout, inputs, outputs, guess) = reactor_chain(10);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut lin = Linearizer::new(LinearizerSpec {
        residuals: &tape,
        layout: &layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: LinearizeOptions::default(),
    })
    .unwrap();
    // Prepare the points outside the counted region: a consistent one and shifted states.
    lin.at(&guess).unwrap();
    let consistent = lin.consistent_point().to_vec();
    let states: Vec<usize> = lin.states().map(|(x, _)| x.index()).collect();
    let inputs_idx: Vec<usize> = inputs.iter().map(|u| u.index()).collect();
    // Shifted states, then pseudo-random states (±10 %) and inputs (±5 K on the coolants), so
    // that the pivot sequence of the LU can change between calls.
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut shifted: Vec<Vec<f64>> = (1..4)
        .map(|k| {
            let mut p = consistent.clone();
            for &x in &states {
                p[x] *= 1.0 + 0.02 * f64::from(k);
            }
            p
        })
        .collect();
    for _ in 0..20 {
        let mut p = consistent.clone();
        for &x in &states {
            p[x] *= 0.9 + 0.2 * uniform();
        }
        for &u in &inputs_idx[1..] {
            p[u] += 10.0 * uniform() - 5.0;
        }
        shifted.push(p);
    }
    let mut newton = 0;
    let mut a00 = Vec::with_capacity(32);

    let region = Region::new(GLOBAL);
    for p in shifted.iter().chain([&consistent, &guess]) {
        let model = lin.at(p).unwrap();
        a00.push(model.a[(0, 0)]);
        newton += lin.newton_iterations();
    }
    let stats = region.change();
    assert_eq!(stats.allocations, 0, "{stats:?}");
    assert_eq!(stats.reallocations, 0, "{stats:?}");
    // The work was real: Newton ran at the shifted points and the models differ.
    assert!(newton >= 3, "{newton} Newton iterations");
    assert_eq!(lin.model().n_states(), 10);
    assert!(
        a00.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-6),
        "{a00:?}"
    );
    assert!(a00.iter().all(|v| v.is_finite() && *v < 0.0));
}
