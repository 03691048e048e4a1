//! Linearisation of an index-1 DAE `F(x', x, z, u, p, t) = 0`, `y = h(x', x, z, u)` at a point,
//! prepared once and re-evaluated cheaply (ModelingToolkit's `linearization_function` pattern).
//!
//! Why implicit form: the flat DAE is not solved for x'. With the unknowns `w = (x', z)` and
//! `J = [F_x'  F_z]` (square and nonsingular for index 1), the implicit function theorem gives
//! `S = ∂w/∂(x, u) = −J⁻¹ [F_x  F_u]`, whose x' rows are `A` and `B`; for outputs,
//! `[C D] = H_(x,u) + H_w S`. For a semi-explicit DAE this is exactly
//! `A = f_x − f_z g_z⁻¹ g_x` etc., without ever forming `g_z⁻¹`. The affine term is x' at the
//! point: Newton on `w` with the same LU makes (x', z) consistent with the given (x, u), starting
//! from the point's own x' and z (a consistent point costs one residual check).
//!
//! [`Linearizer::new`] does everything structural once: slot roles, the structural index-1 check
//! (with the `u̇` diagnosis), the matching, the minimal state subset ([`reach`]), the sparsity
//! patterns and colourings of `[F_w F_v]` (one colouring of both, so `J` and `F_v` come from
//! the same tape passes: the flash needs 3 passes instead of 3 + 1) and of `H`, and the
//! block-triangular LU of `J` (`block_lu.rs`: BLT blocks, a prepared sparse LU (`lu.rs`) per
//! non-scalar block, and the blocks the sensitivity solve must visit).
//! [`Linearizer::at`] then re-evaluates the Jacobians, refactorises numerically and writes the
//! owned [`LinearModel`] with no allocation — what successive-linearisation MPC calls every sample.
//!
//! What the DAE stage hands over (see [`LinearizerSpec`]): the residual tape of `F` and its
//! [`SlotLayout`] (kinds Derivative/State/Algebraic/Input/Parameter/Time, each state `Var(v)`
//! paired with a derivative slot `Der(v)`), the input slots chosen as U, the outputs (slots, or
//! rows of a second tape compiled against the same layout), and the options.
//! [`Linearizer::for_dae`] does exactly this from a [`DaeSystem`](crate::dae::DaeSystem) with
//! inputs and outputs named by [`VarId`](crate::expr::VarId), and [`guess_point`] builds a Newton
//! start from its defaults; the runtime supplies the real point (x, u, p, t at the current time,
//! with its x' and z as the start).

#![allow(non_snake_case)]

mod block_lu;
mod dae;
mod error;
mod lu;
mod markowitz;
mod model;
mod prepare;
pub mod reach;

pub use dae::{DaeOutput, guess_point};
pub use error::{LinearizeError, codes};
/// Also the integrator's pivot choice (the runtime's `StaticPivotLu`).
pub use markowitz::{DENSE_PIVOTING_LIMIT, MARKOWITZ_THRESHOLD, Markowitz};
pub use model::LinearModel;
pub use reach::{DropReason, DroppedState, StateSelection, StateSubset};

use faer::Mat;

use crate::ad::SparseJacobian;
use crate::tape::{SlotId, SlotLayout, Tape, TapeWorkspace};
use block_lu::{BlockLu, PrunedSolve};
use prepare::{Roles, check_inputs, check_outputs, reachable_subset};

/// Colour groups per tape pass in the Jacobians. 20: `[F_w F_v]` of the flash SL-MPC model (20
/// colours; its densest row has 18 entries, so no colouring needs fewer than 18) in one pass
/// instead of three of 8; the value part, the dispatch and the transcendental functions of every
/// op then run once, which outweighs the larger register file (`cargo bench -p gmpc-compiler
/// --bench eval -- flash_jacobian_w`: 18.3 µs at K = 24 against 24.9 µs at 8 and 16;
/// BENCHMARKS.md). 24 carried four idle lanes through every op: K = 20 costs 8.8 % fewer
/// instructions in the sweep (callgrind, BENCHMARKS.md, issue 7 H1). A model with 21 to 24
/// colours now takes two passes where 24 took one.
const LANES: usize = 20;

/// One output of the linear model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// The value of a variable slot (a state, an algebraic variable or a derivative).
    Slot(SlotId),
    /// Row `k` of the output tape (an expression of x', x, z, u, p, t).
    Expression(usize),
}

/// Tolerances and choices of a [`Linearizer`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearizeOptions {
    /// Which states the model keeps.
    pub states: StateSelection,
    /// Newton stops when max |F_i| is at most this.
    pub residual_tolerance: f64,
    /// ... or when a full Newton step satisfies |Δw_i| ≤ step_tolerance·(|w_i| + 1) for all i.
    pub step_tolerance: f64,
    /// Newton iterations allowed to make (x', z) consistent.
    pub max_newton_iterations: usize,
    /// A pivot of the LU of `J` at most this times the largest entry of its column is singular.
    pub pivot_tolerance: f64,
    /// When Newton converged after moving every unknown by at most
    /// `jacobian_reuse_tolerance·(|w_i| + 1)` since `J` was last evaluated, the model is built
    /// from that `J`, its LU and the `F_v` of the same evaluation instead of a fresh set at the
    /// final point (x' in the model is still the converged one). The error this makes
    /// in A, B, C, D is of the order of the move (relative) times the second derivatives, far
    /// below what a model used for one sample ahead can resolve, and it halves the cost at a
    /// nearly consistent point (the integrator's state in an SL-MPC loop, consistent to its own
    /// tolerance, not to `residual_tolerance`). 0 always refreshes.
    ///
    /// The default 1e-5 is ten times the integrator's default `rtol` (1e-6): its error test
    /// bounds a weighted RMS norm of the local error, so single unknowns of its state sit at
    /// up to a few `rtol` from consistency. At 1e-6 the flash SL-MPC's first Newton step
    /// (largest relative move 0.7-1.3e-6, on one derivative) crossed the threshold in 55 of
    /// 150 samples, each then paying a second Jacobian, factorisation and residual evaluation
    /// for a change in A, B of about 1e-6 relative.
    ///
    /// Within the same tolerance, the first full Newton step from a freshly evaluated `J` is
    /// accepted without evaluating the residual after it (no line search): for the exact Newton
    /// step Δ = −J⁻¹F, Taylor's theorem gives F(w + Δ) = O(|F''|·|Δ|²), so x' and z are off by
    /// O(|J⁻¹|·|F''|·|Δ|²) — smaller by a factor |Δ| (at most the tolerance, relative) than the error
    /// the reused `J` already makes in A, B, C, D, whose size is O(|F''|·|Δ|) — and the check
    /// would cost a full residual evaluation (≈ 10 % of an `at` on the flash). With 0 every
    /// step is checked against `residual_tolerance`.
    pub jacobian_reuse_tolerance: f64,
}

impl Default for LinearizeOptions {
    fn default() -> Self {
        LinearizeOptions {
            states: StateSelection::Minimal,
            residual_tolerance: 1e-10,
            step_tolerance: 1e-12,
            max_newton_iterations: 20,
            pivot_tolerance: 1e-13,
            jacobian_reuse_tolerance: 1e-5,
        }
    }
}

/// Everything [`Linearizer::new`] needs; what the DAE stage provides.
#[derive(Clone, Debug)]
pub struct LinearizerSpec<'a> {
    /// The residual tape of `F(x', x, z, u, p, t) = 0`, one row per equation.
    pub residuals: &'a Tape,
    /// The layout both tapes were compiled against.
    pub layout: &'a SlotLayout,
    /// Input slots (kind [`SlotKind::Input`](crate::tape::SlotKind::Input)) chosen as U, in the column order of B and D.
    pub inputs: &'a [SlotId],
    /// Outputs, in the row order of C and D.
    pub outputs: &'a [Output],
    /// The tape whose rows [`Output::Expression`] refers to (None if there are none).
    pub output_tape: Option<&'a Tape>,
    /// Options.
    pub options: LinearizeOptions,
}

/// A prepared linearisation: structure once in `new`, numbers in each `at`.
#[derive(Debug)]
pub struct Linearizer {
    residuals: Tape,
    output_tape: Option<Tape>,
    options: LinearizeOptions,
    /// State slots (slot order) and their derivative slots.
    states: Vec<SlotId>,
    derivatives: Vec<SlotId>,
    /// Unknowns w = derivatives then algebraic slots; the columns of J.
    unknowns: Vec<SlotId>,
    /// Slot → position in `unknowns` (u32::MAX if not an unknown).
    unknown_pos: Vec<u32>,
    inputs: Vec<SlotId>,
    outputs: Vec<Output>,
    subset: StateSubset,
    /// (input, output) pairs joined by a path without integration (where D may be non-zero).
    feedthrough: Vec<(usize, usize)>,
    /// Position in `unknowns` of the derivative of each kept state.
    kept_derivative_pos: Vec<usize>,
    /// Columns v = kept states then inputs.
    v_slots: Vec<SlotId>,
    /// `[F_w  F_v]` in one colouring: columns `0..nw` are `J`, the rest `F_v`.
    jac: SparseJacobian<LANES>,
    /// Entries of `J` (the first `nw` columns of `jac`, a prefix of its CSC values).
    nnz_w: usize,
    /// Output tape Jacobian with respect to w then v.
    jac_h: Option<SparseJacobian<LANES>>,
    lu: BlockLu,
    /// The BLT blocks of `J` the sensitivity solve visits (see [`BlockLu::blocks_between`]).
    sensitivity_plan: PrunedSolve,
    /// The entries of `F_v` in visited rows: (index into `jac`'s values, index into
    /// `sensitivity`).
    fv_scatter: Vec<(u32, u32)>,
    /// Unknown → its row of `sensitivity` (its BLT position), u32::MAX where S is zero.
    sensitivity_row: Vec<u32>,
    values: Vec<f64>,
    trial: Vec<f64>,
    trial_residual: Vec<f64>,
    residual_ws: TapeWorkspace<f64>,
    /// The Newton step (one entry per unknown).
    step: Vec<f64>,
    /// S = ∂w/∂v, row-major (`nw × nv`) in BLT position order: only the rows of the visited
    /// positions are meaningful (see `sensitivity_row`).
    sensitivity: Vec<f64>,
    model: LinearModel,
    newton_iterations: usize,
    /// Evaluations of `[F_w F_v]` in the last `at`.
    jacobian_evaluations: usize,
}

impl Linearizer {
    /// Prepares the linearisation: checks roles and structure, selects the states, builds the
    /// patterns, colourings and the symbolic LU. Every later [`Linearizer::at`] reuses them.
    pub fn new(spec: LinearizerSpec<'_>) -> Result<Self, LinearizeError> {
        let LinearizerSpec {
            residuals,
            layout,
            inputs,
            outputs,
            output_tape,
            options,
        } = spec;
        let n_slots = layout.len();
        check_layout(residuals, output_tape, n_slots)?;
        let roles = Roles::of(layout)?;
        check_inputs(layout, inputs)?;
        check_outputs(layout, outputs, output_tape)?;
        if residuals.n_outputs() != roles.unknowns.len() {
            return Err(LinearizeError::NotSquare {
                equations: residuals.n_outputs(),
                unknowns: roles.unknowns.len(),
            });
        }
        let (subset, feedthrough) = reachable_subset(
            residuals,
            output_tape,
            layout,
            &roles,
            inputs,
            outputs,
            options.states,
        )?;
        let Roles {
            states,
            derivatives,
            unknowns,
            unknown_pos,
        } = roles;

        let state_index = |x: SlotId| states.iter().position(|&s| s == x).expect("a state");
        let kept_derivative_pos: Vec<usize> = subset
            .kept
            .iter()
            .map(|&x| unknown_pos[derivatives[state_index(x)].index()] as usize)
            .collect();
        let v_slots: Vec<SlotId> = subset.kept.iter().chain(inputs).copied().collect();
        let jacobian = |tape: &Tape, wrt: &[SlotId]| {
            SparseJacobian::<LANES>::new(tape, wrt).expect("slots were validated")
        };
        let wv: Vec<SlotId> = unknowns.iter().chain(&v_slots).copied().collect();
        let jac = jacobian(residuals, &wv);
        let jac_h = output_tape.map(|t| jacobian(t, &wv));
        let nw = unknowns.len();
        let p = jac.pattern();
        let nnz_w = p.col_ptr()[nw];
        let lu = BlockLu::new(
            nw,
            &p.col_ptr()[..=nw],
            &p.row_idx()[..nnz_w],
            v_slots.len(),
        )
        .ok_or(LinearizeError::StructurallySingular {
            equations: Vec::new(),
            unknowns: Vec::new(),
        })?;
        // The sensitivity solve: from the rows where F_v has entries to the unknowns the model reads.
        let read = read_unknowns(
            &kept_derivative_pos,
            outputs,
            &unknown_pos,
            jac_h.as_ref(),
            nw,
        );
        let (sensitivity_plan, fv_scatter, sensitivity_row) =
            sensitivity_layout(&lu, p, nw, v_slots.len(), read);
        Ok(Linearizer {
            residual_ws: residuals.workspace(),
            residuals: residuals.clone(),
            output_tape: output_tape.cloned(),
            options,
            values: vec![0.0; n_slots],
            trial: vec![0.0; n_slots],
            trial_residual: vec![0.0; unknowns.len()],
            step: vec![0.0; unknowns.len()],
            sensitivity: vec![0.0; unknowns.len() * v_slots.len()],
            model: LinearModel::zeros(subset.kept.len(), inputs.len(), outputs.len()),
            states,
            derivatives,
            unknowns,
            unknown_pos,
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            subset,
            feedthrough,
            kept_derivative_pos,
            v_slots,
            jac,
            nnz_w,
            jac_h,
            lu,
            sensitivity_plan,
            fv_scatter,
            sensitivity_row,
            newton_iterations: 0,
            jacobian_evaluations: 0,
        })
    }

    /// Linearises at `point` (one value per slot; its x' and z are the Newton start), writing the
    /// owned [`LinearModel`]. Allocation-free.
    pub fn at(&mut self, point: &[f64]) -> Result<&LinearModel, LinearizeError> {
        if point.len() != self.values.len() {
            return Err(LinearizeError::PointLength {
                expected: self.values.len(),
                got: point.len(),
            });
        }
        if !all_finite(point) {
            let bad = point.iter().position(|v| !v.is_finite()).unwrap_or(0);
            return Err(LinearizeError::NonFinitePoint {
                slot: SlotId(bad as u32),
            });
        }
        self.values.copy_from_slice(point);
        self.make_consistent()?;
        self.fill_model()?;
        Ok(&self.model)
    }

    /// Newton on w = (x', z) with backtracking on max |F|; leaves `jac` evaluated and `lu`
    /// factorised at the final point, or at a point within `jacobian_reuse_tolerance` of it.
    ///
    /// Chord iterations: the LU of a fresh Jacobian is reused for further steps (each costing
    /// one f64 residual evaluation and one solve) while max |F| contracts tenfold or more per
    /// step; otherwise the Jacobian is refreshed. The final point always gets a fresh Jacobian
    /// and factorisation, since the model is built from them — unless every step since the last
    /// fresh Jacobian was within `jacobian_reuse_tolerance` (a nearly consistent start); a first
    /// step from a fresh Jacobian within that tolerance is taken without the residual check.
    fn make_consistent(&mut self) -> Result<(), LinearizeError> {
        let opts = self.options;
        self.newton_iterations = 0;
        self.jacobian_evaluations = 0;
        let mut converged = false;
        loop {
            self.jac
                .evaluate(&self.residuals, &self.values)
                .expect("validated shapes");
            self.jacobian_evaluations += 1;
            let (mut worst, mut norm) = max_abs(self.jac.residual());
            if !norm.is_finite() || !all_finite(self.jac.values()) {
                let equation = first_non_finite_row(&self.jac).unwrap_or(worst);
                return Err(LinearizeError::NonFiniteEvaluation {
                    equation,
                    in_outputs: false,
                });
            }
            self.factorize()?;
            if converged || norm <= opts.residual_tolerance {
                return Ok(());
            }
            for (i, r) in self.jac.residual().iter().enumerate() {
                self.step[i] = -r;
            }
            let mut fresh = true;
            let mut near_jacobian_point = true;
            loop {
                if self.newton_iterations == opts.max_newton_iterations {
                    return Err(LinearizeError::NotConsistent {
                        iterations: self.newton_iterations,
                        residual: norm,
                        equation: worst,
                    });
                }
                self.newton_iterations += 1;
                self.lu.solve(&mut self.step, 1);
                // Both tests in one pass over the step (no early exit: it vectorises better).
                let (mut small_step, mut near) = (true, true);
                for (s, w) in self.step.iter().zip(&self.unknowns) {
                    let (s, scale) = (s.abs(), self.values[w.index()].abs() + 1.0);
                    small_step &= s <= opts.step_tolerance * scale;
                    near &= s <= opts.jacobian_reuse_tolerance * scale;
                }
                near_jacobian_point &= near;
                if fresh && near_jacobian_point {
                    // The exact Newton step is this small: accepted unchecked (the accuracy
                    // argument is in the doc of `jacobian_reuse_tolerance`).
                    for (i, w) in self.unknowns.iter().enumerate() {
                        self.values[w.index()] += self.step[i];
                    }
                    return Ok(());
                }
                let Some((trial_worst, trial_norm)) = self.line_search(norm, small_step) else {
                    if fresh {
                        return Err(LinearizeError::NotConsistent {
                            iterations: self.newton_iterations,
                            residual: norm,
                            equation: worst,
                        });
                    }
                    break; // A stale Jacobian gave no descent: refresh it.
                };
                std::mem::swap(&mut self.values, &mut self.trial);
                if small_step || trial_norm <= opts.residual_tolerance {
                    if near_jacobian_point {
                        return Ok(());
                    }
                    converged = true;
                    break;
                }
                let slow = trial_norm > 0.1 * norm;
                (worst, norm) = (trial_worst, trial_norm);
                if slow {
                    break;
                }
                for (i, r) in self.trial_residual.iter().enumerate() {
                    self.step[i] = -r;
                }
                fresh = false;
            }
        }
    }

    /// Backtracking along `step` from `values` into `trial`: halves the step until max |F|
    /// drops below `norm` (any step is accepted when `accept_any`). Returns the trial's worst
    /// row and norm, or None when the step shrank below 1e-8 without descent.
    fn line_search(&mut self, norm: f64, accept_any: bool) -> Option<(usize, f64)> {
        let mut lambda = 1.0;
        loop {
            self.trial.copy_from_slice(&self.values);
            for (i, w) in self.unknowns.iter().enumerate() {
                self.trial[w.index()] += lambda * self.step[i];
            }
            self.residuals
                .eval(&self.trial, &mut self.residual_ws, &mut self.trial_residual)
                .expect("validated shapes");
            let (worst, trial_norm) = max_abs(&self.trial_residual);
            if trial_norm < norm || accept_any {
                return Some((worst, trial_norm));
            }
            lambda *= 0.5;
            if lambda < 1e-8 {
                return None;
            }
        }
    }

    fn factorize(&mut self) -> Result<(), LinearizeError> {
        self.lu
            .factorize(
                &self.jac.values()[..self.nnz_w],
                self.options.pivot_tolerance,
            )
            .map_err(|p| LinearizeError::SingularAtPoint {
                unknown: self.unknowns[p.col],
                equation: p.row,
                relative_pivot: p.relative_pivot,
            })
    }

    /// Solves for the sensitivities and writes A, B, C, D, xdot, y0, x, u.
    fn fill_model(&mut self) -> Result<(), LinearizeError> {
        // S = −J⁻¹ F_v, with F_v from the evaluation that gave J (finite: checked there),
        // solved in BLT position order over the visited blocks only.
        let nx = self.subset.kept.len();
        let nv = self.v_slots.len();
        let nw = self.unknowns.len();
        let sens = &mut self.sensitivity;
        for &b in self.sensitivity_plan.blocks() {
            let (s, e) = self.lu.block_positions(b as usize);
            sens[s * nv..e * nv].fill(0.0);
        }
        let values = self.jac.values();
        for &(k, i) in &self.fv_scatter {
            sens[i as usize] = -values[k as usize];
        }
        self.lu.solve_positions(&self.sensitivity_plan, sens, nv);
        let rows = &self.sensitivity_row;
        // S[w, j]: zero outside the visited blocks.
        let s_at = |w: usize, j: usize| match rows[w] {
            u32::MAX => 0.0,
            r => sens[r as usize * nv + j],
        };
        let m = &mut self.model;
        for (i, &wi) in self.kept_derivative_pos.iter().enumerate() {
            for j in 0..nx {
                m.a[(i, j)] = s_at(wi, j);
            }
            for j in nx..nv {
                m.b[(i, j - nx)] = s_at(wi, j);
            }
            m.xdot[i] = self.values[self.unknowns[wi].index()];
            m.x[i] = self.values[self.subset.kept[i].index()];
        }
        for (j, u) in self.inputs.iter().enumerate() {
            m.u[j] = self.values[u.index()];
        }
        if let (Some(jac), Some(tape)) = (self.jac_h.as_mut(), self.output_tape.as_ref()) {
            jac.evaluate(tape, &self.values).expect("validated shapes");
            if let Some(e) = first_non_finite_row(jac) {
                return Err(LinearizeError::NonFiniteEvaluation {
                    equation: e,
                    in_outputs: true,
                });
            }
        }
        for (k, out) in self.outputs.iter().enumerate() {
            // Row k of [C D] as a function of the column j of v = (kept x, u).
            let value_at = |j: usize| -> f64 {
                match *out {
                    Output::Slot(s) => match self.unknown_pos[s.index()] {
                        u32::MAX => f64::from(u8::from(self.v_slots[j] == s)),
                        w => s_at(w as usize, j),
                    },
                    Output::Expression(r) => {
                        // H_v[r, j] + Σ_i H_w[r, i] S[i, j] over the CSR row of H.
                        let jac = self.jac_h.as_ref().expect("checked in new");
                        let p = jac.pattern();
                        let start = p.row_ptr()[r];
                        p.row(r)
                            .iter()
                            .enumerate()
                            .map(|(q, &c)| {
                                let h = jac.values()[p.csr_to_csc()[start + q]];
                                let c = c as usize;
                                if c < nw {
                                    h * s_at(c, j)
                                } else if c - nw == j {
                                    h
                                } else {
                                    0.0
                                }
                            })
                            .sum()
                    }
                }
            };
            for j in 0..nx {
                m.c[(k, j)] = value_at(j);
            }
            for j in nx..nv {
                m.d[(k, j - nx)] = value_at(j);
            }
            m.y0[k] = match *out {
                Output::Slot(s) => self.values[s.index()],
                Output::Expression(r) => self.jac_h.as_ref().expect("checked in new").residual()[r],
            };
        }
        let finite = |x: &Mat<f64>| x.col_iter().all(|c| c.iter().all(|v| v.is_finite()));
        if !(finite(&m.a) && finite(&m.b) && finite(&m.c) && finite(&m.d)) {
            let p = self.lu_worst_hint();
            return Err(LinearizeError::SingularAtPoint {
                unknown: p,
                equation: None,
                relative_pivot: 0.0,
            });
        }
        Ok(())
    }

    /// The unknown whose sensitivity row is the first non-finite one.
    fn lu_worst_hint(&self) -> SlotId {
        let nv = self.v_slots.len();
        (0..self.unknowns.len())
            .find(|&i| match self.sensitivity_row[i] {
                u32::MAX => false,
                r => {
                    let r = r as usize;
                    self.sensitivity[r * nv..(r + 1) * nv]
                        .iter()
                        .any(|v| !v.is_finite())
                }
            })
            .map_or(self.unknowns[0], |i| self.unknowns[i])
    }

    /// The model written by the last successful [`Linearizer::at`].
    pub fn model(&self) -> &LinearModel {
        &self.model
    }

    /// The kept and dropped states.
    pub fn state_subset(&self) -> &StateSubset {
        &self.subset
    }

    /// The structural feedthrough: (input index, output index) pairs joined by an algebraic path
    /// (no integration), i.e. where D can be non-zero. Sorted by input, then output.
    pub fn feedthrough(&self) -> &[(usize, usize)] {
        &self.feedthrough
    }

    /// Every state slot of the DAE, in slot order, and its derivative slot.
    pub fn states(&self) -> impl ExactSizeIterator<Item = (SlotId, SlotId)> + '_ {
        self.states
            .iter()
            .copied()
            .zip(self.derivatives.iter().copied())
    }

    /// The input slots (columns of B and D).
    pub fn inputs(&self) -> &[SlotId] {
        &self.inputs
    }

    /// The outputs (rows of C and D).
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    /// The point after the last [`Linearizer::at`]: the caller's values with x' and z made
    /// consistent.
    pub fn consistent_point(&self) -> &[f64] {
        &self.values
    }

    /// Newton iterations the last [`Linearizer::at`] needed (0 for a consistent point).
    pub fn newton_iterations(&self) -> usize {
        self.newton_iterations
    }

    /// Evaluations of the residual Jacobian `[F_w F_v]` the last [`Linearizer::at`] made: 1 at
    /// a consistent or nearly consistent point (within `jacobian_reuse_tolerance`), more when
    /// Newton had to move (x', z) further and the model got a fresh Jacobian.
    pub fn jacobian_evaluations(&self) -> usize {
        self.jacobian_evaluations
    }

    /// Factorisations of `J` since [`Linearizer::new`] that chose new pivots (partial pivoting)
    /// instead of refactorising over the kept ones; the rest were static-pivot refactorisations.
    pub fn lu_repivots(&self) -> usize {
        self.lu.repivots()
    }

    /// Colour passes of the two Jacobians (`[F_w F_v]` of the residuals, which `at` evaluates
    /// once per Newton refresh, and H of the output tape, 0 without one): the cost per `at`.
    pub fn jacobian_passes(&self) -> (usize, usize) {
        (
            self.jac.n_passes(),
            self.jac_h.as_ref().map_or(0, SparseJacobian::n_passes),
        )
    }

    /// Per non-scalar diagonal block of `J` (BLT order): its unknowns, the entries of `J` in it,
    /// and the entries of its `L` and `U` off the diagonal at the last factorisation (the fill
    /// its pivot order makes; every refactorisation and solve scales with it).
    pub fn jacobian_factor_sizes(&self) -> Vec<(usize, usize, usize)> {
        self.lu.factor_sizes().collect()
    }

    /// Sizes of the non-scalar diagonal blocks of `J` in its block-triangular (BLT) form, in
    /// evaluation order, and the number of blocks, scalar ones included.
    pub fn jacobian_blocks(&self) -> (Vec<usize>, usize) {
        (self.lu.large_blocks().collect(), self.lu.n_blocks())
    }
}

/// Both tapes must be compiled against a layout of `n_slots` slots.
fn check_layout(
    residuals: &Tape,
    output_tape: Option<&Tape>,
    n_slots: usize,
) -> Result<(), LinearizeError> {
    for tape in std::iter::once(residuals).chain(output_tape) {
        if tape.n_slots() != n_slots {
            return Err(LinearizeError::LayoutMismatch {
                tape: tape.n_slots(),
                layout: n_slots,
            });
        }
    }
    Ok(())
}

/// The unknowns (positions in w) whose sensitivities the model reads: the kept states'
/// derivatives, the outputs that are unknowns, and the unknowns the output tape reads (the
/// first `nw` columns of `jac_h`).
fn read_unknowns(
    kept_derivative_pos: &[usize],
    outputs: &[Output],
    unknown_pos: &[u32],
    jac_h: Option<&SparseJacobian<LANES>>,
    nw: usize,
) -> Vec<usize> {
    let mut read = kept_derivative_pos.to_vec();
    for o in outputs {
        match *o {
            Output::Slot(s) if unknown_pos[s.index()] != u32::MAX => {
                read.push(unknown_pos[s.index()] as usize);
            }
            Output::Slot(_) => {}
            Output::Expression(r) => {
                let h = jac_h.expect("checked in check_outputs").pattern();
                read.extend(h.row(r).iter().map(|&c| c as usize).filter(|&c| c < nw));
            }
        }
    }
    read
}

/// The pruned sensitivity solve of `S = −J⁻¹ F_v` (`p` = the pattern of `[F_w F_v]`, `nv`
/// columns of `F_v`): its plan over the blocks between the rows of `F_v` and the `read`
/// unknowns, where each entry of `F_v` in a visited row goes (index into `jac`'s values, index
/// into the position-order `sensitivity`), and each unknown's row there (u32::MAX: S is zero).
fn sensitivity_layout(
    lu: &BlockLu,
    p: &crate::ad::SparsityPattern,
    nw: usize,
    nv: usize,
    read: Vec<usize>,
) -> (PrunedSolve, Vec<(u32, u32)>, Vec<u32>) {
    let nnz_w = p.col_ptr()[nw];
    let sources = p.row_idx()[nnz_w..].iter().map(|&r| r as usize);
    let entries = (0..nv).flat_map(|j| {
        (p.col_ptr()[nw + j]..p.col_ptr()[nw + j + 1]).map(move |k| (p.row_idx()[k] as usize, j))
    });
    let plan = lu.plan_columns(lu.blocks_between(sources, read), entries, nv);
    let fv_scatter = (0..nv)
        .flat_map(|j| (p.col_ptr()[nw + j]..p.col_ptr()[nw + j + 1]).map(move |k| (j, k)))
        .filter_map(|(j, k)| {
            let pos = lu.position_of_row(p.row_idx()[k] as usize);
            plan.visits(pos)
                .then_some((k as u32, (pos * nv + j) as u32))
        })
        .collect();
    let rows = (0..nw)
        .map(|c| {
            let pos = lu.position_of_col(c);
            if plan.visits(pos) {
                pos as u32
            } else {
                u32::MAX
            }
        })
        .collect();
    (plan, fv_scatter, rows)
}

/// Whether every value is finite: one pass without early exit, which the compiler vectorises
/// (the position of a bad value is looked for only when there is one).
fn all_finite(values: &[f64]) -> bool {
    values.iter().fold(true, |ok, v| ok & v.is_finite())
}

/// (row, value) of the largest |entry|; NaN wins so that it is reported.
fn max_abs(values: &[f64]) -> (usize, f64) {
    let mut best = (0, 0.0f64);
    for (i, v) in values.iter().enumerate() {
        let a = v.abs();
        if a.is_nan() {
            return (i, f64::NAN);
        }
        if a > best.1 {
            best = (i, a);
        }
    }
    best
}

/// The first residual row whose value or some derivative is not finite.
fn first_non_finite_row<const K: usize>(jac: &SparseJacobian<K>) -> Option<usize> {
    if let Some(i) = jac.residual().iter().position(|v| !v.is_finite()) {
        return Some(i);
    }
    let p = jac.pattern();
    jac.values()
        .iter()
        .position(|v| !v.is_finite())
        .map(|k| p.row_idx()[k] as usize)
}
