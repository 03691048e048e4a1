//! The Jacobian reuse at a nearly consistent point (`LinearizeOptions::jacobian_reuse_tolerance`):
//! a start whose (x', z) are off by 1e-7 relative — the integrator's state in an SL-MPC loop —
//! takes one Newton step and builds the model from the start's Jacobian and LU; A, B, C, D must
//! equal those of a fresh Jacobian at the converged point (tolerance 0) to 1e-5 relative, and a
//! start far from consistency must still refresh the Jacobian (same model as tolerance 0).
//! Also the static-pivot refactorisation of `J`: later `at` calls keep the first pivots and give
//! the model that a freshly pivoted factorisation (a new linearizer) gives, to 1e-10.

use gmpc_compiler::linearize::{LinearModel, LinearizeOptions, Linearizer, LinearizerSpec};
use gmpc_compiler::tape::{SlotKind, SlotLayout, Tape};

#[path = "models/reactor_chain.rs"]
mod reactor_chain;
use reactor_chain::reactor_chain;

fn linearizer(tape: &Tape, layout: &SlotLayout, reuse: f64) -> Linearizer {
    let (_, _, _, inputs, outputs, _) = reactor_chain(4);
    Linearizer::new(LinearizerSpec {
        residuals: tape,
        layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: LinearizeOptions {
            jacobian_reuse_tolerance: reuse,
            ..LinearizeOptions::default()
        },
    })
    .unwrap()
}

fn max_rel_diff(a: &LinearModel, b: &LinearModel) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in [(&a.a, &b.a), (&a.b, &b.b), (&a.c, &b.c), (&a.d, &b.d)] {
        let scale = (0..x.nrows())
            .flat_map(|i| (0..x.ncols()).map(move |j| (i, j)))
            .fold(1e-300f64, |m, (i, j)| m.max(y[(i, j)].abs()));
        for i in 0..x.nrows() {
            for j in 0..x.ncols() {
                worst = worst.max((x[(i, j)] - y[(i, j)]).abs() / scale);
            }
        }
    }
    worst
}

#[test]
fn nearly_consistent_point_reuses_the_jacobian_and_matches_a_fresh_one() {
    let (arena, residuals, layout, _, _, guess) = reactor_chain(4);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut reuse = linearizer(&tape, &layout, 1e-6);
    let mut fresh = linearizer(&tape, &layout, 0.0);
    reuse.at(&guess).unwrap();
    let mut near = reuse.consistent_point().to_vec();
    for (s, v) in near.iter_mut().enumerate() {
        let kind = layout.kind(gmpc_compiler::tape::SlotId(s as u32));
        if matches!(kind, SlotKind::Derivative | SlotKind::Algebraic) {
            *v += 1e-7 * (v.abs() + 1e-3);
        }
    }
    let a = reuse.at(&near).unwrap().clone();
    assert!(
        reuse.newton_iterations() <= 2,
        "a step or two from 1e-7 off"
    );
    let b = fresh.at(&near).unwrap().clone();
    let d = max_rel_diff(&a, &b);
    assert!(d < 1e-5, "reused-Jacobian model differs by {d:e}");
    assert!(
        a.xdot
            .iter()
            .zip(&b.xdot)
            .all(|(x, y)| (x - y).abs() <= 1e-12 * (1.0 + y.abs())),
        "xdot is that of the converged point either way"
    );
    // Far from consistency (states moved 5 %): the first step is large, so the Jacobian is
    // refreshed at the end and both settings give the same model to rounding.
    let mut far = near.clone();
    for (x, _) in reuse.states() {
        far[x.index()] *= 1.05;
    }
    let a = reuse.at(&far).unwrap().clone();
    assert!(reuse.newton_iterations() >= 2);
    let b = fresh.at(&far).unwrap().clone();
    let d = max_rel_diff(&a, &b);
    assert!(d < 1e-12, "refreshed models differ by {d:e}");
}

#[test]
fn static_pivot_refactorisation_matches_a_freshly_pivoted_one() {
    let (arena, residuals, layout, _, _, guess) = reactor_chain(4);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut kept = linearizer(&tape, &layout, 0.0);
    kept.at(&guess).unwrap();
    let first_repivots = kept.lu_repivots();
    let base = kept.consistent_point().to_vec();
    for (k, factor) in [1.02, 0.97, 1.1, 0.9].into_iter().enumerate() {
        let mut point = base.clone();
        for (i, (x, _)) in kept.states().enumerate() {
            point[x.index()] *= if (i + k) % 2 == 0 {
                factor
            } else {
                2.0 - factor
            };
        }
        let a = kept.at(&point).unwrap().clone();
        let mut fresh = linearizer(&tape, &layout, 0.0);
        let b = fresh.at(&point).unwrap().clone();
        let d = max_rel_diff(&a, &b);
        assert!(d < 1e-10, "point {k}: static-pivot model differs by {d:e}");
    }
    assert_eq!(
        kept.lu_repivots(),
        first_repivots,
        "moderate moves keep the first pivots"
    );
}

/// The default `jacobian_reuse_tolerance` (1e-5) against the integrator's default rtol (1e-6):
/// a start whose (x', z) are off by a few rtol, as an integrator state is, builds the model from
/// the start's Jacobian (one evaluation) within 1e-4 relative of a fresh one; a start off by
/// 1e-3 relative still refreshes and matches a fresh Jacobian to rounding.
#[test]
fn default_tolerance_covers_a_few_integrator_rtol() {
    let (arena, residuals, layout, inputs, outputs, guess) = reactor_chain(4);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut default = Linearizer::new(LinearizerSpec {
        residuals: &tape,
        layout: &layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: LinearizeOptions::default(),
    })
    .unwrap();
    assert_eq!(LinearizeOptions::default().jacobian_reuse_tolerance, 1e-5);
    let mut fresh = linearizer(&tape, &layout, 0.0);
    default.at(&guess).unwrap();
    let base = default.consistent_point().to_vec();
    let off_by = |rel: f64| {
        let mut p = base.clone();
        for (s, v) in p.iter_mut().enumerate() {
            let kind = layout.kind(gmpc_compiler::tape::SlotId(s as u32));
            if matches!(kind, SlotKind::Derivative | SlotKind::Algebraic) {
                *v += rel * (v.abs() + 1e-3);
            }
        }
        p
    };
    let near = off_by(3e-6);
    let a = default.at(&near).unwrap().clone();
    assert_eq!(default.newton_iterations(), 1);
    assert_eq!(default.jacobian_evaluations(), 1, "3e-6 off: J reused");
    let b = fresh.at(&near).unwrap().clone();
    assert!(fresh.jacobian_evaluations() >= 2, "tolerance 0 refreshes");
    let d = max_rel_diff(&a, &b);
    assert!(d < 1e-4, "reused-Jacobian model differs by {d:e}");
    let far = off_by(1e-3);
    let a = default.at(&far).unwrap().clone();
    assert!(default.jacobian_evaluations() >= 2, "1e-3 off: J refreshed");
    let b = fresh.at(&far).unwrap().clone();
    let d = max_rel_diff(&a, &b);
    assert!(d < 1e-12, "refreshed models differ by {d:e}");
}
