//! Consistent initialisation of one large sparse block: Bratu's problem (`n` unknowns, one
//! strongly connected block, tridiagonal Jacobian) from the constant guess 2, five Newton
//! iterations to the default tolerance. Includes building the initialiser (pattern, symbolic
//! LU analysis) once per solve, as `initialise` does.
//!
//! `cargo bench -p gmpc-runtime --bench init`

#[path = "../tests/models/bratu.rs"]
mod bratu;

use bratu::Bratu;
use gmpc_runtime::{InitOptions, InitSpec, initialise};

fn main() {
    divan::main();
}

#[divan::bench(args = [1_000, 10_000])]
fn bratu_block(bencher: divan::Bencher, n: usize) {
    let dae = Bratu { n, lambda: 1.0 };
    bencher.bench_local(|| {
        let mut y = vec![2.0; n];
        let report = initialise(
            &dae,
            0.0,
            &mut y,
            &[],
            &InitSpec::fixed(0),
            None,
            &InitOptions::default(),
        )
        .expect("Bratu at λ = 1 converges from 2");
        divan::black_box((report.iterations, y[n / 2]))
    });
}
