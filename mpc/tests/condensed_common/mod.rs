//! Helpers shared by the condensed-solver tests and benches, independent of the crate's own
//! discretisation and test-problem code (so that they check it rather than restate it): a
//! scaling-and-squaring Taylor matrix exponential for exact ZOH, the AFTI-16 problems of
//! `mpc.md` §2.3, a mass–spring chain, random MPC problems, naive condensing by simulating unit
//! moves, and the closed-loop step.

// Reference code indexes matrices explicitly: clearer than iterator chains here.
#![allow(non_snake_case, dead_code, clippy::needless_range_loop)]

use faer::Mat;
use gmpc_mpc::condensed::{ActiveSetSettings, Settings};
use gmpc_mpc::{MpcProblem, test_problems};

pub const INF: f64 = f64::INFINITY;

/// The two factorisations of the active-set solver's working set, as `range_form_from`: the
/// dense `J = L⁻ᵀQ` (the default below 64 variables) and the range-space `L⁻¹N = Q₁R`. The
/// robustness tests run in both.
pub const FORMS: [usize; 2] = [usize::MAX, 0];

/// The default condensed-solver settings with the working set factored in `form` (see
/// [`FORMS`]).
pub fn in_form(form: usize) -> Settings {
    Settings {
        active_set: ActiveSetSettings {
            range_form_from: form,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// SplitMix64, for deterministic random data.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

fn matmul(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), b.ncols(), |i, j| {
        (0..a.ncols()).map(|k| a[(i, k)] * b[(k, j)]).sum()
    })
}

/// e^M by scaling and squaring with a degree-20 Taylor polynomial (‖M/2^s‖∞ ≤ 1/2).
pub fn expm(m: &Mat<f64>) -> Mat<f64> {
    let n = m.nrows();
    let norm = (0..n)
        .map(|i| (0..n).map(|j| m[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut s = 0;
    while norm / f64::powi(2.0, s) > 0.5 {
        s += 1;
    }
    let scale = f64::powi(2.0, -s);
    let ms = Mat::from_fn(n, n, |i, j| m[(i, j)] * scale);
    let mut result = Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
    let mut term = result.clone();
    for k in 1..=20 {
        term = matmul(&term, &ms);
        let inv = 1.0 / k as f64;
        term = Mat::from_fn(n, n, |i, j| term[(i, j)] * inv);
        result = Mat::from_fn(n, n, |i, j| result[(i, j)] + term[(i, j)]);
    }
    for _ in 0..s {
        result = matmul(&result, &result);
    }
    result
}

/// Exact ZOH of (A, B) at sample time ts: the top blocks of e^{[[A, B], [0, 0]] ts}.
pub fn zoh(a: &Mat<f64>, b: &Mat<f64>, ts: f64) -> (Mat<f64>, Mat<f64>) {
    let (nx, nu) = (a.nrows(), b.ncols());
    let m = Mat::from_fn(nx + nu, nx + nu, |i, j| {
        if i >= nx {
            0.0
        } else if j < nx {
            a[(i, j)] * ts
        } else {
            b[(i, j - nx)] * ts
        }
    });
    let e = expm(&m);
    (
        Mat::from_fn(nx, nx, |i, j| e[(i, j)]),
        Mat::from_fn(nx, nu, |i, j| e[(i, nx + j)]),
    )
}

pub fn diag(d: &[f64]) -> Mat<f64> {
    Mat::from_fn(d.len(), d.len(), |i, j| if i == j { d[i] } else { 0.0 })
}

/// AFTI-16 of `mpc.md` §5.1 with the §2.3 settings (Wy = 10·I, WΔu = 0.1·I, |u| ≤ 25,
/// |α| ≤ 0.5, |θ| ≤ 100, no Δu bound, δr = (0, 10), x0 = 0, u₋₁ = 0: the crate's
/// `test_problems::afti16`), but discretised here by our own ZOH at Ts = 0.05, so that the
/// published check values also check the crate's discretisation independently.
pub fn afti16(horizon: usize) -> MpcProblem {
    let (a, b, _) = test_problems::afti16_continuous();
    let (Ad, Bd) = zoh(&a, &b, 0.05);
    MpcProblem {
        Ad,
        Bd,
        ..test_problems::afti16(horizon)
    }
}

/// [`afti16`] without any bound.
pub fn afti16_unconstrained(horizon: usize) -> MpcProblem {
    let mut p = afti16(horizon);
    p.u_min = vec![-INF; 2];
    p.u_max = vec![INF; 2];
    p.y_min = vec![-INF; 2];
    p.y_max = vec![INF; 2];
    p
}

/// M unit masses in a row, unit springs between neighbours and to the walls, damping 0.1;
/// forces between neighbours (nu = M − 1); Euler at Ts = 0.1; outputs = positions;
/// |u| ≤ 0.5, |Δu| ≤ 0.2, |p| ≤ 1; initial positions from the seed.
pub fn mass_spring(masses: usize, horizon: usize, seed: u64) -> MpcProblem {
    let (m, nx, nu) = (masses, 2 * masses, masses - 1);
    let ts = 0.1;
    let mut a = Mat::<f64>::zeros(nx, nx);
    for i in 0..m {
        a[(i, m + i)] = 1.0;
        a[(m + i, i)] = -2.0;
        if i > 0 {
            a[(m + i, i - 1)] = 1.0;
        }
        if i + 1 < m {
            a[(m + i, i + 1)] = 1.0;
        }
        a[(m + i, m + i)] = -0.1;
    }
    let mut b = Mat::<f64>::zeros(nx, nu);
    for j in 0..nu {
        b[(m + j, j)] = 1.0;
        b[(m + j + 1, j)] = -1.0;
    }
    let mut rng = Rng::new(seed);
    let x0: Vec<f64> = (0..nx)
        .map(|i| if i < m { rng.range(-0.8, 0.8) } else { 0.0 })
        .collect();
    MpcProblem {
        Ad: Mat::from_fn(nx, nx, |i, j| {
            (if i == j { 1.0 } else { 0.0 }) + ts * a[(i, j)]
        }),
        Bd: Mat::from_fn(nx, nu, |i, j| ts * b[(i, j)]),
        Cd: Mat::from_fn(m, nx, |i, j| if i == j { 1.0 } else { 0.0 }),
        e: vec![0.0; nx],
        horizon,
        Wy: diag(&vec![1.0; m]),
        Wdu: diag(&vec![0.1; nu]),
        x0,
        u_prev: vec![0.0; nu],
        dr: vec![0.0; m],
        du_min: vec![-0.2; nu],
        du_max: vec![0.2; nu],
        u_min: vec![-0.5; nu],
        u_max: vec![0.5; nu],
        y_min: vec![-1.0; m],
        y_max: vec![1.0; m],
        soft: None,
        control_horizon: None,
    }
}

/// A random MPC problem (spectral radius about `radius`), dense Wy, random finite bounds that
/// are loose enough to be feasible at z = 0 (x0 small), random reference and affine term.
pub fn random_problem(nx: usize, nu: usize, ny: usize, horizon: usize, seed: u64) -> MpcProblem {
    let mut rng = Rng::new(seed);
    let radius = rng.range(0.8, 1.15);
    let raw = Mat::from_fn(nx, nx, |_, _| rng.range(-1.0, 1.0));
    let scale = radius / (nx as f64).sqrt();
    let Ad = Mat::from_fn(nx, nx, |i, j| raw[(i, j)] * scale);
    let Bd = Mat::from_fn(nx, nu, |_, _| rng.range(-1.0, 1.0));
    let Cd = Mat::from_fn(ny, nx, |_, _| rng.range(-1.0, 1.0));
    let f = Mat::from_fn(ny, ny, |_, _| rng.range(-1.0, 1.0));
    let Wy = Mat::from_fn(ny, ny, |i, j| {
        (0..ny).map(|k| f[(i, k)] * f[(j, k)]).sum::<f64>() + if i == j { 0.5 } else { 0.0 }
    });
    let wdu: Vec<f64> = (0..nu).map(|_| rng.range(0.05, 1.0)).collect();
    MpcProblem {
        Ad,
        Bd,
        Cd,
        e: (0..nx).map(|_| rng.range(-0.05, 0.05)).collect(),
        horizon,
        Wy,
        Wdu: diag(&wdu),
        x0: (0..nx).map(|_| rng.range(-0.3, 0.3)).collect(),
        u_prev: (0..nu).map(|_| rng.range(-0.1, 0.1)).collect(),
        dr: (0..ny).map(|_| rng.range(-3.0, 3.0)).collect(),
        du_min: (0..nu).map(|_| -rng.range(0.2, 1.0)).collect(),
        du_max: (0..nu).map(|_| rng.range(0.2, 1.0)).collect(),
        u_min: (0..nu).map(|_| -rng.range(0.5, 2.0)).collect(),
        u_max: (0..nu).map(|_| rng.range(0.5, 2.0)).collect(),
        y_min: (0..ny).map(|_| -rng.range(1.0, 4.0)).collect(),
        y_max: (0..ny).map(|_| rng.range(1.0, 4.0)).collect(),
        soft: None,
        control_horizon: None,
    }
}

/// Stacked outputs δY_1..δY_T (T·ny) of the model for the move sequence du, by simulation.
pub fn simulate_outputs(p: &MpcProblem, du: &[f64]) -> Vec<f64> {
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let mut x = p.x0.clone();
    let mut u = p.u_prev.clone();
    let mut out = Vec::with_capacity(p.horizon * ny);
    for t in 0..p.horizon {
        for c in 0..nu {
            u[c] += du[t * nu + c];
        }
        x = (0..nx)
            .map(|i| {
                p.e[i]
                    + (0..nx).map(|k| p.Ad[(i, k)] * x[k]).sum::<f64>()
                    + (0..nu).map(|k| p.Bd[(i, k)] * u[k]).sum::<f64>()
            })
            .collect();
        for r in 0..ny {
            out.push((0..nx).map(|k| p.Cd[(r, k)] * x[k]).sum());
        }
    }
    out
}

/// Naive condensing by explicit simulation: Γ column j = response to a unit move j minus the
/// free response; Hc = Γ'W̄Γ + R̄ and hc = Γ'W̄(free − R) by dense products.
/// (Hc, hc, Γ, free response), dense row-major `Vec<Vec<_>>` for Hc and Γ.
pub type Naive = (Vec<Vec<f64>>, Vec<f64>, Vec<Vec<f64>>, Vec<f64>);

pub fn naive_condense(p: &MpcProblem) -> Naive {
    let (nu, ny, t) = (p.nu(), p.ny(), p.horizon);
    let n = t * nu;
    let free = simulate_outputs(p, &vec![0.0; n]);
    let mut gamma = vec![vec![0.0; n]; t * ny];
    for j in 0..n {
        let mut du = vec![0.0; n];
        du[j] = 1.0;
        let y = simulate_outputs(p, &du);
        for (row, (yi, fi)) in y.iter().zip(&free).enumerate() {
            gamma[row][j] = yi - fi;
        }
    }
    let wy = |row_a: usize, row_b: usize| -> f64 {
        if row_a / ny == row_b / ny {
            p.Wy[(row_a % ny, row_b % ny)]
        } else {
            0.0
        }
    };
    let rows = t * ny;
    let mut h = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for a in 0..rows {
                for b in 0..rows {
                    s += gamma[a][i] * wy(a, b) * gamma[b][j];
                }
            }
            if i / nu == j / nu {
                s += p.Wdu[(i % nu, j % nu)];
            }
            h[i][j] = s;
        }
    }
    let err: Vec<f64> = free
        .iter()
        .enumerate()
        .map(|(row, f)| f - p.dr[row % ny])
        .collect();
    let g = (0..n)
        .map(|i| {
            (0..rows)
                .map(|a| gamma[a][i] * (0..rows).map(|b| wy(a, b) * err[b]).sum::<f64>())
                .sum()
        })
        .collect();
    (h, g, gamma, free)
}

/// Solves the dense SPD system H x = b (Gaussian elimination with partial pivoting).
pub fn solve_dense(h: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = h
        .iter()
        .zip(b)
        .map(|(row, bi)| {
            let mut r = row.clone();
            r.push(*bi);
            r
        })
        .collect();
    for k in 0..n {
        let piv = (k..n)
            .max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs()))
            .unwrap();
        m.swap(k, piv);
        for i in k + 1..n {
            let f = m[i][k] / m[k][k];
            for c in k..=n {
                m[i][c] -= f * m[k][c];
            }
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|c| m[k][c] * x[c]).sum();
        x[k] = (m[k][n] - s) / m[k][k];
    }
    x
}

/// The next closed-loop sample (plant = model): apply du0, shift the state, keep everything else.
pub fn next_sample(p: &mut MpcProblem, du0: &[f64]) {
    let (nx, nu) = (p.nx(), p.nu());
    for c in 0..nu {
        p.u_prev[c] += du0[c];
    }
    let x: Vec<f64> = (0..nx)
        .map(|i| {
            p.e[i]
                + (0..nx).map(|k| p.Ad[(i, k)] * p.x0[k]).sum::<f64>()
                + (0..nu).map(|k| p.Bd[(i, k)] * p.u_prev[k]).sum::<f64>()
        })
        .collect();
    p.x0 = x;
}
