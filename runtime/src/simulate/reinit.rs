//! Re-solving the algebraic variables after an input change, cheaply.
//!
//! At an MPC sample only the inputs jump; the differential states are continuous and the
//! algebraic variables move a little. The full bounded Newton of [`crate::init`] evaluates a
//! Jacobian and factors it for every iteration — about half of the integration cost of the
//! flash SL-MPC run. Here a chord (simplified Newton) iteration uses the algebraic block
//! `∂g/∂z` of the Jacobian the integrator last evaluated, factored once per such evaluation and
//! reused for every later input change until the integrator evaluates a new one.
//!
//! Convergence: a chord step below `10⁻³ (rtol·|y_j| + atol)` in every unknown, with the
//! integrator's tolerances — the integrator's own Newton iterations stop three orders of
//! magnitude earlier, so the re-initialised point is as good as the integration can use.
//! With tight tolerances that target can lie below what floating point resolves: the drum's
//! `dN/dt` (~1e-5 mol/s) is fixed by flows and enthalpies (~1e4 J/mol) whose rows round to
//! 1.8e-12, so its step stays at ~5e-13 against a target of 1e-15 (RelTol 1e-10, AbsTol
//! 1e-12). When the iteration stops contracting (or reaches its limit), the residual is
//! evaluated once more at the last iterate and the point is accepted if every row is at its
//! rounding floor, `|g_i| ≤ ROW_ROUNDING·Σ_j |∂g_i/∂y_j|·|y_j|` (the carried Jacobian's
//! values; [`crate::init`], "The rounding floor"): no iteration can improve it.
//!
//! Only what the move touches: when the DAE can evaluate residual rows on their own, the
//! chord iteration runs on the subsystem downstream of the changed inputs
//! ([`super::partial`]); the other unknowns are left exactly as they were. Otherwise, or when
//! that iteration fails, on the whole algebraic system.
//!
//! A BDF restart cannot take the other unknowns as they were ([`RestartCheck`]): they hold the
//! integrator's last Newton iterate, whose consistency is that of diffsol's convergence test
//! (a root-mean-square over all unknowns, so a few can be far off: on the flash PI scenario
//! at RelTol 1e-8 the pressure loop's `Drum.Fv`, `V1.W` and valve stem were 67 tolerances off
//! at t = 200), and the restart's first step corrects that inconsistency whatever its size:
//! an order-1 step's error estimate is `0.315·(y_new − y_pred)` with `y_pred = y + h·y'`, so an
//! inconsistency `δ` counts `0.315·δ` for every step size and the step size collapses
//! (E401 "step size too small" at the RESET). With a check configured, a partial solve is
//! followed by one chord step's worth of evaluation on the whole system (a residual and a
//! solve with the factorisation already at hand); if some unknown in the error test moves by
//! more than the check's limit, the whole-system iteration continues from there.
//!
//! When the chord iteration does not converge quickly (the carried matrix too far from the
//! current one), produces a non-finite value or leaves a variable's bounds, the caller falls
//! back to the full bounded Newton, so robustness is that of [`crate::init`].

use super::partial::{Downstream, SubBlock};
use crate::dae::{SemiExplicitDae, Structure};
use crate::init::ROW_ROUNDING;
use crate::linsolve::BlockMatrix;

/// Most chord iterations before falling back.
const MAX_ITERATIONS: usize = 12;
/// Required decrease of the step's weighted max-norm per iteration.
const MIN_CONTRACTION: f64 = 0.5;

/// The chord iteration's matrix and workspaces (allocated once).
pub(super) struct AlgebraicChord {
    nx: usize,
    /// Pattern positions of the entries in the algebraic block (rows and columns ≥ nx).
    block_entries: Vec<usize>,
    /// `(pattern position, algebraic row − nx, state column)` of the entries of `∂g/∂x`.
    coupling_entries: Vec<(usize, usize, usize)>,
    /// `(pattern position, algebraic row − nx, column)` of every entry of the algebraic rows.
    row_entries: Vec<(usize, usize, usize)>,
    /// Scratch: one entry per algebraic row (the rows' sizes).
    row_size: Vec<f64>,
    matrix: BlockMatrix,
    /// Jacobian evaluation count the factorisation belongs to.
    factored_for: Option<usize>,
    jacobian: Vec<f64>,
    residual: Vec<f64>,
    trial: Vec<f64>,
    /// The algebraic system's dependency order: not computed yet (`None`), or not available
    /// (`Some(None)`).
    downstream: Option<Option<Downstream>>,
    /// The plan of each set of changed inputs met so far.
    plans: Vec<(Vec<usize>, Plan)>,
    /// Scratch: the inputs changed by the current move.
    changed: Vec<usize>,
    /// Whether to re-solve only the unknowns downstream of a move (off: the whole system).
    pub partial: bool,
    /// The whole-system check after a partial solve (module docs); `None`: no check.
    pub restart_check: Option<RestartCheck>,
}

/// What a BDF restart asks of the unknowns a partial solve leaves as they were (module docs):
/// a chord step from the solved point below `limit·(rtol·|y_j| + atol)` (the solve's
/// tolerances) in every algebraic unknown `j` of `unknowns`.
pub(super) struct RestartCheck {
    /// The algebraic unknowns in the integrator's error test (global indices, ascending).
    pub unknowns: Vec<usize>,
    /// Largest accepted step, in units of the solve's tolerances.
    pub limit: f64,
}

/// What to re-solve after a change of one set of inputs.
enum Plan {
    /// The whole algebraic system.
    Everything,
    /// Nothing: the changed inputs reach no algebraic equation.
    Nothing,
    /// The subsystem downstream of the changed inputs.
    Subsystem(Box<SubBlock>),
}

/// What one successful chord solve cost.
pub(super) struct ChordReport {
    pub iterations: usize,
    pub residual_evaluations: usize,
}

impl AlgebraicChord {
    pub fn new(structure: &Structure) -> Self {
        let nx = structure.nx;
        let nz = structure.n - nx;
        let mut block_entries = Vec::new();
        let mut coupling_entries = Vec::new();
        let mut local = Vec::new();
        let row_entries = (structure.pattern.iter().enumerate())
            .filter(|&(_, &(i, _))| i >= nx)
            .map(|(k, &(i, j))| (k, i - nx, j))
            .collect();
        for (k, &(i, j)) in structure.pattern.iter().enumerate() {
            if i >= nx && j >= nx {
                block_entries.push(k);
                local.push((i - nx, j - nx));
            } else if i >= nx {
                coupling_entries.push((k, i - nx, j));
            }
        }
        Self {
            nx,
            block_entries,
            coupling_entries,
            row_entries,
            row_size: vec![0.0; nz],
            matrix: BlockMatrix::new(nz, &local),
            factored_for: None,
            jacobian: vec![0.0; structure.pattern.len()],
            residual: vec![0.0; structure.n],
            trial: vec![0.0; structure.n],
            downstream: None,
            plans: Vec::new(),
            changed: Vec::with_capacity(structure.nu),
            partial: false,
            restart_check: None,
        }
    }

    /// Solve `g(t, x, z, u) = 0` for `z` with `x` held, starting from `y` (consistent for the
    /// inputs `u_old`), until a chord step is below `rtol·|y_j| + atol` in every unknown.
    /// `carried` copies the integrator's last Jacobian values into its argument and returns
    /// their evaluation count (`None`: no Jacobian yet). On success `y` holds the solution; on
    /// `None` it is unchanged, or holds the subsystem's solution when the whole-system iteration
    /// after a failed [`RestartCheck`] did not converge.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        dae: &dyn SemiExplicitDae,
        structure: &Structure,
        t: f64,
        y: &mut [f64],
        (u, u_old): (&[f64], &[f64]),
        tolerances: (f64, f64),
        carried: impl FnOnce(&mut [f64]) -> Option<usize>,
    ) -> Option<ChordReport> {
        if y.len() == self.nx {
            return Some(ChordReport {
                iterations: 0,
                residual_evaluations: 0,
            });
        }
        let count = carried(&mut self.jacobian)?;
        // The whole block is factored in any case: the fallback and `algebraic_derivative`
        // use it (once per Jacobian evaluation, not per move).
        if !self.refactor(count) {
            return None;
        }
        self.changed.clear();
        self.changed
            .extend((0..u.len()).filter(|&k| u[k].to_bits() != u_old[k].to_bits()));
        if !self.partial {
            return self.full_chord(dae, structure, t, y, u, tolerances);
        }
        let plan = self.plan(dae, structure);
        let none = ChordReport {
            iterations: 0,
            residual_evaluations: 0,
        };
        let solved = match &mut self.plans[plan].1 {
            Plan::Nothing => Some(none),
            Plan::Subsystem(sub) => {
                self.trial.copy_from_slice(y);
                partial_chord(
                    dae,
                    structure,
                    t,
                    (y, &mut self.trial),
                    u,
                    tolerances,
                    sub,
                    (&self.jacobian, count),
                )
            }
            Plan::Everything => None,
        };
        let Some(mut report) = solved else {
            return self.full_chord(dae, structure, t, y, u, tolerances);
        };
        if self.restart_check.is_none() {
            return Some(report);
        }
        report.residual_evaluations += 1;
        if self.consistent_for_restart(dae, t, y, u, tolerances) {
            return Some(report);
        }
        // The unknowns outside the subsystem are too far off for a restart: iterate on the
        // whole system from the subsystem's solution.
        let rest = self.full_chord(dae, structure, t, y, u, tolerances)?;
        Some(ChordReport {
            iterations: report.iterations + rest.iterations,
            residual_evaluations: report.residual_evaluations + rest.residual_evaluations,
        })
    }

    /// Whether a chord step on the whole algebraic system from `y` stays within the
    /// [`RestartCheck`] (true without one); one residual evaluation and one solve with the
    /// block factored for the carried Jacobian.
    fn consistent_for_restart(
        &mut self,
        dae: &dyn SemiExplicitDae,
        t: f64,
        y: &[f64],
        u: &[f64],
        (rtol, atol): (f64, f64),
    ) -> bool {
        let Some(check) = &self.restart_check else {
            return true;
        };
        let nx = self.nx;
        dae.residual(t, y, u, &mut self.residual);
        let step = &mut self.residual[nx..];
        if !self.matrix.solve_factored(step) {
            return false;
        }
        // A NaN step fails the comparison: the whole-system iteration then reports it.
        check
            .unknowns
            .iter()
            .all(|&j| step[j - nx].abs() <= check.limit * (rtol * y[j].abs() + atol))
    }

    /// The index in `self.plans` of the plan for `self.changed`, made the first time.
    fn plan(&mut self, dae: &dyn SemiExplicitDae, structure: &Structure) -> usize {
        if let Some(k) = self.plans.iter().position(|(c, _)| *c == self.changed) {
            return k;
        }
        let downstream = self
            .downstream
            .get_or_insert_with(|| Downstream::new(dae, structure))
            .as_ref();
        let plan = match downstream {
            None => Plan::Everything,
            Some(d) => {
                let (rows, unknowns) = d.affected(&self.changed);
                if unknowns.is_empty() {
                    Plan::Nothing
                } else if d.worth_it(unknowns.len()) {
                    SubBlock::new(dae, structure, &rows, unknowns)
                        .map_or(Plan::Everything, |sub| Plan::Subsystem(Box::new(sub)))
                } else {
                    Plan::Everything
                }
            }
        };
        self.plans.push((self.changed.clone(), plan));
        self.plans.len() - 1
    }

    /// The whole-system chord iteration from `y`.
    fn full_chord(
        &mut self,
        dae: &dyn SemiExplicitDae,
        structure: &Structure,
        t: f64,
        y: &mut [f64],
        u: &[f64],
        (rtol, atol): (f64, f64),
    ) -> Option<ChordReport> {
        let nx = self.nx;
        let mut report = ChordReport {
            iterations: 0,
            residual_evaluations: 0,
        };
        self.trial.copy_from_slice(y);
        let mut last = f64::INFINITY;
        loop {
            dae.residual(t, &self.trial, u, &mut self.residual);
            report.residual_evaluations += 1;
            let step = &mut self.residual[nx..];
            if !self.matrix.solve_factored(step) {
                return None;
            }
            let mut norm = 0.0f64;
            for (v, d) in self.trial[nx..].iter_mut().zip(step.iter()) {
                *v -= d;
                norm = norm.max(d.abs() / (rtol * v.abs() + atol));
            }
            report.iterations += 1;
            if !norm.is_finite() {
                return None;
            }
            if stalled(norm, last, report.iterations) {
                // The step may be rounding noise: accept the point if every row is at its
                // rounding floor (module docs), else fall back.
                dae.residual(t, &self.trial, u, &mut self.residual);
                report.residual_evaluations += 1;
                let rows = (&self.row_entries[..], &self.jacobian[..]);
                let at_floor =
                    rows_at_floor(rows, &self.trial, &self.residual[nx..], &mut self.row_size);
                if !at_floor {
                    return None;
                }
                break;
            }
            if norm <= 1.0 {
                break;
            }
            last = norm;
        }
        let within = (nx..y.len())
            .all(|i| self.trial[i] >= structure.lower[i] && self.trial[i] <= structure.upper[i]);
        if !within || self.trial.iter().any(|v| !v.is_finite()) {
            return None;
        }
        y.copy_from_slice(&self.trial);
        Some(report)
    }

    /// The algebraic part of `y'` on the solution manifold for the differential part
    /// `dy[..nx]`: differentiating `g(x, z) = 0` along the solution gives
    /// `z' = −(∂g/∂z)⁻¹ (∂g/∂x) x'`, here with the carried Jacobian the last [`Self::solve`]
    /// factored (the Jacobian at the point before the input change: a first-order estimate,
    /// which is what the integrator's restart uses it for — its first-stage increment and the
    /// predictor of the later stages). Explicit time dependence of `g` is left out. Returns
    /// false, leaving `dy` unchanged, when no factorisation is available.
    pub fn algebraic_derivative(&mut self, dy: &mut [f64]) -> bool {
        let nx = self.nx;
        if self.factored_for.is_none() || dy.len() == nx {
            return false;
        }
        let rhs = &mut self.residual[nx..];
        rhs.iter_mut().for_each(|v| *v = 0.0);
        for &(k, i, j) in &self.coupling_entries {
            rhs[i] -= self.jacobian[k] * dy[j];
        }
        if !self.matrix.solve_factored(rhs) || rhs.iter().any(|v| !v.is_finite()) {
            return false;
        }
        dy[nx..].copy_from_slice(rhs);
        true
    }

    /// Factor the algebraic block of the carried Jacobian (evaluation `count`, values in
    /// `self.jacobian`) unless already done for it.
    fn refactor(&mut self, count: usize) -> bool {
        if self.factored_for == Some(count) {
            return true;
        }
        let (entries, jacobian) = (&self.block_entries, &self.jacobian);
        self.matrix.fill(|k| jacobian[entries[k]]);
        let ok = self.matrix.factor();
        self.factored_for = ok.then_some(count);
        ok
    }
}

/// The chord iteration on the subsystem `sub` only, on `trial` (a copy of `y`): the unknowns
/// outside it keep their values bit for bit. `None` (and `y` unchanged) as for the
/// whole-system iteration.
#[allow(clippy::too_many_arguments)]
fn partial_chord(
    dae: &dyn SemiExplicitDae,
    structure: &Structure,
    t: f64,
    (y, trial): (&mut [f64], &mut [f64]),
    u: &[f64],
    (rtol, atol): (f64, f64),
    sub: &mut SubBlock,
    (jacobian, count): (&[f64], usize),
) -> Option<ChordReport> {
    if !sub.refactor(jacobian, count) {
        return None;
    }
    let mut report = ChordReport {
        iterations: 0,
        residual_evaluations: 0,
    };
    let mut last = f64::INFINITY;
    loop {
        dae.residual_rows(sub.rows_id, t, trial, u, &mut sub.residual);
        report.residual_evaluations += 1;
        if !sub.solve() {
            return None;
        }
        let mut norm = 0.0f64;
        for (&j, d) in sub.unknowns.iter().zip(sub.residual.iter()) {
            let v = &mut trial[j];
            *v -= d;
            norm = norm.max(d.abs() / (rtol * v.abs() + atol));
        }
        report.iterations += 1;
        if !norm.is_finite() {
            return None;
        }
        if stalled(norm, last, report.iterations) {
            // As in the whole-system iteration: accept only at the rounding floor.
            dae.residual_rows(sub.rows_id, t, trial, u, &mut sub.residual);
            report.residual_evaluations += 1;
            let rows = (&sub.row_entries[..], jacobian);
            if !rows_at_floor(rows, trial, &sub.residual, &mut sub.row_size) {
                return None;
            }
            break;
        }
        if norm <= 1.0 {
            break;
        }
        last = norm;
    }
    let within = sub.unknowns.iter().all(|&j| {
        let v = trial[j];
        v.is_finite() && v >= structure.lower[j] && v <= structure.upper[j]
    });
    if !within {
        return None;
    }
    for &j in &sub.unknowns {
        y[j] = trial[j];
    }
    Some(report)
}

/// Whether the chord iteration has stopped converging after a step of weighted norm `norm`
/// (the previous one `last`): it contracted by less than [`MIN_CONTRACTION`], or it is still
/// above the tolerance after [`MAX_ITERATIONS`].
fn stalled(norm: f64, last: f64, iterations: usize) -> bool {
    norm > MIN_CONTRACTION * last || (norm > 1.0 && iterations == MAX_ITERATIONS)
}

/// Whether every row is at its rounding floor at `y`: `|r_l| ≤ ROW_ROUNDING·Σ_k |J_k|·|y_j|`
/// over the row's entries `(pattern position k, local row l, column j)` of `rows`, with the
/// Jacobian values `rows.1`; `residual` holds the rows' residuals, `size` is scratch of the
/// same length.
fn rows_at_floor(
    rows: (&[(usize, usize, usize)], &[f64]),
    y: &[f64],
    residual: &[f64],
    size: &mut [f64],
) -> bool {
    let (entries, jacobian) = rows;
    size.iter_mut().for_each(|s| *s = 0.0);
    for &(k, l, j) in entries {
        size[l] += jacobian[k].abs() * y[j].abs();
    }
    residual
        .iter()
        .zip(size.iter())
        .all(|(r, s)| r.abs() <= ROW_ROUNDING * s)
}

#[cfg(test)]
mod tests {
    //! Both tests start from the state of the flash SL-MPC run at RelTol 1e-10 / AbsTol 1e-12
    //! (MaxStep 0.001) before a move at t = 60.18, stored bit for bit in
    //! `tests/data/flash_floor_state.txt`: the drum's `dN/dt` (~1e-5 mol/s) is fixed by enthalpy
    //! rows of ~1e4 J/mol that round to 1.8e-12, so the Newton step on it stays at ~5e-13, above
    //! the 1e-15 the tight tolerances ask (module docs of `init.rs`, "The rounding floor").
    //! Reference: the same solve with an absolute tolerance above the floor (1e-9).

    use super::*;
    use crate::{CompiledDae, InitOptions, InitReport, InitSpec, hoist_for_run, initialise};
    use gmpc_compiler::dae::DaeSystem;

    /// The stored state before the move.
    struct Stalled {
        t: f64,
        y: Vec<f64>,
        u_old: Vec<f64>,
        u: Vec<f64>,
    }

    /// The DAE the flash SL-MPC run integrates (the feed's parameter-only blocks fixed) and
    /// the stored state.
    fn flash_floor() -> (DaeSystem, Stalled) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
        let mut lib = gmpc_compiler::Library::new();
        lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
        let p = gmpc_compiler::compile(&lib, Some("FlashSLMPC")).expect("compiles");
        let hoisted = hoist_for_run(&p.dae, &p.structure, &p.procedure).unwrap();
        let dae = hoisted.map_or(p.dae, |(d, _)| d);
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/flash_floor_state.txt"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let mut state = Stalled {
            t: f64::NAN,
            y: vec![],
            u_old: vec![],
            u: vec![],
        };
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let (key, bits) = line.split_once(' ').unwrap();
            let v = f64::from_bits(u64::from_str_radix(bits, 16).unwrap());
            match key {
                "t" => state.t = v,
                "y" => state.y.push(v),
                "u_old" => state.u_old.push(v),
                "u" => state.u.push(v),
                _ => panic!("unknown key {key}"),
            }
        }
        (dae, state)
    }

    /// The initialisation's bounded Newton from the stored state with absolute tolerance
    /// `atol`, the states held.
    fn bounded_newton(model: &CompiledDae, s: &Stalled, atol: f64) -> (Vec<f64>, InitReport) {
        let mut y = s.y.clone();
        let options = InitOptions {
            atol,
            ..InitOptions::default()
        };
        let spec = InitSpec::fixed(model.n_differential());
        let report = initialise(model, s.t, &mut y, &s.u, &spec, None, &options)
            .unwrap_or_else(|e| panic!("atol {atol:e}: {e}"));
        (y, report)
    }

    /// Asserts that `y` holds the stored states and that its algebraic unknowns are within
    /// the looser tolerance (1e-10 relative, 1e-9 absolute) of the reference's: both are
    /// within their own tolerances of the exact solution.
    fn assert_near_reference(model: &CompiledDae, s: &Stalled, y: &[f64], reference: &[f64]) {
        let nx = model.n_differential();
        assert_eq!(&y[..nx], &s.y[..nx], "the states are held");
        for j in nx..y.len() {
            let allowed = 2.0 * (1e-10 * reference[j].abs() + 1e-9);
            assert!(
                (y[j] - reference[j]).abs() <= allowed,
                "{} = {:e}, reference {:e}",
                model.variable_name(j),
                y[j],
                reference[j]
            );
        }
    }

    /// Before the rounding-floor test the chord iteration, aiming at 10⁻³ of the run's
    /// tolerances, stopped contracting and gave up. Now it accepts the point, which equals the
    /// reference within tolerance — on the whole system and on the part the move reaches.
    #[test]
    fn the_chord_iteration_accepts_the_rounding_floor_of_the_flash_rows() {
        let (dae, s) = flash_floor();
        let model = CompiledDae::new(&dae).unwrap();
        let structure = Structure::of(&model).unwrap();
        assert_eq!(s.y.len(), structure.n, "the stored state fits the model");
        let (reference, _) = bounded_newton(&model, &s, 1e-9);
        for partial in [false, true] {
            let mut chord = AlgebraicChord::new(&structure);
            chord.partial = partial;
            let mut y = s.y.clone();
            let carried = |out: &mut [f64]| {
                model.jacobian_values(s.t, &s.y, &s.u_old, out);
                Some(0)
            };
            let tolerances = (1e-3 * 1e-10, 1e-3 * 1e-12);
            let report = chord.solve(
                &model,
                &structure,
                s.t,
                &mut y,
                (&s.u, &s.u_old),
                tolerances,
                carried,
            );
            let report = report.unwrap_or_else(|| panic!("partial {partial}: no solution"));
            assert!(report.iterations <= MAX_ITERATIONS);
            assert_near_reference(&model, &s, &y, &reference);
        }
    }

    /// The bounded Newton the chord falls back to ran into its iteration limit there (E401 at
    /// t = 60.18 of the SL-MPC run). Now it stops at the floor, equals the reference within
    /// tolerance, and its point is consistent to the rounding of each row's terms.
    #[test]
    fn bounded_newton_stops_at_the_rounding_floor_of_the_flash_enthalpy_rows() {
        let (dae, s) = flash_floor();
        let model = CompiledDae::new(&dae).unwrap();
        let nx = model.n_differential();
        assert_eq!(s.y.len(), nx + model.n_algebraic(), "the stored state fits");
        assert_eq!(s.u.len(), model.n_inputs());
        assert_ne!(s.u, s.u_old, "a move");
        let (tight, report) = bounded_newton(&model, &s, InitOptions::default().atol);
        let (reference, _) = bounded_newton(&model, &s, 1e-9);
        assert!(
            report.iterations <= 8,
            "stops at the floor instead of iterating on: {} iterations",
            report.iterations
        );
        assert_near_reference(&model, &s, &tight, &reference);
        let mut r = vec![0.0; tight.len()];
        model.residual(s.t, &tight, &s.u, &mut r);
        let pattern = model.jacobian_pattern();
        let mut jac = vec![0.0; pattern.len()];
        model.jacobian_values(s.t, &tight, &s.u, &mut jac);
        let mut size = vec![0.0; tight.len()];
        for (&(i, j), v) in pattern.iter().zip(&jac) {
            size[i] += v.abs() * tight[j].abs();
        }
        for i in nx..tight.len() {
            assert!(
                r[i].abs() <= 64.0 * f64::EPSILON * size[i],
                "{}: residual {:e}, terms {:e}",
                model.equation_name(i),
                r[i],
                size[i]
            );
        }
    }
}
