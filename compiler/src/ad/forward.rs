//! Forward-mode sparse Jacobian: K colour groups per tape pass.
//!
//! [`SparseJacobian`] is prepared once for a tape and a list of slots (pattern, colouring, the
//! colour of every load, a tangent register file) and then refilled in place by
//! [`SparseJacobian::evaluate`], which allocates nothing. The sweep carries K derivative
//! directions per register as `[f64; K]` (see `tangent` for why not `DualSVec64<K>`). Each pass
//! seeds the columns of up to K colours with unit directions, runs the tape once, and scatters each residual's derivative parts into the CSC values; because
//! columns of one colour share no row, every entry is read from exactly one direction with no
//! subtraction, so the result is exact to rounding. The residual values come for free from the
//! real parts of the first pass.
//!
//! The tape's parameter prefix (see [`crate::tape`]) runs only when a parameter it reads changed
//! since the last evaluation, and then only in the first pass: its registers carry zero
//! derivatives as long as no parameter slot is a column. When one is, the prefix carries that
//! column's derivatives and runs in every pass.

use super::tangent::{self, Tangent};
use super::{Coloring, SparsityPattern, color_columns};
use crate::tape::{EvalError, SlotId, Tape, refresh_key};

/// Why a Jacobian could not be prepared or evaluated.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JacobianError {
    /// `K = 0` directions per pass.
    #[error("a Jacobian pass needs at least one direction (K = 0)")]
    NoDirections,
    /// A requested slot is outside the tape's value vector.
    #[error("slot {slot} is outside the value vector of {n_slots} slots", slot = .slot.0)]
    SlotOutOfRange {
        /// The slot.
        slot: SlotId,
        /// Number of slots.
        n_slots: usize,
    },
    /// A slot was requested twice.
    #[error("slot {} appears twice in the list of Jacobian columns", .0.0)]
    DuplicateSlot(SlotId),
    /// The evaluation was refused.
    #[error(transparent)]
    Eval(#[from] EvalError),
}

/// ∂F/∂(slots) with a fixed pattern, values refilled in place.
#[derive(Clone, Debug)]
pub struct SparseJacobian<const K: usize> {
    wrt: Vec<SlotId>,
    pattern: SparsityPattern,
    coloring: Coloring,
    values: Vec<f64>,
    residual: Vec<f64>,
    /// Tape the Jacobian was prepared for.
    tape_id: u64,
    n_slots: usize,
    /// Colour of the column of each load register (`u32::MAX`: not differentiated).
    load_color: Vec<u32>,
    registers: Vec<Tangent<K>>,
    /// Per load register, whether no op of the tape writes it (register reuse may give a dead
    /// load's register to a later result): such a register keeps its seed between evaluations.
    load_kept: Vec<bool>,
    /// Whether the kept load registers hold the seeds of the single pass (set after the first
    /// one-pass evaluation): later ones refresh only their values.
    seeded: bool,
    /// Per pass, the entries of `values` it fills: `scatter[scatter_ptr[p]..scatter_ptr[p + 1]]`
    /// as (index into `values`, register of the residual row, lane).
    scatter_ptr: Vec<usize>,
    scatter: Vec<(u32, u32, u32)>,
    /// False when a slot the prefix reads is a column: then the prefix runs in every pass.
    prefix_cacheable: bool,
    /// Bits of the prefix's parameters when it last ran on `registers`.
    prefix_key: Vec<u64>,
    prefix_valid: bool,
}

impl<const K: usize> SparseJacobian<K> {
    /// Prepares the Jacobian of `tape`'s residuals with respect to `wrt` (column `j` = `wrt[j]`).
    pub fn new(tape: &Tape, wrt: &[SlotId]) -> Result<Self, JacobianError> {
        if K == 0 {
            return Err(JacobianError::NoDirections);
        }
        let mut column_of_slot = vec![u32::MAX; tape.n_slots()];
        for (j, &slot) in wrt.iter().enumerate() {
            match column_of_slot.get_mut(slot.index()) {
                None => {
                    return Err(JacobianError::SlotOutOfRange {
                        slot,
                        n_slots: tape.n_slots(),
                    });
                }
                Some(c) if *c != u32::MAX => return Err(JacobianError::DuplicateSlot(slot)),
                Some(c) => *c = j as u32,
            }
        }
        let prefix_cacheable = tape
            .prefix_slots()
            .iter()
            .all(|&slot| column_of_slot[slot as usize] == u32::MAX);
        let pattern = SparsityPattern::of_tape(tape, wrt);
        let coloring = color_columns(&pattern);
        let load_color = tape
            .loads()
            .iter()
            .map(|&slot| match column_of_slot[slot as usize] {
                u32::MAX => u32::MAX,
                col => coloring.colors()[col as usize],
            })
            .collect();
        let mut registers = vec![Tangent::constant(0.0); tape.n_registers()];
        let n_loads = tape.loads().len();
        let mut load_kept = vec![true; n_loads];
        let schedule = tape.schedule();
        for op in schedule.prefix().iter().chain(schedule.body()) {
            if let Some(k) = load_kept.get_mut(op.dst as usize) {
                *k = false;
            }
        }
        let (scatter_ptr, scatter) = scatter_plan::<K>(&pattern, &coloring, &schedule.outputs);
        for (r, &c) in registers[n_loads..].iter_mut().zip(tape.consts()) {
            *r = Tangent::constant(c);
        }
        Ok(SparseJacobian {
            wrt: wrt.to_vec(),
            values: vec![0.0; pattern.nnz()],
            residual: vec![0.0; tape.n_outputs()],
            tape_id: tape.id(),
            n_slots: tape.n_slots(),
            load_color,
            registers,
            load_kept,
            seeded: false,
            scatter_ptr,
            scatter,
            prefix_cacheable,
            prefix_key: vec![0; tape.prefix_slots().len()],
            prefix_valid: false,
            pattern,
            coloring,
        })
    }

    /// Recomputes the values (and the residual) at `values`. Allocation-free.
    pub fn evaluate(&mut self, tape: &Tape, values: &[f64]) -> Result<(), JacobianError> {
        self.evaluate_inner(tape, values, None)
    }

    /// Like [`SparseJacobian::evaluate`] with the branches fixed by `modes` (see
    /// [`Tape::eval_with_modes`]).
    pub fn evaluate_with_modes(
        &mut self,
        tape: &Tape,
        values: &[f64],
        modes: &[bool],
    ) -> Result<(), JacobianError> {
        if modes.len() != tape.conditions().len() {
            return Err(EvalError::Modes {
                expected: tape.conditions().len(),
                got: modes.len(),
            }
            .into());
        }
        self.evaluate_inner(tape, values, Some(modes))
    }

    fn evaluate_inner(
        &mut self,
        tape: &Tape,
        values: &[f64],
        modes: Option<&[bool]>,
    ) -> Result<(), JacobianError> {
        if tape.id() != self.tape_id {
            return Err(EvalError::ForeignWorkspace.into());
        }
        if values.len() != self.n_slots {
            return Err(EvalError::Inputs {
                expected: self.n_slots,
                got: values.len(),
            }
            .into());
        }
        let schedule = tape.schedule();
        let n_colors = self.coloring.n_colors();
        let mut run_prefix = !self.prefix_cacheable
            || refresh_key(
                &mut self.prefix_key,
                tape.prefix_slots(),
                values,
                self.prefix_valid,
            );
        self.prefix_valid = self.prefix_cacheable;
        let one_pass = self.n_passes() == 1;
        for pass in 0..self.n_passes() {
            let first = pass * K;
            let last = (first + K).min(n_colors);
            let loads = self.registers.iter_mut().zip(tape.loads());
            for (((r, &slot), &color), &kept) in loads.zip(&self.load_color).zip(&self.load_kept) {
                if self.seeded && kept {
                    r.re = values[slot as usize];
                    continue;
                }
                *r = Tangent::constant(values[slot as usize]);
                let c = color as usize;
                if (first..last).contains(&c) {
                    r.eps[c - first] = 1.0;
                }
            }
            self.seeded = one_pass;
            let (imm, pairs) = (schedule.imm(), schedule.pairs());
            let regs = &mut self.registers;
            if run_prefix {
                for op in schedule.prefix() {
                    regs[op.dst as usize] = tangent::step(op, regs, imm, pairs);
                }
                run_prefix = !self.prefix_cacheable;
            }
            match modes {
                None => {
                    for op in schedule.body() {
                        regs[op.dst as usize] = tangent::step(op, regs, imm, pairs);
                    }
                }
                Some(modes) => {
                    let mut k = 0;
                    for op in schedule.body() {
                        regs[op.dst as usize] = if op.code.is_compare() {
                            k += 1;
                            Tangent::constant(f64::from(u8::from(modes[k - 1])))
                        } else {
                            tangent::step(op, regs, imm, pairs)
                        };
                    }
                }
            }
            if pass == 0 {
                for (r, &o) in self.residual.iter_mut().zip(&schedule.outputs) {
                    *r = self.registers[o as usize].re;
                }
            }
            let range = self.scatter_ptr[pass]..self.scatter_ptr[pass + 1];
            for &(v, reg, lane) in &self.scatter[range] {
                self.values[v as usize] = self.registers[reg as usize].eps[lane as usize];
            }
        }
        Ok(())
    }

    /// Number of tape passes per evaluation: `ceil(colours / K)`, at least one.
    #[inline]
    pub fn n_passes(&self) -> usize {
        self.coloring.n_colors().div_ceil(K).max(1)
    }

    /// The fixed pattern.
    pub fn pattern(&self) -> &SparsityPattern {
        &self.pattern
    }

    /// The column colouring.
    pub fn coloring(&self) -> &Coloring {
        &self.coloring
    }

    /// The columns' slots.
    pub fn wrt(&self) -> &[SlotId] {
        &self.wrt
    }

    /// Values in CSC order (aligned with [`SparsityPattern::row_idx`]).
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The residual at the last evaluated point.
    pub fn residual(&self) -> &[f64] {
        &self.residual
    }

    /// Writes the values in CSR order (aligned with [`SparsityPattern::col_idx`]) into `out`,
    /// which must have `nnz` entries; returns false (and writes nothing) otherwise.
    pub fn csr_values(&self, out: &mut [f64]) -> bool {
        if out.len() != self.values.len() {
            return false;
        }
        for (o, &p) in out.iter_mut().zip(self.pattern.csr_to_csc()) {
            *o = self.values[p];
        }
        true
    }

    /// The entry `(row, col)`, zero outside the pattern (a binary search; for tests and dumps).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        if col >= self.pattern.n_cols() {
            return 0.0;
        }
        let start = self.pattern.col_ptr()[col];
        match self.pattern.column(col).binary_search(&(row as u32)) {
            Ok(k) => self.values[start + k],
            Err(_) => 0.0,
        }
    }
}

/// Where each pass of a K-lane sweep finds the entries it fills: for pass `p` (colours
/// `p·K..(p + 1)·K`), `(index into the CSC values, register of the entry's residual row, lane of
/// its colour)`, grouped by pass (`ptr[p]..ptr[p + 1]`) and in CSC order within a colour. One
/// flat list instead of walking colours, columns and rows with their index arithmetic on every
/// evaluation.
fn scatter_plan<const K: usize>(
    pattern: &SparsityPattern,
    coloring: &Coloring,
    outputs: &[u32],
) -> (Vec<usize>, Vec<(u32, u32, u32)>) {
    let n_colors = coloring.n_colors();
    let n_passes = n_colors.div_ceil(K).max(1);
    let (col_ptr, row_idx) = (pattern.col_ptr(), pattern.row_idx());
    let mut ptr = vec![0];
    let mut scatter = Vec::with_capacity(pattern.nnz());
    for pass in 0..n_passes {
        for c in pass * K..((pass + 1) * K).min(n_colors) {
            for &col in coloring.columns_of(c) {
                let col = col as usize;
                for k in col_ptr[col]..col_ptr[col + 1] {
                    let reg = outputs[row_idx[k] as usize];
                    scatter.push((k as u32, reg, (c - pass * K) as u32));
                }
            }
        }
        ptr.push(scatter.len());
    }
    (ptr, scatter)
}
