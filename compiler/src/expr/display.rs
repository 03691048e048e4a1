//! Printing expressions in `.gpm` syntax for dumps (`--emit flat`) and diagnostics.
//!
//! The printer uses an explicit work stack instead of recursion, because flattened SIGMAs build
//! left-leaning chains as deep as the array is long. Parentheses are emitted only where operator
//! precedence requires them, so the output is stable and readable.

use std::fmt;

use super::{BinaryOp, CmpOp, ExprArena, Leaf, Node, UnaryOp};

/// `Display` adaptor returned by [`ExprArena::display`].
pub struct ExprDisplay<'a, F> {
    arena: &'a ExprArena,
    root: u32,
    name: F,
}

impl<'a, F> ExprDisplay<'a, F> {
    pub(super) fn new(arena: &'a ExprArena, root: u32, name: F) -> Self {
        Self { arena, root, name }
    }
}

enum Item {
    Node { id: u32, min_prec: u8 },
    Text(&'static str),
    Exponent(i32),
}

const P_OR: u8 = 1;
const P_AND: u8 = 2;
const P_NOT: u8 = 3;
const P_CMP: u8 = 4;
const P_ADD: u8 = 5;
const P_MUL: u8 = 6;
const P_NEG: u8 = 7;
const P_POW: u8 = 8;
const P_ATOM: u8 = 9;

fn precedence(node: &Node) -> u8 {
    match node {
        Node::Binary(BinaryOp::Add | BinaryOp::Sub, ..) => P_ADD,
        Node::Binary(BinaryOp::Mul | BinaryOp::Div, ..) => P_MUL,
        Node::Binary(BinaryOp::Pow, ..) | Node::PowI(..) => P_POW,
        Node::Unary(UnaryOp::Neg, _) => P_NEG,
        Node::Const(c) if c.value() < 0.0 => P_NEG,
        Node::Or(..) => P_OR,
        Node::And(..) => P_AND,
        Node::Not(_) => P_NOT,
        Node::Compare(..) => P_CMP,
        // A conditional inside a larger expression is always bracketed.
        Node::Select(..) => 0,
        _ => P_ATOM,
    }
}

fn function_name(op: UnaryOp) -> &'static str {
    match op {
        UnaryOp::Neg => "-",
        UnaryOp::Exp => "EXP(",
        UnaryOp::Ln => "LOG(",
        UnaryOp::Log10 => "LOG10(",
        UnaryOp::Sqrt => "SQRT(",
        UnaryOp::Abs => "ABS(",
        UnaryOp::Sgn => "SGN(",
        UnaryOp::Sin => "SIN(",
        UnaryOp::Cos => "COS(",
        UnaryOp::Tan => "TAN(",
        UnaryOp::Tanh => "TANH(",
        UnaryOp::Asin => "ASIN(",
        UnaryOp::Acos => "ACOS(",
        UnaryOp::Atan => "ATAN(",
        UnaryOp::Sinh => "SINH(",
        UnaryOp::Cosh => "COSH(",
    }
}

fn cmp_text(op: CmpOp) -> &'static str {
    match op {
        CmpOp::Lt => " < ",
        CmpOp::Le => " <= ",
        CmpOp::Gt => " > ",
        CmpOp::Ge => " >= ",
        CmpOp::Eq => " == ",
        CmpOp::Ne => " <> ",
    }
}

impl<F> fmt::Display for ExprDisplay<'_, F>
where
    F: Fn(Leaf, &mut fmt::Formatter<'_>) -> fmt::Result,
{
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut stack = vec![Item::Node {
            id: self.root,
            min_prec: 0,
        }];
        while let Some(item) = stack.pop() {
            let (id, min_prec) = match item {
                Item::Text(t) => {
                    f.write_str(t)?;
                    continue;
                }
                Item::Exponent(n) if n < 0 => {
                    write!(f, "^({n})")?;
                    continue;
                }
                Item::Exponent(n) => {
                    write!(f, "^{n}")?;
                    continue;
                }
                Item::Node { id, min_prec } => (id, min_prec),
            };
            let node = self.arena.nodes()[id as usize];
            let prec = precedence(&node);
            let parens = prec < min_prec;
            if parens {
                f.write_str("(")?;
                stack.push(Item::Text(")"));
            }
            // Items are pushed in reverse order of printing.
            let push = |stack: &mut Vec<Item>, id: u32, min_prec: u8| {
                stack.push(Item::Node { id, min_prec });
            };
            match node {
                Node::Const(c) => write!(f, "{}", c.value())?,
                Node::Leaf(l) => (self.name)(l, f)?,
                Node::Bool(b) => f.write_str(if b { "TRUE" } else { "FALSE" })?,
                Node::Unary(UnaryOp::Neg, a) => {
                    f.write_str("-")?;
                    push(&mut stack, a.0, P_POW);
                }
                Node::Unary(op, a) => {
                    f.write_str(function_name(op))?;
                    stack.push(Item::Text(")"));
                    push(&mut stack, a.0, 0);
                }
                Node::PowI(a, n) => {
                    stack.push(Item::Exponent(n));
                    push(&mut stack, a.0, P_ATOM);
                }
                Node::Binary(op, a, b) => {
                    let (text, lp, rp) = match op {
                        BinaryOp::Add => (" + ", P_ADD, P_ADD),
                        BinaryOp::Sub => (" - ", P_ADD, P_MUL),
                        BinaryOp::Mul => (" * ", P_MUL, P_MUL),
                        BinaryOp::Div => (" / ", P_MUL, P_NEG),
                        BinaryOp::Pow => ("^", P_ATOM, P_NEG),
                        BinaryOp::Min => (", ", 0, 0),
                        BinaryOp::Max => (", ", 0, 0),
                    };
                    match op {
                        BinaryOp::Min | BinaryOp::Max => {
                            f.write_str(if op == BinaryOp::Min { "MIN(" } else { "MAX(" })?;
                            stack.push(Item::Text(")"));
                        }
                        _ => {}
                    }
                    push(&mut stack, b.0, rp);
                    stack.push(Item::Text(text));
                    push(&mut stack, a.0, lp);
                }
                Node::Select(c, a, b) => {
                    f.write_str("IF ")?;
                    push(&mut stack, b.0, 0);
                    stack.push(Item::Text(" ELSE "));
                    push(&mut stack, a.0, 0);
                    stack.push(Item::Text(" THEN "));
                    push(&mut stack, c.0, 0);
                }
                Node::Compare(op, a, b) => {
                    push(&mut stack, b.0, P_ADD);
                    stack.push(Item::Text(cmp_text(op)));
                    push(&mut stack, a.0, P_ADD);
                }
                Node::And(c, d) | Node::Or(c, d) => {
                    let (text, p) = if matches!(node, Node::And(..)) {
                        (" AND ", P_AND)
                    } else {
                        (" OR ", P_OR)
                    };
                    push(&mut stack, d.0, p + 1);
                    stack.push(Item::Text(text));
                    push(&mut stack, c.0, p);
                }
                Node::Not(c) => {
                    f.write_str("NOT ")?;
                    push(&mut stack, c.0, P_NOT);
                }
            }
        }
        Ok(())
    }
}
