//! Benchmark and test problems shared by every solver's tests and benches (`mpc.md` §2.3, §5):
//! the AFTI-16 aircraft (published data, unstable, ill-conditioned), a double integrator, a
//! mass–spring chain of M masses, random stable/unstable systems from a seeded RNG, and a
//! closed-loop helper that applies a first move and produces the next sample's problem.
//!
//! Everything is deterministic (no global RNG): the same seed gives bit-identical problems.

#![allow(non_snake_case)]

use crate::MpcProblem;
use crate::discretize::{Discretization, discretize};
use faer::Mat;

const INF: f64 = f64::INFINITY;

/// A small deterministic RNG (SplitMix64), so the crate needs no `rand` dependency.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// The AFTI-16 continuous model (A, B, C) of `mpc.md` §5.1 (4 states, 2 inputs, 2 outputs).
pub fn afti16_continuous() -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let a = [
        [-0.0151, -60.5651, 0.0, -32.174],
        [-0.0001, -1.3411, 0.9929, 0.0],
        [0.00018, 43.2541, -0.86939, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let b = [
        [-2.516, -13.136],
        [-0.1689, -0.2514],
        [-17.251, -1.5766],
        [0.0, 0.0],
    ];
    let c = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    (
        Mat::from_fn(4, 4, |i, j| a[i][j]),
        Mat::from_fn(4, 2, |i, j| b[i][j]),
        Mat::from_fn(2, 4, |i, j| c[i][j]),
    )
}

/// The AFTI-16 reference QP of `mpc.md` §2.3 check 1: ZOH at Ts = 0.05, Wy = 10·I,
/// WΔu = 0.1·I, |u| ≤ 25, |α| ≤ 0.5, |θ| ≤ 100, no Δu bound, r = (0, 10), x0 = 0, u₋₁ = 0.
pub fn afti16(horizon: usize) -> MpcProblem {
    let (A, B, C) = afti16_continuous();
    let d = discretize(
        A.as_ref(),
        B.as_ref(),
        C.as_ref(),
        None,
        &[0.0; 4],
        0.05,
        Discretization::ZeroOrderHold,
    )
    .expect("AFTI-16 data are valid");
    MpcProblem {
        Ad: d.Ad,
        Bd: d.Bd,
        Cd: d.Cd,
        e: d.e,
        horizon,
        Wy: diag(&[10.0, 10.0]),
        Wdu: diag(&[0.1, 0.1]),
        x0: vec![0.0; 4],
        u_prev: vec![0.0; 2],
        dr: vec![0.0, 10.0],
        du_min: vec![-INF; 2],
        du_max: vec![INF; 2],
        u_min: vec![-25.0; 2],
        u_max: vec![25.0; 2],
        y_min: vec![-0.5, -100.0],
        y_max: vec![0.5, 100.0],
        soft: None,
        control_horizon: None,
    }
}

/// [`afti16`] with every bound removed (the unconstrained check values of §2.3).
pub fn afti16_unconstrained(horizon: usize) -> MpcProblem {
    let mut p = afti16(horizon);
    p.u_min = vec![-INF; 2];
    p.u_max = vec![INF; 2];
    p.y_min = vec![-INF; 2];
    p.y_max = vec![INF; 2];
    p
}

/// A double integrator (position, velocity; force input; position output), Euler at Ts = 0.1,
/// starting at rest at position 0 with reference 1, |Δu| ≤ 0.5, |u| ≤ 1, position ≤ 0.9: the
/// output bound, the input bound and the rate bound are all active on the way.
pub fn double_integrator(horizon: usize) -> MpcProblem {
    let ts = 0.1;
    MpcProblem {
        Ad: Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) | (1, 1) => 1.0,
            (0, 1) => ts,
            _ => 0.0,
        }),
        Bd: Mat::from_fn(2, 1, |i, _| if i == 1 { ts } else { 0.0 }),
        Cd: Mat::from_fn(1, 2, |_, j| if j == 0 { 1.0 } else { 0.0 }),
        e: vec![0.0; 2],
        horizon,
        Wy: diag(&[1.0]),
        Wdu: diag(&[0.1]),
        x0: vec![0.0; 2],
        u_prev: vec![0.0],
        dr: vec![1.0],
        du_min: vec![-0.5],
        du_max: vec![0.5],
        u_min: vec![-1.0],
        u_max: vec![1.0],
        y_min: vec![-INF],
        y_max: vec![1.02],
        soft: None,
        control_horizon: None,
    }
}

/// A chain of `masses` unit masses between two walls (`mpc.md` §5.3): unit springs, dampers
/// 0.1, nx = 2M (positions, velocities), nu = M − 1 forces between neighbours, outputs the
/// positions; ZOH at Ts = 0.2; Wy = I, WΔu = 0.1·I; |Δu| ≤ 0.2, |u| ≤ 0.5, |y| ≤ 1; initial
/// positions uniform in (−0.9, 0.9) from `seed`, at rest.
///
/// # Panics
/// If `masses < 2` (a chain needs an inner force).
pub fn mass_spring_chain(masses: usize, horizon: usize, seed: u64) -> MpcProblem {
    assert!(masses >= 2, "a mass-spring chain needs at least 2 masses");
    let (m, nx, nu) = (masses, 2 * masses, masses - 1);
    let (k, c) = (1.0, 0.1);
    let mut A = Mat::<f64>::zeros(nx, nx);
    for i in 0..m {
        A[(i, m + i)] = 1.0;
        A[(m + i, i)] = -2.0 * k;
        A[(m + i, m + i)] = -2.0 * c;
        if i > 0 {
            A[(m + i, i - 1)] = k;
            A[(m + i, m + i - 1)] = c;
        }
        if i + 1 < m {
            A[(m + i, i + 1)] = k;
            A[(m + i, m + i + 1)] = c;
        }
    }
    // Force j acts between masses j and j+1: +1 on j, −1 on j+1.
    let mut B = Mat::<f64>::zeros(nx, nu);
    for j in 0..nu {
        B[(m + j, j)] = 1.0;
        B[(m + j + 1, j)] = -1.0;
    }
    let C = Mat::from_fn(m, nx, |i, j| if i == j { 1.0 } else { 0.0 });
    let d = discretize(
        A.as_ref(),
        B.as_ref(),
        C.as_ref(),
        None,
        &vec![0.0; nx],
        0.2,
        Discretization::ZeroOrderHold,
    )
    .expect("mass-spring data are valid");
    let mut rng = Rng::new(seed);
    let mut x0 = vec![0.0; nx];
    for x in x0.iter_mut().take(m) {
        *x = rng.range(-0.9, 0.9);
    }
    MpcProblem {
        Ad: d.Ad,
        Bd: d.Bd,
        Cd: d.Cd,
        e: d.e,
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

/// A random system with spectral radius `spectral_radius` (> 1 for an unstable one), dense
/// random Bd, Cd, a random affine term, initial state and reference, random positive diagonal
/// weights and finite bounds on Δu, u and y chosen so that some are active but the QP stays
/// feasible (the bounds contain the zero-move trajectory's first outputs generously). Same
/// seed, same problem.
pub fn random_system(
    nx: usize,
    nu: usize,
    ny: usize,
    horizon: usize,
    spectral_radius: f64,
    seed: u64,
) -> MpcProblem {
    let mut rng = Rng::new(seed);
    let G = Mat::from_fn(nx, nx, |_, _| rng.normal());
    let rho = G
        .eigenvalues()
        .map(|ev| {
            ev.iter()
                .map(|c| (c.re * c.re + c.im * c.im).sqrt())
                .fold(0.0, f64::max)
        })
        .unwrap_or(1.0)
        .max(1e-12);
    let Ad = Mat::from_fn(nx, nx, |i, j| spectral_radius / rho * G[(i, j)]);
    let Bd = Mat::from_fn(nx, nu, |_, _| rng.normal() / (nx as f64).sqrt());
    let Cd = Mat::from_fn(ny, nx, |_, _| rng.normal() / (nx as f64).sqrt());
    let e = (0..nx).map(|_| 0.05 * rng.normal()).collect();
    let x0 = (0..nx).map(|_| 0.5 * rng.normal()).collect();
    let dr = (0..ny).map(|_| rng.normal()).collect();
    let Wy = diag(&(0..ny).map(|_| rng.range(0.5, 2.0)).collect::<Vec<_>>());
    let Wdu = diag(&(0..nu).map(|_| rng.range(0.05, 0.5)).collect::<Vec<_>>());
    let du: Vec<f64> = (0..nu).map(|_| rng.range(0.2, 0.6)).collect();
    let u: Vec<f64> = (0..nu).map(|_| rng.range(0.5, 1.5)).collect();
    let y: Vec<f64> = (0..ny).map(|_| rng.range(1.5, 3.0)).collect();
    MpcProblem {
        Ad,
        Bd,
        Cd,
        e,
        horizon,
        Wy,
        Wdu,
        x0,
        u_prev: vec![0.0; nu],
        dr,
        du_min: du.iter().map(|v| -v).collect(),
        du_max: du,
        u_min: u.iter().map(|v| -v).collect(),
        u_max: u,
        y_min: vec![-INF; ny],
        y_max: y,
        soft: None,
        control_horizon: None,
    }
}

/// The next sample of a closed loop whose plant is the model itself: applies the first move
/// `du0` (x ← Ad x + Bd (u₋₁ + du0) + e, u₋₁ ← u₋₁ + du0) and returns the new problem.
pub fn next_sample(problem: &MpcProblem, du0: &[f64]) -> MpcProblem {
    let mut next = problem.clone();
    let (nx, nu) = (problem.nx(), problem.nu());
    for (u, d) in next.u_prev.iter_mut().zip(du0) {
        *u += d;
    }
    for i in 0..nx {
        let mut s = problem.e[i];
        for k in 0..nx {
            s += problem.Ad[(i, k)] * problem.x0[k];
        }
        for k in 0..nu {
            s += problem.Bd[(i, k)] * next.u_prev[k];
        }
        next.x0[i] = s;
    }
    next
}

/// A diagonal matrix.
pub fn diag(d: &[f64]) -> Mat<f64> {
    Mat::from_fn(d.len(), d.len(), |i, j| if i == j { d[i] } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn afti16_zoh_matches_published_values() {
        let p = afti16(10);
        let ad: [[f64; 4]; 4] = [
            [0.9992524, -3.008305, -0.1130655, -1.608097],
            [-4.703e-6, 0.9862051, 0.04782236, 3.850e-6],
            [3.703e-6, 2.083288, 1.008917, -4.362e-6],
            [1.356e-7, 0.05258133, 0.04979443, 0.9999999],
        ];
        let bd = [
            [-0.080449, -0.634708],
            [-0.029135, -0.014276],
            [-0.867885, -0.091727],
            [-0.021591, -0.002181],
        ];
        for i in 0..4 {
            for j in 0..4 {
                // Published to 7 significant digits (4 for the tiny entries).
                let tol = (1e-6 * ad[i][j].abs()).max(6e-10);
                assert!(
                    (p.Ad[(i, j)] - ad[i][j]).abs() <= tol,
                    "Ad[{i},{j}] = {} vs {}",
                    p.Ad[(i, j)],
                    ad[i][j]
                );
            }
            for j in 0..2 {
                assert!(
                    (p.Bd[(i, j)] - bd[i][j]).abs() <= 1e-6,
                    "Bd[{i},{j}] = {} vs {}",
                    p.Bd[(i, j)],
                    bd[i][j]
                );
            }
        }
        let moduli: Vec<f64> =
            p.Ad.eigenvalues()
                .unwrap()
                .iter()
                .map(|c| (c.re * c.re + c.im * c.im).sqrt())
                .collect();
        for want in [0.6817, 1.3134, 0.9996, 0.9996] {
            assert!(moduli.iter().any(|m| (m - want).abs() < 1e-4), "{moduli:?}");
        }
    }

    #[test]
    fn generated_problems_validate_and_are_deterministic() {
        for p in [
            afti16(10),
            afti16_unconstrained(20),
            double_integrator(15),
            mass_spring_chain(4, 10, 1),
            random_system(5, 2, 3, 8, 1.2, 7),
        ] {
            p.validate().unwrap();
        }
        let a = random_system(4, 2, 2, 5, 0.9, 3);
        let b = random_system(4, 2, 2, 5, 0.9, 3);
        assert_eq!(a.Ad, b.Ad);
        assert_eq!(a.x0, b.x0);
        let rho =
            a.Ad.eigenvalues()
                .unwrap()
                .iter()
                .map(|c| (c.re * c.re + c.im * c.im).sqrt())
                .fold(0.0, f64::max);
        assert!((rho - 0.9).abs() < 1e-9);
    }

    #[test]
    fn mass_spring_chain_is_stable_and_sized() {
        let p = mass_spring_chain(8, 10, 2);
        assert_eq!((p.nx(), p.nu(), p.ny()), (16, 7, 8));
        let rho =
            p.Ad.eigenvalues()
                .unwrap()
                .iter()
                .map(|c| (c.re * c.re + c.im * c.im).sqrt())
                .fold(0.0, f64::max);
        assert!(rho < 1.0, "{rho}");
    }
}
