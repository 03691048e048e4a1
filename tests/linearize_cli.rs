//! `gmpc linearize` end to end: the CSTR of `examples/cstr.gpm` against its analytic Jacobian
//! (at the steady state and at a transient point after a RESET), the flowsheet's kept-state sets
//! of `language.md` (last section), the JSON keys, the summary, and every bad-input error.

use assert_cmd::Command;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn root(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `gmpc linearize` with `--out` and returns the JSON.
fn linearize_json(file: &str, args: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lin.json");
    let result = gmpc()
        .arg("linearize")
        .arg(root(file))
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(result.status.success(), "{}", stderr(&result));
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(vector).collect()
}

/// The CSTR of `examples/cstr.gpm` (R1.UA = 50 by SET, F = 0.1, Caf = 1 ASSIGNed):
/// `Ca' = F/V (Caf − Ca) − k Ca`, `T' = F/V (Tf − T) + (−dH)/(ρCp) k Ca + UA/(ρCp V) (Tc − T)`,
/// `k = k0 exp(−E/R / T)`.
struct Cstr {
    v: f64,
    k0: f64,
    eor: f64,
    dh: f64,
    rho_cp: f64,
    ua: f64,
    f: f64,
    caf: f64,
}

const CSTR: Cstr = Cstr {
    v: 0.1,
    k0: 7.2e10,
    eor: 8750.0,
    dh: -5.0e4,
    rho_cp: 239.0,
    ua: 50.0,
    f: 0.1,
    caf: 1.0,
};

impl Cstr {
    fn k(&self, t: f64) -> f64 {
        self.k0 * (-self.eor / t).exp()
    }

    /// (Ca', T') at states (Ca, T), inputs (Tc, Tf).
    fn f(&self, ca: f64, t: f64, tc: f64, tf: f64) -> [f64; 2] {
        let k = self.k(t);
        [
            self.f / self.v * (self.caf - ca) - k * ca,
            self.f / self.v * (tf - t)
                + (-self.dh) / self.rho_cp * k * ca
                + self.ua / (self.rho_cp * self.v) * (tc - t),
        ]
    }

    /// A over (Ca, T), B over (Tc, Tf): the analytic Jacobian of `f`.
    fn jacobian(&self, ca: f64, t: f64) -> ([[f64; 2]; 2], [[f64; 2]; 2]) {
        let k = self.k(t);
        let dk = k * self.eor / (t * t);
        let q = self.f / self.v;
        let h = -self.dh / self.rho_cp;
        let u = self.ua / (self.rho_cp * self.v);
        (
            [[-q - k, -dk * ca], [h * k, -q + h * dk * ca - u]],
            [[0.0, 0.0], [u, q]],
        )
    }
}

/// Entry-wise relative error below `tol`; reference zeros must be zero to 1e-12.
fn assert_close(got: &[Vec<f64>], want: &[[f64; 2]], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what} rows");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g.len(), w.len(), "{what} columns");
        for j in 0..w.len() {
            let err = (g[j] - w[j]).abs();
            let ok = if w[j] == 0.0 {
                err <= 1e-12
            } else {
                err <= tol * w[j].abs()
            };
            assert!(ok, "{what}[{i}][{j}] = {} but analytic {}", g[j], w[j]);
        }
    }
}

fn check_cstr(lin: &Value, tf: f64) {
    assert_eq!(strings(&lin["states"]), ["R1.Ca", "R1.T"]);
    assert_eq!(strings(&lin["inputs"]), ["R1.Tc", "R1.Tf"]);
    assert_eq!(strings(&lin["outputs"]), ["R1.T", "R1.Ca"]);
    let x = vector(&lin["x"]);
    let u = vector(&lin["u"]);
    assert_eq!(u, [300.0, tf]);
    let (a, b) = CSTR.jacobian(x[0], x[1]);
    assert_close(&matrix(&lin["A"]), &a, 1e-10, "A");
    assert_close(&matrix(&lin["B"]), &b, 1e-10, "B");
    assert_close(&matrix(&lin["C"]), &[[0.0, 1.0], [1.0, 0.0]], 1e-10, "C");
    assert_close(&matrix(&lin["D"]), &[[0.0, 0.0], [0.0, 0.0]], 1e-10, "D");
    assert_eq!(vector(&lin["y"]), [x[1], x[0]]);
    assert_eq!(lin["dropped_states"].as_array().unwrap().len(), 0);
    // Eigenvalues of the analytic 2x2 A: trace/2 ± sqrt((trace/2)^2 − det).
    let (tr, det) = (a[0][0] + a[1][1], a[0][0] * a[1][1] - a[0][1] * a[1][0]);
    let disc = tr * tr / 4.0 - det;
    let (re, im) = if disc >= 0.0 {
        ([tr / 2.0 - disc.sqrt(), tr / 2.0 + disc.sqrt()], [0.0, 0.0])
    } else {
        ([tr / 2.0; 2], [-(-disc).sqrt(), (-disc).sqrt()])
    };
    let eig: Vec<Vec<f64>> = matrix(&lin["eigenvalues"]);
    assert_eq!(eig.len(), 2);
    let scale = re[0].abs().max(im[1].abs());
    for k in 0..2 {
        assert!(
            (eig[k][0] - re[k]).abs() <= 1e-9 * scale && (eig[k][1] - im[k]).abs() <= 1e-9 * scale,
            "{eig:?} vs {re:?} + i {im:?}"
        );
    }
}

#[test]
fn cstr_steady_state_matches_the_analytic_jacobian() {
    let lin = linearize_json(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tc,R1.Tf", "--outputs", "R1.T,R1.Ca"],
    );
    assert_eq!(lin["time"], 0.0);
    check_cstr(&lin, 350.0);
    let x = vector(&lin["x"]);
    let xdot = vector(&lin["xdot"]);
    let f = CSTR.f(x[0], x[1], 300.0, 350.0);
    // STEADY_STATE: the affine term vanishes (to the initialisation's tolerance).
    assert!(xdot[0].abs() < 1e-8 && xdot[1].abs() < 1e-6, "{xdot:?}");
    assert!((xdot[1] - f[1]).abs() < 1e-9, "{xdot:?} vs {f:?}");
}

#[test]
fn cstr_after_the_feed_temperature_step_has_the_residual_as_affine_term() {
    // The schedule RESETs Tf := 355 at t = 20 (controller tasks skipped: open loop).
    let lin = linearize_json(
        "examples/cstr.gpm",
        &[
            "--inputs",
            "R1.Tc,R1.Tf",
            "--outputs",
            "R1.T,R1.Ca",
            "--at-time",
            "20",
        ],
    );
    assert_eq!(lin["time"], 20.0);
    check_cstr(&lin, 355.0);
    let x = vector(&lin["x"]);
    let xdot = vector(&lin["xdot"]);
    let f = CSTR.f(x[0], x[1], 300.0, 355.0);
    assert!(xdot[1] > 4.0, "T rises after the step: {xdot:?}");
    for i in 0..2 {
        assert!(
            (xdot[i] - f[i]).abs() <= 1e-10 * f[i].abs().max(1e-3),
            "xdot {xdot:?} vs residual {f:?}"
        );
    }
}

#[test]
fn json_has_every_key_and_summary_names_rows_and_columns() {
    let lin = linearize_json(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tc", "--outputs", "R1.T"],
    );
    for key in [
        "states",
        "inputs",
        "outputs",
        "A",
        "B",
        "C",
        "D",
        "xdot",
        "x",
        "u",
        "y",
        "dropped_states",
        "eigenvalues",
    ] {
        assert!(lin.get(key).is_some(), "missing {key}: {lin}");
    }
    let out = gmpc()
        .arg("linearize")
        .arg(root("examples/cstr.gpm"))
        .args(["--inputs", "R1.Tc", "--outputs", "R1.T"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    for part in [
        "A (2 x 2)",
        "B (2 x 1)",
        "R1.Ca",
        "R1.Tc",
        "eigenvalues of A",
        "dropped states: none",
    ] {
        assert!(text.contains(part), "missing {part:?} in\n{text}");
    }
}

fn dropped(lin: &Value) -> Vec<(String, String)> {
    lin["dropped_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            (
                d["name"].as_str().unwrap().to_string(),
                d["reason"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn flowsheet_kept_states_follow_the_choice_of_outputs() {
    // examples/flowsheet.gpm with fixed initial states: the runtime's STEADY_STATE
    // initialisation of the example itself fails (see the case file); the sets are structural.
    // language.md, last section: U = coolant temperature, Y = reactor temperature keeps the
    // reactor's NA and T; the holdup N is not moved by U, the drum is not seen by Y.
    let lin = linearize_json(
        "tests/cases/linearize/flowsheet_open_loop.gpm",
        &["--inputs", "P.R101.Tc", "--outputs", "P.R101.T"],
    );
    assert_eq!(strings(&lin["states"]), ["P.R101.NA", "P.R101.T"]);
    let d = dropped(&lin);
    assert_eq!(d.len(), 3, "{d:?}");
    assert!(
        d.contains(&("P.R101.N".into(), "not moved by U".into())),
        "{d:?}"
    );
    let drum: Vec<_> = d.iter().filter(|(n, _)| n.starts_with("P.V201.")).collect();
    assert_eq!(drum.len(), 2, "{d:?}");
    assert!(drum.iter().all(|(_, r)| r == "not seen by Y"), "{d:?}");

    // Y = vapour purity keeps the drum states too.
    let lin = linearize_json(
        "tests/cases/linearize/flowsheet_open_loop.gpm",
        &["--inputs", "P.R101.Tc", "--outputs", "P.V201.Vap.xA"],
    );
    assert_eq!(
        strings(&lin["states"]),
        ["P.R101.NA", "P.R101.T", "P.V201.ML", "P.V201.NA"]
    );

    // --all-states keeps all five, none dropped.
    let lin = linearize_json(
        "tests/cases/linearize/flowsheet_open_loop.gpm",
        &[
            "--inputs",
            "P.R101.Tc",
            "--outputs",
            "P.R101.T",
            "--all-states",
        ],
    );
    assert_eq!(lin["states"].as_array().unwrap().len(), 5);
    assert!(dropped(&lin).is_empty());
    assert_eq!(matrix(&lin["A"]).len(), 5);
}

/// Runs a failing `gmpc linearize` and returns its stderr (exit code `code` asserted: 2 for an
/// argument the model refuses, 1 for the model's own errors).
fn failure(file: &str, args: &[&str], code: i32) -> String {
    let out = gmpc()
        .arg("linearize")
        .arg(root(file))
        .args(args)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(code), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn an_input_that_is_not_assigned_is_e301() {
    let err = failure(
        "examples/cstr.gpm",
        &["--inputs", "R1.T", "--outputs", "R1.Ca"],
        2,
    );
    assert!(
        err.contains("E301") && err.contains("`R1.T` is not ASSIGNed"),
        "{err}"
    );
    assert!(err.contains("R1.Tc"), "lists the ASSIGNed variables: {err}");
}

#[test]
fn unknown_names_are_e302_with_a_suggestion() {
    let err = failure(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tcc", "--outputs", "R1.T"],
        2,
    );
    assert!(
        err.contains("E302") && err.contains("did you mean `R1.Tc`?"),
        "{err}"
    );
    let err = failure(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tc", "--outputs", "R1.Tx"],
        2,
    );
    assert!(
        err.contains("E302") && err.contains("output `R1.Tx`"),
        "{err}"
    );
}

#[test]
fn an_output_without_a_state_is_e304() {
    let err = failure(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tc", "--outputs", "R1.Tf"],
        1,
    );
    assert!(err.contains("E304") && err.contains("`R1.Tf`"), "{err}");
}

#[test]
fn a_singular_gz_at_the_point_is_e308() {
    let err = failure(
        "tests/cases/linearize/singular_gz.gpm",
        &["--inputs", "M.u", "--outputs", "M.x"],
        1,
    );
    assert!(err.contains("E308") && err.contains("`M.z`"), "{err}");
}

#[test]
fn a_realisation_needing_the_input_derivative_is_refused() {
    // The compiler's index reduction already finds that x = u needs u' (E204).
    let err = failure(
        "tests/cases/linearize/input_derivative.gpm",
        &["--inputs", "M.u", "--outputs", "M.x"],
        1,
    );
    assert!(
        err.contains("E204") && err.contains("derivative of the input `M.u`"),
        "{err}"
    );
}

#[test]
fn at_time_past_a_continue_until_is_e420() {
    let err = failure(
        "examples/cstr.gpm",
        &["--inputs", "R1.Tc", "--outputs", "R1.T", "--at-time", "25"],
        2,
    );
    assert!(
        err.contains("E420") && err.contains("CONTINUE UNTIL"),
        "{err}"
    );
}

#[test]
fn a_linearise_task_writes_its_file_during_simulate() {
    // The case's schedule: CONTINUE FOR 3, LINEARISE TcToT (FILE "tc_t.json", relative to the
    // working directory), CONTINUE FOR 5, RESET, CONTINUE FOR 5.
    let dir = tempfile::tempdir().unwrap();
    let case = root("tests/cases/linearize/flowsheet_open_loop.gpm");
    let out = gmpc()
        .current_dir(dir.path())
        .arg("simulate")
        .arg(&case)
        .args(["--out", "results.csv"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(
            "t = 3: LINEARISE TcToT: 2 states (3 dropped), 1 inputs, 1 outputs written to tc_t.json"
        ),
        "{err}"
    );
    let task: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("tc_t.json")).unwrap())
            .unwrap();
    assert_eq!(task["time"], 3.0);
    assert_eq!(strings(&task["states"]), ["P.R101.NA", "P.R101.T"]);
    assert_eq!(strings(&task["inputs"]), ["P.R101.Tc"]);
    assert_eq!(strings(&task["outputs"]), ["P.R101.T"]);
    // The same point reached by `gmpc linearize --at-time 3` gives the same model.
    let cli = linearize_json(
        "tests/cases/linearize/flowsheet_open_loop.gpm",
        &[
            "--inputs",
            "P.R101.Tc",
            "--outputs",
            "P.R101.T",
            "--at-time",
            "3",
        ],
    );
    for key in ["A", "B", "C", "D"] {
        let (a, b) = (matrix(&task[key]), matrix(&cli[key]));
        for (ra, rb) in a.iter().zip(&b) {
            for (x, y) in ra.iter().zip(rb) {
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1e-9),
                    "{key}: {a:?} vs {b:?}"
                );
            }
        }
    }
    let xdot = vector(&task["xdot"]);
    assert!(
        xdot.iter().any(|v| v.abs() > 1e-3),
        "a transient point: {xdot:?}"
    );
}

#[test]
fn a_failing_linearise_task_stops_the_run_with_its_code() {
    // An output that depends on no state (an ASSIGNed feed temperature): E304 at t = 3.
    let text = std::fs::read_to_string(root("tests/cases/linearize/flowsheet_open_loop.gpm"))
        .unwrap()
        .replace("OUTPUTS P.R101.T ;  FILE", "OUTPUTS P.Feed.Out.T ;  FILE");
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("bad_linearise.gpm");
    std::fs::write(&case, text).unwrap();
    let out = gmpc()
        .current_dir(dir.path())
        .arg("simulate")
        .arg(&case)
        .args(["--out", "results.csv"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("LINEARISE TcToT: E304") && err.contains("`P.Feed.Out.T`"),
        "{err}"
    );
    assert!(!dir.path().join("tc_t.json").exists());
    assert!(
        err.contains("t = 3 reached"),
        "the run stops at the task: {err}"
    );
}
