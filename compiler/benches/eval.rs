//! Residual and sparse-Jacobian cost on a generated 1-D diffusion–reaction model.
//!
//! Model (n cells, one equation each, zero-flux ends):
//! `$c_i = D (c_{i-1} - 2 c_i + c_{i+1}) - k0 EXP(-a / (1 + c_i)) c_i + s`.
//! ∂F/∂x is tridiagonal (3 colours); ∂F/∂(x', x) has 4. The Jacobian/residual time ratio is the
//! figure of merit: about colours + 1 with one K-wide pass, independent of n.
//!
//! `flash_*`: the 283-unknown flash drum of `examples/flash.gpm` (process `FlashSLMPC`) at its
//! steady state — the residual the runtime evaluates ~12 times per SL-MPC sample, and the sparse
//! Jacobians of that sample: ∂F/∂(x, x', z) as the runtime takes it and ∂F/∂(x', z), ∂F/∂(x, u)
//! as the linearizer takes them, each at K = 4, 8 and 16 directions per pass.
//!
//! Run: `cargo bench -p gmpc-compiler --bench eval`

use divan::Bencher;
use gmpc_compiler::ad::{SparseJacobian, SparsityPattern, color_columns};
use gmpc_compiler::expr::{ExprArena, ExprId, Leaf, VarId};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use num_dual::{Dual64, DualSVec64};

fn main() {
    divan::main();
}

const SIZES: [u32; 2] = [10_000, 100_000];

struct Model {
    arena: ExprArena,
    residuals: Vec<ExprId>,
    layout: SlotLayout,
    point: Vec<f64>,
}

fn diffusion_reaction(n: u32) -> Model {
    let mut a = ExprArena::with_capacity(14 * n as usize);
    let mut layout = SlotLayout::new();
    for i in 0..n {
        layout
            .push(Leaf::Der(VarId(i)), SlotKind::Derivative)
            .expect("fresh leaf");
    }
    for i in 0..n {
        layout
            .push(Leaf::Var(VarId(i)), SlotKind::State)
            .expect("fresh leaf");
    }
    let d = a.constant(0.8);
    let two = a.constant(2.0);
    let one = a.constant(1.0);
    let k0 = a.constant(5.0);
    let act = a.constant(-2.0);
    let s = a.constant(0.3);
    let residuals = (0..n)
        .map(|i| {
            let c = a.var(VarId(i));
            let left = a.var(VarId(i.saturating_sub(1)));
            let right = a.var(VarId((i + 1).min(n - 1)));
            let m = a.mul(two, c);
            let lap = a.sub(left, m);
            let lap = a.add(lap, right);
            let diff = a.mul(d, lap);
            let den = a.add(one, c);
            let q = a.div(act, den);
            let e = a.exp(q);
            let rate = a.mul(k0, e);
            let rate = a.mul(rate, c);
            let rhs = a.sub(diff, rate);
            let rhs = a.add(rhs, s);
            let dc = a.der(VarId(i));
            a.sub(dc, rhs)
        })
        .collect();
    let point = (0..2 * n)
        .map(|k| 0.2 + 0.5 * (f64::from(k) * 1e-3).sin().abs())
        .collect();
    Model {
        arena: a,
        residuals,
        layout,
        point,
    }
}

fn prepared(n: u32) -> (Model, Tape) {
    let m = diffusion_reaction(n);
    let tape = Tape::compile(&m.arena, &m.residuals, &m.layout).expect("all leaves mapped");
    (m, tape)
}

fn states(m: &Model) -> Vec<SlotId> {
    m.layout.slots_of_kind(&[SlotKind::State])
}

#[divan::bench(args = SIZES)]
fn residual_f64(bencher: Bencher, n: u32) {
    let (m, tape) = prepared(n);
    let mut ws = tape.workspace::<f64>();
    let mut out = vec![0.0; tape.n_outputs()];
    bencher.bench_local(|| {
        tape.eval(divan::black_box(&m.point), &mut ws, &mut out)
            .expect("sizes match");
    });
}

/// One directional derivative J·v with the generic path and `Dual64` (what diffsol's `jac_mul`
/// needs).
#[divan::bench(args = SIZES)]
fn jvp_dual64(bencher: Bencher, n: u32) {
    let (m, tape) = prepared(n);
    let mut ws = tape.workspace::<Dual64>();
    let seeded: Vec<Dual64> = m.point.iter().map(|&x| Dual64::new(x, 0.5)).collect();
    let mut out = vec![Dual64::from(0.0); tape.n_outputs()];
    bencher.bench_local(|| {
        tape.eval(divan::black_box(&seeded), &mut ws, &mut out)
            .expect("sizes match");
    });
}

/// One generic pass with num-dual's `DualSVec64<4>` (4 directions), for comparison with the
/// `[f64; K]` tangent sweep the sparse Jacobian uses.
#[divan::bench(args = SIZES)]
fn generic_pass_dualsvec4(bencher: Bencher, n: u32) {
    let (m, tape) = prepared(n);
    let mut ws = tape.workspace::<DualSVec64<4>>();
    let seeded: Vec<DualSVec64<4>> = m
        .point
        .iter()
        .enumerate()
        .map(|(k, &x)| DualSVec64::from_re(x).derivative(k % 4))
        .collect();
    let mut out = vec![DualSVec64::from_re(0.0); tape.n_outputs()];
    bencher.bench_local(|| {
        tape.eval(divan::black_box(&seeded), &mut ws, &mut out)
            .expect("sizes match");
    });
}

fn jacobian<const K: usize>(bencher: Bencher, n: u32, wrt: &dyn Fn(&Model) -> Vec<SlotId>) {
    let (m, tape) = prepared(n);
    let mut jac = SparseJacobian::<K>::new(&tape, &wrt(&m)).expect("valid slots");
    bencher.bench_local(|| {
        jac.evaluate(&tape, divan::black_box(&m.point))
            .expect("sizes match");
    });
}

/// ∂F/∂x, 3 colours in one pass of `DualSVec64<4>`.
#[divan::bench(args = SIZES)]
fn jacobian_dx_k4(bencher: Bencher, n: u32) {
    jacobian::<4>(bencher, n, &states);
}

/// ∂F/∂x with scalar-direction passes (3 passes of `DualSVec64<1>`).
#[divan::bench(args = SIZES)]
fn jacobian_dx_k1(bencher: Bencher, n: u32) {
    jacobian::<1>(bencher, n, &states);
}

/// ∂F/∂(x', x), 4 colours in one pass of `DualSVec64<4>`.
#[divan::bench(args = SIZES)]
fn jacobian_dxdot_dx_k4(bencher: Bencher, n: u32) {
    jacobian::<4>(bencher, n, &|m: &Model| {
        m.layout
            .slots_of_kind(&[SlotKind::Derivative, SlotKind::State])
    });
}

/// Building the model with the hash-consing builder (what flattening pays per node).
#[divan::bench(args = SIZES)]
fn build_arena(bencher: Bencher, n: u32) {
    bencher.bench_local(|| diffusion_reaction(n));
}

/// One-off preparation: compiling the tape from the arena.
#[divan::bench(args = SIZES)]
fn compile_tape(bencher: Bencher, n: u32) {
    let m = diffusion_reaction(n);
    bencher.bench_local(|| Tape::compile(&m.arena, &m.residuals, &m.layout).expect("mapped"));
}

/// One-off preparation: sparsity pattern and colouring of ∂F/∂x.
#[divan::bench(args = SIZES)]
fn pattern_and_coloring(bencher: Bencher, n: u32) {
    let (m, tape) = prepared(n);
    let wrt = states(&m);
    bencher.bench_local(|| {
        let p = SparsityPattern::of_tape(&tape, &wrt);
        color_columns(&p)
    });
}

/// The flash DAE's residual tape, its layout and its steady state (parameters included).
struct Flash {
    tape: Tape,
    layout: SlotLayout,
    point: Vec<f64>,
}

fn flash() -> Flash {
    let dae = flash_model::flash_dae();
    let layout = dae.slot_layout();
    let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
    let tape = Tape::compile(&dae.arena, &roots, &layout).expect("all leaves mapped");
    let point = flash_model::steady_point(&dae, &layout);
    Flash {
        tape,
        layout,
        point,
    }
}

#[path = "../tests/models/flash.rs"]
mod flash_model;

#[divan::bench(sample_count = 2000)]
fn flash_residual(bencher: Bencher) {
    let f = flash();
    let mut ws = f.tape.workspace::<f64>();
    let mut out = vec![0.0; f.tape.n_outputs()];
    bencher.bench_local(|| {
        f.tape
            .eval(divan::black_box(&f.point), &mut ws, &mut out)
            .expect("sizes match");
    });
}

fn flash_jacobian<const K: usize>(bencher: Bencher, kinds: &[SlotKind]) {
    let f = flash();
    let wrt = f.layout.slots_of_kind(kinds);
    let mut jac = SparseJacobian::<K>::new(&f.tape, &wrt).expect("valid slots");
    bencher.bench_local(|| {
        jac.evaluate(&f.tape, divan::black_box(&f.point))
            .expect("sizes match");
    });
}

const RUNTIME_WRT: [SlotKind; 3] = [SlotKind::State, SlotKind::Derivative, SlotKind::Algebraic];
const LINEARIZER_W: [SlotKind; 2] = [SlotKind::Derivative, SlotKind::Algebraic];
const LINEARIZER_V: [SlotKind; 2] = [SlotKind::State, SlotKind::Input];

/// ∂F/∂(x, x', z), the runtime's Newton matrix.
#[divan::bench(sample_count = 500, consts = [4, 8, 16])]
fn flash_jacobian_runtime<const K: usize>(bencher: Bencher) {
    flash_jacobian::<K>(bencher, &RUNTIME_WRT);
}

/// ∂F/∂(x', z), the linearizer's `jac_w`.
#[divan::bench(sample_count = 500, consts = [4, 8, 16, 24])]
fn flash_jacobian_w<const K: usize>(bencher: Bencher) {
    flash_jacobian::<K>(bencher, &LINEARIZER_W);
}

/// ∂F/∂(x, u), the linearizer's `jac_v`.
#[divan::bench(sample_count = 500, consts = [4, 8, 16])]
fn flash_jacobian_v<const K: usize>(bencher: Bencher) {
    flash_jacobian::<K>(bencher, &LINEARIZER_V);
}
