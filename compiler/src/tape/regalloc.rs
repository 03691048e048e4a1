//! Register reuse for tape execution, and the parameter prefix's place in the schedule.
//!
//! The compiled tape is in SSA form (one register per instruction), which the sparsity analysis
//! walks. Executing SSA directly would touch one register per instruction per evaluation: at
//! 100 000 equations and `DualSVec64<4>` (48 bytes a number) that is tens of megabytes streamed
//! through the cache each pass. This pass maps SSA values to physical registers by liveness: an
//! instruction's operands that die at it are freed before its result is placed, and results take
//! the most recently freed register (LIFO), so the live working set stays small and hot.
//! Constants and residual values are pinned (constants are written once per workspace; residuals
//! are read after the sweep). Loads may be reused after their last use, because every evaluation
//! copies them in again first.
//!
//! Parameter-only instructions (see `Tape`'s parameter prefix) execute first, as
//! `exec[..prefix_len]`, and an evaluation may skip them when the parameters did not change. So a
//! prefix value read after the prefix is pinned *in a register of its own*: never freed, and never
//! a load register (the next evaluation's load copy would overwrite it while the prefix is
//! skipped). Prefix temporaries, dead by the end of the prefix, reuse registers freely.

use super::Instr;
use super::op::{Op, Program};

/// The executable form: flat ops on physical registers.
#[derive(Clone, Debug)]
pub(crate) struct Schedule {
    pub(crate) program: Program,
    /// `program.ops[..prefix_len]` is the parameter prefix.
    pub(crate) prefix_len: usize,
    pub(crate) outputs: Vec<u32>,
    pub(crate) n_registers: usize,
}

impl Schedule {
    /// The parameter-only instructions, executed first.
    pub(crate) fn prefix(&self) -> &[Op] {
        &self.program.ops[..self.prefix_len]
    }

    /// Every other instruction, executed on each evaluation.
    pub(crate) fn body(&self) -> &[Op] {
        &self.program.ops[self.prefix_len..]
    }

    /// The immediates of `AddConst`, `MulConst`, `ConstSub`, `ConstDiv` and `PowF`.
    pub(crate) fn imm(&self) -> &[f64] {
        &self.program.imm
    }

    /// The `[then, else]` registers of each `Select`.
    pub(crate) fn pairs(&self) -> &[[u32; 2]] {
        &self.program.pairs
    }
}

/// Allocates physical registers. SSA numbering: loads `0..n_loads`, constants next, then one
/// value per instruction. Loads and constants keep their SSA register numbers. Instruction `k`
/// is in the parameter prefix when `in_prefix[k]`; a prefix instruction reads only loads,
/// constants and prefix instructions.
pub(crate) fn allocate(
    n_loads: usize,
    n_consts: usize,
    instrs: &[Instr],
    in_prefix: &[bool],
    outputs: &[u32],
) -> Schedule {
    debug_assert_eq!(instrs.len(), in_prefix.len());
    let first = n_loads + n_consts;
    let n_ssa = first + instrs.len();
    // Execution order: the prefix, then the body, each in SSA order (topological for both,
    // since a prefix instruction reads no body value).
    let order: Vec<usize> = (0..instrs.len())
        .filter(|&k| in_prefix[k])
        .chain((0..instrs.len()).filter(|&k| !in_prefix[k]))
        .collect();
    let prefix_len = order.iter().take_while(|&&k| in_prefix[k]).count();
    const PINNED: u32 = u32::MAX;
    let mut last_use = vec![0u32; n_ssa];
    for (position, &k) in order.iter().enumerate() {
        let pin = position >= prefix_len;
        instrs[k].for_each_operand(|o| {
            let o = o as usize;
            let is_prefix_value = o >= first && in_prefix[o - first];
            last_use[o] = if pin && is_prefix_value {
                PINNED
            } else {
                position as u32
            };
        });
    }
    for l in &mut last_use[n_loads..first] {
        *l = PINNED;
    }
    for &o in outputs {
        last_use[o as usize] = PINNED;
    }
    let mut location: Vec<u32> = (0..first as u32).collect();
    location.resize(n_ssa, u32::MAX);
    let mut free: Vec<u32> = Vec::new();
    let mut next_fresh = first as u32;
    let mut exec = Vec::with_capacity(instrs.len());
    let mut dying: Vec<u32> = Vec::with_capacity(3);
    for (position, &k) in order.iter().enumerate() {
        let instr = &instrs[k];
        let mapped = instr.map_operands(|o| location[o as usize]);
        dying.clear();
        instr.for_each_operand(|o| {
            if last_use[o as usize] == position as u32 && !dying.contains(&o) {
                dying.push(o);
            }
        });
        free.extend(dying.iter().map(|&o| location[o as usize]));
        let pinned_prefix_value = position < prefix_len && last_use[first + k] == PINNED;
        let dst = match free.pop() {
            Some(r) if !pinned_prefix_value => r,
            reusable => {
                // A pinned prefix value takes a fresh register; a register popped for it
                // goes back to the free list.
                free.extend(reusable);
                next_fresh += 1;
                next_fresh - 1
            }
        };
        location[first + k] = dst;
        exec.push((mapped, dst));
    }
    Schedule {
        program: Program::lower(&exec),
        prefix_len,
        outputs: outputs.iter().map(|&o| location[o as usize]).collect(),
        n_registers: next_fresh as usize,
    }
}
