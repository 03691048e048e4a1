//! Scale-aware convergence of the initialisation: a block whose rows are tiny (1e-9 × O(1))
//! is not "converged" at a guess 0.5 % off (an absolute residual tolerance of 1e-10 accepted
//! it), and the same block scaled by 1e12 (round-off of its residual up to 1e12 ε ≈ 1e-4) or
//! by 1 is solved to the same relative accuracy.
use gmpc_runtime::{InitOptions, InitSpec, SemiExplicitDae, initialise};

/// Two algebraics, `scale·(x1 x2 − 2) = 0`, `scale·(x1 + x2 − 3.5) = 0`: irrational roots
/// `x1 = (3.5 ± √4.25)/2`, `x2 = 3.5 − x1` (so Newton does not land on them exactly).
struct Scaled {
    scale: f64,
}

impl SemiExplicitDae for Scaled {
    fn n_differential(&self) -> usize {
        0
    }
    fn n_algebraic(&self) -> usize {
        2
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = self.scale * (y[0] * y[1] - 2.0);
        r[1] = self.scale * (y[0] + y[1] - 3.5);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (0, 1), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[self.scale * y[1], self.scale * y[0], self.scale, self.scale]);
    }
}

/// The root with the larger x1.
fn root() -> [f64; 2] {
    let x1 = (3.5 + 4.25f64.sqrt()) / 2.0;
    [x1, 2.0 / x1]
}

fn close(y: [f64; 2], tol: f64) -> bool {
    let r = root();
    (y[0] - r[0]).abs() <= tol * r[0] && (y[1] - r[1]).abs() <= tol * r[1]
}

fn solve(scale: f64, guess: [f64; 2]) -> [f64; 2] {
    let mut y = guess;
    initialise(
        &Scaled { scale },
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(0),
        None,
        &InitOptions::default(),
    )
    .unwrap_or_else(|e| panic!("scale {scale}: {e}"));
    y
}

#[test]
fn tiny_rows_are_solved_to_the_relative_tolerance_not_accepted_at_the_guess() {
    // 0.5 % off along the second row: the residuals are 1e-9 × (0.01, 0), below 1e-10.
    let [x1, x2] = root();
    let guess = [x1 * 1.005, x2 - 0.005 * x1];
    let y = solve(1e-9, guess);
    assert!(close(y, 1e-13), "{y:?} vs {:?}", root());
}

#[test]
fn huge_rows_converge_to_the_same_root() {
    let y = solve(1e12, [2.5, 1.0]);
    assert!(close(y, 1e-13), "{y:?} vs {:?}", root());
}

#[test]
fn well_scaled_rows_agree_with_the_scaled_ones() {
    let y = solve(1.0, [2.5, 1.0]);
    assert!(close(y, 1e-14), "{y:?} vs {:?}", root());
}

/// `x = 1` (a state held) and `(x − 1)·z = 0`: every z solves the second row and its
/// Jacobian is singular there. The guess satisfies the residual test, so it is accepted and
/// the singularity is left to the linearizer (E308) instead of failing the initialisation.
struct SingularAtTheSolution;

impl SemiExplicitDae for SingularAtTheSolution {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = -y[0];
        r[1] = (y[0] - 1.0) * y[1];
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[-1.0, y[1], y[0] - 1.0]);
    }
}

#[test]
fn a_singular_block_whose_residual_holds_is_accepted() {
    let mut y = [1.0, 0.7];
    let opts = InitOptions::default();
    let spec = InitSpec::fixed(1);
    initialise(&SingularAtTheSolution, 0.0, &mut y, &[], &spec, None, &opts).unwrap();
    assert_eq!(y, [1.0, 0.7]);
    // With x = 2 the row is regular and z = 0 its solution.
    let mut y = [2.0, 0.7];
    initialise(&SingularAtTheSolution, 0.0, &mut y, &[], &spec, None, &opts).unwrap();
    assert_eq!(y[1], 0.0);
}
