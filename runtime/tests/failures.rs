//! Integration failures carry the time, the variable or equation and a hint.
use gmpc_runtime::{InitSpec, SemiExplicitDae, SimError, SimulationOptions, Simulator};

/// `x' = -1`, `0 = z - sqrt(x)`: the square root's argument turns negative at t = 1.
struct Drain;

impl SemiExplicitDae for Drain {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn variable_name(&self, i: usize) -> String {
        ["drum.level", "drum.flow"][i].into()
    }
    fn equation_name(&self, i: usize) -> String {
        ["drum.balance", "drum.outlet_law"][i].into()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = -1.0;
        r[1] = y[1] - y[0].sqrt();
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = -0.5 / y[0].sqrt();
        v[1] = 1.0;
    }
}

#[test]
fn nan_in_a_residual_names_the_equation_and_time() {
    let mut sim = Simulator::new(
        &Drain,
        0.0,
        &[1.0, 1.0],
        &[],
        &InitSpec::fixed(1),
        None,
        SimulationOptions {
            reporting_interval: Some(0.1),
            ..Default::default()
        },
    )
    .unwrap();
    let err = sim.advance_to(2.0).unwrap_err();
    match &err {
        SimError::NonFiniteResidual { time, equation, .. } => {
            assert_eq!(equation, "drum.outlet_law");
            assert!(*time > 0.9 && *time < 1.1, "{time}");
        }
        other => panic!("unexpected: {other}"),
    }
    assert!(err.to_string().contains("Hint"), "{err}");
    // Results up to the failure survive: the grid up to about t = 0.9.
    let traj = sim.trajectory();
    assert!(traj.len() >= 10, "{:?}", traj.times());
    let flow = traj.column("drum.flow").unwrap();
    for (t, f) in traj.times().iter().zip(&flow) {
        assert!((f - (1.0 - t).sqrt()).abs() < 1e-4, "t = {t}: flow {f}");
    }
}

/// `x' = x²` from x = 1 blows up at t = 1.
struct Blowup;

impl SemiExplicitDae for Blowup {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        0
    }
    fn variable_name(&self, _i: usize) -> String {
        "reactor.T".into()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = y[0] * y[0];
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = 2.0 * y[0];
    }
}

#[test]
fn finite_time_blow_up_is_reported_near_the_singularity() {
    let mut sim = Simulator::new(
        &Blowup,
        0.0,
        &[1.0],
        &[],
        &InitSpec::fixed(1),
        None,
        Default::default(),
    )
    .unwrap();
    let err = sim.advance_to(2.0).unwrap_err();
    let time = match &err {
        SimError::StepFailed { time, variable, .. } => {
            assert_eq!(variable, "reactor.T");
            *time
        }
        other => panic!("unexpected: {other}"),
    };
    assert!(time > 0.99 && time <= 1.0 + 1e-6, "{time}: {err}");
    assert!(err.to_string().contains("reactor.T"), "{err}");
}

/// A model object with a broken pattern or bounds is rejected with a message, not a panic.
struct Broken {
    pattern: Vec<(usize, usize)>,
    bounds: (f64, f64),
}

impl SemiExplicitDae for Broken {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        r[0] = -y[0];
        r[1] = y[1] - y[0];
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        self.pattern.clone()
    }
    fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], v: &mut [f64]) {
        v.iter_mut().for_each(|x| *x = 1.0);
    }
    fn bounds(&self, _i: usize) -> (f64, f64) {
        self.bounds
    }
}

#[test]
fn inconsistent_model_objects_are_rejected() {
    let cases = [
        (
            vec![(0, 0), (2, 1)],
            (f64::NEG_INFINITY, f64::INFINITY),
            "outside",
        ),
        (
            vec![(0, 0), (0, 0)],
            (f64::NEG_INFINITY, f64::INFINITY),
            "twice",
        ),
        (vec![(0, 0)], (1.0, 0.0), "invalid bounds"),
    ];
    for (pattern, bounds, needle) in cases {
        let model = Broken { pattern, bounds };
        let err = Simulator::new(
            &model,
            0.0,
            &[1.0, 1.0],
            &[],
            &InitSpec::fixed(1),
            None,
            Default::default(),
        )
        .err()
        .expect("rejected");
        assert!(
            matches!(err, SimError::InvalidModel { .. }) && err.to_string().contains(needle),
            "{err}"
        );
    }
}

/// `x' = -1`, `0 = z² - x` (plus `pad` decoupled states, the first coupled to the last so the
/// pattern is not banded when `wide`): at t = 1 the algebraic Jacobian `2z` vanishes — the
/// Newton matrix turns singular (the DAE loses index 1). Must be an error, never a panic.
struct LosesIndex {
    pad: usize,
    wide: bool,
}

impl SemiExplicitDae for LosesIndex {
    fn n_differential(&self) -> usize {
        1 + self.pad
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        let z = 1 + self.pad;
        r[0] = -1.0;
        for i in 1..z {
            r[i] = -y[i];
        }
        if self.wide {
            r[1] += 1e-3 * y[z];
        }
        r[z] = y[z] * y[z] - y[0];
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        let z = 1 + self.pad;
        let mut p: Vec<_> = (1..z).map(|i| (i, i)).collect();
        if self.wide {
            p.push((1, z));
        }
        p.push((z, 0));
        p.push((z, z));
        p
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        let z = 1 + self.pad;
        let mut k = 0;
        for _ in 1..z {
            v[k] = -1.0;
            k += 1;
        }
        if self.wide {
            v[k] = 1e-3;
            k += 1;
        }
        v[k] = -1.0;
        v[k + 1] = 2.0 * y[z];
    }
}

#[test]
fn singular_newton_matrix_is_an_error_on_every_linear_solver() {
    use gmpc_runtime::LinearSolverKind;
    for (kind, pad, wide) in [
        (LinearSolverKind::Dense, 0, false),
        (LinearSolverKind::Sparse, 0, false),
        (LinearSolverKind::Sparse, 40, true),
    ] {
        let model = LosesIndex { pad, wide };
        let mut y0 = vec![1.0; 2 + pad];
        y0[1 + pad] = 0.9;
        let mut sim = Simulator::new(
            &model,
            0.0,
            &y0,
            &[],
            &InitSpec::fixed(1 + pad),
            None,
            SimulationOptions {
                linear_solver: kind,
                ..Default::default()
            },
        )
        .unwrap();
        assert!((sim.state()[1 + pad] - 1.0).abs() < 1e-10);
        let err = sim.advance_to(2.0).unwrap_err();
        let time = match &err {
            SimError::StepFailed { time, .. } | SimError::NonFiniteResidual { time, .. } => *time,
            other => panic!("{kind:?}: unexpected {other}"),
        };
        assert!(
            time > 0.9 && time <= 1.0 + 1e-6,
            "{kind:?} pad {pad}: {time}: {err}"
        );
    }
}
