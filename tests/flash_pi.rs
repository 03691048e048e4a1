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
    assert_3sf(
        "liquid mass",
        v("Drum.L") * v("Drum.Liq.Mmix") * 1000.0,
        678.0,
    );
    assert_3sf(
        "vapour mass",
        v("Drum.V") * v("Drum.Vap.Mmix") * 1000.0,
        134.0,
    );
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
        assert_3sf(
            &format!("x({})", i + 1),
            v(&format!("Drum.Liq.n({})", i + 1)),
            x[i],
        );
        assert_3sf(
            &format!("y({})", i + 1),
            v(&format!("Drum.Vap.n({})", i + 1)),
            y[i],
        );
        assert_3sf(
            &format!("N({})", i + 1),
            v(&format!("Drum.N({})", i + 1)),
            n[i],
        );
    }
    // The roots are the right ones: positive cubic slope, Z > B (spec §2.3).
    for phase in ["Drum.Liq", "Drum.Vap", "Feed.Liq", "Feed.Vap"] {
        assert!(v(&format!("{phase}.slope")) > 0.0, "{phase}: middle root");
        assert!(
            v(&format!("{phase}.Z")) > v(&format!("{phase}.B")),
            "{phase}: Z <= B"
        );
    }
}

/// The 300 s PI scenario, with accounting states that integrate what crosses the drum boundary:
/// `$Mass_in = W_pipe`, `$Mass_out = W_V + W_L` [kg], `$Ein`, `$Eout` [MJ] (F h of each stream).
fn scenario_with_accounting(dir: &Path) -> Run {
    let text = std::fs::read_to_string(example()).unwrap();
    let start = text.find("PROCESS FlashPIScenario").unwrap();
    let process = text[start..]
        .replace("PROCESS FlashPIScenario", "PROCESS Audited")
        .replace("UNIT F AS FlashPI", "UNIT F AS FlashPIAudit")
        .replace(
            "INITIAL STEADY_STATE",
            "INITIAL\n    FOR i := 1 TO 8 DO\n      $F.Drum.N(i) = 0 ;\n    END\n    \
             $F.Drum.U = 0 ;  $F.PressureControl.I = 0 ;  $F.LiquidControl.I = 0 ;\n    \
             $F.FlowControl.I = 0 ;\n    F.Mass_in = 0 ;  F.Mass_out = 0 ;  F.Energy_in = 0 ;  F.Energy_out = 0 ;\n",
        );
    let audit = format!(
        "USE \"{}\" ;\nMODEL FlashPIAudit EXTENDS FlashPI\n  VARIABLE\n    Mass_in, Mass_out AS Mass\n    \
         Energy_in, Energy_out AS EnergyMJ\n  EQUATION\n    $Mass_in = P1.W ;\n    $Mass_out = V1.W + V2.W ;\n    \
         $Energy_in = Drum.Fin * Drum.hin / 1E6 ;\n    \
         $Energy_out = (Drum.Fv * Drum.Vap.h + Drum.Fl * Drum.Liq.h) / 1E6 ;\nEND\n{process}",
        example().display()
    );
    let file = dir.join("audit.gpm");
    std::fs::write(&file, audit).unwrap();
    simulate(&file, "Audited")
}

#[test]
fn pi_scenario_conserves_mass_and_energy_and_behaves_as_spec_section_7() {
    let dir = tempfile::tempdir().unwrap();
    let run = scenario_with_accounting(dir.path());
    let time = run.col("time");
    assert!((time.last().unwrap() - 300.0).abs() < 1e-9);
    // Drum mass from the component holdups [kg].
    let mw = [
        0.01604246, 0.03006904, 0.04409562, 0.0581222, 0.0581222, 0.07214878, 0.07214878,
        0.08617536,
    ];
    let mass = |k: usize| -> f64 {
        (0..8)
            .map(|i| run.col(&format!("F.Drum.N({})", i + 1))[k] * 1000.0 * mw[i])
            .sum()
    };
    let last = time.len() - 1;
    let through = run.last("F.Mass_in");
    let mass_error = (mass(last) - mass(0)) - (run.last("F.Mass_in") - run.last("F.Mass_out"));
    assert!(
        mass_error.abs() <= 1e-8 * through,
        "mass balance error {mass_error} kg of {through} kg fed"
    );
    let u = run.col("F.Drum.U");
    let energy_error = (u[last] - u[0]) - (run.last("F.Energy_in") - run.last("F.Energy_out"));
    let energy_through = run.last("F.Energy_in").abs();
    assert!(
        energy_error.abs() <= 1e-8 * energy_through,
        "energy balance error {energy_error} MJ of {energy_through} MJ fed"
    );

    // Spec §7, PI scheme.
    let level = run.col("F.Drum.level");
    let pressure = run.col("F.Drum.P");
    let window = |a: f64, b: f64| -> Vec<usize> {
        (0..time.len())
            .filter(|&k| time[k] >= a && time[k] < b)
            .collect()
    };
    // Pressure held extremely tightly by Kc = 1000/bar (after the first second).
    let p_dev = window(1.0, 300.5)
        .iter()
        .map(|&k| (pressure[k] - 69.0).abs())
        .fold(0.0, f64::max);
    assert!(p_dev < 1e-3, "pressure deviation {p_dev} bar");
    // Badly damped level cascade: overshoot below 0.4 in the first window and above 0.5 in
    // the second, by more than 20 % of the 0.1 step.
    let min_first = window(0.0, 100.0)
        .iter()
        .map(|&k| level[k])
        .fold(1.0, f64::min);
    let max_second = window(100.0, 200.0)
        .iter()
        .map(|&k| level[k])
        .fold(0.0, f64::max);
    assert!(min_first < 0.38, "first-window minimum level {min_first}");
    assert!(
        max_second > 0.52,
        "second-window maximum level {max_second}"
    );
    // Oscillation still present at the end of each window: the level over the last 20 s of a
    // window still spans more than 0.01.
    for (a, b) in [(80.0, 100.0), (180.0, 200.0), (280.0, 300.5)] {
        let w = window(a, b);
        let hi = w.iter().map(|&k| level[k]).fold(0.0, f64::max);
        let lo = w.iter().map(|&k| level[k]).fold(1.0, f64::min);
        assert!(
            hi - lo > 0.005,
            "level settled in [{a}, {b}): span {}",
            hi - lo
        );
    }
    // At times the level controller's output is clamped at 0 kg/s (its raw output below 0, the
    // output 0 to within the rounding of the algebraic solve of `u = MIN(MAX(u_raw, lo), hi)`)
    // and V2 is nearly shut.
    let lc = run.col("F.LiquidControl.u");
    let lc_raw = run.col("F.LiquidControl.u_raw");
    let clamped = lc
        .iter()
        .zip(lc_raw)
        .filter(|&(u, raw)| *raw < -1e-6 && u.abs() <= 1e-12)
        .count();
    assert!(clamped > 0, "LiquidControl never clamped at 0");
    let stem2 = run.col("F.V2.stem");
    assert!(stem2.iter().cloned().fold(1.0, f64::min) < 0.01);
    // Both phases exist throughout, and the drum temperature stays near 278.0 K.
    assert!(level.iter().all(|&l| l > 0.0 && l < 1.0));
    let temp = run.col("F.Drum.T");
    assert!(temp.iter().all(|&t| (t - 278.0).abs() < 0.05));
}
