//! The structured condensing (`CondensedQp`) against the plain dense construction, built here
//! from explicit matrix powers: `Γ_{s,j} = Cd Σ_{i=0}^{s−j} Ad^i Bd` (block row s = δY_{s+1},
//! block column j = ΔU_j), `Hc = Γ' W̄ Γ + R̄` with `W̄ = I_T ⊗ Wy`, `R̄ = I_T ⊗ WΔu` by dense
//! triple products, `hc = Γ' W̄ (free − R)`. Random models, stable and unstable (spectral radius
//! up to 1.4, i.e. growth 1e3–1e6 over the horizon), dense weights. And the in-place rebuild under
//! SL-MPC: one workspace fed a new model every sample holds exactly what a fresh one would.

// Reference code indexes matrices explicitly: clearer than iterator chains here.
#![allow(non_snake_case, clippy::needless_range_loop)]

mod condensed_common;

use condensed_common::{Rng, random_problem};
use faer::Mat;
use gmpc_mpc::MpcProblem;
use gmpc_mpc::condensed::CondensedQp;

fn matmul(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), b.ncols(), |i, j| {
        (0..a.ncols()).map(|k| a[(i, k)] * b[(k, j)]).sum()
    })
}

/// Dense Γ (T·ny × T·nu) from explicit powers of Ad.
fn dense_gamma(p: &MpcProblem) -> Mat<f64> {
    let (nx, nu, ny, t) = (p.nx(), p.nu(), p.ny(), p.horizon);
    // S_k = Σ_{i ≤ k} Ad^i Bd, from the powers themselves (not the recursion under test).
    let mut power = Mat::from_fn(nx, nx, |i, j| f64::from(u8::from(i == j)));
    let mut sum = Mat::<f64>::zeros(nx, nu);
    let mut markov = Vec::with_capacity(t);
    for _ in 0..t {
        let term = matmul(&power, &p.Bd);
        sum = Mat::from_fn(nx, nu, |i, j| sum[(i, j)] + term[(i, j)]);
        markov.push(matmul(&p.Cd, &sum));
        power = matmul(&power, &p.Ad);
    }
    Mat::from_fn(t * ny, t * nu, |row, col| {
        let (s, r) = (row / ny, row % ny);
        let (j, c) = (col / nu, col % nu);
        if j <= s { markov[s - j][(r, c)] } else { 0.0 }
    })
}

/// (Hc, hc, Γ, free response) by dense products.
fn dense_condense(p: &MpcProblem) -> (Mat<f64>, Vec<f64>, Mat<f64>, Vec<f64>) {
    let (nx, nu, ny, t) = (p.nx(), p.nu(), p.ny(), p.horizon);
    let gamma = dense_gamma(p);
    let (rows, n) = (t * ny, t * nu);
    let w_bar = Mat::from_fn(rows, rows, |a, b| {
        if a / ny == b / ny {
            p.Wy[(a % ny, b % ny)]
        } else {
            0.0
        }
    });
    let gt = Mat::from_fn(n, rows, |i, j| gamma[(j, i)]);
    let gtw = matmul(&gt, &w_bar);
    let quad = matmul(&gtw, &gamma);
    let h = Mat::from_fn(n, n, |i, j| {
        quad[(i, j)]
            + if i / nu == j / nu {
                p.Wdu[(i % nu, j % nu)]
            } else {
                0.0
            }
    });
    // Free response: x_{s+1} = Ad x_s + Bd δU₋₁ + e.
    let mut x = p.x0.clone();
    let mut free = Vec::with_capacity(rows);
    for _ in 0..t {
        x = (0..nx)
            .map(|i| {
                p.e[i]
                    + (0..nx).map(|k| p.Ad[(i, k)] * x[k]).sum::<f64>()
                    + (0..nu).map(|k| p.Bd[(i, k)] * p.u_prev[k]).sum::<f64>()
            })
            .collect();
        for r in 0..ny {
            free.push((0..nx).map(|k| p.Cd[(r, k)] * x[k]).sum());
        }
    }
    let err: Vec<f64> = (0..rows).map(|a| free[a] - p.dr[a % ny]).collect();
    let g = (0..n)
        .map(|i| (0..rows).map(|a| gtw[(i, a)] * err[a]).sum())
        .collect();
    (h, g, gamma, free)
}

/// A random problem with spectral radius about `radius` (dense Wy from `random_problem`).
fn problem(nx: usize, nu: usize, ny: usize, t: usize, radius: f64, seed: u64) -> MpcProblem {
    let mut p = random_problem(nx, nu, ny, t, seed);
    // Rescale Ad to the wanted radius (power iteration estimate of the current one).
    let mut v = vec![1.0; nx];
    let mut rho = 1.0;
    for _ in 0..200 {
        let w: Vec<f64> = (0..nx)
            .map(|i| (0..nx).map(|k| p.Ad[(i, k)] * v[k]).sum())
            .collect();
        let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        rho = norm / v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v = w.iter().map(|x| x / norm).collect();
    }
    let scale = radius / rho.max(1e-3);
    p.Ad = Mat::from_fn(nx, nx, |i, j| p.Ad[(i, j)] * scale);
    p
}

fn max_abs(it: impl Iterator<Item = f64>) -> f64 {
    it.fold(0.0, |m, v| m.max(v.abs()))
}

fn check(p: &MpcProblem, what: &str) {
    let (nu, ny, t) = (p.nu(), p.ny(), p.horizon);
    let n = t * nu;
    let mut qp = CondensedQp::new(p);
    assert!(qp.update(p));
    let (h, g, gamma, free) = dense_condense(p);
    let h_scale = max_abs((0..n * n).map(|k| h[(k % n, k / n)]));
    let h_err = max_abs((0..n * n).map(|k| qp.h[k] - h[(k % n, k / n)]));
    assert!(
        h_err <= 1e-12 * h_scale,
        "{what}: Hc differs by {h_err:.3e} (scale {h_scale:.3e})"
    );
    for i in 0..n {
        for j in 0..i {
            assert_eq!(qp.h[j * n + i], qp.h[i * n + j], "{what}: Hc not symmetric");
        }
    }
    let g_scale = max_abs(g.iter().copied()).max(1.0);
    let g_err = max_abs(qp.g.iter().zip(&g).map(|(a, b)| a - b));
    assert!(
        g_err <= 1e-12 * g_scale,
        "{what}: hc differs by {g_err:.3e} (scale {g_scale:.3e})"
    );
    // The output rows of A are Γ, their bounds the output bounds minus the free response.
    let g_scale = max_abs((0..t * ny * n).map(|k| gamma[(k / n, k % n)]));
    for s in 0..t {
        for r in 0..ny {
            let row = t * nu + s * ny + r;
            for col in 0..n {
                let d = qp.a[row * n + col] - gamma[(s * ny + r, col)];
                assert!(
                    d.abs() <= 1e-12 * g_scale,
                    "{what}: Γ[{s},{r}][{col}] off by {d:.3e}"
                );
            }
            let f = free[s * ny + r];
            let f_tol = 1e-12 * f.abs().max(1.0);
            assert!(
                (qp.lba[row] - (p.y_min[r] - f)).abs() <= f_tol,
                "{what}: lbA"
            );
            assert!(
                (qp.uba[row] - (p.y_max[r] - f)).abs() <= f_tol,
                "{what}: ubA"
            );
        }
    }
}

#[test]
fn structured_condensing_equals_the_dense_product_on_random_models() {
    let mut seed = 0;
    for &(nx, nu, ny, t) in &[
        (1, 1, 1, 1),
        (2, 1, 1, 7),
        (3, 2, 1, 10),
        (4, 2, 2, 10),
        (6, 3, 2, 12),
        (9, 2, 2, 10),
        (5, 1, 3, 20),
        (8, 4, 4, 6),
    ] {
        for &radius in &[0.5, 0.95, 1.0, 1.15, 1.4] {
            seed += 1;
            let p = problem(nx, nu, ny, t, radius, 4000 + seed);
            check(
                &p,
                &format!("nx {nx} nu {nu} ny {ny} T {t} radius {radius}"),
            );
        }
    }
}

#[test]
fn one_workspace_rebuilt_for_a_new_model_every_sample_equals_a_fresh_one() {
    // SL-MPC: the workspace keeps the model-independent parts (cumulative rows, zero upper part
    // of A) from `new` and rewrites the rest; a fresh workspace must hold bit-identical data.
    let base = problem(5, 2, 2, 8, 1.1, 77);
    let mut reused = CondensedQp::new(&base);
    let mut rng = Rng::new(3);
    let mut p = base.clone();
    let nx = p.nx();
    for k in 0..12 {
        for i in 0..nx {
            for j in 0..nx {
                p.Ad[(i, j)] = base.Ad[(i, j)] * (1.0 + rng.range(-0.05, 0.05));
            }
            for j in 0..p.nu() {
                p.Bd[(i, j)] = base.Bd[(i, j)] + rng.range(-0.1, 0.1);
            }
        }
        for r in 0..p.ny() {
            p.Cd[(r, k % nx)] += 0.1;
            p.dr[r] = rng.range(-2.0, 2.0);
        }
        p.x0[k % nx] += 0.1;
        assert!(reused.update(&p), "sample {k}: the model changed");
        // Same model again: vectors only, matrices kept.
        assert!(!reused.update(&p), "sample {k}: the model did not change");
        let mut fresh = CondensedQp::new(&p);
        fresh.update(&p);
        assert_eq!(reused.h, fresh.h, "sample {k}: Hc");
        assert_eq!(reused.g, fresh.g, "sample {k}: hc");
        assert_eq!(reused.a, fresh.a, "sample {k}: A");
        assert_eq!(reused.row_len, fresh.row_len, "sample {k}: row lengths");
        assert_eq!(reused.lba, fresh.lba, "sample {k}: lbA");
        assert_eq!(reused.uba, fresh.uba, "sample {k}: ubA");
        assert_eq!(reused.constant.to_bits(), fresh.constant.to_bits());
        check(&p, &format!("sample {k}"));
    }
}
