//! Consistent initialisation: bounded damped Newton, BLT blocks, and failures that name the
//! block, its variables, the worst equations and the residual norm.
use gmpc_runtime::{
    BltBlock, InitFailure, InitOptions, InitSpec, SemiExplicitDae, SimError, initialise,
};

/// One state x (x' = -x) and algebraics
/// z1 = x + 1, z2 = z1², z3 = z1 + z2 + exp(-z3) (implicit in z3): a lower-triangular chain.
struct Chain;

impl SemiExplicitDae for Chain {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        3
    }
    fn variable_name(&self, i: usize) -> String {
        ["x", "z1", "z2", "z3"][i].into()
    }
    fn equation_name(&self, i: usize) -> String {
        ["ode", "def_z1", "def_z2", "def_z3"][i].into()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = -y[0];
        r[1] = y[1] - y[0] - 1.0;
        r[2] = y[2] - y[1] * y[1];
        r[3] = y[3] - y[1] - y[2] - (-y[3]).exp();
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![
            (0, 0),
            (1, 0),
            (1, 1),
            (2, 1),
            (2, 2),
            (3, 1),
            (3, 2),
            (3, 3),
        ]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[
            -1.0,
            -1.0,
            1.0,
            -2.0 * y[1],
            1.0,
            -1.0,
            -1.0,
            1.0 + (-y[3]).exp(),
        ]);
    }
}

#[test]
fn whole_system_and_blt_blocks_agree() {
    let blocks = [
        BltBlock {
            equations: vec![1],
            unknowns: vec![1],
        },
        BltBlock {
            equations: vec![2],
            unknowns: vec![2],
        },
        BltBlock {
            equations: vec![3],
            unknowns: vec![3],
        },
    ];
    let mut whole = [2.0, 0.0, 0.0, 0.0];
    let mut blocked = whole;
    let opts = InitOptions::default();
    let r1 = initialise(
        &Chain,
        0.0,
        &mut whole,
        &[],
        &InitSpec::fixed(1),
        None,
        &opts,
    )
    .unwrap();
    let r2 = initialise(
        &Chain,
        0.0,
        &mut blocked,
        &[],
        &InitSpec::fixed(1),
        Some(&blocks),
        &opts,
    )
    .unwrap();
    assert_eq!(r2.blocks, 3);
    assert_eq!(whole[0], 2.0, "the state is held");
    assert!(
        (whole[1] - 3.0).abs() < 1e-12 && (whole[2] - 9.0).abs() < 1e-12,
        "{whole:?} {r1:?}"
    );
    // z3 - 12 = exp(-z3): solve independently by fixed-point iteration.
    let mut z3: f64 = 12.0;
    for _ in 0..50 {
        z3 = 12.0 + (-z3).exp();
    }
    for (a, b) in whole.iter().zip(&blocked) {
        assert!((a - b).abs() < 1e-12);
    }
    assert!((whole[3] - z3).abs() < 1e-12);
    assert!(r1.residual_norm < 1e-10 && r2.residual_norm < 1e-10);
    // Exact Jacobian, exact LU: quadratic convergence, a handful of iterations.
    assert!(r1.iterations <= 7 && r2.iterations <= 9, "{r1:?} {r2:?}");
}

#[test]
fn invalid_blocks_are_reported() {
    let blocks = [BltBlock {
        equations: vec![1, 2],
        unknowns: vec![1, 2],
    }];
    let mut y = [2.0, 0.0, 0.0, 0.0];
    let err = initialise(
        &Chain,
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(1),
        Some(&blocks),
        &Default::default(),
    )
    .unwrap_err();
    match err {
        SimError::Init(e) => {
            assert!(matches!(e.failure, InitFailure::InvalidBlocks(_)));
            assert!(e.to_string().contains("def_z3"), "{e}");
        }
        other => panic!("{other}"),
    }
}

/// `x' = x² - 4 + u` (steady state solved), `0 = z - sqrt-free (x - 1)`; bounds select the root.
struct Roots {
    lower: f64,
}

impl SemiExplicitDae for Roots {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn n_inputs(&self) -> usize {
        1
    }
    fn variable_name(&self, i: usize) -> String {
        ["level", "z"][i].into()
    }
    fn residual(&self, _t: f64, y: &[f64], u: &[f64], r: &mut [f64]) {
        r[0] = y[0] * y[0] - 4.0 + u[0];
        r[1] = y[1] - (y[0] - 1.0);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[2.0 * y[0], -1.0, 1.0]);
    }
    fn bounds(&self, i: usize) -> (f64, f64) {
        if i == 0 {
            (self.lower, 10.0)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        }
    }
}

#[test]
fn steady_state_respects_bounds() {
    let spec = InitSpec::steady_state(1);
    let opts = InitOptions::default();
    let mut y = [-3.0, 0.0];
    initialise(
        &Roots { lower: -10.0 },
        0.0,
        &mut y,
        &[0.0],
        &spec,
        None,
        &opts,
    )
    .unwrap();
    assert!(
        (y[0] + 2.0).abs() < 1e-12,
        "unbounded: nearest root -2, got {}",
        y[0]
    );
    let mut y = [-3.0, 0.0];
    initialise(
        &Roots { lower: 0.5 },
        0.0,
        &mut y,
        &[0.0],
        &spec,
        None,
        &opts,
    )
    .unwrap();
    assert!(
        (y[0] - 2.0).abs() < 1e-12,
        "bounded below by 0.5: root 2, got {}",
        y[0]
    );
    assert!((y[1] - 1.0).abs() < 1e-12);
}

#[test]
fn unsolvable_system_names_block_variables_and_residual() {
    // x² - 4 + 5 = 0 has no real root.
    let mut y = [1.0, 0.0];
    let err = initialise(
        &Roots { lower: -10.0 },
        0.0,
        &mut y,
        &[5.0],
        &InitSpec::steady_state(1),
        None,
        &InitOptions::default(),
    )
    .unwrap_err();
    let SimError::Init(e) = err else {
        panic!("{err}")
    };
    assert!(e.variables.contains(&"level".to_string()) && e.variables.contains(&"z".to_string()));
    assert!(
        e.residual_norm >= 0.99,
        "the residual cannot drop below 1: {}",
        e.residual_norm
    );
    assert_eq!(e.worst_equations[0].0, "equation 0");
    let text = e.to_string();
    for needle in [
        "block 1/1",
        "level",
        "residual norm",
        "worst equations",
        "Hint",
    ] {
        assert!(text.contains(needle), "{needle} missing in: {text}");
    }
}

/// An algebraic variable that appears in no equation: the Jacobian block is singular.
struct Dangling;

impl SemiExplicitDae for Dangling {
    fn n_differential(&self) -> usize {
        0
    }
    fn n_algebraic(&self) -> usize {
        2
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = y[0] - 1.0;
        r[1] = 2.0 * y[0] - 3.0;
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 0)]
    }
    fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[1.0, 2.0]);
    }
}

#[test]
fn singular_system_is_reported() {
    let mut y = [0.0, 0.0];
    let err = initialise(
        &Dangling,
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(0),
        None,
        &Default::default(),
    )
    .unwrap_err();
    let SimError::Init(e) = err else {
        panic!("{err}")
    };
    assert_eq!(e.failure, InitFailure::SingularJacobian);
    assert!(e.to_string().contains("y[1]"), "{e}");
}

/// `0 = ln(z) - 1` from a negative guess: NaN at the first evaluation.
struct Log;

impl SemiExplicitDae for Log {
    fn n_differential(&self) -> usize {
        0
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = y[0].ln() - 1.0;
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = 1.0 / y[0];
    }
    fn bounds(&self, _i: usize) -> (f64, f64) {
        (1e-3, f64::INFINITY)
    }
}

#[test]
fn bounds_keep_newton_in_the_domain() {
    // The guess -1 is clamped to the bound 1e-3, and the line search keeps z positive.
    let mut y = [-1.0];
    initialise(
        &Log,
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(0),
        None,
        &Default::default(),
    )
    .unwrap();
    assert!((y[0] - std::f64::consts::E).abs() < 1e-10);
}

#[test]
fn large_blocks_use_the_sparse_path() {
    // 200 decoupled equations z_i = i + exp(-z_i)·0 … as one block: exercises faer sparse LU.
    struct Many;
    impl SemiExplicitDae for Many {
        fn n_differential(&self) -> usize {
            0
        }
        fn n_algebraic(&self) -> usize {
            200
        }
        fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
            for i in 0..200 {
                let next = if i + 1 < 200 { y[i + 1] } else { 0.0 };
                r[i] = y[i] * y[i] * y[i] + y[i] - 0.1 * next - i as f64;
            }
        }
        fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
            let mut p: Vec<_> = (0..200).map(|i| (i, i)).collect();
            p.extend((0..199).map(|i| (i, i + 1)));
            p
        }
        fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
            for i in 0..200 {
                v[i] = 3.0 * y[i] * y[i] + 1.0;
            }
            for i in 0..199 {
                v[200 + i] = -0.1;
            }
        }
    }
    let mut y = vec![1.0; 200];
    let report = initialise(
        &Many,
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(0),
        None,
        &Default::default(),
    )
    .unwrap();
    assert!(report.residual_norm < 1e-10);
    assert!(report.iterations < 30, "{report:?}");
}
