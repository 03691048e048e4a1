//! `gmpc codegen` end to end: a problem file written by `gmpc_mpc::file` becomes `NAME_mpc.h`,
//! `NAME_mpc.c` and (with `--emit-test`) `main.c`, byte-identical to the library's output; the
//! files compile as strict C99 (when gcc is present); bad names, unreadable files and
//! unwritable directories give clear errors. The `.gpm` form (`FILE.gpm --controller NAME`):
//! the header documents the controller, generation is deterministic, a controller activated
//! later is linearised where the run is at its activation, and what the generated code cannot
//! express (a model that changes while running, measured disturbances, SOFT bounds, unknown
//! names) is refused with a reason. The closed-loop checks are in `codegen_closed_loop.rs`.

use assert_cmd::Command;
use gmpc_mpc::cdal::Settings;
use gmpc_mpc::codegen::{ControllerSpec, generate};
use gmpc_mpc::file::problem_to_json;
use gmpc_mpc::test_problems::afti16;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn problem_file(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("afti.json");
    std::fs::write(&path, problem_to_json(&afti16(10)).to_string()).unwrap();
    path
}

#[test]
fn writes_the_library_output_and_it_compiles() {
    let dir = tempfile::tempdir().unwrap();
    let file = problem_file(dir.path());
    let out = dir.path().join("gen");
    let result = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "afti", "--emit-test", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    // The problem file round-trips, so the CLI output equals the library's.
    let text = std::fs::read_to_string(&file).unwrap();
    let p = gmpc_mpc::file::parse_problem(&text).unwrap();
    let mut spec = ControllerSpec::new("afti", p, Settings::default());
    spec.source = format!("MPC problem file {}", file.display());
    let code = generate(&spec).unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("afti_mpc.h")).unwrap(),
        code.header
    );
    assert_eq!(
        std::fs::read_to_string(out.join("afti_mpc.c")).unwrap(),
        code.source
    );
    assert_eq!(
        std::fs::read_to_string(out.join("main.c")).unwrap(),
        code.test_main
    );
    if std::process::Command::new("gcc")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("SKIPPED: gcc not found; the generated files were not compiled");
        return;
    }
    let gcc = std::process::Command::new("gcc")
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ])
        .arg(out.join("afti_mpc.c"))
        .arg(out.join("main.c"))
        .arg("-o")
        .arg(out.join("afti"))
        .arg("-lm")
        .output()
        .unwrap();
    assert!(
        gcc.status.success(),
        "{}",
        String::from_utf8_lossy(&gcc.stderr)
    );
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = problem_file(dir.path());
    let bad_name = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "my-controller", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(bad_name.status.code(), Some(2), "a usage error");
    assert!(String::from_utf8_lossy(&bad_name.stderr).contains("not a C identifier"));

    let missing = gmpc()
        .arg("codegen")
        .arg(dir.path().join("nope.json"))
        .args(["--name", "c"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read"));

    // A regular file where the output directory should be.
    let blocker = dir.path().join("blocker");
    std::fs::write(&blocker, "x").unwrap();
    let unwritable = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "c", "--out"])
        .arg(blocker.join("sub"))
        .output()
        .unwrap();
    assert_eq!(unwritable.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&unwritable.stderr).contains("cannot create"));

    let no_name = gmpc().arg("codegen").arg(&file).output().unwrap();
    assert_eq!(no_name.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&no_name.stderr).contains("--name"));
}

const CSTR: &str = "examples/cstr_mpc.gpm";
const LMPC_OPTIONS: &str = "OPTIONS Linearisation := \"at_start\" ;  Solver := \"active_set\" ;";

/// `gmpc codegen FILE --controller C [extra…] --out DIR`.
fn codegen_gpm(
    file: &std::path::Path,
    controller: &str,
    extra: &[&str],
    out: &std::path::Path,
) -> std::process::Output {
    gmpc()
        .arg("codegen")
        .arg(file)
        .args(["--controller", controller])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The CSTR example with `edits` applied to its text, written into `dir`.
fn cstr_variant(dir: &std::path::Path, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(CSTR).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "`{from}` is not in {CSTR}");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("variant.gpm");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn gpm_controller_is_documented_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for out in [&a, &b] {
        let o = codegen_gpm(
            CSTR.as_ref(),
            "TempCtl",
            &["--process", "CSTR_LMPC", "--emit-test"],
            out,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        // The example's controller simulates with the active set: the C is CDAL, and says so.
        assert!(stderr(&o).contains("CDAL"), "{}", stderr(&o));
    }
    for f in ["TempCtl_mpc.h", "TempCtl_mpc.c", "main.c"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between two runs");
    }
    let h = std::fs::read_to_string(a.join("TempCtl_mpc.h")).unwrap();
    for needle in [
        "CONTROLLER TempCtl of PROCESS CSTR_LMPC",
        "initial point (t = 0 s",
        "Sample time: 5e-2 s",
        "NX = 2 states, NU = 1 inputs, NY = 1 outputs, horizon NH = 20",
        "x[0] R1.Ca [kmol/m3] lin",
        "x[1] R1.T [K] lin",
        // u_lin = the ASSIGNed 300 K; bounds 250..350 K as deviations, RATE 5 K per sample.
        "u[0] R1.Tc [K] lin 3e2 u-u_lin in [-5e1, 5e1] du in [-5e0, 5e0]",
        "r[0] R1.T [K] lin",
        "y-y_lin in [(-HUGE_VAL), HUGE_VAL]",
        "Scaling:",
        "int TempCtl_mpc_step(",
    ] {
        assert!(h.contains(needle), "header lacks `{needle}`:\n{h}");
    }
    // --name renames the files and functions; the C prefix must be an identifier.
    let renamed = codegen_gpm(
        CSTR.as_ref(),
        "TempCtl",
        &["--name", "cstr"],
        &dir.path().join("c"),
    );
    assert!(renamed.status.success(), "{}", stderr(&renamed));
    let h = std::fs::read_to_string(dir.path().join("c/cstr_mpc.h")).unwrap();
    assert!(h.contains("int cstr_mpc_step("));
    let bad = codegen_gpm(
        CSTR.as_ref(),
        "TempCtl",
        &["--name", "9lives"],
        &dir.path().join("d"),
    );
    assert_eq!(bad.status.code(), Some(2), "a usage error");
    assert!(
        stderr(&bad).contains("not a C identifier"),
        "{}",
        stderr(&bad)
    );
}

/// A controller activated at t = 0.5 after the coolant moved to 305 K is linearised at the
/// plant's point at t = 0.5 (the results of `gmpc simulate` at that time), not at t = 0.
#[test]
fn late_activation_linearises_at_the_run_point() {
    let dir = tempfile::tempdir().unwrap();
    let file = cstr_variant(
        dir.path(),
        &[
            (LMPC_OPTIONS, LMPC_OPTIONS),
            ("PROCESS CSTR_LMPC", "PROCESS CSTR_LATE"),
        ],
    );
    let text = std::fs::read_to_string(&file).unwrap();
    let late = text.rsplit_once("      ACTIVATE TempCtl\n").map(|(a, b)| {
        format!("{a}      RESET R1.Tc := 305.0 ; END\n      CONTINUE FOR 0.5\n      ACTIVATE TempCtl\n{b}")
    });
    std::fs::write(&file, late.unwrap()).unwrap();
    let out = dir.path().join("gen");
    let o = codegen_gpm(&file, "TempCtl", &["--process", "CSTR_LATE"], &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let h = std::fs::read_to_string(out.join("TempCtl_mpc.h")).unwrap();
    assert!(h.contains("linearised once at t = 0.5 s"), "{h}");
    assert!(h.contains("u[0] R1.Tc [K] lin 3.05e2"), "{h}");
    // The documented point is the simulated plant at t = 0.5.
    let csv = dir.path().join("run.csv");
    let sim = gmpc()
        .arg("simulate")
        .arg(&file)
        .args(["--process", "CSTR_LATE", "--vars", "R1.Ca,R1.T", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", stderr(&sim));
    let table = std::fs::read_to_string(&csv).unwrap();
    let row: Vec<f64> = table
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap())
                .collect::<Vec<f64>>()
        })
        .find(|r| r[0] == 0.5)
        .expect("a row at t = 0.5");
    let lin = |slot: &str| -> f64 {
        let line = h.lines().find(|l| l.contains(slot)).unwrap();
        let words: Vec<&str> = line.split_whitespace().collect();
        let k = words.iter().position(|w| *w == "lin").unwrap();
        words[k + 1].parse().unwrap()
    };
    for (slot, value) in [("x[0] R1.Ca", row[1]), ("x[1] R1.T", row[2])] {
        assert!(
            (lin(slot) - value).abs() <= 1e-12 * value.abs(),
            "{slot}: {} vs {value}",
            lin(slot)
        );
    }
    // It moved away from the t = 0 steady state (T ≈ 350 K).
    assert!((row[2] - 350.0).abs() > 1e-3, "T(0.5) = {}", row[2]);
}

#[test]
fn gpm_bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gen");
    // Successive linearisation: the generated code is for a fixed model.
    let sl = codegen_gpm(CSTR.as_ref(), "TempCtl", &["--process", "CSTR_SLMPC"], &out);
    assert_eq!(sl.status.code(), Some(1));
    let msg = stderr(&sl);
    assert!(
        msg.contains("E430")
            && msg.contains("every sample")
            && msg.contains("fixed model")
            && msg.contains("Linearisation := \"at_start\""),
        "{msg}"
    );
    // AFTI-16's controller has the default (every-sample) policy.
    let afti = codegen_gpm("examples/afti16.gpm".as_ref(), "Pitch", &[], &out);
    assert_eq!(afti.status.code(), Some(1));
    assert!(stderr(&afti).contains("fixed model"), "{}", stderr(&afti));
    assert!(!out.exists(), "nothing is written on an error");

    let unknown = codegen_gpm(CSTR.as_ref(), "Nope", &[], &out);
    assert_eq!(unknown.status.code(), Some(2), "a usage error");
    let msg = stderr(&unknown);
    assert!(
        msg.contains("no CONTROLLER `Nope`") && msg.contains("the controllers are: TempCtl"),
        "{msg}"
    );

    let process = codegen_gpm(CSTR.as_ref(), "TempCtl", &["--process", "Nope"], &out);
    assert_eq!(process.status.code(), Some(2), "a usage error");
    let msg = stderr(&process);
    assert!(
        msg.contains("no PROCESS `Nope`") && msg.contains("CSTR_SLMPC, CSTR_LMPC"),
        "{msg}"
    );

    let no_controller = gmpc().arg("codegen").arg(CSTR).output().unwrap();
    assert_eq!(no_controller.status.code(), Some(2));
    assert!(
        stderr(&no_controller)
            .contains("--controller NAME; the controllers of PROCESS CSTR_LMPC are: TempCtl"),
        "{}",
        stderr(&no_controller)
    );

    let missing = codegen_gpm(&dir.path().join("nope.gpm"), "TempCtl", &[], &out);
    assert_eq!(missing.status.code(), Some(2));
    assert!(
        stderr(&missing).contains("cannot read"),
        "{}",
        stderr(&missing)
    );

    let blocker = dir.path().join("blocker");
    std::fs::write(&blocker, "x").unwrap();
    let unwritable = codegen_gpm(CSTR.as_ref(), "TempCtl", &[], &blocker.join("sub"));
    assert_eq!(unwritable.status.code(), Some(2));
    assert!(
        stderr(&unwritable).contains("cannot create"),
        "{}",
        stderr(&unwritable)
    );

    // Measured disturbances change the model's affine term every sample: no C input for them.
    let dist = cstr_variant(
        dir.path(),
        &[(
            "CONTROLLED   R1.T   TARGET Tsp := 350.0  WEIGHT 1.0 ;\n    OPTIONS Linearisation := \"at_start\"",
            "CONTROLLED   R1.T   TARGET Tsp := 350.0  WEIGHT 1.0 ;\n    DISTURBANCE  R1.Tf ;\n    OPTIONS Linearisation := \"at_start\"",
        )],
    );
    let d = codegen_gpm(&dist, "TempCtl", &[], &out);
    assert_eq!(d.status.code(), Some(1));
    assert!(stderr(&d).contains("DISTURBANCE"), "{}", stderr(&d));

    // SOFT output bounds are generated (the C mirrors CDAL's soft pieces and has a RELAXED
    // status), not dropped.
    let soft = cstr_variant(
        dir.path(),
        &[(
            "WEIGHT 1.0 ;\n    OPTIONS Linearisation := \"at_start\"",
            "WEIGHT 1.0  UPPER 400.0  SOFT 1E3 ;\n    OPTIONS Linearisation := \"at_start\"",
        )],
    );
    let soft_out = dir.path().join("soft");
    let o = codegen_gpm(&soft, "TempCtl", &[], &soft_out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let c = std::fs::read_to_string(soft_out.join("TempCtl_mpc.c")).unwrap();
    let h = std::fs::read_to_string(soft_out.join("TempCtl_mpc.h")).unwrap();
    assert!(
        c.contains("SOFT_L1") && h.contains("TEMPCTL_MPC_RELAXED"),
        "{h}"
    );

    // Never activated: no point to linearise at.
    let idle = cstr_variant(dir.path(), &[(LMPC_OPTIONS, LMPC_OPTIONS)]);
    let text = std::fs::read_to_string(&idle).unwrap();
    let (head, tail) = text.rsplit_once("      ACTIVATE TempCtl\n").unwrap();
    std::fs::write(&idle, format!("{head}{tail}")).unwrap();
    let i = codegen_gpm(&idle, "TempCtl", &[], &out);
    assert_eq!(i.status.code(), Some(1));
    assert!(stderr(&i).contains("never ACTIVATEd"), "{}", stderr(&i));
    assert!(!out.exists());
}

/// `Linearisation := "named"` with one model taken where the controller starts is the same
/// fixed model as `at_start` (same point, same code): the same `.c`; two models are refused.
#[test]
fn one_named_model_is_a_fixed_model_two_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sl_options = "OPTIONS Linearisation := \"every_sample\" ;  Solver := \"active_set\" ;";
    let lin_start =
        "      LINEARISE Start INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"start.json\" ; END\n";
    let text = std::fs::read_to_string(CSTR).unwrap();
    let sl = &text[..text.find("PROCESS CSTR_LMPC").unwrap()];
    let named = |models: &str| {
        sl.replacen(
            sl_options,
            &format!("OPTIONS Linearisation := \"named\" ;  Models := \"{models}\" ;  Solver := \"active_set\" ;"),
            1,
        )
        .replacen("      ACTIVATE TempCtl\n", &format!("{lin_start}      ACTIVATE TempCtl\n"), 1)
    };
    let one = dir.path().join("one.gpm");
    std::fs::write(&one, named("Start")).unwrap();
    let o = gmpc()
        .current_dir(dir.path())
        .arg("codegen")
        .arg(&one)
        .args(["--controller", "TempCtl", "--out", "named"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let at_start = dir.path().join("at_start");
    let o = codegen_gpm(
        CSTR.as_ref(),
        "TempCtl",
        &["--process", "CSTR_LMPC"],
        &at_start,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("named/TempCtl_mpc.c")).unwrap(),
        std::fs::read_to_string(at_start.join("TempCtl_mpc.c")).unwrap()
    );
    let h = std::fs::read_to_string(dir.path().join("named/TempCtl_mpc.h")).unwrap();
    assert!(
        h.contains("(Linearisation named), the model of its LINEARISE task Start"),
        "{h}"
    );

    let two = dir.path().join("two.gpm");
    let src = named("Start, Later").replacen(
        "      RESET TempCtl.Tsp := 360.0 ; END\n",
        "      LINEARISE Later INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"later.json\" ; END\n      RESET TempCtl.Tsp := 360.0 ; END\n",
        1,
    );
    std::fs::write(&two, src).unwrap();
    let o = codegen_gpm(&two, "TempCtl", &[], &dir.path().join("two"));
    assert_eq!(o.status.code(), Some(1));
    let msg = stderr(&o);
    assert!(
        msg.contains("E430") && msg.contains("2 named models (Start, Later)"),
        "{msg}"
    );
}
