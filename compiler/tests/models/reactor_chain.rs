//! The reactor-chain model shared by the linearisation bench and the allocation test: 10 states
//! and 50 algebraic variables at `n = 10`, an algebraic loop per unit (included by `#[path]`).

use gmpc_compiler::expr::{ExprArena, ExprId, Leaf, VarId};
use gmpc_compiler::linearize::Output;
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout};

/// A chain of `n` reactors, one state and five algebraic variables each (k, r, T, w, s), with an
/// algebraic loop T ↔ k ↔ r per unit; inputs: the feed concentration and each unit's coolant
/// temperature. Returns (arena, residuals, layout, inputs, outputs, point with guesses).
pub fn reactor_chain(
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
