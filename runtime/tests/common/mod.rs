//! Hand-written DAEs implementing `SemiExplicitDae`, standing in for the compiler's output.
#![allow(dead_code)]

use gmpc_runtime::SemiExplicitDae;

/// Robertson's chemical kinetics as an index-1 DAE: y1, y2 differential, y3 algebraic
/// (mass conservation `0 = y1 + y2 + y3 - 1`).
pub struct Robertson;

impl SemiExplicitDae for Robertson {
    fn n_differential(&self) -> usize {
        2
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn variable_name(&self, i: usize) -> String {
        ["y1", "y2", "y3"][i].to_string()
    }
    fn equation_name(&self, i: usize) -> String {
        ["rate_y1", "rate_y2", "conservation"][i].to_string()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], out: &mut [f64]) {
        let (r1, r2, r3) = (0.04 * y[0], 1e4 * y[1] * y[2], 3e7 * y[1] * y[1]);
        out[0] = -r1 + r2;
        out[1] = r1 - r2 - r3;
        out[2] = y[0] + y[1] + y[2] - 1.0;
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![
            (0, 0),
            (0, 1),
            (0, 2),
            (1, 0),
            (1, 1),
            (1, 2),
            (2, 0),
            (2, 1),
            (2, 2),
        ]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = -0.04;
        v[1] = 1e4 * y[2];
        v[2] = 1e4 * y[1];
        v[3] = 0.04;
        v[4] = -1e4 * y[2] - 6e7 * y[1];
        v[5] = -1e4 * y[1];
        v[6] = 1.0;
        v[7] = 1.0;
        v[8] = 1.0;
    }
    fn bounds(&self, _i: usize) -> (f64, f64) {
        (-1e-6, 1.0 + 1e-6)
    }
}

/// Van der Pol, `x'' - μ (1 - x²) x' + x = 0` as a first-order ODE (nz = 0).
pub struct VanDerPol {
    pub mu: f64,
}

impl SemiExplicitDae for VanDerPol {
    fn n_differential(&self) -> usize {
        2
    }
    fn n_algebraic(&self) -> usize {
        0
    }
    fn variable_name(&self, i: usize) -> String {
        ["x", "v"][i].to_string()
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], out: &mut [f64]) {
        out[0] = y[1];
        out[1] = self.mu * (1.0 - y[0] * y[0]) * y[1] - y[0];
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 1), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = 1.0;
        v[1] = -2.0 * self.mu * y[0] * y[1] - 1.0;
        v[2] = self.mu * (1.0 - y[0] * y[0]);
    }
}

/// Heat equation `u_t = D u_xx` on [0, 1] by the method of lines: `n` interior nodes
/// (differential), then three algebraic variables — the two boundary values (Dirichlet,
/// equal to inputs 0 and 1) and the heat content `Q = Σ u_i dx`.
pub struct Diffusion {
    pub n: usize,
    pub d: f64,
}

impl Diffusion {
    pub fn dx(&self) -> f64 {
        1.0 / (self.n as f64 + 1.0)
    }
}

impl SemiExplicitDae for Diffusion {
    fn n_differential(&self) -> usize {
        self.n
    }
    fn n_algebraic(&self) -> usize {
        3
    }
    fn n_inputs(&self) -> usize {
        2
    }
    fn variable_name(&self, i: usize) -> String {
        match i.checked_sub(self.n) {
            None => format!("u[{}]", i + 1),
            Some(0) => "u_left".into(),
            Some(1) => "u_right".into(),
            Some(_) => "heat".into(),
        }
    }
    fn residual(&self, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        let n = self.n;
        let c = self.d / (self.dx() * self.dx());
        let (left, right) = (y[n], y[n + 1]);
        for i in 0..n {
            let w = if i == 0 { left } else { y[i - 1] };
            let e = if i + 1 == n { right } else { y[i + 1] };
            out[i] = c * (w - 2.0 * y[i] + e);
        }
        out[n] = left - u[0];
        out[n + 1] = right - u[1];
        out[n + 2] = y[n + 2] - self.dx() * y[..n].iter().sum::<f64>();
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        let n = self.n;
        let mut p = Vec::new();
        for i in 0..n {
            p.push((i, if i == 0 { n } else { i - 1 }));
            p.push((i, i));
            p.push((i, if i + 1 == n { n + 1 } else { i + 1 }));
        }
        p.push((n, n));
        p.push((n + 1, n + 1));
        for j in 0..n {
            p.push((n + 2, j));
        }
        p.push((n + 2, n + 2));
        p
    }
    fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], v: &mut [f64]) {
        let n = self.n;
        let c = self.d / (self.dx() * self.dx());
        for i in 0..n {
            v[3 * i] = c;
            v[3 * i + 1] = -2.0 * c;
            v[3 * i + 2] = c;
        }
        v[3 * n] = 1.0;
        v[3 * n + 1] = 1.0;
        for j in 0..n {
            v[3 * n + 2 + j] = -self.dx();
        }
        v[4 * n + 2] = 1.0;
    }
}

/// A tank `A h' = q_in - q_out` with a linear valve `q_out = k h` and the net inflow
/// `net = q_in - q_out`, both algebraic; the input is `q_in`.
pub struct Tank {
    pub area: f64,
    pub k: f64,
    /// Lower bound of the level (to provoke a bounds violation).
    pub h_min: f64,
}

impl SemiExplicitDae for Tank {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        2
    }
    fn n_inputs(&self) -> usize {
        1
    }
    fn variable_name(&self, i: usize) -> String {
        ["tank.h", "tank.q_out", "tank.net"][i].to_string()
    }
    fn equation_name(&self, i: usize) -> String {
        ["tank.balance", "tank.valve", "tank.net_flow"][i].to_string()
    }
    fn input_name(&self, _i: usize) -> String {
        "tank.q_in".into()
    }
    fn residual(&self, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = (u[0] - y[1]) / self.area;
        out[1] = y[1] - self.k * y[0];
        out[2] = y[2] - (u[0] - y[1]);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 1), (1, 0), (1, 1), (2, 1), (2, 2)]
    }
    fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = -1.0 / self.area;
        v[1] = -self.k;
        v[2] = 1.0;
        v[3] = 1.0;
        v[4] = 1.0;
    }
    fn bounds(&self, i: usize) -> (f64, f64) {
        if i == 0 {
            (self.h_min, f64::INFINITY)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        }
    }
}

/// Fisher–KPP reaction–diffusion `u_t = D u_xx + k u (1 - u)` on [0, 1], zero-flux ends,
/// cell-centred grid of `n` cells — the bench harness's `diffreac_N<n>` problem (an ODE).
pub struct DiffReac {
    pub n: usize,
}

impl DiffReac {
    pub const D: f64 = 0.01;
    pub const K: f64 = 10.0;
    pub fn initial(&self) -> Vec<f64> {
        let dx = 1.0 / self.n as f64;
        (0..self.n)
            .map(|i| {
                let x = (i as f64 + 0.5) * dx;
                (-(x / 0.05).powi(2)).exp()
            })
            .collect()
    }
    fn c(&self) -> f64 {
        Self::D * (self.n as f64).powi(2)
    }
}

impl SemiExplicitDae for DiffReac {
    fn n_differential(&self) -> usize {
        self.n
    }
    fn n_algebraic(&self) -> usize {
        0
    }
    fn residual(&self, _t: f64, u: &[f64], _in: &[f64], out: &mut [f64]) {
        let (n, c) = (self.n, self.c());
        for i in 0..n {
            let w = if i == 0 { u[0] } else { u[i - 1] };
            let e = if i + 1 == n { u[n - 1] } else { u[i + 1] };
            out[i] = c * (w - 2.0 * u[i] + e) + Self::K * u[i] * (1.0 - u[i]);
        }
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        let mut p = Vec::with_capacity(3 * self.n);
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
    fn jacobian_values(&self, _t: f64, u: &[f64], _in: &[f64], v: &mut [f64]) {
        let (n, c) = (self.n, self.c());
        let mut k = 0;
        for (i, &ui) in u.iter().enumerate().take(n) {
            let mut diag = -2.0 * c + Self::K * (1.0 - 2.0 * ui);
            if i > 0 {
                v[k] = c;
                k += 1;
            } else {
                diag += c;
            }
            let d_at = k;
            k += 1;
            if i + 1 < n {
                v[k] = c;
                k += 1;
            } else {
                diag += c;
            }
            v[d_at] = diag;
        }
    }
}

/// Robertson's problem in its ODE form (three differential states).
pub struct RobertsonOde;

impl SemiExplicitDae for RobertsonOde {
    fn n_differential(&self) -> usize {
        3
    }
    fn n_algebraic(&self) -> usize {
        0
    }
    fn residual(&self, _t: f64, y: &[f64], _u: &[f64], out: &mut [f64]) {
        let (r1, r2, r3) = (0.04 * y[0], 1e4 * y[1] * y[2], 3e7 * y[1] * y[1]);
        out[0] = -r1 + r2;
        out[1] = r1 - r2 - r3;
        out[2] = r3;
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 1)]
    }
    fn jacobian_values(&self, _t: f64, y: &[f64], _u: &[f64], v: &mut [f64]) {
        v[0] = -0.04;
        v[1] = 1e4 * y[2];
        v[2] = 1e4 * y[1];
        v[3] = 0.04;
        v[4] = -1e4 * y[2] - 6e7 * y[1];
        v[5] = -1e4 * y[1];
        v[6] = 6e7 * y[1];
    }
}

/// A benchmark problem of the shared harness (`/work/shared/bench/problems_dae.py`), by name:
/// the model, its initial values and its end time.
pub fn bench_problem(name: &str) -> Option<(Box<dyn SemiExplicitDae>, Vec<f64>, f64)> {
    Some(match name {
        "robertson_ode" => (Box::new(RobertsonOde), vec![1.0, 0.0, 0.0], 4e10),
        "robertson_dae" => (Box::new(Robertson), vec![1.0, 0.0, 0.0], 4e10),
        "vdp_mu1000" => (Box::new(VanDerPol { mu: 1000.0 }), vec![2.0, 0.0], 3000.0),
        _ => {
            let n: usize = name.strip_prefix("diffreac_N")?.parse().ok()?;
            let m = DiffReac { n };
            let y0 = m.initial();
            (Box::new(m), y0, 1.0)
        }
    })
}

/// Robertson reference values (y1, y2, y3) at t = 0.4, 4, …, 4e10 and 1e11 (sources in
/// `robertson.rs`: the IVP test set at 1e11, Radau IIA and CVODES agreeing to 1e-11 before).
#[allow(clippy::excessive_precision)] // quoted digit for digit
pub const ROBERTSON_REFERENCE: [(f64, [f64; 3]); 13] = [
    (
        0.4,
        [
            9.8517211386099079e-01,
            3.3863953789749103e-05,
            1.4794022185220213e-02,
        ],
    ),
    (
        4.0,
        [
            9.0551867858425550e-01,
            2.2404756875601934e-05,
            9.4458916658870740e-02,
        ],
    ),
    (
        4e1,
        [
            7.1582706871940682e-01,
            9.1855347645577101e-06,
            2.8416374574583109e-01,
        ],
    ),
    (
        4e2,
        [
            4.5051866847110628e-01,
            3.2229014416746382e-06,
            5.4947810862745494e-01,
        ],
    ),
    (
        4e3,
        [
            1.8320225777671167e-01,
            8.9423712527760165e-07,
            8.1679684798616570e-01,
        ],
    ),
    (
        4e4,
        [
            3.8983377085483266e-02,
            1.6217683159096931e-07,
            9.6101646073768887e-01,
        ],
    ),
    (
        4e5,
        [
            4.9382745209800355e-03,
            1.9849940879544507e-08,
            9.9506170562908614e-01,
        ],
    ),
    (
        4e6,
        [
            5.1680960149267231e-04,
            2.0682944912253747e-09,
            9.9948318833022010e-01,
        ],
    ),
    (
        4e7,
        [
            5.2030718441213037e-05,
            2.0813357318928224e-10,
            9.9994796907343153e-01,
        ],
    ),
    (
        4e8,
        [
            5.2077021035728762e-06,
            2.0830915594152330e-11,
            9.9999479227707178e-01,
        ],
    ),
    (
        4e9,
        [
            5.2082766114323774e-07,
            2.0833117166031318e-12,
            9.9999947917026366e-01,
        ],
    ),
    (
        4e10,
        [
            5.2083451767986912e-08,
            2.0833381779252515e-13,
            9.9999994791634883e-01,
        ],
    ),
    (
        1e11,
        [
            0.2083340149701255e-07,
            0.8333360770334713e-13,
            0.9999999791665050,
        ],
    ),
];
