//! The executable instruction format: one flat opcode and three `u32` fields, 16 bytes.
//!
//! Why not execute [`Instr`] directly: it nests the operator (`Binary(BinaryOp, ..)`,
//! `Unary(UnaryOp, ..)`), so each step dispatches twice, and its `f64` immediates make it 16
//! bytes before the destination register, 24 with it. Here the operator *is* the opcode (one
//! jump table per step), the destination is a field, and immediates live in a side table
//! (`Program::imm`, indexed by `b`), so a step reads 16 bytes. The SSA [`Instr`] list stays the
//! form the analyses walk; this is only what the evaluators run.
//!
//! Field use: `a` is the first register operand; `b` the second register operand, or the index
//! of the immediate (`AddConst`, `MulConst`, `ConstSub`, `ConstDiv`, `PowF`), or the exponent
//! (`PowI`, as `i32` bits), or for `Select` the index of its `[then, else]` register pair in
//! `Program::pairs` (`a` is the condition).

use super::Instr;
use crate::expr::{BinaryOp, CmpOp, UnaryOp};

/// One flat opcode per operation.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Code {
    Neg,
    Exp,
    Ln,
    Log10,
    Sqrt,
    Abs,
    Sgn,
    Sin,
    Cos,
    Tan,
    Tanh,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Min,
    Max,
    AddConst,
    MulConst,
    /// `imm - a`
    ConstSub,
    /// `imm / a`
    ConstDiv,
    PowI,
    PowF,
    Select,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
    Not,
}

impl Code {
    /// True for the comparisons (the tape's modes).
    #[inline(always)]
    pub(crate) fn is_compare(self) -> bool {
        matches!(
            self,
            Code::Lt | Code::Le | Code::Gt | Code::Ge | Code::Eq | Code::Ne
        )
    }

    fn unary(op: UnaryOp) -> Code {
        match op {
            UnaryOp::Neg => Code::Neg,
            UnaryOp::Exp => Code::Exp,
            UnaryOp::Ln => Code::Ln,
            UnaryOp::Log10 => Code::Log10,
            UnaryOp::Sqrt => Code::Sqrt,
            UnaryOp::Abs => Code::Abs,
            UnaryOp::Sgn => Code::Sgn,
            UnaryOp::Sin => Code::Sin,
            UnaryOp::Cos => Code::Cos,
            UnaryOp::Tan => Code::Tan,
            UnaryOp::Tanh => Code::Tanh,
            UnaryOp::Asin => Code::Asin,
            UnaryOp::Acos => Code::Acos,
            UnaryOp::Atan => Code::Atan,
            UnaryOp::Sinh => Code::Sinh,
            UnaryOp::Cosh => Code::Cosh,
        }
    }

    fn binary(op: BinaryOp) -> Code {
        match op {
            BinaryOp::Add => Code::Add,
            BinaryOp::Sub => Code::Sub,
            BinaryOp::Mul => Code::Mul,
            BinaryOp::Div => Code::Div,
            BinaryOp::Pow => Code::Pow,
            BinaryOp::Min => Code::Min,
            BinaryOp::Max => Code::Max,
        }
    }

    fn compare(op: CmpOp) -> Code {
        match op {
            CmpOp::Lt => Code::Lt,
            CmpOp::Le => Code::Le,
            CmpOp::Gt => Code::Gt,
            CmpOp::Ge => Code::Ge,
            CmpOp::Eq => Code::Eq,
            CmpOp::Ne => Code::Ne,
        }
    }
}

/// One executable instruction: `r[dst] = code(r[a], b)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Op {
    pub(crate) code: Code,
    pub(crate) dst: u32,
    pub(crate) a: u32,
    pub(crate) b: u32,
}

/// The executable form of a schedule: the ops and their side tables.
#[derive(Clone, Debug, Default)]
pub(crate) struct Program {
    pub(crate) ops: Vec<Op>,
    pub(crate) imm: Vec<f64>,
    pub(crate) pairs: Vec<[u32; 2]>,
}

impl Program {
    /// Lowers scheduled instructions (already on physical registers) to flat ops.
    pub(crate) fn lower(exec: &[(Instr, u32)]) -> Program {
        let mut p = Program {
            ops: Vec::with_capacity(exec.len()),
            ..Program::default()
        };
        for &(instr, dst) in exec {
            let mut imm = |c: f64| {
                p.imm.push(c);
                (p.imm.len() - 1) as u32
            };
            let (code, a, b) = match instr {
                Instr::Unary(op, a) => (Code::unary(op), a, 0),
                Instr::Binary(op, a, b) => (Code::binary(op), a, b),
                Instr::AddConst(a, c) => (Code::AddConst, a, imm(c)),
                Instr::MulConst(a, c) => (Code::MulConst, a, imm(c)),
                Instr::ConstSub(c, a) => (Code::ConstSub, a, imm(c)),
                Instr::ConstDiv(c, a) => (Code::ConstDiv, a, imm(c)),
                Instr::PowI(a, n) => (Code::PowI, a, n as u32),
                Instr::PowF(a, c) => (Code::PowF, a, imm(c)),
                Instr::Select(c, a, b) => {
                    p.pairs.push([a, b]);
                    (Code::Select, c, (p.pairs.len() - 1) as u32)
                }
                Instr::Compare(op, a, b) => (Code::compare(op), a, b),
                Instr::And(a, b) => (Code::And, a, b),
                Instr::Or(a, b) => (Code::Or, a, b),
                Instr::Not(a) => (Code::Not, a, 0),
            };
            p.ops.push(Op { code, dst, a, b });
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_op_is_16_bytes() {
        assert_eq!(std::mem::size_of::<Op>(), 16);
    }
}
