//! The scalar expression arena that the flat model is written in.
//!
//! Why an arena: flattening unrolls FOR loops, arrays and SIGMA into hundreds of thousands of
//! scalar equations. Storing them as boxed trees costs one allocation per node and repeats every
//! shared subexpression; an append-only arena of small `Copy` nodes with typed `u32` ids is compact,
//! cheap to build, hash-consed (an identical node is stored once), and lets every later stage
//! (units, incidence, symbolic differentiation, the evaluation [`tape`](crate::tape)) walk it
//! without recursion, because **a node's operands always have smaller ids than the node itself**.
//!
//! # Leaves: what an expression can refer to
//!
//! Unknowns and data are referenced through [`Leaf`]:
//! - [`Leaf::Var`]`(VarId)`: the value of flat variable `VarId` (the index of the variable in the
//!   flat model's variable list; one global id space for every variable, whatever it becomes),
//! - [`Leaf::Der`]`(VarId)`: its time derivative `$v`,
//! - [`Leaf::Param`]`(ParamId)`: a parameter kept symbolic (index into the flat parameter list;
//!   the flattener may instead inline a parameter's value as a constant),
//! - [`Leaf::Time`]: the independent variable `TIME`.
//!
//! Whether a variable is differential (x), algebraic (z) or an input (u) is *not* stored in the
//! expression: classification happens after flattening. The classification lives in a
//! [`SlotLayout`](crate::tape::SlotLayout), which maps each leaf to a position (slot) in the one flat
//! value vector the tape reads, together with the slot's [`SlotKind`](crate::tape::SlotKind).
//!
//! # Real and boolean expressions
//!
//! Real-valued nodes are named by [`ExprId`]; boolean nodes (comparisons, AND, OR, NOT, TRUE,
//! FALSE) by [`CondId`], so a condition can never be used where a number is expected. Both live in
//! the same node vector. `IF c THEN a ELSE b` is [`Node::Select`]: the branch is chosen by the
//! condition evaluated on real parts (for a comparison `a > b`, the sign of `a - b`), and
//! derivatives are those of the chosen branch — a switched residual. Event handling (hysteresis)
//! belongs to the runtime.
//!
//! # Simplification
//!
//! The builder folds constants (only when the result is finite, so `1/0` or `LOG(-1)` stay as nodes
//! for the flattener to diagnose with a span), applies identities (`x+0`, `x*1`, `x*0`, `x-x`,
//! `x^0`, `x^1`, `--x`) and turns `x^c` with an integer constant `c` into [`Node::PowI`]. Operand
//! order is kept as written (no canonical reordering), so dumps read like the source. Builder
//! methods never fail; ids must come from the same arena (a foreign, out-of-range id is a
//! programming error and panics on indexing), and the arena holds at most `u32::MAX` nodes.
//!
//! # Example
//!
//! ```
//! use gmpc_compiler::expr::{ExprArena, VarId};
//! // Residual of  $h = (qin - k SQRT(h)) / A  with k = 0.5, A = 2.
//! let mut a = ExprArena::new();
//! let (h, qin) = (VarId(0), VarId(1));
//! let (dh, hv, qv) = (a.der(h), a.var(h), a.var(qin));
//! let k = a.constant(0.5);
//! let area = a.constant(2.0);
//! let root = a.sqrt(hv);
//! let out = a.mul(k, root);
//! let net = a.sub(qv, out);
//! let rhs = a.div(net, area);
//! let residual = a.sub(dh, rhs);
//! let value = a.eval_f64(residual, &mut |leaf| match leaf {
//!     gmpc_compiler::expr::Leaf::Der(_) => 0.1,
//!     gmpc_compiler::expr::Leaf::Var(v) if v == h => 4.0,
//!     _ => 1.5,
//! });
//! assert!((value - (0.1 - (1.5 - 0.5 * 2.0) / 2.0)).abs() < 1e-15);
//! ```

mod diff;
mod display;
mod fxhash;

pub use diff::{LeafDerivative, TimeDerivativeError};
pub use display::ExprDisplay;
pub(crate) use fxhash::{FxHashMap, FxHashSet};

/// A real-valued expression node in an [`ExprArena`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ExprId(pub u32);

/// A boolean expression node (condition of an IF) in an [`ExprArena`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CondId(pub u32);

/// A flat variable: index into the flat model's variable list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub u32);

/// A flat parameter kept symbolic: index into the flat model's parameter list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId(pub u32);

impl ExprId {
    /// The id as a `usize` index into [`ExprArena::nodes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl CondId {
    /// The id as a `usize` index into [`ExprArena::nodes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What an expression refers to besides constants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Leaf {
    /// The value of a flat variable.
    Var(VarId),
    /// The time derivative `$v` of a flat variable.
    Der(VarId),
    /// A symbolic parameter.
    Param(ParamId),
    /// The independent variable `TIME`.
    Time,
}

/// A real constant, stored by its bit pattern so that nodes can be hashed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Constant(u64);

impl Constant {
    /// Wraps a value; `-0.0` is stored as `0.0`.
    pub fn new(value: f64) -> Self {
        let value = if value == 0.0 { 0.0 } else { value };
        Constant(value.to_bits())
    }
    /// The value.
    pub fn value(self) -> f64 {
        f64::from_bits(self.0)
    }
}

/// One-argument real functions and operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnaryOp {
    /// `-a`
    Neg,
    /// `EXP(a)`
    Exp,
    /// `LOG(a)`, the natural logarithm
    Ln,
    /// `LOG10(a)`
    Log10,
    /// `SQRT(a)`
    Sqrt,
    /// `ABS(a)`
    Abs,
    /// `SGN(a)`: -1, 0 or 1 (derivative zero)
    Sgn,
    /// `SIN(a)`
    Sin,
    /// `COS(a)`
    Cos,
    /// `TAN(a)`
    Tan,
    /// `TANH(a)`
    Tanh,
    /// `ASIN(a)`
    Asin,
    /// `ACOS(a)`
    Acos,
    /// `ATAN(a)`
    Atan,
    /// `SINH(a)`
    Sinh,
    /// `COSH(a)`
    Cosh,
}

/// Two-argument real functions and operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinaryOp {
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `a ^ b` with a real exponent (an integer constant exponent becomes [`Node::PowI`])
    Pow,
    /// `MIN(a, b)` (ties choose `a`)
    Min,
    /// `MAX(a, b)` (ties choose `a`)
    Max,
}

/// Comparison operators of conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CmpOp {
    /// `a < b`
    Lt,
    /// `a <= b`
    Le,
    /// `a > b`
    Gt,
    /// `a >= b`
    Ge,
    /// `a == b`
    Eq,
    /// `a <> b`
    Ne,
}

impl CmpOp {
    /// Applies the comparison to two reals.
    pub fn apply(self, a: f64, b: f64) -> bool {
        match self {
            CmpOp::Lt => a < b,
            CmpOp::Le => a <= b,
            CmpOp::Gt => a > b,
            CmpOp::Ge => a >= b,
            CmpOp::Eq => a == b,
            CmpOp::Ne => a != b,
        }
    }
}

/// One node of the arena. Operands always have smaller ids than the node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A real constant.
    Const(Constant),
    /// A variable, derivative, parameter or time.
    Leaf(Leaf),
    /// `op(a)`
    Unary(UnaryOp, ExprId),
    /// `a op b`
    Binary(BinaryOp, ExprId, ExprId),
    /// `a ^ n` with an integer exponent.
    PowI(ExprId, i32),
    /// `IF c THEN a ELSE b`.
    Select(CondId, ExprId, ExprId),
    /// A boolean constant (boolean node).
    Bool(bool),
    /// `a op b` (boolean node).
    Compare(CmpOp, ExprId, ExprId),
    /// `c AND d` (boolean node).
    And(CondId, CondId),
    /// `c OR d` (boolean node).
    Or(CondId, CondId),
    /// `NOT c` (boolean node).
    Not(CondId),
}

impl Node {
    /// True for the boolean node kinds (named by [`CondId`]).
    pub fn is_boolean(&self) -> bool {
        matches!(
            self,
            Node::Bool(_) | Node::Compare(..) | Node::And(..) | Node::Or(..) | Node::Not(_)
        )
    }

    /// Calls `f` with the id of every operand (real and boolean alike, as raw indices).
    pub fn for_each_operand(&self, mut f: impl FnMut(u32)) {
        match *self {
            Node::Const(_) | Node::Leaf(_) | Node::Bool(_) => {}
            Node::Unary(_, a) | Node::PowI(a, _) => f(a.0),
            Node::Binary(_, a, b) | Node::Compare(_, a, b) => {
                f(a.0);
                f(b.0);
            }
            Node::Select(c, a, b) => {
                f(c.0);
                f(a.0);
                f(b.0);
            }
            Node::And(c, d) | Node::Or(c, d) => {
                f(c.0);
                f(d.0);
            }
            Node::Not(c) => f(c.0),
        }
    }
}

/// Applies a unary operator to a real (the reference semantics used for folding).
pub fn apply_unary(op: UnaryOp, a: f64) -> f64 {
    match op {
        UnaryOp::Neg => -a,
        UnaryOp::Exp => a.exp(),
        UnaryOp::Ln => a.ln(),
        UnaryOp::Log10 => a.log10(),
        UnaryOp::Sqrt => a.sqrt(),
        UnaryOp::Abs => a.abs(),
        UnaryOp::Sgn => {
            if a > 0.0 {
                1.0
            } else if a < 0.0 {
                -1.0
            } else {
                0.0
            }
        }
        UnaryOp::Sin => a.sin(),
        UnaryOp::Cos => a.cos(),
        UnaryOp::Tan => a.tan(),
        UnaryOp::Tanh => a.tanh(),
        UnaryOp::Asin => a.asin(),
        UnaryOp::Acos => a.acos(),
        UnaryOp::Atan => a.atan(),
        UnaryOp::Sinh => a.sinh(),
        UnaryOp::Cosh => a.cosh(),
    }
}

/// Applies a binary operator to reals (the reference semantics used for folding).
pub fn apply_binary(op: BinaryOp, a: f64, b: f64) -> f64 {
    match op {
        BinaryOp::Add => a + b,
        BinaryOp::Sub => a - b,
        BinaryOp::Mul => a * b,
        BinaryOp::Div => a / b,
        BinaryOp::Pow => a.powf(b),
        BinaryOp::Min => {
            if b < a {
                b
            } else {
                a
            }
        }
        BinaryOp::Max => {
            if b > a {
                b
            } else {
                a
            }
        }
    }
}

fn hash_node(node: &Node) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = fxhash::FxHasher::default();
    node.hash(&mut h);
    // FxHash's last step is a multiply, so its high bits (which hashbrown uses to pick a
    // bucket's control byte) barely depend on the low bits of sequential operand ids; nodes
    // that differ only there collided, and interning grew superlinearly. The murmur3
    // finaliser mixes every input bit into every output bit.
    let mut x = h.finish();
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

/// The append-only, hash-consed store of expression nodes.
#[derive(Clone, Debug, Default)]
pub struct ExprArena {
    nodes: Vec<Node>,
    /// Ids of interned nodes, hashed by node content: 4 bytes an entry instead of a copy of the
    /// node, so the table stays cache-friendly at millions of nodes.
    interned: hashbrown::HashTable<u32>,
}

impl ExprArena {
    /// An empty arena.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty arena with room for `nodes` nodes (avoids rehashing while a large model is
    /// flattened).
    pub fn with_capacity(nodes: usize) -> Self {
        ExprArena {
            nodes: Vec::with_capacity(nodes),
            interned: hashbrown::HashTable::with_capacity(nodes),
        }
    }

    /// Number of nodes stored (real and boolean).
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// True when no node has been added.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// All nodes, indexable by [`ExprId::index`] / [`CondId::index`].
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The node of a real expression.
    pub fn node(&self, e: ExprId) -> Node {
        self.nodes[e.index()]
    }

    /// The node of a condition.
    pub fn cond_node(&self, c: CondId) -> Node {
        self.nodes[c.index()]
    }

    /// The value if `e` is a constant.
    pub fn as_constant(&self, e: ExprId) -> Option<f64> {
        match self.node(e) {
            Node::Const(c) => Some(c.value()),
            _ => None,
        }
    }

    /// The value if `c` is a boolean constant.
    pub fn as_bool(&self, c: CondId) -> Option<bool> {
        match self.cond_node(c) {
            Node::Bool(b) => Some(b),
            _ => None,
        }
    }

    fn intern(&mut self, node: Node) -> u32 {
        let hash = hash_node(&node);
        let ExprArena { nodes, interned } = self;
        if let Some(&id) = interned.find(hash, |&id| nodes[id as usize] == node) {
            return id;
        }
        let id = u32::try_from(nodes.len()).expect("expression arena exceeds u32::MAX nodes");
        nodes.push(node);
        interned.insert_unique(hash, id, |&other| hash_node(&nodes[other as usize]));
        id
    }

    fn real(&mut self, node: Node) -> ExprId {
        ExprId(self.intern(node))
    }

    fn boolean(&mut self, node: Node) -> CondId {
        CondId(self.intern(node))
    }

    fn is_const(&self, e: ExprId, value: f64) -> bool {
        self.as_constant(e) == Some(value)
    }

    // ----- leaves and constants -------------------------------------------------------------

    /// A real constant.
    pub fn constant(&mut self, value: f64) -> ExprId {
        self.real(Node::Const(Constant::new(value)))
    }

    /// A leaf (variable, derivative, parameter or time).
    pub fn leaf(&mut self, leaf: Leaf) -> ExprId {
        self.real(Node::Leaf(leaf))
    }

    /// The value of flat variable `v`.
    pub fn var(&mut self, v: VarId) -> ExprId {
        self.leaf(Leaf::Var(v))
    }

    /// The time derivative `$v`.
    pub fn der(&mut self, v: VarId) -> ExprId {
        self.leaf(Leaf::Der(v))
    }

    /// A symbolic parameter.
    pub fn param(&mut self, p: ParamId) -> ExprId {
        self.leaf(Leaf::Param(p))
    }

    /// `TIME`.
    pub fn time(&mut self) -> ExprId {
        self.leaf(Leaf::Time)
    }

    // ----- arithmetic -----------------------------------------------------------------------

    /// `op(a)`, with folding.
    pub fn unary(&mut self, op: UnaryOp, a: ExprId) -> ExprId {
        if let Some(x) = self.as_constant(a) {
            let y = apply_unary(op, x);
            if y.is_finite() {
                return self.constant(y);
            }
        }
        if op == UnaryOp::Neg
            && let Node::Unary(UnaryOp::Neg, inner) = self.node(a)
        {
            return inner;
        }
        self.real(Node::Unary(op, a))
    }

    /// `a op b`, with folding and identities.
    pub fn binary(&mut self, op: BinaryOp, a: ExprId, b: ExprId) -> ExprId {
        if let (Some(x), Some(y)) = (self.as_constant(a), self.as_constant(b)) {
            let z = apply_binary(op, x, y);
            if z.is_finite() {
                return self.constant(z);
            }
        }
        if let Some(simplified) = self.identity(op, a, b) {
            return simplified;
        }
        if op == BinaryOp::Pow
            && let Some(n) = self.as_constant(b)
            && n.fract() == 0.0
            && n.abs() <= f64::from(i32::MAX)
        {
            return self.powi(a, n as i32);
        }
        self.real(Node::Binary(op, a, b))
    }

    fn identity(&mut self, op: BinaryOp, a: ExprId, b: ExprId) -> Option<ExprId> {
        match op {
            BinaryOp::Add if self.is_const(a, 0.0) => Some(b),
            BinaryOp::Add | BinaryOp::Sub if self.is_const(b, 0.0) => Some(a),
            BinaryOp::Sub if self.is_const(a, 0.0) => Some(self.unary(UnaryOp::Neg, b)),
            BinaryOp::Sub if a == b => Some(self.constant(0.0)),
            BinaryOp::Mul if self.is_const(a, 0.0) || self.is_const(b, 0.0) => {
                Some(self.constant(0.0))
            }
            BinaryOp::Mul if self.is_const(a, 1.0) => Some(b),
            BinaryOp::Mul | BinaryOp::Div if self.is_const(b, 1.0) => Some(a),
            BinaryOp::Mul if self.is_const(a, -1.0) => Some(self.unary(UnaryOp::Neg, b)),
            BinaryOp::Mul if self.is_const(b, -1.0) => Some(self.unary(UnaryOp::Neg, a)),
            BinaryOp::Min | BinaryOp::Max if a == b => Some(a),
            _ => None,
        }
    }

    /// `a ^ n` with an integer exponent.
    pub fn powi(&mut self, a: ExprId, n: i32) -> ExprId {
        match n {
            0 => return self.constant(1.0),
            1 => return a,
            _ => {}
        }
        if let Some(x) = self.as_constant(a) {
            let y = x.powi(n);
            if y.is_finite() {
                return self.constant(y);
            }
        }
        self.real(Node::PowI(a, n))
    }

    /// `a + b`
    pub fn add(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Add, a, b)
    }
    /// `a - b`
    pub fn sub(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Sub, a, b)
    }
    /// `a * b`
    pub fn mul(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Mul, a, b)
    }
    /// `a / b`
    pub fn div(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Div, a, b)
    }
    /// `a ^ b` (an integer constant `b` gives [`Node::PowI`]).
    pub fn pow(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Pow, a, b)
    }
    /// `-a`
    pub fn neg(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Neg, a)
    }
    /// `MIN(a, b)`
    pub fn min(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Min, a, b)
    }
    /// `MAX(a, b)`
    pub fn max(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.binary(BinaryOp::Max, a, b)
    }
    /// `EXP(a)`
    pub fn exp(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Exp, a)
    }
    /// `LOG(a)` (natural logarithm)
    pub fn ln(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Ln, a)
    }
    /// `SQRT(a)`
    pub fn sqrt(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Sqrt, a)
    }

    /// `LOG10(a)`
    pub fn log10(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Log10, a)
    }
    /// `ABS(a)`
    pub fn abs(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Abs, a)
    }
    /// `SGN(a)`
    pub fn sgn(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Sgn, a)
    }
    /// `SIN(a)`
    pub fn sin(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Sin, a)
    }
    /// `COS(a)`
    pub fn cos(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Cos, a)
    }
    /// `TAN(a)`
    pub fn tan(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Tan, a)
    }
    /// `TANH(a)`
    pub fn tanh(&mut self, a: ExprId) -> ExprId {
        self.unary(UnaryOp::Tanh, a)
    }

    /// The sum of `terms` (SIGMA); zero for no terms.
    pub fn sum(&mut self, terms: impl IntoIterator<Item = ExprId>) -> ExprId {
        let mut acc: Option<ExprId> = None;
        for t in terms {
            acc = Some(match acc {
                None => t,
                Some(s) => self.add(s, t),
            });
        }
        acc.unwrap_or_else(|| self.constant(0.0))
    }

    /// The product of `factors` (PRODUCT); one for no factors.
    pub fn product(&mut self, factors: impl IntoIterator<Item = ExprId>) -> ExprId {
        let mut acc: Option<ExprId> = None;
        for f in factors {
            acc = Some(match acc {
                None => f,
                Some(p) => self.mul(p, f),
            });
        }
        acc.unwrap_or_else(|| self.constant(1.0))
    }

    // ----- conditions -----------------------------------------------------------------------

    /// `TRUE` or `FALSE`.
    pub fn bool_const(&mut self, value: bool) -> CondId {
        self.boolean(Node::Bool(value))
    }

    /// `a op b`, folded when both sides are constants.
    pub fn compare(&mut self, op: CmpOp, a: ExprId, b: ExprId) -> CondId {
        if let (Some(x), Some(y)) = (self.as_constant(a), self.as_constant(b)) {
            return self.bool_const(op.apply(x, y));
        }
        self.boolean(Node::Compare(op, a, b))
    }

    /// `c AND d`
    pub fn and(&mut self, c: CondId, d: CondId) -> CondId {
        match (self.as_bool(c), self.as_bool(d)) {
            (Some(false), _) | (_, Some(false)) => self.bool_const(false),
            (Some(true), _) => d,
            (_, Some(true)) => c,
            _ => self.boolean(Node::And(c, d)),
        }
    }

    /// `c OR d`
    pub fn or(&mut self, c: CondId, d: CondId) -> CondId {
        match (self.as_bool(c), self.as_bool(d)) {
            (Some(true), _) | (_, Some(true)) => self.bool_const(true),
            (Some(false), _) => d,
            (_, Some(false)) => c,
            _ => self.boolean(Node::Or(c, d)),
        }
    }

    /// `NOT c`
    pub fn not(&mut self, c: CondId) -> CondId {
        match self.cond_node(c) {
            Node::Bool(b) => self.bool_const(!b),
            Node::Not(inner) => inner,
            _ => self.boolean(Node::Not(c)),
        }
    }

    /// `IF c THEN a ELSE b` (a switched expression).
    pub fn select(&mut self, c: CondId, a: ExprId, b: ExprId) -> ExprId {
        match self.as_bool(c) {
            Some(true) => a,
            Some(false) => b,
            None if a == b => a,
            None => self.real(Node::Select(c, a, b)),
        }
    }

    // ----- queries --------------------------------------------------------------------------

    /// The distinct leaves reachable from `roots` (including through conditions), sorted.
    /// This is the structural incidence of an equation.
    pub fn leaves(&self, roots: &[ExprId]) -> Vec<Leaf> {
        let mut out = Vec::new();
        self.for_each_reachable(roots.iter().map(|r| r.0), |_, node| {
            if let Node::Leaf(l) = node {
                out.push(l);
            }
        });
        out.sort_unstable();
        out
    }

    /// Visits every node reachable from `roots` exactly once, in increasing id order (operands
    /// before users).
    pub fn for_each_reachable(
        &self,
        roots: impl IntoIterator<Item = u32>,
        mut visit: impl FnMut(u32, Node),
    ) {
        let mut reachable: Vec<u32> = Vec::new();
        let mut seen = FxHashSet::default();
        let mut stack: Vec<u32> = roots.into_iter().collect();
        while let Some(id) = stack.pop() {
            if seen.insert(id) {
                reachable.push(id);
                self.nodes[id as usize].for_each_operand(|o| stack.push(o));
            }
        }
        reachable.sort_unstable();
        for id in reachable {
            visit(id, self.nodes[id as usize]);
        }
    }

    /// The switching functions of the conditions reachable from `roots`: for every distinct
    /// comparison `a op b`, the expression `a - b`, whose sign change is the event the runtime
    /// locates (root finding) before switching branches. Sorted by comparison node id.
    pub fn switching_functions(&mut self, roots: &[ExprId]) -> Vec<ExprId> {
        let mut comparisons = Vec::new();
        self.for_each_reachable(roots.iter().map(|r| r.0), |_, node| {
            if let Node::Compare(_, a, b) = node {
                comparisons.push((a, b));
            }
        });
        let mut out: Vec<ExprId> = Vec::with_capacity(comparisons.len());
        for (a, b) in comparisons {
            let g = self.sub(a, b);
            if !out.contains(&g) && self.as_constant(g).is_none() {
                out.push(g);
            }
        }
        out
    }

    /// Evaluates `e` with plain `f64` arithmetic, reading leaves from `leaf_value`. This is the
    /// reference evaluator (a straightforward walk, allocating); the fast path is the
    /// [`Tape`](crate::tape::Tape).
    pub fn eval_f64(&self, e: ExprId, leaf_value: &mut dyn FnMut(Leaf) -> f64) -> f64 {
        let mut values: FxHashMap<u32, f64> = FxHashMap::default();
        self.for_each_reachable([e.0], |id, node| {
            let v = |x: u32| values[&x];
            let value = match node {
                Node::Const(c) => c.value(),
                Node::Leaf(l) => leaf_value(l),
                Node::Unary(op, a) => apply_unary(op, v(a.0)),
                Node::Binary(op, a, b) => apply_binary(op, v(a.0), v(b.0)),
                Node::PowI(a, n) => v(a.0).powi(n),
                Node::Select(c, a, b) => {
                    if v(c.0) != 0.0 {
                        v(a.0)
                    } else {
                        v(b.0)
                    }
                }
                Node::Bool(b) => f64::from(u8::from(b)),
                Node::Compare(op, a, b) => f64::from(u8::from(op.apply(v(a.0), v(b.0)))),
                Node::And(c, d) => f64::from(u8::from(v(c.0) != 0.0 && v(d.0) != 0.0)),
                Node::Or(c, d) => f64::from(u8::from(v(c.0) != 0.0 || v(d.0) != 0.0)),
                Node::Not(c) => f64::from(u8::from(v(c.0) == 0.0)),
            };
            values.insert(id, value);
        });
        values[&e.0]
    }

    /// A `Display` adaptor printing `e` in `.gpm` syntax, naming leaves with `name`.
    pub fn display<'a, F>(&'a self, e: ExprId, name: F) -> ExprDisplay<'a, F>
    where
        F: Fn(Leaf, &mut std::fmt::Formatter<'_>) -> std::fmt::Result,
    {
        ExprDisplay::new(self, e.0, name)
    }
}

#[cfg(test)]
mod tests;
