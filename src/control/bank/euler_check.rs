//! The design-time check of a controller's Euler discretisation: does `I + A·Ts` predict the
//! linearised plant's modes as the exact transition `exp(A·Ts)` (the zero-order hold) does?
//!
//! Why: Euler is the default and the cheapest (no matrix exponential per sample, which matters
//! for SL-MPC), and it is accurate while every mode is resolved by the sample time. When it is
//! not, the MPC plans with a wrong model without any error: an unstable CSTR pole of +2.83 /min
//! at SAMPLE 0.5 grows 4.12× per sample but Euler predicts 2.42×, and the loop cycles. The
//! eigenvalues of `I + A·Ts` are `1 + λ·Ts`, those of `exp(A·Ts)` are `exp(λ·Ts)`, so the check
//! compares, for each eigenvalue λ of A, the two predictions of that mode over the prediction
//! horizon: `μ = exp(λ·Ts)`, `μₑ = 1 + λ·Ts` and, at sample k of the horizon, the error
//! `|μᵏ − μₑᵏ| / max(1, |μ|ᵏ)` — relative to the mode's initial size, or to its exact size once
//! it has grown beyond it. A mode is mis-predicted when that error exceeds [`THRESHOLD`] (one
//! half) somewhere in the horizon.
//!
//! Why one half: a control engineer accepts a model error that feedback corrects sample by
//! sample; a predicted mode off by half its size (a growth under-predicted by a factor 2, or a
//! decaying mode predicted to ring or grow) changes the plan the MPC makes. The measure ignores
//! what does not matter: a well-resolved mode (|λ|·Ts ≪ 1) is predicted to within a few
//! percent; a fast stable mode with λ·Ts > −1.2 dies out within a few samples either way (its
//! error stays below one half); it flags a fast stable mode where Euler's `1 + λ·Ts` is below
//! −0.2 (predicted sign-alternating ringing, unbounded below −1) and an unstable or lightly
//! damped mode whose growth Euler gets wrong by a factor that compounds over the horizon.
//!
//! It runs once per controller, at its first sample (the first design; SL-MPC re-linearises at
//! every sample but is checked there only), so it costs the loop nothing.

use faer::MatRef;
use nalgebra::Complex;

/// The largest error of a mode's Euler prediction over the horizon, relative to its size,
/// that passes (see the module docs).
pub const THRESHOLD: f64 = 0.5;

/// Bisection steps of the largest sample time that passes (a relative precision of 2⁻³⁰).
const BISECTIONS: usize = 30;

/// A mode of A that the Euler discretisation mis-predicts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mispredicted {
    /// The eigenvalue of A.
    pub lambda: Complex<f64>,
    /// Growth per sample of the exact transition, `|exp(λ·Ts)|`.
    pub exact: f64,
    /// Growth per sample of Euler's transition, `|1 + λ·Ts|`.
    pub euler: f64,
    /// The first sample of the horizon (1-based) at which the error exceeds [`THRESHOLD`].
    pub at_sample: usize,
    /// The error there (see the module docs).
    pub error: f64,
}

/// The eigenvalues of the square matrix `a` (real Schur form); `None` when `a` has a
/// non-finite entry or the Schur iteration does not converge.
pub fn eigenvalues(a: MatRef<'_, f64>) -> Option<Vec<Complex<f64>>> {
    let n = a.nrows();
    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| a[(i, j)]);
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let schur = nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 1000 * n.max(1))?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// The first sample `k ≤ horizon` at which Euler's prediction of the mode `lambda` at sample
/// time `ts` is off by more than [`THRESHOLD`] of its size, with that error.
pub fn first_misprediction(lambda: Complex<f64>, ts: f64, horizon: usize) -> Option<(usize, f64)> {
    let z = lambda * ts;
    let exact = z.exp();
    let euler = Complex::new(1.0, 0.0) + z;
    let (mut pe, mut pu) = (Complex::new(1.0, 0.0), Complex::new(1.0, 0.0));
    for k in 1..=horizon {
        pe *= exact;
        pu *= euler;
        let error = (pe - pu).norm() / pe.norm().max(1.0);
        // A NaN (both powers overflowed) is a misprediction too: the error grew without bound.
        if error > THRESHOLD || error.is_nan() {
            return Some((k, error));
        }
    }
    None
}

/// The mode of `eigenvalues` mis-predicted earliest in the horizon (the larger error among
/// those of the same sample), and how many modes are mis-predicted.
pub fn worst_mode(
    eigenvalues: &[Complex<f64>],
    ts: f64,
    horizon: usize,
) -> Option<(Mispredicted, usize)> {
    let flagged: Vec<Mispredicted> = eigenvalues
        .iter()
        .filter_map(|&lambda| {
            let (at_sample, error) = first_misprediction(lambda, ts, horizon)?;
            let z = lambda * ts;
            Some(Mispredicted {
                lambda,
                exact: z.exp().norm(),
                euler: (Complex::new(1.0, 0.0) + z).norm(),
                at_sample,
                error,
            })
        })
        .collect();
    let worst = flagged.iter().copied().min_by(|p, q| {
        p.at_sample
            .cmp(&q.at_sample)
            .then(q.error.total_cmp(&p.error))
    })?;
    Some((worst, flagged.len()))
}

/// The largest sample time up to `ts` at which no mode of `eigenvalues` is mis-predicted over
/// `horizon` samples (bisection; the check is not monotonic in general, so this is one such
/// sample time, not a bound on all of them).
pub fn largest_passing_sample(eigenvalues: &[Complex<f64>], ts: f64, horizon: usize) -> f64 {
    let passes = |s: f64| {
        eigenvalues
            .iter()
            .all(|&l| first_misprediction(l, s, horizon).is_none())
    };
    let (mut lo, mut hi) = (0.0, ts);
    if passes(hi) {
        return hi;
    }
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The warning for CONTROLLER `name` linearised at time `t` with the continuous-time state
/// matrix `a`, sample time `ts` and a prediction of `horizon` samples; `None` when Euler
/// predicts every mode well (or `a` has no finite eigen decomposition: the solve reports that).
pub fn warning(name: &str, t: f64, a: MatRef<'_, f64>, ts: f64, horizon: usize) -> Option<String> {
    let eigenvalues = eigenvalues(a)?;
    let (m, count) = worst_mode(&eigenvalues, ts, horizon)?;
    let others = match count {
        1 => String::new(),
        2 => " (and 1 more mode)".to_owned(),
        n => format!(" (and {} more modes)", n - 1),
    };
    let lambda = if m.lambda.im == 0.0 {
        format!("{:.4}", m.lambda.re)
    } else {
        format!(
            "{:.4} {} {:.4}i",
            m.lambda.re,
            if m.lambda.im < 0.0 { '-' } else { '+' },
            m.lambda.im.abs()
        )
    };
    let shorter = largest_passing_sample(&eigenvalues, ts, horizon);
    let samples = if m.at_sample == 1 {
        "1 sample".to_owned()
    } else {
        format!("{} samples", m.at_sample)
    };
    Some(format!(
        "CONTROLLER {name}: the Euler discretisation (I + A·Ts, SAMPLE {ts}) mis-predicts the \
         linearised plant at t = {t}{others}: the mode of eigenvalue {lambda} grows {:.3}× per \
         sample by Euler but {:.3}× exactly (exp(λ·Ts)), off by {:.0}% of its size after {samples} \
         of the {horizon}-sample prediction; use OPTIONS Discretisation := \"zoh\" ; (exact for \
         the linear model) or a SAMPLE of at most {}",
        m.euler,
        m.exact,
        100.0 * m.error.min(9.99),
        three_digits(shorter),
    ))
}

/// `x` with three significant digits, without an exponent (`0.0699`, `0.500`, `12.3`).
fn three_digits(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let decimals = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real 2×2 matrix with the eigenvalues `a ± b·i`, in a non-normal basis (so that the
    /// eigenvalues are not read off the diagonal).
    fn with_eigenvalues(a: f64, b: f64) -> faer::Mat<f64> {
        // S · [[a, b], [−b, a]] · S⁻¹ with S = [[1, 2], [0, 1]], S⁻¹ = [[1, −2], [0, 1]].
        let r = [[a, b], [-b, a]];
        let s = [[1.0, 2.0], [0.0, 1.0]];
        let si = [[1.0, -2.0], [0.0, 1.0]];
        let mul = |x: [[f64; 2]; 2], y: [[f64; 2]; 2]| {
            let mut p = [[0.0; 2]; 2];
            for i in 0..2 {
                for j in 0..2 {
                    p[i][j] = x[i][0] * y[0][j] + x[i][1] * y[1][j];
                }
            }
            p
        };
        let m = mul(mul(s, r), si);
        faer::Mat::from_fn(2, 2, |i, j| m[i][j])
    }

    #[test]
    fn eigenvalues_of_a_non_normal_oscillator_are_found() {
        let e = eigenvalues(with_eigenvalues(-0.3, 2.0).as_ref()).unwrap();
        assert_eq!(e.len(), 2);
        for l in e {
            assert!((l.re + 0.3).abs() < 1e-12, "{l}");
            assert!((l.im.abs() - 2.0).abs() < 1e-12, "{l}");
        }
        let bad = faer::Mat::from_fn(2, 2, |i, j| if i == j { f64::NAN } else { 0.0 });
        assert!(eigenvalues(bad.as_ref()).is_none());
    }

    #[test]
    fn the_error_is_the_analytic_one() {
        // A real unstable mode: exactly e^{kz} against (1 + z)^k, relative to e^{kz}.
        let (l, ts) = (Complex::new(2.0, 0.0), 0.3);
        let z: f64 = 0.6;
        let mut expected = None;
        for k in 1..=20 {
            let e = 1.0 - (1.0 + z).powi(k) / (z * f64::from(k)).exp();
            if e > THRESHOLD {
                expected = Some((k as usize, e));
                break;
            }
        }
        let (k, e) = first_misprediction(l, ts, 20).unwrap();
        let (ek, ee) = expected.unwrap();
        assert_eq!(k, ek);
        assert!((e - ee).abs() < 1e-12, "{e} vs {ee}");
        // The same mode over a horizon that ends before the error reaches one half.
        assert_eq!(first_misprediction(l, ts, ek - 1), None);
    }

    #[test]
    fn resolved_and_fast_dying_modes_pass_ringing_ones_do_not() {
        let h = 50;
        // Well resolved: |λ|·Ts = 0.01.
        assert_eq!(first_misprediction(Complex::new(-1.0, 0.0), 0.01, h), None);
        assert_eq!(first_misprediction(Complex::new(1.0, 0.0), 0.01, h), None);
        // A stable mode with λ·Ts = −1: Euler says it is gone after one sample, exactly it is
        // at e^{-1} = 0.37 — off by 37 %, and both die out.
        assert_eq!(first_misprediction(Complex::new(-1.0, 0.0), 1.0, h), None);
        // λ·Ts = −1.5: Euler rings (1 + z = −0.5), off by 0.5 + e^{-1.5} = 0.72 at once.
        let (k, e) = first_misprediction(Complex::new(-1.0, 0.0), 1.5, h).unwrap();
        assert_eq!(k, 1);
        assert!((e - (0.5 + (-1.5f64).exp())).abs() < 1e-12);
        // λ·Ts = −3: Euler's prediction grows (|1 + z| = 2) where the mode decays.
        assert_eq!(
            first_misprediction(Complex::new(-3.0, 0.0), 1.0, h)
                .unwrap()
                .0,
            1
        );
    }

    #[test]
    fn a_lightly_damped_oscillator_is_flagged_only_when_euler_inflates_it_over_the_horizon() {
        // λ = −0.05 ± 2i. At Ts = 0.01 Euler's growth is |1 + z| = 1.0015 against the exact
        // e^{−0.0005}; at Ts = 0.2, 1.0300 against 0.9900 per sample, and the phase drifts.
        let a = with_eigenvalues(-0.05, 2.0);
        let e = eigenvalues(a.as_ref()).unwrap();
        assert!(worst_mode(&e, 0.01, 50).is_none());
        let (m, count) = worst_mode(&e, 0.2, 50).unwrap();
        assert_eq!(count, 2, "both conjugates");
        assert!((m.exact - (-0.01f64).exp()).abs() < 1e-12);
        assert!((m.euler - (0.99f64.powi(2) + 0.16).sqrt()).abs() < 1e-12);
        assert!(m.at_sample > 1 && m.at_sample <= 50);
        // A sample time that passes is found, and it passes.
        let s = largest_passing_sample(&e, 0.2, 50);
        assert!(s > 0.0 && s < 0.2);
        assert!(worst_mode(&e, s, 50).is_none());
        assert!(worst_mode(&e, s * 1.01, 50).is_some());
    }

    #[test]
    fn the_old_cstr_design_is_flagged_with_both_growths() {
        // The CSTR at 350 K (`examples/cstr.gpm`): eigenvalues +2.83 and −0.45 /min; SAMPLE
        // 0.5 min with PREDICTION 40 (the design before the zoh fix).
        let a = faer::Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => 2.83,
            (1, 1) => -0.45,
            (0, 1) => 1.7,
            _ => 0.0,
        });
        let text = warning("TempCtl", 0.0, a.as_ref(), 0.5, 40).unwrap();
        let exact = format!("{:.3}", (2.83f64 * 0.5).exp());
        assert_eq!(exact, "4.116");
        assert!(text.contains("eigenvalue 2.8300"), "{text}");
        assert!(
            text.contains(&format!(
                "grows 2.415× per sample by Euler but {exact}× exactly"
            )),
            "{text}"
        );
        // 1 − 2.415/4.116 = 0.41 after one sample, 1 − (2.415/4.116)² = 0.66 after two.
        assert!(
            text.contains("off by 66% of its size after 2 samples"),
            "{text}"
        );
        assert!(text.contains("Discretisation := \"zoh\""), "{text}");
        // The sample time suggested: the unstable mode's error is largest at the horizon's
        // end, 1 − ((1 + z)/e^z)^40 = 1/2, i.e. 40·(z − ln(1 + z)) = ln 2 (Newton, here).
        let mut z: f64 = 0.2;
        for _ in 0..50 {
            let f = 40.0 * (z - (1.0 + z).ln()) - 2f64.ln();
            let df = 40.0 * (1.0 - 1.0 / (1.0 + z));
            z -= f / df;
        }
        let ts = z / 2.83;
        let eig = eigenvalues(a.as_ref()).unwrap();
        let found = largest_passing_sample(&eig, 0.5, 40);
        assert!((found - ts).abs() < 1e-6 * ts, "{found} vs {ts}");
        assert!(
            text.contains(&format!("a SAMPLE of at most {}", three_digits(ts))),
            "{text}"
        );
        // At SAMPLE 0.05 (20 samples, `examples/cstr_mpc.gpm`) Euler is good enough.
        assert!(warning("TempCtl", 0.0, a.as_ref(), 0.05, 20).is_none());
    }
}
