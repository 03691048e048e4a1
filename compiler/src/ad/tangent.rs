//! The forward (tangent) sweep used by [`SparseJacobian`](super::SparseJacobian): each register
//! carries its value and K directional derivatives as a plain `[f64; K]`.
//!
//! Why not `DualSVec64<K>` here: num-dual stores the derivative part as an
//! `Option<SVector<f64, K>>`, and every operation branches on the option and goes through
//! nalgebra's generic kernels; measured on the 1-D benchmark one K = 4 pass cost about 7 residual
//! evaluations instead of the ideal ~4. This sweep applies the same derivative rules as num-dual
//! (tested against it and against finite differences) on fixed arrays the compiler unrolls and
//! vectorises. The generic [`Tape::eval`](crate::tape::Tape::eval) remains the path for `Dual64`
//! directional derivatives and any other `DualNum`.

use crate::expr::{BinaryOp, UnaryOp, apply_unary};
use crate::tape::Instr;

/// A value with K directional derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Tangent<const K: usize> {
    pub(crate) re: f64,
    pub(crate) eps: [f64; K],
}

impl<const K: usize> Tangent<K> {
    pub(crate) fn constant(re: f64) -> Self {
        Tangent { re, eps: [0.0; K] }
    }

    #[inline(always)]
    fn chain(re: f64, factor: f64, a: &Self) -> Self {
        let mut eps = [0.0; K];
        for (e, x) in eps.iter_mut().zip(&a.eps) {
            *e = factor * x;
        }
        Tangent { re, eps }
    }

    #[inline(always)]
    fn combine(re: f64, fa: f64, a: &Self, fb: f64, b: &Self) -> Self {
        let mut eps = [0.0; K];
        for ((e, x), y) in eps.iter_mut().zip(&a.eps).zip(&b.eps) {
            *e = fa * x + fb * y;
        }
        Tangent { re, eps }
    }
}

/// Value and derivative of a unary function at `x` (the rules num-dual applies).
#[inline(always)]
fn unary_value_and_slope(op: UnaryOp, x: f64) -> (f64, f64) {
    match op {
        UnaryOp::Neg => (-x, -1.0),
        UnaryOp::Exp => {
            let e = x.exp();
            (e, e)
        }
        UnaryOp::Ln => (x.ln(), 1.0 / x),
        UnaryOp::Log10 => (x.log10(), 1.0 / (x * std::f64::consts::LN_10)),
        UnaryOp::Sqrt => {
            let s = x.sqrt();
            (s, 0.5 / s)
        }
        UnaryOp::Abs => (x.abs(), if x < 0.0 { -1.0 } else { 1.0 }),
        UnaryOp::Sgn => (apply_unary(UnaryOp::Sgn, x), 0.0),
        UnaryOp::Sin => {
            let (s, c) = x.sin_cos();
            (s, c)
        }
        UnaryOp::Cos => {
            let (s, c) = x.sin_cos();
            (c, -s)
        }
        UnaryOp::Tan => {
            let t = x.tan();
            (t, 1.0 + t * t)
        }
        UnaryOp::Tanh => {
            let t = x.tanh();
            (t, 1.0 - t * t)
        }
        UnaryOp::Asin => (x.asin(), 1.0 / (1.0 - x * x).sqrt()),
        UnaryOp::Acos => (x.acos(), -1.0 / (1.0 - x * x).sqrt()),
        UnaryOp::Atan => (x.atan(), 1.0 / (1.0 + x * x)),
        UnaryOp::Sinh => (x.sinh(), x.cosh()),
        UnaryOp::Cosh => (x.cosh(), x.sinh()),
    }
}

fn truth<const K: usize>(b: bool) -> Tangent<K> {
    Tangent::constant(f64::from(u8::from(b)))
}

/// Executes one instruction on tangent registers.
#[inline(always)]
pub(crate) fn step<const K: usize>(instr: &Instr, r: &[Tangent<K>]) -> Tangent<K> {
    let at = |i: u32| &r[i as usize];
    match *instr {
        Instr::Unary(op, a) => {
            let x = at(a);
            let (v, d) = unary_value_and_slope(op, x.re);
            Tangent::chain(v, d, x)
        }
        Instr::Binary(op, a, b) => binary(op, at(a), at(b)),
        Instr::AddConst(a, c) => {
            let x = at(a);
            Tangent {
                re: x.re + c,
                eps: x.eps,
            }
        }
        Instr::MulConst(a, c) => {
            let x = at(a);
            Tangent::chain(x.re * c, c, x)
        }
        Instr::ConstSub(c, a) => {
            let x = at(a);
            Tangent::chain(c - x.re, -1.0, x)
        }
        Instr::ConstDiv(c, a) => {
            let x = at(a);
            // Same rounding as the f64 path (`recip() * c`), so residuals agree bit for bit.
            let inv = x.re.recip();
            let v = inv * c;
            Tangent::chain(v, -v * inv, x)
        }
        Instr::PowI(a, n) => {
            let x = at(a);
            Tangent::chain(x.re.powi(n), f64::from(n) * x.re.powi(n - 1), x)
        }
        Instr::PowF(a, c) => {
            let x = at(a);
            Tangent::chain(x.re.powf(c), c * x.re.powf(c - 1.0), x)
        }
        Instr::Select(c, a, b) => {
            if at(c).re != 0.0 {
                *at(a)
            } else {
                *at(b)
            }
        }
        Instr::Compare(op, a, b) => truth(op.apply(at(a).re, at(b).re)),
        Instr::And(a, b) => truth(at(a).re != 0.0 && at(b).re != 0.0),
        Instr::Or(a, b) => truth(at(a).re != 0.0 || at(b).re != 0.0),
        Instr::Not(a) => truth(at(a).re == 0.0),
    }
}

#[inline(always)]
fn binary<const K: usize>(op: BinaryOp, x: &Tangent<K>, y: &Tangent<K>) -> Tangent<K> {
    match op {
        BinaryOp::Add => Tangent::combine(x.re + y.re, 1.0, x, 1.0, y),
        BinaryOp::Sub => Tangent::combine(x.re - y.re, 1.0, x, -1.0, y),
        BinaryOp::Mul => Tangent::combine(x.re * y.re, y.re, x, x.re, y),
        BinaryOp::Div => {
            let inv = 1.0 / y.re;
            let q = x.re / y.re;
            Tangent::combine(q, inv, x, -q * inv, y)
        }
        BinaryOp::Pow => {
            let v = x.re.powf(y.re);
            let dx = y.re * x.re.powf(y.re - 1.0);
            Tangent::combine(v, dx, x, v * x.re.ln(), y)
        }
        BinaryOp::Min => {
            if y.re < x.re {
                *y
            } else {
                *x
            }
        }
        BinaryOp::Max => {
            if y.re > x.re {
                *y
            } else {
                *x
            }
        }
    }
}
