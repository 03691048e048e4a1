//! Sparse AD Jacobians against central finite differences of the same residual, on the CSTR of
//! mpc.md §5.2 (also against its published linearisation) and on a stiff nonlinear DAE with
//! algebraic loops, plus colouring validity on random patterns.

use gmpc_compiler::ad::{SparseJacobian, SparsityPattern, color_columns};
use gmpc_compiler::expr::{CmpOp, ExprArena, ExprId, Leaf, UnaryOp, VarId};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use proptest::prelude::*;

/// A model built with the builder API: residuals, layout and a point away from branch switches.
struct Model {
    arena: ExprArena,
    residuals: Vec<ExprId>,
    layout: SlotLayout,
    point: Vec<f64>,
}

fn slot_of(layout: &SlotLayout, leaf: Leaf) -> usize {
    layout.slot(leaf).expect("leaf has a slot").index()
}

/// Compares every column of the sparse Jacobian with central differences of the f64 tape, and
/// checks that entries outside the pattern are zero in the finite-difference Jacobian too.
fn check_against_finite_differences<const K: usize>(model: &Model, wrt: &[SlotId]) -> usize {
    let tape = Tape::compile(&model.arena, &model.residuals, &model.layout).unwrap();
    let mut jac = SparseJacobian::<K>::new(&tape, wrt).unwrap();
    jac.evaluate(&tape, &model.point).unwrap();
    let mut ws = tape.workspace::<f64>();
    let n = tape.n_outputs();
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
    let mut x = model.point.clone();
    for (j, s) in wrt.iter().enumerate() {
        let s = s.index();
        let h: f64 = 1e-6 * model.point[s].abs().max(1e-2);
        x[s] = model.point[s] + h;
        tape.eval(&x, &mut ws, &mut plus).unwrap();
        x[s] = model.point[s] - h;
        tape.eval(&x, &mut ws, &mut minus).unwrap();
        x[s] = model.point[s];
        for i in 0..n {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            let ad = jac.get(i, j);
            let scale = fd.abs().max(ad.abs()).max(1e-3);
            assert!(
                (ad - fd).abs() <= 1e-7 * scale,
                "d residual {i} / d slot {s}: AD {ad} vs FD {fd}"
            );
        }
    }
    // The residual from the first pass equals the plain evaluation.
    let mut r = vec![0.0; n];
    tape.eval(&model.point, &mut ws, &mut r).unwrap();
    assert_eq!(jac.residual(), &r[..]);
    assert!(jac.coloring().is_valid_for(jac.pattern()));
    jac.n_passes()
}

/// The CSTR of mpc.md §5.2 as a semi-explicit DAE with the reaction rate as algebraic variable:
/// x = (C_A, T), z = r, u = (C_Af, T_f, T_c).
fn cstr() -> Model {
    let mut a = ExprArena::new();
    let v = |i| VarId(i);
    let (ca, t, r, caf, tf, tc) = (v(0), v(1), v(2), v(3), v(4), v(5));
    let mut layout = SlotLayout::new();
    layout.push(Leaf::Der(ca), SlotKind::Derivative).unwrap();
    layout.push(Leaf::Der(t), SlotKind::Derivative).unwrap();
    layout.push(Leaf::Var(ca), SlotKind::State).unwrap();
    layout.push(Leaf::Var(t), SlotKind::State).unwrap();
    layout.push(Leaf::Var(r), SlotKind::Algebraic).unwrap();
    for u in [caf, tf, tc] {
        layout.push(Leaf::Var(u), SlotKind::Input).unwrap();
    }
    let (e_ca, e_t, e_r) = (a.var(ca), a.var(t), a.var(r));
    let (e_caf, e_tf, e_tc) = (a.var(caf), a.var(tf), a.var(tc));
    let f_v = a.constant(1.0);
    let ua = a.constant(0.3);
    let dh = a.constant(-11.92);
    let e_over_r = a.constant(5963.6);
    let k0 = a.constant(34_930_800.0);
    // $C_A = F/V (C_Af - C_A) - r
    let d = a.sub(e_caf, e_ca);
    let inflow = a.mul(f_v, d);
    let rhs = a.sub(inflow, e_r);
    let dca = a.der(ca);
    let f1 = a.sub(dca, rhs);
    // $T = F/V (T_f - T) - dH r - UA (T - T_c)
    let d = a.sub(e_tf, e_t);
    let inflow = a.mul(f_v, d);
    let heat = a.mul(dh, e_r);
    let dt_c = a.sub(e_t, e_tc);
    let cool = a.mul(ua, dt_c);
    let rhs = a.sub(inflow, heat);
    let rhs = a.sub(rhs, cool);
    let dtt = a.der(t);
    let f2 = a.sub(dtt, rhs);
    // r = k0 EXP(-E/R / T) C_A
    let q = a.div(e_over_r, e_t);
    let nq = a.neg(q);
    let ex = a.exp(nq);
    let k = a.mul(k0, ex);
    let rate = a.mul(k, e_ca);
    let f3 = a.sub(e_r, rate);
    let (ca0, t0) = (8.56909, 311.2742);
    let r0 = 34_930_800.0 * (-5963.6f64 / t0).exp() * ca0;
    Model {
        arena: a,
        residuals: vec![f1, f2, f3],
        layout,
        point: vec![0.0, 0.0, ca0, t0, r0, 10.0, 300.0, 292.0],
    }
}

#[test]
fn cstr_jacobians_match_finite_differences() {
    let m = cstr();
    for kinds in [
        &[SlotKind::Derivative][..],
        &[SlotKind::State],
        &[SlotKind::Algebraic],
        &[SlotKind::Input],
        &[
            SlotKind::Derivative,
            SlotKind::State,
            SlotKind::Algebraic,
            SlotKind::Input,
        ],
    ] {
        let wrt = m.layout.slots_of_kind(kinds);
        check_against_finite_differences::<4>(&m, &wrt);
        check_against_finite_differences::<1>(&m, &wrt);
    }
}

#[test]
fn cstr_linearisation_matches_the_published_matrix() {
    // A = -(F_x - F_z (f3_x / f3_z)) over the two state equations (F_x' = I).
    let m = cstr();
    let tape = Tape::compile(&m.arena, &m.residuals, &m.layout).unwrap();
    let wrt: Vec<SlotId> = m
        .layout
        .slots_of_kind(&[SlotKind::State, SlotKind::Algebraic]);
    let mut jac = SparseJacobian::<4>::new(&tape, &wrt).unwrap();
    jac.evaluate(&tape, &m.point).unwrap();
    let dr = [
        -jac.get(2, 0) / jac.get(2, 2),
        -jac.get(2, 1) / jac.get(2, 2),
    ];
    let a: Vec<f64> = (0..2)
        .flat_map(|i| (0..2).map(move |j| (i, j)))
        .map(|(i, j)| -(jac.get(i, j) + jac.get(i, 2) * dr[j]))
        .collect();
    // Published to five digits (and 1.99047 is itself 6e-5 off 11.92 * 0.16699 = 1.99052).
    let published = [-1.16699, -0.08807, 1.99047, -0.25018];
    for (got, want) in a.iter().zip(published) {
        assert!(
            (got - want).abs() < 1e-4 * want.abs().max(1.0),
            "A entry {got} vs published {want}"
        );
    }
    assert_eq!(slot_of(&m.layout, Leaf::Var(VarId(0))), 2);
}

/// Robertson's stiff kinetics in DAE form, coupled to an algebraic loop (z0, z1 defined
/// implicitly through each other), a switched residual and MIN/MAX/SQRT/POW/TANH terms.
fn stiff_with_loops(n_copies: u32) -> Model {
    let mut a = ExprArena::new();
    let mut layout = SlotLayout::new();
    let mut residuals = Vec::new();
    let mut point = Vec::new();
    for c in 0..n_copies {
        let base = c * 6;
        let y: Vec<VarId> = (0..3).map(|i| VarId(base + i)).collect();
        let z: Vec<VarId> = (3..6).map(|i| VarId(base + i)).collect();
        for &v in &y[..2] {
            layout.push(Leaf::Der(v), SlotKind::Derivative).unwrap();
            point.push(-0.01 * f64::from(c + 1));
        }
        for &v in &y {
            layout.push(Leaf::Var(v), SlotKind::State).unwrap();
        }
        point.extend([0.9, 3e-5, 0.1 - 3e-5]);
        for &v in &z {
            layout.push(Leaf::Var(v), SlotKind::Algebraic).unwrap();
        }
        point.extend([0.7, 1.3, 0.4]);
        let (y1, y2, y3) = (a.var(y[0]), a.var(y[1]), a.var(y[2]));
        let (z0, z1, z2) = (a.var(z[0]), a.var(z[1]), a.var(z[2]));
        let k1 = a.constant(0.04);
        let k2 = a.constant(1e4);
        let k3 = a.constant(3e7);
        let t1 = a.mul(k1, y1);
        let y23 = a.mul(y2, y3);
        let t2 = a.mul(k2, y23);
        let y2sq = a.powi(y2, 2);
        let t3 = a.mul(k3, y2sq);
        // $y1 = -0.04 y1 + 1e4 y2 y3 + 0.01 z0
        let centi = a.constant(0.01);
        let cz = a.mul(centi, z0);
        let r = a.sub(t2, t1);
        let r = a.add(r, cz);
        let d1 = a.der(y[0]);
        residuals.push(a.sub(d1, r));
        // $y2 = 0.04 y1 - 1e4 y2 y3 - 3e7 y2^2
        let r = a.sub(t1, t2);
        let r = a.sub(r, t3);
        let d2 = a.der(y[1]);
        residuals.push(a.sub(d2, r));
        // 0 = y1 + y2 + y3 - 1
        let s = a.sum([y1, y2, y3]);
        let one = a.constant(1.0);
        residuals.push(a.sub(s, one));
        // Algebraic loop: z0 = TANH(z1) * y1 + SQRT(z2),  z1 = EXP(-z0) + z0^1.5 * y3 + MAX(z2, y3)
        let th = a.unary(UnaryOp::Tanh, z1);
        let p = a.mul(th, y1);
        let sq = a.sqrt(z2);
        let rhs = a.add(p, sq);
        residuals.push(a.sub(z0, rhs));
        let nz0 = a.neg(z0);
        let e = a.exp(nz0);
        let c15 = a.constant(1.5);
        let pw = a.pow(z0, c15);
        let pw = a.mul(pw, y3);
        let mx = a.max(z2, y3);
        let rhs = a.sum([e, pw, mx]);
        residuals.push(a.sub(z1, rhs));
        // Switched: IF z0 > 0.5 THEN z2 * z1 = y1 ELSE z2 = LOG(1 + y2)
        let half = a.constant(0.5);
        let cond = a.compare(CmpOp::Gt, z0, half);
        let prod = a.mul(z2, z1);
        let on = a.sub(prod, y1);
        let one_y2 = a.add(one, y2);
        let lg = a.ln(one_y2);
        let off = a.sub(z2, lg);
        let sw = a.select(cond, on, off);
        // Couple copies in a chain so that colouring is exercised across them.
        let coupled = if c > 0 {
            let prev = a.var(VarId(base - 3));
            let m = a.min(prev, z2);
            let eps = a.constant(1e-3);
            let m = a.mul(eps, m);
            a.add(sw, m)
        } else {
            sw
        };
        residuals.push(coupled);
    }
    Model {
        arena: a,
        residuals,
        layout,
        point,
    }
}

#[test]
fn stiff_model_with_algebraic_loops_matches_finite_differences() {
    let m = stiff_with_loops(5);
    let all = m
        .layout
        .slots_of_kind(&[SlotKind::Derivative, SlotKind::State, SlotKind::Algebraic]);
    let passes_k2 = check_against_finite_differences::<2>(&m, &all);
    let passes_k8 = check_against_finite_differences::<8>(&m, &all);
    assert!(passes_k8 < passes_k2, "wider duals need fewer passes");
    let z = m.layout.slots_of_kind(&[SlotKind::Algebraic]);
    check_against_finite_differences::<4>(&m, &z);
}

#[test]
fn the_pattern_follows_the_active_structure_only() {
    let m = stiff_with_loops(1);
    let tape = Tape::compile(&m.arena, &m.residuals, &m.layout).unwrap();
    let all = m
        .layout
        .slots_of_kind(&[SlotKind::Derivative, SlotKind::State, SlotKind::Algebraic]);
    let p = SparsityPattern::of_tape(&tape, &all);
    // Row 2 (y1 + y2 + y3 = 1) touches exactly the three states (columns 2, 3, 4).
    assert_eq!(p.row(2), &[2, 3, 4]);
    // The switched row depends on both branches (z1, z2, y1, y2) but not on its condition's z0.
    assert_eq!(p.row(5), &[2, 3, 6, 7]);
}

fn random_pattern() -> impl Strategy<Value = (usize, usize, Vec<(u32, u32)>)> {
    (1usize..40, 1usize..40).prop_flat_map(|(rows, cols)| {
        let entry = (0..rows as u32, 0..cols as u32);
        (
            Just(rows),
            Just(cols),
            proptest::collection::vec(entry, 0..200),
        )
    })
}

proptest! {
    #[test]
    fn colourings_never_share_a_row((rows, cols, entries) in random_pattern()) {
        let p = SparsityPattern::from_entries(rows, cols, &entries);
        let coloring = color_columns(&p);
        prop_assert!(coloring.is_valid_for(&p));
        let widest_row = (0..rows).map(|i| p.row(i).len()).max().unwrap_or(0);
        prop_assert!(coloring.n_colors() >= widest_row);
        prop_assert!(coloring.n_colors() <= cols);
        // CSR and CSC describe the same entries.
        for i in 0..rows {
            for (k, &j) in p.row(i).iter().enumerate() {
                let csc = p.csr_to_csc()[p.row_ptr()[i] + k];
                prop_assert_eq!(p.row_idx()[csc] as usize, i);
                prop_assert!(p.column(j as usize).contains(&(i as u32)));
            }
        }
    }

    #[test]
    fn sparse_jacobian_of_random_tapes_matches_dense_directional_derivatives(
        (rows, cols, entries) in random_pattern(),
        seed in 0.1f64..2.0,
    ) {
        // Row i: sum over its entries (i, j) of c_ij * x_j * EXP(x_j / 4) + x_j^2 products.
        let mut a = ExprArena::new();
        let mut layout = SlotLayout::new();
        for j in 0..cols as u32 {
            layout.push(Leaf::Var(VarId(j)), SlotKind::Algebraic).unwrap();
        }
        let mut terms: Vec<Vec<ExprId>> = vec![Vec::new(); rows];
        for (k, &(i, j)) in entries.iter().enumerate() {
            let x = a.var(VarId(j));
            let quarter = a.constant(0.25);
            let q = a.mul(x, quarter);
            let e = a.exp(q);
            let c = a.constant(1.0 + k as f64);
            let t = a.mul(c, x);
            terms[i as usize].push(a.mul(t, e));
        }
        let residuals: Vec<ExprId> = terms.into_iter().map(|t| a.sum(t)).collect();
        let tape = Tape::compile(&a, &residuals, &layout).unwrap();
        let wrt = layout.slots_of_kind(&[SlotKind::Algebraic]);
        let mut jac = SparseJacobian::<3>::new(&tape, &wrt).unwrap();
        let point: Vec<f64> = (0..cols).map(|j| seed + 0.1 * j as f64).collect();
        jac.evaluate(&tape, &point).unwrap();
        let mut ws = tape.workspace::<num_dual::Dual64>();
        let mut out = vec![num_dual::Dual64::from(0.0); rows];
        for j in 0..cols {
            let x: Vec<num_dual::Dual64> = point
                .iter()
                .enumerate()
                .map(|(k, &v)| num_dual::Dual64::new(v, if k == j { 1.0 } else { 0.0 }))
                .collect();
            tape.eval(&x, &mut ws, &mut out).unwrap();
            for (i, o) in out.iter().enumerate() {
                let diff = (jac.get(i, j) - o.eps).abs();
                prop_assert!(diff <= 1e-12 * o.eps.abs().max(1.0), "({i},{j}) {} vs {}", jac.get(i, j), o.eps);
            }
        }
    }
}

/// One random operation over earlier pool entries: (kind, operand picks, constant).
type RandomOp = (u8, usize, usize, f64);

/// What a random root computes, kept so the test can tell how well-conditioned it is: its
/// operator (the unary one for kind 0), its two pool operands (the four variables are pool
/// entries 0..4, root `r` is `4 + r`) and its constant.
#[derive(Clone, Copy)]
struct RandomStep {
    kind: u8,
    unary: UnaryOp,
    x: usize,
    y: usize,
    c: f64,
}

/// Random residuals: the arena, one root per generated entry, the layout and each root's step.
type RandomExpressions = (ExprArena, Vec<ExprId>, SlotLayout, Vec<RandomStep>);

/// Builds residuals from a random operation sequence over four variables, covering every
/// operator (so every derivative rule of the Jacobian sweep meets the generic num-dual path).
fn random_expressions(ops: &[RandomOp]) -> RandomExpressions {
    let mut a = ExprArena::new();
    let mut layout = SlotLayout::new();
    let mut pool: Vec<ExprId> = Vec::new();
    let mut steps = Vec::with_capacity(ops.len());
    for j in 0..4 {
        layout
            .push(Leaf::Var(VarId(j)), SlotKind::Algebraic)
            .unwrap();
        pool.push(a.var(VarId(j)));
    }
    let unary = [
        UnaryOp::Neg,
        UnaryOp::Exp,
        UnaryOp::Ln,
        UnaryOp::Log10,
        UnaryOp::Sqrt,
        UnaryOp::Abs,
        UnaryOp::Sgn,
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
    for &(kind, i, j, c) in ops {
        let step = RandomStep {
            kind: kind % 12,
            unary: unary[(i + j) % unary.len()],
            x: i % pool.len(),
            y: j % pool.len(),
            c,
        };
        steps.push(step);
        let (x, y) = (pool[step.x], pool[step.y]);
        let k = a.constant(c);
        let e = match step.kind {
            0 => a.unary(step.unary, x),
            1 => a.add(x, y),
            2 => a.sub(k, x),
            3 => a.mul(x, y),
            4 => a.div(x, y),
            5 => a.div(k, x),
            6 => a.pow(x, k),
            7 => a.powi(x, powi_exponent(j)),
            8 => a.pow(x, y),
            9 => a.min(x, y),
            10 => a.max(x, k),
            _ => {
                let cond = a.compare(CmpOp::Lt, x, y);
                let t = a.mul(x, k);
                a.select(cond, t, y)
            }
        };
        pool.push(e);
    }
    let roots = pool[4..].to_vec();
    (a, roots, layout, steps)
}

/// The integer exponent of a kind-7 step whose second pick is `j`.
fn powi_exponent(j: usize) -> i32 {
    (j % 5) as i32 - 2
}

/// The largest magnitude of a step's partial derivatives with respect to its operands, at
/// operand values `x`, `y` and result `v`.
fn largest_partial(step: &RandomStep, x: f64, y: f64, v: f64) -> f64 {
    let c = step.c;
    let partial = match step.kind {
        0 => match step.unary {
            UnaryOp::Neg | UnaryOp::Abs | UnaryOp::Tanh | UnaryOp::Atan => 1.0,
            UnaryOp::Sgn => 0.0,
            UnaryOp::Exp => v,
            UnaryOp::Ln | UnaryOp::Log10 => 1.0 / x,
            UnaryOp::Sqrt => 0.5 / v,
            UnaryOp::Sin | UnaryOp::Cos => 1.0,
            UnaryOp::Tan => 1.0 + v * v,
            UnaryOp::Asin | UnaryOp::Acos => 1.0 / (1.0 - x * x).sqrt(),
            UnaryOp::Sinh => x.cosh(),
            UnaryOp::Cosh => x.sinh(),
        },
        1 | 2 | 9..=11 => 1.0,
        3 => x.abs().max(y.abs()),
        4 => (1.0 / y).abs().max((x / (y * y)).abs()),
        5 => c / (x * x),
        6 => c * v / x,
        7 => f64::from(powi_exponent(step.y)) * v / x,
        _ => (y * v / x).abs().max((v * x.ln()).abs()),
    };
    partial.abs()
}

/// For each root, whether it and everything it is computed from are well-conditioned: every
/// value finite and either exactly zero or of magnitude within [1e-100, 1e4], and every local
/// partial derivative at most 1e4 in magnitude, given the f64 values of the point and the roots.
fn well_conditioned(point: &[f64], values: &[f64], steps: &[RandomStep]) -> Vec<bool> {
    let moderate = |v: f64| v == 0.0 || (1e-100..=1e4).contains(&v.abs());
    let mut pool: Vec<f64> = point.to_vec();
    let mut ok: Vec<bool> = point.iter().map(|&v| moderate(v)).collect();
    for (&v, step) in values.iter().zip(steps) {
        let (x, y) = (pool[step.x], pool[step.y]);
        let partial = largest_partial(step, x, y, v);
        ok.push(moderate(v) && partial <= 1e4 && ok[step.x] && ok[step.y]);
        pool.push(v);
    }
    ok.split_off(point.len())
}

proptest! {
    #[test]
    fn jacobian_sweep_agrees_with_generic_dual_evaluation(
        ops in proptest::collection::vec((0u8..12, 0usize..64, 0usize..64, 0.2f64..1.8), 1..40),
        point in proptest::collection::vec(0.1f64..0.9, 4),
    ) {
        let (a, roots, layout, steps) = random_expressions(&ops);
        let tape = Tape::compile(&a, &roots, &layout).unwrap();
        let wrt = layout.slots_of_kind(&[SlotKind::Algebraic]);
        let mut jac = SparseJacobian::<2>::new(&tape, &wrt).unwrap();
        jac.evaluate(&tape, &point).unwrap();
        let mut ws = tape.workspace::<num_dual::Dual64>();
        let mut out = vec![num_dual::Dual64::from(0.0); roots.len()];
        let mut plain = vec![0.0; roots.len()];
        let mut fws = tape.workspace::<f64>();
        tape.eval(&point, &mut fws, &mut plain).unwrap();
        for (r, p) in jac.residual().iter().zip(&plain) {
            prop_assert!(r.to_bits() == p.to_bits() || (r.is_nan() && p.is_nan()));
        }
        let well_conditioned = well_conditioned(&point, &plain, &steps);
        for j in 0..4 {
            let x: Vec<num_dual::Dual64> = point
                .iter()
                .enumerate()
                .map(|(k, &v)| num_dual::Dual64::new(v, if k == j { 1.0 } else { 0.0 }))
                .collect();
            tape.eval(&x, &mut ws, &mut out).unwrap();
            for (i, o) in out.iter().enumerate() {
                let (sweep, generic) = (jac.get(i, j), o.eps);
                if !sweep.is_finite() || !generic.is_finite() || !o.re.is_finite() {
                    continue;
                }
                // A comparison at a tie within rounding (two spellings of tan(v) whose f64 and
                // Dual64 evaluations differ by an ulp) may pick different IF branches in the two
                // paths; the values then differ by more than rounding, and the derivatives are
                // of different branches. Compare derivatives only where both took the same one.
                if (o.re - plain[i]).abs() > 1e-9 * plain[i].abs().max(1.0) {
                    continue;
                }
                // Both paths round differently inside an operation (num-dual's dual `x^y` is
                // `exp(y ln x)`, the tape's f64 `powf`), and extreme intermediates amplify that:
                // `sin(v)` with `v = 7.97^7.97 ≈ 1.5e7` turns a few ulps of `v` into `|v·tan v|`
                // ulps of `cos v` (sweep -66351140.8 vs num-dual -66351099.2), and num-dual's
                // quotient rule divides by `b²`, which is subnormal for `b = 2.9e-161` (num-dual
                // 0.99726 where the exact derivative, and the sweep, give 1), and `asin(v)` at
                // `v = 1 - 1e-16` multiplies the rounding left in `v' = d(x·x⁻¹) = 0` by 6.7e7
                // (sweep -1.49e-8 vs num-dual 0). Such rows test rounding, not the derivative
                // rules: compare only rows computed from well-conditioned steps.
                if !well_conditioned[i] {
                    continue;
                }
                // Rounding in the chain rule scales with the value as well as with the derivative:
                // `x^x` with an `x` whose exact derivative cancels to zero (`v3 / (c·v3)`) leaves
                // eps·|f|-sized noise that either path may or may not cancel exactly.
                let scale = generic.abs().max(o.re.abs()).max(1.0);
                prop_assert!(
                    (sweep - generic).abs() <= 1e-9 * scale,
                    "row {i} col {j}: sweep {sweep} vs num-dual {generic}"
                );
            }
        }
    }
}

#[test]
fn jacobians_with_fixed_modes_follow_the_chosen_branch() {
    let m = stiff_with_loops(2);
    let tape = Tape::compile(&m.arena, &m.residuals, &m.layout).unwrap();
    let wrt = m
        .layout
        .slots_of_kind(&[SlotKind::State, SlotKind::Algebraic]);
    let mut jac = SparseJacobian::<4>::new(&tape, &wrt).unwrap();
    let mut ws = tape.workspace::<f64>();
    let mut live = vec![false; tape.conditions().len()];
    tape.current_modes(&m.point, &mut ws, &mut live).unwrap();
    assert!(live.iter().all(|&on| on), "z0 = 0.7 > 0.5 in every copy");
    // Flip every mode: the switched rows must now differentiate the ELSE branch.
    let flipped: Vec<bool> = live.iter().map(|&on| !on).collect();
    jac.evaluate_with_modes(&tape, &m.point, &flipped).unwrap();
    let n = tape.n_outputs();
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
    let mut x = m.point.clone();
    for (j, s) in wrt.iter().enumerate() {
        let s = s.index();
        let h: f64 = 1e-6 * m.point[s].abs().max(1e-2);
        x[s] = m.point[s] + h;
        tape.eval_with_modes(&x, &flipped, &mut ws, &mut plus)
            .unwrap();
        x[s] = m.point[s] - h;
        tape.eval_with_modes(&x, &flipped, &mut ws, &mut minus)
            .unwrap();
        x[s] = m.point[s];
        for i in 0..n {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            let ad = jac.get(i, j);
            assert!(
                (ad - fd).abs() <= 1e-7 * fd.abs().max(ad.abs()).max(1e-3),
                "({i}, {j}): AD {ad} vs FD {fd}"
            );
        }
    }
    // Row 5 (the switched row of copy 0) in the ELSE branch: z2 - LOG(1 + y2) = 0.
    let z2_col = 5; // columns: y1 y2 y3 z0 z1 z2 of copy 0, then copy 1
    assert_eq!(jac.get(5, z2_col), 1.0);
    assert!((jac.get(5, 1) + 1.0 / (1.0 + m.point[3])).abs() < 1e-15);
    assert!(matches!(
        jac.evaluate_with_modes(&tape, &m.point, &flipped[..1]),
        Err(gmpc_compiler::ad::JacobianError::Eval(_))
    ));
}
