//! Symbolic differentiation inside the arena: the time derivative of an equation (x → x', for
//! index reduction by Pantelides' algorithm) and partial derivatives with respect to a leaf.
//!
//! Derivatives are built with the folding builder, so the zero derivatives of constants vanish
//! and the result is as small as the chain rule allows. The walk visits reachable nodes in
//! increasing id order (operands first), so it needs no recursion. A `Select` differentiates to a
//! `Select` of the branch derivatives under the same condition (derivative of the active branch);
//! `SGN` has derivative zero; `MIN`/`MAX` pick the derivative of the chosen operand.

/// The callback giving each leaf's derivative to [`ExprArena::differentiate`].
pub type LeafDerivative<'a, E> = dyn FnMut(&mut ExprArena, Leaf) -> Result<Option<ExprId>, E> + 'a;

use super::{BinaryOp, CmpOp, ExprArena, ExprId, FxHashMap, Leaf, Node, UnaryOp, VarId};

/// Why a time derivative could not be formed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TimeDerivativeError {
    /// The expression contains `$v` and no variable for `$$v` was supplied.
    #[error("the expression contains $v{} and no second derivative was supplied for it", .0.0)]
    SecondDerivative(VarId),
}

impl ExprArena {
    /// The derivative of `e` by the chain rule, where `leaf_derivative(arena, leaf)` returns the
    /// derivative of each leaf (`Ok(None)` meaning zero). Boolean parts are not differentiated.
    pub fn differentiate<E>(
        &mut self,
        e: ExprId,
        leaf_derivative: &mut LeafDerivative<'_, E>,
    ) -> Result<ExprId, E> {
        let mut order = Vec::new();
        self.for_each_reachable([e.0], |id, node| {
            if !node.is_boolean() {
                order.push((id, node));
            }
        });
        let zero = self.constant(0.0);
        let mut d: FxHashMap<u32, ExprId> = FxHashMap::default();
        d.reserve(order.len());
        for (id, node) in order {
            let de = match node {
                Node::Const(_) => zero,
                Node::Leaf(l) => leaf_derivative(self, l)?.unwrap_or(zero),
                Node::Unary(op, a) => self.d_unary(op, a, d[&a.0]),
                Node::Binary(op, a, b) => self.d_binary(op, a, b, d[&a.0], d[&b.0]),
                Node::PowI(a, n) => {
                    let n_f = self.constant(f64::from(n));
                    let p = self.powi(a, n - 1);
                    let np = self.mul(n_f, p);
                    self.mul(np, d[&a.0])
                }
                Node::Select(c, a, b) => self.select(c, d[&a.0], d[&b.0]),
                Node::Bool(_) | Node::Compare(..) | Node::And(..) | Node::Or(..) | Node::Not(_) => {
                    unreachable!("boolean nodes are filtered above")
                }
            };
            d.insert(id, de);
        }
        Ok(d[&e.0])
    }

    /// `d e / d t` with `x → $x`, `TIME → 1`, parameters constant, and `$v → second(v)` (the
    /// caller's variable for the second derivative, e.g. a new dummy-derivative variable; `None`
    /// is reported as [`TimeDerivativeError::SecondDerivative`]).
    pub fn time_derivative(
        &mut self,
        e: ExprId,
        second: &mut dyn FnMut(VarId) -> Option<ExprId>,
    ) -> Result<ExprId, TimeDerivativeError> {
        self.differentiate(e, &mut |arena: &mut ExprArena, leaf| match leaf {
            Leaf::Var(v) => Ok(Some(arena.der(v))),
            Leaf::Der(v) => second(v)
                .map(Some)
                .ok_or(TimeDerivativeError::SecondDerivative(v)),
            Leaf::Param(_) => Ok(None),
            Leaf::Time => Ok(Some(arena.constant(1.0))),
        })
    }

    /// The partial derivative `∂e/∂wrt`, every other leaf held constant.
    pub fn partial(&mut self, e: ExprId, wrt: Leaf) -> ExprId {
        let result: Result<ExprId, std::convert::Infallible> = self
            .differentiate(e, &mut |arena: &mut ExprArena, leaf| {
                Ok((leaf == wrt).then(|| arena.constant(1.0)))
            });
        match result {
            Ok(id) => id,
            Err(never) => match never {},
        }
    }

    fn d_unary(&mut self, op: UnaryOp, a: ExprId, da: ExprId) -> ExprId {
        if self.as_constant(da) == Some(0.0) {
            return da;
        }
        let factor = match op {
            UnaryOp::Neg => return self.neg(da),
            UnaryOp::Exp => self.exp(a),
            UnaryOp::Ln => return self.div(da, a),
            UnaryOp::Log10 => {
                let ln10 = self.constant(std::f64::consts::LN_10);
                let den = self.mul(a, ln10);
                return self.div(da, den);
            }
            UnaryOp::Sqrt => {
                let s = self.sqrt(a);
                let two = self.constant(2.0);
                let den = self.mul(two, s);
                return self.div(da, den);
            }
            UnaryOp::Abs => self.unary(UnaryOp::Sgn, a),
            UnaryOp::Sgn => return self.constant(0.0),
            UnaryOp::Sin => self.unary(UnaryOp::Cos, a),
            UnaryOp::Cos => {
                let s = self.unary(UnaryOp::Sin, a);
                self.neg(s)
            }
            UnaryOp::Tan => {
                let c = self.unary(UnaryOp::Cos, a);
                let c2 = self.powi(c, 2);
                return self.div(da, c2);
            }
            UnaryOp::Tanh => {
                let t = self.unary(UnaryOp::Tanh, a);
                let t2 = self.powi(t, 2);
                let one = self.constant(1.0);
                self.sub(one, t2)
            }
            UnaryOp::Asin | UnaryOp::Acos => {
                let a2 = self.powi(a, 2);
                let one = self.constant(1.0);
                let r = self.sub(one, a2);
                let s = self.sqrt(r);
                let q = self.div(da, s);
                return if op == UnaryOp::Asin { q } else { self.neg(q) };
            }
            UnaryOp::Atan => {
                let a2 = self.powi(a, 2);
                let one = self.constant(1.0);
                let den = self.add(one, a2);
                return self.div(da, den);
            }
            UnaryOp::Sinh => self.unary(UnaryOp::Cosh, a),
            UnaryOp::Cosh => self.unary(UnaryOp::Sinh, a),
        };
        self.mul(factor, da)
    }

    fn d_binary(&mut self, op: BinaryOp, a: ExprId, b: ExprId, da: ExprId, db: ExprId) -> ExprId {
        match op {
            BinaryOp::Add => self.add(da, db),
            BinaryOp::Sub => self.sub(da, db),
            BinaryOp::Mul => {
                let l = self.mul(da, b);
                let r = self.mul(a, db);
                self.add(l, r)
            }
            BinaryOp::Div => {
                // (da*b - a*db) / b^2  ==  da/b - (a/b)*db/b
                let q = self.div(a, b);
                let t1 = self.div(da, b);
                let qdb = self.mul(q, db);
                let t2 = self.div(qdb, b);
                self.sub(t1, t2)
            }
            BinaryOp::Pow => {
                // d(a^b) = b a^(b-1) da + a^b ln(a) db
                let one = self.constant(1.0);
                let bm1 = self.sub(b, one);
                let p = self.pow(a, bm1);
                let bp = self.mul(b, p);
                let t1 = self.mul(bp, da);
                if self.as_constant(db) == Some(0.0) {
                    return t1;
                }
                let ab = self.pow(a, b);
                let ln_a = self.ln(a);
                let f = self.mul(ab, ln_a);
                let t2 = self.mul(f, db);
                self.add(t1, t2)
            }
            BinaryOp::Min | BinaryOp::Max => {
                // Matches apply_binary: b is chosen only when strictly smaller (larger).
                let cmp = if op == BinaryOp::Min {
                    CmpOp::Lt
                } else {
                    CmpOp::Gt
                };
                let c = self.compare(cmp, b, a);
                self.select(c, db, da)
            }
        }
    }
}
