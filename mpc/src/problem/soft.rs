//! Soft output bounds (`mpc.md` §1, last paragraph; §2.2 "Infeasibility and softening").
//!
//! Why: hard output bounds can be infeasible (a disturbance pushes the plant where no input
//! sequence can keep every predicted output inside its box), and a controller must still apply a
//! move. Softening gives each softened output, at every stage, one slack `s ≥ 0` that relaxes
//! both of its bounds, `y_min − s ≤ δY ≤ y_max + s`, and adds `l1·s + ½·quadratic·s²` to the cost
//! (MATLAB's ECR scheme). The ℓ1 term is *exact*: when `l1` exceeds the largest optimal
//! multiplier of the hard bounds, a feasible hard problem has the hard solution with `s = 0`; the
//! small quadratic keeps the QP strictly convex (the dual active set needs a definite Hessian).
//!
//! One slack serves both bounds of an output because at most one of them can be violated.

use super::MpcError;

/// Slack above which a solution counts as relaxed (status `Relaxed`, not `Solved`).
pub const RELAXED_TOLERANCE: f64 = 1e-8;

/// Per-output softening weights (ny each). Output `i` is soft when `l1[i] > 0` or
/// `quadratic[i] > 0`, and then needs `quadratic[i] > 0`; with both zero it stays hard.
#[derive(Clone, Debug, PartialEq)]
pub struct SoftOutputs {
    /// Exact-penalty weight on the slack (choose it above the largest bound multiplier).
    pub l1: Vec<f64>,
    /// Small quadratic weight on the slack (> 0 for a soft output).
    pub quadratic: Vec<f64>,
}

impl SoftOutputs {
    /// The same weights on all `ny` outputs.
    pub fn uniform(ny: usize, l1: f64, quadratic: f64) -> Self {
        Self {
            l1: vec![l1; ny],
            quadratic: vec![quadratic; ny],
        }
    }

    /// Whether output `i` is softened.
    pub fn is_soft(&self, i: usize) -> bool {
        self.l1[i] > 0.0 || self.quadratic[i] > 0.0
    }

    /// The softened outputs, in increasing order.
    pub fn soft_outputs(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.l1.len()).filter(|&i| self.is_soft(i))
    }

    /// Sizes (ny each), finite non-negative weights, and `quadratic > 0` on every soft output.
    pub fn validate(&self, ny: usize) -> Result<(), MpcError> {
        for (field, v) in [("soft.l1", &self.l1), ("soft.quadratic", &self.quadratic)] {
            if v.len() != ny {
                return Err(MpcError::Dimension {
                    field,
                    expected: ny.to_string(),
                    found: v.len().to_string(),
                });
            }
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(MpcError::NonFinite { field, index });
            }
            if let Some(i) = v.iter().position(|&x| x < 0.0) {
                return Err(MpcError::Invalid {
                    field,
                    reason: format!("entry {i} is negative ({})", v[i]),
                });
            }
        }
        if let Some(i) = (0..ny).find(|&i| self.is_soft(i) && self.quadratic[i] == 0.0) {
            return Err(MpcError::Invalid {
                field: "soft.quadratic",
                reason: format!(
                    "entry {i} must be positive on a softened output (l1[{i}] = {} > 0)",
                    self.l1[i]
                ),
            });
        }
        Ok(())
    }
}
