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

use crate::expr::{UnaryOp, apply_unary};
use crate::tape::{Code, Op};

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

fn truth<const K: usize>(b: bool) -> Tangent<K> {
    Tangent::constant(f64::from(u8::from(b)))
}

/// Executes one op on tangent registers.
#[inline(always)]
#[expect(
    clippy::too_many_lines,
    reason = "one arm per opcode: the single flat dispatch is the point"
)]
pub(crate) fn step<const K: usize>(
    op: &Op,
    r: &[Tangent<K>],
    imm: &[f64],
    pairs: &[[u32; 2]],
) -> Tangent<K> {
    let x = &r[op.a as usize];
    let y = || &r[op.b as usize];
    let k = || imm[op.b as usize];
    match op.code {
        Code::Add => {
            let y = y();
            Tangent::combine(x.re + y.re, 1.0, x, 1.0, y)
        }
        Code::Sub => {
            let y = y();
            Tangent::combine(x.re - y.re, 1.0, x, -1.0, y)
        }
        Code::Mul => {
            let y = y();
            Tangent::combine(x.re * y.re, y.re, x, x.re, y)
        }
        Code::Div => {
            let y = y();
            let inv = 1.0 / y.re;
            let q = x.re / y.re;
            Tangent::combine(q, inv, x, -q * inv, y)
        }
        Code::Pow => {
            let y = y();
            let v = x.re.powf(y.re);
            let dx = y.re * x.re.powf(y.re - 1.0);
            Tangent::combine(v, dx, x, v * x.re.ln(), y)
        }
        Code::Min => {
            let y = y();
            if y.re < x.re { *y } else { *x }
        }
        Code::Max => {
            let y = y();
            if y.re > x.re { *y } else { *x }
        }
        Code::AddConst => Tangent {
            re: x.re + k(),
            eps: x.eps,
        },
        Code::MulConst => {
            let c = k();
            Tangent::chain(x.re * c, c, x)
        }
        Code::ConstSub => Tangent::chain(k() - x.re, -1.0, x),
        Code::ConstDiv => {
            // Same rounding as the f64 path (`recip() * c`), so residuals agree bit for bit.
            let inv = x.re.recip();
            let v = inv * k();
            Tangent::chain(v, -v * inv, x)
        }
        Code::PowI => {
            let n = op.b as i32;
            Tangent::chain(x.re.powi(n), f64::from(n) * x.re.powi(n - 1), x)
        }
        Code::PowF => {
            let c = k();
            Tangent::chain(x.re.powf(c), c * x.re.powf(c - 1.0), x)
        }
        Code::Select => {
            let [then, otherwise] = pairs[op.b as usize];
            if x.re != 0.0 {
                r[then as usize]
            } else {
                r[otherwise as usize]
            }
        }
        Code::Lt => truth(x.re < y().re),
        Code::Le => truth(x.re <= y().re),
        Code::Gt => truth(x.re > y().re),
        Code::Ge => truth(x.re >= y().re),
        Code::Eq => truth(x.re == y().re),
        Code::Ne => truth(x.re != y().re),
        Code::And => truth(x.re != 0.0 && y().re != 0.0),
        Code::Or => truth(x.re != 0.0 || y().re != 0.0),
        Code::Not => truth(x.re == 0.0),
        // Unary functions: value and slope at x.re (the rules num-dual applies).
        Code::Neg => Tangent::chain(-x.re, -1.0, x),
        Code::Exp => {
            let e = x.re.exp();
            Tangent::chain(e, e, x)
        }
        Code::Ln => Tangent::chain(x.re.ln(), 1.0 / x.re, x),
        Code::Log10 => Tangent::chain(x.re.log10(), 1.0 / (x.re * std::f64::consts::LN_10), x),
        Code::Sqrt => {
            let s = x.re.sqrt();
            Tangent::chain(s, 0.5 / s, x)
        }
        Code::Abs => Tangent::chain(x.re.abs(), if x.re < 0.0 { -1.0 } else { 1.0 }, x),
        Code::Sgn => Tangent::chain(apply_unary(UnaryOp::Sgn, x.re), 0.0, x),
        Code::Sin => {
            let (s, c) = x.re.sin_cos();
            Tangent::chain(s, c, x)
        }
        Code::Cos => {
            let (s, c) = x.re.sin_cos();
            Tangent::chain(c, -s, x)
        }
        Code::Tan => {
            let t = x.re.tan();
            Tangent::chain(t, 1.0 + t * t, x)
        }
        Code::Tanh => {
            let t = x.re.tanh();
            Tangent::chain(t, 1.0 - t * t, x)
        }
        Code::Asin => Tangent::chain(x.re.asin(), 1.0 / (1.0 - x.re * x.re).sqrt(), x),
        Code::Acos => Tangent::chain(x.re.acos(), -1.0 / (1.0 - x.re * x.re).sqrt(), x),
        Code::Atan => Tangent::chain(x.re.atan(), 1.0 / (1.0 + x.re * x.re), x),
        Code::Sinh => Tangent::chain(x.re.sinh(), x.re.cosh(), x),
        Code::Cosh => Tangent::chain(x.re.cosh(), x.re.sinh(), x),
    }
}
