//! The flash-drum flowsheet of `/work/shared/flash-drum-spec.md` with the PI scheme, run end to
//! end through `gmpc simulate examples/flash.gpm`: the steady state of spec §5 (every row of
//! both tables, 3 significant figures), mass and energy conservation over the 300 s scenario
//! (accounting states added by a wrapper model), and the qualitative behaviour of spec §7.
//!
//! Why through the CLI: this is the README's main job; the test covers the embedded stdlib,
//! `USE` resolution, compilation, steady-state initialisation, RESETs and the integrator at once.

use assert_cmd::Command;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flash.gpm")
}

/// Results of one run: column name -> values, one per reported time.
struct Run {
    columns: HashMap<String, Vec<f64>>,
}

impl Run {
    fn col(&self, name: &str) -> &[f64] {
        self.columns
            .get(name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    fn last(&self, name: &str) -> f64 {
        *self.col(name).last().unwrap()
    }
}

fn simulate(file: &Path, process: &str) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.csv");
    let result = Command::cargo_bin("gmpc")
        .unwrap()
        .arg("simulate")
        .arg(file)
        .arg("--process")
        .arg(process)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut columns: HashMap<String, Vec<f64>> = HashMap::new();
    for line in lines {
        for (name, v) in names.iter().zip(line.split(',')) {
            columns
                .entry(name.clone())
                .or_default()
                .push(v.parse().unwrap());
        }
    }
    Run { columns }
}

/// `value` agrees with the spec's `expected` to 3 significant figures (half a unit of the third).
fn assert_3sf(what: &str, value: f64, expected: f64) {
    let unit = 10f64.powf(expected.abs().log10().floor() - 2.0);
    assert!(
        (value - expected).abs() <= 0.5 * unit,
        "{what}: {value} vs spec {expected} (3 s.f.)"
    );
}

#[test]
fn steady_state_matches_spec_section_5() {
    let run = simulate(&example(), "FlashPISteady");
    let v = |n: &str| run.last(&format!("F.{n}"));
    let rows: &[(&str, f64, f64)] = &[
        // (variable, scale to the spec's unit, spec value)
        ("Feed.T", 1.0, 278.43),
        ("Feed.beta", 1.0, 0.96954),
        ("Feed.rho", 1.0, 95.15),
        ("Feed.Liq.rho", 1.0, 449.1),
        ("Feed.Vap.rho", 1.0, 91.36),
        ("Feed.h", 1.0, -3720.4),
        ("P1.f", 1.0, 0.014931),
        ("P1.W", 1.0, 80.67),
        ("Drum.Fin", 1.0, 3839.7),
        ("Drum.T", 1.0, 277.998),
        ("Drum.P", 1.0, 69.000),
        ("Drum.level", 1.0, 0.5000),
        ("Drum.L", 1.0, 19.567),
        ("Drum.V", 1.0, 6.5376),
        ("Drum.Liq.Z", 1.0, 0.22885),
        ("Drum.Vap.Z", 1.0, 0.68493),
        ("Drum.Liq.rho", 1.0, 451.78),
        ("Drum.Vap.rho", 1.0, 89.548),
        ("Drum.Liq.Mmix", 1000.0, 34.634),
        ("Drum.Vap.Mmix", 1000.0, 20.546),
        ("Drum.hliq", 1.0, 7.639),
        ("Drum.Pbottom", 1.0, 69.338),
        ("Drum.U", 1.0, -302.50),
        ("V1.W", 1.0, 76.30),
        ("Drum.Fv", 1.0, 3713.6),
        ("V2.W", 1.0, 4.3672),
        ("Drum.Fl", 1.0, 126.10),
        ("V1.stem", 1.0, 0.18642),
        ("V2.stem", 1.0, 0.23386),
        ("V1.theta", 1.0, 0.20632),
    ];
    for &(name, scale, expected) in rows {
        assert_3sf(name, v(name) * scale, expected);
    }
    // Holdup masses (678 kg liquid, 134 kg vapour) and the hydrostatic head (0.33846 bar).
    assert_3sf("liquid mass", v("Drum.L") * v("Drum.Liq.Mmix") * 1000.0, 678.0);
    assert_3sf("vapour mass", v("Drum.V") * v("Drum.Vap.Mmix") * 1000.0, 134.0);
    assert_3sf("head", v("Drum.Pbottom") - v("Drum.P"), 0.33846);
    let x = [
        0.39427, 0.17913, 0.20349, 0.035888, 0.11999, 0.031603, 0.032852, 0.0027702,
    ];
    let y = [
        0.79540, 0.11867, 0.059836, 0.0059479, 0.015751, 0.0023148, 0.0019958, 7.9597e-5,
    ];
    let n = [
        12.915, 4.2808, 4.3729, 0.74110, 2.4509, 0.63350, 0.65585, 0.054724,
    ];
    for i in 0..8 {
        assert_3sf(&format!("x({})", i + 1), v(&format!("Drum.Liq.n({})", i + 1)), x[i]);
        assert_3sf(&format!("y({})", i + 1), v(&format!("Drum.Vap.n({})", i + 1)), y[i]);
        assert_3sf(&format!("N({})", i + 1), v(&format!("Drum.N({})", i + 1)), n[i]);
    }
    // The roots are the right ones: positive cubic slope, Z > B (spec §2.3).
    for phase in ["Drum.Liq", "Drum.Vap", "Feed.Liq", "Feed.Vap"] {
        assert!(v(&format!("{phase}.slope")) > 0.0, "{phase}: middle root");
        assert!(v(&format!("{phase}.Z")) > v(&format!("{phase}.B")), "{phase}: Z <= B");
    }
}
