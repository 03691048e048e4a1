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

use super::active_set::{QpData, dot};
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
    /// Markov blocks G_k = Cd S_k, k = 0..T−1 (each ny×nu, row-major).
    markov: Vec<f64>,
    /// Wy G_k (each ny×nu, row-major).
    w_markov: Vec<f64>,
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
    /// The model data the matrices were built from (Ad, Bd, Cd, Wy, WΔu, flattened).
    cached_model: Vec<f64>,
    built: bool,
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
        Self {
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
            markov: vec![0.0; t * ny * nu],
            w_markov: vec![0.0; t * ny * nu],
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
        }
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
        let rebuilt = if !self.built || self.model_changed(p) {
            self.store_model(p);
            self.build_matrices(p);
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
        let (ad, rest) = self.cached_model.split_at(nx * nx);
        let (bd, rest) = rest.split_at(nx * nu);
        let (cd, rest) = rest.split_at(ny * nx);
        let (wy, wdu) = rest.split_at(ny * ny);
        self.x_cur.copy_from_slice(&p.x0);
        self.u_cur.copy_from_slice(&p.u_prev);
        let mut j = 0.0;
        for s in 0..t {
            let step = &z[s * nu..(s + 1) * nu];
            for (u, d) in self.u_cur.iter_mut().zip(step) {
                *u += d;
            }
            for i in 0..nx {
                self.x_next[i] = p.e[i]
                    + dot(&ad[i * nx..(i + 1) * nx], &self.x_cur)
                    + dot(&bd[i * nu..(i + 1) * nu], &self.u_cur);
            }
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

    fn model_entries(p: &MpcProblem) -> impl Iterator<Item = f64> + '_ {
        fn mat(m: &faer::Mat<f64>) -> impl Iterator<Item = f64> + '_ {
            let (r, c) = (m.nrows(), m.ncols());
            (0..r * c).map(move |k| m[(k / c, k % c)])
        }
        mat(&p.Ad)
            .chain(mat(&p.Bd))
            .chain(mat(&p.Cd))
            .chain(mat(&p.Wy))
            .chain(mat(&p.Wdu))
    }

    fn model_changed(&self, p: &MpcProblem) -> bool {
        Self::model_entries(p)
            .zip(&self.cached_model)
            .any(|(new, old)| new.to_bits() != old.to_bits())
    }

    fn store_model(&mut self, p: &MpcProblem) {
        for (slot, v) in self.cached_model.iter_mut().zip(Self::model_entries(p)) {
            *slot = v;
        }
    }

    /// Markov blocks, Hessian, constraint rows.
    fn build_matrices(&mut self, p: &MpcProblem) {
        let Dims {
            nx,
            nu,
            ny,
            horizon: t,
        } = self.dims;
        let blk = ny * nu;
        // S_0 = Bd; S_k = Ad S_{k−1} + Bd; G_k = Cd S_k; WG_k = Wy G_k.
        for i in 0..nx {
            for c in 0..nu {
                self.s_cur[i * nu + c] = p.Bd[(i, c)];
            }
        }
        for k in 0..t {
            if k > 0 {
                for i in 0..nx {
                    for c in 0..nu {
                        let mut s = p.Bd[(i, c)];
                        for l in 0..nx {
                            s += p.Ad[(i, l)] * self.s_cur[l * nu + c];
                        }
                        self.s_next[i * nu + c] = s;
                    }
                }
                std::mem::swap(&mut self.s_cur, &mut self.s_next);
            }
            let gk = &mut self.markov[k * blk..(k + 1) * blk];
            for r in 0..ny {
                for c in 0..nu {
                    let mut s = 0.0;
                    for l in 0..nx {
                        s += p.Cd[(r, l)] * self.s_cur[l * nu + c];
                    }
                    gk[r * nu + c] = s;
                }
            }
            for r in 0..ny {
                for c in 0..nu {
                    let mut s = 0.0;
                    for l in 0..ny {
                        s += p.Wy[(r, l)] * self.markov[k * blk + l * nu + c];
                    }
                    self.w_markov[k * blk + r * nu + c] = s;
                }
            }
        }
        self.build_hessian(p);
        self.build_rows();
    }

    /// Hc block (i, j), i ≥ j: `K(i,j) = K(i+1,j+1) + G_{T−1−i}' Wy G_{T−1−j}`, plus WΔu on the
    /// diagonal. Processed from the last block row up, so K(i+1, j+1) is already in place.
    fn build_hessian(&mut self, p: &MpcProblem) {
        let Dims {
            nu, ny, horizon: t, ..
        } = self.dims;
        let n = self.n;
        let blk = ny * nu;
        for i in (0..t).rev() {
            for j in 0..=i {
                let ga = &self.markov[(t - 1 - i) * blk..(t - i) * blk];
                let wgb = &self.w_markov[(t - 1 - j) * blk..(t - j) * blk];
                for a in 0..nu {
                    for b in 0..nu {
                        let mut s = 0.0;
                        for r in 0..ny {
                            s += ga[r * nu + a] * wgb[r * nu + b];
                        }
                        if i + 1 < t {
                            // K(i+1, j+1): row (i+1)nu+a, column (j+1)nu+b (lower triangle).
                            s += self.h[((j + 1) * nu + b) * n + (i + 1) * nu + a];
                        }
                        self.h[(j * nu + b) * n + i * nu + a] = s;
                    }
                }
            }
        }
        // Move weight on the diagonal blocks (after the recursion, which must not see it).
        for k in 0..t {
            for a in 0..nu {
                for b in 0..nu {
                    self.h[(k * nu + b) * n + k * nu + a] += p.Wdu[(a, b)];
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

    fn build_rows(&mut self) {
        let Dims {
            nu, ny, horizon: t, ..
        } = self.dims;
        let n = self.n;
        let blk = ny * nu;
        self.a.fill(0.0);
        // Cumulative-input rows: δU_t − δU_{−1} = Σ_{j ≤ t} ΔU_j.
        for s in 0..t {
            for l in 0..nu {
                let row = s * nu + l;
                for j in 0..=s {
                    self.a[row * n + j * nu + l] = 1.0;
                }
                self.row_len[row] = (s + 1) * nu;
            }
        }
        // Output rows: δY_{s+1} − free_s = Σ_{j ≤ s} G_{s−j} ΔU_j.
        let base = t * nu;
        for s in 0..t {
            for r in 0..ny {
                let row = base + s * ny + r;
                for j in 0..=s {
                    let gk = &self.markov[(s - j) * blk..(s - j + 1) * blk];
                    for c in 0..nu {
                        self.a[row * n + j * nu + c] = gk[r * nu + c];
                    }
                }
                self.row_len[row] = (s + 1) * nu;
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
        let blk = ny * nu;
        // The model as flat row-major slices (bit-identical to `p`: stored on every rebuild).
        let (ad, rest) = self.cached_model.split_at(nx * nx);
        let (bd, rest) = rest.split_at(nx * nu);
        let (cd, rest) = rest.split_at(ny * nx);
        let wy = &rest[..ny * ny];
        // Free response: zero moves, δU stays δU_{−1}, so Bd δU_{−1} + e is one constant drive.
        for i in 0..nx {
            self.drive[i] = p.e[i] + dot(&bd[i * nu..(i + 1) * nu], &p.u_prev);
        }
        self.x_cur.copy_from_slice(&p.x0);
        let mut constant = 0.0;
        for s in 0..t {
            for i in 0..nx {
                self.x_next[i] = self.drive[i] + dot(&ad[i * nx..(i + 1) * nx], &self.x_cur);
            }
            std::mem::swap(&mut self.x_cur, &mut self.x_next);
            for r in 0..ny {
                let y = dot(&cd[r * nx..(r + 1) * nx], &self.x_cur);
                self.free[s * ny + r] = y;
                self.free_err[s * ny + r] = y - p.dr[r];
            }
            let err = &self.free_err[s * ny..(s + 1) * ny];
            for (r, er) in err.iter().enumerate() {
                constant += 0.5 * er * dot(&wy[r * ny..(r + 1) * ny], err);
            }
        }
        self.constant = constant;
        // hc_j = Σ_{s ≥ j} (Wy G_{s−j})' (free_s − δr), as axpys over the block rows.
        self.g.fill(0.0);
        for j in 0..t {
            let gj = &mut self.g[j * nu..(j + 1) * nu];
            for s in j..t {
                let wg = &self.w_markov[(s - j) * blk..(s - j + 1) * blk];
                let err = &self.free_err[s * ny..(s + 1) * ny];
                for (r, e) in err.iter().enumerate() {
                    for (gc, w) in gj.iter_mut().zip(&wg[r * nu..(r + 1) * nu]) {
                        *gc += w * e;
                    }
                }
            }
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
