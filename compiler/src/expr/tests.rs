use super::*;

fn x(i: u32) -> Leaf {
    Leaf::Var(VarId(i))
}

fn names(l: Leaf, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
    match l {
        Leaf::Var(v) => write!(f, "x{}", v.0),
        Leaf::Der(v) => write!(f, "$x{}", v.0),
        Leaf::Param(p) => write!(f, "p{}", p.0),
        Leaf::Time => f.write_str("TIME"),
    }
}

#[test]
fn identical_nodes_are_stored_once() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let s1 = a.add(x0, x1);
    let n = a.len();
    let again = a.add(x0, x1);
    assert_eq!(again, s1);
    assert_eq!(a.len(), n);
}

#[test]
fn constants_fold_and_identities_apply() {
    let mut a = ExprArena::new();
    let two = a.constant(2.0);
    let three = a.constant(3.0);
    let six = a.mul(two, three);
    assert_eq!(a.as_constant(six), Some(6.0));
    let x0 = a.var(VarId(0));
    let zero = a.constant(0.0);
    let one = a.constant(1.0);
    assert_eq!(a.add(x0, zero), x0);
    assert_eq!(a.mul(one, x0), x0);
    assert_eq!(a.mul(x0, zero), zero);
    assert_eq!(a.sub(x0, x0), zero);
    let n = a.neg(x0);
    assert_eq!(a.neg(n), x0);
    let p = a.pow(x0, three);
    assert_eq!(a.node(p), Node::PowI(x0, 3));
    // Division by a literal zero is kept for the flattener to diagnose.
    let bad = a.div(one, zero);
    assert_eq!(a.node(bad), Node::Binary(BinaryOp::Div, one, zero));
    let minus_one = a.constant(-1.0);
    let l = a.ln(minus_one);
    assert!(matches!(a.node(l), Node::Unary(UnaryOp::Ln, _)));
}

#[test]
fn conditions_fold() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let one = a.constant(1.0);
    let two = a.constant(2.0);
    let t = a.compare(CmpOp::Lt, one, two);
    assert_eq!(a.as_bool(t), Some(true));
    assert_eq!(a.select(t, x0, one), x0);
    let c = a.compare(CmpOp::Gt, x0, one);
    let f = a.not(t);
    assert_eq!(a.and(c, f), f);
    assert_eq!(a.or(c, f), c);
    let nc = a.not(c);
    assert_eq!(a.not(nc), c);
}

#[test]
fn reference_evaluator_matches_hand_values() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    // EXP(x0) * x1^2 - SQRT(x1) / LOG10(x0 + 9)
    let e0 = a.exp(x0);
    let sq = a.powi(x1, 2);
    let t1 = a.mul(e0, sq);
    let r = a.sqrt(x1);
    let nine = a.constant(9.0);
    let s = a.add(x0, nine);
    let lg = a.unary(UnaryOp::Log10, s);
    let t2 = a.div(r, lg);
    let e = a.sub(t1, t2);
    let v = a.eval_f64(e, &mut |l| if l == x(0) { 1.0 } else { 4.0 });
    let expected = 1f64.exp() * 16.0 - 2.0 / 10f64.log10();
    assert!((v - expected).abs() < 1e-12, "{v} vs {expected}");
    // IF x0 > 0 AND NOT x1 < 3 THEN MAX(x0, x1) ELSE SGN(x0 - x1)
    let zero = a.constant(0.0);
    let three = a.constant(3.0);
    let c1 = a.compare(CmpOp::Gt, x0, zero);
    let c2 = a.compare(CmpOp::Lt, x1, three);
    let nc2 = a.not(c2);
    let c = a.and(c1, nc2);
    let m = a.max(x0, x1);
    let d = a.sub(x0, x1);
    let sg = a.unary(UnaryOp::Sgn, d);
    let sel = a.select(c, m, sg);
    assert_eq!(
        a.eval_f64(sel, &mut |l| if l == x(0) { 1.0 } else { 4.0 }),
        4.0
    );
    assert_eq!(
        a.eval_f64(sel, &mut |l| if l == x(0) { 1.0 } else { 2.0 }),
        -1.0
    );
}

#[test]
fn display_brackets_only_where_needed() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let p = a.param(ParamId(0));
    let s = a.add(x0, x1);
    let m = a.mul(s, p);
    let d = a.sub(x0, s);
    let e = a.div(m, d);
    let e = a.exp(e);
    let shown = format!("{}", a.display(e, names));
    assert_eq!(shown, "EXP((x0 + x1) * p0 / (x0 - (x0 + x1)))");
    let n = a.neg(x1);
    let q = a.powi(n, -2);
    assert_eq!(format!("{}", a.display(q, names)), "(-x1)^(-2)");
    let one = a.constant(1.0);
    let c = a.compare(CmpOp::Ge, x0, one);
    let sel = a.select(c, x0, one);
    let tot = a.add(sel, x1);
    assert_eq!(
        format!("{}", a.display(tot, names)),
        "(IF x0 >= 1 THEN x0 ELSE 1) + x1"
    );
}

#[test]
fn deep_sums_do_not_overflow_the_stack() {
    let mut a = ExprArena::new();
    let terms: Vec<ExprId> = (0..200_000).map(|i| a.var(VarId(i))).collect();
    let s = a.sum(terms);
    let text = format!("{}", a.display(s, names));
    assert!(text.starts_with("x0 + x1 + x2"));
    assert_eq!(a.leaves(&[s]).len(), 200_000);
    let d = a.partial(s, x(7));
    assert_eq!(a.as_constant(d), Some(1.0));
}

/// Central difference of the reference evaluator in the direction of one leaf.
fn central_difference(a: &ExprArena, e: ExprId, wrt: Leaf, at: &dyn Fn(Leaf) -> f64) -> f64 {
    let h = 1e-6;
    let f = |shift: f64| a.eval_f64(e, &mut |l| at(l) + if l == wrt { shift } else { 0.0 });
    (f(h) - f(-h)) / (2.0 * h)
}

#[test]
fn partial_derivatives_match_finite_differences() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let ops = [
        UnaryOp::Exp,
        UnaryOp::Ln,
        UnaryOp::Log10,
        UnaryOp::Sqrt,
        UnaryOp::Abs,
        UnaryOp::Sin,
        UnaryOp::Cos,
        UnaryOp::Tan,
        UnaryOp::Tanh,
        UnaryOp::Asin,
        UnaryOp::Acos,
        UnaryOp::Atan,
        UnaryOp::Sinh,
        UnaryOp::Cosh,
    ];
    let at = |l: Leaf| if l == x(0) { 0.3 } else { 0.7 };
    for op in ops {
        let prod = a.mul(x0, x1);
        let e = a.unary(op, prod);
        let pw = a.pow(x1, x0);
        let e = a.add(e, pw);
        let q = a.div(e, x1);
        let mn = a.min(q, x0);
        let e = a.add(q, mn);
        for wrt in [x(0), x(1)] {
            let d = a.partial(e, wrt);
            let exact = a.eval_f64(d, &mut |l| at(l));
            let fd = central_difference(&a, e, wrt, &at);
            assert!(
                (exact - fd).abs() <= 1e-7 * (1.0 + fd.abs()),
                "{op:?} d/d{wrt:?}: {exact} vs {fd}"
            );
        }
    }
}

#[test]
fn time_derivative_maps_variables_to_derivatives() {
    let mut a = ExprArena::new();
    // d/dt (x0^2 + p0 * TIME) = 2 x0 $x0 + p0
    let x0 = a.var(VarId(0));
    let p = a.param(ParamId(0));
    let t = a.time();
    let sq = a.powi(x0, 2);
    let pt = a.mul(p, t);
    let e = a.add(sq, pt);
    let d = a.time_derivative(e, &mut |_| None).expect("no $ in e");
    let v = a.eval_f64(d, &mut |l| match l {
        Leaf::Var(_) => 3.0,
        Leaf::Der(_) => 5.0,
        Leaf::Param(_) => 7.0,
        Leaf::Time => 11.0,
    });
    assert_eq!(v, 2.0 * 3.0 * 5.0 + 7.0);
    // A derivative inside needs a second-derivative variable.
    let dx = a.der(VarId(0));
    let e2 = a.mul(dx, x0);
    assert_eq!(
        a.time_derivative(e2, &mut |_| None),
        Err(TimeDerivativeError::SecondDerivative(VarId(0)))
    );
    let dd = a.var(VarId(9));
    let d2 = a
        .time_derivative(e2, &mut |v| (v == VarId(0)).then_some(dd))
        .expect("second derivative supplied");
    let leaves = a.leaves(&[d2]);
    assert_eq!(leaves, vec![x(0), x(9), Leaf::Der(VarId(0))]);
}

#[test]
fn switching_functions_are_the_compared_differences() {
    let mut a = ExprArena::new();
    let x0 = a.var(VarId(0));
    let x1 = a.var(VarId(1));
    let one = a.constant(1.0);
    let c1 = a.compare(CmpOp::Gt, x0, one);
    let c2 = a.compare(CmpOp::Le, x1, x0);
    let c = a.or(c1, c2);
    let s = a.select(c, x0, x1);
    let e = a.add(s, x1);
    let g = a.switching_functions(&[e]);
    let shown: Vec<String> = g.iter().map(|&g| a.display(g, names).to_string()).collect();
    assert_eq!(shown, ["x0 - 1", "x1 - x0"]);
    assert!(a.switching_functions(&[x0]).is_empty());
}
