//! The condensed QP with soft output bounds: the hard [`CondensedQp`] extended by one slack
//! column per softened output per stage (`mpc.md` §2.2 "Infeasibility and softening").
//!
//! Variables `[z; s]`, `s` stage-major over the softened outputs. Hessian `blkdiag(Hc, diag(q))`,
//! linear term `[hc; l1]`, bounds `s ≥ 0`. Rows: the cumulative-input rows unchanged; a hard
//! output row unchanged; a soft output row becomes two one-sided rows, `Γz − s ≤ y_max − free`
//! and `Γz + s ≥ y_min − free`. The layout depends only on the dimensions and on which outputs
//! are soft, so warm-start working sets stay valid from sample to sample. Nothing allocates
//! after [`SoftCondensedQp::new`].

use super::active_set::QpData;
use super::condense::CondensedQp;
use crate::MpcProblem;
use crate::problem::SoftOutputs;

/// The softened QP's data, rebuilt in place from a [`CondensedQp`].
#[derive(Clone, Debug)]
pub struct SoftCondensedQp {
    /// Number of variables: moves then slacks.
    pub n: usize,
    /// Number of general rows.
    pub m: usize,
    /// Number of moves (the hard QP's n).
    n_moves: usize,
    /// The softened outputs (indices into 0..ny).
    soft: Vec<usize>,
    /// For each output, its position in `soft` (`usize::MAX` when hard).
    slot: Vec<usize>,
    h: Vec<f64>,
    g: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    a: Vec<f64>,
    lba: Vec<f64>,
    uba: Vec<f64>,
    row_len: Vec<usize>,
}

impl SoftCondensedQp {
    /// A workspace for `p`'s dimensions and the softening pattern of `soft` (ny entries).
    pub fn new(qp: &CondensedQp, p: &MpcProblem, soft: &SoftOutputs) -> Self {
        let soft: Vec<usize> = soft.soft_outputs().collect();
        let ny = p.ny();
        let mut slot = vec![usize::MAX; ny];
        for (k, &i) in soft.iter().enumerate() {
            slot[i] = k;
        }
        let n = qp.n + p.horizon * soft.len();
        let m = qp.m + p.horizon * soft.len();
        Self {
            n,
            m,
            n_moves: qp.n,
            soft,
            slot,
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            lb: vec![0.0; n],
            ub: vec![f64::INFINITY; n],
            a: vec![0.0; m * n],
            lba: vec![0.0; m],
            uba: vec![0.0; m],
            row_len: vec![0; m],
        }
    }

    /// Whether `p` has the softening pattern this workspace was built for.
    pub fn fits(&self, p: &MpcProblem) -> bool {
        p.soft.as_ref().is_some_and(|s| {
            s.l1.len() == self.slot.len()
                && (0..self.slot.len()).all(|i| s.is_soft(i) == (self.slot[i] != usize::MAX))
        })
    }

    /// Rebuilds the vectors (always) and the matrices (when `matrices_changed`) from the hard
    /// `qp`, which [`CondensedQp::update`] has just refreshed for `p`, with the weights `soft`
    /// (of the pattern [`SoftCondensedQp::fits`] checked).
    pub fn update(
        &mut self,
        qp: &CondensedQp,
        p: &MpcProblem,
        soft: &SoftOutputs,
        matrices_changed: bool,
    ) {
        let (nz, n, ns) = (self.n_moves, self.n, self.soft.len());
        let (ny, horizon) = (p.ny(), p.horizon);
        let n_in = qp.m - horizon * ny; // cumulative-input rows
        if matrices_changed {
            self.h.fill(0.0);
            for col in 0..nz {
                self.h[col * n..col * n + nz].copy_from_slice(&qp.h[col * nz..(col + 1) * nz]);
            }
            for t in 0..horizon {
                for (k, &i) in self.soft.iter().enumerate() {
                    let c = nz + t * ns + k;
                    self.h[c * n + c] = soft.quadratic[i];
                }
            }
            self.a.fill(0.0);
            let mut row = 0;
            for r in 0..qp.m {
                let src = &qp.a[r * nz..(r + 1) * nz];
                let slack = Self::slack_of(r, n_in, ny, ns, &self.slot, nz);
                let copies = if slack.is_some() { 2 } else { 1 };
                for copy in 0..copies {
                    self.a[row * n..row * n + nz].copy_from_slice(src);
                    self.row_len[row] = qp.row_len[r];
                    if let Some(c) = slack {
                        // copy 0: Γz − s ≤ ub;  copy 1: Γz + s ≥ lb.
                        self.a[row * n + c] = if copy == 0 { -1.0 } else { 1.0 };
                        self.row_len[row] = c + 1;
                    }
                    row += 1;
                }
            }
            debug_assert_eq!(row, self.m);
        }
        self.g[..nz].copy_from_slice(&qp.g);
        self.lb[..nz].copy_from_slice(&qp.lb);
        self.ub[..nz].copy_from_slice(&qp.ub);
        for t in 0..horizon {
            for (k, &i) in self.soft.iter().enumerate() {
                let c = nz + t * ns + k;
                self.g[c] = soft.l1[i];
                self.lb[c] = 0.0;
                self.ub[c] = f64::INFINITY;
            }
        }
        let mut row = 0;
        for r in 0..qp.m {
            if Self::slack_of(r, n_in, ny, ns, &self.slot, nz).is_some() {
                self.lba[row] = f64::NEG_INFINITY;
                self.uba[row] = qp.uba[r];
                self.lba[row + 1] = qp.lba[r];
                self.uba[row + 1] = f64::INFINITY;
                row += 2;
            } else {
                self.lba[row] = qp.lba[r];
                self.uba[row] = qp.uba[r];
                row += 1;
            }
        }
    }

    /// The slack column of hard row `r`, if it is a softened output row.
    fn slack_of(
        r: usize,
        n_in: usize,
        ny: usize,
        ns: usize,
        slot: &[usize],
        nz: usize,
    ) -> Option<usize> {
        if r < n_in {
            return None;
        }
        let (t, i) = ((r - n_in) / ny, (r - n_in) % ny);
        (slot[i] != usize::MAX).then(|| nz + t * ns + slot[i])
    }

    /// The QP as the active-set solver takes it.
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

    /// The largest slack in the solution `x = [z; s]` (the largest output-bound violation).
    pub fn max_slack(&self, x: &[f64]) -> f64 {
        x[self.n_moves..].iter().fold(0.0, |m, &s| m.max(s))
    }
}
