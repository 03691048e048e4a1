//! The matrix exponential and the exact zero-order hold in workspaces built once, so that a
//! controller re-discretising every sample does not allocate; [`super::expm`] and
//! [`super::discretize`] use the same code with a workspace of their own.
//!
//! Scaling and squaring with the [6/6] Padé approximant of the parent module's doc, on flat
//! column-major buffers with an LU with partial pivoting for the Padé quotient.

#![allow(non_snake_case)]

use faer::{Mat, MatRef};

/// Buffers for the exponential of one n×n matrix.
#[derive(Clone, Debug)]
pub(crate) struct ExpmWorkspace {
    n: usize,
    /// The argument (column-major), overwritten by the scaled matrix.
    pub(crate) x: Vec<f64>,
    power: Vec<f64>,
    next: Vec<f64>,
    /// The result `e^x` (column-major) after [`ExpmWorkspace::exponentiate`].
    pub(crate) num: Vec<f64>,
    den: Vec<f64>,
    pivots: Vec<usize>,
}

/// Buffers for one model size: `e^M` of the augmented `M = Ts·[[A, B, f], [0, 0, 0]]`
/// ((nx+nu+1)², B the manipulated columns, f the affine drift), whose top block row is
/// `[Ad, Bd, e]`.
#[derive(Clone, Debug)]
pub struct ZohWorkspace {
    nx: usize,
    nu: usize,
    expm: ExpmWorkspace,
}

impl ZohWorkspace {
    /// A workspace for `nx` states and `nu` (manipulated) inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        Self {
            nx,
            nu,
            expm: ExpmWorkspace::new(nx + nu + 1),
        }
    }

    /// Whether the workspace was built for `nx` states and `nu` inputs.
    pub fn fits(&self, nx: usize, nu: usize) -> bool {
        self.nx == nx && self.nu == nu
    }

    /// Discretises `x' = A x + B u + f` (B: the first `nu` columns) held over `ts`; the
    /// result is read by [`ZohWorkspace::write`]. Returns false when an input entry or the
    /// result is not finite; with finite data the Padé denominator is regular, as the scaled
    /// matrix has norm ≤ ½.
    pub fn discretise(
        &mut self,
        A: MatRef<'_, f64>,
        B: MatRef<'_, f64>,
        f: &[f64],
        ts: f64,
    ) -> bool {
        let (nx, nu, n) = (self.nx, self.nu, self.expm.n);
        let finite = (0..nx).all(|i| {
            f[i].is_finite()
                && (0..nx).all(|j| A[(i, j)].is_finite())
                && (0..nu).all(|j| B[(i, j)].is_finite())
        });
        if !(finite && ts.is_finite()) {
            return false;
        }
        let x = &mut self.expm.x;
        x.fill(0.0);
        for j in 0..n {
            for i in 0..nx {
                x[j * n + i] = ts
                    * if j < nx {
                        A[(i, j)]
                    } else if j < nx + nu {
                        B[(i, j - nx)]
                    } else {
                        f[i]
                    };
            }
        }
        self.expm.exponentiate();
        self.expm.num.iter().all(|v| v.is_finite())
    }

    /// The last [`ZohWorkspace::discretise`]'s `Ad`, `Bd` and `e`.
    pub fn write(&self, Ad: &mut Mat<f64>, Bd: &mut Mat<f64>, e: &mut [f64]) {
        let (nx, nu, n) = (self.nx, self.nu, self.expm.n);
        let E = &self.expm.num;
        for i in 0..nx {
            for j in 0..nx {
                Ad[(i, j)] = E[j * n + i];
            }
            for j in 0..nu {
                Bd[(i, j)] = E[(nx + j) * n + i];
            }
            e[i] = E[(nx + nu) * n + i];
        }
    }
}

impl ExpmWorkspace {
    pub(crate) fn new(n: usize) -> Self {
        let buf = || vec![0.0; n * n];
        Self {
            n,
            x: buf(),
            power: buf(),
            next: buf(),
            num: buf(),
            den: buf(),
            pivots: vec![0; n],
        }
    }

    /// `e^X` of `self.x` into `self.num` (X is overwritten by the scaled matrix).
    pub(crate) fn exponentiate(&mut self) {
        let n = self.n;
        let norm1 = (0..n)
            .map(|j| {
                self.x[j * n..(j + 1) * n]
                    .iter()
                    .map(|v| v.abs())
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        // Smallest s ≥ 0 with ‖X‖₁ / 2^s ≤ ½.
        let mut s = 0i32;
        while norm1 / 2f64.powi(s) > 0.5 {
            s += 1;
        }
        let scale = 2f64.powi(-s);
        self.x.iter_mut().for_each(|v| *v *= scale);
        // Padé [q/q]: c_k = (2q−k)! q! / ((2q)! k! (q−k)!), q = 6; N = Σ c_k X^k, D = Σ (−1)^k c_k X^k.
        let q = 6usize;
        let mut c = 1.0;
        set_identity(&mut self.num, n);
        set_identity(&mut self.den, n);
        set_identity(&mut self.power, n);
        for k in 1..=q {
            c *= (q - k + 1) as f64 / (k as f64 * (2 * q - k + 1) as f64);
            multiply(&self.x, &self.power, &mut self.next, n);
            std::mem::swap(&mut self.power, &mut self.next);
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            for ((nv, dv), pv) in self.num.iter_mut().zip(&mut self.den).zip(&self.power) {
                *nv += c * pv;
                *dv += sign * c * pv;
            }
        }
        // num ← D⁻¹ N.
        lu_in_place(&mut self.den, &mut self.pivots, n);
        lu_solve_columns(&self.den, &self.pivots, &mut self.num, n);
        for _ in 0..s {
            multiply(&self.num, &self.num, &mut self.next, n);
            std::mem::swap(&mut self.num, &mut self.next);
        }
    }
}

fn set_identity(m: &mut [f64], n: usize) {
    m.fill(0.0);
    for i in 0..n {
        m[i * n + i] = 1.0;
    }
}

/// `out = a · b` (column-major n×n).
fn multiply(a: &[f64], b: &[f64], out: &mut [f64], n: usize) {
    out.fill(0.0);
    for j in 0..n {
        for k in 0..n {
            let bkj = b[j * n + k];
            if bkj != 0.0 {
                let col = &a[k * n..(k + 1) * n];
                for (o, &aik) in out[j * n..(j + 1) * n].iter_mut().zip(col) {
                    *o += aik * bkj;
                }
            }
        }
    }
}

/// LU with partial pivoting of the column-major `a` in place (row swaps in `piv`).
fn lu_in_place(a: &mut [f64], piv: &mut [usize], n: usize) {
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| a[k * n + i].abs().total_cmp(&a[k * n + j].abs()))
            .unwrap_or(k);
        piv[k] = p;
        if p != k {
            for j in 0..n {
                a.swap(j * n + k, j * n + p);
            }
        }
        let d = a[k * n + k];
        if d == 0.0 {
            continue;
        }
        for i in k + 1..n {
            a[k * n + i] /= d;
        }
        for j in k + 1..n {
            let akj = a[j * n + k];
            if akj != 0.0 {
                for i in k + 1..n {
                    a[j * n + i] -= a[k * n + i] * akj;
                }
            }
        }
    }
}

/// Solves `LU X = P B` for every column of `b` in place.
fn lu_solve_columns(lu: &[f64], piv: &[usize], b: &mut [f64], n: usize) {
    for j in 0..n {
        let col = &mut b[j * n..(j + 1) * n];
        for (k, &p) in piv.iter().enumerate() {
            col.swap(k, p);
        }
        for k in 0..n {
            let v = col[k];
            for i in k + 1..n {
                col[i] -= lu[k * n + i] * v;
            }
        }
        for k in (0..n).rev() {
            col[k] /= lu[k * n + k];
            let v = col[k];
            for i in 0..k {
                col[i] -= lu[k * n + i] * v;
            }
        }
    }
}
