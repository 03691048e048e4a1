//! Bratu's problem as an algebraic chain: one strongly connected block of `n` unknowns with a
//! tridiagonal Jacobian (faer's sparse LU above the dense limit). Shared by the allocation
//! test (`tests/init_no_alloc.rs`) and the initialisation bench (`benches/init.rs`).

use gmpc_runtime::SemiExplicitDae;

/// `u'' + λ e^u = 0` on (0, 1), `u(0) = u(1) = 0`, central differences on `n` interior points:
/// `2 u_i − u_{i−1} − u_{i+1} − h² λ e^{u_i} = 0`.
pub struct Bratu {
    pub n: usize,
    pub lambda: f64,
}

impl Bratu {
    fn h2(&self) -> f64 {
        (1.0 / (self.n + 1) as f64).powi(2)
    }
}

impl SemiExplicitDae for Bratu {
    fn n_differential(&self) -> usize {
        0
    }
    fn n_algebraic(&self) -> usize {
        self.n
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], r: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let left = if i > 0 { y[i - 1] } else { 0.0 };
            let right = if i + 1 < n { y[i + 1] } else { 0.0 };
            r[i] = 2.0 * y[i] - left - right - self.h2() * self.lambda * y[i].exp();
        }
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        let mut p = Vec::new();
        for i in 0..self.n {
            if i > 0 {
                p.push((i, i - 1));
            }
            p.push((i, i));
            if i + 1 < self.n {
                p.push((i, i + 1));
            }
        }
        p
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        let mut k = 0;
        for (i, yi) in y.iter().enumerate() {
            if i > 0 {
                v[k] = -1.0;
                k += 1;
            }
            v[k] = 2.0 - self.h2() * self.lambda * yi.exp();
            k += 1;
            if i + 1 < self.n {
                v[k] = -1.0;
                k += 1;
            }
        }
    }
}
