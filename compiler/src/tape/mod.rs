//! A compiled, linear form of a set of residual expressions, evaluated without allocation.
//!
//! Why a tape: walking the arena per evaluation would chase ids through a hash-consed DAG and
//! revisit shared nodes. Compiling once gives a flat instruction list in topological order over
//! a register file, so one evaluation is a single forward sweep with no recursion, no branching
//! on node kinds beyond one `match`, and no allocation: the registers live in a
//! [`TapeWorkspace`] created once per number type and reused.
//!
//! The tape is kept in SSA form, `[loads | constants | one value per instruction]`, each
//! instruction reading only earlier values; the sparsity analysis walks this form. For execution
//! the values are mapped onto a much smaller register file by liveness (`regalloc`): loads copy
//! the value-vector slots the tape reads at the start of each evaluation, constants are written
//! when the workspace is created and never change, temporaries reuse dead registers.
//! The scheduled instructions are then lowered to flat 16-byte ops (`op`: one opcode, one jump
//! table per step) for the evaluators.
//!
//! Evaluation is generic over `D: DualNum<Primitive = f64> + Copy`: `f64` for residuals, `Dual64`
//! for one directional derivative (J·v), or any other `DualNum` (e.g. `DualSVec64<K>`, hyper-duals
//! for second derivatives). Sparse Jacobians use a specialised tangent sweep over the same
//! instructions (see [`crate::ad`]). Conditions are evaluated on real parts; booleans are stored
//! as 0 or 1.
//!
//! **Parameter prefix.** Instructions that read only parameters and constants (the
//! Peng–Robinson a_i, b_i, κ_i from Tc, Pc, ω; molar masses; unit factors) give the same value
//! at every evaluation while the parameters stay put. They run first, as the schedule's
//! *prefix*, and an `f64` evaluation skips them when every parameter the prefix reads has the
//! same bits as at the workspace's last prefix run (compared on each evaluation, so a changed
//! parameter is always seen: the cache cannot go stale). Comparisons are never in the prefix, so
//! fixed modes ([`Tape::eval_with_modes`]) apply unchanged. Other number types run the prefix
//! every time (a parameter may carry a derivative part there). Skipping changes no arithmetic:
//! results are bit-identical to running every instruction.
//!
//! A tape covers any list of residuals: the whole DAE, one equation, or one block of the
//! block-triangular order. To build one tape per block from a large arena, reuse one
//! [`TapeCompiler`], whose scratch makes each compilation cost O(size of the block's cone).

mod layout;
mod op;
pub(crate) mod regalloc;

pub use layout::{DuplicateLeaf, SlotId, SlotKind, SlotLayout};

use std::any::TypeId;
use std::sync::atomic::{AtomicU64, Ordering};

use num_dual::DualNum;

use crate::expr::{BinaryOp, CmpOp, CondId, ExprArena, ExprId, Leaf, Node, UnaryOp, apply_unary};
pub(crate) use op::{Code, Op};

/// Why a tape could not be compiled.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TapeError {
    /// An expression reads a leaf the layout gives no slot.
    #[error("{0:?} appears in a residual but has no slot in the layout")]
    UnmappedLeaf(Leaf),
    /// A root id is not a real expression of the arena.
    #[error("expression {0} is not a real expression of this arena")]
    BadRoot(u32),
}

/// Why an evaluation was refused (wrong buffer sizes or a foreign workspace).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EvalError {
    /// The value vector has the wrong length.
    #[error("value vector has {got} entries, the layout has {expected}")]
    Inputs {
        /// Length of the layout.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The output buffer has the wrong length.
    #[error("output buffer has {got} entries, the tape has {expected} residuals")]
    Outputs {
        /// Number of residuals.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The mode vector has the wrong length.
    #[error("mode vector has {got} entries, the tape has {expected} conditions")]
    Modes {
        /// Number of conditions.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The workspace was created by another tape.
    #[error("workspace belongs to another tape")]
    ForeignWorkspace,
}

/// One tape instruction; register operands are indices into the register file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Instr {
    Unary(UnaryOp, u32),
    Binary(BinaryOp, u32, u32),
    AddConst(u32, f64),
    MulConst(u32, f64),
    /// `c - a`
    ConstSub(f64, u32),
    /// `c / a`
    ConstDiv(f64, u32),
    PowI(u32, i32),
    PowF(u32, f64),
    Select(u32, u32, u32),
    Compare(CmpOp, u32, u32),
    And(u32, u32),
    Or(u32, u32),
    Not(u32),
}

impl Instr {
    /// Every register operand, conditions included.
    pub(crate) fn for_each_operand(&self, mut f: impl FnMut(u32)) {
        match *self {
            Instr::Unary(_, a)
            | Instr::AddConst(a, _)
            | Instr::MulConst(a, _)
            | Instr::ConstSub(_, a)
            | Instr::ConstDiv(_, a)
            | Instr::PowI(a, _)
            | Instr::PowF(a, _)
            | Instr::Not(a) => f(a),
            Instr::Binary(_, a, b)
            | Instr::Compare(_, a, b)
            | Instr::And(a, b)
            | Instr::Or(a, b) => {
                f(a);
                f(b);
            }
            Instr::Select(c, a, b) => {
                f(c);
                f(a);
                f(b);
            }
        }
    }

    /// The same instruction with every register operand renamed by `f`.
    pub(crate) fn map_operands(&self, mut f: impl FnMut(u32) -> u32) -> Instr {
        match *self {
            Instr::Unary(op, a) => Instr::Unary(op, f(a)),
            Instr::Binary(op, a, b) => Instr::Binary(op, f(a), f(b)),
            Instr::AddConst(a, c) => Instr::AddConst(f(a), c),
            Instr::MulConst(a, c) => Instr::MulConst(f(a), c),
            Instr::ConstSub(c, a) => Instr::ConstSub(c, f(a)),
            Instr::ConstDiv(c, a) => Instr::ConstDiv(c, f(a)),
            Instr::PowI(a, n) => Instr::PowI(f(a), n),
            Instr::PowF(a, c) => Instr::PowF(f(a), c),
            Instr::Select(c, a, b) => Instr::Select(f(c), f(a), f(b)),
            Instr::Compare(op, a, b) => Instr::Compare(op, f(a), f(b)),
            Instr::And(a, b) => Instr::And(f(a), f(b)),
            Instr::Or(a, b) => Instr::Or(f(a), f(b)),
            Instr::Not(a) => Instr::Not(f(a)),
        }
    }

    /// Operands that carry derivatives (conditions and `SGN` carry none).
    pub(crate) fn for_each_differentiable_operand(&self, mut f: impl FnMut(u32)) {
        match *self {
            Instr::Unary(UnaryOp::Sgn, _) => {}
            Instr::Unary(_, a)
            | Instr::AddConst(a, _)
            | Instr::MulConst(a, _)
            | Instr::ConstSub(_, a)
            | Instr::ConstDiv(_, a)
            | Instr::PowI(a, _)
            | Instr::PowF(a, _) => f(a),
            Instr::Binary(_, a, b) => {
                f(a);
                f(b);
            }
            Instr::Select(_, a, b) => {
                f(a);
                f(b);
            }
            Instr::Compare(..) | Instr::And(..) | Instr::Or(..) | Instr::Not(_) => {}
        }
    }
}

static NEXT_TAPE_ID: AtomicU64 = AtomicU64::new(1);

/// A compiled list of residuals.
#[derive(Clone, Debug)]
pub struct Tape {
    id: u64,
    n_slots: usize,
    /// Slot read by load register `i`.
    loads: Vec<u32>,
    consts: Vec<f64>,
    instrs: Vec<Instr>,
    /// SSA value of residual `i`.
    outputs: Vec<u32>,
    /// The executable form with reused registers.
    schedule: regalloc::Schedule,
    /// The comparison of each mode, in execution order (see [`Tape::eval_with_modes`]).
    conditions: Vec<CondId>,
    /// The parameter slots the prefix reads: the key of its cached values.
    prefix_slots: Vec<u32>,
}

/// The register file of one tape for one number type, reused across evaluations.
#[derive(Clone, Debug)]
pub struct TapeWorkspace<D> {
    tape_id: u64,
    registers: Vec<D>,
    /// Bits of `values[prefix_slots]` when the prefix last ran on these registers.
    prefix_key: Vec<u64>,
    /// Whether the prefix registers hold the prefix of `prefix_key` (f64 only).
    prefix_valid: bool,
}

impl Tape {
    /// Compiles `roots` (one residual each, in order) against `layout`. To compile many small
    /// tapes (one per block) from one large arena, reuse a [`TapeCompiler`] instead.
    pub fn compile(
        arena: &ExprArena,
        roots: &[ExprId],
        layout: &SlotLayout,
    ) -> Result<Tape, TapeError> {
        TapeCompiler::new(arena, layout).compile(roots)
    }

    /// A process-unique id (workspaces and Jacobians check they are used with their tape).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Number of residuals.
    pub fn n_outputs(&self) -> usize {
        self.outputs.len()
    }

    /// Length of the value vector (the layout's slot count).
    pub fn n_slots(&self) -> usize {
        self.n_slots
    }

    /// Number of instructions (a measure of evaluation cost).
    pub fn n_instructions(&self) -> usize {
        self.instrs.len()
    }

    fn first_instr(&self) -> usize {
        self.loads.len() + self.consts.len()
    }

    /// Number of SSA values (loads, constants, instructions), the index space of the analysis.
    pub(crate) fn n_ssa_values(&self) -> usize {
        self.first_instr() + self.instrs.len()
    }

    /// Number of parameter-only instructions (the prefix an `f64` evaluation skips while the
    /// parameters stay put).
    pub fn n_parameter_instructions(&self) -> usize {
        self.schedule.prefix_len
    }

    /// Size of the register file an evaluation uses (after register reuse).
    pub fn n_registers(&self) -> usize {
        self.schedule.n_registers
    }

    pub(crate) fn loads(&self) -> &[u32] {
        &self.loads
    }

    pub(crate) fn consts(&self) -> &[f64] {
        &self.consts
    }

    pub(crate) fn schedule(&self) -> &regalloc::Schedule {
        &self.schedule
    }

    pub(crate) fn instrs(&self) -> &[Instr] {
        &self.instrs
    }

    pub(crate) fn outputs(&self) -> &[u32] {
        &self.outputs
    }

    /// The parameter slots the prefix reads.
    pub(crate) fn prefix_slots(&self) -> &[u32] {
        &self.prefix_slots
    }

    /// A register file for number type `D` (allocates once; reuse it for every evaluation).
    pub fn workspace<D: DualNum<Primitive = f64> + Copy>(&self) -> TapeWorkspace<D> {
        let mut registers = vec![D::from(0.0); self.schedule.n_registers];
        for (r, &c) in registers[self.loads.len()..].iter_mut().zip(&self.consts) {
            *r = D::from(c);
        }
        TapeWorkspace {
            tape_id: self.id,
            registers,
            prefix_key: vec![0; self.prefix_slots.len()],
            prefix_valid: false,
        }
    }

    /// Copies the loads into `ws` and runs the parameter prefix unless `ws` already holds it for
    /// these parameter values (f64 only; see the module doc).
    #[inline]
    fn load<D: DualNum<Primitive = f64> + Copy>(&self, values: &[D], ws: &mut TapeWorkspace<D>) {
        let regs = &mut ws.registers;
        for (r, &slot) in regs.iter_mut().zip(&self.loads) {
            *r = values[slot as usize];
        }
        if TypeId::of::<D>() == TypeId::of::<f64>() {
            if !refresh_key(
                &mut ws.prefix_key,
                &self.prefix_slots,
                values,
                ws.prefix_valid,
            ) {
                return;
            }
            ws.prefix_valid = true;
        }
        let (imm, pairs) = (self.schedule.imm(), self.schedule.pairs());
        for op in self.schedule.prefix() {
            regs[op.dst as usize] = step(op, regs, imm, pairs);
        }
    }

    /// Evaluates every residual: `out[i] = F_i(values)`, every IF taking the branch its
    /// condition selects at `values`. Allocation-free.
    pub fn eval<D: DualNum<Primitive = f64> + Copy>(
        &self,
        values: &[D],
        ws: &mut TapeWorkspace<D>,
        out: &mut [D],
    ) -> Result<(), EvalError> {
        self.check(values.len(), out.len(), ws.tape_id, None)?;
        self.load(values, ws);
        let regs = &mut ws.registers;
        let (imm, pairs) = (self.schedule.imm(), self.schedule.pairs());
        for op in self.schedule.body() {
            regs[op.dst as usize] = step(op, regs, imm, pairs);
        }
        for (o, &r) in out.iter_mut().zip(&self.schedule.outputs) {
            *o = regs[r as usize];
        }
        Ok(())
    }

    /// The comparisons whose outcomes are the tape's *modes*, in mode order. For a comparison
    /// `a op b` (see [`ExprArena::cond_node`]) the switching function is `a - b`
    /// ([`ExprArena::switching_functions`]).
    pub fn conditions(&self) -> &[CondId] {
        &self.conditions
    }

    /// Like [`Tape::eval`], but comparison `k` (of [`Tape::conditions`]) takes the value
    /// `modes[k]` instead of being evaluated: the branches stay fixed while an integrator steps
    /// towards an event, and switch only when the runtime flips a mode at a located zero crossing.
    pub fn eval_with_modes<D: DualNum<Primitive = f64> + Copy>(
        &self,
        values: &[D],
        modes: &[bool],
        ws: &mut TapeWorkspace<D>,
        out: &mut [D],
    ) -> Result<(), EvalError> {
        self.check(values.len(), out.len(), ws.tape_id, Some(modes.len()))?;
        self.load(values, ws);
        let regs = &mut ws.registers;
        let (imm, pairs) = (self.schedule.imm(), self.schedule.pairs());
        let mut k = 0;
        for op in self.schedule.body() {
            regs[op.dst as usize] = if op.code.is_compare() {
                k += 1;
                truth(modes[k - 1])
            } else {
                step(op, regs, imm, pairs)
            };
        }
        for (o, &r) in out.iter_mut().zip(&self.schedule.outputs) {
            *o = regs[r as usize];
        }
        Ok(())
    }

    /// The modes at `values`: `modes[k]` is the outcome of comparison `k` evaluated there (the
    /// initial modes, or the check after an event). Allocation-free.
    pub fn current_modes(
        &self,
        values: &[f64],
        ws: &mut TapeWorkspace<f64>,
        modes: &mut [bool],
    ) -> Result<(), EvalError> {
        self.check(
            values.len(),
            self.outputs.len(),
            ws.tape_id,
            Some(modes.len()),
        )?;
        self.load(values, ws);
        let regs = &mut ws.registers;
        let (imm, pairs) = (self.schedule.imm(), self.schedule.pairs());
        let mut k = 0;
        for op in self.schedule.body() {
            let v = step(op, regs, imm, pairs);
            if op.code.is_compare() {
                modes[k] = v != 0.0;
                k += 1;
            }
            regs[op.dst as usize] = v;
        }
        Ok(())
    }

    fn check(
        &self,
        n_values: usize,
        n_out: usize,
        tape_id: u64,
        n_modes: Option<usize>,
    ) -> Result<(), EvalError> {
        if n_values != self.n_slots {
            return Err(EvalError::Inputs {
                expected: self.n_slots,
                got: n_values,
            });
        }
        if n_out != self.outputs.len() {
            return Err(EvalError::Outputs {
                expected: self.outputs.len(),
                got: n_out,
            });
        }
        if tape_id != self.id {
            return Err(EvalError::ForeignWorkspace);
        }
        match n_modes {
            Some(got) if got != self.conditions.len() => Err(EvalError::Modes {
                expected: self.conditions.len(),
                got,
            }),
            _ => Ok(()),
        }
    }
}

/// Compiles tapes from one arena with dense scratch buffers sized to the arena, allocated once
/// and reset only where touched, so each compilation costs O(size of its roots' cone) — the
/// way to build one tape per block of a large model.
pub struct TapeCompiler<'a> {
    arena: &'a ExprArena,
    layout: &'a SlotLayout,
    /// SSA register of each node in the current compilation (`UNSEEN` otherwise).
    register: Vec<u32>,
    order: Vec<u32>,
    stack: Vec<u32>,
}

const UNSEEN: u32 = u32::MAX;
const SEEN: u32 = u32::MAX - 1;

impl<'a> TapeCompiler<'a> {
    /// A compiler for expressions of `arena` read through `layout`.
    pub fn new(arena: &'a ExprArena, layout: &'a SlotLayout) -> Self {
        TapeCompiler {
            arena,
            layout,
            register: vec![UNSEEN; arena.len()],
            order: Vec::new(),
            stack: Vec::new(),
        }
    }

    /// Compiles `roots` (one residual each, in order).
    pub fn compile(&mut self, roots: &[ExprId]) -> Result<Tape, TapeError> {
        let arena = self.arena;
        let nodes = arena.nodes();
        if let Some(bad) = roots
            .iter()
            .find(|r| r.index() >= self.register.len() || nodes[r.index()].is_boolean())
        {
            return Err(TapeError::BadRoot(bad.0));
        }
        self.order.clear();
        self.stack.extend(roots.iter().map(|r| r.0));
        while let Some(id) = self.stack.pop() {
            if self.register[id as usize] == UNSEEN {
                self.register[id as usize] = SEEN;
                self.order.push(id);
                nodes[id as usize].for_each_operand(|o| self.stack.push(o));
            }
        }
        self.order.sort_unstable();
        let result = self.build(roots);
        for &id in &self.order {
            self.register[id as usize] = UNSEEN;
        }
        result
    }

    fn build(&mut self, roots: &[ExprId]) -> Result<Tape, TapeError> {
        let nodes = self.arena.nodes();
        let register = &mut self.register;
        let mut loads = Vec::new();
        for &id in &self.order {
            if let Node::Leaf(leaf) = nodes[id as usize] {
                let slot = self
                    .layout
                    .slot(leaf)
                    .ok_or(TapeError::UnmappedLeaf(leaf))?;
                register[id as usize] = loads.len() as u32;
                loads.push(slot.0);
            }
        }
        let mut consts = Vec::new();
        for &id in &self.order {
            let value = match nodes[id as usize] {
                Node::Const(c) => c.value(),
                Node::Bool(b) => f64::from(u8::from(b)),
                _ => continue,
            };
            register[id as usize] = (loads.len() + consts.len()) as u32;
            consts.push(value);
        }
        let first_instr = (loads.len() + consts.len()) as u32;
        let constant = |id: u32| match nodes[id as usize] {
            Node::Const(c) => Some(c.value()),
            _ => None,
        };
        let mut instrs = Vec::with_capacity(self.order.len());
        let mut conditions = Vec::new();
        for &id in &self.order {
            let node = nodes[id as usize];
            let r = |x: u32| register[x as usize];
            let instr = match node {
                Node::Const(_) | Node::Leaf(_) | Node::Bool(_) => continue,
                Node::Unary(op, a) => Instr::Unary(op, r(a.0)),
                Node::Binary(op, a, b) => match (op, constant(a.0), constant(b.0)) {
                    (BinaryOp::Add, Some(c), None) => Instr::AddConst(r(b.0), c),
                    (BinaryOp::Add, None, Some(c)) => Instr::AddConst(r(a.0), c),
                    (BinaryOp::Sub, None, Some(c)) => Instr::AddConst(r(a.0), -c),
                    (BinaryOp::Sub, Some(c), None) => Instr::ConstSub(c, r(b.0)),
                    (BinaryOp::Mul, Some(c), None) => Instr::MulConst(r(b.0), c),
                    (BinaryOp::Mul, None, Some(c)) => Instr::MulConst(r(a.0), c),
                    (BinaryOp::Div, None, Some(c)) if c != 0.0 => Instr::MulConst(r(a.0), 1.0 / c),
                    (BinaryOp::Div, Some(c), None) => Instr::ConstDiv(c, r(b.0)),
                    (BinaryOp::Pow, None, Some(c)) => Instr::PowF(r(a.0), c),
                    _ => Instr::Binary(op, r(a.0), r(b.0)),
                },
                Node::PowI(a, n) => Instr::PowI(r(a.0), n),
                Node::Select(c, a, b) => Instr::Select(r(c.0), r(a.0), r(b.0)),
                Node::Compare(op, a, b) => {
                    conditions.push(CondId(id));
                    Instr::Compare(op, r(a.0), r(b.0))
                }
                Node::And(c, d) => Instr::And(r(c.0), r(d.0)),
                Node::Or(c, d) => Instr::Or(r(c.0), r(d.0)),
                Node::Not(c) => Instr::Not(r(c.0)),
            };
            register[id as usize] = first_instr + instrs.len() as u32;
            instrs.push(instr);
        }
        let outputs: Vec<u32> = roots.iter().map(|root| register[root.index()]).collect();
        let (in_prefix, prefix_slots) = self.parameter_prefix(&loads, consts.len(), &instrs);
        let schedule = regalloc::allocate(loads.len(), consts.len(), &instrs, &in_prefix, &outputs);
        Ok(Tape {
            id: NEXT_TAPE_ID.fetch_add(1, Ordering::Relaxed),
            n_slots: self.layout.len(),
            loads,
            consts,
            instrs,
            outputs,
            schedule,
            conditions,
            prefix_slots,
        })
    }

    /// Which instructions read only parameters and constants (comparisons excluded, so that
    /// fixed modes stay in force), and the parameter slots those instructions read.
    fn parameter_prefix(
        &self,
        loads: &[u32],
        n_consts: usize,
        instrs: &[Instr],
    ) -> (Vec<bool>, Vec<u32>) {
        let first = loads.len() + n_consts;
        let mut parameter_only: Vec<bool> = loads
            .iter()
            .map(|&slot| self.layout.kind(SlotId(slot)) == SlotKind::Parameter)
            .collect();
        parameter_only.resize(first, true);
        let mut read_by_prefix = vec![false; loads.len()];
        for instr in instrs {
            let mut only = !matches!(instr, Instr::Compare(..));
            instr.for_each_operand(|o| only &= parameter_only[o as usize]);
            if only {
                instr.for_each_operand(|o| {
                    if let Some(read) = read_by_prefix.get_mut(o as usize) {
                        *read = true;
                    }
                });
            }
            parameter_only.push(only);
        }
        let prefix_slots = loads
            .iter()
            .zip(&read_by_prefix)
            .filter(|&(_, &read)| read)
            .map(|(&slot, _)| slot)
            .collect();
        (parameter_only.split_off(first), prefix_slots)
    }
}

/// Compares the bits of the real parts of `values[slots]` with `key` and stores them there;
/// true when the prefix must run (a value changed, or `valid` is false).
#[inline]
pub(crate) fn refresh_key<D: DualNum<Primitive = f64>>(
    key: &mut [u64],
    slots: &[u32],
    values: &[D],
    valid: bool,
) -> bool {
    let mut changed = !valid;
    for (k, &slot) in key.iter_mut().zip(slots) {
        let bits = values[slot as usize].re().to_bits();
        changed |= *k != bits;
        *k = bits;
    }
    changed
}

fn truth<D: DualNum<Primitive = f64>>(b: bool) -> D {
    D::from(f64::from(u8::from(b)))
}

/// Executes one op on the register file (the rules num-dual's operators apply).
#[inline(always)]
fn step<D: DualNum<Primitive = f64> + Copy>(
    op: &Op,
    r: &[D],
    imm: &[f64],
    pairs: &[[u32; 2]],
) -> D {
    let x = r[op.a as usize];
    let y = || r[op.b as usize];
    let k = || imm[op.b as usize];
    match op.code {
        Code::Neg => -x,
        Code::Exp => x.exp(),
        Code::Ln => x.ln(),
        Code::Log10 => x.log10(),
        Code::Sqrt => x.sqrt(),
        Code::Abs => {
            if x.re() < 0.0 {
                -x
            } else if x.re() == 0.0 {
                // `-0.0 + 0.0` is `+0.0`: the value of `f64::abs`, which the Jacobian sweep uses
                // (the derivative stays the `x ≥ 0` branch's, as in the sweep).
                x + D::from(0.0)
            } else {
                x
            }
        }
        Code::Sgn => D::from(apply_unary(UnaryOp::Sgn, x.re())),
        Code::Sin => x.sin(),
        Code::Cos => x.cos(),
        Code::Tan => x.tan(),
        Code::Tanh => x.tanh(),
        Code::Asin => x.asin(),
        Code::Acos => x.acos(),
        Code::Atan => x.atan(),
        Code::Sinh => x.sinh(),
        Code::Cosh => x.cosh(),
        Code::Add => x + y(),
        Code::Sub => x - y(),
        Code::Mul => x * y(),
        Code::Div => x / y(),
        Code::Pow => x.powd(y()),
        Code::Min => {
            let y = y();
            if y.re() < x.re() { y } else { x }
        }
        Code::Max => {
            let y = y();
            if y.re() > x.re() { y } else { x }
        }
        Code::AddConst => x + k(),
        Code::MulConst => x * k(),
        Code::ConstSub => -x + k(),
        Code::ConstDiv => x.recip() * k(),
        Code::PowI => x.powi(op.b as i32),
        Code::PowF => x.powf(k()),
        Code::Select => {
            let [then, otherwise] = pairs[op.b as usize];
            if x.re() != 0.0 {
                r[then as usize]
            } else {
                r[otherwise as usize]
            }
        }
        Code::Lt => truth(x.re() < y().re()),
        Code::Le => truth(x.re() <= y().re()),
        Code::Gt => truth(x.re() > y().re()),
        Code::Ge => truth(x.re() >= y().re()),
        Code::Eq => truth(x.re() == y().re()),
        Code::Ne => truth(x.re() != y().re()),
        Code::And => truth(x.re() != 0.0 && y().re() != 0.0),
        Code::Or => truth(x.re() != 0.0 || y().re() != 0.0),
        Code::Not => truth(x.re() == 0.0),
    }
}

#[cfg(test)]
mod tests;
