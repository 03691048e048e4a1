//! The condensed QP with soft output bounds: the hard [`CondensedQp`] extended by one slack
//! column per softened output per stage (`mpc.md` §2.2 "Infeasibility and softening").
//!
//! Variables `[z; s]`, `s` stage-major over the softened outputs. Hessian `blkdiag(Hc, diag(q))`,
//! linear term `[hc; l1]`, bounds `s ≥ 0`. Rows: the cumulative-input rows unchanged; a hard
//! output row unchanged; a soft output row becomes two one-sided rows, `Γz − s ≤ y_max − free`
//! and `Γz + s ≥ y_min − free`; any rows after the output rows (the move rows of the
//! pre-stabilised basis, [`SoftCondensedQp::over_stabilised`]) unchanged. The base QP is the
//! open-loop [`CondensedQp`] (z = the moves) or the [`StabilisedQp`] (z = v, the deviation
//! from the LQR feedback); both put T·ny output rows after T·nu cumulative-input rows. The layout depends only on the dimensions and on which outputs
//! are soft, so warm-start working sets stay valid from sample to sample. Nothing allocates
//! after [`SoftCondensedQp::new`].

use super::active_set::QpData;
use super::condense::CondensedQp;
use super::prestabilised::StabilisedQp;
use crate::MpcProblem;
use crate::problem::SoftOutputs;

/// The softened QP's data, rebuilt in place from a [`CondensedQp`].
#[derive(Clone, Debug)]
pub struct SoftCondensedQp {
    /// Number of variables: moves then slacks.
    pub n: usize,
    /// Number of general rows.
    pub m: usize,
    /// Number of base variables (the hard QP's n).
    n_moves: usize,
    /// Number of base rows (the hard QP's m).
    m_base: usize,
    /// First output row of the base QP (after the T·nu cumulative-input rows).
    out_start: usize,
    /// Number of output rows T·ny of the base QP.
    out_rows: usize,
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
    /// A workspace over the open-loop `qp` for `p`'s dimensions and the softening pattern of
    /// `soft` (ny entries).
    pub fn new(qp: &CondensedQp, p: &MpcProblem, soft: &SoftOutputs) -> Self {
        Self::with_layout(qp.n, qp.m, p, soft)
    }

    /// A workspace over the pre-stabilised `sqp` (variables `[v; s]`), as [`Self::new`].
    pub fn over_stabilised(sqp: &StabilisedQp, p: &MpcProblem, soft: &SoftOutputs) -> Self {
        Self::with_layout(sqp.n, sqp.m, p, soft)
    }

    fn with_layout(n_base: usize, m_base: usize, p: &MpcProblem, soft: &SoftOutputs) -> Self {
        let soft: Vec<usize> = soft.soft_outputs().collect();
        let ny = p.ny();
        let mut slot = vec![usize::MAX; ny];
        for (k, &i) in soft.iter().enumerate() {
            slot[i] = k;
        }
        let n = n_base + p.horizon * soft.len();
        let m = m_base + p.horizon * soft.len();
        Self {
            n,
            m,
            n_moves: n_base,
            m_base,
            out_start: p.horizon * p.nu(),
            out_rows: p.horizon * ny,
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
    /// QP `qp` (the base this workspace was built over), which has just been refreshed for `p`,
    /// with the weights `soft` (of the pattern [`SoftCondensedQp::fits`] checked).
    pub fn update(
        &mut self,
        qp: &QpData<'_>,
        p: &MpcProblem,
        soft: &SoftOutputs,
        matrices_changed: bool,
    ) {
        let (nz, n, ns) = (self.n_moves, self.n, self.soft.len());
        let (ny, horizon) = (p.ny(), p.horizon);
        let (m_base, out_start, out_rows) = (self.m_base, self.out_start, self.out_rows);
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
            for r in 0..m_base {
                let src = &qp.a[r * nz..(r + 1) * nz];
                let slack = self.slack_of(r, ny, ns, nz);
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
        debug_assert!(out_start + out_rows <= m_base);
        self.g[..nz].copy_from_slice(qp.g);
        self.lb[..nz].copy_from_slice(qp.lb);
        self.ub[..nz].copy_from_slice(qp.ub);
        for t in 0..horizon {
            for (k, &i) in self.soft.iter().enumerate() {
                let c = nz + t * ns + k;
                self.g[c] = soft.l1[i];
                self.lb[c] = 0.0;
                self.ub[c] = f64::INFINITY;
            }
        }
        let mut row = 0;
        for r in 0..m_base {
            if self.slack_of(r, ny, ns, nz).is_some() {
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
    fn slack_of(&self, r: usize, ny: usize, ns: usize, nz: usize) -> Option<usize> {
        if r < self.out_start || r >= self.out_start + self.out_rows {
            return None;
        }
        let k = r - self.out_start;
        let (t, i) = (k / ny, k % ny);
        (self.slot[i] != usize::MAX).then(|| nz + t * ns + self.slot[i])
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
