//! The open-loop linearisation of the flash drum at the spec §5 steady state
//! (`gmpc linearize examples/flash.gpm --process FlashLMPC`, inputs = the two stems, outputs =
//! P [bar] and level): the 9 eigenvalues and the steady-state gains of spec §5 to 3 significant
//! figures, D = 0, and Euler stability at Ts = 0.02 s (|1 + Ts λ| < 1; 0.6914 for the fastest mode).

use assert_cmd::Command;
use nalgebra::DMatrix;
use std::path::Path;

fn matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    let (n, m) = (rows.len(), rows.first().map_or(0, Vec::len));
    DMatrix::from_fn(n, m, |i, j| rows[i][j])
}

fn assert_3sf(what: &str, value: f64, expected: f64) {
    let unit = 10f64.powf(expected.abs().log10().floor() - 2.0);
    assert!(
        (value - expected).abs() <= 0.5 * unit,
        "{what}: {value} vs spec {expected} (3 s.f.)"
    );
}

#[test]
fn open_loop_eigenvalues_and_gains_match_spec_section_5() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("lin.json");
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .arg("linearize")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flash.gpm"))
        .args(["--process", "FlashLMPC", "--inputs", "F.V1.stem,F.V2.stem"])
        .args([
            "--outputs",
            "F.Drum.P,F.Drum.level",
            "--all-states",
            "--out",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lin: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let a = matrix(&lin["A"]);
    let b = matrix(&lin["B"]);
    let c = matrix(&lin["C"]);
    let d = matrix(&lin["D"]);
    assert_eq!((a.nrows(), b.ncols(), c.nrows()), (9, 2, 2));
    assert!(d.iter().all(|&x| x == 0.0), "D = {d}");

    // Eigenvalues computed here from A (not the JSON's list), real, sorted.
    let eig = a.clone().complex_eigenvalues();
    let mut lambda: Vec<f64> = eig
        .iter()
        .map(|z| {
            assert!(z.im.abs() < 1e-9 * z.re.abs(), "complex eigenvalue {z}");
            z.re
        })
        .collect();
    lambda.sort_by(f64::total_cmp);
    let spec = [
        -15.43, -0.1459, -0.08736, -0.04315, -0.03426, -0.02195, -0.01845, -0.01192, -0.000806,
    ];
    for (k, (&l, &s)) in lambda.iter().zip(&spec).enumerate() {
        assert_3sf(&format!("eigenvalue {k}"), l, s);
    }
    let euler = lambda
        .iter()
        .map(|l| (1.0 + 0.02 * l).abs())
        .fold(0.0, f64::max);
    assert!(euler < 1.0);
    // The fastest mode is the one the spec quotes: |1 + Ts λ_min| = 0.6914.
    assert_3sf("|1 + Ts λ_fast|", (1.0 + 0.02 * lambda[0]).abs(), 0.6914);

    // Steady-state gains G = −C A⁻¹ B: ∂P/∂s1 = −5.371 bar, ∂P/∂s2 = 0, ∂level/∂s1 = +20.06,
    // ∂level/∂s2 = −16.91.
    let g = -(&c * a.lu().solve(&b).expect("A nonsingular"));
    assert_3sf("dP/ds1", g[(0, 0)], -5.371);
    assert!(
        g[(0, 1)].abs() < 1e-6 * g[(0, 0)].abs(),
        "dP/ds2 = {}",
        g[(0, 1)]
    );
    assert_3sf("dlevel/ds1", g[(1, 0)], 20.06);
    assert_3sf("dlevel/ds2", g[(1, 1)], -16.91);
}
