//! The embedded standard library (`stdlib/*.gpm`, `compiler/src/library.rs::STDLIB`): every file
//! checks clean through `USE "stdlib/…"` from a file anywhere on disk, every model compiles to a
//! square DAE in a small PROCESS, and the property model and the flow laws reproduce independent
//! reference numbers (spec §2.2/§3.3/§3.5/§3.6, computed by the spec's Python implementation).

use assert_cmd::Command;
use std::path::Path;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn every_stdlib_file_checks_clean_when_used_from_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    for file in ["types", "thermo", "units", "control", "cstr"] {
        let path = write(
            dir.path(),
            &format!("use_{file}.gpm"),
            &format!("USE \"stdlib/{file}.gpm\" ;\n"),
        );
        let out = gmpc().arg("check").arg(&path).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{file}: {err}");
        assert!(!err.contains("Error"), "{file}: {err}");
    }
}

/// One small PROCESS per stdlib model (inputs ASSIGNed, states given): each compiles to a
/// square DAE and simulates for a short time (the Source's 20-equation flash needs the
/// operating-point guesses of `examples/flash.gpm`; it is solved in `tests/flash_pi.rs`).
#[test]
fn every_stdlib_model_compiles_and_runs_in_a_process() {
    let dir = tempfile::tempdir().unwrap();
    let processes = [
        (
            "Source",
            "UNIT S AS Source\n  PRESET S.T := 278.4 ; S.beta := 0.97 ; S.Liq.Z := 0.23 ; S.Vap.Z := 0.68 ;\n    S.Liq.ln_n(1) := -0.93 ; S.Liq.ln_n(2) := -1.72 ; S.Liq.ln_n(3) := -1.59 ; S.Liq.ln_n(4) := -3.33 ;\n    S.Liq.ln_n(5) := -2.12 ; S.Liq.ln_n(6) := -3.45 ; S.Liq.ln_n(7) := -3.42 ; S.Liq.ln_n(8) := -5.89 ;\n    S.Vap.ln_n(1) := -0.23 ; S.Vap.ln_n(2) := -2.13 ; S.Vap.ln_n(3) := -2.82 ; S.Vap.ln_n(4) := -5.12 ;\n    S.Vap.ln_n(5) := -4.15 ; S.Vap.ln_n(6) := -6.07 ; S.Vap.ln_n(7) := -6.22 ; S.Vap.ln_n(8) := -9.44 ;\n    S.Liq.A := 2.0 ; S.Vap.A := 0.9 ; S.Liq.B := 0.15 ; S.Vap.B := 0.08 ;\n    S.Liq.sqam := 0.9 ; S.Vap.sqam := 0.5 ; S.Liq.bm := 5E-5 ; S.Vap.bm := 2.9E-5 ;\n    S.Liq.Lam := 1.26 ; S.Vap.Lam := 0.3 ;",
        ),
        (
            "Pipe",
            "UNIT P AS Pipe\n  ASSIGN P.Pin := 70 ; P.Pout := 69 ; P.rho_in := 95.1525804 ;",
        ),
        (
            "GasValve",
            "UNIT V AS GasValve\n  ASSIGN V.Pin := 69 ; V.Pout := 68 ; V.rho_in := 89.5482191 ; V.stem := 0.186419395 ;",
        ),
        (
            "LiquidValve",
            "UNIT V AS LiquidValve\n  ASSIGN V.Pin := 69.3384603 ; V.Pout := 68 ; V.rho_in := 451.781463 ; V.stem := 0.233858668 ;",
        ),
        ("Sink", "UNIT S AS Sink"),
        (
            "PI",
            "UNIT C AS PI\n  SET C.Kc := 2 ; C.Ti := 4 ; C.lo := 0 ; C.hi := 1 ;\n  ASSIGN C.PV := 1.5 ; C.SP := 1.0 ;\n  INITIAL C.I = 0 ;",
        ),
        (
            "CSTR",
            "UNIT R AS CSTR\n  ASSIGN R.F := 0.1 ; R.Caf := 1.0 ; R.Tf := 350 ; R.Tc := 300 ;\n  INITIAL R.Ca = 0.5 ; R.T = 350 ;",
        ),
    ];
    for (model, body) in processes {
        let text = format!(
            "USE \"stdlib/units.gpm\" ;\nUSE \"stdlib/control.gpm\" ;\nUSE \"stdlib/cstr.gpm\" ;\n\
             PROCESS Run{model}\n  {body}\n  SCHEDULE CONTINUE FOR 1\nEND\n"
        );
        let path = write(dir.path(), &format!("{model}.gpm"), &text);
        let out = gmpc()
            .args(["compile", "--emit", "dae"])
            .arg(&path)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{model}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // Square: one equation per state and algebraic unknown (the inputs are ASSIGNed).
        let counts = stdout
            .lines()
            .find(|l| l.starts_with("counts:"))
            .unwrap_or_else(|| panic!("{model}: no counts line in {stdout}"));
        let count = |key: &str| -> usize {
            let at = counts.find(key).unwrap() + key.len() + 1;
            counts[at..]
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        assert_eq!(
            count("equations"),
            count("states") + count("algebraic"),
            "{model}: {counts}"
        );
        if model == "Source" {
            continue;
        }
        let csv = dir.path().join(format!("{model}.csv"));
        let run = gmpc()
            .arg("simulate")
            .arg(&path)
            .arg("--out")
            .arg(&csv)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{model}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
}

/// The value of `name` in the first row of a results CSV.
fn first_row(csv: &Path, name: &str) -> f64 {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == name).expect(name);
    lines
        .next()
        .unwrap()
        .split(',')
        .nth(k)
        .unwrap()
        .parse()
        .unwrap()
}

fn run_first_row(body: &str, names: &[&str]) -> Vec<f64> {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "USE \"stdlib/units.gpm\" ;\nUSE \"stdlib/control.gpm\" ;\nPROCESS Probe\n  {body}\n  \
         SCHEDULE CONTINUE FOR 0.1\nEND\n"
    );
    let path = write(dir.path(), "probe.gpm", &text);
    let csv = dir.path().join("probe.csv");
    let run = gmpc()
        .arg("simulate")
        .arg(&path)
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    names.iter().map(|n| first_row(&csv, n)).collect()
}

fn close(what: &str, value: f64, expected: f64, rel: f64) {
    assert!(
        (value - expected).abs() <= rel * expected.abs(),
        "{what}: {value} vs {expected}"
    );
}

#[test]
fn peng_robinson_phase_matches_the_reference_at_the_drum_state() {
    // Liquid of spec §5 at 277.998 K, 69 bar: Z_L = 0.22885, ρ_L = 451.78 kg/m3, M = 34.634 g/mol;
    // the reference's u_L = -13795.7 J/mol and K_C1 = φ_L/φ_V = 2.01738 (independent Python
    // implementation of spec §2.2).
    let x: [f64; 8] = [
        0.39427, 0.17913, 0.20349, 0.035888, 0.11999, 0.031603, 0.032852, 0.0027702,
    ];
    let mut body =
        String::from("UNIT Liq AS PRPhase\n  ASSIGN Liq.T := 277.998 ; Liq.P := 69.0 ;\n");
    for (i, xi) in x.iter().enumerate() {
        body.push_str(&format!("    Liq.ln_n({}) := {} ;\n", i + 1, xi.ln()));
    }
    body.push_str("  PRESET Liq.Z := 0.23 ; Liq.B := 0.15 ; Liq.A := 2.0 ; Liq.Lam := 1.26 ; Liq.sqam := 0.9 ; Liq.bm := 5E-5 ;");
    let v = run_first_row(
        &body,
        &[
            "Liq.Z",
            "Liq.rho",
            "Liq.Mmix",
            "Liq.u",
            "Liq.slope",
            "Liq.lnphi(1)",
        ],
    );
    close("Z_L", v[0], 0.228846, 1e-5);
    close("rho_L", v[1], 451.7776, 1e-5);
    close("M_L", v[2] * 1000.0, 34.634, 1e-4);
    close("u_L", v[3], -13795.74, 1e-5);
    assert!(v[4] > 0.0, "liquid root has a negative cubic slope");
    // ln φ_C1 of the liquid is ln K_C1 + ln φ_C1^V; checked through the drum test, here its sign:
    // methane is supercritical and enriched in the vapour, so its liquid φ exceeds 1.
    assert!(v[5] > 0.0);
}

#[test]
fn flow_laws_reproduce_the_spec_operating_point() {
    let pipe = run_first_row(
        "UNIT P AS Pipe\n  ASSIGN P.Pin := 70 ; P.Pout := 69 ; P.rho_in := 95.1525804 ;",
        &["P.f", "P.W"],
    );
    close("Darcy f", pipe[0], 0.014931, 1e-4);
    close("W_p", pipe[1], 80.6668, 1e-5);
    let gas = run_first_row(
        "UNIT V AS GasValve\n  ASSIGN V.Pin := 69 ; V.Pout := 68 ; V.rho_in := 89.5482191 ; \
         V.stem := 0.186419395 ;",
        &["V.theta", "V.W"],
    );
    close("theta", gas[0], 0.20632, 1e-4);
    close("W_V", gas[1], 76.30, 1e-3);
    let liq = run_first_row(
        "UNIT V AS LiquidValve\n  ASSIGN V.Pin := 69.3384603 ; V.Pout := 68 ; \
         V.rho_in := 451.781463 ; V.stem := 0.233858668 ;",
        &["V.W"],
    );
    close("W_L", liq[0], 4.3672, 1e-4);
}

#[test]
fn pi_clamps_and_back_calculates() {
    // Direct action, PV above SP by 0.5: u_raw = 0.2 + 2 (0.5 + I/4) = 1.2 at I = 0 → u = hi = 1,
    // dI/dt = e + (u − u_raw)/Kc = 0.5 − 0.1 = 0.4 (back-calculation).
    let v = run_first_row(
        "UNIT C AS PI\n  SET C.Kc := 2 ; C.Ti := 4 ; C.bias := 0.2 ; C.lo := 0 ; C.hi := 1 ;\n  \
         ASSIGN C.PV := 1.5 ; C.SP := 1.0 ;\n  INITIAL C.I = 0 ;",
        &["C.u_raw", "C.u", "C.e"],
    );
    close("u_raw", v[0], 1.2, 1e-12);
    close("u", v[1], 1.0, 1e-12);
    close("e", v[2], 0.5, 1e-12);
    // Reverse action: e = SP − PV.
    let r = run_first_row(
        "UNIT C AS PI\n  SET C.Kc := 2 ; C.Ti := 4 ; C.bias := 0.5 ; C.action := -1 ;\n  \
         ASSIGN C.PV := 1.1 ; C.SP := 1.0 ;\n  INITIAL C.I = 0 ;",
        &["C.e", "C.u"],
    );
    close("reverse e", r[0], -0.1, 1e-9);
    close("reverse u", r[1], 0.3, 1e-9);
}
