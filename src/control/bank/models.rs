//! The operating points of a `Linearisation := "named"` controller and the choice of the
//! nearest one at each sample.
//!
//! Each model is the controller's own linearisation at the plant point where its LINEARISE task
//! ran (a later run of the same task replaces it); this module only keeps those points'
//! differential states and picks, for a measured state x, among the models whose task has run
//! so far, the model m minimising the scaled distance
//!
//! ```text
//! d_m(x) = Σ_i ((x_i − x_i^m) / s_i)²,   s_i = max_m x_i^m − min_m x_i^m  (1 where that is 0)
//! ```
//!
//! i.e. each differential state is measured in units of how far the models' points are spread
//! along it, so that no state dominates by its units (a temperature in K against a
//! concentration in kmol/m³) and the choice does not change when a variable's unit does. A state
//! on which all points agree adds the same amount to every d_m, so its scale does not matter.
//! Ties go to the model named first. The spread is over the models available at the time, so
//! it changes when a model is added.

/// The models' points (flat, model-major) and the per-state scales.
pub struct ModelPoints {
    n: usize,
    points: Vec<f64>,
    present: Vec<bool>,
    scale: Vec<f64>,
}

impl ModelPoints {
    /// Room for `models` points of `n` differential states each.
    pub fn new(models: usize, n: usize) -> Self {
        Self {
            n,
            points: vec![0.0; models * n],
            present: vec![false; models],
            scale: vec![1.0; n],
        }
    }

    /// Stores (or replaces) model `m`'s point and updates the scales.
    pub fn set(&mut self, m: usize, x: &[f64]) {
        let n = self.n;
        self.points[m * n..(m + 1) * n].copy_from_slice(&x[..n]);
        self.present[m] = true;
        for i in 0..n {
            let (lo, hi) = self
                .present
                .iter()
                .enumerate()
                .filter(|&(_, &p)| p)
                .map(|(k, _)| self.points[k * n + i])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            let spread = hi - lo;
            self.scale[i] = if spread > 0.0 && spread.is_finite() {
                spread
            } else {
                1.0
            };
        }
    }

    /// The first model without a point yet.
    #[cfg(test)]
    pub fn missing(&self) -> Option<usize> {
        self.present.iter().position(|&p| !p)
    }

    /// The scale s_i of each state.
    #[cfg(test)]
    pub fn scales(&self) -> &[f64] {
        &self.scale
    }

    /// The scaled squared distance d_m(x) of the module doc.
    pub fn distance(&self, m: usize, x: &[f64]) -> f64 {
        let n = self.n;
        (0..n)
            .map(|i| ((x[i] - self.points[m * n + i]) / self.scale[i]).powi(2))
            .sum()
    }

    /// The nearest model to `x` among those with a point (`None` when none has one).
    pub fn nearest(&self, x: &[f64]) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for m in (0..self.present.len()).filter(|&m| self.present[m]) {
            let d = self.distance(m, x);
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((m, d));
            }
        }
        best.map(|(m, _)| m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_in_units_of_the_spread_of_the_points() {
        // States (concentration, temperature): the points differ by 0.4 and by 40 K.
        let mut p = ModelPoints::new(2, 2);
        assert_eq!(p.missing(), Some(0));
        assert_eq!(p.nearest(&[0.0, 0.0]), None);
        p.set(0, &[0.5, 350.0]);
        p.set(1, &[0.1, 390.0]);
        assert_eq!(p.missing(), None);
        assert!((p.scales()[0] - 0.4).abs() < 1e-15 && p.scales()[1] == 40.0);
        // 0.25 of the concentration spread from model 0 (0.75 from model 1) and 0.6 of the
        // temperature spread (0.4 from model 1): d0 = 0.25² + 0.6², d1 = 0.75² + 0.4².
        let x = [0.4, 374.0];
        assert!((p.distance(0, &x) - (0.25f64.powi(2) + 0.6f64.powi(2))).abs() < 1e-12);
        assert!((p.distance(1, &x) - (0.75f64.powi(2) + 0.4f64.powi(2))).abs() < 1e-12);
        assert_eq!(p.nearest(&x), Some(0));
        assert_eq!(p.nearest(&[0.2, 385.0]), Some(1));
    }

    #[test]
    fn equal_coordinates_keep_unit_scale_and_ties_go_to_the_first() {
        let mut p = ModelPoints::new(2, 2);
        p.set(0, &[1.0, 5.0]);
        p.set(1, &[3.0, 5.0]);
        assert_eq!(p.scales(), &[2.0, 1.0]);
        assert_eq!(p.nearest(&[2.0, 7.0]), Some(0));
    }
}
