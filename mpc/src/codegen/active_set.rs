//! Embedded C for the condensed dual active-set controller (`gmpc codegen --solver active-set`).
//!
//! Why: CDAL needs thousands of sweeps on stiff or unstable plants (BENCHMARKS.md), while the
//! condensed warm-started dual active set of [`crate::condensed`] solves the same QPs in a few
//! working-set changes. This module computes everything of that QP that does not change between
//! samples of a fixed linear MPC problem, in Rust, by the Rust code itself:
//!
//! - the condensed Hessian Hc, its Cholesky factor L and J₀ = L⁻ᵀ (the Goldfarb–Idnani factor of
//!   the empty working set), the constraint matrix A with its row lengths and norms, and the
//!   bounds on the moves — all from [`CondensedQp`] (and [`SoftCondensedQp`] for soft output
//!   bounds), so that the C solves exactly the Rust QP;
//! - the affine maps from the deviation state, previous input and reference (δx₀, δu₋₁, δr) to
//!   the linear term `hc = GX δx₀ + GU δu₋₁ + GR δr + G0` and to the free output response
//!   `free = PHI δx₀ + PSI δu₋₁ + FE` (the output-row bounds are `y_min − free`, `y_max − free`;
//!   the cumulative-input rows `u_min − δu₋₁`, `u_max − δu₋₁`).
//!
//! Everything is printed with Rust's shortest round-trip `{:e}` (bit-identical data). The C side
//! ([`super::active_set_c`]) is a Goldfarb–Idnani dual active-set method in the J/R form of
//! `condensed/active_set.rs` (same working-set rules, dependence test, iterative refinement and
//! accuracy check), warm-started from the previous sample's working set, with a fixed iteration
//! budget and a static workspace. Its moves agree with the Rust solver's to rounding (the QP is
//! strictly convex, so both find the same minimiser; the maps above are composed products, so
//! hc differs from the Rust hc in the last bits), not bit for bit, and iteration counts may differ
//! where the two break ties differently.
//!
//! What the C cannot express: the Rust solver switches to a pre-stabilised basis when the bound
//! `trace(Hc)·trace(WΔu⁻¹)` on cond(Hc) exceeds [`crate::condensed::Settings::stabilise_above`]
//! (long horizons of unstable plants); the generated code solves the open-loop condensed QP only,
//! so such problems are refused with a reason (shorten the horizon or use CDAL).

use super::active_set_c;
use super::{CodegenError, ControllerSpec, GeneratedCode, validate_metadata};
use crate::MpcProblem;
use crate::condensed::{CondensedQp, Settings, SoftCondensedQp};

/// The fixed data of the generated active-set controller (all matrices row-major unless noted).
#[derive(Clone, Debug)]
pub(super) struct FixedQp {
    /// Variables: the T·nu moves, then T·ns slacks (ns soft outputs).
    pub n: usize,
    /// Number of moves T·nu.
    pub nz: usize,
    /// General rows (cumulative-input rows, output rows; soft output rows split in two).
    pub m: usize,
    /// Hessian (n×n, column-major = row-major: symmetric).
    pub h: Vec<f64>,
    /// Cholesky factor L of H (column-major, lower; the strict upper part is zero).
    pub l: Vec<f64>,
    /// J₀ = L⁻ᵀ (column-major, upper).
    pub j0: Vec<f64>,
    /// A (m×n).
    pub a: Vec<f64>,
    /// Leading possibly non-zero length of each row.
    pub row_len: Vec<usize>,
    /// Euclidean norm of each row (1 for a zero row).
    pub row_norm: Vec<f64>,
    /// Bounds on the variables.
    pub lb: Vec<f64>,
    /// See `lb`.
    pub ub: Vec<f64>,
    /// Per general row: the row of the hard condensed QP whose bounds it takes.
    pub row_src: Vec<usize>,
    /// Per general row: 0 both bounds, 1 only the upper one (soft row `Γz − s ≤ …`), 2 only the
    /// lower one (`Γz + s ≥ …`).
    pub row_kind: Vec<usize>,
    /// hc maps: GX (nz×nx), GU (nz×nu), GR (nz×ny), G0 (nz).
    pub gx: Vec<f64>,
    /// See `gx`.
    pub gu: Vec<f64>,
    /// See `gx`.
    pub gr: Vec<f64>,
    /// See `gx`.
    pub g0: Vec<f64>,
    /// The linear term of the slacks (the ℓ1 weights, T·ns; empty without soft bounds).
    pub g_slack: Vec<f64>,
    /// Free response maps: PHI (T·ny×nx), PSI (T·ny×nu), FE (T·ny).
    pub phi: Vec<f64>,
    /// See `phi`.
    pub psi: Vec<f64>,
    /// See `phi`.
    pub fe: Vec<f64>,
    /// The conditioning bound trace(Hc)·trace(WΔu⁻¹) of the hard QP.
    pub condition_bound: f64,
}

/// Generates `<name>_mpc.h`, `<name>_mpc.c` and the test `main.c` of the condensed dual
/// active-set controller for `spec` (its CDAL `settings` are ignored); `settings` are those of
/// [`crate::condensed::CondensedSolver`] (iteration budget, tolerances, refactorisation period,
/// warm start, the conditioning limit).
///
/// # Errors
/// A bad name, an invalid problem, metadata of the wrong length, settings out of range, a
/// condensed Hessian that is not numerically positive definite, or one whose conditioning bound
/// exceeds `settings.stabilise_above` (the Rust solver would use its pre-stabilised basis, which
/// the C does not implement).
pub fn generate_active_set(
    spec: &ControllerSpec,
    settings: &Settings,
) -> Result<GeneratedCode, CodegenError> {
    validate_metadata(spec)?;
    validate_settings(settings)?;
    let fixed = fixed_qp(&spec.problem)?;
    if fixed.condition_bound > settings.stabilise_above {
        return Err(CodegenError::Invalid(format!(
            "the condensed Hessian is ill-conditioned (bound trace(Hc)·trace(WΔu⁻¹) = {:.3e} > \
             {:.1e}, horizon {}): the Rust solver would solve in its pre-stabilised basis, which \
             the generated active-set C does not implement; shorten the horizon, raise the move \
             weight, or generate the CDAL controller",
            fixed.condition_bound, settings.stabilise_above, spec.problem.horizon
        )));
    }
    Ok(GeneratedCode {
        header_name: format!("{}_mpc.h", spec.name),
        header: active_set_c::header(spec, settings, &fixed),
        source_name: format!("{}_mpc.c", spec.name),
        source: active_set_c::source(spec, settings, &fixed),
        test_main: super::test_main(&spec.name),
    })
}

fn validate_settings(s: &Settings) -> Result<(), CodegenError> {
    let a = &s.active_set;
    if a.max_iterations == 0 || a.max_iterations > i32::MAX as usize {
        return Err(CodegenError::Invalid(format!(
            "max_iterations = {} must be in 1..=2^31-1",
            a.max_iterations
        )));
    }
    if a.refactor_period > i32::MAX as usize || a.max_refinements > 1000 {
        return Err(CodegenError::Invalid(
            "refactor_period must be ≤ 2^31-1 and max_refinements ≤ 1000".into(),
        ));
    }
    for (what, x) in [
        ("primal_tolerance", a.primal_tolerance),
        ("dependence_tolerance", a.dependence_tolerance),
        ("accuracy_tolerance", a.accuracy_tolerance),
    ] {
        if !(x.is_finite() && x > 0.0) {
            return Err(CodegenError::Invalid(format!(
                "setting `{what}` = {x} must be finite and positive"
            )));
        }
    }
    if s.stabilise_above.is_nan() {
        return Err(CodegenError::Invalid(
            "setting `stabilise_above` is NaN".into(),
        ));
    }
    Ok(())
}

/// The fixed QP data of `p` (see [`FixedQp`]).
pub(super) fn fixed_qp(p: &MpcProblem) -> Result<FixedQp, CodegenError> {
    let mut qp = CondensedQp::new(p);
    qp.update(p);
    let condition_bound = conditioning_bound(&qp, p);
    let (nu, ny, t) = (p.nu(), p.ny(), p.horizon);
    let nz = qp.n;
    let (phi, psi, fe) = free_response_maps(p);
    let (gx, gu, gr, g0) = linear_term_maps(&qp, p, &phi, &psi, &fe);
    let base = Base {
        m_hard: qp.m,
        out_start: t * nu,
        ny,
    };
    let (n, m, h, a, row_len, lb, ub, g_slack, rows) = match &p.soft {
        None => {
            let rows = base.rows(&[]);
            (
                nz,
                qp.m,
                qp.h.clone(),
                qp.a.clone(),
                qp.row_len.clone(),
                qp.lb.clone(),
                qp.ub.clone(),
                Vec::new(),
                rows,
            )
        }
        Some(w) => {
            let mut soft = SoftCondensedQp::new(&qp, p, w);
            soft.update(&qp.data(), p, w, true);
            let d = soft.data();
            let soft_outputs: Vec<usize> = w.soft_outputs().collect();
            (
                soft.n,
                soft.m,
                d.h.to_vec(),
                d.a.to_vec(),
                d.row_len.to_vec(),
                d.lb.to_vec(),
                d.ub.to_vec(),
                d.g[nz..].to_vec(),
                base.rows(&soft_outputs),
            )
        }
    };
    let l = cholesky_col_major(&h, n).ok_or_else(|| {
        CodegenError::Invalid(
            "the condensed Hessian is not numerically positive definite (check Wy, WΔu)".into(),
        )
    })?;
    let j0 = inverse_transpose(&l, n);
    let row_norm = (0..m)
        .map(|r| {
            let row = &a[r * n..r * n + row_len[r]];
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > 0.0 { norm } else { 1.0 }
        })
        .collect();
    Ok(FixedQp {
        n,
        nz,
        m,
        h,
        l,
        j0,
        a,
        row_len,
        row_norm,
        lb,
        ub,
        row_src: rows.iter().map(|r| r.0).collect(),
        row_kind: rows.iter().map(|r| r.1).collect(),
        gx,
        gu,
        gr,
        g0,
        g_slack,
        phi,
        psi,
        fe,
        condition_bound,
    })
}

/// GX, GU, GR, G0 of `hc = M (free − δr)` with `free = PHI δx₀ + PSI δu₋₁ + FE`.
fn linear_term_maps(
    qp: &CondensedQp,
    p: &MpcProblem,
    phi: &[f64],
    psi: &[f64],
    fe: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (nx, nu, ny, t) = (p.nx(), p.nu(), p.ny(), p.horizon);
    let nz = qp.n;
    let mw = weighted_output_map(qp, p);
    let nf = t * ny;
    let compose = |map: &[f64], cols: usize| -> Vec<f64> {
        let mut out = vec![0.0; nz * cols];
        for k in 0..nz {
            for c in 0..cols {
                out[k * cols + c] = (0..nf).map(|f| mw[k * nf + f] * map[f * cols + c]).sum();
            }
        }
        out
    };
    let gx = compose(phi, nx);
    let gu = compose(psi, nu);
    let g0 = compose(fe, 1);
    let mut gr = vec![0.0; nz * ny];
    for k in 0..nz {
        for l in 0..ny {
            gr[k * ny + l] = -(0..t).map(|s| mw[k * nf + s * ny + l]).sum::<f64>();
        }
    }
    (gx, gu, gr, g0)
}

/// The hard condensed QP's row layout, for the soft split.
struct Base {
    m_hard: usize,
    out_start: usize,
    ny: usize,
}

impl Base {
    /// Per general row of the (possibly softened) QP: (hard row, kind), in the order of
    /// [`SoftCondensedQp`]: a soft output row becomes `Γz − s ≤ ub` (kind 1) then `Γz + s ≥ lb`
    /// (kind 2).
    fn rows(&self, soft_outputs: &[usize]) -> Vec<(usize, usize)> {
        let mut rows = Vec::with_capacity(self.m_hard * 2);
        for r in 0..self.m_hard {
            let soft =
                r >= self.out_start && soft_outputs.contains(&((r - self.out_start) % self.ny));
            if soft {
                rows.push((r, 1));
                rows.push((r, 2));
            } else {
                rows.push((r, 0));
            }
        }
        rows
    }
}

/// PHI, PSI, FE of the free response: `free_s = Cd x_{s+1}`, `x_{s+1} = Ad x_s + Bd δu₋₁ + e`,
/// evaluated at unit vectors (exact evaluations of the linear recursion, no differences).
fn free_response_maps(p: &MpcProblem) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (nx, nu, ny, t) = (p.nx(), p.nu(), p.ny(), p.horizon);
    let nf = t * ny;
    let simulate = |x0: &[f64], u: &[f64], e: bool| -> Vec<f64> {
        let mut x = x0.to_vec();
        let mut out = vec![0.0; nf];
        for s in 0..t {
            let next: Vec<f64> = (0..nx)
                .map(|i| {
                    let mut v = if e { p.e[i] } else { 0.0 };
                    for k in 0..nx {
                        v += p.Ad[(i, k)] * x[k];
                    }
                    for c in 0..nu {
                        v += p.Bd[(i, c)] * u[c];
                    }
                    v
                })
                .collect();
            x = next;
            for r in 0..ny {
                out[s * ny + r] = (0..nx).map(|k| p.Cd[(r, k)] * x[k]).sum();
            }
        }
        out
    };
    let unit = |n: usize, i: usize| -> Vec<f64> { (0..n).map(|k| f64::from(k == i)).collect() };
    let mut phi = vec![0.0; nf * nx];
    for i in 0..nx {
        let col = simulate(&unit(nx, i), &vec![0.0; nu], false);
        for f in 0..nf {
            phi[f * nx + i] = col[f];
        }
    }
    let mut psi = vec![0.0; nf * nu];
    for c in 0..nu {
        let col = simulate(&vec![0.0; nx], &unit(nu, c), false);
        for f in 0..nf {
            psi[f * nu + c] = col[f];
        }
    }
    let fe = simulate(&vec![0.0; nx], &vec![0.0; nu], true);
    (phi, psi, fe)
}

/// M (nz × T·ny) with `hc = M (free − δr)`: `M[k][s·ny + l] = Σ_r Wy[l][r] Γ[s·ny + r][k]`, the
/// output rows Γ of the condensed A (as `condense.rs` builds hc = Γ' W̄' (free − R)).
fn weighted_output_map(qp: &CondensedQp, p: &MpcProblem) -> Vec<f64> {
    let (nu, ny, t) = (p.nu(), p.ny(), p.horizon);
    let (nz, nf) = (qp.n, t * ny);
    let base = t * nu;
    let mut mw = vec![0.0; nz * nf];
    for k in 0..nz {
        for s in 0..t {
            for l in 0..ny {
                mw[k * nf + s * ny + l] = (0..ny)
                    .map(|r| p.Wy[(l, r)] * qp.a[(base + s * ny + r) * nz + k])
                    .sum();
            }
        }
    }
    mw
}

/// `trace(Hc) · trace(WΔu⁻¹)`, as [`crate::condensed::CondensedSolver`] bounds cond(Hc)
/// (infinite when WΔu is not numerically positive definite).
fn conditioning_bound(qp: &CondensedQp, p: &MpcProblem) -> f64 {
    let n = qp.n;
    let trace_h: f64 = (0..n).map(|k| qp.h[k * n + k]).sum();
    let nu = p.nu();
    let w: Vec<f64> = (0..nu * nu).map(|k| p.Wdu[(k % nu, k / nu)]).collect();
    let Some(l) = cholesky_col_major(&w, nu) else {
        return f64::INFINITY;
    };
    // trace(W⁻¹) = ‖L⁻¹‖_F² = ‖L⁻ᵀ‖_F².
    let trace_inv: f64 = inverse_transpose(&l, nu).iter().map(|v| v * v).sum();
    trace_h * trace_inv
}

/// The Cholesky factor (column-major lower, strict upper zero) of the symmetric n×n `h`; `None`
/// if a pivot is not positive and finite.
fn cholesky_col_major(h: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for k in 0..n {
        let mut d = h[k * n + k];
        for p in 0..k {
            d -= l[p * n + k] * l[p * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let lkk = d.sqrt();
        l[k * n + k] = lkk;
        for i in k + 1..n {
            let mut s = h[k * n + i];
            for p in 0..k {
                s -= l[p * n + i] * l[p * n + k];
            }
            l[k * n + i] = s / lkk;
        }
    }
    Some(l)
}

/// L⁻ᵀ (column-major, upper) of the column-major lower factor L: column c solves `L' j = e_c`.
fn inverse_transpose(l: &[f64], n: usize) -> Vec<f64> {
    let mut j = vec![0.0; n * n];
    for c in 0..n {
        for r in (0..=c).rev() {
            let mut s = if r == c { 1.0 } else { 0.0 };
            for k in r + 1..=c {
                s -= l[r * n + k] * j[c * n + k];
            }
            j[c * n + r] = s / l[r * n + r];
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::condensed::CondensedQp;
    use crate::problem::SoftOutputs;
    use crate::test_problems::{afti16, random_system};

    fn max_rel(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| {
                if x == y {
                    0.0
                } else {
                    (x - y).abs() / (1.0 + x.abs().max(y.abs()))
                }
            })
            .fold(0.0, f64::max)
    }

    /// The composed maps give the Rust condensed hc and bounds of an arbitrary sample.
    #[test]
    fn maps_reproduce_the_condensed_vectors() {
        for soft in [false, true] {
            let mut p = random_system(4, 2, 3, 6, 0.9, 11);
            if soft {
                p.soft = Some(SoftOutputs {
                    l1: vec![5.0, 0.0, 2.0],
                    quadratic: vec![1.0, 0.0, 0.5],
                });
            }
            let f = fixed_qp(&p).unwrap();
            p.x0 = vec![0.3, -1.2, 2.0, 0.7];
            p.u_prev = vec![0.4, -0.25];
            p.dr = vec![1.5, -0.5, 0.25];
            let mut qp = CondensedQp::new(&p);
            qp.update(&p);
            let (nx, nu, ny) = (4, 2, 3);
            let g: Vec<f64> = (0..f.nz)
                .map(|k| {
                    f.g0[k]
                        + (0..nx).map(|i| f.gx[k * nx + i] * p.x0[i]).sum::<f64>()
                        + (0..nu).map(|c| f.gu[k * nu + c] * p.u_prev[c]).sum::<f64>()
                        + (0..ny).map(|l| f.gr[k * ny + l] * p.dr[l]).sum::<f64>()
                })
                .collect();
            assert!(max_rel(&g, &qp.g) < 1e-13, "hc: {}", max_rel(&g, &qp.g));
            let nf = 6 * ny;
            let free: Vec<f64> = (0..nf)
                .map(|k| {
                    f.fe[k]
                        + (0..nx).map(|i| f.phi[k * nx + i] * p.x0[i]).sum::<f64>()
                        + (0..nu)
                            .map(|c| f.psi[k * nu + c] * p.u_prev[c])
                            .sum::<f64>()
                })
                .collect();
            let (lo, hi): (Vec<f64>, Vec<f64>) = (0..f.m)
                .map(|i| {
                    let b = f.row_src[i];
                    let (lo, hi) = if b < 6 * nu {
                        let c = b % nu;
                        (p.u_min[c] - p.u_prev[c], p.u_max[c] - p.u_prev[c])
                    } else {
                        let r = (b - 6 * nu) % ny;
                        (p.y_min[r] - free[b - 6 * nu], p.y_max[r] - free[b - 6 * nu])
                    };
                    match f.row_kind[i] {
                        1 => (f64::NEG_INFINITY, hi),
                        2 => (lo, f64::INFINITY),
                        _ => (lo, hi),
                    }
                })
                .unzip();
            let (want_lo, want_hi, want_g) = match &p.soft {
                None => (qp.lba.clone(), qp.uba.clone(), qp.g.clone()),
                Some(w) => {
                    let mut s = SoftCondensedQp::new(&qp, &p, w);
                    s.update(&qp.data(), &p, w, true);
                    let d = s.data();
                    assert_eq!(d.a, &f.a[..]);
                    (d.lba.to_vec(), d.uba.to_vec(), d.g.to_vec())
                }
            };
            assert_eq!(lo.len(), want_lo.len());
            assert!(max_rel(&lo, &want_lo) < 1e-13);
            assert!(max_rel(&hi, &want_hi) < 1e-13);
            assert_eq!(&want_g[f.nz..], &f.g_slack[..]);
        }
    }

    /// L L' = H and J₀' H J₀ = I on AFTI-16 (T = 10).
    #[test]
    fn factors_are_consistent() {
        let f = fixed_qp(&afti16(10)).unwrap();
        let n = f.n;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            for j in 0..n {
                let llt: f64 = (0..n).map(|k| f.l[k * n + i] * f.l[k * n + j]).sum();
                worst = worst.max((llt - f.h[j * n + i]).abs() / (1.0 + f.h[j * n + i].abs()));
                // (J₀' H J₀)[i][j] = Σ_ab J0[a][i] H[a][b] J0[b][j].
                let mut s = 0.0;
                for a in 0..n {
                    for b in 0..n {
                        s += f.j0[i * n + a] * f.h[b * n + a] * f.j0[j * n + b];
                    }
                }
                let want = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((s - want).abs());
            }
        }
        assert!(worst < 1e-10, "{worst}");
        assert!(f.condition_bound > 1e3 && f.condition_bound < 1e8);
    }

    #[test]
    fn ill_conditioned_horizons_are_refused() {
        let spec = ControllerSpec::new("afti50", afti16(50), crate::cdal::Settings::default());
        let err = generate_active_set(&spec, &Settings::default()).unwrap_err();
        assert!(err.to_string().contains("pre-stabilised"), "{err}");
    }
}
