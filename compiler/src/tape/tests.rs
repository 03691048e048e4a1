use num_dual::Dual64;

use super::*;
use crate::expr::{ParamId, VarId};

fn layout(n_vars: u32) -> SlotLayout {
    let mut l = SlotLayout::new();
    for i in 0..n_vars {
        l.push(Leaf::Var(VarId(i)), SlotKind::Algebraic).unwrap();
    }
    l.push(Leaf::Der(VarId(0)), SlotKind::Derivative).unwrap();
    l.push(Leaf::Param(ParamId(0)), SlotKind::Parameter)
        .unwrap();
    l.push(Leaf::Time, SlotKind::Time).unwrap();
    l
}

/// Residuals covering every instruction kind, with their hand-computed values at
/// x0 = 0.5, x1 = 2, $x0 = -1, p0 = 3, t = 0.25.
fn residuals(a: &mut ExprArena) -> (Vec<ExprId>, Vec<f64>) {
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let dx0 = a.der(VarId(0));
    let p = a.param(ParamId(0));
    let t = a.time();
    let two = a.constant(2.0);
    let half = a.constant(0.5);
    let mut roots = Vec::new();
    let mut values = Vec::new();
    // $x0 - p0 * x0 + 2  = -1 - 1.5 + 2
    let px = a.mul(p, x0);
    let r = a.sub(dx0, px);
    roots.push(a.add(r, two));
    values.push(-0.5);
    // 2 / x1 - x1 / 2 + x1^0.5 + x1^x0
    let q1 = a.div(two, x1);
    let q2 = a.div(x1, two);
    let s = a.sub(q1, q2);
    let rt = a.pow(x1, half);
    let s = a.add(s, rt);
    let pw = a.pow(x1, x0);
    roots.push(a.add(s, pw));
    values.push(2.0 * 2f64.sqrt()); // 2/2 - 2/2 + 2^0.5 + 2^0.5
    // 2 - EXP(TIME) * LOG(x1) + ABS(-x1) + SGN($x0)
    let e = a.exp(t);
    let l = a.ln(x1);
    let el = a.mul(e, l);
    let s = a.sub(two, el);
    let nx = a.neg(x1);
    let ab = a.unary(UnaryOp::Abs, nx);
    let s = a.add(s, ab);
    let sg = a.unary(UnaryOp::Sgn, dx0);
    roots.push(a.add(s, sg));
    values.push(2.0 - 0.25f64.exp() * 2f64.ln() + 2.0 - 1.0);
    // IF (x0 < x1 AND NOT TIME > 1) OR p0 == 0 THEN MIN(x0, x1)^3 ELSE MAX(x0, x1)
    let c1 = a.compare(CmpOp::Lt, x0, x1);
    let one = a.constant(1.0);
    let c2 = a.compare(CmpOp::Gt, t, one);
    let nc2 = a.not(c2);
    let c12 = a.and(c1, nc2);
    let zero = a.constant(0.0);
    let c3 = a.compare(CmpOp::Eq, p, zero);
    let c = a.or(c12, c3);
    let mn = a.min(x0, x1);
    let m3 = a.powi(mn, 3);
    let mx = a.max(x0, x1);
    roots.push(a.select(c, m3, mx));
    values.push(0.125);
    (roots, values)
}

const POINT: [f64; 5] = [0.5, 2.0, -1.0, 3.0, 0.25];

#[test]
fn f64_evaluation_matches_hand_computed_values() {
    let mut a = ExprArena::new();
    let (roots, expected) = residuals(&mut a);
    let tape = Tape::compile(&a, &roots, &layout(2)).unwrap();
    let mut ws = tape.workspace::<f64>();
    let mut out = vec![0.0; roots.len()];
    tape.eval(&POINT, &mut ws, &mut out).unwrap();
    for (i, (got, want)) in out.iter().zip(&expected).enumerate() {
        assert!((got - want).abs() < 1e-14, "residual {i}: {got} vs {want}");
    }
    // Evaluating again with the same workspace gives the same values.
    let mut again = vec![0.0; roots.len()];
    tape.eval(&POINT, &mut ws, &mut again).unwrap();
    assert_eq!(out, again);
}

#[test]
fn a_subset_tape_evaluates_only_its_residuals() {
    let mut a = ExprArena::new();
    let (roots, expected) = residuals(&mut a);
    let block = [roots[3], roots[1]];
    let tape = Tape::compile(&a, &block, &layout(2)).unwrap();
    let mut ws = tape.workspace::<f64>();
    let mut out = [0.0; 2];
    tape.eval(&POINT, &mut ws, &mut out).unwrap();
    assert!((out[0] - expected[3]).abs() < 1e-14);
    assert!((out[1] - expected[1]).abs() < 1e-14);
}

#[test]
fn dual_evaluation_gives_the_directional_derivative() {
    let mut a = ExprArena::new();
    let (roots, _) = residuals(&mut a);
    let layout = layout(2);
    let tape = Tape::compile(&a, &roots, &layout).unwrap();
    let mut ws = tape.workspace::<Dual64>();
    let direction = [0.3, -0.7, 0.2, 0.1, 0.4];
    let seeded: Vec<Dual64> = POINT
        .iter()
        .zip(&direction)
        .map(|(&x, &v)| Dual64::new(x, v))
        .collect();
    let mut out = vec![Dual64::from(0.0); roots.len()];
    tape.eval(&seeded, &mut ws, &mut out).unwrap();
    for (i, &root) in roots.iter().enumerate() {
        let h = 1e-6;
        let f = |s: f64| {
            a.eval_f64(root, &mut |l| {
                let k = layout.slot(l).unwrap().index();
                POINT[k] + s * direction[k]
            })
        };
        let fd = (f(h) - f(-h)) / (2.0 * h);
        assert!(
            (out[i].eps - fd).abs() < 1e-7 * (1.0 + fd.abs()),
            "residual {i}: {} vs {fd}",
            out[i].eps
        );
    }
}

#[test]
fn bad_input_is_reported() {
    let mut a = ExprArena::new();
    let (roots, _) = residuals(&mut a);
    let x5 = a.var(VarId(5));
    assert_eq!(
        Tape::compile(&a, &[x5], &layout(2)).unwrap_err(),
        TapeError::UnmappedLeaf(Leaf::Var(VarId(5)))
    );
    assert_eq!(
        Tape::compile(&a, &[ExprId(1_000_000)], &layout(2)).unwrap_err(),
        TapeError::BadRoot(1_000_000)
    );
    let tape = Tape::compile(&a, &roots, &layout(2)).unwrap();
    let other = Tape::compile(&a, &roots, &layout(2)).unwrap();
    let mut ws = tape.workspace::<f64>();
    let mut out = vec![0.0; roots.len()];
    assert!(matches!(
        tape.eval(&POINT[..4], &mut ws, &mut out),
        Err(EvalError::Inputs {
            expected: 5,
            got: 4
        })
    ));
    assert!(matches!(
        tape.eval(&POINT, &mut ws, &mut out[..1]),
        Err(EvalError::Outputs { .. })
    ));
    let mut foreign = other.workspace::<f64>();
    assert_eq!(
        tape.eval(&POINT, &mut foreign, &mut out),
        Err(EvalError::ForeignWorkspace)
    );
    let mut l = layout(2);
    assert!(l.push(Leaf::Time, SlotKind::Time).is_err());
}

#[test]
fn a_reused_compiler_builds_independent_block_tapes() {
    let mut a = ExprArena::new();
    let (roots, expected) = residuals(&mut a);
    let x9 = a.var(VarId(9));
    let layout = layout(2);
    let mut compiler = TapeCompiler::new(&a, &layout);
    // A failed compilation leaves the compiler usable.
    assert_eq!(
        compiler.compile(&[roots[0], x9]).unwrap_err(),
        TapeError::UnmappedLeaf(Leaf::Var(VarId(9)))
    );
    for (i, &root) in roots.iter().enumerate() {
        let tape = compiler.compile(&[root]).unwrap();
        let mut ws = tape.workspace::<f64>();
        let mut out = [0.0];
        tape.eval(&POINT, &mut ws, &mut out).unwrap();
        assert!((out[0] - expected[i]).abs() < 1e-14, "block {i}");
    }
    // Register reuse keeps the file smaller than one register per SSA value on a long chain.
    let x0 = a.var(VarId(0));
    let mut chain = x0;
    for _ in 0..100 {
        let e = a.exp(chain);
        chain = a.sin(e);
    }
    let tape = Tape::compile(&a, &[chain], &layout).unwrap();
    assert!(tape.n_registers() < 5, "{} registers", tape.n_registers());
    let mut ws = tape.workspace::<f64>();
    let mut out = [0.0];
    tape.eval(&POINT, &mut ws, &mut out).unwrap();
    let reference = a.eval_f64(chain, &mut |l| POINT[layout.slot(l).unwrap().index()]);
    assert_eq!(out[0], reference);
}

#[test]
fn modes_fix_the_branches() {
    let mut a = ExprArena::new();
    // r = IF x0 < x1 THEN x0^2 ELSE 3 * x1, with a second, independent condition TIME > 1.
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let t = a.time();
    let one = a.constant(1.0);
    let three = a.constant(3.0);
    let c = a.compare(CmpOp::Lt, x0, x1);
    let sq = a.powi(x0, 2);
    let lin = a.mul(three, x1);
    let r0 = a.select(c, sq, lin);
    let late = a.compare(CmpOp::Gt, t, one);
    let r1 = a.select(late, x0, x1);
    let layout = layout(2);
    let tape = Tape::compile(&a, &[r0, r1], &layout).unwrap();
    assert_eq!(tape.conditions(), &[c, late]);
    let mut ws = tape.workspace::<f64>();
    let mut modes = [false; 2];
    tape.current_modes(&POINT, &mut ws, &mut modes).unwrap();
    assert_eq!(modes, [true, false]); // 0.5 < 2, TIME = 0.25
    let mut out = [0.0; 2];
    tape.eval_with_modes(&POINT, &modes, &mut ws, &mut out)
        .unwrap();
    assert_eq!(out, [0.25, 2.0]);
    tape.eval_with_modes(&POINT, &[false, true], &mut ws, &mut out)
        .unwrap();
    assert_eq!(out, [6.0, 0.5]);
    // Duals follow the fixed branch too.
    let mut dws = tape.workspace::<Dual64>();
    let seeded: Vec<Dual64> = POINT.iter().map(|&x| Dual64::new(x, 1.0)).collect();
    let mut dout = [Dual64::from(0.0); 2];
    tape.eval_with_modes(&seeded, &[false, true], &mut dws, &mut dout)
        .unwrap();
    assert_eq!((dout[0].eps, dout[1].eps), (3.0, 1.0));
    assert_eq!(
        tape.eval_with_modes(&POINT, &[true], &mut ws, &mut out),
        Err(EvalError::Modes {
            expected: 2,
            got: 1
        })
    );
}
