//! The design-time warning of an Euler-discretised CONTROLLER that mis-predicts the plant
//! (`src/control/bank/euler_check.rs`), end to end: the CSTR design before the zoh fix
//! (`examples/cstr.gpm` at SAMPLE 0.5 with Euler: its unstable pole grows e^{0.5·λ} ≈ 4.1× per
//! sample, Euler predicts 1 + 0.5·λ ≈ 2.4×) is warned about, once, with both growths, the
//! sample time and the hints; the shipped examples that use Euler (`cstr_mpc.gpm`, `flash.gpm`,
//! their linear and SL-MPC controllers) are not. Runs are cut short (`--until`, a one-minute
//! schedule) and write into a temp dir.

use assert_cmd::Command;
use std::path::Path;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
        .display()
        .to_string()
}

/// `examples/cstr.gpm` as it was designed before the zoh fix (SAMPLE 0.5 min, RATE 5 K per
/// sample, Euler), its schedule cut to the first minute after ACTIVATE.
fn old_cstr() -> String {
    let text = std::fs::read_to_string(example("cstr.gpm")).unwrap();
    let replaced = text
        .replace("SAMPLE 0.1 ;", "SAMPLE 0.5 ;")
        .replace("RATE 1.0", "RATE 5.0")
        .replace("    OPTIONS Discretisation := \"zoh\" ;\n", "");
    let start = replaced.find("  SCHEDULE").unwrap();
    let end = replaced.rfind("END").unwrap();
    format!(
        "{}  SCHEDULE\n    SEQUENCE\n      ACTIVATE TempCtl\n      CONTINUE FOR 1\n    END\n{}",
        &replaced[..start],
        &replaced[end..]
    )
}

/// The number after `prefix` in `text` (up to the first character that is not part of it).
fn number_after(text: &str, prefix: &str) -> f64 {
    let at = text
        .find(prefix)
        .unwrap_or_else(|| panic!("no {prefix:?} in {text}"))
        + prefix.len();
    let digits: String = text[at..]
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
        .collect();
    digits
        .parse()
        .unwrap_or_else(|_| panic!("{digits:?} in {text}"))
}

#[test]
fn the_old_cstr_design_is_warned_with_both_growths_per_sample() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("old_cstr.gpm");
    std::fs::write(&model, old_cstr()).unwrap();
    let out = gmpc()
        .current_dir(dir.path())
        .arg("simulate")
        .arg(&model)
        .args(["--out", "r.csv"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "a warning, not an error: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("mis-predicts")).collect();
    assert_eq!(lines.len(), 1, "once, at the first design: {err}");
    let w = lines[0];
    assert!(
        w.starts_with(
            "warning: CONTROLLER TempCtl: the Euler discretisation (I + A·Ts, SAMPLE 0.5)"
        ),
        "{w}"
    );
    // The unstable pole of the linearisation at 350 K (+2.83 /min, `cstr.gpm`'s comment), and
    // the growths printed are those of that eigenvalue: 1 + λ·Ts and exp(λ·Ts).
    let lambda = number_after(w, "eigenvalue ");
    assert!((lambda - 2.83).abs() < 0.01, "{w}");
    let euler = number_after(w, "grows ");
    let exact = number_after(w, "by Euler but ");
    assert!((euler - (1.0 + 0.5 * lambda)).abs() < 1e-3, "{w}");
    assert!((exact - (0.5 * lambda).exp()).abs() < 2e-3, "{w}");
    assert!(euler < 2.45 && exact > 4.1, "{w}");
    assert!(w.contains("Discretisation := \"zoh\""), "{w}");
    // The sample time below which Euler passes: 40 samples of the pole, 40·(z − ln(1 + z)) =
    // ln 2 at z = λ·Ts ≈ 0.198, so about 0.07 min.
    let shorter = number_after(w, "a SAMPLE of at most ");
    assert!((shorter - 0.198 / lambda).abs() < 2e-3, "{w}");
}

#[test]
fn the_shipped_euler_controllers_are_not_warned() {
    for (file, until) in [("cstr_mpc.gpm", "0.2"), ("flash.gpm", "0.1")] {
        let dir = tempfile::tempdir().unwrap();
        let out = gmpc()
            .current_dir(dir.path())
            .arg("study")
            .arg(example(file))
            .args(["--until", until, "--out", "s"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{file}: {err}");
        assert!(!err.contains("mis-predicts"), "{file}: {err}");
        // The controllers did design (ACTIVATE at t = 0, a sample there): their metrics.
        let table = std::fs::read_to_string(dir.path().join("s/study.md")).unwrap();
        for scheme in ["LMPC | total", "SLMPC | total"] {
            assert!(table.contains(scheme), "{file}: {table}");
        }
    }
}
