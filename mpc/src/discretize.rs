//! Continuous linearisation (A, B, C, D, f) → discrete prediction model (Ad, Bd, Cd, e), as
//! `mpc.md` §1 defines it: one-step Euler (`Ad = I + Ts·A`, `Bd = Ts·B`, `e = Ts·f`) or exact
//! zero-order hold.
//!
//! ZOH exponentiates the augmented matrix `M = [[A, B, f], [0, 0, 0]]·Ts` once: the top block
//! row of `e^M` is `[e^{A Ts}, ∫₀^Ts e^{As} ds·B, ∫₀^Ts e^{As} ds·f]`, i.e. Ad, Bd and the affine
//! term in one factorisation. The exponential is scaling and squaring with a diagonal [6/6] Padé
//! approximant after scaling to ‖M/2^s‖₁ ≤ ½, where the Padé truncation error is below 3.4e-16
//! (Golub & Van Loan, *Matrix Computations*, §11.3).

#![allow(non_snake_case)]

mod zoh;

use crate::MpcError;
use faer::{Mat, MatRef};
use zoh::ExpmWorkspace;
pub use zoh::ZohWorkspace;

/// How the continuous model is turned into the discrete prediction model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Discretization {
    /// One-step explicit Euler (the gPROMS-MPC convention).
    Euler,
    /// Exact zero-order hold (input and affine term held constant over the sample).
    ZeroOrderHold,
}

/// The discrete prediction model `δX_{t+1} = Ad δX_t + Bd δU_t + e`, `δY_t = Cd δX_t`.
#[derive(Clone, Debug)]
pub struct DiscreteModel {
    /// nx×nx.
    pub Ad: Mat<f64>,
    /// nx×nu.
    pub Bd: Mat<f64>,
    /// ny×nx (equal to C).
    pub Cd: Mat<f64>,
    /// Affine term (nx).
    pub e: Vec<f64>,
}

/// Discretises `x' = A x + B u + f`, `y = C x + D u` with sample time `ts`.
///
/// `D` must be zero (or absent): the formulation of `mpc.md` §1 has no direct feed-through, and
/// a non-zero `D` is reported as an error naming `D` rather than silently dropped.
pub fn discretize(
    A: MatRef<'_, f64>,
    B: MatRef<'_, f64>,
    C: MatRef<'_, f64>,
    D: Option<MatRef<'_, f64>>,
    f: &[f64],
    ts: f64,
    method: Discretization,
) -> Result<DiscreteModel, MpcError> {
    let (nx, nu, ny) = (A.nrows(), B.ncols(), C.nrows());
    check_dims("A", A, nx, nx)?;
    check_dims("B", B, nx, nu)?;
    check_dims("C", C, ny, nx)?;
    if f.len() != nx {
        return Err(MpcError::Dimension {
            field: "f",
            expected: nx.to_string(),
            found: f.len().to_string(),
        });
    }
    if let Some(index) = f.iter().position(|v| !v.is_finite()) {
        return Err(MpcError::NonFinite { field: "f", index });
    }
    if !(ts.is_finite() && ts > 0.0) {
        return Err(MpcError::Invalid {
            field: "ts",
            reason: format!("must be a positive finite sample time, got {ts}"),
        });
    }
    if let Some(D) = D {
        check_dims("D", D, ny, nu)?;
        if (0..ny).any(|i| (0..nu).any(|j| D[(i, j)] != 0.0)) {
            return Err(MpcError::Invalid {
                field: "D",
                reason: "must be zero: the MPC formulation has no direct feed-through".into(),
            });
        }
    }
    let Cd = C.to_owned();
    match method {
        Discretization::Euler => Ok(DiscreteModel {
            Ad: Mat::from_fn(nx, nx, |i, j| f64::from(u8::from(i == j)) + ts * A[(i, j)]),
            Bd: Mat::from_fn(nx, nu, |i, j| ts * B[(i, j)]),
            Cd,
            e: f.iter().map(|v| ts * v).collect(),
        }),
        Discretization::ZeroOrderHold => {
            let mut ws = ZohWorkspace::new(nx, nu);
            if !ws.discretise(A, B, f, ts) {
                return Err(MpcError::Invalid {
                    field: "ts",
                    reason: format!("the zero-order hold e^(A·{ts}) overflows"),
                });
            }
            let mut model = DiscreteModel {
                Ad: Mat::zeros(nx, nx),
                Bd: Mat::zeros(nx, nu),
                Cd,
                e: vec![0.0; nx],
            };
            ws.write(&mut model.Ad, &mut model.Bd, &mut model.e);
            Ok(model)
        }
    }
}

fn check_dims(field: &'static str, m: MatRef<'_, f64>, r: usize, c: usize) -> Result<(), MpcError> {
    if m.nrows() != r || m.ncols() != c {
        return Err(MpcError::Dimension {
            field,
            expected: format!("{r}×{c}"),
            found: format!("{}×{}", m.nrows(), m.ncols()),
        });
    }
    for i in 0..r {
        for j in 0..c {
            if !m[(i, j)].is_finite() {
                return Err(MpcError::NonFinite {
                    field,
                    index: i * c + j,
                });
            }
        }
    }
    Ok(())
}

/// The matrix exponential of a square matrix with finite entries (scaling and squaring, [6/6]
/// Padé; see the module doc). Allocates its workspace; [`ZohWorkspace`] reuses one.
pub fn expm(M: MatRef<'_, f64>) -> Mat<f64> {
    let n = M.nrows();
    let mut ws = ExpmWorkspace::new(n);
    for j in 0..n {
        for i in 0..n {
            ws.x[j * n + i] = M[(i, j)];
        }
    }
    ws.exponentiate();
    Mat::from_fn(n, n, |i, j| ws.num[j * n + i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator_is_a_rotation() {
        let t = 2.7;
        let M = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 1) => -t,
            (1, 0) => t,
            _ => 0.0,
        });
        let E = expm(M.as_ref());
        assert!((E[(0, 0)] - t.cos()).abs() < 1e-14);
        assert!((E[(0, 1)] + t.sin()).abs() < 1e-14);
        assert!((E[(1, 0)] - t.sin()).abs() < 1e-14);
        assert!((E[(1, 1)] - t.cos()).abs() < 1e-14);
    }

    #[test]
    fn expm_of_large_diagonal_matches_exp() {
        let M = Mat::from_fn(
            3,
            3,
            |i, j| if i == j { [-30.0, 0.3, 12.0][i] } else { 0.0 },
        );
        let E = expm(M.as_ref());
        for (i, v) in [-30.0f64, 0.3, 12.0].iter().enumerate() {
            assert!((E[(i, i)] - v.exp()).abs() <= 1e-13 * v.exp());
        }
    }

    #[test]
    fn zoh_of_scalar_integrator_with_affine_term() {
        // x' = a x + b u + f: Ad = e^{a ts}, Bd = (e^{a ts} − 1)/a · b, e = (e^{a ts} − 1)/a · f.
        let (a, b, f, ts) = (-0.7, 2.0, 0.3, 0.4);
        let m = |v: f64| Mat::from_fn(1, 1, |_, _| v);
        let d = discretize(
            m(a).as_ref(),
            m(b).as_ref(),
            m(1.0).as_ref(),
            None,
            &[f],
            ts,
            Discretization::ZeroOrderHold,
        )
        .unwrap();
        let phi = (a * ts).exp();
        assert!((d.Ad[(0, 0)] - phi).abs() < 1e-15);
        assert!((d.Bd[(0, 0)] - (phi - 1.0) / a * b).abs() < 1e-15);
        assert!((d.e[0] - (phi - 1.0) / a * f).abs() < 1e-15);
    }

    #[test]
    fn nonzero_feedthrough_is_an_error_naming_d() {
        let m = |v: f64| Mat::from_fn(1, 1, |_, _| v);
        let err = discretize(
            m(1.0).as_ref(),
            m(1.0).as_ref(),
            m(1.0).as_ref(),
            Some(m(0.5).as_ref()),
            &[0.0],
            0.1,
            Discretization::Euler,
        )
        .unwrap_err();
        assert!(err.to_string().contains("`D`"), "{err}");
    }

    /// The workspace against the allocating `discretize` (its own workspace: equal bits) on the
    /// AFTI-16 model (mpc.md §5.1) plus a drift, and the published Ad and Bd entries.
    #[test]
    fn workspace_matches_discretize_and_the_published_afti16_entries() {
        let a = [
            [-0.0151, -60.5651, 0.0, -32.174],
            [-0.0001, -1.3411, 0.9929, 0.0],
            [0.00018, 43.2541, -0.86939, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let b = [
            [-2.516, -13.136],
            [-0.1689, -0.2514],
            [-17.251, -1.5766],
            [0.0, 0.0],
        ];
        let A = Mat::from_fn(4, 4, |i, j| a[i][j]);
        let B = Mat::from_fn(4, 2, |i, j| b[i][j]);
        let C = Mat::from_fn(1, 4, |_, j| f64::from(u8::from(j == 1)));
        let f = [0.3, -0.1, 2.0, 0.05];
        let reference = discretize(
            A.as_ref(),
            B.as_ref(),
            C.as_ref(),
            None,
            &f,
            0.05,
            Discretization::ZeroOrderHold,
        )
        .unwrap();
        let mut ws = ZohWorkspace::new(4, 2);
        let (mut Ad, mut Bd, mut e) = (Mat::zeros(4, 4), Mat::zeros(4, 2), vec![0.0; 4]);
        assert!(ws.discretise(A.as_ref(), B.as_ref(), &f, 0.05));
        ws.write(&mut Ad, &mut Bd, &mut e);
        for i in 0..4 {
            for j in 0..4 {
                assert!(
                    (Ad[(i, j)] - reference.Ad[(i, j)]).abs() < 1e-13,
                    "Ad {i},{j}"
                );
            }
            for j in 0..2 {
                assert!(
                    (Bd[(i, j)] - reference.Bd[(i, j)]).abs() < 1e-13,
                    "Bd {i},{j}"
                );
            }
            assert!((e[i] - reference.e[i]).abs() < 1e-13, "e {i}");
        }
        assert!((Ad[(0, 1)] + 3.008305).abs() < 1e-6);
        assert!((Bd[(2, 0)] + 0.867885).abs() < 1e-6);
    }

    /// A scalar system has the closed form Ad = e^{a Ts}, Bd = (e^{a Ts} − 1) b / a.
    #[test]
    fn scalar_closed_form_with_a_large_norm() {
        let (a, b, f, ts) = (-40.0, 3.0, 5.0, 0.5);
        let mut ws = ZohWorkspace::new(1, 1);
        let (mut Ad, mut Bd, mut e) = (Mat::zeros(1, 1), Mat::zeros(1, 1), vec![0.0]);
        let A = Mat::from_fn(1, 1, |_, _| a);
        let B = Mat::from_fn(1, 1, |_, _| b);
        assert!(ws.discretise(A.as_ref(), B.as_ref(), &[f], ts));
        ws.write(&mut Ad, &mut Bd, &mut e);
        let ead = (a * ts).exp();
        assert!((Ad[(0, 0)] - ead).abs() < 1e-14);
        assert!((Bd[(0, 0)] - (ead - 1.0) * b / a).abs() < 1e-14);
        assert!((e[0] - (ead - 1.0) * f / a).abs() < 1e-14);
    }
}
