//! The prepared linearizer against independent references: the CSTR of mpc.md §5.2 (analytic
//! Jacobian, published A, direct evaluation of the ODE right-hand side), a stiff implicit DAE with
//! algebraic loops (central differences of a residual-only consistent-point solve), the minimal
//! state subset on a flowsheet of tanks (kept sets and an unchanged transfer function), and every
//! coded error.

#![allow(non_snake_case)]

use gmpc_compiler::expr::{ExprArena, ExprId, Leaf, UnaryOp, VarId};
use gmpc_compiler::linearize::{
    DropReason, DroppedState, LinearModel, LinearizeError, LinearizeOptions, Linearizer,
    LinearizerSpec, Output, StateSelection, codes,
};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use nalgebra::{Complex, DMatrix, DVector};

/// A DAE under construction with the expression builder: slots are pushed as variables appear.
#[derive(Default)]
struct Dae {
    a: ExprArena,
    layout: SlotLayout,
    residuals: Vec<ExprId>,
    outputs: Vec<ExprId>,
    next: u32,
}

impl Dae {
    fn fresh(&mut self) -> VarId {
        self.next += 1;
        VarId(self.next - 1)
    }

    /// A differential state: (x, x').
    fn state(&mut self) -> (ExprId, ExprId) {
        let v = self.fresh();
        self.layout
            .push(Leaf::Der(v), SlotKind::Derivative)
            .unwrap();
        self.layout.push(Leaf::Var(v), SlotKind::State).unwrap();
        (self.a.var(v), self.a.der(v))
    }

    fn algebraic(&mut self) -> ExprId {
        let v = self.fresh();
        self.layout.push(Leaf::Var(v), SlotKind::Algebraic).unwrap();
        self.a.var(v)
    }

    fn input(&mut self) -> ExprId {
        let v = self.fresh();
        self.layout.push(Leaf::Var(v), SlotKind::Input).unwrap();
        self.a.var(v)
    }

    fn c(&mut self, value: f64) -> ExprId {
        self.a.constant(value)
    }

    /// `lhs - rhs = 0`.
    fn equation(&mut self, lhs: ExprId, rhs: ExprId) {
        let r = self.a.sub(lhs, rhs);
        self.residuals.push(r);
    }

    /// The slot of a variable expression (`Var` or `Der` leaf).
    fn slot(&self, e: ExprId) -> SlotId {
        match self.a.node(e) {
            gmpc_compiler::expr::Node::Leaf(leaf) => self.layout.slot(leaf).unwrap(),
            other => panic!("not a leaf: {other:?}"),
        }
    }

    fn tapes(&self) -> (Tape, Option<Tape>) {
        let f = Tape::compile(&self.a, &self.residuals, &self.layout).unwrap();
        let h = (!self.outputs.is_empty())
            .then(|| Tape::compile(&self.a, &self.outputs, &self.layout).unwrap());
        (f, h)
    }

    fn linearizer(
        &self,
        inputs: &[ExprId],
        outputs: &[Output],
        options: LinearizeOptions,
    ) -> Result<Linearizer, LinearizeError> {
        let (f, h) = self.tapes();
        let inputs: Vec<SlotId> = inputs.iter().map(|&u| self.slot(u)).collect();
        Linearizer::new(LinearizerSpec {
            residuals: &f,
            layout: &self.layout,
            inputs: &inputs,
            outputs,
            output_tape: h.as_ref(),
            options,
        })
    }

    /// A point with `values` for the given variables and zero elsewhere.
    fn point(&self, values: &[(ExprId, f64)]) -> Vec<f64> {
        let mut p = vec![0.0; self.layout.len()];
        for &(e, v) in values {
            p[self.slot(e).index()] = v;
        }
        p
    }
}

fn dense(m: &faer::Mat<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// Asserts `got ≈ want` entrywise: |got − want| ≤ rel·|want| + rel·1e-4·max|want|.
fn assert_close(what: &str, got: &DMatrix<f64>, want: &DMatrix<f64>, rel: f64) {
    assert_eq!(got.shape(), want.shape(), "{what}: shape");
    let scale = want.amax();
    for i in 0..want.nrows() {
        for j in 0..want.ncols() {
            let (g, w) = (got[(i, j)], want[(i, j)]);
            assert!(
                (g - w).abs() <= rel * w.abs() + rel * 1e-4 * scale,
                "{what}[{i},{j}]: got {g:e}, want {w:e}\ngot {got}\nwant {want}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// CSTR (mpc.md §5.2) with k and r as algebraic variables.

const K0: f64 = 34_930_800.0;
const E_R: f64 = 5963.6;

struct Cstr {
    dae: Dae,
    ca: ExprId,
    t: ExprId,
    k: ExprId,
    r: ExprId,
    caf: ExprId,
    tf: ExprId,
    tc: ExprId,
}

fn cstr() -> Cstr {
    let mut d = Dae::default();
    let (ca, dca) = d.state();
    let (t, dt) = d.state();
    let k = d.algebraic();
    let r = d.algebraic();
    let (caf, tf, tc) = (d.input(), d.input(), d.input());
    // $C_A = (C_Af − C_A) − r
    let inflow = d.a.sub(caf, ca);
    let rhs = d.a.sub(inflow, r);
    d.equation(dca, rhs);
    // $T = (T_f − T) + 11.92 r − 0.3 (T − T_c)
    let inflow = d.a.sub(tf, t);
    let g = d.c(11.92);
    let heat = d.a.mul(g, r);
    let ua = d.c(0.3);
    let dtc = d.a.sub(t, tc);
    let cool = d.a.mul(ua, dtc);
    let rhs = d.a.add(inflow, heat);
    let rhs = d.a.sub(rhs, cool);
    d.equation(dt, rhs);
    // k = k0 EXP(−E/R / T)
    let er = d.c(E_R);
    let q = d.a.div(er, t);
    let nq = d.a.neg(q);
    let ex = d.a.exp(nq);
    let k0 = d.c(K0);
    let arrhenius = d.a.mul(k0, ex);
    d.equation(k, arrhenius);
    // r = k C_A
    let rate = d.a.mul(k, ca);
    d.equation(r, rate);
    // Output expression: conversion 1 − C_A / C_Af.
    let one = d.c(1.0);
    let ratio = d.a.div(ca, caf);
    let conversion = d.a.sub(one, ratio);
    d.outputs.push(conversion);
    Cstr {
        dae: d,
        ca,
        t,
        k,
        r,
        caf,
        tf,
        tc,
    }
}

/// The ODE right-hand side and its analytic Jacobians for outputs (T, r, 1 − C_A/C_Af).
fn cstr_analytic(
    ca: f64,
    t: f64,
    caf: f64,
    tf: f64,
    tc: f64,
) -> ([f64; 2], [DMatrix<f64>; 4], [f64; 3]) {
    let k = K0 * (-E_R / t).exp();
    let dk_dt = k * E_R / (t * t);
    let r = k * ca;
    let f = [(caf - ca) - r, (tf - t) + 11.92 * r - 0.3 * (t - tc)];
    let a = DMatrix::from_row_slice(
        2,
        2,
        &[-1.0 - k, -ca * dk_dt, 11.92 * k, -1.3 + 11.92 * ca * dk_dt],
    );
    let b = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.3]);
    let c = DMatrix::from_row_slice(3, 2, &[0.0, 1.0, k, ca * dk_dt, -1.0 / caf, 0.0]);
    let d = DMatrix::from_row_slice(
        3,
        3,
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ca / (caf * caf), 0.0, 0.0],
    );
    (f, [a, b, c, d], [t, r, 1.0 - ca / caf])
}

fn cstr_linearizer(m: &Cstr) -> Linearizer {
    let outputs = [
        Output::Slot(m.dae.slot(m.t)),
        Output::Slot(m.dae.slot(m.r)),
        Output::Expression(0),
    ];
    m.dae
        .linearizer(&[m.caf, m.tf, m.tc], &outputs, LinearizeOptions::default())
        .unwrap()
}

fn check_cstr_at(lin: &mut Linearizer, m: &Cstr, ca: f64, t: f64, tc: f64) -> LinearModel {
    let (caf, tf) = (10.0, 300.0);
    // x' and z start at zero: Newton must find them.
    let point = m
        .dae
        .point(&[(m.ca, ca), (m.t, t), (m.caf, caf), (m.tf, tf), (m.tc, tc)]);
    let model = lin.at(&point).unwrap().clone();
    assert!(lin.newton_iterations() >= 1);
    let (f, [a, b, c, d], y) = cstr_analytic(ca, t, caf, tf, tc);
    assert_close("A", &dense(&model.a), &a, 1e-10);
    assert_close("B", &dense(&model.b), &b, 1e-10);
    assert_close("C", &dense(&model.c), &c, 1e-10);
    assert_close("D", &dense(&model.d), &d, 1e-10);
    assert_eq!(model.xdot.len(), 2);
    for (i, (got, want)) in model.xdot.iter().zip(f).enumerate() {
        assert!(
            (got - want).abs() <= 1e-10 * want.abs().max(1e-3),
            "xdot[{i}] {got} vs right-hand side {want}"
        );
    }
    assert_eq!(model.y0.len(), 3);
    for (i, (got, want)) in model.y0.iter().zip(y).enumerate() {
        assert!(
            (got - want).abs() <= 1e-12 * want.abs(),
            "y0[{i}] {got} vs {want}"
        );
    }
    assert_eq!(model.x, vec![ca, t]);
    assert_eq!(model.u, vec![caf, tf, tc]);
    // The consistent point holds the algebraic variables.
    let p = lin.consistent_point();
    let k = K0 * (-E_R / t).exp();
    assert!((p[m.dae.slot(m.k).index()] - k).abs() <= 1e-12 * k);
    assert!((p[m.dae.slot(m.r).index()] - k * ca).abs() <= 1e-12 * k * ca);
    model
}

#[test]
fn cstr_at_the_low_conversion_steady_state_matches_analytic_and_published_jacobians() {
    let m = cstr();
    let mut lin = cstr_linearizer(&m);
    assert_eq!(lin.state_subset().kept.len(), 2);
    // Only the conversion 1 − C_A/C_Af reads an input (C_Af) without integration.
    assert_eq!(lin.feedthrough(), &[(0, 2)]);
    let model = check_cstr_at(&mut lin, &m, 8.56909, 311.2742, 292.0);
    // Published to five digits (and 1.99047 is itself 6e-5 off 11.92 · 0.16699 = 1.99052).
    let published: [[f64; 2]; 2] = [[-1.16699, -0.08807], [1.99047, -0.25018]];
    for (i, row) in published.iter().enumerate() {
        for (j, want) in row.iter().enumerate() {
            let got = model.a[(i, j)];
            let tol = 1e-4 * want.abs().max(1.0);
            assert!(
                (got - want).abs() < tol,
                "A[{i},{j}] {got} vs published {want}"
            );
        }
    }
    let b_published = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.3]);
    assert_close("B vs published", &dense(&model.b), &b_published, 1e-12);
    // A steady state to the published digits: the affine term is small but not exactly zero.
    assert!(
        model.xdot.iter().all(|v| v.abs() < 2e-3),
        "{:?}",
        model.xdot
    );
}

#[test]
fn cstr_at_a_transient_point_has_the_right_affine_term() {
    let m = cstr();
    let mut lin = cstr_linearizer(&m);
    let model = check_cstr_at(&mut lin, &m, 5.0, 330.0, 300.0);
    assert!(model.xdot.iter().all(|v| v.abs() > 0.1), "{:?}", model.xdot);
    // Re-linearising at the first point again reproduces it exactly (no state leaks between calls).
    let again = check_cstr_at(&mut lin, &m, 8.56909, 311.2742, 292.0);
    let fresh = check_cstr_at(&mut cstr_linearizer(&m), &m, 8.56909, 311.2742, 292.0);
    assert_eq!(dense(&again.a), dense(&fresh.a));
    assert_eq!(again.xdot, fresh.xdot);
}

#[test]
fn a_consistent_point_needs_no_newton_iteration() {
    let m = cstr();
    let mut lin = cstr_linearizer(&m);
    let (ca, t) = (6.0, 320.0);
    let k = K0 * (-E_R / t).exp();
    let (f, ..) = cstr_analytic(ca, t, 10.0, 300.0, 295.0);
    let dca = m.dae.slot(m.ca);
    let dt = m.dae.slot(m.t);
    let mut point = m.dae.point(&[
        (m.ca, ca),
        (m.t, t),
        (m.k, k),
        (m.r, k * ca),
        (m.caf, 10.0),
        (m.tf, 300.0),
        (m.tc, 295.0),
    ]);
    // Derivative slots precede their states in this layout.
    point[dca.index() - 1] = f[0];
    point[dt.index() - 1] = f[1];
    lin.at(&point).unwrap();
    assert_eq!(lin.newton_iterations(), 0);
}

// ---------------------------------------------------------------------------------------------
// A stiff implicit DAE with algebraic loops, against finite differences of residuals only.

struct Stiff {
    dae: Dae,
    states: Vec<ExprId>,
    inputs: Vec<ExprId>,
    /// Unknown slots (x' and z) and their Newton start values.
    guesses: Vec<(ExprId, f64)>,
    outputs: Vec<Output>,
}

/// Robertson kinetics with a state-dependent mass factor and coupled derivatives, y3 algebraic
/// through the conservation law, and a three-variable algebraic loop per copy; copies are chained.
fn stiff(n_copies: usize) -> Stiff {
    let mut d = Dae::default();
    let mut states = Vec::new();
    let mut inputs = Vec::new();
    let mut guesses = Vec::new();
    let mut prev_z2: Option<ExprId> = None;
    let mut last_z0 = None;
    let mut first_y1 = None;
    let mut last_y2z2 = None;
    for _ in 0..n_copies {
        let (y1, dy1) = d.state();
        let (y2, dy2) = d.state();
        let y3 = d.algebraic();
        let (z0, z1, z2) = (d.algebraic(), d.algebraic(), d.algebraic());
        let (u1, u2) = (d.input(), d.input());
        states.extend([y1, y2]);
        inputs.extend([u1, u2]);
        guesses.extend([
            (dy1, 0.0),
            (dy2, 0.0),
            (y3, 0.1),
            (z0, 0.8),
            (z1, 1.0),
            (z2, 0.6),
        ]);
        let (k1, k2, k3) = (d.c(0.04), d.c(1e4), d.c(3e7));
        let t1 = d.a.mul(k1, y1);
        let y23 = d.a.mul(y2, y3);
        let t2 = d.a.mul(k2, y23);
        let y2sq = d.a.powi(y2, 2);
        let t3 = d.a.mul(k3, y2sq);
        // (1 + y1²) $y1 = −0.04 y1 + 1e4 y2 y3 + 0.01 z0 + u1
        let one = d.c(1.0);
        let y1sq = d.a.powi(y1, 2);
        let mass = d.a.add(one, y1sq);
        let lhs = d.a.mul(mass, dy1);
        let centi = d.c(0.01);
        let cz = d.a.mul(centi, z0);
        let rhs = d.a.sub(t2, t1);
        let rhs = d.a.sum([rhs, cz, u1]);
        d.equation(lhs, rhs);
        // $y2 − 0.1 $y1 = 0.04 y1 − 1e4 y2 y3 − 3e7 y2²
        let tenth = d.c(0.1);
        let coupling = d.a.mul(tenth, dy1);
        let lhs = d.a.sub(dy2, coupling);
        let rhs = d.a.sub(t1, t2);
        let rhs = d.a.sub(rhs, t3);
        d.equation(lhs, rhs);
        // y1 + y2 + y3 = 1
        let s = d.a.sum([y1, y2, y3]);
        d.equation(s, one);
        // Loop: z0 = TANH(z1) y1 + SQRT(z2);  z1 = EXP(−z0) + z0^1.5 y3 + u2;
        //       z2 = LOG(1 + y2) + 0.5 + 0.1 z1 (+ 1e-3 z2 of the previous copy)
        let th = d.a.unary(UnaryOp::Tanh, z1);
        let p = d.a.mul(th, y1);
        let sq = d.a.sqrt(z2);
        let rhs = d.a.add(p, sq);
        d.equation(z0, rhs);
        let nz0 = d.a.neg(z0);
        let e = d.a.exp(nz0);
        let c15 = d.c(1.5);
        let pw = d.a.pow(z0, c15);
        let pw = d.a.mul(pw, y3);
        let rhs = d.a.sum([e, pw, u2]);
        d.equation(z1, rhs);
        let one_y2 = d.a.add(one, y2);
        let lg = d.a.ln(one_y2);
        let half = d.c(0.5);
        let z1t = d.a.mul(tenth, z1);
        let mut rhs = d.a.sum([lg, half, z1t]);
        if let Some(p) = prev_z2 {
            let milli = d.c(1e-3);
            let pz = d.a.mul(milli, p);
            rhs = d.a.add(rhs, pz);
        }
        d.equation(z2, rhs);
        prev_z2 = Some(z2);
        last_z0 = Some(z0);
        first_y1.get_or_insert(y1);
        let big = d.c(1e4);
        let s = d.a.mul(big, y2);
        last_y2z2 = Some(d.a.add(s, z2));
    }
    d.outputs.push(last_y2z2.unwrap());
    let outputs = vec![
        Output::Slot(d.slot(last_z0.unwrap())),
        Output::Slot(d.slot(first_y1.unwrap())),
        Output::Expression(0),
    ];
    Stiff {
        dae: d,
        states,
        inputs,
        guesses,
        outputs,
    }
}

/// Residual-only reference: (x', z) consistent with the slots of `point` by Newton on a dense
/// finite-difference Jacobian of the f64 tape.
fn consistent_by_residuals(tape: &Tape, unknowns: &[SlotId], point: &mut [f64]) {
    let n = unknowns.len();
    let mut ws = tape.workspace::<f64>();
    let mut f = vec![0.0; n];
    let mut fp = vec![0.0; n];
    for _ in 0..60 {
        tape.eval(point, &mut ws, &mut f).unwrap();
        if f.iter().all(|v| v.abs() < 1e-15) {
            return;
        }
        let mut jac = DMatrix::zeros(n, n);
        for (j, s) in unknowns.iter().enumerate() {
            let s = s.index();
            let h = 1e-7 * point[s].abs().max(1.0);
            let keep = point[s];
            point[s] = keep + h;
            tape.eval(point, &mut ws, &mut fp).unwrap();
            point[s] = keep;
            for i in 0..n {
                jac[(i, j)] = (fp[i] - f[i]) / h;
            }
        }
        let step = jac.lu().solve(&DVector::from_vec(f.clone())).unwrap();
        let before = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (j, s) in unknowns.iter().enumerate() {
            point[s.index()] -= step[j];
        }
        tape.eval(point, &mut ws, &mut fp).unwrap();
        let after = fp.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if after >= before && before < 1e-13 {
            // At rounding level: undo nothing, stop.
            return;
        }
    }
    panic!("reference Newton did not converge");
}

/// Deterministic uniform numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn stiff_dae_with_algebraic_loops_matches_finite_differences_at_random_points() {
    let s = stiff(3);
    let (f, h) = s.dae.tapes();
    let h = h.unwrap();
    let layout = &s.dae.layout;
    let unknowns = layout.slots_of_kind(&[SlotKind::Derivative, SlotKind::Algebraic]);
    let mut lin = s
        .dae
        .linearizer(&s.inputs, &s.outputs, LinearizeOptions::default())
        .unwrap();
    // Every state is moved by the inputs and seen through the chained loop.
    assert_eq!(lin.state_subset().kept.len(), s.states.len());
    let mut rng = Lcg(7);
    for _ in 0..5 {
        let mut point = s.dae.point(&s.guesses);
        for pair in s.states.chunks(2) {
            point[s.dae.slot(pair[0]).index()] = 0.6 + 0.35 * rng.next();
            point[s.dae.slot(pair[1]).index()] = 1e-5 + 3e-5 * rng.next();
        }
        for pair in s.inputs.chunks(2) {
            point[s.dae.slot(pair[0]).index()] = -0.1 + 0.2 * rng.next();
            point[s.dae.slot(pair[1]).index()] = 0.5 * rng.next();
        }
        let model = lin.at(&point).unwrap().clone();

        // The reference map (x, u) ↦ (x', y) from residual evaluations only.
        let map = |x: &[f64]| -> (Vec<f64>, Vec<f64>) {
            let mut p = x.to_vec();
            consistent_by_residuals(&f, &unknowns, &mut p);
            let xdot: Vec<f64> = lin.states().map(|(_, d)| p[d.index()]).collect();
            let mut hv = vec![0.0; 1];
            h.eval(&p, &mut h.workspace(), &mut hv).unwrap();
            let y = s
                .outputs
                .iter()
                .map(|o| match *o {
                    Output::Slot(slot) => p[slot.index()],
                    Output::Expression(r) => hv[r],
                })
                .collect();
            (xdot, y)
        };
        let (xdot_ref, y_ref) = map(&point);
        for (got, want) in model.xdot.iter().zip(&xdot_ref) {
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1e-3),
                "xdot {got} vs {want}"
            );
        }
        for (got, want) in model.y0.iter().zip(&y_ref) {
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1e-3),
                "y {got} vs {want}"
            );
        }
        let columns: Vec<SlotId> = lin
            .state_subset()
            .kept
            .iter()
            .chain(lin.inputs())
            .copied()
            .collect();
        let (nx, ny) = (model.n_states(), model.n_outputs());
        let mut fd_ab = DMatrix::zeros(nx, columns.len());
        let mut fd_cd = DMatrix::zeros(ny, columns.len());
        for (j, c) in columns.iter().enumerate() {
            let c = c.index();
            let step = 1e-6 * point[c].abs().max(0.1);
            let mut plus = point.clone();
            plus[c] += step;
            let mut minus = point.clone();
            minus[c] -= step;
            let ((xp, yp), (xm, ym)) = (map(&plus), map(&minus));
            for i in 0..nx {
                fd_ab[(i, j)] = (xp[i] - xm[i]) / (2.0 * step);
            }
            for i in 0..ny {
                fd_cd[(i, j)] = (yp[i] - ym[i]) / (2.0 * step);
            }
        }
        let ad_ab = {
            let (a, b) = (dense(&model.a), dense(&model.b));
            DMatrix::from_fn(nx, columns.len(), |i, j| {
                if j < nx { a[(i, j)] } else { b[(i, j - nx)] }
            })
        };
        let ad_cd = {
            let (c, d) = (dense(&model.c), dense(&model.d));
            DMatrix::from_fn(ny, columns.len(), |i, j| {
                if j < nx { c[(i, j)] } else { d[(i, j - nx)] }
            })
        };
        assert_close("[A B]", &ad_ab, &fd_ab, 1e-6);
        assert_close("[C D]", &ad_cd, &fd_cd, 1e-6);
    }
}

// ---------------------------------------------------------------------------------------------
// Minimal state subset on a flowsheet of tanks.

struct Flowsheet {
    dae: Dae,
    /// Tank levels h1..h6.
    h: Vec<ExprId>,
    /// Outflows q1..q6.
    q: Vec<ExprId>,
    feed: ExprId,
    disturbance: ExprId,
    isolated_feed: ExprId,
    split: ExprId,
    to_t3: ExprId,
}

/// feed → T1 → T2 → splitter (split ratio is an input) → T3 and T4; T5, fed by a disturbance,
/// also flows into T3; T6 is on its own. Each tank: A_i $h_i = inflow − q_i, q_i = c_i √h_i.
fn flowsheet() -> Flowsheet {
    let mut d = Dae::default();
    let feed = d.input();
    let disturbance = d.input();
    let isolated_feed = d.input();
    let split = d.input();
    let mut h = Vec::new();
    let mut q = Vec::new();
    let mut dh = Vec::new();
    for _ in 0..6 {
        let (hi, dhi) = d.state();
        h.push(hi);
        dh.push(dhi);
        q.push(d.algebraic());
    }
    let to_t3 = d.algebraic();
    let to_t4 = d.algebraic();
    for i in 0..6 {
        let c = d.c(0.5 + 0.1 * i as f64);
        let root = d.a.sqrt(h[i]);
        let rhs = d.a.mul(c, root);
        d.equation(q[i], rhs);
    }
    let s = d.a.mul(split, q[1]);
    d.equation(to_t3, s);
    let rest = d.a.sub(q[1], to_t3);
    d.equation(to_t4, rest);
    let inflow = [
        feed,
        q[0],
        d.a.add(to_t3, q[4]),
        to_t4,
        disturbance,
        isolated_feed,
    ];
    for i in 0..6 {
        let area = d.c(1.0 + 0.5 * i as f64);
        let lhs = d.a.mul(area, dh[i]);
        let rhs = d.a.sub(inflow[i], q[i]);
        d.equation(lhs, rhs);
    }
    Flowsheet {
        dae: d,
        h,
        q,
        feed,
        disturbance,
        isolated_feed,
        split,
        to_t3,
    }
}

impl Flowsheet {
    fn point(&self) -> Vec<f64> {
        let mut values: Vec<(ExprId, f64)> = vec![
            (self.feed, 1.0),
            (self.disturbance, 0.4),
            (self.isolated_feed, 0.2),
            (self.split, 0.6),
        ];
        for (i, &hi) in self.h.iter().enumerate() {
            values.push((hi, 1.0 + 0.3 * i as f64));
        }
        self.dae.point(&values)
    }

    fn slots(&self, tanks: &[usize]) -> Vec<SlotId> {
        tanks.iter().map(|&i| self.dae.slot(self.h[i])).collect()
    }

    fn dropped(&self, list: &[(usize, DropReason)]) -> Vec<DroppedState> {
        list.iter()
            .map(|&(i, reason)| DroppedState {
                state: self.dae.slot(self.h[i]),
                reason,
            })
            .collect()
    }
}

fn options(states: StateSelection) -> LinearizeOptions {
    LinearizeOptions {
        states,
        ..LinearizeOptions::default()
    }
}

#[test]
fn flowsheet_kept_states_follow_input_and_output_reachability() {
    use DropReason::*;
    let fs = flowsheet();
    let y_h3 = [Output::Slot(fs.dae.slot(fs.h[2]))];
    let lin = fs
        .dae
        .linearizer(&[fs.feed], &y_h3, options(StateSelection::Minimal))
        .unwrap();
    assert_eq!(lin.state_subset().kept, fs.slots(&[0, 1, 2]));
    assert_eq!(
        lin.state_subset().dropped,
        fs.dropped(&[
            (3, NotSeenByOutputs),
            (4, NotMovedByInputs),
            (5, NeitherMovedNorSeen)
        ])
    );
    assert_eq!(NotMovedByInputs.to_string(), "not moved by U");
    assert_eq!(NotSeenByOutputs.to_string(), "not seen by Y");

    // Y = outflow of T4 (an algebraic variable): the other branch is now the unseen one.
    let y_q4 = [Output::Slot(fs.dae.slot(fs.q[3]))];
    let lin = fs
        .dae
        .linearizer(&[fs.feed], &y_q4, options(StateSelection::Minimal))
        .unwrap();
    assert_eq!(lin.state_subset().kept, fs.slots(&[0, 1, 3]));
    assert_eq!(
        lin.state_subset().dropped,
        fs.dropped(&[
            (2, NotSeenByOutputs),
            (4, NeitherMovedNorSeen),
            (5, NeitherMovedNorSeen)
        ])
    );

    // The split ratio moves T3 and T4 only; counting the disturbance in U moves T5.
    let lin = fs
        .dae
        .linearizer(
            &[fs.split, fs.disturbance],
            &y_h3,
            options(StateSelection::Minimal),
        )
        .unwrap();
    assert_eq!(lin.state_subset().kept, fs.slots(&[2, 4]));
    assert_eq!(
        lin.state_subset().dropped,
        fs.dropped(&[
            (0, NotMovedByInputs),
            (1, NotMovedByInputs),
            (3, NotSeenByOutputs),
            (5, NeitherMovedNorSeen)
        ])
    );

    // The flow to T3 is the split ratio times q2: a feedthrough from the split, not the feed.
    let y_flow = [
        Output::Slot(fs.dae.slot(fs.q[2])),
        Output::Slot(fs.dae.slot(fs.h[2])),
    ];
    let lin = fs
        .dae
        .linearizer(
            &[fs.feed, fs.split],
            &y_flow,
            options(StateSelection::Minimal),
        )
        .unwrap();
    assert!(lin.feedthrough().is_empty(), "{:?}", lin.feedthrough());
    let flow_to_t3 = fs.dae.slot(fs.to_t3);
    let y_flow = [Output::Slot(flow_to_t3)];
    let lin = fs
        .dae
        .linearizer(
            &[fs.feed, fs.split],
            &y_flow,
            options(StateSelection::Minimal),
        )
        .unwrap();
    assert_eq!(lin.feedthrough(), &[(1, 0)]);

    // Observable keeps the seen-but-unmoved T5 for its free response; All keeps everything.
    let lin = fs
        .dae
        .linearizer(&[fs.feed], &y_h3, options(StateSelection::Observable))
        .unwrap();
    assert_eq!(lin.state_subset().kept, fs.slots(&[0, 1, 2, 4]));
    let lin = fs
        .dae
        .linearizer(&[fs.feed], &y_h3, options(StateSelection::All))
        .unwrap();
    assert_eq!(lin.state_subset().kept, fs.slots(&[0, 1, 2, 3, 4, 5]));
    assert!(lin.state_subset().dropped.is_empty());
}

/// C A^k B for k = 0..n.
fn markov(m: &LinearModel, n: usize) -> Vec<DMatrix<f64>> {
    let (a, b, c) = (dense(&m.a), dense(&m.b), dense(&m.c));
    let mut akb = b;
    (0..n)
        .map(|_| {
            let p = &c * &akb;
            akb = &a * &akb;
            p
        })
        .collect()
}

/// C (jωI − A)⁻¹ B + D.
fn frequency_response(m: &LinearModel, omega: f64) -> DMatrix<Complex<f64>> {
    let cx = |x: DMatrix<f64>| x.map(|v| Complex::new(v, 0.0));
    let (a, b, c, d) = (
        cx(dense(&m.a)),
        cx(dense(&m.b)),
        cx(dense(&m.c)),
        cx(dense(&m.d)),
    );
    let n = a.nrows();
    let shifted = DMatrix::<Complex<f64>>::identity(n, n) * Complex::new(0.0, omega) - a;
    let x = shifted.lu().solve(&b).unwrap();
    c * x + d
}

#[test]
fn dropping_states_leaves_the_transfer_function_unchanged() {
    let fs = flowsheet();
    let point = fs.point();
    let outputs = [
        Output::Slot(fs.dae.slot(fs.h[2])),
        Output::Slot(fs.dae.slot(fs.q[3])),
    ];
    let inputs = [fs.feed, fs.split];
    let mut full = fs
        .dae
        .linearizer(&inputs, &outputs, options(StateSelection::All))
        .unwrap();
    let mut minimal = fs
        .dae
        .linearizer(&inputs, &outputs, options(StateSelection::Minimal))
        .unwrap();
    let kept = minimal.state_subset().kept.clone();
    assert_eq!(kept, fs.slots(&[0, 1, 2, 3]));
    let full_model = full.at(&point).unwrap().clone();
    let min_model = minimal.at(&point).unwrap().clone();
    assert_eq!(full_model.n_states(), 6);
    assert_eq!(min_model.n_states(), 4);
    // The reduced A is the kept block of the full A.
    let positions: Vec<usize> = kept
        .iter()
        .map(|s| {
            full.state_subset()
                .kept
                .iter()
                .position(|k| k == s)
                .unwrap()
        })
        .collect();
    let fa = dense(&full_model.a);
    let block = DMatrix::from_fn(4, 4, |i, j| fa[(positions[i], positions[j])]);
    assert_close("A_KK", &dense(&min_model.a), &block, 1e-14);
    // The point is not a steady state, so the dropped states' response is non-trivial there.
    assert!(full_model.xdot.iter().any(|v| v.abs() > 1e-2));
    for (k, (pf, pm)) in markov(&full_model, 8)
        .iter()
        .zip(markov(&min_model, 8))
        .enumerate()
    {
        assert_close(&format!("C A^{k} B"), &pm, pf, 1e-12);
    }
    assert_close("D", &dense(&min_model.d), &dense(&full_model.d), 1e-14);
    for omega in [1e-3, 0.1, 1.0, 10.0] {
        let (gf, gm) = (
            frequency_response(&full_model, omega),
            frequency_response(&min_model, omega),
        );
        let err = (&gf - &gm).map(|z| z.norm()).max();
        let scale = gf.map(|z| z.norm()).max();
        assert!(err <= 1e-12 * scale, "G(j{omega}): error {err:e}");
    }
}

// ---------------------------------------------------------------------------------------------
// Bad input: each a coded error.

fn code_of(result: Result<Linearizer, LinearizeError>) -> &'static str {
    result.expect_err("must fail").code().as_str()
}

#[test]
fn bad_inputs_and_outputs_are_coded_errors() {
    let fs = flowsheet();
    let y = [Output::Slot(fs.dae.slot(fs.h[2]))];
    let opts = LinearizeOptions::default();
    assert_eq!(code_of(fs.dae.linearizer(&[fs.h[0]], &y, opts)), "E301");
    assert_eq!(code_of(fs.dae.linearizer(&[fs.q[0]], &y, opts)), "E301");
    assert_eq!(
        code_of(fs.dae.linearizer(&[fs.feed, fs.feed], &y, opts)),
        "E303"
    );
    let (f, _) = fs.dae.tapes();
    let unknown = Linearizer::new(LinearizerSpec {
        residuals: &f,
        layout: &fs.dae.layout,
        inputs: &[SlotId(999)],
        outputs: &y,
        output_tape: None,
        options: opts,
    });
    assert_eq!(code_of(unknown), "E302");
    let no_tape = fs
        .dae
        .linearizer(&[fs.feed], &[Output::Expression(0)], opts);
    assert_eq!(code_of(no_tape), "E302");
    // An output that is an input (a disturbance), hence depends on no state.
    let y_d = [Output::Slot(fs.dae.slot(fs.disturbance))];
    let err = fs.dae.linearizer(&[fs.feed], &y_d, opts).unwrap_err();
    assert_eq!(err, LinearizeError::OutputWithoutState { output: 0 });
    assert_eq!(err.code(), codes::OUTPUT_WITHOUT_STATE);
}

#[test]
fn outputs_that_are_parameters_or_constant_expressions_are_rejected() {
    let mut d = Dae::default();
    let (x, dx) = d.state();
    let u = d.input();
    let p = gmpc_compiler::expr::ParamId(0);
    d.layout.push(Leaf::Param(p), SlotKind::Parameter).unwrap();
    let pe = d.a.param(p);
    let rhs = d.a.sub(u, x);
    d.equation(dx, rhs);
    let two = d.c(2.0);
    d.outputs.push(d.a.mul(two, pe));
    let ps = d.layout.slot(Leaf::Param(p)).unwrap();
    let opts = LinearizeOptions::default();
    assert_eq!(
        code_of(d.linearizer(&[u], &[Output::Slot(ps)], opts)),
        "E305"
    );
    assert_eq!(
        code_of(d.linearizer(&[u], &[Output::Expression(0)], opts)),
        "E304"
    );
    // A parameter is not an input either.
    assert_eq!(
        code_of(d.linearizer(&[pe], &[Output::Slot(d.slot(x))], opts)),
        "E301"
    );
}

#[test]
fn realisations_needing_the_derivative_of_an_input_are_detected() {
    // $x + x − z = 0 and x = u: the second row has no unknown, so x' = u̇ would be needed.
    let mut d = Dae::default();
    let (x, dx) = d.state();
    let z = d.algebraic();
    let u = d.input();
    let lhs = d.a.add(dx, x);
    d.equation(lhs, z);
    d.equation(x, u);
    let err = d
        .linearizer(
            &[u],
            &[Output::Slot(d.slot(x))],
            LinearizeOptions::default(),
        )
        .unwrap_err();
    assert_eq!(
        err,
        LinearizeError::InputDerivativeNeeded {
            input: d.slot(u),
            equation: Some(1)
        }
    );
    assert_eq!(err.code(), codes::INPUT_DERIVATIVE);
    assert!(err.to_string().contains("derivative of input"));

    // An input under $ directly.
    let mut d = Dae::default();
    let (x, dx) = d.state();
    let v = d.fresh();
    d.layout.push(Leaf::Var(v), SlotKind::Input).unwrap();
    d.layout.push(Leaf::Der(v), SlotKind::Derivative).unwrap();
    let du = d.a.der(v);
    let rhs = d.a.sub(du, x);
    d.equation(dx, rhs);
    let u = d.a.var(v);
    let err = d
        .linearizer(
            &[u],
            &[Output::Slot(d.slot(x))],
            LinearizeOptions::default(),
        )
        .unwrap_err();
    assert_eq!(
        err,
        LinearizeError::InputDerivativeNeeded {
            input: d.slot(u),
            equation: None
        }
    );
}

#[test]
fn structural_problems_are_coded_errors() {
    // Index 2 without inputs: x = 1 constrains a state.
    let mut d = Dae::default();
    let (x, dx) = d.state();
    let (z1, z2) = (d.algebraic(), d.algebraic());
    let u = d.input();
    let s = d.a.sum([dx, x, z1, z2, u]);
    let zero = d.c(0.0);
    d.equation(s, zero);
    let s = d.a.add(z1, z2);
    d.equation(s, x);
    let one = d.c(1.0);
    d.equation(x, one);
    let err = d
        .linearizer(
            &[u],
            &[Output::Slot(d.slot(x))],
            LinearizeOptions::default(),
        )
        .unwrap_err();
    assert!(
        matches!(&err, LinearizeError::StructurallySingular { equations, .. } if equations == &[2]),
        "{err:?}"
    );
    assert_eq!(err.code(), codes::STRUCTURALLY_SINGULAR);

    // Not square: two residuals, three unknowns.
    d.residuals.pop();
    assert_eq!(
        code_of(d.linearizer(
            &[u],
            &[Output::Slot(d.slot(x))],
            LinearizeOptions::default()
        )),
        "E307"
    );

    // A state without a derivative slot.
    let mut d = Dae::default();
    let v = d.fresh();
    d.layout.push(Leaf::Var(v), SlotKind::State).unwrap();
    let u = d.input();
    let z = d.algebraic();
    let x = d.a.var(v);
    let rhs = d.a.add(x, u);
    d.equation(z, rhs);
    assert_eq!(
        code_of(d.linearizer(
            &[u],
            &[Output::Slot(d.slot(z))],
            LinearizeOptions::default()
        )),
        "E310"
    );

    // A tape compiled against a different layout.
    let fs = flowsheet();
    let mut short = SlotLayout::new();
    short.push(Leaf::Var(VarId(0)), SlotKind::Input).unwrap();
    let mut arena = ExprArena::new();
    let c = arena.constant(1.0);
    let other = Tape::compile(&arena, &[c], &short).unwrap();
    let err = Linearizer::new(LinearizerSpec {
        residuals: &other,
        layout: &fs.dae.layout,
        inputs: &[],
        outputs: &[],
        output_tape: None,
        options: LinearizeOptions::default(),
    })
    .unwrap_err();
    assert_eq!(err.code(), codes::BAD_LAYOUT);
}

/// $x = −x + z with a second residual `g(z, x) = 0` chosen by the caller.
fn scalar_dae(g: impl FnOnce(&mut Dae, ExprId, ExprId) -> ExprId) -> (Dae, ExprId, ExprId, ExprId) {
    let mut d = Dae::default();
    let (x, dx) = d.state();
    let z = d.algebraic();
    let u = d.input();
    let rhs = d.a.sub(z, x);
    let rhs = d.a.add(rhs, u);
    d.equation(dx, rhs);
    let r = g(&mut d, x, z);
    d.residuals.push(r);
    (d, x, z, u)
}

#[test]
fn numerical_failures_at_a_point_are_coded_errors() {
    let opts = LinearizeOptions::default();
    // z² − x = 0 at x = z = 0: ∂g/∂z = 0, so J is singular at this (consistent) point.
    let (d, x, z, u) = scalar_dae(|d, x, z| {
        let sq = d.a.powi(z, 2);
        d.a.sub(sq, x)
    });
    let mut lin = d
        .linearizer(&[u], &[Output::Slot(d.slot(x))], opts)
        .unwrap();
    let err = lin.at(&d.point(&[(x, 0.0), (z, 0.0)])).unwrap_err();
    assert!(
        matches!(err, LinearizeError::SingularAtPoint { unknown, equation: Some(1), .. } if unknown == d.slot(z)),
        "{err:?}"
    );
    assert_eq!(err.code(), codes::SINGULAR_AT_POINT);
    // Away from z = 0 the same linearizer works: A = −1 + 1/(2z) at z = √x.
    let model = lin.at(&d.point(&[(x, 4.0), (z, 1.5)])).unwrap();
    assert!(
        (model.a[(0, 0)] - (-1.0 + 0.25)).abs() < 1e-12,
        "{:?}",
        model.a
    );

    // EXP(z) = 1e6 x from z = 0 needs more Newton iterations than allowed.
    let (d, x, _, u) = scalar_dae(|d, x, z| {
        let e = d.a.exp(z);
        let big = d.c(1e6);
        let bx = d.a.mul(big, x);
        d.a.sub(e, bx)
    });
    let few = LinearizeOptions {
        max_newton_iterations: 3,
        ..opts
    };
    let mut lin = d.linearizer(&[u], &[Output::Slot(d.slot(x))], few).unwrap();
    let err = lin.at(&d.point(&[(x, 1.0)])).unwrap_err();
    assert!(
        matches!(
            err,
            LinearizeError::NotConsistent {
                iterations: 3,
                equation: 1,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(err.code(), codes::NOT_CONSISTENT);
    // With the default budget the same point is made consistent: z = ln 1e6.
    let mut lin = d
        .linearizer(&[u], &[Output::Slot(d.slot(x))], opts)
        .unwrap();
    lin.at(&d.point(&[(x, 1.0)])).unwrap();
    assert!((lin.consistent_point()[2] - 1e6f64.ln()).abs() < 1e-9);

    // z − LOG(x) at x = −1: the residual is NaN.
    let (d, x, _, u) = scalar_dae(|d, x, z| {
        let l = d.a.ln(x);
        d.a.sub(z, l)
    });
    let mut lin = d
        .linearizer(&[u], &[Output::Slot(d.slot(x))], opts)
        .unwrap();
    let err = lin.at(&d.point(&[(x, -1.0)])).unwrap_err();
    assert_eq!(
        err,
        LinearizeError::NonFiniteEvaluation {
            equation: 1,
            in_outputs: false
        }
    );
    // Wrong length and non-finite values in the point.
    assert_eq!(lin.at(&[0.0]).unwrap_err().code(), codes::BAD_POINT);
    let mut p = d.point(&[(x, 1.0)]);
    p[0] = f64::NAN;
    assert_eq!(
        lin.at(&p).unwrap_err(),
        LinearizeError::NonFinitePoint { slot: SlotId(0) }
    );
}

#[test]
fn error_codes_are_unique_and_in_the_linearisation_range() {
    let mut seen = std::collections::HashSet::new();
    for (code, text) in codes::ALL {
        assert!(code.as_str().starts_with("E3"), "{code}");
        assert!(seen.insert(code.as_str()), "duplicate {code}");
        assert!(!text.is_empty());
    }
}

#[test]
fn a_derivative_can_be_an_output() {
    // y = $T: its row of [C D] is the T' row of [A B], and y0 is the affine term of T.
    let m = cstr();
    let dt = m.dae.layout.slot(Leaf::Der(VarId(1))).unwrap();
    let outputs = [Output::Slot(dt)];
    let mut lin = m
        .dae
        .linearizer(&[m.caf, m.tf, m.tc], &outputs, LinearizeOptions::default())
        .unwrap();
    let point = m.dae.point(&[
        (m.ca, 5.0),
        (m.t, 330.0),
        (m.caf, 10.0),
        (m.tf, 300.0),
        (m.tc, 300.0),
    ]);
    let model = lin.at(&point).unwrap();
    for j in 0..2 {
        assert_eq!(model.c[(0, j)], model.a[(1, j)]);
    }
    for j in 0..3 {
        assert_eq!(model.d[(0, j)], model.b[(1, j)]);
    }
    assert_eq!(model.y0[0], model.xdot[1]);
}

#[test]
fn an_empty_system_gives_an_empty_model() {
    let d = Dae::default();
    let mut lin = d.linearizer(&[], &[], LinearizeOptions::default()).unwrap();
    let model = lin.at(&[]).unwrap();
    assert_eq!(
        (model.n_states(), model.n_inputs(), model.n_outputs()),
        (0, 0, 0)
    );
}

#[test]
fn a_linearizer_can_move_to_another_thread() {
    fn assert_send<T: Send>(_: &T) {}
    let m = cstr();
    let lin = cstr_linearizer(&m);
    assert_send(&lin);
    let point = m.dae.point(&[
        (m.ca, 5.0),
        (m.t, 330.0),
        (m.caf, 10.0),
        (m.tf, 300.0),
        (m.tc, 300.0),
    ]);
    let a = std::thread::spawn(move || {
        let mut lin = lin;
        lin.at(&point).unwrap().a[(0, 0)]
    })
    .join()
    .unwrap();
    let k = K0 * (-E_R / 330.0f64).exp();
    assert!((a - (-1.0 - k)).abs() < 1e-12 * (1.0 + k));
}

// ---------------------------------------------------------------------------------------------
// Random tank networks: the minimal model keeps the transfer function, and each dropped state's
// reason holds numerically in the full model (exact zeros in A^k B or C A^k).

/// Tank `i` drains `q_i = c_i √h_i`; edge (i, j, f) sends the flow `f q_i` from tank i to j
/// through an algebraic variable; feed k enters tank `feeds[k]`.
struct Network {
    dae: Dae,
    levels: Vec<ExprId>,
    feeds: Vec<ExprId>,
}

fn network(n: usize, edges: &[(usize, usize, f64)], feeds: &[usize]) -> Network {
    let mut d = Dae::default();
    let mut levels = Vec::new();
    let mut dlevels = Vec::new();
    let mut outflows = Vec::new();
    for i in 0..n {
        let (h, dh) = d.state();
        let q = d.algebraic();
        let c = d.c(0.4 + 0.1 * i as f64);
        let root = d.a.sqrt(h);
        let rhs = d.a.mul(c, root);
        d.equation(q, rhs);
        levels.push(h);
        dlevels.push(dh);
        outflows.push(q);
    }
    let mut inflows: Vec<Vec<ExprId>> = vec![Vec::new(); n];
    for &(i, j, f) in edges {
        let e = d.algebraic();
        let fc = d.c(f);
        let rhs = d.a.mul(fc, outflows[i]);
        d.equation(e, rhs);
        inflows[j].push(e);
    }
    let mut feed_vars = Vec::new();
    for &k in feeds {
        let u = d.input();
        inflows[k].push(u);
        feed_vars.push(u);
    }
    for i in 0..n {
        let area = d.c(1.0 + 0.25 * i as f64);
        let lhs = d.a.mul(area, dlevels[i]);
        let total = d.a.sum(inflows[i].clone());
        let rhs = d.a.sub(total, outflows[i]);
        d.equation(lhs, rhs);
    }
    Network {
        dae: d,
        levels,
        feeds: feed_vars,
    }
}

/// (tank count, edges (from, to, fraction), tank of each feed, which feeds are inputs, which
/// levels are outputs).
type NetworkCase = (
    usize,
    Vec<(usize, usize, f64)>,
    Vec<usize>,
    Vec<bool>,
    Vec<bool>,
);

fn network_case() -> impl proptest::strategy::Strategy<Value = NetworkCase> {
    use proptest::prelude::*;
    (2usize..8).prop_flat_map(|n| {
        (
            Just(n),
            proptest::collection::vec((0..n, 0..n, 0.1f64..0.45), 0..2 * n),
            proptest::collection::vec(0..n, 1..4),
            proptest::collection::vec(any::<bool>(), 3),
            proptest::collection::vec(any::<bool>(), n),
        )
    })
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
    #[test]
    fn minimal_models_of_random_networks_keep_the_transfer_function(
        (n, edges, feeds, use_feed, observe) in network_case()
    ) {
        use proptest::prelude::*;
        let edges: Vec<_> = edges.into_iter().filter(|&(i, j, _)| i != j).collect();
        let net = network(n, &edges, &feeds);
        let inputs: Vec<ExprId> = net
            .feeds
            .iter()
            .zip(use_feed.iter().cycle())
            .filter(|(_, use_it)| **use_it)
            .map(|(u, _)| *u)
            .collect();
        let outputs: Vec<Output> = net
            .levels
            .iter()
            .zip(&observe)
            .filter(|(_, o)| **o)
            .map(|(h, _)| Output::Slot(net.dae.slot(*h)))
            .collect();
        prop_assume!(!outputs.is_empty());
        let mut point = vec![0.0; net.dae.layout.len()];
        for (i, h) in net.levels.iter().enumerate() {
            point[net.dae.slot(*h).index()] = 0.5 + 0.2 * i as f64;
        }
        for (k, u) in net.feeds.iter().enumerate() {
            point[net.dae.slot(*u).index()] = 0.3 + 0.1 * k as f64;
        }
        let mut full = net.dae.linearizer(&inputs, &outputs, options(StateSelection::All)).unwrap();
        let mut minimal =
            net.dae.linearizer(&inputs, &outputs, options(StateSelection::Minimal)).unwrap();
        let fm = full.at(&point).unwrap().clone();
        let mm = minimal.at(&point).unwrap().clone();
        prop_assert_eq!(
            minimal.state_subset().kept.len() + minimal.state_subset().dropped.len(),
            n
        );
        for (pf, pm) in markov(&fm, n + 1).iter().zip(markov(&mm, n + 1)) {
            let err = (pf - &pm).amax();
            prop_assert!(err <= 1e-12 * pf.amax().max(1e-300), "Markov error {err:e}");
        }
        // Numerical meaning of each reason in the full model (structural zeros stay exact).
        let (a, b, c) = (dense(&fm.a), dense(&fm.b), dense(&fm.c));
        let position = |s: SlotId| full.state_subset().kept.iter().position(|&k| k == s).unwrap();
        for dropped in &minimal.state_subset().dropped {
            let i = position(dropped.state);
            let (mut akb, mut cak) = (b.clone(), c.clone());
            for _ in 0..=n {
                let moved = akb.row(i).iter().any(|v| *v != 0.0);
                let seen = cak.column(i).iter().any(|v| *v != 0.0);
                match dropped.reason {
                    DropReason::NotMovedByInputs => prop_assert!(!moved),
                    DropReason::NotSeenByOutputs => prop_assert!(!seen),
                    DropReason::NeitherMovedNorSeen => prop_assert!(!moved && !seen),
                }
                akb = &a * &akb;
                cak = &cak * &a;
            }
        }
    }
}
