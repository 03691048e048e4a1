//! Re-initialisation of only what an input change touches (`simulate/partial.rs`): on a DAE
//! whose inputs each feed part of the algebraic system, the partial re-solve equals the
//! whole-system re-solve, the unknowns upstream of or beside the change keep their bits, an
//! input that reaches everything falls back to the whole system, and the compiled DAE's row
//! evaluation equals its full residual.

use std::cell::{Cell, RefCell};

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{CompiledDae, InitSpec, Method, SemiExplicitDae, SimulationOptions, Simulator};

/// `y = [x, z1, z2, z3, z4]`, `u = [u0, u1, u2]`:
///
/// ```text
///     x' = -x + 0.1 z3 + 0.1 z4
///     0  = z1³ + z1 - x - u2           (g1)
///     0  = z2 - z1 u0                  (g2)
///     0  = exp(z3) + z3 - z2           (g3)
///     0  = z4 + z4³ - u1 - 0.1 u2      (g4)
/// ```
///
/// A change of `u0` moves `z2, z3` (g2, then g3), of `u1` only `z4`, of `u2` everything.
struct Split {
    /// Whether rows can be evaluated on their own (else the simulator re-solves everything).
    rows_on_their_own: bool,
    prepared: RefCell<Vec<Vec<usize>>>,
    full_evaluations: Cell<usize>,
    row_evaluations: Cell<usize>,
}

impl Split {
    fn new(rows_on_their_own: bool) -> Self {
        Self {
            rows_on_their_own,
            prepared: RefCell::new(Vec::new()),
            full_evaluations: Cell::new(0),
            row_evaluations: Cell::new(0),
        }
    }

    fn row(i: usize, y: &[f64], u: &[f64]) -> f64 {
        let [x, z1, z2, z3, z4] = [y[0], y[1], y[2], y[3], y[4]];
        match i {
            0 => -x + 0.1 * z3 + 0.1 * z4,
            1 => z1 * z1 * z1 + z1 - x - u[2],
            2 => z2 - z1 * u[0],
            3 => z3.exp() + z3 - z2,
            _ => z4 + z4 * z4 * z4 - u[1] - 0.1 * u[2],
        }
    }
}

impl SemiExplicitDae for Split {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        4
    }
    fn n_inputs(&self) -> usize {
        3
    }
    fn residual(&self, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        self.full_evaluations.set(self.full_evaluations.get() + 1);
        for (i, o) in out.iter_mut().enumerate() {
            *o = Self::row(i, y, u);
        }
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![
            (0, 0),
            (0, 3),
            (0, 4),
            (1, 0),
            (1, 1),
            (2, 1),
            (2, 2),
            (3, 2),
            (3, 3),
            (4, 4),
        ]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], u: &[f64], v: &mut [f64]) {
        let [z1, z3, z4] = [y[1], y[3], y[4]];
        v.copy_from_slice(&[
            -1.0,
            0.1,
            0.1,
            -1.0,
            3.0 * z1 * z1 + 1.0,
            -u[0],
            1.0,
            -1.0,
            z3.exp() + 1.0,
            1.0 + 3.0 * z4 * z4,
        ]);
    }
    fn input_pattern(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(1, 2), (2, 0), (4, 1), (4, 2)])
    }
    fn prepare_rows(&self, rows: &[usize]) -> Option<usize> {
        if !self.rows_on_their_own {
            return None;
        }
        let mut prepared = self.prepared.borrow_mut();
        prepared.push(rows.to_vec());
        Some(prepared.len() - 1)
    }
    fn residual_rows(&self, id: usize, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        self.row_evaluations.set(self.row_evaluations.get() + 1);
        for (o, &i) in out.iter_mut().zip(&self.prepared.borrow()[id]) {
            *o = Self::row(i, y, u);
        }
    }
}

fn options() -> SimulationOptions {
    SimulationOptions {
        method: Method::Esdirk34,
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    }
}

/// A simulator at t = 0.1 from the consistent point for `u = [1, 0.5, 0.2]`, x = 1.
fn simulator(dae: &Split) -> Simulator<'_> {
    let y0 = [1.0, 0.8, 0.8, 0.3, 0.4];
    let u = [1.0, 0.5, 0.2];
    let mut sim = Simulator::new(dae, 0.0, &y0, &u, &InitSpec::fixed(1), None, options()).unwrap();
    sim.set_partial_reinitialisation(true);
    sim.advance_to(0.1).unwrap();
    sim
}

fn worst_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

#[test]
fn a_move_re_solves_only_the_unknowns_downstream_of_it() {
    let (partial, full) = (Split::new(true), Split::new(false));
    let (mut a, mut b) = (simulator(&partial), simulator(&full));
    // The integrator leaves the algebraic equations satisfied to its Newton tolerance only, a
    // whole-system re-solve to 10⁻³ of it: start both from the same whole-system re-solve
    // (a move of u2, which reaches everything) so that the comparison is of the moves alone.
    a.set_inputs(&[1.0, 0.5, 0.25]).unwrap();
    b.set_inputs(&[1.0, 0.5, 0.25]).unwrap();
    assert_eq!(a.state(), b.state(), "same integration before the moves");
    // u0 moves z2 and z3; u1 moves z4.
    for (u, moved) in [([1.3, 0.5, 0.25], [2, 3]), ([1.3, 0.55, 0.25], [4, 4])] {
        let before = a.state();
        let (full_calls, row_calls) = (
            partial.full_evaluations.get(),
            partial.row_evaluations.get(),
        );
        a.set_inputs(&u).unwrap();
        b.set_inputs(&u).unwrap();
        // One whole residual: `x'` at the new point (this DAE's `f` is not a copy of unknowns).
        assert_eq!(
            partial.full_evaluations.get(),
            full_calls + 1,
            "{u:?}: no whole residual for the re-solve"
        );
        assert!(
            partial.row_evaluations.get() > row_calls,
            "{u:?}: rows evaluated"
        );
        let (after, reference) = (a.state(), b.state());
        for i in 0..5 {
            if moved.contains(&i) {
                assert_ne!(after[i], before[i], "{u:?}: y[{i}] re-solved");
            } else {
                assert_eq!(
                    after[i].to_bits(),
                    before[i].to_bits(),
                    "{u:?}: y[{i}] kept"
                );
            }
        }
        let d = worst_difference(&after, &reference);
        assert!(
            d <= 1e-12,
            "{u:?}: partial and full re-solves differ by {d:e}"
        );
        let mut r = [0.0; 5];
        full.residual(0.1, &after, &u, &mut r);
        assert!(
            r[1..].iter().all(|v| v.abs() < 1e-11),
            "{u:?}: consistent: {r:?}"
        );
    }
    // And the integration goes on alike.
    a.advance_to(0.3).unwrap();
    b.advance_to(0.3).unwrap();
    let d = worst_difference(&a.state(), &b.state());
    assert!(d < 1e-9, "trajectories differ by {d:e}");
}

#[test]
fn an_input_reaching_everything_re_solves_the_whole_system() {
    let (partial, full) = (Split::new(true), Split::new(false));
    let (mut a, mut b) = (simulator(&partial), simulator(&full));
    let u = [1.0, 0.5, 0.5];
    let rows_before = partial.row_evaluations.get();
    let full_before = partial.full_evaluations.get();
    a.set_inputs(&u).unwrap();
    b.set_inputs(&u).unwrap();
    assert_eq!(partial.row_evaluations.get(), rows_before, "no row subset");
    assert!(partial.full_evaluations.get() > full_before);
    let (after, reference) = (a.state(), b.state());
    assert_eq!(after, reference, "the same whole-system chord iteration");
    let mut r = [0.0; 5];
    full.residual(0.1, &after, &u, &mut r);
    assert!(r[1..].iter().all(|v| v.abs() < 1e-11), "consistent: {r:?}");
}

#[test]
fn unchanged_inputs_leave_the_state_alone() {
    let partial = Split::new(true);
    let mut a = simulator(&partial);
    let before = a.state();
    let full_before = partial.full_evaluations.get();
    a.set_inputs(&[1.0, 0.5, 0.2]).unwrap();
    assert_eq!(a.state(), before);
    assert_eq!(partial.full_evaluations.get(), full_before + 1, "only x'");
}

/// The flash flowsheet: every valve stem feeds some equations, and a prepared row subset
/// evaluates exactly those rows of the full residual (unlocked and with locked modes).
#[test]
fn compiled_rows_equal_the_full_residual() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    let p = compile(&lib, Some("FlashSLMPC")).unwrap();
    let model = CompiledDae::new(&p.dae).unwrap();
    let n = model.n_differential() + model.n_algebraic();
    let inputs = model
        .input_pattern()
        .expect("the compiled DAE knows its inputs");
    for k in 0..model.n_inputs() {
        if model.input_name(k).ends_with(".stem") {
            assert!(
                inputs.iter().any(|&(_, i)| i == k),
                "stem {k} read somewhere"
            );
        }
    }
    assert!(inputs.iter().all(|&(r, i)| r < n && i < model.n_inputs()));
    let y: Vec<f64> = model
        .default_guess()
        .iter()
        .enumerate()
        .map(|(i, v)| v + 1e-3 * (i as f64).sin())
        .collect();
    let u = model.system().input_values.clone();
    let rows: Vec<usize> = (0..n).filter(|r| r % 7 == 3 || *r < 2).collect();
    let id = model.prepare_rows(&rows).unwrap();
    let mut full = vec![0.0; n];
    let mut part = vec![0.0; rows.len()];
    let mut check = |label: &str| {
        model.residual(0.5, &y, &u, &mut full);
        model.residual_rows(id, 0.5, &y, &u, &mut part);
        for (p, &r) in rows.iter().enumerate() {
            assert_eq!(part[p].to_bits(), full[r].to_bits(), "{label}: row {r}");
        }
    };
    check("unlocked");
    let modes: Vec<bool> = (0..model.n_modes()).map(|k| k % 2 == 0).collect();
    model.lock_modes(&modes).unwrap();
    check("locked");
    model.unlock_modes();
}
