//! The MPC problem at one sample, in deviation variables, exactly as `mpc.md` §1 states it.
//!
//! Data: the discrete model `δX_{t+1} = Ad δX_t + Bd δU_t + e`, `δY_t = Cd δX_t`, the horizon T,
//! the weights Wy (ny×ny) and WΔu (nu×nu), the initial augmented state `[δX₀; δU₋₁]`, the
//! reference deviation δr (constant over the horizon) and box bounds on ΔU, δU and δY (each
//! applying at every stage, each entry possibly infinite).
//!
//! Every solver takes an [`MpcProblem`] that passed [`MpcProblem::validate`]; the solvers never
//! re-check the data in their hot loops.

#![allow(non_snake_case)]

use faer::Mat;
use thiserror::Error;

pub mod soft;
pub use soft::SoftOutputs;

/// One sample's MPC problem (deviation variables; see the module doc).
#[derive(Clone, Debug)]
pub struct MpcProblem {
    /// Discrete state matrix Ad (nx×nx).
    pub Ad: Mat<f64>,
    /// Discrete input matrix Bd (nx×nu).
    pub Bd: Mat<f64>,
    /// Output matrix Cd (ny×nx).
    pub Cd: Mat<f64>,
    /// Affine term e (nx): `Ts·f(x_c, u_c)` for Euler; zero at a steady state.
    pub e: Vec<f64>,
    /// Prediction (= control) horizon T ≥ 1.
    pub horizon: usize,
    /// Output weight Wy (ny×ny), symmetric positive semidefinite.
    pub Wy: Mat<f64>,
    /// Move weight WΔu (nu×nu), symmetric positive definite.
    pub Wdu: Mat<f64>,
    /// Initial state deviation δX₀ (nx).
    pub x0: Vec<f64>,
    /// Previous input deviation δU₋₁ (nu).
    pub u_prev: Vec<f64>,
    /// Reference deviation δr = r − Y_c (ny), constant over the horizon.
    pub dr: Vec<f64>,
    /// Bounds on each move ΔU_t (nu each); `-inf`/`+inf` where unbounded.
    pub du_min: Vec<f64>,
    /// See `du_min`.
    pub du_max: Vec<f64>,
    /// Bounds on each cumulative input deviation δU_t = δU₋₁ + ΔU_0 + … + ΔU_t (nu each).
    pub u_min: Vec<f64>,
    /// See `u_min`.
    pub u_max: Vec<f64>,
    /// Bounds on each predicted output deviation δY_{t+1} (ny each).
    pub y_min: Vec<f64>,
    /// See `y_min`.
    pub y_max: Vec<f64>,
    /// Soft output bounds (slacks with an exact ℓ1 penalty, [`soft`]); `None` = hard bounds.
    pub soft: Option<SoftOutputs>,
    /// Move blocking: with `Some(nc)` (1 ≤ nc ≤ horizon) only the first nc moves are free and
    /// `ΔU_t = 0` for t ≥ nc (a shorter control horizon holding the last move); `None` = every
    /// move is free (control horizon = prediction horizon, the reference formulation).
    /// Every solver and the generated C implement it (CDAL fixes the blocked coordinates at 0).
    pub control_horizon: Option<usize>,
}

/// A problem whose data cannot be solved as given; the message names the field.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpcError {
    /// A vector or matrix has the wrong size.
    #[error("`{field}` has dimension {found}, expected {expected}")]
    Dimension {
        /// The field, as named in the problem file.
        field: &'static str,
        /// What the other fields imply, e.g. `2×2`.
        expected: String,
        /// What was given.
        found: String,
    },
    /// A NaN (or an infinity where only finite values make sense).
    #[error("`{field}` has a non-finite entry at {index}")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Row-major position of the entry.
        index: usize,
    },
    /// A lower bound above its upper bound.
    #[error("`{field}_min[{index}]` = {lo} is above `{field}_max[{index}]` = {hi}")]
    BoundOrder {
        /// `du`, `u` or `y`.
        field: &'static str,
        /// The entry.
        index: usize,
        /// The lower bound.
        lo: f64,
        /// The upper bound.
        hi: f64,
    },
    /// A weight that is not symmetric, or not (semi)definite as required.
    #[error("`{field}` {reason}")]
    Weight {
        /// `Wy` or `Wdu`.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The horizon is zero.
    #[error("`horizon` must be at least 1")]
    Horizon,
    /// Any other invalid value (e.g. a non-positive sample time, a non-zero feed-through).
    #[error("`{field}` {reason}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// The most entries of the largest dense matrix of the condensed problem (its constraint matrix
/// `(N·(nu+ny))×(N·nu)`, the move Hessian `(N·nu)²` being smaller) that
/// [`MpcProblem::validate`] accepts: 5e7 `f64`s, 400 MB. A larger problem (say `horizon` 100 000) would abort the process with an
/// allocation failure, or exhaust the machine, in the condensed solvers instead of being refused.
pub const MAX_CONDENSED_ENTRIES: f64 = 5e7;

impl MpcProblem {
    /// Number of (non-augmented) states.
    pub fn nx(&self) -> usize {
        self.Ad.nrows()
    }
    /// Number of inputs.
    pub fn nu(&self) -> usize {
        self.Bd.ncols()
    }
    /// Number of outputs.
    pub fn ny(&self) -> usize {
        self.Cd.nrows()
    }
    /// Number of free moves: the control horizon (`horizon` without move blocking).
    pub fn free_moves(&self) -> usize {
        self.control_horizon
            .map_or(self.horizon, |nc| nc.min(self.horizon))
    }
    /// Whether some moves are blocked (held at zero), i.e. the control horizon is shorter.
    pub fn is_blocked(&self) -> bool {
        self.free_moves() < self.horizon
    }

    /// [`MpcError::Invalid`] on `horizon` when the condensed problem's largest dense matrix has
    /// more than [`MAX_CONDENSED_ENTRIES`] entries (computed in `f64`: no overflow).
    fn check_size(&self) -> Result<(), MpcError> {
        let horizon = self.horizon as f64;
        let moves = horizon * self.nu() as f64;
        let rows = horizon * (self.nu() + self.ny()) as f64;
        let entries = moves * rows;
        if entries <= MAX_CONDENSED_ENTRIES {
            return Ok(());
        }
        Err(MpcError::Invalid {
            field: "horizon",
            reason: format!(
                "= {} with {} inputs and {} outputs makes a condensed matrix of {entries:.3e} \
                 entries, more than {MAX_CONDENSED_ENTRIES:.0e}: shorten the horizon",
                self.horizon,
                self.nu(),
                self.ny()
            ),
        })
    }

    /// Checks dimensions, finiteness, bound order and the weights' symmetry and definiteness.
    pub fn validate(&self) -> Result<(), MpcError> {
        let (nx, nu, ny) = (self.nx(), self.nu(), self.ny());
        if self.horizon == 0 {
            return Err(MpcError::Horizon);
        }
        self.check_size()?;
        if let Some(nc) = self.control_horizon
            && !(1..=self.horizon).contains(&nc)
        {
            return Err(MpcError::Invalid {
                field: "control_horizon",
                reason: format!("must be between 1 and horizon = {}, got {nc}", self.horizon),
            });
        }
        check_mat("Ad", &self.Ad, nx, nx)?;
        check_mat("Bd", &self.Bd, nx, nu)?;
        check_mat("Cd", &self.Cd, ny, nx)?;
        check_mat("Wy", &self.Wy, ny, ny)?;
        check_mat("Wdu", &self.Wdu, nu, nu)?;
        check_vec("e", &self.e, nx, true)?;
        check_vec("x0", &self.x0, nx, true)?;
        check_vec("u_prev", &self.u_prev, nu, true)?;
        check_vec("dr", &self.dr, ny, true)?;
        for (field, lo, hi, lo_name, hi_name, n) in [
            ("du", &self.du_min, &self.du_max, "du_min", "du_max", nu),
            ("u", &self.u_min, &self.u_max, "u_min", "u_max", nu),
            ("y", &self.y_min, &self.y_max, "y_min", "y_max", ny),
        ] {
            check_vec(lo_name, lo, n, false)?;
            check_vec(hi_name, hi, n, false)?;
            for (index, (&l, &h)) in lo.iter().zip(hi.iter()).enumerate() {
                if l > h {
                    return Err(MpcError::BoundOrder {
                        field,
                        index,
                        lo: l,
                        hi: h,
                    });
                }
            }
        }
        check_weight("Wy", &self.Wy, false)?;
        check_weight("Wdu", &self.Wdu, true)?;
        if let Some(soft) = &self.soft {
            soft.validate(ny)?;
        }
        Ok(())
    }
}

fn check_mat(field: &'static str, m: &Mat<f64>, r: usize, c: usize) -> Result<(), MpcError> {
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

fn check_vec(field: &'static str, v: &[f64], n: usize, finite: bool) -> Result<(), MpcError> {
    if v.len() != n {
        return Err(MpcError::Dimension {
            field,
            expected: n.to_string(),
            found: v.len().to_string(),
        });
    }
    for (index, x) in v.iter().enumerate() {
        if x.is_nan() || (finite && x.is_infinite()) {
            return Err(MpcError::NonFinite { field, index });
        }
    }
    Ok(())
}

/// Symmetric (to 1e-10 relative) and positive semidefinite (or definite when `strict`), checked
/// by a Cholesky factorisation of `W + shift·I` (`shift` = 0 when strict).
fn check_weight(field: &'static str, w: &Mat<f64>, strict: bool) -> Result<(), MpcError> {
    let n = w.nrows();
    let scale = (0..n).map(|i| w[(i, i)].abs()).fold(0.0, f64::max).max(1.0);
    for i in 0..n {
        for j in 0..i {
            if (w[(i, j)] - w[(j, i)]).abs() > 1e-10 * scale {
                return Err(MpcError::Weight {
                    field,
                    reason: format!("is not symmetric: entry ({i},{j}) differs from ({j},{i})"),
                });
            }
        }
    }
    let shift = if strict { 0.0 } else { 1e-12 * scale };
    let shifted = Mat::from_fn(n, n, |i, j| w[(i, j)] + if i == j { shift } else { 0.0 });
    if shifted.llt(faer::Side::Lower).is_err() {
        let what = if strict {
            "positive definite"
        } else {
            "positive semidefinite"
        };
        return Err(MpcError::Weight {
            field,
            reason: format!("is not {what}"),
        });
    }
    Ok(())
}

impl MpcProblem {
    /// The cost J of `mpc.md` §1 for the move sequence `du` (stage-major, T·nu), including its
    /// constant terms, by simulating the model forward (O(T·nx·(nx+nu))).
    pub fn objective(&self, du: &[f64]) -> f64 {
        let mut work = vec![0.0; self.objective_workspace_len()];
        self.objective_in(du, &mut work)
    }

    /// Length of the scratch [`MpcProblem::objective_in`] needs: 2·nx + nu + ny.
    pub fn objective_workspace_len(&self) -> usize {
        2 * self.nx() + self.nu() + self.ny()
    }

    /// [`MpcProblem::objective`] without allocating, in caller-provided scratch of at least
    /// [`MpcProblem::objective_workspace_len`] entries (for solvers whose `solve` must not
    /// allocate).
    pub fn objective_in(&self, du: &[f64], work: &mut [f64]) -> f64 {
        let (nx, nu, ny) = (self.nx(), self.nu(), self.ny());
        let (x, rest) = work.split_at_mut(nx);
        let (next, rest) = rest.split_at_mut(nx);
        let (u, rest) = rest.split_at_mut(nu);
        let err = &mut rest[..ny];
        x.copy_from_slice(&self.x0);
        u.copy_from_slice(&self.u_prev);
        let mut j = 0.0;
        for t in 0..self.horizon {
            let step = &du[t * nu..(t + 1) * nu];
            for (ui, di) in u.iter_mut().zip(step) {
                *ui += di;
            }
            for (i, n) in next.iter_mut().enumerate() {
                let mut s = self.e[i];
                for k in 0..nx {
                    s += self.Ad[(i, k)] * x[k];
                }
                for k in 0..nu {
                    s += self.Bd[(i, k)] * u[k];
                }
                *n = s;
            }
            x.copy_from_slice(next);
            for (i, e) in err.iter_mut().enumerate() {
                *e = (0..nx).map(|k| self.Cd[(i, k)] * x[k]).sum::<f64>() - self.dr[i];
            }
            j += 0.5 * quad(&self.Wy, err) + 0.5 * quad(&self.Wdu, step);
        }
        j
    }
}

fn quad(w: &Mat<f64>, v: &[f64]) -> f64 {
    let n = v.len();
    let mut s = 0.0;
    for i in 0..n {
        for k in 0..n {
            s += v[i] * w[(i, k)] * v[k];
        }
    }
    s
}
