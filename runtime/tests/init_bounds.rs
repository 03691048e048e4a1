//! Consistent initialisation near a bound where the model is singular: the Newton step is kept
//! strictly inside the bounds (fraction to the boundary) and a trial point with a non-finite
//! residual or Jacobian is backtracked from instead of failing.
use gmpc_runtime::{InitOptions, InitSpec, SemiExplicitDae, initialise};

/// A drum drained by gravity: `ML' = F - L`, `0 = L - Cv·sqrt(ML)`, `ML ≥ 0` — the liquid
/// level block of the flowsheet example. Steady state: `L = F`, `ML = (F / Cv)²`.
struct GravityDrain {
    feed: f64,
    cv: f64,
}

impl SemiExplicitDae for GravityDrain {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn variable_name(&self, i: usize) -> String {
        ["ML", "L"][i].into()
    }
    fn equation_name(&self, i: usize) -> String {
        ["balance", "outflow"][i].into()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = self.feed - y[1];
        r[1] = y[1] - self.cv * y[0].sqrt();
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 1), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        // Infinite at ML = 0, the lower bound.
        v.copy_from_slice(&[-1.0, -self.cv / (2.0 * y[0].sqrt()), 1.0]);
    }
    fn bounds(&self, i: usize) -> (f64, f64) {
        if i == 0 { (0.0, 1e5) } else { (0.0, 1e3) }
    }
}

#[test]
fn newton_path_through_a_sqrt_bound_converges_to_the_steady_state() {
    // From ML = 10 the full Newton step on `L - Cv·sqrt(ML)` lands at ML ≈ -2.1; projecting it
    // onto the bound 0 made the Jacobian infinite. The fraction-to-the-boundary rule keeps
    // ML > 0 and Newton converges to ML = (F / Cv)² = 1.5625.
    let dae = GravityDrain { feed: 0.5, cv: 0.4 };
    let mut y = [10.0, 1.0];
    let report = initialise(
        &dae,
        0.0,
        &mut y,
        &[],
        &InitSpec::steady_state(1),
        None,
        &InitOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let ml = (0.5f64 / 0.4).powi(2);
    assert!((y[0] - ml).abs() < 1e-9, "ML = {}, expected {ml}", y[0]);
    assert!((y[1] - 0.5).abs() < 1e-12, "L = {}", y[1]);
    assert!(report.residual_norm <= 1e-10, "{report:?}");
}

#[test]
fn the_same_with_blt_blocks_as_in_the_compiled_flowsheet() {
    // Block 1: the balance for L; block 2: the outflow for ML alone (how the compiler orders
    // the flowsheet's drum: L from the steady-state balance, then ML from SQRT).
    let dae = GravityDrain { feed: 0.5, cv: 0.4 };
    let blocks = [
        gmpc_runtime::BltBlock {
            equations: vec![0],
            unknowns: vec![1],
        },
        gmpc_runtime::BltBlock {
            equations: vec![1],
            unknowns: vec![0],
        },
    ];
    for guess in [10.0, 100.0, 1e4, 1e-12] {
        let mut y = [guess, 1.0];
        initialise(
            &dae,
            0.0,
            &mut y,
            &[],
            &InitSpec::steady_state(1),
            Some(&blocks),
            &InitOptions::default(),
        )
        .unwrap_or_else(|e| panic!("guess ML = {guess}: {e}"));
        assert!(
            (y[0] - 1.5625).abs() < 1e-9 && (y[1] - 0.5).abs() < 1e-12,
            "guess ML = {guess}: {y:?}"
        );
    }
}
