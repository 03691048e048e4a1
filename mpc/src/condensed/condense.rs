//! Condensing: the states are eliminated and the MPC problem becomes a dense QP in the moves
//! `z = [ΔU_0; …; ΔU_{T−1}]` (`mpc.md` §1, "Condensed form").
//!
//! Why a structured recursion: with the Δu-augmented model `Â = [[Ad, Bd], [0, I]]`,
//! `B̂ = [Bd; I]`, every power product is `Â^k B̂ = [S_k; I]` with
//! `S_0 = Bd`, `S_k = Ad S_{k−1} + Bd` — an (nx×nx)·(nx×nu) product per stage instead of
//! (nx+nu)-sized ones, and no explicit powers. The prediction matrix is block Toeplitz,
//! `Γ_{t,j} = Cd S_{t−j}` (block row t is δY_{t+1}), so only the T Markov blocks
//! `G_k = Cd S_k` are stored, and the Hessian blocks follow from the backward recursion
//! `K(i,j) = K(i+1,j+1) + G_{T−1−i}' Wy G_{T−1−j}` (O(T² nu² ny), no T·ny-sized products).
//! The free response `Φ X̂_0 + Ē` is a forward simulation with zero moves (O(T nx²)).
//!
//! The matrices (Hc, the constraint rows) depend only on (Ad, Bd, Cd, Wy, WΔu, T); they are
//! rebuilt only when those change (every sample under SL-MPC, once for linear MPC). The vectors
//! (hc, bounds) are rebuilt every sample. Nothing here allocates after [`CondensedQp::new`].
//!
//! Per-sample cost (SL-MPC, a new model every sample): the model is copied once into flat
//! slices (column-major Ad and Bd, so that the recursions are contiguous axpys; row-major Cd, so
//! that outputs are contiguous dots) in the same pass that detects whether it changed; all
//! products then run on those slices, never through `faer` indexing. Only the lower triangle of
//! Hc is computed (then mirrored), and only the output rows of A are rewritten: the
//! cumulative-input rows and the zero upper part of A do not depend on the model and are built
//! once in [`CondensedQp::new`].

use super::active_set::{QpData, dot, gaxpy};
use crate::MpcProblem;

/// The condensed QP `min ½ z'Hz + h'z + c  s.t.  lb ≤ z ≤ ub,  lbA ≤ A z ≤ ubA` of one sample.
///
/// General rows: first the cumulative-input rows `L z` (T·nu, stage-major), then the output rows
/// `Γ z` (T·ny, stage-major). Rows whose two bounds are infinite are kept (so that row indices,
/// and with them a warm-start working set, are stable) and ignored by the solver.
#[derive(Clone, Debug)]
pub struct CondensedQp {
    /// Number of decision variables T·nu.
    pub n: usize,
    /// Number of general rows T·(nu + ny).
    pub m: usize,
    /// Hessian Hc (n×n, column-major, both triangles stored).
    pub h: Vec<f64>,
    /// Linear term hc (n).
    pub g: Vec<f64>,
    /// Constant term, so that `J(z) = ½ z'Hz + g'z + constant` equals [`MpcProblem::objective`].
    pub constant: f64,
    /// Lower bounds on z (n; `-inf` where unbounded).
    pub lb: Vec<f64>,
    /// Upper bounds on z.
    pub ub: Vec<f64>,
    /// Constraint matrix A (m×n, row-major).
    pub a: Vec<f64>,
    /// Lower bounds of the general rows (m).
    pub lba: Vec<f64>,
    /// Upper bounds of the general rows (m).
    pub uba: Vec<f64>,
    /// For each general row, the number of leading columns that may be non-zero (A is block lower
    /// triangular), so that row products stop early.
    pub row_len: Vec<usize>,
    dims: Dims,
    /// The Markov blocks in reverse order as one ny×n row-major matrix: column `i·nu + c` is
    /// column c of `G_{T−1−i} = Cd S_{T−1−i}`. Output row (s, r) of A is the contiguous slice
    /// `[(T−1−s)·nu, T·nu)` of its row r, and Hc's lower triangle is built from it.
    m_rev: Vec<f64>,
    /// Wy · `m_rev` (ny×n, row-major).
    wm_rev: Vec<f64>,
    /// Wy' (free_s − δr) per stage (T·ny), for hc.
    w_err: Vec<f64>,
    /// ny coefficients gathered for one [`gaxpy`] of the Hessian build.
    coef: Vec<f64>,
    /// S_{k} (nx×nu, row-major) and the next one, for the recursion.
    s_cur: Vec<f64>,
    s_next: Vec<f64>,
    /// Free output response minus the reference, per stage (T·ny).
    free_err: Vec<f64>,
    /// Free response, per stage (T·ny).
    free: Vec<f64>,
    x_cur: Vec<f64>,
    x_next: Vec<f64>,
    /// Bd δU₋₁ + e, the constant drive of the free response.
    drive: Vec<f64>,
    /// Input and output-error buffers of [`CondensedQp::cost`].
    u_cur: Vec<f64>,
    err_buf: Vec<f64>,
    /// The model the matrices were built from, flat: Ad (nx×nx) and Bd (nx×nu) column-major,
    /// Cd (ny×nx), Wy (ny×ny) and WΔu (nu×nu) row-major (see [`ModelSlices`]).
    cached_model: Vec<f64>,
    built: bool,
}

/// The cached model split into its matrices (layouts as in `CondensedQp::cached_model`).
struct ModelSlices<'a> {
    ad: &'a [f64],
    bd: &'a [f64],
    cd: &'a [f64],
    wy: &'a [f64],
    wdu: &'a [f64],
}

impl<'a> ModelSlices<'a> {
    fn of(cached: &'a [f64], d: &Dims) -> Self {
        let Dims { nx, nu, ny, .. } = *d;
        let (ad, rest) = cached.split_at(nx * nx);
        let (bd, rest) = rest.split_at(nx * nu);
        let (cd, rest) = rest.split_at(ny * nx);
        let (wy, wdu) = rest.split_at(ny * ny);
        Self {
            ad,
            bd,
            cd,
            wy,
            wdu,
        }
    }
}

/// Copies `m` into `dst` (column-major, or row-major when `row_major`) and reports whether any
/// entry differs bitwise from what `dst` held.
fn sync_matrix(dst: &mut [f64], m: &faer::Mat<f64>, row_major: bool) -> bool {
    let (rows, cols) = (m.nrows(), m.ncols());
    let mut changed = false;
    for j in 0..cols {
        let src = m.col_as_slice(j);
        if row_major {
            for (i, &v) in src.iter().enumerate() {
                let slot = &mut dst[i * cols + j];
                changed |= slot.to_bits() != v.to_bits();
                *slot = v;
            }
        } else {
            for (slot, &v) in dst[j * rows..(j + 1) * rows].iter_mut().zip(src) {
                changed |= slot.to_bits() != v.to_bits();
                *slot = v;
            }
        }
    }
    changed
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Dims {
    nx: usize,
    nu: usize,
    ny: usize,
    horizon: usize,
}

impl Dims {
    fn of(p: &MpcProblem) -> Self {
        Self {
            nx: p.nx(),
            nu: p.nu(),
            ny: p.ny(),
            horizon: p.horizon,
        }
    }
    fn model_len(&self) -> usize {
        let Dims { nx, nu, ny, .. } = *self;
        nx * nx + nx * nu + ny * nx + ny * ny + nu * nu
    }
}

impl CondensedQp {
    /// The QP as the active-set solver takes it (borrowed).
    pub fn data(&self) -> QpData<'_> {
        QpData {
            h: &self.h,
            g: &self.g,
            lb: &self.lb,
            ub: &self.ub,
            a: &self.a,
            lba: &self.lba,
            uba: &self.uba,
            row_len: &self.row_len,
        }
    }

    /// A workspace for problems with the dimensions of `p` (nothing is computed yet).
    pub fn new(p: &MpcProblem) -> Self {
        let dims = Dims::of(p);
        let Dims {
            nx,
            nu,
            ny,
            horizon: t,
        } = dims;
        let n = t * nu;
        let m = t * (nu + ny);
        let mut qp = Self {
            n,
            m,
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            constant: 0.0,
            lb: vec![0.0; n],
            ub: vec![0.0; n],
            a: vec![0.0; m * n],
            lba: vec![0.0; m],
            uba: vec![0.0; m],
            row_len: vec![0; m],
            dims,
            m_rev: vec![0.0; ny * n],
            wm_rev: vec![0.0; ny * n],
            w_err: vec![0.0; t * ny],
            coef: vec![0.0; ny],
            s_cur: vec![0.0; nx * nu],
            s_next: vec![0.0; nx * nu],
            free_err: vec![0.0; t * ny],
            free: vec![0.0; t * ny],
            x_cur: vec![0.0; nx],
            x_next: vec![0.0; nx],
            drive: vec![0.0; nx],
            u_cur: vec![0.0; nu],
            err_buf: vec![0.0; ny],
            cached_model: vec![0.0; dims.model_len()],
            built: false,
        };
        qp.build_cumulative_rows();
        qp
    }

    /// Whether `p` has the dimensions this workspace was built for.
    pub fn fits(&self, p: &MpcProblem) -> bool {
        Dims::of(p) == self.dims
            && p.e.len() == self.dims.nx
            && p.x0.len() == self.dims.nx
            && p.u_prev.len() == self.dims.nu
            && p.dr.len() == self.dims.ny
            && p.Wy.nrows() == self.dims.ny
            && p.Wy.ncols() == self.dims.ny
            && p.Wdu.nrows() == self.dims.nu
            && p.Wdu.ncols() == self.dims.nu
            && p.Cd.ncols() == self.dims.nx
            && p.Bd.nrows() == self.dims.nx
            && p.Ad.ncols() == self.dims.nx
            && [&p.du_min, &p.du_max, &p.u_min, &p.u_max]
                .iter()
                .all(|v| v.len() == self.dims.nu)
            && [&p.y_min, &p.y_max].iter().all(|v| v.len() == self.dims.ny)
    }

    /// Brings the QP up to date with `p` (which must [`fit`](Self::fits)); returns whether the
    /// matrices (H, A) were rebuilt, i.e. whether a factorisation of H is stale.
    pub fn update(&mut self, p: &MpcProblem) -> bool {
        let changed = self.sync_model(p);
        let rebuilt = if !self.built || changed {
            self.build_matrices();
            self.built = true;
            true
        } else {
            false
        };
        self.build_vectors(p);
        rebuilt
    }

    /// `½ z'Hz + g'z + constant`, the MPC cost J at the move sequence z.
    pub fn objective(&self, z: &[f64]) -> f64 {
        let n = self.n;
        let mut quad = 0.0;
        for j in 0..n {
            let col = &self.h[j * n..(j + 1) * n];
            let hz: f64 = col.iter().zip(z).map(|(h, x)| h * x).sum();
            quad += z[j] * hz;
        }
        0.5 * quad + self.g.iter().zip(z).map(|(g, x)| g * x).sum::<f64>() + self.constant
    }

    /// The MPC cost J of the move sequence z by forward simulation of the model (as
    /// [`MpcProblem::objective`], without allocating; O(T·nx·(nx + nu))). Unlike the quadratic
    /// form, it does not cancel catastrophically when Hc is ill-conditioned (long horizons of
    /// unstable models). `p` must be the problem of the last [`update`](Self::update).
    pub fn cost(&mut self, p: &MpcProblem, z: &[f64]) -> f64 {
        let Dims {
            nx,
            nu,
            ny,
            horizon: t,
        } = self.dims;
        let ModelSlices {
            ad,
            bd,
            cd,
            wy,
            wdu,
        } = ModelSlices::of(&self.cached_model, &self.dims);
        self.x_cur.copy_from_slice(&p.x0);
        self.u_cur.copy_from_slice(&p.u_prev);
        let mut j = 0.0;
        for s in 0..t {
            let step = &z[s * nu..(s + 1) * nu];
            for (u, d) in self.u_cur.iter_mut().zip(step) {
                *u += d;
            }
            // x⁺ = e + Ad x + Bd u, by columns (Ad, Bd column-major).
            self.x_next.copy_from_slice(&p.e);
            gaxpy(&mut self.x_next, &self.x_cur, ad, nx);
            gaxpy(&mut self.x_next, &self.u_cur, bd, nx);
            std::mem::swap(&mut self.x_cur, &mut self.x_next);
            for r in 0..ny {
                self.err_buf[r] = dot(&cd[r * nx..(r + 1) * nx], &self.x_cur) - p.dr[r];
            }
            for (r, e) in self.err_buf.iter().enumerate() {
                j += 0.5 * e * dot(&wy[r * ny..(r + 1) * ny], &self.err_buf);
            }
            for (a, d) in step.iter().enumerate() {
                j += 0.5 * d * dot(&wdu[a * nu..(a + 1) * nu], step);
            }
        }
        j
    }

    /// Copies the model of `p` into the cache (one pass, no allocation) and reports whether it
    /// differs from the cached one.
    fn sync_model(&mut self, p: &MpcProblem) -> bool {
        let Dims { nx, nu, ny, .. } = self.dims;
        let (ad, rest) = self.cached_model.split_at_mut(nx * nx);
        let (bd, rest) = rest.split_at_mut(nx * nu);
        let (cd, rest) = rest.split_at_mut(ny * nx);
        let (wy, wdu) = rest.split_at_mut(ny * ny);
        // Non-short-circuiting `|`: every matrix is copied whatever the others did.
        sync_matrix(ad, &p.Ad, false)
            | sync_matrix(bd, &p.Bd, false)
            | sync_matrix(cd, &p.Cd, true)
            | sync_matrix(wy, &p.Wy, true)
            | sync_matrix(wdu, &p.Wdu, true)
    }

    /// Markov blocks, Hessian, output rows (from the cached model).
    fn build_matrices(&mut self) {
        let Dims {
            nx,
            nu,
            ny,
            horizon: t,
        } = self.dims;
        let n = self.n;
        let ModelSlices { ad, bd, cd, wy, .. } = ModelSlices::of(&self.cached_model, &self.dims);
        // S_0 = Bd; S_k = Ad S_{k−1} + Bd (column-major nx×nu, column c at c·nx), and
        // G_k = Cd S_k into block T−1−k of `m_rev`.
        self.s_cur.copy_from_slice(bd);
        for k in 0..t {
            if k > 0 {
                self.s_next.copy_from_slice(bd);
                for c in 0..nu {
                    let (next, cur) = (
                        &mut self.s_next[c * nx..(c + 1) * nx],
                        &self.s_cur[c * nx..(c + 1) * nx],
                    );
                    gaxpy(next, cur, ad, nx);
                }
                std::mem::swap(&mut self.s_cur, &mut self.s_next);
            }
            let col = (t - 1 - k) * nu;
            for r in 0..ny {
                let cd_row = &cd[r * nx..(r + 1) * nx];
                for c in 0..nu {
                    self.m_rev[r * n + col + c] = dot(cd_row, &self.s_cur[c * nx..(c + 1) * nx]);
                }
            }
        }
        // Wy · m_rev: row r is Σ_l Wy[r][l] · (row l of m_rev).
        for r in 0..ny {
            let dst = &mut self.wm_rev[r * n..(r + 1) * n];
            dst.fill(0.0);
            gaxpy(dst, &wy[r * ny..(r + 1) * ny], &self.m_rev, n);
        }
        self.build_hessian();
        self.build_output_rows();
    }

    /// Hc block (i, j), i ≥ j: `K(i,j) = R(i,j) + K(i+1,j+1)` with
    /// `R(i,j) = G_{T−1−i}' Wy G_{T−1−j}`, i.e. `R = m_rev' · wm_rev`, plus WΔu on the diagonal.
    /// Entry-wise the recursion is `Hc[α][β] = R[α][β] + Hc[α+nu][β+nu]`: each column of the
    /// lower triangle is R's column (ny axpys) plus the column nu to the right shifted down by
    /// nu, so processing the columns from the last one keeps every loop contiguous.
    fn build_hessian(&mut self) {
        let Dims { nu, horizon: t, .. } = self.dims;
        let n = self.n;
        for beta in (0..n).rev() {
            let (left, right) = self.h.split_at_mut((beta + 1) * n);
            let col = &mut left[beta * n + beta..];
            // R[β.., β] = Σ_r wm_rev[r][β] · m_rev[r][β..].
            col.fill(0.0);
            for (r, c) in self.coef.iter_mut().enumerate() {
                *c = self.wm_rev[r * n + beta];
            }
            gaxpy(col, &self.coef, &self.m_rev[beta..], n);
            if beta + nu < n {
                // + Hc[α+nu][β+nu] for α in β..n−nu (column β+nu from row β+nu on).
                let shifted = &right[(nu - 1) * n + beta + nu..nu * n];
                for (h, s) in col[..n - nu - beta].iter_mut().zip(shifted) {
                    *h += s;
                }
            }
        }
        // Move weight on the diagonal blocks, lower part (the mirror below sets the upper).
        let wdu = ModelSlices::of(&self.cached_model, &self.dims).wdu;
        for k in 0..t {
            for b in 0..nu {
                for a in b..nu {
                    self.h[(k * nu + b) * n + k * nu + a] += wdu[a * nu + b];
                }
            }
        }
        // Mirror the lower triangle into the upper one (exact symmetry).
        for col in 0..n {
            for row in 0..col {
                self.h[col * n + row] = self.h[row * n + col];
            }
        }
    }

    /// The cumulative-input rows `δU_t − δU_{−1} = Σ_{j ≤ t} ΔU_j` (model-independent; `a` is
    /// zero where this does not write).
    fn build_cumulative_rows(&mut self) {
        let Dims { nu, horizon: t, .. } = self.dims;
        let n = self.n;
        for s in 0..t {
            for l in 0..nu {
                let row = s * nu + l;
                for j in 0..=s {
                    self.a[row * n + j * nu + l] = 1.0;
                }
                self.row_len[row] = (s + 1) * nu;
            }
        }
    }

    /// The output rows: only their leading `(s + 1)·nu` entries, the rest of `a` stays zero.
    fn build_output_rows(&mut self) {
        let Dims {
            nu, ny, horizon: t, ..
        } = self.dims;
        let n = self.n;
        // Output rows: δY_{s+1} − free_s = Σ_{j ≤ s} G_{s−j} ΔU_j, one slice of m_rev each.
        let base = t * nu;
        for s in 0..t {
            let len = (s + 1) * nu;
            for r in 0..ny {
                let row = base + s * ny + r;
                self.a[row * n..row * n + len]
                    .copy_from_slice(&self.m_rev[r * n + n - len..(r + 1) * n]);
                self.row_len[row] = len;
            }
        }
    }

    /// Free response, hc, the constant, and all bounds.
    fn build_vectors(&mut self, p: &MpcProblem) {
        let Dims {
            nx,
            nu,
            ny,
            horizon: t,
        } = self.dims;
        let n = self.n;
        // The model (bit-identical to `p`: synchronised by every `update`).
        let ModelSlices { ad, bd, cd, wy, .. } = ModelSlices::of(&self.cached_model, &self.dims);
        // Free response: zero moves, δU stays δU_{−1}, so Bd δU_{−1} + e is one constant drive.
        self.drive.copy_from_slice(&p.e);
        gaxpy(&mut self.drive, &p.u_prev, bd, nx);
        self.x_cur.copy_from_slice(&p.x0);
        let mut constant = 0.0;
        for s in 0..t {
            self.x_next.copy_from_slice(&self.drive);
            gaxpy(&mut self.x_next, &self.x_cur, ad, nx);
            std::mem::swap(&mut self.x_cur, &mut self.x_next);
            for r in 0..ny {
                let y = dot(&cd[r * nx..(r + 1) * nx], &self.x_cur);
                self.free[s * ny + r] = y;
                self.free_err[s * ny + r] = y - p.dr[r];
            }
            let err = &self.free_err[s * ny..(s + 1) * ny];
            let w_err = &mut self.w_err[s * ny..(s + 1) * ny];
            w_err.fill(0.0);
            // Wy' err (Wy is symmetric to 1e-10; the transpose keeps hc = Γ'W̄'(free − R)):
            // Wy's rows are the columns of Wy'.
            gaxpy(w_err, err, wy, ny);
            constant += 0.5 * dot(err, w_err);
        }
        self.constant = constant;
        // hc = Γ' W̄' (free − R): per stage s, its ny output rows of A (length (s+1)·nu each)
        // weighted by Wy'(free_s − δr).
        self.g.fill(0.0);
        let base = t * nu;
        for s in 0..t {
            let len = (s + 1) * nu;
            gaxpy(
                &mut self.g[..len],
                &self.w_err[s * ny..(s + 1) * ny],
                &self.a[(base + s * ny) * n..],
                n,
            );
        }
        let free = p.free_moves();
        for s in 0..t {
            for c in 0..nu {
                let k = s * nu + c;
                // Move blocking: a blocked move is the equality 0 ≤ ΔU_s ≤ 0.
                (self.lb[k], self.ub[k]) = if s < free {
                    (p.du_min[c], p.du_max[c])
                } else {
                    (0.0, 0.0)
                };
                // Infinite bounds stay infinite (u_prev is finite).
                self.lba[k] = p.u_min[c] - p.u_prev[c];
                self.uba[k] = p.u_max[c] - p.u_prev[c];
            }
        }
        let base = t * nu;
        for s in 0..t {
            for r in 0..ny {
                let k = base + s * ny + r;
                self.lba[k] = p.y_min[r] - self.free[s * ny + r];
                self.uba[k] = p.y_max[r] - self.free[s * ny + r];
            }
        }
    }
}
