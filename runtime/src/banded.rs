//! A banded LU linear solver for diffsol's sparse matrices, used when the Newton matrix is
//! banded (method-of-lines models, chains of units): LAPACK's `dgbtf2`/`dgbtrs` algorithm
//! (partial pivoting within the band) on band storage, O(n·kl·(kl+ku)) per factorisation and
//! O(n·(2kl+ku)) per solve. On the 10 000-state diffusion–reaction benchmark faer's general
//! sparse LU spent more than half the run in its solve (row permutations and triangular solves
//! through index arrays); the band path removes most of that (BENCHMARKS.md).
//!
//! Matrices whose band would be too wide for their non-zeros use a general sparse LU: a
//! Markowitz pivot order (faer's fill-reducing column ordering for large matrices) and our
//! [`static_lu::StaticPivotLu`], which refactors over the
//! pivots and pattern of its last pivoting factorisation (5–10× cheaper than faer's simplicial
//! numeric LU on the flash flowsheet's Newton matrix; BENCHMARKS.md). Unlike diffsol's
//! `FaerSparseLU`, which panics when a factorisation fails, a failed or singular
//! factorisation becomes a linear-solver error, so the integrator reduces its step or reports
//! a clean error.

use diffsol::matrix::sparsity::MatrixSparsity;
use std::cell::RefCell;
use std::rc::Rc;

use diffsol::{Context, FaerSparseMat, FaerVec, Matrix, MatrixCommon, Vector};
use diffsol_la::{LaError, LinearOp, LinearSolver};
use faer::sparse::linalg::lu::factorize_symbolic_lu;

mod static_lu;
use static_lu::{Csc, StaticPivotLu};

/// Band storage of an n×n matrix with kl sub- and ku super-diagonals, with room for the
/// fill-in of partial pivoting (another kl super-diagonals), column-major.
struct Band {
    n: usize,
    kl: usize,
    ku: usize,
    /// Rows per column: 2 kl + ku + 1.
    ld: usize,
    ab: Vec<f64>,
    pivots: Vec<usize>,
    singular: bool,
    a: FaerSparseMat<f64>,
}

impl Band {
    /// Row `kv + i - j` of column `j` holds A(i, j), with kv = kl + ku.
    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        self.kl + self.ku + i - j + j * self.ld
    }

    fn load(&mut self) {
        self.ab.iter_mut().for_each(|v| *v = 0.0);
        let m = &self.a.inner()[0];
        let (col_ptr, row_idx, val) = (m.symbolic().col_ptr(), m.symbolic().row_idx(), m.val());
        for j in 0..self.n {
            for k in col_ptr[j]..col_ptr[j + 1] {
                let idx = self.at(row_idx[k], j);
                self.ab[idx] = val[k];
            }
        }
    }

    /// `dgbtf2`: LU with partial pivoting inside the band.
    fn factor(&mut self) {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        self.singular = false;
        let mut ju = 0usize;
        for j in 0..n {
            let km = kl.min(n - 1 - j);
            let mut jp = 0;
            let mut best = self.ab[self.at(j, j)].abs();
            for r in 1..=km {
                let v = self.ab[self.at(j + r, j)].abs();
                if v > best {
                    best = v;
                    jp = r;
                }
            }
            self.pivots[j] = j + jp;
            if best == 0.0 || !best.is_finite() {
                self.singular = true;
                continue;
            }
            ju = ju.max((j + ku + jp).min(n - 1));
            if jp != 0 {
                for c in j..=ju {
                    let (a, b) = (self.at(j + jp, c), self.at(j, c));
                    self.ab.swap(a, b);
                }
            }
            if km > 0 {
                let inv = 1.0 / self.ab[self.at(j, j)];
                for r in 1..=km {
                    let idx = self.at(j + r, j);
                    self.ab[idx] *= inv;
                }
                for c in j + 1..=ju {
                    let ajc = self.ab[self.at(j, c)];
                    if ajc != 0.0 {
                        for r in 1..=km {
                            let l = self.ab[self.at(j + r, j)];
                            let idx = self.at(j + r, c);
                            self.ab[idx] -= l * ajc;
                        }
                    }
                }
            }
        }
    }

    fn solve(&self, b: &mut [f64]) {
        let (n, kl) = (self.n, self.kl);
        let kv = self.kl + self.ku;
        for j in 0..n.saturating_sub(1) {
            let p = self.pivots[j];
            if p != j {
                b.swap(p, j);
            }
            let bj = b[j];
            for r in 1..=kl.min(n - 1 - j) {
                b[j + r] -= self.ab[self.at(j + r, j)] * bj;
            }
        }
        for j in (0..n).rev() {
            b[j] /= self.ab[self.at(j, j)];
            let bj = b[j];
            let first = j.saturating_sub(kv);
            for (i, bi) in b[first..j].iter_mut().enumerate() {
                *bi -= self.ab[self.at(first + i, j)] * bj;
            }
        }
    }

    fn solve_transpose(&self, b: &mut [f64]) {
        let (n, kl) = (self.n, self.kl);
        let kv = self.kl + self.ku;
        for j in 0..n {
            let first = j.saturating_sub(kv);
            let mut s = b[j];
            for (i, bi) in b[first..j].iter().enumerate() {
                s -= self.ab[self.at(first + i, j)] * bi;
            }
            b[j] = s / self.ab[self.at(j, j)];
        }
        for j in (0..n.saturating_sub(1)).rev() {
            let mut s = b[j];
            for r in 1..=kl.min(n - 1 - j) {
                s -= self.ab[self.at(j + r, j)] * b[j + r];
            }
            b[j] = s;
            let p = self.pivots[j];
            if p != j {
                b.swap(p, j);
            }
        }
    }
}

/// The general sparse LU: [`StaticPivotLu`] — pivots chosen the first time (Markowitz with
/// threshold up to its dense limit, else partial pivoting in faer's fill-reducing column order,
/// its symbolic analysis once per pattern), refactorisation over the same pattern and pivots
/// afterwards — with failures reported instead of panicking.
struct General {
    a: FaerSparseMat<f64>,
    /// `None` when the pattern is structurally singular.
    lu: Option<StaticPivotLu>,
}

impl General {
    fn new(a: FaerSparseMat<f64>) -> Self {
        let n = a.nrows();
        let lu = StaticPivotLu::with_markowitz(n).or_else(|| {
            factorize_symbolic_lu(a.inner()[0].symbolic(), Default::default())
                .ok()
                .map(|s| StaticPivotLu::new(n, s.col_perm().arrays().0.to_vec()))
        });
        Self { a, lu }
    }

    fn factor(&mut self) {
        let m = &self.a.inner()[0];
        let csc = Csc {
            col_ptr: m.symbolic().col_ptr(),
            row_idx: m.symbolic().row_idx(),
            val: m.val(),
        };
        if let Some(lu) = self.lu.as_mut() {
            lu.factor(csc);
        }
    }

    fn solve(&self, x: &mut FaerVec<f64>, transpose: bool) -> Result<(), LaError> {
        let Some(lu) = self.lu.as_ref().filter(|lu| lu.is_factored()) else {
            return Err(LaError::Other(
                "sparse LU factorisation failed (singular Newton matrix)".into(),
            ));
        };
        let mut finite = true;
        x.for_each_batch_host([], |b, [], _| {
            if transpose {
                lu.solve_transpose(b);
            } else {
                lu.solve(b);
            }
            finite &= b.iter().all(|v| v.is_finite());
        });
        if finite {
            Ok(())
        } else {
            Err(LaError::Other(
                "sparse LU solve produced non-finite values (singular Newton matrix)".into(),
            ))
        }
    }
}

/// Banded LU when the pattern is narrow enough, the general sparse LU otherwise.
///
/// Clones share one factorisation (`Rc`): the simulator keeps a clone of the one it hands to
/// its diffsol solver (to count factorisations), the symbolic analysis is done once per
/// pattern, and a Newton matrix equal to the one already factored (the same Jacobian and step
/// size after a restart) is not factored again.
///
/// "Equal" is to rounding ([`SAME_MATRIX_TOLERANCE`]): the step that ends exactly at a sample
/// time is `t_stop - t`, whose rounding error is an ulp of `t` — relative to a 0.02 s step
/// 3·10⁻¹² at t = 300 s — and so differs from sample to sample, as does `M - h γ J`; a Newton
/// matrix that differs from the factored one by that much serves the (simplified) Newton
/// iteration and the error estimate as well (diffsol itself keeps a Newton matrix until the
/// step size has changed by 30 %).
///
/// Factorisation is lazy: a new Newton matrix is factored at its first solve. diffsol sets up a
/// Newton matrix for the step size it proposes after every accepted step; when the advance ends
/// there (an MPC sample), the next solver sets up the one for its own first step, and the
/// proposal is never solved with — nor factored.
#[derive(Default, Clone)]
pub(crate) struct BandedOrSparseLu {
    shared: Rc<RefCell<Factorisation>>,
}

/// Two Newton matrices are the same when every entry agrees to this relative difference.
const SAME_MATRIX_TOLERANCE: f64 = 1e-8;

#[derive(Default)]
struct Factorisation {
    band: Option<Band>,
    general: Option<General>,
    /// The pattern the current analysis is for.
    indices: Vec<(usize, usize)>,
    /// The matrix values of the current factorisation (empty: none yet).
    factored: Vec<f64>,
    /// The matrix (`band.a` / `general.a`) holds values not factored yet: the next solve
    /// factors them.
    pending: bool,
    /// Numeric factorisations done.
    factorisations: usize,
}

/// Whether `a` and `b` agree entry by entry to [`SAME_MATRIX_TOLERANCE`].
fn same_matrix(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= SAME_MATRIX_TOLERANCE * x.abs().max(y.abs()))
}

impl Factorisation {
    /// Factor the matrix if its values are pending.
    fn factor_pending(&mut self) {
        if !self.pending {
            return;
        }
        self.pending = false;
        self.factorisations += 1;
        let Self {
            band,
            general,
            factored,
            ..
        } = self;
        match (band.as_mut(), general.as_mut()) {
            (Some(band), _) => {
                factored.clear();
                factored.extend_from_slice(band.a.inner()[0].val());
                band.load();
                band.factor();
            }
            (None, Some(g)) => {
                factored.clear();
                factored.extend_from_slice(g.a.inner()[0].val());
                g.factor();
            }
            (None, None) => {}
        }
    }
}

impl Factorisation {
    fn matrix_mut(&mut self) -> Option<&mut FaerSparseMat<f64>> {
        match (self.band.as_mut(), self.general.as_mut()) {
            (Some(b), _) => Some(&mut b.a),
            (None, Some(g)) => Some(&mut g.a),
            (None, None) => None,
        }
    }
}

/// Whether a band of `2 kl + ku + 1` rows is worth it for this many non-zeros.
fn band_pays(n: usize, kl: usize, ku: usize, nnz: usize) -> bool {
    (2 * kl + ku + 1) * n <= 8 * nnz.max(n)
}

impl LinearSolver<FaerSparseMat<f64>> for BandedOrSparseLu {
    fn set_sparsity<C>(&mut self, op: &C)
    where
        C: LinearOp<T = f64, V = FaerVec<f64>, M = FaerSparseMat<f64>, C = diffsol::FaerContext>,
    {
        let n = op.nrows();
        let sparsity = op.sparsity();
        let single_batch = op.context().nbatch() == 1;
        let mut f = self.shared.borrow_mut();
        let indices = sparsity
            .as_ref()
            .map(<_ as MatrixSparsity<FaerSparseMat<f64>>>::indices)
            .unwrap_or_default();
        let same = f.matrix_mut().is_some_and(|a| a.nrows() == n) && f.indices == indices;
        if same && !indices.is_empty() {
            return;
        }
        f.factored.clear();
        f.pending = false;
        f.band = None;
        f.general = None;
        if let Some(sp) = sparsity.as_ref().filter(|_| single_batch) {
            let kl = indices
                .iter()
                .map(|&(i, j)| i.saturating_sub(j))
                .max()
                .unwrap_or(0);
            let ku = indices
                .iter()
                .map(|&(i, j)| j.saturating_sub(i))
                .max()
                .unwrap_or(0);
            if n > 0 && band_pays(n, kl, ku, indices.len()) {
                let ld = 2 * kl + ku + 1;
                let a = FaerSparseMat::new_from_sparsity(n, n, Some(sp.clone()), *op.context());
                f.band = Some(Band {
                    n,
                    kl,
                    ku,
                    ld,
                    ab: vec![0.0; ld * n],
                    pivots: vec![0; n],
                    singular: false,
                    a,
                });
                f.indices = indices;
                return;
            }
        }
        let a = FaerSparseMat::new_from_sparsity(n, n, sparsity, *op.context());
        f.general = Some(General::new(a));
        f.indices = indices;
    }

    fn set_linearisation<C>(&mut self, op: &C)
    where
        C: LinearOp<T = f64, V = FaerVec<f64>, M = FaerSparseMat<f64>, C = diffsol::FaerContext>,
    {
        let mut guard = self.shared.borrow_mut();
        let Factorisation {
            band,
            general,
            factored,
            pending,
            ..
        } = &mut *guard;
        let a = match (band.as_mut(), general.as_mut()) {
            (Some(b), _) => &mut b.a,
            (None, Some(g)) => &mut g.a,
            (None, None) => panic!("set_sparsity before set_linearisation"),
        };
        op.matrix_inplace(a);
        // The factored matrix again (to rounding): keep its factors.
        *pending = !same_matrix(factored, a.inner()[0].val());
    }

    fn solve_in_place(&self, x: &mut FaerVec<f64>) -> Result<(), LaError> {
        let mut f = self.shared.borrow_mut();
        f.factor_pending();
        match f.band.as_ref() {
            Some(band) => {
                x.for_each_batch_host([], |b, [], _| band.solve(b));
                finite_or_singular(band, x)
            }
            None => general_solver(&f)?.solve(x, false),
        }
    }

    fn solve_transpose_in_place(&self, x: &mut FaerVec<f64>) -> Result<(), LaError> {
        let mut f = self.shared.borrow_mut();
        f.factor_pending();
        match f.band.as_ref() {
            Some(band) => {
                x.for_each_batch_host([], |b, [], _| band.solve_transpose(b));
                finite_or_singular(band, x)
            }
            None => general_solver(&f)?.solve(x, true),
        }
    }
}

impl BandedOrSparseLu {
    /// Numeric factorisations done so far (by this solver and its clones).
    pub fn factorisations(&self) -> usize {
        self.shared.borrow().factorisations
    }
}

fn general_solver(f: &Factorisation) -> Result<&General, LaError> {
    f.general
        .as_ref()
        .ok_or_else(|| LaError::Other("linear solver used before set_sparsity".into()))
}

/// A singular band factorisation leaves non-finite values: report it as a linear-solver error
/// so that diffsol reduces the step (as it does for a failed faer factorisation).
fn finite_or_singular(band: &Band, _x: &FaerVec<f64>) -> Result<(), LaError> {
    if band.singular {
        Err(LaError::Other("singular matrix in banded LU".into()))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn band_from_dense(a: &[Vec<f64>]) -> Band {
        let n = a.len();
        let mut kl = 0;
        let mut ku = 0;
        let mut trip = Vec::new();
        let mut vals = Vec::new();
        for (i, row) in a.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    kl = kl.max(i.saturating_sub(j));
                    ku = ku.max(j.saturating_sub(i));
                    trip.push((i, j));
                    vals.push(v);
                }
            }
        }
        let m = FaerSparseMat::try_from_triplets(n, n, trip, vals, Default::default()).unwrap();
        let ld = 2 * kl + ku + 1;
        let mut band = Band {
            n,
            kl,
            ku,
            ld,
            ab: vec![0.0; ld * n],
            pivots: vec![0; n],
            singular: false,
            a: m,
        };
        band.load();
        band.factor();
        band
    }

    fn residual(a: &[Vec<f64>], x: &[f64], b: &[f64], transpose: bool) -> f64 {
        let n = a.len();
        (0..n)
            .map(|i| {
                let ax: f64 = (0..n)
                    .map(|j| if transpose { a[j][i] } else { a[i][j] } * x[j])
                    .sum();
                (ax - b[i]).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn pivoting_band_solve_matches_the_matrix() {
        // A pentadiagonal-ish matrix with small diagonal entries, so that pivoting is needed.
        let n = 12;
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..n {
            a[i][i] = 1e-3 * (i as f64 + 1.0);
            if i + 1 < n {
                a[i][i + 1] = 2.0 + i as f64;
                a[i + 1][i] = -3.0 + 0.5 * i as f64;
            }
            if i + 2 < n {
                a[i + 2][i] = 1.5;
            }
        }
        let band = band_from_dense(&a);
        assert!(!band.singular);
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin() + 1.0).collect();
        let mut x = b.clone();
        band.solve(&mut x);
        assert!(residual(&a, &x, &b, false) < 1e-10, "{x:?}");
        let mut y = b.clone();
        band.solve_transpose(&mut y);
        assert!(residual(&a, &y, &b, true) < 1e-10, "{y:?}");
    }

    #[test]
    fn singular_matrix_is_flagged() {
        let a = vec![
            vec![1.0, 2.0, 0.0],
            vec![2.0, 4.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ];
        assert!(band_from_dense(&a).singular);
    }
}
