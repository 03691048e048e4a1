//! The kernels of CDAL on the scaled stage form: one reverse-cyclic coordinate sweep with
//! incremental residuals, the residuals from scratch, the stopping measures, the KKT
//! certificate and the Farkas infeasibility test. All work on preallocated slices.

use super::stage::StageData;

/// r_k = s_{k+1} − Ã s_k − B̃ v_k − ẽ for k = 0..N−1, from scratch.
pub(super) fn residuals(d: &StageData, s: &[f64], v: &[f64], r: &mut [f64]) {
    let (ns, nv) = (d.ns, d.nv);
    for k in 0..d.horizon {
        let rk = &mut r[k * ns..(k + 1) * ns];
        for (i, ri) in rk.iter_mut().enumerate() {
            *ri = s[(k + 1) * ns + i] - d.e[i];
        }
        let sk = &s[k * ns..(k + 1) * ns];
        for (j, &x) in sk.iter().enumerate() {
            if x != 0.0 {
                for (i, a) in d.A.col(j) {
                    rk[i] -= a * x;
                }
            }
        }
        for j in 0..nv {
            let x = v[k * nv + j];
            if x != 0.0 {
                for (i, b) in d.B.col(j) {
                    rk[i] -= b * x;
                }
            }
        }
    }
}

/// One coordinate sweep on L_ρ(z, λ̂) in reverse cyclic order (`mpc.md` §2.2 step 3: stages
/// N…1, for each the states then the inputs, each in reverse); returns the largest scaled
/// coordinate change. (Alternating it with the mirror order across multiplier steps was tried:
/// it diverges with one sweep per multiplier step and needs 2.5× the sweeps with two. Both in
/// one step, [`sweep_forward`] after this, is the symmetric sweep of the stall guard.)
pub(super) fn sweep(
    d: &StageData,
    rho: f64,
    s: &mut [f64],
    v: &mut [f64],
    r: &mut [f64],
    lam_hat: &[f64],
) -> f64 {
    let (ns, nv, n) = (d.ns, d.nv, d.horizon);
    let mut change = 0.0f64;
    for k in (1..=n).rev() {
        for j in (0..ns).rev() {
            change = change.max(state_update(d, rho, k, j, s, r, lam_hat));
        }
        // A blocked move (v_{k−1} with k − 1 ≥ Nc) stays at 0: its coordinates are skipped.
        if k <= d.free_stages {
            for j in (0..nv).rev() {
                change = change.max(input_update(d, rho, k, j, v, r, lam_hat));
            }
        }
    }
    change
}

/// The mirror of [`sweep`]: stages 1…N, for each the inputs then the states, each in order.
/// A reverse sweep followed by this one is a symmetric Gauss–Seidel sweep.
pub(super) fn sweep_forward(
    d: &StageData,
    rho: f64,
    s: &mut [f64],
    v: &mut [f64],
    r: &mut [f64],
    lam_hat: &[f64],
) -> f64 {
    let (ns, nv, n) = (d.ns, d.nv, d.horizon);
    let mut change = 0.0f64;
    for k in 1..=n {
        if k <= d.free_stages {
            for j in 0..nv {
                change = change.max(input_update(d, rho, k, j, v, r, lam_hat));
            }
        }
        for j in 0..ns {
            change = change.max(state_update(d, rho, k, j, s, r, lam_hat));
        }
    }
    change
}

/// Exact minimisation over state coordinate j of s_k, clipped to its box; returns |δ|.
#[inline]
fn state_update(
    d: &StageData,
    rho: f64,
    k: usize,
    j: usize,
    s: &mut [f64],
    r: &mut [f64],
    lam_hat: &[f64],
) -> f64 {
    let ns = d.ns;
    let last = k == d.horizon;
    let mut g = d.q[j];
    for (i, qv) in d.Q.col(j) {
        g += qv * s[k * ns + i];
    }
    let prev = (k - 1) * ns;
    g += lam_hat[prev + j] + rho * r[prev + j];
    let mut curv = d.Q.get(j, j) + rho;
    if !last {
        let cur = k * ns;
        for (i, a) in d.A.col(j) {
            g -= a * (lam_hat[cur + i] + rho * r[cur + i]);
        }
        curv += rho * d.a_sq[j];
    }
    let old = s[k * ns + j];
    let new = d.state_minimiser(j, old - g / curv, curv);
    let delta = new - old;
    if delta != 0.0 {
        s[k * ns + j] = new;
        r[prev + j] += delta;
        if !last {
            let cur = k * ns;
            for (i, a) in d.A.col(j) {
                r[cur + i] -= a * delta;
            }
        }
    }
    delta.abs()
}

/// Exact minimisation over input coordinate j of v_{k−1}, clipped to its box; returns |δ|.
#[inline]
fn input_update(
    d: &StageData,
    rho: f64,
    k: usize,
    j: usize,
    v: &mut [f64],
    r: &mut [f64],
    lam_hat: &[f64],
) -> f64 {
    let (ns, nv) = (d.ns, d.nv);
    let base = (k - 1) * nv;
    let prev = (k - 1) * ns;
    let mut g = 0.0;
    for (i, rv) in d.R.col(j) {
        g += rv * v[base + i];
    }
    for (i, b) in d.B.col(j) {
        g -= b * (lam_hat[prev + i] + rho * r[prev + i]);
    }
    let curv = d.R.get(j, j) + rho * d.b_sq[j];
    let old = v[base + j];
    let new = (old - g / curv).clamp(d.v_lo[j], d.v_hi[j]);
    let delta = new - old;
    if delta != 0.0 {
        v[base + j] = new;
        for (i, b) in d.B.col(j) {
            r[prev + i] -= b * delta;
        }
    }
    delta.abs()
}

/// max_k ‖E⁻¹ r_k‖∞ (unscaled dynamics violation).
pub(super) fn primal_residual(d: &StageData, r: &[f64]) -> f64 {
    let ns = d.ns;
    r.iter()
        .enumerate()
        .map(|(idx, x)| (x / d.scale[idx % ns]).abs())
        .fold(0.0, f64::max)
}

/// ‖E⁻¹(s − s_old)‖∞ ∨ ‖v − v_old‖∞.
pub(super) fn change(d: &StageData, s: &[f64], s_old: &[f64], v: &[f64], v_old: &[f64]) -> f64 {
    let ns = d.ns;
    let ds = s
        .iter()
        .zip(s_old)
        .enumerate()
        .map(|(idx, (a, b))| ((a - b) / d.scale[idx % ns]).abs())
        .fold(0.0, f64::max);
    v.iter()
        .zip(v_old)
        .map(|(a, b)| (a - b).abs())
        .fold(ds, f64::max)
}

/// Projected gradient of the Lagrangian: γ_i if coordinate i is strictly inside its box, its
/// part pointing out of the box at a bound (0 if γ pushes into the bound); largest magnitude,
/// unscaled (∂/∂s = E ∂/∂s̃).
fn projected(g: f64, x: f64, lo: f64, hi: f64) -> f64 {
    if x <= lo {
        g.min(0.0).abs()
    } else if x >= hi {
        g.max(0.0)
    } else {
        g.abs()
    }
}

/// The KKT certificate of §2.3 check 2: max projected |∇J(z) + Gᵀλ|, unscaled.
pub(super) fn kkt_residual(d: &StageData, s: &[f64], v: &[f64], lam: &[f64]) -> f64 {
    let (ns, nv, n) = (d.ns, d.nv, d.horizon);
    let mut worst = 0.0f64;
    for k in 1..=n {
        for j in 0..ns {
            let mut g = d.q[j] + lam[(k - 1) * ns + j];
            for (i, qv) in d.Q.col(j) {
                g += qv * s[k * ns + i];
            }
            if k < n {
                for (i, a) in d.A.col(j) {
                    g -= a * lam[k * ns + i];
                }
            }
            let x = s[k * ns + j];
            let p = if d.is_soft(j) {
                // Distance of 0 from g + ∂φ(x).
                let (left, right) = d.soft_subgradient(j, x);
                (g + left).max(0.0) + (g + right).min(0.0).abs()
            } else {
                projected(g, x, d.s_lo[j], d.s_hi[j])
            } * d.scale[j];
            worst = worst.max(p);
        }
        // A blocked move is fixed: no gradient condition on it.
        for j in 0..if k <= d.free_stages { nv } else { 0 } {
            let base = (k - 1) * nv;
            let mut g = 0.0;
            for (i, rv) in d.R.col(j) {
                g += rv * v[base + i];
            }
            for (i, b) in d.B.col(j) {
                g -= b * lam[(k - 1) * ns + i];
            }
            worst = worst.max(projected(g, v[base + j], d.v_lo[j], d.v_hi[j]));
        }
    }
    worst
}

/// Farkas test with y = λ − λ_prev: infeasible if `min_{z ∈ box} yᵀ(G z − h) > 0` with Gᵀy
/// (numerically) zero on every coordinate whose bound on the needed side is infinite.
/// G z = (s_{k+1} − Ã s_k − B̃ v_k)_k, h_0 = ẽ + Ã s̃_0, h_k = ẽ.
pub(super) fn infeasible(
    d: &StageData,
    s: &[f64],
    lam: &[f64],
    lam_prev: &[f64],
    gty: &mut [f64],
) -> bool {
    let (ns, nv, n) = (d.ns, d.nv, d.horizon);
    let y = |idx: usize| lam[idx] - lam_prev[idx];
    let ynorm = (0..n * ns).map(|i| y(i).abs()).fold(0.0, f64::max);
    if ynorm.is_nan() || ynorm <= 0.0 || !ynorm.is_finite() {
        return false;
    }
    // c = Gᵀy: state s_k (k = 1..N) at [(k−1)·ns + j], input v_k at [N·ns + k·nv + j].
    for k in 1..=n {
        for j in 0..ns {
            let mut c = y((k - 1) * ns + j);
            if k < n {
                for (i, a) in d.A.col(j) {
                    c -= a * y(k * ns + i);
                }
            }
            gty[(k - 1) * ns + j] = c;
        }
    }
    for k in 0..n {
        for j in 0..nv {
            let mut c = 0.0;
            for (i, b) in d.B.col(j) {
                c -= b * y(k * ns + i);
            }
            gty[n * ns + k * nv + j] = c;
        }
    }
    let tol = 1e-6 * ynorm;
    let mut value = 0.0;
    let mut add = |c: f64, lo: f64, hi: f64| -> bool {
        if c.abs() <= tol {
            return true;
        }
        let bound = if c > 0.0 { lo } else { hi };
        if !bound.is_finite() {
            return false;
        }
        value += c * bound;
        true
    };
    for k in 1..=n {
        for j in 0..ns {
            // A soft box does not restrict the coordinate.
            let (lo, hi) = if d.is_soft(j) {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (d.s_lo[j], d.s_hi[j])
            };
            if !add(gty[(k - 1) * ns + j], lo, hi) {
                return false;
            }
        }
    }
    for k in 0..n {
        for j in 0..nv {
            let (lo, hi) = d.input_box(k, j);
            if !add(gty[n * ns + k * nv + j], lo, hi) {
                return false;
            }
        }
    }
    // − yᵀh.
    for k in 0..n {
        for i in 0..ns {
            value -= y(k * ns + i) * d.e[i];
        }
    }
    for (j, &x) in s[..ns].iter().enumerate() {
        if x != 0.0 {
            for (i, a) in d.A.col(j) {
                value -= y(i) * a * x;
            }
        }
    }
    value > 1e-6 * ynorm
}

/// One pass of dynamics-consistent moves, stages 0…N−1, inputs in order: for input
/// coordinate v_{k,j}, the exact minimisation of the augmented Lagrangian along
/// `d = (δv_{k,j} = 1, δs_{k+1+m} = Ã^m b̃_j for m = 0…N−k−1)`, which leaves every dynamics
/// residual unchanged (G d = 0), so along it only J varies: the condensed-coordinate step,
/// with the impulse responses of `StageData::impulse` instead of a condensed matrix. The step
/// is clipped so that every hard box holds and every soft coordinate stays on its current
/// piece of the penalty. Returns the largest |step|.
pub(super) fn dynamics_sweep(d: &StageData, s: &mut [f64], v: &mut [f64]) -> f64 {
    let mut change = 0.0f64;
    for k in 0..d.free_stages {
        for j in 0..d.nv {
            change = change.max(dynamics_move(d, k, j, s, v));
        }
    }
    change
}

/// The move of [`dynamics_sweep`] on v_{k,j}; returns |step|. First the slope and curvature
/// of J along the direction (weighted and soft coordinates only), then the unconstrained step,
/// shrunk coordinate by coordinate into every box (each admissible interval contains 0, so the
/// successive clamps give the clamp into their intersection).
#[inline]
fn dynamics_move(d: &StageData, k: usize, j: usize, s: &mut [f64], v: &mut [f64]) -> f64 {
    let (ns, nv, n) = (d.ns, d.nv, d.horizon);
    let len = n - k;
    let base = k * nv;
    let mut g = 0.0;
    for (i, rv) in d.R.col(j) {
        g += rv * v[base + i];
    }
    let mut curv = d.impulse_curv[(len - 1) * nv + j];
    for m in 0..len {
        let phi = d.impulse_of(m, j);
        let sm = &s[(k + 1 + m) * ns..(k + 2 + m) * ns];
        for &i in &d.weighted_coords {
            let di = phi[i];
            if di == 0.0 {
                continue;
            }
            let mut gi = d.q[i];
            for (l, qv) in d.Q.col(i) {
                gi += qv * sm[l];
            }
            if d.is_soft(i) {
                // Outside its box a soft coordinate's penalty adds to the slope and curvature.
                let xi = sm[i];
                if xi > d.s_hi[i] {
                    gi += d.soft_l1[i] + d.soft_q[i] * (xi - d.s_hi[i]);
                    curv += d.soft_q[i] * di * di;
                } else if xi < d.s_lo[i] {
                    gi -= d.soft_l1[i] + d.soft_q[i] * (d.s_lo[i] - xi);
                    curv += d.soft_q[i] * di * di;
                }
            }
            g += gi * di;
        }
    }
    let x = v[base + j];
    let mut t = (-g / curv).clamp(d.v_lo[j] - x, d.v_hi[j] - x);
    for m in 0..len {
        if t == 0.0 {
            break;
        }
        let phi = d.impulse_of(m, j);
        let sm = &s[(k + 1 + m) * ns..(k + 2 + m) * ns];
        for &i in &d.bounded_coords {
            let di = phi[i];
            let (xi, lo, hi) = (sm[i], d.s_lo[i], d.s_hi[i]);
            let y = xi + t * di;
            if xi > hi {
                // Only a soft coordinate is outside its box: it stays on its piece, back to
                // the boundary at most.
                if y < hi {
                    t = (hi - xi) / di;
                }
            } else if xi < lo {
                if y > lo {
                    t = (lo - xi) / di;
                }
            } else if y > hi {
                t = (hi - xi) / di;
            } else if y < lo {
                t = (lo - xi) / di;
            }
        }
    }
    if t == 0.0 || !t.is_finite() {
        return 0.0;
    }
    v[base + j] = x + t;
    for m in 0..len {
        let phi = d.impulse_of(m, j);
        let sm = &mut s[(k + 1 + m) * ns..(k + 2 + m) * ns];
        for (si, &p) in sm.iter_mut().zip(phi) {
            *si += t * p;
        }
    }
    t.abs()
}
