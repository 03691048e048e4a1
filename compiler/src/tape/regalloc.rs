//! Register reuse for tape execution.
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

use super::Instr;

/// The executable form: instructions with their destination register.
#[derive(Clone, Debug)]
pub(crate) struct Schedule {
    pub(crate) exec: Vec<(Instr, u32)>,
    pub(crate) outputs: Vec<u32>,
    pub(crate) n_registers: usize,
}

/// Allocates physical registers. SSA numbering: loads `0..n_loads`, constants next, then one
/// value per instruction. Loads and constants keep their SSA register numbers.
pub(crate) fn allocate(
    n_loads: usize,
    n_consts: usize,
    instrs: &[Instr],
    outputs: &[u32],
) -> Schedule {
    let first = n_loads + n_consts;
    let n_ssa = first + instrs.len();
    const PINNED: u32 = u32::MAX;
    let mut last_use = vec![0u32; n_ssa];
    for (k, instr) in instrs.iter().enumerate() {
        instr.for_each_operand(|o| last_use[o as usize] = k as u32);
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
    for (k, instr) in instrs.iter().enumerate() {
        let mapped = instr.map_operands(|o| location[o as usize]);
        dying.clear();
        instr.for_each_operand(|o| {
            if last_use[o as usize] == k as u32 && !dying.contains(&o) {
                dying.push(o);
            }
        });
        free.extend(dying.iter().map(|&o| location[o as usize]));
        let dst = free.pop().unwrap_or_else(|| {
            next_fresh += 1;
            next_fresh - 1
        });
        location[first + k] = dst;
        exec.push((mapped, dst));
    }
    Schedule {
        exec,
        outputs: outputs.iter().map(|&o| location[o as usize]).collect(),
        n_registers: next_fresh as usize,
    }
}
