//! The tape's parameter prefix: parameter-only instructions run once and are skipped while the
//! parameters keep their values. These tests check that skipping can never serve a stale value —
//! a changed parameter is seen by the next residual and Jacobian evaluation, workspaces stay tied
//! to their tape, a parameter that is a Jacobian column is differentiated through the prefix —
//! and that a cached evaluation is bit-identical to a fresh one, on random tapes and on the flash
//! drum of `examples/flash.gpm`.

use gmpc_compiler::ad::SparseJacobian;
use gmpc_compiler::expr::{CmpOp, ExprArena, ExprId, Leaf, ParamId, UnaryOp, VarId};
use gmpc_compiler::tape::{EvalError, SlotKind, SlotLayout, Tape};
use gmpc_compiler::{Library, compile};
use num_dual::Dual64;
use proptest::prelude::*;

/// Slots: x0, x1 (algebraic), p0, p1 (parameters).
fn layout() -> SlotLayout {
    let mut l = SlotLayout::new();
    l.push(Leaf::Var(VarId(0)), SlotKind::Algebraic).unwrap();
    l.push(Leaf::Var(VarId(1)), SlotKind::Algebraic).unwrap();
    l.push(Leaf::Param(ParamId(0)), SlotKind::Parameter)
        .unwrap();
    l.push(Leaf::Param(ParamId(1)), SlotKind::Parameter)
        .unwrap();
    l
}

/// F0 = EXP(p0) · x0 + SIN(p0 · p1),  F1 = x1 − p1² / (1 + p0),  F2 = p0 − 2 p1.
/// ∂F/∂x0 = (e^p0, 0, 0), ∂F/∂x1 = (0, 1, 0),
/// ∂F/∂p0 = (e^p0 x0 + p1 cos(p0 p1), p1² / (1 + p0)², 1),
/// ∂F/∂p1 = (p0 cos(p0 p1), −2 p1 / (1 + p0), −2).
fn model(a: &mut ExprArena) -> Vec<ExprId> {
    let (x0, x1) = (a.var(VarId(0)), a.var(VarId(1)));
    let (p0, p1) = (a.param(ParamId(0)), a.param(ParamId(1)));
    let e = a.exp(p0);
    let ex = a.mul(e, x0);
    let pp = a.mul(p0, p1);
    let s = a.sin(pp);
    let f0 = a.add(ex, s);
    let one = a.constant(1.0);
    let den = a.add(one, p0);
    let sq = a.powi(p1, 2);
    let q = a.div(sq, den);
    let f1 = a.sub(x1, q);
    let two = a.constant(2.0);
    let tp = a.mul(two, p1);
    let f2 = a.sub(p0, tp);
    vec![f0, f1, f2]
}

fn expected(v: &[f64]) -> [f64; 3] {
    let (x0, x1, p0, p1) = (v[0], v[1], v[2], v[3]);
    [
        p0.exp() * x0 + (p0 * p1).sin(),
        x1 - p1 * p1 / (1.0 + p0),
        p0 - 2.0 * p1,
    ]
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-13 * b.abs().max(1.0)
}

#[test]
fn the_parameter_only_instructions_form_the_prefix() {
    let mut a = ExprArena::new();
    let roots = model(&mut a);
    let tape = Tape::compile(&a, &roots, &layout()).unwrap();
    // Parameter-only: EXP(p0), p0·p1, SIN, 1 + p0, p1², the quotient, 2·p1 and all of F2.
    // The rest: EXP(p0)·x0, F0's sum and F1's difference.
    assert_eq!(tape.n_instructions(), 11);
    assert_eq!(tape.n_parameter_instructions(), 8);
}

#[test]
fn a_changed_parameter_is_seen_by_the_next_evaluation() {
    let mut a = ExprArena::new();
    let roots = model(&mut a);
    let tape = Tape::compile(&a, &roots, &layout()).unwrap();
    let mut ws = tape.workspace::<f64>();
    let mut out = [0.0; 3];
    let mut point = [0.3, -1.2, 0.7, 1.9];
    for step in 0..6 {
        tape.eval(&point, &mut ws, &mut out).unwrap();
        for (o, e) in out.iter().zip(expected(&point)) {
            assert!(close(*o, e), "step {step}: {o} vs {e}");
        }
        // A fresh workspace runs every instruction: the cached one must agree bit for bit.
        let mut fresh = [0.0; 3];
        tape.eval(&point, &mut tape.workspace::<f64>(), &mut fresh)
            .unwrap();
        assert_eq!(out.map(f64::to_bits), fresh.map(f64::to_bits));
        // Alternate: move a variable only, then one parameter, then the other, then back.
        match step % 3 {
            0 => point[0] += 0.25,
            1 => point[2] = -point[2] + 0.1,
            _ => point[3] *= 1.0 + f64::EPSILON, // one ulp is a change too
        }
    }
    // -0.0 and 0.0 compare equal but are different bits: treated as a change (harmless).
    point[2] = 0.0;
    tape.eval(&point, &mut ws, &mut out).unwrap();
    point[2] = -0.0;
    tape.eval(&point, &mut ws, &mut out).unwrap();
    assert!(close(out[1], expected(&point)[1]));
}

#[test]
fn modes_and_current_modes_see_a_changed_parameter() {
    // F = IF p0 < 1 THEN 2·p0 ELSE p0² ; the comparison is never cached.
    let mut a = ExprArena::new();
    let p0 = a.param(ParamId(0));
    let one = a.constant(1.0);
    let c = a.compare(CmpOp::Lt, p0, one);
    let two = a.constant(2.0);
    let lin = a.mul(two, p0);
    let sq = a.powi(p0, 2);
    let f = a.select(c, lin, sq);
    let tape = Tape::compile(&a, &[f], &layout()).unwrap();
    assert!(tape.n_parameter_instructions() >= 2);
    let mut ws = tape.workspace::<f64>();
    let mut out = [0.0];
    let mut modes = [false];
    let mut point = [0.0, 0.0, 0.5, 0.0];
    tape.current_modes(&point, &mut ws, &mut modes).unwrap();
    assert_eq!(modes, [true]);
    tape.eval(&point, &mut ws, &mut out).unwrap();
    assert_eq!(out, [1.0]);
    // The mode forces the other branch, whose (cached) value must be for p0 = 0.5.
    tape.eval_with_modes(&point, &[false], &mut ws, &mut out)
        .unwrap();
    assert_eq!(out, [0.25]);
    point[2] = 3.0;
    tape.eval_with_modes(&point, &[true], &mut ws, &mut out)
        .unwrap();
    assert_eq!(out, [6.0]);
    tape.current_modes(&point, &mut ws, &mut modes).unwrap();
    assert_eq!(modes, [false]);
    tape.eval(&point, &mut ws, &mut out).unwrap();
    assert_eq!(out, [9.0]);
}

#[test]
fn two_tapes_keep_their_own_caches_and_refuse_each_others_workspaces() {
    let mut a = ExprArena::new();
    let roots = model(&mut a);
    let l = layout();
    let first = Tape::compile(&a, &roots, &l).unwrap();
    let second = Tape::compile(&a, &roots[1..], &l).unwrap();
    let mut ws1 = first.workspace::<f64>();
    let mut ws2 = second.workspace::<f64>();
    let (mut out1, mut out2) = ([0.0; 3], [0.0; 2]);
    let points = [[0.3, -1.2, 0.7, 1.9], [0.3, -1.2, 2.5, -0.4]];
    for k in 0..4 {
        // The two tapes see different parameters on every call.
        let (p, q) = (&points[k % 2], &points[(k + 1) % 2]);
        first.eval(p, &mut ws1, &mut out1).unwrap();
        second.eval(q, &mut ws2, &mut out2).unwrap();
        for (o, e) in out1.iter().zip(expected(p)) {
            assert!(close(*o, e));
        }
        for (o, e) in out2.iter().zip(&expected(q)[1..]) {
            assert!(close(*o, *e));
        }
    }
    assert_eq!(
        first.eval(&points[0], &mut ws2, &mut out1),
        Err(EvalError::ForeignWorkspace)
    );
    let mut modes = [false; 0];
    assert_eq!(
        second.current_modes(&points[0], &mut ws1, &mut modes),
        Err(EvalError::ForeignWorkspace)
    );
    // A clone of a tape is the same program: its workspaces are interchangeable.
    let copy = first.clone();
    copy.eval(&points[1], &mut ws1, &mut out1).unwrap();
    for (o, e) in out1.iter().zip(expected(&points[1])) {
        assert!(close(*o, e));
    }
}

#[test]
fn jacobians_see_a_changed_parameter_and_differentiate_parameter_columns() {
    let mut a = ExprArena::new();
    let roots = model(&mut a);
    let l = layout();
    let tape = Tape::compile(&a, &roots, &l).unwrap();
    let vars = l.slots_of_kind(&[SlotKind::Algebraic]);
    let all = l.slots_of_kind(&[SlotKind::Algebraic, SlotKind::Parameter]);
    let mut jx = SparseJacobian::<2>::new(&tape, &vars).unwrap();
    let mut jall = SparseJacobian::<2>::new(&tape, &all).unwrap();
    let mut point = [0.3, -1.2, 0.7, 1.9];
    for _ in 0..3 {
        let (x0, p0, p1) = (point[0], point[2], point[3]);
        jx.evaluate(&tape, &point).unwrap();
        jall.evaluate(&tape, &point).unwrap();
        for j in [&jx, &jall] {
            assert!(close(j.get(0, 0), p0.exp()));
            assert_eq!(j.get(1, 1), 1.0);
            for (r, e) in j.residual().iter().zip(expected(&point)) {
                assert!(close(*r, e));
            }
        }
        let c = (p0 * p1).cos();
        assert!(close(jall.get(0, 2), p0.exp() * x0 + p1 * c));
        assert!(close(jall.get(1, 2), p1 * p1 / ((1.0 + p0) * (1.0 + p0))));
        assert_eq!(jall.get(2, 2), 1.0);
        assert!(close(jall.get(0, 3), p0 * c));
        assert!(close(jall.get(1, 3), -2.0 * p1 / (1.0 + p0)));
        assert_eq!(jall.get(2, 3), -2.0);
        point[2] += 0.4;
        point[3] -= 0.3;
    }
}

/// Random tapes over x0, x1, p0, p1: an operation sequence over a pool of earlier values.
fn random_tape(ops: &[(u8, usize, usize, f64)]) -> (Tape, SlotLayout) {
    let mut a = ExprArena::new();
    let l = layout();
    let mut pool = vec![
        a.var(VarId(0)),
        a.var(VarId(1)),
        a.param(ParamId(0)),
        a.param(ParamId(1)),
    ];
    for &(kind, i, j, c) in ops {
        let (x, y) = (pool[i % pool.len()], pool[j % pool.len()]);
        let k = a.constant(c);
        let e = match kind % 8 {
            0 => a.unary([UnaryOp::Exp, UnaryOp::Sin, UnaryOp::Tanh][(i + j) % 3], x),
            1 => a.add(x, y),
            2 => a.sub(k, x),
            3 => a.mul(x, y),
            4 => a.div(x, k),
            5 => a.powi(x, (j % 3) as i32 + 1),
            6 => a.mul(x, k),
            _ => {
                let cond = a.compare(CmpOp::Lt, x, y);
                a.select(cond, x, y)
            }
        };
        pool.push(e);
    }
    let tape = Tape::compile(&a, &pool[4..], &l).unwrap();
    (tape, l)
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

proptest! {
    /// Along a sequence of points that change variables and parameters in turn, a workspace (and
    /// a Jacobian) reused throughout gives the bits a fresh one gives, and Jacobians with
    /// parameter columns match num-dual's directional derivatives.
    #[test]
    fn cached_evaluations_equal_fresh_ones(
        ops in proptest::collection::vec((0u8..8, 0usize..64, 0usize..64, 0.3f64..1.7), 1..30),
        points in proptest::collection::vec(proptest::collection::vec(0.1f64..0.9, 4), 1..6),
        moves in proptest::collection::vec(0usize..3, 6),
    ) {
        let (tape, l) = random_tape(&ops);
        let vars = l.slots_of_kind(&[SlotKind::Algebraic]);
        let all = l.slots_of_kind(&[SlotKind::Algebraic, SlotKind::Parameter]);
        let mut ws = tape.workspace::<f64>();
        let mut jx = SparseJacobian::<2>::new(&tape, &vars).unwrap();
        let mut jall = SparseJacobian::<3>::new(&tape, &all).unwrap();
        let n = tape.n_outputs();
        let (mut out, mut fresh) = (vec![0.0; n], vec![0.0; n]);
        let mut dual_ws = tape.workspace::<Dual64>();
        let mut dual_out = vec![Dual64::from(0.0); n];
        let mut point = points[0].clone();
        for (k, next) in points.iter().enumerate() {
            // Move only the variables, only the parameters, or both.
            match moves[k] {
                0 => point[..2].copy_from_slice(&next[..2]),
                1 => point[2..].copy_from_slice(&next[2..]),
                _ => point.copy_from_slice(next),
            }
            tape.eval(&point, &mut ws, &mut out).unwrap();
            tape.eval(&point, &mut tape.workspace::<f64>(), &mut fresh).unwrap();
            prop_assert!(same_bits(&out, &fresh));
            jx.evaluate(&tape, &point).unwrap();
            let mut fresh_jx = SparseJacobian::<2>::new(&tape, &vars).unwrap();
            fresh_jx.evaluate(&tape, &point).unwrap();
            prop_assert!(same_bits(jx.values(), fresh_jx.values()));
            prop_assert!(same_bits(jx.residual(), &fresh));
            jall.evaluate(&tape, &point).unwrap();
            prop_assert!(same_bits(jall.residual(), &fresh));
            for col in 0..4 {
                let seeded: Vec<Dual64> = point
                    .iter()
                    .enumerate()
                    .map(|(s, &v)| Dual64::new(v, if s == col { 1.0 } else { 0.0 }))
                    .collect();
                tape.eval(&seeded, &mut dual_ws, &mut dual_out).unwrap();
                for (row, d) in dual_out.iter().enumerate() {
                    let sweep = jall.get(row, col);
                    if !sweep.is_finite() || !d.eps.is_finite() {
                        continue;
                    }
                    let scale = d.eps.abs().max(d.re.abs()).max(1.0);
                    prop_assert!(
                        (sweep - d.eps).abs() <= 1e-10 * scale,
                        "row {row} col {col}: sweep {sweep} vs num-dual {}", d.eps
                    );
                }
            }
        }
    }
}

/// The flash drum: a large share of its tape is parameter-only, and a cached evaluation is
/// bit-identical to a fresh one (and sees a changed parameter).
#[test]
fn flash_residuals_are_identical_with_the_prefix_cached() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let library = Library::single("flash.gpm", std::fs::read_to_string(path).unwrap());
    let dae = compile(&library, Some("FlashSLMPC"))
        .unwrap_or_else(|d| panic!("flash.gpm does not compile: {d:?}"))
        .dae;
    let layout = dae.slot_layout();
    let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
    let tape = Tape::compile(&dae.arena, &roots, &layout).unwrap();
    let prefix = tape.n_parameter_instructions();
    assert!(
        prefix > 0,
        "no parameter-only instruction in the flash tape of {}",
        tape.n_instructions()
    );
    let mut point = gmpc_compiler::linearize::guess_point(&dae, &layout, 0.0);
    let mut ws = tape.workspace::<f64>();
    let n = tape.n_outputs();
    let (mut out, mut fresh) = (vec![0.0; n], vec![0.0; n]);
    let parameters = layout.slots_of_kind(&[SlotKind::Parameter]);
    for round in 0..3 {
        tape.eval(&point, &mut ws, &mut out).unwrap();
        tape.eval(&point, &mut tape.workspace::<f64>(), &mut fresh)
            .unwrap();
        assert!(same_bits(&out, &fresh), "round {round}");
        // Perturb every parameter (a change a cached prefix must see).
        for s in &parameters {
            point[s.index()] *= 1.0 + 1e-3;
        }
    }
}
