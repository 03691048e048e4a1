//! The compiler's DAE as a [`SemiExplicitDae`]: the bridge from `F(x', x, z, u, p, t) = 0`
//! (implicit in `x'`, e.g. `V*$Ca = …`) to the runtime's semi-explicit seam.
//!
//! Why this form: solving each differential equation for its derivative would need symbolic
//! manipulation (and fails for equations nonlinear in `x'`). Instead the derivatives become
//! algebraic unknowns `w`: the variables are `y = [x; w; z]` with
//!
//! ```text
//!     x' = w                       (rows 0 .. nx, differential)
//!     0  = F(w, x, z, u, p, t)     (rows nx .. 2nx + nz, algebraic)
//! ```
//!
//! which is index 1 exactly when `[F_x' F_z]` is nonsingular — the compiler's index-1 check.
//! The residual comes from one compiled [`Tape`] of every equation; the Jacobian from a
//! [`SparseJacobian`] with respect to the slots of `x`, `x'` and `z` (in the order of `y`), plus
//! the constant identity block `∂w/∂w`. Workspaces live in the adapter behind `RefCell`s (the
//! trait takes `&self`), so no call allocates.
//!
//! # Mode locking
//!
//! Each comparison inside an IF (of the tape's [`Tape::conditions`], so every comparison of an
//! `AND`/`OR`/`NOT` compound is a mode of its own) is a *mode*. Unlocked (the default), every
//! evaluation takes the branch its condition selects at the point evaluated — a residual that
//! jumps inside an integrator step. The schedule runner instead [locks](CompiledDae::lock_modes)
//! the modes: the residual and its Jacobian are evaluated with the branches fixed (the locked
//! branch extrapolated past its switch), so the integrator sees a smooth system, and the runner
//! watches the live comparisons ([`CompiledDae::evaluate_modes`], from one tape of the
//! comparisons' operands, allocation-free) to locate the crossing and flip the modes there
//! ([`crate::events`]).
//!
//! The comparisons inside the `SWITCH TO` conditions of CASE equations are *watched* modes
//! after the residual ones (indices [`CompiledDae::n_modes`] ..
//! [`CompiledDae::n_watched`]): evaluated and located like IF comparisons, but they select no
//! branch (the CASE branch is chosen by the selector, an input); [`crate::transitions`] says
//! when one fires.
//!
//! [`InitialSystem`] is the square system solved at the start: `[G; F] = 0` in all of `y`,
//! where `G` are the INITIAL equations, `x' = 0` (STEADY_STATE) or `x = DEFAULT` (no INITIAL
//! section). It is a purely algebraic [`SemiExplicitDae`] (no differential states), solved by
//! [`crate::initialise`] block by block in the BLT order the compiler's structure module gives
//! for its incidence.

use std::cell::{Cell, RefCell};

use gmpc_compiler::ad::SparseJacobian;
use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::{CmpOp, CondId, ExprId, Leaf, Node};
use gmpc_compiler::flat::Initial;
use gmpc_compiler::structure::{self, Incidence, VarIdx};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape, TapeWorkspace};

use crate::SimError;
use crate::dae::SemiExplicitDae;
use crate::init::BltBlock;

/// Directions per Jacobian tape pass: on the flash flowsheet (20 colours) K = 8 makes the
/// integrator's Jacobian about 25 % cheaper than K = 4, K = 16 only 2–3 % more (BENCHMARKS.md,
/// tape interpreter section).
const LANES: usize = 8;

/// Longest equation text used in messages.
const MAX_EQUATION_TEXT: usize = 80;

fn invalid(message: String) -> SimError {
    SimError::InvalidModel { message }
}

/// Evaluation scratch: the tape's value vector and the register files.
struct Work {
    slots: Vec<f64>,
    residual_ws: TapeWorkspace<f64>,
    jacobian: SparseJacobian<LANES>,
}

/// A compiled [`DaeSystem`] in the semi-explicit form `y = [x; w; z]`; see the module docs.
pub struct CompiledDae<'a> {
    dae: &'a DaeSystem,
    nx: usize,
    nz: usize,
    tape: Tape,
    /// Slot of each entry of `y` (x, then x', then z).
    y_slot: Vec<usize>,
    /// Slot of each input.
    u_slot: Vec<usize>,
    time_slot: usize,
    /// Pattern of `∂[w; F]/∂y`: the identity rows first, then the F entries in CSC order.
    pattern: Vec<(usize, usize)>,
    equation_text: Vec<String>,
    /// IF conditions of the residuals that depend on variables or time.
    switched_conditions: usize,
    work: RefCell<Work>,
    modes: ModeTable,
    /// Row subsets prepared by [`SemiExplicitDae::prepare_rows`] (index = id).
    row_sets: RefCell<Vec<RowSet>>,
}

/// Some residual rows evaluated on their own ([`SemiExplicitDae::prepare_rows`]): a tape of
/// just their model equations against the full layout, so it shares the value vector (and
/// parameter slots) of the full tape.
struct RowSet {
    /// `(position in the output, w index)` of the differential rows (`x' = w`).
    copies: Vec<(usize, usize)>,
    /// Position in the output of each output of `tape`.
    model_positions: Vec<usize>,
    tape: Tape,
    workspace: TapeWorkspace<f64>,
    /// Mode index (of the full tape) of each of `tape`'s conditions.
    mode_of_condition: Vec<usize>,
    /// Scratch: the locked modes of `tape`'s conditions, and its outputs.
    modes: Vec<bool>,
    outputs: Vec<f64>,
}

/// The comparisons of the residual tape (its modes), then those of the SWITCH TO conditions
/// (watched only), and the locked values of the residual modes; see the module docs.
struct ModeTable {
    /// Every comparison, residual modes first.
    conditions: Vec<CondId>,
    /// Number of residual modes (the tape's conditions).
    n_residual: usize,
    /// `op` of each mode's comparison `a op b`.
    ops: Vec<CmpOp>,
    /// Whether mode `k` reads a variable, an input or time (else it never changes).
    switched: Vec<bool>,
    /// Comparison text with dotted names, for messages.
    text: Vec<String>,
    /// Outputs `2k`, `2k + 1`: the operands `a`, `b` of mode `k`.
    operands: Tape,
    /// Scratch of `operands`: its workspace and outputs.
    work: RefCell<(TapeWorkspace<f64>, Vec<f64>)>,
    locked: Cell<bool>,
    values: RefCell<Vec<bool>>,
}

impl<'a> CompiledDae<'a> {
    /// Compile the residuals of `dae` and prepare its Jacobian.
    pub fn new(dae: &'a DaeSystem) -> Result<Self, SimError> {
        let layout = dae.slot_layout();
        let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
        let tape = Tape::compile(&dae.arena, &roots, &layout)
            .map_err(|e| invalid(format!("cannot compile the residuals: {e}")))?;
        let slot = |leaf: Leaf| -> Result<usize, SimError> {
            layout
                .slot(leaf)
                .map(SlotId::index)
                .ok_or_else(|| invalid(format!("{leaf:?} has no slot in the DAE layout")))
        };
        let (nx, nz) = (dae.states.len(), dae.algebraics.len());
        let mut y_slot = Vec::with_capacity(2 * nx + nz);
        for &x in &dae.states {
            y_slot.push(slot(Leaf::Var(x))?);
        }
        for &x in &dae.states {
            y_slot.push(slot(Leaf::Der(x))?);
        }
        for &z in &dae.algebraics {
            y_slot.push(slot(Leaf::Var(z))?);
        }
        let u_slot = dae
            .inputs
            .iter()
            .map(|&u| slot(Leaf::Var(u)))
            .collect::<Result<Vec<_>, _>>()?;
        let time_slot = slot(Leaf::Time)?;
        let wrt: Vec<SlotId> = y_slot.iter().map(|&s| SlotId(s as u32)).collect();
        let jacobian = SparseJacobian::<LANES>::new(&tape, &wrt)
            .map_err(|e| invalid(format!("cannot prepare the Jacobian: {e}")))?;
        let mut pattern: Vec<(usize, usize)> = (0..nx).map(|i| (i, nx + i)).collect();
        pattern.extend(csc_entries(&jacobian).map(|(r, c)| (nx + r, c)));
        let mut slots = vec![0.0; layout.len()];
        fill_parameters(dae, &layout, &mut slots);
        let equation_text = dae
            .equations
            .iter()
            .map(|e| equation_text(dae, e.residual))
            .collect();
        let residual_ws = tape.workspace::<f64>();
        let switched_conditions = switched_conditions(dae, &roots);
        let modes = ModeTable::new(dae, &tape, &layout)?;
        Ok(Self {
            dae,
            nx,
            nz,
            tape,
            y_slot,
            u_slot,
            time_slot,
            pattern,
            equation_text,
            switched_conditions,
            work: RefCell::new(Work {
                slots,
                residual_ws,
                jacobian,
            }),
            modes,
            row_sets: RefCell::new(Vec::new()),
        })
    }

    /// The DAE this adapter evaluates.
    pub fn system(&self) -> &'a DaeSystem {
        self.dae
    }

    /// Number of states `nx` (also the number of derivative unknowns `w`).
    pub fn n_states(&self) -> usize {
        self.nx
    }

    /// Number of model equations `F` (`nx + nz`).
    pub fn n_equations(&self) -> usize {
        self.nx + self.nz
    }

    /// Number of IF conditions in the equations that depend on variables or time (an
    /// `AND`/`OR` compound counts once; its comparisons are separate [modes](Self::n_modes)).
    /// The schedule runner locates their switches with locked modes (module docs).
    pub fn n_switched_conditions(&self) -> usize {
        self.switched_conditions
    }

    /// Number of modes: the comparisons inside the equations' IF conditions (CASE branches
    /// included).
    pub fn n_modes(&self) -> usize {
        self.modes.n_residual
    }

    /// Number of watched comparisons: the [modes](Self::n_modes), then every comparison of the
    /// `SWITCH TO` conditions (module docs).
    pub fn n_watched(&self) -> usize {
        self.modes.ops.len()
    }

    /// The comparison of watched mode `k` (`k < n_watched`).
    pub fn mode_condition(&self, k: usize) -> CondId {
        self.modes.conditions[k]
    }

    /// Whether mode `k` can change during a run (it reads a variable, an input or time).
    pub fn mode_is_switched(&self, k: usize) -> bool {
        self.modes.switched[k]
    }

    /// The comparison of mode `k` as text with dotted names (`T.h > T.h_w`).
    pub fn mode_text(&self, k: usize) -> &str {
        &self.modes.text[k]
    }

    /// Evaluate every residual and Jacobian with the IF branches fixed by `modes` (one entry per
    /// [mode](Self::n_modes)) until [`Self::unlock_modes`]. A wrong length is refused.
    pub fn lock_modes(&self, modes: &[bool]) -> Result<(), SimError> {
        if modes.len() != self.n_modes() {
            return Err(SimError::InvalidArgument {
                message: format!(
                    "{} modes given, the model has {}",
                    modes.len(),
                    self.n_modes()
                ),
            });
        }
        self.modes.values.borrow_mut().copy_from_slice(modes);
        self.modes.locked.set(true);
        Ok(())
    }

    /// Back to the default: every IF takes the branch its condition selects where evaluated.
    pub fn unlock_modes(&self) {
        self.modes.locked.set(false);
    }

    /// The locked modes (`None` while unlocked).
    pub fn locked_modes(&self) -> Option<Vec<bool>> {
        self.modes
            .locked
            .get()
            .then(|| self.modes.values.borrow().clone())
    }

    /// The live outcome `truth[k]` of every watched comparison `a op b` at `(t, y, u)` and its
    /// switching function `switch[k] = a - b` (whose sign change is the crossing), whatever the
    /// locked modes; both slices have [`Self::n_watched`] entries. Allocation-free.
    pub fn evaluate_modes(
        &self,
        t: f64,
        y: &[f64],
        u: &[f64],
        truth: &mut [bool],
        switch: &mut [f64],
    ) {
        let m = &self.modes;
        let mut work = self.work.borrow_mut();
        let mut scratch = m.work.borrow_mut();
        let (ws, ab) = &mut *scratch;
        self.load(&mut work.slots, t, y, u);
        if m.operands.eval(&work.slots, ws, ab).is_err() {
            ab.iter_mut().for_each(|v| *v = f64::NAN);
        }
        for (k, op) in m.ops.iter().enumerate() {
            let (a, b) = (ab[2 * k], ab[2 * k + 1]);
            truth[k] = op.apply(a, b);
            switch[k] = a - b;
        }
    }

    /// `y` from the variables' DEFAULT/PRESET values, derivatives 0.
    pub fn default_guess(&self) -> Vec<f64> {
        let mut y = Vec::with_capacity(2 * self.nx + self.nz);
        y.extend(self.dae.states.iter().map(|&x| self.dae.var(x).default));
        y.extend(std::iter::repeat_n(0.0, self.nx));
        y.extend(self.dae.algebraics.iter().map(|&z| self.dae.var(z).default));
        y
    }

    /// Value of `leaf` at `(t, y, u)` (for RESET values and schedule conditions).
    pub fn leaf_value(&self, leaf: Leaf, t: f64, y: &[f64], u: &[f64]) -> f64 {
        match leaf {
            Leaf::Time => t,
            Leaf::Param(p) => self.dae.params[p.0 as usize].value,
            Leaf::Var(v) => {
                if let Ok(i) = self.dae.states.binary_search(&v) {
                    y[i]
                } else if let Ok(i) = self.dae.algebraics.binary_search(&v) {
                    y[2 * self.nx + i]
                } else if let Some(i) = self.dae.inputs.iter().position(|&w| w == v) {
                    u[i]
                } else {
                    f64::NAN
                }
            }
            Leaf::Der(v) => match self.dae.states.binary_search(&v) {
                Ok(i) => y[self.nx + i],
                Err(_) => 0.0,
            },
        }
    }

    /// Evaluate an expression of the arena at `(t, y, u)` (reference evaluator; not hot).
    pub fn eval(&self, e: ExprId, t: f64, y: &[f64], u: &[f64]) -> f64 {
        self.dae
            .arena
            .eval_f64(e, &mut |leaf| self.leaf_value(leaf, t, y, u))
    }

    /// Load `(t, y, u)` into the value vector.
    fn load(&self, slots: &mut [f64], t: f64, y: &[f64], u: &[f64]) {
        for (&s, &v) in self.y_slot.iter().zip(y) {
            slots[s] = v;
        }
        for (&s, &v) in self.u_slot.iter().zip(u) {
            slots[s] = v;
        }
        slots[self.time_slot] = t;
    }

    /// `out = F(t, y, u)` (the `nx + nz` model equations only).
    fn model_residual(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let mut work = self.work.borrow_mut();
        let Work {
            slots, residual_ws, ..
        } = &mut *work;
        self.load(slots, t, y, u);
        let evaluated = if self.modes.locked.get() {
            let modes = self.modes.values.borrow();
            self.tape.eval_with_modes(slots, &modes, residual_ws, out)
        } else {
            self.tape.eval(slots, residual_ws, out)
        };
        if evaluated.is_err() {
            // Sizes are fixed at construction; a refusal can only mean a caller bug. Poison the
            // result so that the solver reports a non-finite residual instead of going on.
            out.iter_mut().for_each(|v| *v = f64::NAN);
        }
    }

    /// Values of `∂F/∂y` in CSC order of the compiler's pattern (after the identity rows).
    fn model_jacobian(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let mut work = self.work.borrow_mut();
        let Work {
            slots, jacobian, ..
        } = &mut *work;
        self.load(slots, t, y, u);
        let evaluated = if self.modes.locked.get() {
            let modes = self.modes.values.borrow();
            jacobian.evaluate_with_modes(&self.tape, slots, &modes)
        } else {
            jacobian.evaluate(&self.tape, slots)
        };
        if evaluated.is_err() {
            out.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        out.copy_from_slice(jacobian.values());
    }

    /// `(row, column)` of `∂F/∂y` (rows are model equations), in CSC order.
    fn model_pattern(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pattern[self.nx..]
            .iter()
            .map(|&(r, c)| (r - self.nx, c))
    }

    fn y_name(&self, i: usize) -> String {
        let (nx, dae) = (self.nx, self.dae);
        if i < nx {
            dae.var(dae.states[i]).name.clone()
        } else if i < 2 * nx {
            format!("${}", dae.var(dae.states[i - nx]).name)
        } else {
            dae.var(dae.algebraics[i - 2 * nx]).name.clone()
        }
    }

    fn y_bounds(&self, i: usize) -> (f64, f64) {
        let (nx, dae) = (self.nx, self.dae);
        let var = if i < nx {
            dae.var(dae.states[i])
        } else if i < 2 * nx {
            return (f64::NEG_INFINITY, f64::INFINITY);
        } else {
            dae.var(dae.algebraics[i - 2 * nx])
        };
        (var.lower, var.upper)
    }

    /// Name of model equation `e` (its text, shortened).
    pub fn model_equation_name(&self, e: usize) -> String {
        self.equation_text[e].clone()
    }
}

impl SemiExplicitDae for CompiledDae<'_> {
    fn n_differential(&self) -> usize {
        self.nx
    }
    fn n_algebraic(&self) -> usize {
        self.nx + self.nz
    }
    fn n_inputs(&self) -> usize {
        self.u_slot.len()
    }
    fn variable_name(&self, i: usize) -> String {
        self.y_name(i)
    }
    fn equation_name(&self, i: usize) -> String {
        if i < self.nx {
            format!("d({})/dt = {}", self.y_name(i), self.y_name(i + self.nx))
        } else {
            self.model_equation_name(i - self.nx)
        }
    }
    fn input_name(&self, i: usize) -> String {
        self.dae.var(self.dae.inputs[i]).name.clone()
    }
    fn residual(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let nx = self.nx;
        out[..nx].copy_from_slice(&y[nx..2 * nx]);
        self.model_residual(t, y, u, &mut out[nx..]);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        self.pattern.clone()
    }
    fn jacobian_values(&self, t: f64, y: &[f64], u: &[f64], values: &mut [f64]) {
        let nx = self.nx;
        values[..nx].iter_mut().for_each(|v| *v = 1.0);
        self.model_jacobian(t, y, u, &mut values[nx..]);
    }
    fn bounds(&self, i: usize) -> (f64, f64) {
        self.y_bounds(i)
    }
    fn input_pattern(&self) -> Option<Vec<(usize, usize)>> {
        let dae = self.dae;
        let mut pattern = Vec::new();
        for (e, eq) in dae.equations.iter().enumerate() {
            for leaf in dae.arena.leaves(&[eq.residual]) {
                if let Leaf::Var(v) = leaf
                    && let Some(k) = dae.inputs.iter().position(|&u| u == v)
                {
                    pattern.push((self.nx + e, k));
                }
            }
        }
        Some(pattern)
    }
    fn prepare_rows(&self, rows: &[usize]) -> Option<usize> {
        let (nx, dae) = (self.nx, self.dae);
        let mut copies = Vec::new();
        let mut model_positions = Vec::new();
        let mut roots = Vec::new();
        for (p, &r) in rows.iter().enumerate() {
            if r < nx {
                copies.push((p, nx + r));
            } else {
                model_positions.push(p);
                roots.push(dae.equations.get(r - nx)?.residual);
            }
        }
        let layout = dae.slot_layout();
        if layout.len() != self.work.borrow().slots.len() {
            return None;
        }
        let tape = Tape::compile(&dae.arena, &roots, &layout).ok()?;
        let mode_of_condition = tape
            .conditions()
            .iter()
            .map(|c| self.tape.conditions().iter().position(|d| d == c))
            .collect::<Option<Vec<_>>>()?;
        let mut sets = self.row_sets.borrow_mut();
        sets.push(RowSet {
            copies,
            workspace: tape.workspace::<f64>(),
            modes: vec![false; mode_of_condition.len()],
            outputs: vec![0.0; model_positions.len()],
            model_positions,
            tape,
            mode_of_condition,
        });
        Some(sets.len() - 1)
    }
    fn residual_rows(&self, id: usize, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let mut sets = self.row_sets.borrow_mut();
        let Some(set) = sets.get_mut(id) else {
            out.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        };
        for &(p, i) in &set.copies {
            out[p] = y[i];
        }
        let mut work = self.work.borrow_mut();
        self.load(&mut work.slots, t, y, u);
        let RowSet {
            tape,
            workspace,
            mode_of_condition,
            modes,
            outputs,
            model_positions,
            ..
        } = set;
        let evaluated = if self.modes.locked.get() {
            let locked = self.modes.values.borrow();
            for (m, &k) in modes.iter_mut().zip(mode_of_condition.iter()) {
                *m = locked[k];
            }
            tape.eval_with_modes(&work.slots, modes, workspace, outputs)
        } else {
            tape.eval(&work.slots, workspace, outputs)
        };
        if evaluated.is_err() {
            outputs.iter_mut().for_each(|v| *v = f64::NAN);
        }
        for (&p, &v) in model_positions.iter().zip(outputs.iter()) {
            out[p] = v;
        }
    }
    /// Rows `0 .. nx` are `x' = w`, `w = y[nx .. 2 nx]`.
    fn derivatives_in_state(&self) -> Option<usize> {
        Some(self.nx)
    }
    /// The derivative unknowns `w = x'` stay out of the error test (issue 4).
    fn in_error_test(&self, i: usize) -> bool {
        !(self.nx..2 * self.nx).contains(&i)
    }
}

/// What fixes the `nx` extra degrees of freedom at the initial time.
enum InitialRows {
    /// No INITIAL section: every state at its DEFAULT/PRESET value.
    Fixed(Vec<f64>),
    /// `INITIAL STEADY_STATE`: every `x' = 0`.
    SteadyState,
    /// INITIAL equations.
    Equations(Box<InitialEquations>),
}

/// The INITIAL equations: a tape of their residuals, its Jacobian and scratch.
struct InitialEquations {
    tape: Tape,
    work: RefCell<(TapeWorkspace<f64>, SparseJacobian<LANES>, Vec<f64>)>,
    text: Vec<String>,
}

/// The square initial system `[G; F] = 0` in `y = [x; w; z]`, purely algebraic; see the module
/// docs.
pub struct InitialSystem<'c, 'a> {
    model: &'c CompiledDae<'a>,
    rows: InitialRows,
    /// Pattern: G entries (rows 0 .. nx), then F entries (rows nx ..).
    pattern: Vec<(usize, usize)>,
    n_g_entries: usize,
}

impl<'c, 'a> InitialSystem<'c, 'a> {
    /// The initial system of `model` as its INITIAL section says.
    pub fn new(model: &'c CompiledDae<'a>) -> Result<Self, SimError> {
        let dae = model.dae;
        let nx = model.nx;
        let (rows, g_pattern): (InitialRows, Vec<(usize, usize)>) = match &dae.initial {
            Initial::None => {
                let x0 = dae.states.iter().map(|&x| dae.var(x).default).collect();
                (InitialRows::Fixed(x0), (0..nx).map(|i| (i, i)).collect())
            }
            Initial::SteadyState { .. } => (
                InitialRows::SteadyState,
                (0..nx).map(|i| (i, nx + i)).collect(),
            ),
            Initial::Equations(eqs) => {
                if eqs.len() != nx {
                    return Err(invalid(format!(
                        "the INITIAL section has {} equations, the model has {nx} differential states",
                        eqs.len()
                    )));
                }
                let layout: SlotLayout = dae.slot_layout();
                let roots: Vec<ExprId> = eqs.iter().map(|e| e.residual).collect();
                let tape = Tape::compile(&dae.arena, &roots, &layout)
                    .map_err(|e| invalid(format!("cannot compile the INITIAL equations: {e}")))?;
                let wrt: Vec<SlotId> = model.y_slot.iter().map(|&s| SlotId(s as u32)).collect();
                let jacobian = SparseJacobian::<LANES>::new(&tape, &wrt)
                    .map_err(|e| invalid(format!("cannot prepare the INITIAL Jacobian: {e}")))?;
                let pattern: Vec<(usize, usize)> = csc_entries(&jacobian).collect();
                let mut slots = vec![0.0; layout.len()];
                fill_parameters(dae, &layout, &mut slots);
                let text = eqs
                    .iter()
                    .map(|e| format!("INITIAL {}", equation_text(dae, e.residual)))
                    .collect();
                let ws = tape.workspace::<f64>();
                (
                    InitialRows::Equations(Box::new(InitialEquations {
                        tape,
                        work: RefCell::new((ws, jacobian, slots)),
                        text,
                    })),
                    pattern,
                )
            }
        };
        let n_g_entries = g_pattern.len();
        let mut pattern = g_pattern;
        pattern.extend(model.model_pattern().map(|(r, c)| (nx + r, c)));
        Ok(Self {
            model,
            rows,
            pattern,
            n_g_entries,
        })
    }

    /// The compiler's BLT order of this system's incidence, in `y` indices; `None` when the
    /// incidence is structurally singular (then the Newton solve names the failing equations).
    pub fn blocks(&self) -> Option<Vec<BltBlock>> {
        let size = 2 * self.model.nx + self.model.nz;
        let mut rows: Vec<Vec<VarIdx>> = vec![Vec::new(); size];
        for &(r, c) in &self.pattern {
            rows[r].push(VarIdx::from_usize(c));
        }
        let incidence = Incidence::from_equations(size, rows).ok()?;
        let report = structure::analyze(&incidence);
        if !report.is_nonsingular() || report.structural_rank != size {
            return None;
        }
        Some(
            report
                .blocks
                .iter()
                .map(|b| BltBlock {
                    equations: b.equations.iter().map(|e| e.index()).collect(),
                    unknowns: b.variables.iter().map(|v| v.index()).collect(),
                })
                .collect(),
        )
    }
}

impl SemiExplicitDae for InitialSystem<'_, '_> {
    fn n_differential(&self) -> usize {
        0
    }
    fn n_algebraic(&self) -> usize {
        2 * self.model.nx + self.model.nz
    }
    fn n_inputs(&self) -> usize {
        self.model.n_inputs()
    }
    fn variable_name(&self, i: usize) -> String {
        self.model.y_name(i)
    }
    fn equation_name(&self, i: usize) -> String {
        let nx = self.model.nx;
        if i >= nx {
            return self.model.model_equation_name(i - nx);
        }
        match &self.rows {
            InitialRows::Fixed(x0) => {
                format!("{} = {} (DEFAULT/PRESET)", self.model.y_name(i), x0[i])
            }
            InitialRows::SteadyState => format!("{} = 0 (STEADY_STATE)", self.model.y_name(nx + i)),
            InitialRows::Equations(eqs) => eqs.text[i].clone(),
        }
    }
    fn input_name(&self, i: usize) -> String {
        self.model.input_name(i)
    }
    fn residual(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let nx = self.model.nx;
        match &self.rows {
            InitialRows::Fixed(x0) => {
                for i in 0..nx {
                    out[i] = y[i] - x0[i];
                }
            }
            InitialRows::SteadyState => out[..nx].copy_from_slice(&y[nx..2 * nx]),
            InitialRows::Equations(eqs) => {
                let mut work = eqs.work.borrow_mut();
                let (ws, _, slots) = &mut *work;
                self.model.load(slots, t, y, u);
                if eqs.tape.eval(slots, ws, &mut out[..nx]).is_err() {
                    out[..nx].iter_mut().for_each(|v| *v = f64::NAN);
                }
            }
        }
        self.model.model_residual(t, y, u, &mut out[nx..]);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        self.pattern.clone()
    }
    fn jacobian_values(&self, t: f64, y: &[f64], u: &[f64], values: &mut [f64]) {
        let k = self.n_g_entries;
        match &self.rows {
            InitialRows::Fixed(_) | InitialRows::SteadyState => {
                values[..k].iter_mut().for_each(|v| *v = 1.0);
            }
            InitialRows::Equations(eqs) => {
                let mut work = eqs.work.borrow_mut();
                let (_, jacobian, slots) = &mut *work;
                self.model.load(slots, t, y, u);
                if jacobian.evaluate(&eqs.tape, slots).is_ok() {
                    values[..k].copy_from_slice(jacobian.values());
                } else {
                    values[..k].iter_mut().for_each(|v| *v = f64::NAN);
                }
            }
        }
        self.model.model_jacobian(t, y, u, &mut values[k..]);
    }
    fn bounds(&self, i: usize) -> (f64, f64) {
        self.model.y_bounds(i)
    }
}

/// `(row, column)` of a prepared Jacobian in CSC order (the order of its values).
fn csc_entries<const K: usize>(j: &SparseJacobian<K>) -> impl Iterator<Item = (usize, usize)> + '_ {
    let p = j.pattern();
    (0..p.n_cols()).flat_map(move |c| p.column(c).iter().map(move |&r| (r as usize, c)))
}

/// Distinct conditions of IF expressions reachable from `roots` that read a variable or time.
fn switched_conditions(dae: &DaeSystem, roots: &[ExprId]) -> usize {
    let mut conditions = Vec::new();
    dae.arena
        .for_each_reachable(roots.iter().map(|r| r.0), |_, node| {
            if let gmpc_compiler::expr::Node::Select(c, _, _) = node
                && !conditions.contains(&c)
            {
                conditions.push(c);
            }
        });
    conditions
        .into_iter()
        .filter(|c| {
            dae.arena
                .leaves(&[ExprId(c.0)])
                .iter()
                .any(|l| !matches!(l, Leaf::Param(_)))
        })
        .count()
}

impl ModeTable {
    /// The modes of `tape` (compiled from `dae`'s residuals on `layout`).
    fn new(dae: &DaeSystem, tape: &Tape, layout: &SlotLayout) -> Result<Self, SimError> {
        let n_residual = tape.conditions().len();
        let mut conditions = tape.conditions().to_vec();
        for tr in &dae.transitions {
            transition_comparisons(dae, tr.condition, &mut conditions);
        }
        let n = conditions.len();
        let mut ops = Vec::with_capacity(n);
        let mut roots = Vec::with_capacity(2 * n);
        let mut switched = Vec::with_capacity(n);
        let mut text = Vec::with_capacity(n);
        for &c in &conditions {
            let Node::Compare(op, a, b) = dae.arena.cond_node(c) else {
                return Err(invalid(format!("mode {c:?} is not a comparison")));
            };
            ops.push(op);
            roots.extend([a, b]);
            switched.push(
                dae.arena
                    .leaves(&[a, b])
                    .iter()
                    .any(|l| !matches!(l, Leaf::Param(_))),
            );
            text.push(expression_text(dae, ExprId(c.0)));
        }
        let operands = Tape::compile(&dae.arena, &roots, layout)
            .map_err(|e| invalid(format!("cannot compile the IF conditions: {e}")))?;
        let ws = operands.workspace::<f64>();
        Ok(Self {
            conditions,
            n_residual,
            ops,
            switched,
            text,
            operands,
            work: RefCell::new((ws, vec![0.0; 2 * n])),
            locked: Cell::new(false),
            values: RefCell::new(vec![false; n_residual]),
        })
    }
}

/// The comparisons of the condition `c` (of a SWITCH TO), appended to `out` in evaluation
/// order. Recursion is bounded by the source's nesting (the parser's pre-scan limits it).
fn transition_comparisons(dae: &DaeSystem, c: CondId, out: &mut Vec<CondId>) {
    match dae.arena.cond_node(c) {
        Node::Compare(..) => out.push(c),
        Node::And(p, q) | Node::Or(p, q) => {
            transition_comparisons(dae, p, out);
            transition_comparisons(dae, q, out);
        }
        Node::Not(p) => transition_comparisons(dae, p, out),
        _ => {}
    }
}

/// Write every parameter value into its slot (parameters are constants of a run).
fn fill_parameters(dae: &DaeSystem, layout: &SlotLayout, slots: &mut [f64]) {
    for s in layout.slots_of_kind(&[SlotKind::Parameter]) {
        if let Leaf::Param(p) = layout.leaf(s) {
            slots[s.index()] = dae.params[p.0 as usize].value;
        }
    }
}

/// An expression printed with dotted names.
fn expression_text(dae: &DaeSystem, e: ExprId) -> String {
    dae.arena
        .display(e, |leaf, f| match leaf {
            Leaf::Var(v) => write!(f, "{}", dae.var(v).name),
            Leaf::Der(v) => write!(f, "${}", dae.var(v).name),
            Leaf::Param(p) => write!(f, "{}", dae.params[p.0 as usize].name),
            Leaf::Time => write!(f, "TIME"),
        })
        .to_string()
}

/// `lhs - rhs = 0` printed with dotted names, shortened for messages.
fn equation_text(dae: &DaeSystem, residual: ExprId) -> String {
    let text = expression_text(dae, residual);
    let mut short: String = text.chars().take(MAX_EQUATION_TEXT).collect();
    if short.len() < text.len() {
        short.push('…');
    }
    format!("equation `{short} = 0`")
}
