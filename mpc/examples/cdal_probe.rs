//! Development probe: CDAL sweeps and accuracy against clarabel and the active set.
use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::test_problems::*;

fn main() {
    let rho: f64 = std::env::args().nth(1).map_or(1.0, |s| s.parse().unwrap());
    let inner: usize = std::env::args().nth(2).map_or(1, |s| s.parse().unwrap());
    for p in [
        afti16(10),
        afti16(20),
        afti16_unconstrained(10),
        double_integrator(20),
        mass_spring_chain(4, 10, 1),
        random_system(6, 2, 3, 10, 1.1, 5),
    ] {
        let mut c = ClarabelMpc::new(&p, ClarabelSettings::default());
        let rc = c.solve(&p).clone();
        let mut a = CondensedSolver::new(&p, Default::default()).unwrap();
        let ra = a.solve(&p).clone();
        let set = Settings {
            rho,
            max_inner_sweeps: inner,
            eps_primal: 1e-8,
            eps_dual: 1e-8,
            max_iter: 200_000,
            ..Settings::default()
        };
        let mut s = Cdal::new(&p, set);
        let t = std::time::Instant::now();
        let r = s.solve(&p).clone();
        let el = t.elapsed();
        if p.nu() == 1 {
            println!("y {:.4?} du {:.3?}", outputs(&p, &r.du), r.du);
        }
        let err = |x: &[f64], y: &[f64]| {
            x.iter()
                .zip(y)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        println!(
            "{:?}/{:?}/{:?} sweeps {} err cdal-clar {:.1e} cdal-as {:.1e} as-clar {:.1e} J {:.9} {:.9} {:.9} {el:?}",
            rc.status,
            ra.status,
            r.status,
            r.info.inner_iterations,
            err(&r.du, &rc.du),
            err(&r.du, &ra.du),
            err(&ra.du, &rc.du),
            r.objective,
            ra.objective,
            rc.objective
        );
    }
}
#[allow(dead_code)]
fn outputs(p: &gmpc_mpc::MpcProblem, du: &[f64]) -> Vec<f64> {
    let mut q = p.clone();
    let mut y = vec![];
    for t in 0..p.horizon {
        q = next_sample(&q, &du[t * p.nu()..(t + 1) * p.nu()]);
        y.push((0..p.nx()).map(|i| p.Cd[(0, i)] * q.x0[i]).sum::<f64>());
    }
    y
}
